//! Procedural houses.
//!
//! A house is a rectangle split recursively into 3-8 rooms joined by
//! doorways (a random spanning tree of the room adjacency graph plus a few
//! extra doors). Every room gets its own floor and wall textures from its
//! own palette and pattern, a ceiling, pictures (unique abstract images) and
//! windows as landmarks, and furniture according to its use (living room,
//! bedroom, kitchen, dining room, office, storage). Furniture never enters
//! the zone in front of a doorway and is only accepted if the free space of
//! the house stays one connected piece; the finished house is loaded back
//! through the scene loader and its navigation grid is checked in every
//! world variant. Everything is drawn from one seeded stream, so a seed
//! always gives the same bytes.
//!
//! A house has a [`HouseStyle`]: the textured houses above, or one of the
//! flat-painted styles of home-design exports (one colour per surface,
//! neutral palettes, skirting, halls, narrower doors, its own light; see
//! [`HouseStyle`]). Styles draw from seed ranges of their own, and the
//! textured houses' bytes do not depend on the others.

mod build;
pub mod catalog;
mod decor;
mod furniture;
mod layout;
mod paint;
mod palette;
mod shell;
mod textures;

use std::collections::BTreeMap;
use std::path::Path;

use rpf_core::Stream;

use crate::error::SceneError;
use crate::format::{
    self, GeneratorInfo, SceneFiles, SceneMeta, SpawnRegion, Split, Units, UpAxis,
};
pub use crate::format::{HouseSize, HouseStyle};
use crate::nav::{NavConfig, NavGrid};
use build::ObjBuilder;
pub use catalog::Catalog;
use furniture::{Item, Palette, Placer};
use layout::{Layout, WALL_T};
use palette::{Textures, palette};

/// Name recorded in the sidecar of generated houses.
pub const GENERATOR_NAME: &str = "rpf-house";
/// Bumped whenever the generator's output changes for a given seed.
pub const GENERATOR_VERSION: u32 = 1;

/// World variants checked for connectivity when a house is generated.
pub const CHECKED_VARIANTS: [f64; 7] = [0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0];

/// The seed of house `index` of a split. Seeds of different splits, sizes
/// and styles come from disjoint ranges: standard textured train, val,
/// test, other houses use k * 2^32 + index for k = 0, 1, 2, 3; large houses
/// k = 4, 5, 6, 7; painted houses add 8 to k, open ones 16, furnished ones
/// 24, varied ones 32. Flat houses
/// are the textured houses of the same seeds, their textures replaced by
/// mean colours.
pub fn house_seed(split: Split, index: u32) -> u64 {
    house_seed_sized(split, index, HouseSize::Standard)
}

/// [`house_seed`] for a size class.
pub fn house_seed_sized(split: Split, index: u32, size: HouseSize) -> u64 {
    house_seed_styled(split, index, size, HouseStyle::Textured)
}

/// [`house_seed`] for a size class and style.
pub fn house_seed_styled(split: Split, index: u32, size: HouseSize, style: HouseStyle) -> u64 {
    let base: u64 = match split {
        Split::Train => 0,
        Split::Val => 1,
        Split::Test => 2,
        Split::Other => 3,
    } + if size == HouseSize::Large { 4 } else { 0 }
        + match style {
            HouseStyle::Textured | HouseStyle::Flat => 0,
            HouseStyle::Painted => 8,
            HouseStyle::Open => 16,
            HouseStyle::Furnished => 24,
            HouseStyle::Varied => 32,
        };
    (base << 32) | u64::from(index)
}

/// The id of house `index` of a split, e.g. `train-0003`.
pub fn house_id(split: Split, index: u32) -> String {
    house_id_sized(split, index, HouseSize::Standard)
}

/// [`house_id`] for a size class: large houses are `test-large-0003`.
pub fn house_id_sized(split: Split, index: u32, size: HouseSize) -> String {
    house_id_styled(split, index, size, HouseStyle::Textured)
}

/// [`house_id`] for a size class and style: `train-painted-0003`,
/// `test-large-open-0001`; textured houses name no style.
pub fn house_id_styled(split: Split, index: u32, size: HouseSize, style: HouseStyle) -> String {
    let mut id = split.as_str().to_string();
    if size == HouseSize::Large {
        id.push_str("-large");
    }
    if style != HouseStyle::Textured {
        id.push('-');
        id.push_str(style.as_str());
    }
    format!("{id}-{index:04}")
}

