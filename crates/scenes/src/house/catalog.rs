//! Real furniture: the models of Sweet Home 3D furniture libraries, for the
//! `furnished` house style.
//!
//! A catalog is a directory holding one or more libraries in Sweet Home 3D's
//! layout: a directory with a `PluginFurnitureCatalog.properties` (the
//! entries: `name#N`, `tags#N`, `category#N`, `model#N`, `width#N`,
//! `depth#N`, `height#N` in centimetres, `modelRotation#N`, `creator#N`,
//! `doorOrWindow#N`), the OBJ + MTL models and their textures, and the
//! library's licence (`LICENSE.TXT` or the `license` key). `make furniture`
//! installs Debian's `sweethome3d-furniture` package (about 820 models under
//! CC-BY 3.0 and CC0) there, unpacked; any other library in that layout
//! works too.
//!
//! Of every library only the entries that are a kind of furniture the
//! generator places ([`KINDS`], matched on the name), have an OBJ
//! model of at most [`MAX_TRIANGLES`] triangles and load are kept. Each
//! model is read with the scene loader (y up), turned by its
//! `modelRotation`, and every material painted one colour: its `Kd`, or the
//! mean colour of its texture ([`crate::format::mean_colour`]), as a
//! home-design application exports it. The catalog's content hash covers
//! exactly what a house can take from it, so a house records the catalog it
//! was furnished from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use rpf_core::{ContentHash, Stream};

use super::build::{Mtl, ObjBuilder};
use super::furniture::{Item, Kind};
use crate::error::SceneError;
use crate::format::{self, SceneFiles, SceneMeta, Split, Units, UpAxis};
use crate::mesh::Triangle;

/// Models with more triangles (after [`SNAP_M`]) are left out (house files
/// stay small and rendering fast).
pub const MAX_TRIANGLES: usize = 3000;

/// Faces of a placed model smaller than this (m^2) are left out.
pub const MIN_FACE_AREA: f32 = 1e-6;

/// The file that makes a directory a library.
pub const LIBRARY_FILE: &str = "PluginFurnitureCatalog.properties";

/// Where [`Catalog::shared`] looks unless `RPF_FURNITURE` names another
/// directory.
pub const DEFAULT_ROOT: &str = "datasets/furniture";

/// The kinds of furniture a catalog model may stand for, and the words of
/// its name or tags that say so (checked in this order: the first kind
/// whose words the name holds, and none of whose excluded words, is
/// taken).
pub const KINDS: [(&str, &[&str], &[&str]); 16] = [
    ("nightstand", &["bedside", "nightstand", "night table"], &[]),
    (
        "bed",
        &["bed"],
        &["sofa bed", "bedroom", "bedspread", "flower bed"],
    ),
    ("wardrobe", &["wardrobe", "closet", "armoire"], &[]),
    (
        "bookshelf",
        &["bookcase", "bookshelf", "shelves"],
        &["upper", "cabinet"],
    ),
    ("armchair", &["armchair"], &[]),
    ("sofa", &["sofa", "couch"], &[]),
    ("coffee_table", &["coffee table"], &[]),
    ("round_table", &["round table"], &[]),
    ("desk", &["desk"], &["lamp"]),
    (
        "chair",
        &["chair", "stool"],
        &["wheelchair", "deck chair", "high chair", "child", "baby"],
    ),
    (
        "table",
        &["table"],
        &[
            "tablet",
            "tennis",
            "football",
            "pool",
            "lamp",
            "fan",
            "changing",
            "dressing",
            "children",
            "tablecloth",
        ],
    ),
    (
        "cabinet",
        &["cabinet", "drawers", "dresser", "sideboard", "chest"],
        &["upper", "sink", "high", "corner", "television", "freezer"],
    ),
    (
        "tv_stand",
        &["television cabinet", "tv stand", "tv unit"],
        &[],
    ),
    ("plant", &["plant"], &[]),
    ("fridge", &["fridge", "refrigerator"], &[]),
    ("bench", &["bench"], &["workbench", "abdominal", "piano"]),
];

