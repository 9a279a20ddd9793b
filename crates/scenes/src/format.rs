//! The on-disk scene format: a directory with an OBJ file, its MTL file(s),
//! texture images and a `scene.toml` sidecar.

use serde::{Deserialize, Serialize};

/// Name of the sidecar file in every scene directory.
pub const SIDECAR: &str = "scene.toml";

/// Current sidecar format version.
pub const FORMAT_VERSION: u32 = 1;

/// Dataset split of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training houses.
    Train,
    /// Validation houses.
    Val,
    /// Held-out test houses.
    Test,
    /// Scenes outside the three splits (hand-made, imported).
    Other,
}

impl Split {
    /// Lowercase name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
            Split::Other => "other",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            "other" => Ok(Split::Other),
            _ => Err(format!(
                "unknown split {s:?} (expected train, val, test or other)"
            )),
        }
    }
}

/// Length unit of the OBJ coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Units {
    /// Metres.
    #[default]
    #[serde(rename = "m")]
    Metres,
    /// Centimetres.
    #[serde(rename = "cm")]
    Centimetres,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetres,
    /// Inches.
    #[serde(rename = "in")]
    Inches,
    /// Feet.
    #[serde(rename = "ft")]
    Feet,
}

impl Units {
    /// Metres per unit.
    pub fn to_metres(&self) -> f32 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::Feet => 0.3048,
        }
    }
}

/// Which OBJ axis points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// OBJ z is up: coordinates are used as they are.
    #[default]
    Z,
    /// OBJ y is up (the default of Blender's OBJ exporter, "forward -Z, up
    /// Y"): OBJ (x, y, z) becomes world (x, -z, y).
    Y,
}

/// Axis-aligned rectangle on the floor where robots may be placed (world
/// coordinates, metres, after unit and axis conversion).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpawnRegion {
    /// Minimum (x, y).
    pub min: [f64; 2],
    /// Maximum (x, y).
    pub max: [f64; 2],
}

/// Size class of a procedurally generated house.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HouseSize {
    /// 3-8 rooms of 11-22 m^2.
    #[default]
    Standard,
    /// 8-12 rooms of 14-24 m^2 (long paths for the path-length sweep).
    Large,
}

impl HouseSize {
    /// Is this the default size?
    pub fn is_standard(&self) -> bool {
        *self == HouseSize::Standard
    }
}

/// How a procedurally generated scene was made, so that a fresh clone can
/// regenerate it from the seed and check it against a recorded hash.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GeneratorInfo {
    /// Generator name (`rpf-house`).
    pub name: String,
    /// Generator version; bumped whenever its output changes.
    pub version: u32,
    /// Seed of the house.
    pub seed: u64,
    /// Size class (omitted for standard houses).
    #[serde(default, skip_serializing_if = "HouseSize::is_standard")]
    pub size: HouseSize,
}

/// The `scene.toml` sidecar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneMeta {
    /// Sidecar format version ([`FORMAT_VERSION`]).
    pub format: u32,
    /// Scene id, unique within a dataset (e.g. `train-0003`).
    pub id: String,
    /// Dataset split.
    pub split: Split,
    /// Unit of the OBJ coordinates.
    #[serde(default)]
    pub units: Units,
    /// Up axis of the OBJ coordinates.
    #[serde(default)]
    pub up: UpAxis,
    /// OBJ file name, relative to the scene directory.
    #[serde(default = "default_obj")]
    pub obj: String,
    /// Render both sides of every face (for scenes with open surfaces such
    /// as single-sided walls); otherwise faces whose back is seen are culled.
    #[serde(default)]
    pub double_sided: bool,
    /// Drop zero-area triangles instead of refusing the scene.
    #[serde(default)]
    pub skip_degenerate: bool,
    /// Names of OBJ objects that are removable furniture (world changes).
    #[serde(default)]
    pub removable: Vec<String>,
    /// Where robots may be placed.
    pub spawn: SpawnRegion,
    /// Set for procedurally generated scenes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorInfo>,
}

fn default_obj() -> String {
    "scene.obj".to_string()
}

// ---------------------------------------------------------------------------
// Files of a scene, on disk or in memory.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::{BufRead, Cursor, Read};
use std::path::{Component, Path, PathBuf};