/// What [`house_id_styled`] made `id` from, if it is a generated house's
/// id (`train-0003`, `test-large-0002`, `val-painted-0001`).
pub fn parse_house_id(id: &str) -> Option<(Split, u32, HouseSize, HouseStyle)> {
    let (split, mut rest) = id.split_once('-')?;
    let split: Split = split.parse().ok()?;
    let mut size = HouseSize::Standard;
    if let Some(r) = rest.strip_prefix("large-") {
        size = HouseSize::Large;
        rest = r;
    }
    let mut style = HouseStyle::Textured;
    if let Some((name, r)) = rest.split_once('-') {
        style = name.parse().ok()?;
        rest = r;
    }
    let index: u32 = rest.parse().ok()?;
    (house_id_styled(split, index, size, style) == id).then_some((split, index, size, style))
}

/// Generate house `index` of `split` in memory.
pub fn generate_house(split: Split, index: u32) -> Result<SceneFiles, SceneError> {
    generate_house_sized(split, index, HouseSize::Standard)
}

/// Generate house `index` of `split` and size class `size` in memory.
pub fn generate_house_sized(
    split: Split,
    index: u32,
    size: HouseSize,
) -> Result<SceneFiles, SceneError> {
    generate_house_styled(split, index, size, HouseStyle::Textured)
}

/// Generate house `index` of `split`, size class `size` and style `style`
/// in memory.
pub fn generate_house_styled(
    split: Split,
    index: u32,
    size: HouseSize,
    style: HouseStyle,
) -> Result<SceneFiles, SceneError> {
    generate_house_with(
        &house_id_styled(split, index, size, style),
        split,
        house_seed_styled(split, index, size, style),
        size,
        style,
    )
}

/// Generate a standard textured house with an explicit id and seed.
pub fn generate_house_with_seed(
    id: &str,
    split: Split,
    seed: u64,
) -> Result<SceneFiles, SceneError> {
    generate_house_with(id, split, seed, HouseSize::Standard, HouseStyle::Textured)
}

/// Generate a house with an explicit id, seed, size class and style.
pub fn generate_house_with(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
    style: HouseStyle,
) -> Result<SceneFiles, SceneError> {
    if style == HouseStyle::Flat {
        // The textured house under its own id: its world variants (drawn
        // from the id) and so its checks and draws are that house's.
        let Some((s, index, z, HouseStyle::Flat)) = parse_house_id(id) else {
            return Err(SceneError::Generation {
                seed,
                message: format!("{id:?} is not the id of a flat house (e.g. test-flat-0003)"),
            });
        };
        let textured_id = house_id_styled(s, index, z, HouseStyle::Textured);
        let textured = generate_house_with(&textured_id, split, seed, size, HouseStyle::Textured)?;
        return flat_house(&textured, id);
    }
    let catalog = if style == HouseStyle::Furnished {
        Some(Catalog::shared().map_err(|e| SceneError::Generation {
            seed,
            message: format!(
                "style furnished needs a furniture catalog (`make furniture` installs one in {}; RPF_FURNITURE names another): {e}",
                catalog::DEFAULT_ROOT
            ),
        })?)
    } else {
        None
    };
    generate_house_furnished_with(id, split, seed, size, style, catalog.as_deref())
}

/// [`generate_house_with`] with the furniture catalog of a `furnished`
/// house given (for other styles `catalog` is not used).
pub fn generate_house_furnished_with(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
    style: HouseStyle,
    catalog: Option<&Catalog>,
) -> Result<SceneFiles, SceneError> {
    if style == HouseStyle::Flat {
        return generate_house_with(id, split, seed, size, style);
    }
    let catalog = if style == HouseStyle::Furnished {
        Some(catalog.ok_or_else(|| SceneError::Generation {
            seed,
            message: "a furnished house needs a furniture catalog".into(),
        })?)
    } else {
        None
    };
    // Furnished houses look like painted ones but for their furniture.
    let look = if style == HouseStyle::Furnished {
        HouseStyle::Painted
    } else {
        style
    };
    let mut spec = paint::spec(look);
    let label = match (size, style) {
        (HouseSize::Standard, HouseStyle::Textured) => "rpf-house".to_string(),
        (HouseSize::Large, HouseStyle::Textured) => "rpf-house large".to_string(),
        (HouseSize::Standard, s) => format!("rpf-house {s}"),
        (HouseSize::Large, s) => format!("rpf-house large {s}"),
    };
    if size == HouseSize::Large {
        // Long paths: more and larger rooms, in every style.
        spec.rooms = (spec.rooms.0 + 5, spec.rooms.1 + 4);
        spec.area = (spec.area.0 + 3.0, spec.area.1 + 2.0);
    }
    let root = Stream::derive(&label, &[u64::from(GENERATOR_VERSION), seed]);
    let mut last_error = String::new();
    for attempt in 0..12u64 {
        let mut rng = root.child("attempt", &[attempt]);
        let n_rooms = rng.int_in(spec.rooms.0, spec.rooms.1) as usize;
        let Some(layout) = Layout::random(&mut rng, n_rooms, spec.area, &spec.layout) else {
            last_error = "rooms could not all be connected by doors".into();
            continue;
        };
        let house = House {
            id,
            split,
            seed,
            size,
            style,
            look,
            catalog,
        };
        let files = assemble(&house, &spec, &layout, &mut rng);
        match check_house(&files) {
            Ok(()) => return Ok(files),
            Err(e) => last_error = e,
        }
    }
    Err(SceneError::Generation {
        seed,
        message: last_error,
    })
}