/// One model of a catalog, ready to be placed.
#[derive(Clone, Debug)]
pub struct CatalogModel {
    /// The entry's id in its library (`id#N`, or the library and `N`).
    pub id: String,
    /// Its name (`name#N`).
    pub name: String,
    /// The kind of furniture it stands for (a name of [`KINDS`]).
    pub kind: &'static str,
    /// The library directory, relative to the catalog root.
    pub library: String,
    /// The model's author (`creator#N`).
    pub creator: String,
    /// The library's licence (its `license` key, or the first line of its
    /// `LICENSE.TXT`).
    pub licence: String,
    /// Width, depth and height in metres, as the entry gives them.
    pub size: [f32; 3],
    /// Triangles in item coordinates: x across the front in [-0.5, 0.5],
    /// y from back (-0.5) to front (0.5), z from 0 (floor) to 1 (top).
    triangles: Vec<([[f32; 3]; 3], u16)>,
    /// One sRGB colour per material.
    colours: Vec<[f32; 3]>,
}

impl CatalogModel {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
}

/// The usable models of a catalog directory.
#[derive(Clone, Debug)]
pub struct Catalog {
    root: PathBuf,
    models: Vec<CatalogModel>,
    by_kind: BTreeMap<&'static str, Vec<usize>>,
    hash: ContentHash,
    /// Entries left out, with the reason (for `rpf scenes furniture`).
    pub skipped: Vec<(String, String)>,
}

impl Catalog {
    /// Read every library under `root` (up to three directories deep).
    pub fn open(root: &Path) -> Result<Catalog, SceneError> {
        let mut libraries = Vec::new();
        find_libraries(root, 0, &mut libraries);
        libraries.sort();
        if libraries.is_empty() {
            return Err(SceneError::Catalog {
                path: root.to_path_buf(),
                message: format!(
                    "no furniture library (a directory with {LIBRARY_FILE}) here; `make furniture` installs one"
                ),
            });
        }
        let mut models = Vec::new();
        let mut skipped = Vec::new();
        let mut hasher = blake3::Hasher::new_derive_key("rpf furniture catalog v1");
        for lib in &libraries {
            read_library(root, lib, &mut models, &mut skipped, &mut hasher)?;
        }
        if models.is_empty() {
            return Err(SceneError::Catalog {
                path: root.to_path_buf(),
                message: format!(
                    "none of the {} entries of its libraries is a model the generator can place",
                    skipped.len()
                ),
            });
        }
        let mut by_kind: BTreeMap<&'static str, Vec<usize>> = BTreeMap::new();
        for (i, m) in models.iter().enumerate() {
            by_kind.entry(m.kind).or_default().push(i);
        }
        Ok(Catalog {
            root: root.to_path_buf(),
            models,
            by_kind,
            hash: ContentHash(*hasher.finalize().as_bytes()),
            skipped,
        })
    }

    /// The catalog at `RPF_FURNITURE` (default [`DEFAULT_ROOT`]), read once
    /// per process.
    pub fn shared() -> Result<Arc<Catalog>, SceneError> {
        static SHARED: OnceLock<Result<Arc<Catalog>, (PathBuf, String)>> = OnceLock::new();
        let root = || {
            std::env::var_os("RPF_FURNITURE")
                .map_or_else(|| PathBuf::from(DEFAULT_ROOT), PathBuf::from)
        };
        SHARED
            .get_or_init(|| {
                let root = root();
                Catalog::open(&root).map(Arc::new).map_err(|e| match e {
                    SceneError::Catalog { path, message } => (path, message),
                    other => (root, other.to_string()),
                })
            })
            .clone()
            .map_err(|(path, message)| SceneError::Catalog { path, message })
    }

    /// The directory it was read from.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// blake3 of everything a house can take from it (entries, model
    /// files, textures), in order.
    pub fn hash(&self) -> ContentHash {
        self.hash
    }

    /// The models, in library and entry order.
    pub fn models(&self) -> &[CatalogModel] {
        &self.models
    }

