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
mod furniture;
mod layout;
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
use build::{Mtl, ObjBuilder};
use furniture::{Palette, Placer};
use layout::{DOOR_H, Layout, WALL_H, WALL_T};
use textures::{Img, hsv};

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

fn png_name(kind: &str, i: usize) -> String {
    format!("textures/{kind}_{i}.png")
}

struct Textures {
    files: BTreeMap<String, Vec<u8>>,
}

impl Textures {
    fn add(&mut self, b: &mut ObjBuilder, kind: &str, i: usize, img: &Img) -> usize {
        let path = png_name(kind, i);
        self.files.insert(path.clone(), img.png());
        b.material(Mtl {
            name: format!("{kind}_{i}"),
            kd: [1.0, 1.0, 1.0],
            map_kd: Some(path),
        })
    }
}

fn plain(b: &mut ObjBuilder, name: &str, kd: [f32; 3]) -> usize {
    b.material(Mtl {
        name: name.to_string(),
        kd,
        map_kd: None,
    })
}

fn palette(b: &mut ObjBuilder, tex: &mut Textures, rng: &mut Stream) -> Palette {
    let woods = (0..3)
        .map(|i| {
            let c = hsv(
                rng.range(0.05, 0.11),
                rng.range(0.35, 0.75),
                rng.range(0.3, 0.85),
            );
            tex.add(b, "wood", i, &textures::surface(rng, "wood", c))
        })
        .collect();
    let fabrics = (0..4)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.25, 0.8), rng.range(0.35, 0.9));
            tex.add(b, "fabric", i, &textures::surface(rng, "fabric", c))
        })
        .collect();
    let rug = (0..2)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.3, 0.8), rng.range(0.3, 0.8));
            tex.add(b, "rug", i, &textures::surface(rng, "fabric", c))
        })
        .collect();
    let plain_mats = (0..3)
        .map(|i| {
            let c = if i == 0 {
                hsv(rng.uniform(), rng.range(0.0, 0.1), rng.range(0.8, 0.95))
            } else {
                hsv(rng.uniform(), rng.range(0.2, 0.7), rng.range(0.4, 0.9))
            };
            plain(b, &format!("plain_{i}"), c)
        })
        .collect();
    let leaf = (0..2)
        .map(|i| {
            plain(
                b,
                &format!("leaf_{i}"),
                hsv(
                    rng.range(0.22, 0.38),
                    rng.range(0.5, 0.85),
                    rng.range(0.3, 0.6),
                ),
            )
        })
        .collect();
    let pot = vec![
        plain(b, "pot_0", [0.72, 0.38, 0.24]),
        plain(b, "pot_1", hsv(rng.uniform(), 0.2, 0.85)),
    ];
    let book = (0..6)
        .map(|i| {
            plain(
                b,
                &format!("book_{i}"),
                hsv(rng.uniform(), rng.range(0.4, 0.9), rng.range(0.3, 0.85)),
            )
        })
        .collect();
    Palette {
        woods,
        fabrics,
        plain: plain_mats,
        dark: plain(b, "dark", [0.12, 0.11, 0.1]),
        metal: plain(b, "metal", [0.62, 0.63, 0.66]),
        screen: plain(b, "screen", [0.05, 0.05, 0.08]),
        leaf,
        pot,
        book,
        paper: plain(b, "paper", [0.93, 0.91, 0.86]),
        rug,
        counter_top: plain(
            b,
            "counter_top",
            hsv(rng.uniform(), 0.05, rng.range(0.3, 0.8)),
        ),
    }
}