/// A copy of the scene `files` with every texture replaced by its mean
/// colour ([`format::with_mean_colours`]). A generated textured house
/// becomes the flat house of the same split, size and index (the id and
/// style its sidecar records, the bytes `generate --style flat` makes);
/// any other scene gets `id`, by default its own with `-flat` added.
/// Generated houses of the other styles are refused: they have no textures
/// to replace.
pub fn flat_copy(files: &SceneFiles, id: Option<&str>) -> Result<SceneFiles, SceneError> {
    let meta = format::read_meta(files)?;
    let refuse = |message: String| SceneError::Sidecar {
        message,
        path: files.path(format::SIDECAR),
    };
    let new_id = match &meta.generator {
        Some(g) if g.name == GENERATOR_NAME => {
            if g.style != HouseStyle::Textured {
                return Err(refuse(format!(
                    "{} is a generated house of style {}: flat houses are made from textured ones",
                    meta.id, g.style
                )));
            }
            let Some((split, index, size, _)) = parse_house_id(&meta.id) else {
                return Err(refuse(format!(
                    "{} is not the id of a generated house",
                    meta.id
                )));
            };
            if let Some(id) = id {
                return Err(refuse(format!(
                    "the flat copy of generated house {} is house {}; it cannot be named {id}",
                    meta.id,
                    house_id_styled(split, index, size, HouseStyle::Flat)
                )));
            }
            house_id_styled(split, index, size, HouseStyle::Flat)
        }
        _ => id.map_or_else(|| format!("{}-flat", meta.id), str::to_string),
    };
    flat_house(files, &new_id)
}

/// `files` with mean colours for textures, its sidecar's id `id` and (for
/// a generated house) style flat.
fn flat_house(files: &SceneFiles, id: &str) -> Result<SceneFiles, SceneError> {
    let mut flat = format::with_mean_colours(files)?;
    let mut meta = format::read_meta(files)?;
    // The same furniture in every world variant as the scene copied.
    if meta.variants_of.is_none() && meta.id != id {
        meta.variants_of = Some(meta.id.clone());
    }
    meta.id = id.to_string();
    if let Some(g) = meta.generator.as_mut() {
        g.style = HouseStyle::Flat;
    }
    let toml_text = toml::to_string(&meta).expect("the sidecar always serialises");
    flat.files
        .insert(format::SIDECAR.into(), toml_text.into_bytes());
    flat.label = Path::new(id).to_path_buf();
    Ok(flat)
}

/// Load a generated house and check that every checked world variant has
/// exactly one free area (every free position reachable from every other).
fn check_house(files: &SceneFiles) -> Result<(), String> {
    let scene = format::load_from(files).map_err(|e| e.to_string())?;
    let cfg = NavConfig::default();
    for r in CHECKED_VARIANTS {
        let grid = NavGrid::build(&scene, &scene.variant(r), &cfg);
        let comps = grid.open_components(0.02);
        if comps.len() != 1 {
            return Err(format!(
                "world variant r = {r} has {} separate free areas (sizes in cells: {comps:?})",
                comps.len()
            ));
        }
        if grid.free_count() < 400 {
            return Err(format!("world variant r = {r} has almost no free space"));
        }
    }
    Ok(())
}

/// What names a generated house.
struct House<'a> {
    id: &'a str,
    split: Split,
    seed: u64,
    size: HouseSize,
    style: HouseStyle,
    /// The style whose surfaces, palettes and light it takes.
    look: HouseStyle,
    /// Where its real furniture comes from (`furnished` houses).
    catalog: Option<&'a Catalog>,
}