    /// Number of models of each kind.
    pub fn counts(&self) -> BTreeMap<&'static str, usize> {
        self.by_kind.iter().map(|(k, v)| (*k, v.len())).collect()
    }

    /// Whether it holds a model of `kind`.
    pub(crate) fn has(&self, kind: Kind) -> bool {
        self.by_kind.contains_key(kind.name())
    }

    /// Build a model of the item's kind, drawn from `rng`, fitted to its
    /// footprint (its width along the footprint's x, its depth along y,
    /// front towards +y) and given its entry's height, into the current
    /// object of `b`.
    pub(crate) fn build_item(&self, b: &mut ObjBuilder, rng: &mut Stream, it: &Item) {
        let Some(list) = self.by_kind.get(it.kind.name()) else {
            return;
        };
        let mi = list[rng.index(list.len())];
        let m = &self.models[mi];
        let mats: Vec<usize> = m
            .colours
            .iter()
            .enumerate()
            .map(|(k, kd)| {
                b.material(Mtl {
                    name: format!("real_{mi:04}_{k:02}"),
                    kd: *kd,
                    map_kd: None,
                })
            })
            .collect();
        let f = it.at;
        let height = m.size[2];
        for (v, mat) in &m.triangles {
            // At the OBJ writer's 0.1 mm; faces under a square millimetre
            // there are left out (they cannot be seen at 64x64 and the
            // loader refuses the ones that round to nothing).
            let w = v.map(|p| {
                let xy = f.local(p[0] * 2.0 * f.hx, p[1] * 2.0 * f.hy);
                [xy[0], xy[1], p[2] * height].map(|c| (c * 1e4).round() / 1e4)
            });
            if triangle_area(&w) < MIN_FACE_AREA {
                continue;
            }
            b.polygon(mats[*mat as usize], w.map(|p| (p, [0.0, 0.0])).to_vec());
        }
    }
}

/// The area of a triangle (the scene format's [`Triangle::area`]).
fn triangle_area(v: &[[f32; 3]; 3]) -> f32 {
    Triangle {
        v: *v,
        uv: [[0.0; 2]; 3],
        material: 0,
    }
    .area()
}

/// Directories holding [`LIBRARY_FILE`], relative to `root`.
fn find_libraries(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
    if dir.join(LIBRARY_FILE).is_file() {
        out.push(dir.to_path_buf());
        return;
    }
    if depth >= 3 {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            find_libraries(&p, depth + 1, out);
        }
    }
}

/// Java properties (ISO-8859-1, with `\u` and four hex digits for other
/// characters): keys to values.
pub fn parse_properties(text: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut logical = String::new();
    for raw in text.lines() {
        let line = raw.trim_start();
        if logical.is_empty() && (line.is_empty() || line.starts_with('#') || line.starts_with('!'))
        {
            continue;
        }
        // A line ending in an odd number of backslashes continues.
        let trailing = line.chars().rev().take_while(|&c| c == '\\').count();
        if trailing % 2 == 1 {
            logical.push_str(&line[..line.len() - 1]);
            continue;
        }
        logical.push_str(line);
        let (k, v) = split_key(&logical);
        out.insert(unescape(k), unescape(v.trim_start()));
        logical.clear();
    }
    out
}

/// Split a logical line at the first unescaped `=`, `:` or whitespace.
fn split_key(line: &str) -> (&str, &str) {
    let mut escaped = false;
    for (i, c) in line.char_indices() {
        if escaped {
            escaped = false;
            continue;
        }
        match c {
            '\\' => escaped = true,
            '=' | ':' => return (line[..i].trim_end(), &line[i + 1..]),
            c if c.is_whitespace() => {
                let rest = line[i..].trim_start();
                let rest = rest
                    .strip_prefix('=')
                    .or_else(|| rest.strip_prefix(':'))
                    .unwrap_or(rest);
                return (&line[..i], rest);
            }
            _ => {}
        }
    }
    (line, "")
}

fn unescape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('u') => {
                let hex: String = chars.by_ref().take(4).collect();
                match u32::from_str_radix(&hex, 16).ok().and_then(char::from_u32) {
                    Some(ch) => out.push(ch),
                    None => out.push_str(&hex),
                }
            }
            Some('n') => out.push('\n'),
            Some('t') => out.push('\t'),
            Some('r') => out.push('\r'),
            Some(other) => out.push(other),
            None => {}
        }
    }
    out
}

/// The kind of furniture an entry stands for, from its name (tags are too
/// loose: a cooker is tagged "table", a sleeping bag "bed").
pub fn kind_of(name: &str) -> Option<&'static str> {
    let name = name.to_lowercase();
    KINDS.iter().find_map(|(kind, words, not)| {
        let hit = words.iter().any(|w| name.contains(w));
        let excluded = not.iter().any(|w| name.contains(w));
        (hit && !excluded).then_some(*kind)
    })
}