use rpf_core::ContentHash;

use crate::error::SceneError;
use crate::mesh::{Aabb, Material, Scene, SceneObject, Texture, Triangle};

/// The files of a scene in memory: relative path (`/`-separated) to bytes.
/// The procedural generator builds one of these; it can be loaded directly
/// or written to a directory.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SceneFiles {
    /// Relative path to content, sorted.
    pub files: BTreeMap<String, Vec<u8>>,
    /// Name shown in messages (e.g. the directory it will be written to).
    pub label: PathBuf,
}

impl SceneFiles {
    fn read(&self, rel: &str) -> Result<Option<Vec<u8>>, SceneError> {
        Ok(self.files.get(rel).cloned())
    }

    /// The path shown in messages for the file `rel`.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.label.join(rel)
    }

    /// Content hash of these files (equal to [`content_hash`] of the
    /// directory they are written to).
    pub fn content_hash(&self) -> ContentHash {
        hash_entries(self.files.iter().map(|(k, v)| (k.as_str(), v.as_slice())))
    }

    /// Total size in bytes.
    pub fn total_bytes(&self) -> usize {
        self.files.values().map(Vec::len).sum()
    }

    /// Write the scene to `dir`, replacing any previous content as a whole:
    /// the files are written to a temporary sibling directory, which is then
    /// renamed into place, so a reader never sees a half-written scene.
    pub fn write_to(&self, dir: &Path) -> Result<(), SceneError> {
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(SceneError::io("creating directory", parent))?;
        let name = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .map_err(SceneError::io("removing stale temporary directory", &tmp))?;
        }
        for (rel, bytes) in &self.files {
            let p = tmp.join(rel);
            if let Some(d) = p.parent() {
                std::fs::create_dir_all(d).map_err(SceneError::io("creating directory", d))?;
            }
            std::fs::write(&p, bytes).map_err(SceneError::io("writing", &p))?;
        }
        let old = parent.join(format!(".{name}.old-{}", std::process::id()));
        if dir.exists() {
            std::fs::rename(dir, &old).map_err(SceneError::io("moving old scene aside", dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(SceneError::io("renaming scene into place", dir))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(SceneError::io("removing old scene", &old))?;
        }
        Ok(())
    }

    /// Read every (non-hidden) file of a scene directory.
    pub fn read_dir(dir: &Path) -> Result<SceneFiles, SceneError> {
        let mut files = BTreeMap::new();
        for rel in list_files(dir)? {
            let p = dir.join(&rel);
            let bytes = std::fs::read(&p).map_err(SceneError::io("reading", &p))?;
            files.insert(rel, bytes);
        }
        Ok(SceneFiles {
            files,
            label: dir.to_path_buf(),
        })
    }
}

/// All regular, non-hidden files under `dir`, as sorted `/`-separated
/// relative paths. Names starting with `.` (including the temporary files
/// of atomic writes) are skipped.
pub fn list_files(dir: &Path) -> Result<Vec<String>, SceneError> {
    fn walk(base: &Path, rel: &str, out: &mut Vec<String>) -> Result<(), SceneError> {
        let here = if rel.is_empty() {
            base.to_path_buf()
        } else {
            base.join(rel)
        };
        let rd = std::fs::read_dir(&here).map_err(SceneError::io("listing directory", &here))?;
        for entry in rd {
            let entry = entry.map_err(SceneError::io("listing directory", &here))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue;
            }
            let child = if rel.is_empty() {
                name
            } else {
                format!("{rel}/{name}")
            };
            let meta = std::fs::metadata(base.join(&child))
                .map_err(SceneError::io("reading metadata", base.join(&child)))?;
            if meta.is_dir() {
                walk(base, &child, out)?;
            } else if meta.is_file() {
                out.push(child);
            }
        }
        Ok(())
    }
    if !dir.is_dir() {
        return Err(SceneError::MissingFile {
            what: "scene directory".into(),
            path: dir.to_path_buf(),
        });
    }
    let mut out = Vec::new();
    walk(dir, "", &mut out)?;
    out.sort();
    Ok(out)
}