/// The files of a house: its shell (floors, walls, ceilings, door frames,
/// skirting), furniture, pictures and windows, light, textures and sidecar,
/// drawn from `rng` in that order.
fn assemble(
    house: &House,
    spec: &paint::StyleSpec,
    layout: &Layout,
    rng: &mut Stream,
) -> SceneFiles {
    let mut b = ObjBuilder::default();
    let mut tex = Textures::default();
    let flat = house.look != HouseStyle::Textured;
    let (pal, surfaces) = if flat {
        let pal = paint::palette(&mut b, house.look, rng);
        (pal, paint::room_surfaces(&mut b, layout, house.look, rng))
    } else {
        let pal = palette(&mut b, &mut tex, rng);
        (pal, shell::room_surfaces(&mut b, &mut tex, layout, rng))
    };
    shell::rooms(&mut b, layout, &surfaces);
    shell::door_frames(&mut b, layout, &surfaces);
    if let Some(trim) = surfaces.trim {
        paint::skirting(&mut b, layout, trim);
    }
    let (items, removable) = furnish(
        &mut b,
        &pal,
        layout,
        spec.extra_furniture,
        house.catalog,
        rng,
    );
    decor::pictures_and_windows(&mut b, &mut tex, &pal, layout, &items, flat, rng);
    let mut meta = sidecar(house, layout, removable);
    if flat {
        meta.lighting = paint::lighting(rng, house.look);
    }
    scene_files(house.id, &meta, &b, tex)
}

/// Place and build the furniture, one object per item (`<kind>_<nn>`),
/// from a stream of its own; returns the items and the names of the
/// removable ones. With a catalog, an item of a kind it holds is one of
/// its real models ([`REAL_SHARE`] of them, drawn from a stream of their
/// own).
fn furnish(
    b: &mut ObjBuilder,
    pal: &Palette,
    layout: &Layout,
    extra: usize,
    catalog: Option<&Catalog>,
    rng: &mut Stream,
) -> (Vec<Item>, Vec<String>) {
    let mut placer = Placer::new(layout, extra);
    let mut frng = rng.child("furniture", &[]);
    placer.furnish(&mut frng);
    let mut real_rng = rng.child("real furniture", &[]);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut removable = Vec::new();
    for it in &placer.items {
        let n = counts.entry(it.kind.name()).or_insert(0);
        let name = format!("{}_{:02}", it.kind.name(), *n);
        *n += 1;
        b.object(&name);
        match catalog {
            Some(c) if c.has(it.kind) && real_rng.bernoulli(REAL_SHARE) => {
                c.build_item(b, &mut real_rng, it);
            }
            _ => furniture::build_item(b, pal, &mut frng, it),
        }
        if it.kind.removable() {
            removable.push(name);
        }
    }
    (placer.items, removable)
}

/// Share of a furnished house's items, of the kinds its catalog holds,
/// that are real models (the rest are the procedural builders').
pub const REAL_SHARE: f64 = 0.8;

/// The sidecar of a generated house.
fn sidecar(house: &House, layout: &Layout, mut removable: Vec<String>) -> SceneMeta {
    removable.sort();
    let h = f64::from(WALL_T) / 2.0;
    SceneMeta {
        format: format::FORMAT_VERSION,
        id: house.id.to_string(),
        split: house.split,
        units: Units::Metres,
        up: UpAxis::Z,
        obj: "scene.obj".into(),
        skip_degenerate: false,
        removable,
        variants_of: None,
        // Real models do not all wind their faces one way.
        double_sided: house.catalog.is_some(),
        spawn: Some(SpawnRegion {
            min: [h, h],
            max: [f64::from(layout.width) - h, f64::from(layout.depth) - h],
        }),
        floor: Vec::new(),
        lighting: Default::default(),
        generator: Some(GeneratorInfo {
            name: GENERATOR_NAME.into(),
            version: GENERATOR_VERSION,
            seed: house.seed,
            size: house.size,
            style: house.style,
            furniture: house.catalog.map(Catalog::hash),
        }),
    }
}

/// The textures, OBJ, MTL and sidecar files of a house.
fn scene_files(id: &str, meta: &SceneMeta, b: &ObjBuilder, tex: Textures) -> SceneFiles {
    let (obj, mtl) = b.write("scene.mtl");
    let mut files = tex.files;
    files.insert("scene.obj".into(), obj.into_bytes());
    files.insert("scene.mtl".into(), mtl.into_bytes());
    let toml_text = toml::to_string(meta).expect("the sidecar always serialises");
    files.insert(format::SIDECAR.into(), toml_text.into_bytes());
    SceneFiles {
        files,
        label: Path::new(id).to_path_buf(),
    }
}

/// What happened to one house when a split was (re)generated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum GenOutcome {
    /// Written (new, or its files changed).
    Written {
        /// Scene id.
        id: String,
        /// Content hash.
        hash: rpf_core::ContentHash,
    },
    /// Already on disk with identical content; left untouched.
    Unchanged {
        /// Scene id.
        id: String,
        /// Content hash.
        hash: rpf_core::ContentHash,
    },
}