fn assemble(
    id: &str,
    split: Split,
    seed: u64,
    size: HouseSize,
    layout: &Layout,
    rng: &mut Stream,
) -> SceneFiles {
    let mut b = ObjBuilder::default();
    let mut tex = Textures {
        files: BTreeMap::new(),
    };
    let pal = palette(&mut b, &mut tex, rng);
    let floor_rep = 1.5f32;
    let wall_rep = 1.2f32;

    // Per-room surfaces.
    let mut floor_mat = Vec::new();
    let mut wall_mat = Vec::new();
    let mut ceiling_mat = Vec::new();
    for i in 0..layout.rooms.len() {
        let hue = rng.uniform();
        let fk = textures::FLOOR_KINDS[rng.index(textures::FLOOR_KINDS.len())];
        let (fbase, faccent) = match fk {
            "planks" | "parquet" => (
                hsv(
                    rng.range(0.04, 0.11),
                    rng.range(0.35, 0.7),
                    rng.range(0.35, 0.8),
                ),
                hsv(
                    rng.range(0.04, 0.11),
                    rng.range(0.35, 0.7),
                    rng.range(0.3, 0.7),
                ),
            ),
            "carpet" => (
                hsv(rng.uniform(), rng.range(0.2, 0.6), rng.range(0.35, 0.8)),
                hsv(rng.uniform(), rng.range(0.2, 0.6), rng.range(0.35, 0.8)),
            ),
            _ => (
                hsv(rng.uniform(), rng.range(0.0, 0.25), rng.range(0.55, 0.95)),
                hsv(rng.uniform(), rng.range(0.1, 0.5), rng.range(0.3, 0.7)),
            ),
        };
        floor_mat.push(tex.add(
            &mut b,
            "floor",
            i,
            &textures::floor(rng, fk, fbase, faccent),
        ));
        let wk = textures::WALL_KINDS[rng.index(textures::WALL_KINDS.len())];
        let wbase = hsv(hue, rng.range(0.05, 0.45), rng.range(0.65, 0.95));
        let waccent = hsv(
            hue + rng.range(-0.15, 0.15) + if rng.bernoulli(0.4) { 0.5 } else { 0.0 },
            rng.range(0.2, 0.6),
            rng.range(0.35, 0.8),
        );
        wall_mat.push(tex.add(&mut b, "wall", i, &textures::wall(rng, wk, wbase, waccent)));
        ceiling_mat.push(plain(
            &mut b,
            &format!("ceiling_{i}"),
            hsv(hue, rng.range(0.0, 0.08), rng.range(0.85, 0.97)),
        ));
    }

    for (i, room) in layout.rooms.iter().enumerate() {
        let [x0, y0, x1, y1] = room.inner();
        b.object(&format!("room{i}_floor"));
        b.quad(
            floor_mat[i],
            [x0, y0, 0.0],
            [x1 - x0, 0.0, 0.0],
            [0.0, y1 - y0, 0.0],
            [x0 / floor_rep, y0 / floor_rep],
            [floor_rep; 2],
        );
        b.object(&format!("room{i}_ceiling"));
        b.quad(
            ceiling_mat[i],
            [x0, y0, WALL_H],
            [0.0, y1 - y0, 0.0],
            [x1 - x0, 0.0, 0.0],
            [0.0, 0.0],
            [1.0, 1.0],
        );
        b.object(&format!("room{i}_walls"));
        for side in layout.sides(i) {
            let mut s = 0.0f32;
            let mut spans = Vec::new();
            for &(a, c) in &side.openings {
                if a > s + 1e-3 {
                    spans.push((s, a));
                }
                s = s.max(c);
            }
            if side.len > s + 1e-3 {
                spans.push((s, side.len));
            }
            for (s0, s1) in spans {
                let p = side.at(s0);
                b.quad(
                    wall_mat[i],
                    [p[0], p[1], 0.0],
                    [side.e[0] * (s1 - s0), side.e[1] * (s1 - s0), 0.0],
                    [0.0, 0.0, WALL_H],
                    [s0 / wall_rep, 0.0],
                    [wall_rep, WALL_H],
                );
            }
            for &(a, c) in &side.openings {
                let p = side.at(a);
                b.quad(
                    wall_mat[i],
                    [p[0], p[1], DOOR_H],
                    [side.e[0] * (c - a), side.e[1] * (c - a), 0.0],
                    [0.0, 0.0, WALL_H - DOOR_H],
                    [a / wall_rep, DOOR_H / WALL_H],
                    [wall_rep, WALL_H],
                );
            }
        }
    }

    // Door frames: jambs, soffit and the floor of the opening.
    for (k, d) in layout.doors.iter().enumerate() {
        b.object(&format!("door_{k}"));
        let (wm, fm) = (wall_mat[d.a], floor_mat[d.a]);
        let h = WALL_T / 2.0;
        let (l, d0, d1) = (d.line, d.d0, d.d1);
        let sc = [wall_rep, WALL_H];
        if d.vertical {
            b.quad(
                wm,
                [l + h, d0, 0.0],
                [-WALL_T, 0.0, 0.0],
                [0.0, 0.0, DOOR_H],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                wm,
                [l - h, d1, 0.0],
                [WALL_T, 0.0, 0.0],
                [0.0, 0.0, DOOR_H],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                wm,
                [l - h, d0, DOOR_H],
                [0.0, d1 - d0, 0.0],
                [WALL_T, 0.0, 0.0],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                fm,
                [l - h, d0, 0.0],
                [WALL_T, 0.0, 0.0],
                [0.0, d1 - d0, 0.0],
                [(l - h) / floor_rep, d0 / floor_rep],
                [floor_rep; 2],
            );
        } else {
            b.quad(
                wm,
                [d0, l - h, 0.0],
                [0.0, WALL_T, 0.0],
                [0.0, 0.0, DOOR_H],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                wm,
                [d1, l + h, 0.0],
                [0.0, -WALL_T, 0.0],
                [0.0, 0.0, DOOR_H],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                wm,
                [d0, l - h, DOOR_H],
                [0.0, WALL_T, 0.0],
                [d1 - d0, 0.0, 0.0],
                [0.0, 0.0],
                sc,
            );
            b.quad(
                fm,
                [d0, l - h, 0.0],
                [d1 - d0, 0.0, 0.0],
                [0.0, WALL_T, 0.0],
                [d0 / floor_rep, (l - h) / floor_rep],
                [floor_rep; 2],
            );
        }
    }

    // Furniture.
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
        furniture::build_item(&mut b, &pal, &mut frng, it);
        if it.kind.removable() {
            removable.push(name);
        }
    }

    // Pictures and windows on free stretches of wall.
    let mut pictures = 0usize;
    let mut windows = 0usize;
    for i in 0..layout.rooms.len() {
        let sides = layout.sides(i);
        let want = 1 + rng.index(3);
        let mut placed = 0;
        for _ in 0..12 {
            if placed >= want {
                break;
            }
            let side = &sides[rng.index(sides.len())];
            let window = side.exterior && rng.bernoulli(0.4);
            let (w, h, z0) = if window {
                (
                    rng.range(0.7, 1.3) as f32,
                    rng.range(0.9, 1.2) as f32,
                    0.95f32,
                )
            } else {
                (
                    rng.range(0.35, 0.9) as f32,
                    rng.range(0.3, 0.7) as f32,
                    rng.range(1.25, 1.55) as f32,
                )
            };
            if side.len < w + 0.4 {
                continue;
            }
            let s = 0.2 + w / 2.0 + rng.uniform() as f32 * (side.len - w - 0.4);
            if side
                .openings
                .iter()
                .any(|&(a, c)| s + w / 2.0 > a - 0.15 && s - w / 2.0 < c + 0.15)
            {
                continue;
            }
            let n = side.normal();
            let near_furniture = placer.items.iter().any(|it| {
                (0..=8).any(|k| {
                    let t = s - w / 2.0 + w * k as f32 / 8.0;
                    let p = side.at(t);
                    it.kind != furniture::Kind::Rug
                        && it.at.contains(p[0] + n[0] * 0.1, p[1] + n[1] * 0.1, 0.25)
                })
            });
            if near_furniture {
                continue;
            }
            let p = side.at(s - w / 2.0);
            let off = 0.012;
            let o = [p[0] + n[0] * off, p[1] + n[1] * off, z0];
            let eu = [side.e[0] * w, side.e[1] * w, 0.0];
            if window {
                b.object(&format!("window_{windows:02}"));
                let m = tex.add(&mut b, "window", windows, &textures::window(rng));
                b.quad(m, o, eu, [0.0, 0.0, h], [0.0, 0.0], [w, h]);
                windows += 1;
            } else {
                b.object(&format!("picture_{pictures:02}"));
                let m = tex.add(&mut b, "picture", pictures, &textures::picture(rng));
                b.quad(m, o, eu, [0.0, 0.0, h], [0.0, 0.0], [w, h]);
                // Frame edges give the picture some depth.
                let back = [p[0], p[1], z0];
                let e3 = [side.e[0], side.e[1], 0.0];
                let nn = [n[0] * off, n[1] * off, 0.0];
                b.quad(
                    pal.dark,
                    [back[0], back[1], z0 + h],
                    eu,
                    nn,
                    [0.0, 0.0],
                    [1.0, 1.0],
                );
                let q = side.at(s + w / 2.0);
                b.quad(
                    pal.dark,
                    [q[0], q[1], z0],
                    nn,
                    [0.0, 0.0, h],
                    [0.0, 0.0],
                    [1.0, 1.0],
                );
                let _ = e3;
                pictures += 1;
            }
            placed += 1;
        }
    }

    let (obj, mtl) = b.write("scene.mtl");
    removable.sort();
    let h = f64::from(WALL_T) / 2.0;
    let meta = SceneMeta {
        format: format::FORMAT_VERSION,
        id: id.to_string(),
        split,
        units: Units::Metres,
        up: UpAxis::Z,
        obj: "scene.obj".into(),
        double_sided: false,
        skip_degenerate: false,
        removable,
        spawn: SpawnRegion {
            min: [h, h],
            max: [f64::from(layout.width) - h, f64::from(layout.depth) - h],
        },
        generator: Some(GeneratorInfo {
            name: GENERATOR_NAME.into(),
            version: GENERATOR_VERSION,
            seed,
            size,
        }),
    };
    let mut files = tex.files;
    files.insert("scene.obj".into(), obj.into_bytes());
    files.insert("scene.mtl".into(), mtl.into_bytes());
    let toml_text = toml::to_string(&meta).expect("the sidecar always serialises");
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

/// Generate houses `indices` of `split` under `root/<split>/<id>/`, in
/// parallel. A house whose directory already holds exactly the generated
/// bytes is not rewritten. `progress` is called once per finished house.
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
                files.write_to(&dir)?;
                GenOutcome::Written { id, hash }
            };
            progress();
            Ok(out)
        })
        .collect()
}