fn hash_entries<'a>(entries: impl Iterator<Item = (&'a str, &'a [u8])>) -> ContentHash {
    let mut h = blake3::Hasher::new_derive_key("rpf scene content v1");
    for (rel, bytes) in entries {
        h.update(&(rel.len() as u64).to_le_bytes());
        h.update(rel.as_bytes());
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    }
    ContentHash(*h.finalize().as_bytes())
}

/// The content hash of a scene directory: blake3 (derived key "rpf scene
/// content v1") over, for every non-hidden regular file in sorted order of
/// its `/`-separated relative path, the path's length (u64 little-endian),
/// the path, the content's length and the content. It depends on nothing
/// but file names and bytes: not on timestamps, permissions or the order in
/// which the file system lists the files.
pub fn content_hash(dir: &Path) -> Result<ContentHash, SceneError> {
    Ok(SceneFiles::read_dir(dir)?.content_hash())
}

/// Read and check the sidecar of a scene.
pub fn read_meta(src: &SceneFiles) -> Result<SceneMeta, SceneError> {
    let path = src.path(SIDECAR);
    let bytes = src.read(SIDECAR)?.ok_or_else(|| SceneError::MissingFile {
        what: format!("scene sidecar ({SIDECAR})"),
        path: path.clone(),
    })?;
    let text = String::from_utf8(bytes).map_err(|_| SceneError::Sidecar {
        message: "not UTF-8 text".into(),
        path: path.clone(),
    })?;
    let meta: SceneMeta = toml::from_str(&text).map_err(|e| SceneError::Sidecar {
        message: e.message().to_string(),
        path: path.clone(),
    })?;
    let bad = |message: String| SceneError::Sidecar {
        message,
        path: path.clone(),
    };
    if meta.format != FORMAT_VERSION {
        return Err(bad(format!(
            "format version {} is not supported (this build reads version {FORMAT_VERSION})",
            meta.format
        )));
    }
    if meta.id.is_empty() || meta.id.contains(['/', '\\']) {
        return Err(bad(format!(
            "id {:?} must be non-empty and contain no slashes",
            meta.id
        )));
    }
    let s = meta.spawn;
    let finite = s.min.iter().chain(s.max.iter()).all(|v| v.is_finite());
    if !finite || s.min[0] >= s.max[0] || s.min[1] >= s.max[1] {
        return Err(bad(format!(
            "spawn region min {:?} max {:?} must be finite with min < max",
            s.min, s.max
        )));
    }
    let mut seen = BTreeSet::new();
    for name in &meta.removable {
        if !seen.insert(name) {
            return Err(bad(format!("removable object {name:?} is listed twice")));
        }
    }
    Ok(meta)
}

/// Load a scene directory.
pub fn load_scene(dir: &Path) -> Result<Scene, SceneError> {
    let files = SceneFiles::read_dir(dir)?;
    let mut scene = load_from(&files)?;
    scene.dir = Some(dir.to_path_buf());
    Ok(scene)
}

/// A reader that counts the lines consumed, to locate parse errors.
struct LineCounter<R> {
    inner: R,
    lines: usize,
}

impl<R: BufRead> Read for LineCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.lines += buf[..n].iter().filter(|&&b| b == b'\n').count();
        Ok(n)
    }
}

impl<R: BufRead> BufRead for LineCounter<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, amt: usize) {
        if let Ok(buf) = self.inner.fill_buf() {
            let n = amt.min(buf.len());
            self.lines += buf[..n].iter().filter(|&&b| b == b'\n').count();
        }
        self.inner.consume(amt);
    }
}

/// Normalise a path written inside a scene file (relative to `base_dir`,
/// itself relative to the scene directory) to a `/`-separated path relative
/// to the scene directory; `None` if it is absolute or leaves the scene.
fn resolve_rel(base_dir: &str, written: &str) -> Option<String> {
    let written = written.replace('\\', "/");
    let p = Path::new(&written);
    if p.is_absolute() {
        return None;
    }
    let mut parts: Vec<String> = base_dir
        .split('/')
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect();
    for c in p.components() {
        match c {
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::CurDir => {}
            Component::ParentDir => {
                parts.pop()?;
            }
            _ => return None,
        }
    }
    if parts.is_empty() {
        None
    } else {
        Some(parts.join("/"))
    }
}