impl GenOutcome {
    /// Scene id.
    pub fn id(&self) -> &str {
        match self {
            GenOutcome::Written { id, .. } | GenOutcome::Unchanged { id, .. } => id,
        }
    }
}

/// Directory of a generated house: `<root>/<split>/<id>`.
pub fn house_dir(root: &Path, split: Split, index: u32) -> std::path::PathBuf {
    house_dir_sized(root, split, index, HouseSize::Standard)
}

/// [`house_dir`] for a size class.
pub fn house_dir_sized(
    root: &Path,
    split: Split,
    index: u32,
    size: HouseSize,
) -> std::path::PathBuf {
    house_dir_styled(root, split, index, size, HouseStyle::Textured)
}

/// [`house_dir`] for a size class and style.
pub fn house_dir_styled(
    root: &Path,
    split: Split,
    index: u32,
    size: HouseSize,
    style: HouseStyle,
) -> std::path::PathBuf {
    root.join(split.as_str())
        .join(house_id_styled(split, index, size, style))
}

/// An error unless `dir` is absent, empty, or holds a house this generator
/// made (its `scene.toml` names [`GENERATOR_NAME`]): a user's scene placed
/// where a generated house goes is never replaced.
fn refuse_foreign(dir: &Path) -> Result<(), SceneError> {
    /// The one sidecar field this check reads.
    #[derive(serde::Deserialize)]
    struct Probe {
        generator: Option<format::GeneratorInfo>,
    }
    let foreign = |reason: String| {
        Err(SceneError::Foreign {
            path: dir.to_path_buf(),
            reason,
        })
    };
    let Ok(mut entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    if entries.next().is_none() {
        return Ok(());
    }
    let sidecar = dir.join(format::SIDECAR);
    let Ok(text) = std::fs::read_to_string(&sidecar) else {
        return foreign(format!("no readable {}", format::SIDECAR));
    };
    match toml::from_str::<Probe>(&text) {
        Err(e) => foreign(format!("its {} does not parse: {e}", format::SIDECAR)),
        Ok(Probe { generator: None }) => {
            foreign(format!("its {} names no generator", format::SIDECAR))
        }
        Ok(Probe { generator: Some(g) }) if g.name != GENERATOR_NAME => {
            foreign(format!("made by {}", g.name))
        }
        Ok(_) => Ok(()),
    }
}

/// Generate houses `indices` of `split` under `root/<split>/<id>/`, in
/// parallel. A house whose directory already holds exactly the generated
/// bytes is not rewritten; one that holds an older generated house is
/// regenerated; a directory holding anything else is refused
/// ([`SceneError::Foreign`]), never replaced. `progress` is called once per finished house.
/// Outcomes are returned in index order.
pub fn generate_split(
    root: &Path,
    split: Split,
    indices: std::ops::Range<u32>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<GenOutcome>, SceneError> {
    generate_split_sized(root, split, HouseSize::Standard, indices, progress)
}

/// [`generate_split`] for a size class.
pub fn generate_split_sized(
    root: &Path,
    split: Split,
    size: HouseSize,
    indices: std::ops::Range<u32>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<GenOutcome>, SceneError> {
    generate_split_styled(root, split, size, HouseStyle::Textured, indices, progress)
}

/// [`generate_split`] for a size class and style.
pub fn generate_split_styled(
    root: &Path,
    split: Split,
    size: HouseSize,
    style: HouseStyle,
    indices: std::ops::Range<u32>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<GenOutcome>, SceneError> {
    use rayon::prelude::*;
    let all: Vec<u32> = indices.collect();
    all.par_iter()
        .map(|&i| {
            let files = generate_house_styled(split, i, size, style)?;
            let hash = files.content_hash();
            let dir = house_dir_styled(root, split, i, size, style);
            let id = house_id_styled(split, i, size, style);
            let on_disk = || format::content_hash(&dir).ok() == Some(hash);
            let out = if dir.is_dir() && on_disk() {
                GenOutcome::Unchanged { id, hash }
            } else if !dir.exists() && (files.write_new_to(&dir)? || on_disk()) {
                // Placed only if absent, so that a reader of a house that
                // another process placed meanwhile never sees it moved.
                GenOutcome::Written { id, hash }
            } else {
                refuse_foreign(&dir)?;
                files.write_to(&dir)?;
                GenOutcome::Written { id, hash }
            };
            progress();
            Ok(out)
        })
        .collect()
}
