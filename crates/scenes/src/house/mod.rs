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

mod build;
mod decor;
mod furniture;
mod layout;
mod palette;
mod shell;
mod textures;

use std::collections::BTreeMap;
use std::path::Path;

use rpf_core::Stream;

use crate::error::SceneError;
pub use crate::format::HouseSize;
use crate::format::{
    self, GeneratorInfo, SceneFiles, SceneMeta, SpawnRegion, Split, Units, UpAxis,
};
use crate::nav::{NavConfig, NavGrid};
use build::ObjBuilder;
use furniture::{Item, Palette, Placer};
use layout::{Layout, WALL_T};
use palette::{Textures, palette};

/// Name recorded in the sidecar of generated houses.
pub const GENERATOR_NAME: &str = "rpf-house";
/// Bumped whenever the generator's output changes for a given seed.
pub const GENERATOR_VERSION: u32 = 1;

/// World variants checked for connectivity when a house is generated.
pub const CHECKED_VARIANTS: [f64; 7] = [0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0];

/// The seed of house `index` of a split. Seeds of different splits and
/// sizes come from disjoint ranges: standard train, val, test, other houses
/// use k * 2^32 + index for k = 0, 1, 2, 3; large houses k = 4, 5, 6, 7.
pub fn house_seed(split: Split, index: u32) -> u64 {
    house_seed_sized(split, index, HouseSize::Standard)
}

/// [`house_seed`] for a size class.
pub fn house_seed_sized(split: Split, index: u32, size: HouseSize) -> u64 {
    let base: u64 = match split {
        Split::Train => 0,
        Split::Val => 1,
        Split::Test => 2,
        Split::Other => 3,
    } + if size == HouseSize::Large { 4 } else { 0 };
    (base << 32) | u64::from(index)
}

/// The id of house `index` of a split, e.g. `train-0003`.
pub fn house_id(split: Split, index: u32) -> String {
    house_id_sized(split, index, HouseSize::Standard)
}

/// [`house_id`] for a size class: large houses are `test-large-0003`.
pub fn house_id_sized(split: Split, index: u32, size: HouseSize) -> String {
    match size {
        HouseSize::Standard => format!("{}-{index:04}", split.as_str()),
        HouseSize::Large => format!("{}-large-{index:04}", split.as_str()),
    }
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
    generate_house_with(
        &house_id_sized(split, index, size),
        split,
        house_seed_sized(split, index, size),
        size,
    )
}

/// Generate a standard house with an explicit id and seed.
pub fn generate_house_with_seed(
    id: &str,
    split: Split,
    seed: u64,
) -> Result<SceneFiles, SceneError> {
    generate_house_with(id, split, seed, HouseSize::Standard)
}

/// Generate a house with an explicit id, seed and size class.
pub fn generate_house_with(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
) -> Result<SceneFiles, SceneError> {
    let (label, rooms_lo, rooms_hi, area) = match size {
        HouseSize::Standard => ("rpf-house", 3, 8, (11.0, 22.0)),
        HouseSize::Large => ("rpf-house large", 8, 12, (14.0, 24.0)),
    };
    let root = Stream::derive(label, &[u64::from(GENERATOR_VERSION), seed]);
    let mut last_error = String::new();
    for attempt in 0..12u64 {
        let mut rng = root.child("attempt", &[attempt]);
        let n_rooms = rng.int_in(rooms_lo, rooms_hi) as usize;
        let Some(layout) = Layout::random(&mut rng, n_rooms, area) else {
            last_error = "rooms could not all be connected by doors".into();
            continue;
        };
        let files = assemble(id, split, seed, size, &layout, &mut rng);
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

/// The files of a house: its shell (floors, walls, ceilings, door frames),
/// furniture, pictures and windows, textures and sidecar, drawn from `rng`
/// in that order.
fn assemble(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
    layout: &Layout,
    rng: &mut Stream,
) -> SceneFiles {
    let mut b = ObjBuilder::default();
    let mut tex = Textures::default();
    let pal = palette(&mut b, &mut tex, rng);
    let surfaces = shell::room_surfaces(&mut b, &mut tex, layout, rng);
    shell::rooms(&mut b, layout, &surfaces);
    shell::door_frames(&mut b, layout, &surfaces);
    let (items, removable) = furnish(&mut b, &pal, layout, rng);
    decor::pictures_and_windows(&mut b, &mut tex, &pal, layout, &items, rng);
    let meta = sidecar(id, split, seed, size, layout, removable);
    scene_files(id, &meta, &b, tex)
}

/// Place and build the furniture, one object per item (`<kind>_<nn>`),
/// from a stream of its own; returns the items and the names of the
/// removable ones.
fn furnish(
    b: &mut ObjBuilder,
    pal: &Palette,
    layout: &Layout,
    rng: &mut Stream,
) -> (Vec<Item>, Vec<String>) {
    let mut placer = Placer::new(layout);
    let mut frng = rng.child("furniture", &[]);
    placer.furnish(&mut frng);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut removable = Vec::new();
    for it in &placer.items {
        let n = counts.entry(it.kind.name()).or_insert(0);
        let name = format!("{}_{:02}", it.kind.name(), *n);
        *n += 1;
        b.object(&name);
        furniture::build_item(b, pal, &mut frng, it);
        if it.kind.removable() {
            removable.push(name);
        }
    }
    (placer.items, removable)
}

/// The sidecar of a generated house.
fn sidecar(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
    layout: &Layout,
    mut removable: Vec<String>,
) -> SceneMeta {
    removable.sort();
    let h = f64::from(WALL_T) / 2.0;
    SceneMeta {
        format: format::FORMAT_VERSION,
        id: id.to_string(),
        split,
        units: Units::Metres,
        up: UpAxis::Z,
        obj: "scene.obj".into(),
        double_sided: false,
        skip_degenerate: false,
        removable,
        spawn: Some(SpawnRegion {
            min: [h, h],
            max: [f64::from(layout.width) - h, f64::from(layout.depth) - h],
        }),
        floor: Vec::new(),
        generator: Some(GeneratorInfo {
            name: GENERATOR_NAME.into(),
            version: GENERATOR_VERSION,
            seed,
            size,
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
    root.join(split.as_str())
        .join(house_id_sized(split, index, size))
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
    use rayon::prelude::*;
    let all: Vec<u32> = indices.collect();
    all.par_iter()
        .map(|&i| {
            let files = generate_house_sized(split, i, size)?;
            let hash = files.content_hash();
            let dir = house_dir_sized(root, split, i, size);
            let id = house_id_sized(split, i, size);
            let same = dir.is_dir() && format::content_hash(&dir).ok() == Some(hash);
            let out = if same {
                GenOutcome::Unchanged { id, hash }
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