fn parent_rel(rel: &str) -> &str {
    rel.rfind('/').map(|i| &rel[..i]).unwrap_or("")
}

/// The file name in a `map_Kd` statement: options (`-s 1 1 1 ...`) are
/// skipped by taking the last word when the value starts with `-`.
fn texture_file_name(value: &str) -> &str {
    let v = value.trim();
    if v.starts_with('-') {
        v.split_whitespace().last().unwrap_or(v)
    } else {
        v
    }
}

/// Checks of MTL statements that the OBJ parser does not report as errors:
/// colour statements must have three numbers.
fn check_mtl(bytes: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(bytes);
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() {
            let nums: Vec<&str> = words.collect();
            if nums.len() != 3 || nums.iter().any(|w| w.parse::<f32>().is_err()) {
                return Err(format!(
                    "line {}: {key} needs three numbers, found {:?}",
                    i + 1,
                    nums.join(" ")
                ));
            }
        }
    }
    Ok(())
}

/// The world-change key of an object: u in [0, 1) from the scene id and the
/// object name (blake3, derived key "rpf world variant v1").
pub fn object_u(scene_id: &str, object: &str) -> f64 {
    let mut h = blake3::Hasher::new_derive_key("rpf world variant v1");
    h.update(&(scene_id.len() as u64).to_le_bytes());
    h.update(scene_id.as_bytes());
    h.update(object.as_bytes());
    ContentHash(*h.finalize().as_bytes()).unit_f64()
}

/// Smallest triangle area (m^2) that is not considered degenerate.
pub const MIN_TRIANGLE_AREA: f32 = 1e-10;