fn catalog_error(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Catalog {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Read one library's usable entries.
fn read_library(
    root: &Path,
    lib: &Path,
    models: &mut Vec<CatalogModel>,
    skipped: &mut Vec<(String, String)>,
    hasher: &mut blake3::Hasher,
) -> Result<(), SceneError> {
    let props_path = lib.join(LIBRARY_FILE);
    let bytes =
        std::fs::read(&props_path).map_err(|e| catalog_error(&props_path, e.to_string()))?;
    // ISO-8859-1: every byte is the code point of the same value.
    let text: String = bytes.iter().map(|&b| char::from(b)).collect();
    let props = parse_properties(&text);
    let rel_lib = lib
        .strip_prefix(root)
        .unwrap_or(lib)
        .to_string_lossy()
        .replace('\\', "/");
    let licence = props.get("license").cloned().unwrap_or_else(|| {
        std::fs::read_to_string(lib.join("LICENSE.TXT"))
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| !l.trim().is_empty())
                    .map(|l| l.trim().to_string())
            })
            .unwrap_or_default()
    });
    let mut indices: Vec<u32> = props
        .keys()
        .filter_map(|k| k.strip_prefix("model#").and_then(|n| n.parse().ok()))
        .collect();
    indices.sort_unstable();
    for n in indices {
        let get = |k: &str| props.get(&format!("{k}#{n}")).cloned().unwrap_or_default();
        let id = match get("id") {
            s if s.is_empty() => format!("{rel_lib}#{n}"),
            s => s,
        };
        let name = get("name");
        let skip = |skipped: &mut Vec<(String, String)>, why: String| {
            skipped.push((format!("{rel_lib}: {name} ({id})"), why));
        };
        if get("doorOrWindow") == "true" {
            skip(skipped, "a door or window".into());
            continue;
        }
        let Some(kind) = kind_of(&name) else {
            skip(
                skipped,
                "not a kind of furniture the generator places".into(),
            );
            continue;
        };
        let dims: Option<Vec<f32>> = ["width", "depth", "height"]
            .iter()
            .map(|k| get(k).trim().parse::<f32>().ok().filter(|v| *v > 0.0))
            .collect();
        let Some(dims) = dims else {
            skip(skipped, "no positive width, depth and height".into());
            continue;
        };
        let model_rel = get("model").trim_start_matches('/').to_string();
        if !model_rel.to_lowercase().ends_with(".obj") {
            skip(skipped, format!("model {model_rel:?} is not an OBJ file"));
            continue;
        }
        let rotation = match get("modelRotation") {
            s if s.trim().is_empty() => None,
            s => {
                let v: Vec<f32> = s
                    .split_whitespace()
                    .filter_map(|t| t.parse().ok())
                    .collect();
                if v.len() != 9 {
                    skip(skipped, format!("modelRotation {s:?} is not nine numbers"));
                    continue;
                }
                Some([v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]])
            }
        };
        let model_path = lib.join(&model_rel);
        let loaded = match load_model(&model_path, rotation) {
            Ok(l) => l,
            Err(why) => {
                skip(skipped, why);
                continue;
            }
        };
        let (triangles, colours, files_hash) = loaded;
        let size = [dims[0] / 100.0, dims[1] / 100.0, dims[2] / 100.0];
        let triangles = simplify(&triangles, size);
        if triangles.len() > MAX_TRIANGLES {
            skip(
                skipped,
                format!("{} triangles (more than {MAX_TRIANGLES})", triangles.len()),
            );
            continue;
        }
        hasher.update(rel_lib.as_bytes());
        hasher.update(&[0]);
        hasher.update(id.as_bytes());
        hasher.update(&[0]);
        hasher.update(kind.as_bytes());
        hasher.update(&[0]);
        for v in size {
            hasher.update(&v.to_le_bytes());
        }
        for v in rotation.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]) {
            hasher.update(&v.to_le_bytes());
        }
        hasher.update(&files_hash.0);
        models.push(CatalogModel {
            id,
            name,
            kind,
            library: rel_lib.clone(),
            creator: get("creator"),
            licence: licence.clone(),
            size,
            triangles,
            colours,
        });
    }
    Ok(())
}

/// Vertices of a placed model are snapped to a grid of this pitch (m) at
/// its entry's size, and the faces that collapse are dropped: a pixel of a
/// 64x64 view with a 60 degree field is 1.6 cm wide at 1 m, so the detail
/// lost is not seen, and the triangles the renderer draws per view fall
/// several-fold.
pub const SNAP_M: f32 = 0.03;