/// Load a scene from its files (in memory).
pub fn load_from(src: &SceneFiles) -> Result<Scene, SceneError> {
    let meta = read_meta(src)?;
    let obj_rel = resolve_rel("", &meta.obj).ok_or_else(|| SceneError::Sidecar {
        message: format!(
            "obj path {:?} must be relative and inside the scene directory",
            meta.obj
        ),
        path: src.path(SIDECAR),
    })?;
    let obj_path = src.path(&obj_rel);
    let obj_bytes = src.read(&obj_rel)?.ok_or_else(|| SceneError::MissingFile {
        what: "OBJ file".into(),
        path: obj_path.clone(),
    })?;
    let obj_dir = parent_rel(&obj_rel).to_string();

    // Material names used by the OBJ, with their lines, to report unknown ones.
    let obj_text = String::from_utf8_lossy(&obj_bytes);
    let mut used_materials: Vec<(usize, String)> = Vec::new();
    for (i, line) in obj_text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix("usemtl")
            && rest.starts_with(char::is_whitespace)
        {
            used_materials.push((i + 1, rest.trim().to_string()));
        }
    }

    // Load through tobj, reading MTL files from the same source.
    let mtl_error: RefCell<Option<SceneError>> = RefCell::new(None);
    let material_dir: RefCell<HashMap<String, String>> = RefCell::new(HashMap::new());
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let mut reader = LineCounter {
        inner: Cursor::new(obj_bytes.as_slice()),
        lines: 0,
    };
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj_buf(&mut reader, &options, |p: &Path| {
            let written = p.to_string_lossy();
            let record = |e: SceneError| {
                let mut slot = mtl_error.borrow_mut();
                if slot.is_none() {
                    *slot = Some(e);
                }
            };
            let Some(rel) = resolve_rel(&obj_dir, &written) else {
                record(SceneError::MalformedObj {
                    message: format!("mtllib path {written:?} leaves the scene directory"),
                    line: None,
                    path: obj_path.clone(),
                });
                return Err(tobj::LoadError::OpenFileFailed);
            };
            let bytes = match src.read(&rel) {
                Ok(Some(b)) => b,
                Ok(None) => {
                    record(SceneError::MissingFile {
                        what: format!("MTL file (mtllib {written:?} in {})", obj_path.display()),
                        path: src.path(&rel),
                    });
                    return Err(tobj::LoadError::OpenFileFailed);
                }
                Err(e) => {
                    record(e);
                    return Err(tobj::LoadError::ReadError);
                }
            };
            if let Err(message) = check_mtl(&bytes) {
                record(SceneError::MalformedMtl {
                    message,
                    path: src.path(&rel),
                });
                return Err(tobj::LoadError::MaterialParseError);
            }
            match tobj::load_mtl_buf(&mut Cursor::new(bytes)) {
                Ok((mats, map)) => {
                    let mut dirs = material_dir.borrow_mut();
                    for m in &mats {
                        dirs.insert(m.name.clone(), parent_rel(&rel).to_string());
                    }
                    Ok((mats, map))
                }
                Err(e) => {
                    record(SceneError::MalformedMtl {
                        message: e.to_string(),
                        path: src.path(&rel),
                    });
                    Err(e)
                }
            }
        })
    }))
    .map_err(|_| SceneError::MalformedObj {
        message: "the OBJ parser failed on this file".into(),
        line: None,
        path: obj_path.clone(),
    })?;
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let (models, materials) = loaded.map_err(|e| {
        use tobj::LoadError as L;
        let line = match e {
            L::PositionParseError
            | L::NormalParseError
            | L::TexcoordParseError
            | L::FaceParseError
            | L::ColorParseError
            | L::MaterialParseError
            | L::UnrecognizedCharacter
            | L::InvalidObjectName
            | L::ScalingByZeroError
            | L::InvalidPolygon => Some(reader.lines.max(1)),
            _ => None,
        };
        SceneError::MalformedObj {
            message: e.to_string(),
            line,
            path: obj_path.clone(),
        }
    })?;
    let materials = materials.map_err(|e| SceneError::MalformedMtl {
        message: e.to_string(),
        path: obj_path.clone(),
    })?;

    let known: BTreeSet<&str> = materials.iter().map(|m| m.name.as_str()).collect();
    if let Some((line, name)) = used_materials
        .iter()
        .find(|(_, n)| !known.contains(n.as_str()))
    {
        return Err(SceneError::MalformedObj {
            message: format!("material {name:?} is not defined in any MTL file named by mtllib"),
            line: Some(*line),
            path: obj_path.clone(),
        });
    }

    // Materials and textures.
    let dirs = material_dir.into_inner();
    let mut out_materials = Vec::with_capacity(materials.len() + 1);
    let mut textures: Vec<Texture> = Vec::new();
    let mut texture_index: HashMap<String, u32> = HashMap::new();
    for m in &materials {
        let texture = match &m.diffuse_texture {
            None => None,
            Some(value) => {
                let base = dirs.get(&m.name).map(String::as_str).unwrap_or("");
                let written = texture_file_name(value);
                let rel = resolve_rel(base, written).ok_or_else(|| SceneError::Texture {
                    material: m.name.clone(),
                    message: format!("map_Kd path {written:?} leaves the scene directory"),
                    path: src.path(base),
                })?;
                if let Some(&i) = texture_index.get(&rel) {
                    Some(i)
                } else {
                    let tex_path = src.path(&rel);
                    let bytes = src.read(&rel)?.ok_or_else(|| SceneError::Texture {
                        material: m.name.clone(),
                        message: "file not found".into(),
                        path: tex_path.clone(),
                    })?;
                    let img = image::load_from_memory(&bytes).map_err(|e| SceneError::Texture {
                        material: m.name.clone(),
                        message: format!("cannot decode image: {e}"),
                        path: tex_path.clone(),
                    })?;
                    let rgb = img.to_rgb8();
                    if rgb.width() == 0 || rgb.height() == 0 {
                        return Err(SceneError::Texture {
                            material: m.name.clone(),
                            message: "image has no pixels".into(),
                            path: tex_path,
                        });
                    }
                    let i = textures.len() as u32;
                    textures.push(Texture {
                        name: rel.clone(),
                        width: rgb.width(),
                        height: rgb.height(),
                        rgb: rgb.into_raw(),
                    });
                    texture_index.insert(rel, i);
                    Some(i)
                }
            }
        };
        let d = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
        if d.iter().any(|c| !c.is_finite()) {
            return Err(SceneError::MalformedMtl {
                message: format!("material {:?} has a non-finite Kd", m.name),
                path: obj_path.clone(),
            });
        }
        out_materials.push(Material {
            name: m.name.clone(),
            diffuse: d.map(|c| c.clamp(0.0, 1.0)),
            texture,
        });
    }
    let default_material = out_materials.len() as u32;
    let mut need_default = false;

    // Geometry, grouped by object name in order of first appearance.
    let scale = meta.units.to_metres();
    let up = meta.up;
    let convert = |p: [f32; 3]| -> [f32; 3] {
        let p = [p[0] * scale, p[1] * scale, p[2] * scale];
        match up {
            UpAxis::Z => p,
            UpAxis::Y => [p[0], -p[2], p[1]],
        }
    };
    let mut order: Vec<String> = Vec::new();
    let mut per_object: HashMap<String, Vec<Triangle>> = HashMap::new();
    for model in &models {
        let mesh = &model.mesh;
        let name = if model.name.is_empty() {
            "unnamed_object".to_string()
        } else {
            model.name.clone()
        };
        let geometry_err = |message: String| SceneError::Geometry {
            object: name.clone(),
            message,
            path: obj_path.clone(),
        };
        if let Some(i) = mesh.positions.iter().position(|v| !v.is_finite()) {
            return Err(geometry_err(format!(
                "vertex {} has a non-finite coordinate",
                i / 3 + 1
            )));
        }
        if let Some(i) = mesh.texcoords.iter().position(|v| !v.is_finite()) {
            return Err(geometry_err(format!(
                "texture coordinate {} is not finite",
                i / 2 + 1
            )));
        }
        let material = match mesh.material_id {
            Some(id) if id < out_materials.len() => id as u32,
            _ => {
                need_default = true;
                default_material
            }
        };
        let has_uv = mesh.texcoords.len() / 2 >= mesh.positions.len() / 3;
        let list = per_object.entry(name.clone()).or_insert_with(|| {
            order.push(name.clone());
            Vec::new()
        });
        for (f, tri) in mesh.indices.chunks_exact(3).enumerate() {
            let mut t = Triangle {
                v: [[0.0; 3]; 3],
                uv: [[0.0; 2]; 3],
                material,
            };
            for k in 0..3 {
                let i = tri[k] as usize;
                t.v[k] = convert([
                    mesh.positions[3 * i],
                    mesh.positions[3 * i + 1],
                    mesh.positions[3 * i + 2],
                ]);
                if has_uv {
                    t.uv[k] = [mesh.texcoords[2 * i], mesh.texcoords[2 * i + 1]];
                }
            }
            if t.area() < MIN_TRIANGLE_AREA || !t.area().is_finite() {
                if meta.skip_degenerate {
                    continue;
                }
                return Err(geometry_err(format!(
                    "triangle {} has zero area (set skip_degenerate = true in {SIDECAR} to drop such triangles)",
                    f + 1
                )));
            }
            list.push(t);
        }
    }
    if need_default {
        out_materials.push(Material {
            name: "default".into(),
            diffuse: [0.8, 0.8, 0.8],
            texture: None,
        });
    }

    if per_object.values().all(Vec::is_empty) {
        return Err(SceneError::Empty { path: obj_path });
    }
    let removable: BTreeSet<&str> = meta.removable.iter().map(String::as_str).collect();
    let missing: Vec<String> = meta
        .removable
        .iter()
        .filter(|n| per_object.get(n.as_str()).is_none_or(|t| t.is_empty()))
        .cloned()
        .collect();
    if !missing.is_empty() {
        return Err(SceneError::MissingObjects {
            names: missing,
            path: src.path(SIDECAR),
        });
    }

    let mut triangles = Vec::new();
    let mut objects = Vec::new();
    let mut bounds = Aabb::EMPTY;
    for name in order {
        let tris = per_object.remove(&name).unwrap_or_default();
        if tris.is_empty() {
            continue;
        }
        let start = triangles.len() as u32;
        let mut ob = Aabb::EMPTY;
        for t in &tris {
            for v in t.v {
                ob.grow(v);
            }
        }
        triangles.extend(tris);
        bounds.union(&ob);
        objects.push(SceneObject {
            removable: removable.contains(name.as_str()),
            u: object_u(&meta.id, &name),
            name,
            triangles: start..triangles.len() as u32,
            bounds: ob,
        });
    }

    let content_hash = src.content_hash();

    Ok(Scene {
        meta,
        content_hash,
        dir: None,
        objects,
        materials: out_materials,
        textures,
        triangles,
        bounds,
    })
}