/// Snap the vertices of a normalised model (item coordinates, entry size
/// `size` in metres) to [`SNAP_M`] and drop the faces left without area and
/// the repeats, keeping the first of each in order.
fn simplify(tris: &[([[f32; 3]; 3], u16)], size: [f32; 3]) -> Vec<([[f32; 3]; 3], u16)> {
    let steps = size.map(|s| (s / SNAP_M).max(1.0));
    let key = |p: [f32; 3]| -> [i32; 3] {
        [
            ((p[0] + 0.5) * steps[0]).round() as i32,
            ((p[1] + 0.5) * steps[1]).round() as i32,
            (p[2] * steps[2]).round() as i32,
        ]
    };
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for (v, m) in tris {
        let k = v.map(key);
        if k[0] == k[1] || k[1] == k[2] || k[0] == k[2] {
            continue;
        }
        let mut sorted = k;
        sorted.sort_unstable();
        if !seen.insert((sorted, *m)) {
            continue;
        }
        let p = k.map(|q| {
            [
                q[0] as f32 / steps[0] - 0.5,
                q[1] as f32 / steps[1] - 0.5,
                q[2] as f32 / steps[2],
            ]
        });
        if triangle_area(&p) > 0.0 {
            out.push((p, *m));
        }
    }
    out
}

type Loaded = (Vec<([[f32; 3]; 3], u16)>, Vec<[f32; 3]>, ContentHash);

/// Load a model (its directory as a scene, y up) into item coordinates.
fn load_model(path: &Path, rotation: Option<[f32; 9]>) -> Result<Loaded, String> {
    let dir = path.parent().ok_or("the model has no directory")?;
    let file = path
        .file_name()
        .ok_or("the model has no file name")?
        .to_string_lossy()
        .to_string();
    let mut files = SceneFiles::read_dir(dir).map_err(|e| e.to_string())?;
    // Only the model, its MTL files and images: other OBJ files of the
    // directory and licence pages do not enter the hash.
    files.files.retain(|k, _| {
        let l = k.to_lowercase();
        k == &file
            || l.ends_with(".mtl")
            || l.ends_with(".png")
            || l.ends_with(".jpg")
            || l.ends_with(".jpeg")
    });
    let meta = SceneMeta {
        format: format::FORMAT_VERSION,
        id: "model".into(),
        split: Split::Other,
        units: Units::Metres,
        up: UpAxis::Z,
        obj: file.clone(),
        double_sided: true,
        skip_degenerate: true,
        removable: Vec::new(),
        variants_of: None,
        spawn: None,
        floor: Vec::new(),
        lighting: Default::default(),
        generator: None,
    };
    let files_hash = files.content_hash();
    files.files.insert(
        format::SIDECAR.into(),
        toml::to_string(&meta)
            .map_err(|e| e.to_string())?
            .into_bytes(),
    );
    let scene = format::load_from(&files).map_err(|e| e.to_string())?;
    let colours: Vec<[f32; 3]> = scene
        .materials
        .iter()
        .map(
            |m| match m.texture.and_then(|t| scene.textures.get(t as usize)) {
                Some(t) => format::mean_colour(t),
                None => m.diffuse,
            },
        )
        .collect();
    if colours.len() > usize::from(u16::MAX) {
        return Err("too many materials".into());
    }
    let r = rotation.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    // Model space (y up, front +z) turned by modelRotation, then to item
    // space (z up, front +y): (x, y, z) -> (-x, z, y), a proper rotation.
    let to_item = |p: [f32; 3]| {
        let q = [
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2],
            r[3] * p[0] + r[4] * p[1] + r[5] * p[2],
            r[6] * p[0] + r[7] * p[1] + r[8] * p[2],
        ];
        [-q[0], q[2], q[1]]
    };
    let mut tris: Vec<([[f32; 3]; 3], u16)> = scene
        .triangles
        .iter()
        .map(|t| (t.v.map(to_item), t.material as u16))
        .collect();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (v, _) in &tris {
        for p in v {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    if ext.iter().any(|e| e.is_nan() || *e <= 1e-4) {
        return Err(format!("a flat or empty model (extent {ext:?})"));
    }
    for (v, _) in &mut tris {
        for p in v.iter_mut() {
            *p = [
                (p[0] - lo[0]) / ext[0] - 0.5,
                (p[1] - lo[1]) / ext[1] - 0.5,
                (p[2] - lo[2]) / ext[2],
            ];
        }
    }
    Ok((tris, colours, files_hash))
}
