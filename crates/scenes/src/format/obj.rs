//! Reading the OBJ file and the MTL files it names (through `tobj`), with
//! errors that name the file and, where known, the line.

use std::cell::RefCell;
use std::collections::{BTreeSet, HashMap};
use std::io::{BufRead, Cursor, Read};
use std::path::{Path, PathBuf};

use super::files::{parent_rel, resolve_rel};
use super::{SIDECAR, SceneFiles, SceneMeta};
use crate::error::SceneError;

/// The OBJ file of a scene.
pub(super) struct ObjFile {
    /// Path shown in messages.
    pub path: PathBuf,
    /// Directory of the OBJ file, relative to the scene directory.
    pub dir: String,
    /// Content.
    pub bytes: Vec<u8>,
}

/// What `tobj` read: the models, the materials of all MTL files, and for
/// each material the directory (relative to the scene) of its MTL file.
pub(super) struct ParsedObj {
    pub models: Vec<tobj::Model>,
    pub materials: Vec<tobj::Material>,
    pub material_dir: HashMap<String, String>,
}

/// Find and read the OBJ file named by the sidecar.
pub(super) fn read_obj(src: &SceneFiles, meta: &SceneMeta) -> Result<ObjFile, SceneError> {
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
    Ok(ObjFile {
        path: obj_path,
        dir: parent_rel(&obj_rel).to_string(),
        bytes: obj_bytes,
    })
}

/// Parse the OBJ file and its MTL files, and check that every material it
/// uses is defined.
pub(super) fn parse_obj(src: &SceneFiles, obj: &ObjFile) -> Result<ParsedObj, SceneError> {
    let used_materials = used_materials(&obj.bytes);
    let mtl = MtlReader {
        src,
        obj,
        error: RefCell::new(None),
        material_dir: RefCell::new(HashMap::new()),
    };
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let mut reader = LineCounter {
        inner: Cursor::new(obj.bytes.as_slice()),
        lines: 0,
    };
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj_buf(&mut reader, &options, |p: &Path| mtl.load(p))
    }))
    .map_err(|_| SceneError::MalformedObj {
        message: "the OBJ parser failed on this file".into(),
        line: None,
        path: obj.path.clone(),
    })?;
    if let Some(e) = mtl.error.into_inner() {
        return Err(e);
    }
    let (models, materials) = loaded.map_err(|e| obj_error(e, reader.lines, &obj.path))?;
    let materials = materials.map_err(|e| SceneError::MalformedMtl {
        message: e.to_string(),
        path: obj.path.clone(),
    })?;
    check_used_materials(&used_materials, &materials, &obj.path)?;
    Ok(ParsedObj {
        models,
        materials,
        material_dir: mtl.material_dir.into_inner(),
    })
}

/// Material names used by the OBJ, with their lines, to report unknown ones.
fn used_materials(obj_bytes: &[u8]) -> Vec<(usize, String)> {
    let obj_text = String::from_utf8_lossy(obj_bytes);
    let mut used_materials: Vec<(usize, String)> = Vec::new();
    for (i, line) in obj_text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix("usemtl")
            && rest.starts_with(char::is_whitespace)
        {
            used_materials.push((i + 1, rest.trim().to_string()));
        }
    }
    used_materials
}

/// Refuse a material used by the OBJ that no MTL file defines.
fn check_used_materials(
    used_materials: &[(usize, String)],
    materials: &[tobj::Material],
    obj_path: &Path,
) -> Result<(), SceneError> {
    let known: BTreeSet<&str> = materials.iter().map(|m| m.name.as_str()).collect();
    if let Some((line, name)) = used_materials
        .iter()
        .find(|(_, n)| !known.contains(n.as_str()))
    {
        return Err(SceneError::MalformedObj {
            message: format!("material {name:?} is not defined in any MTL file named by mtllib"),
            line: Some(*line),
            path: obj_path.to_path_buf(),
        });
    }
    Ok(())
}

/// The error of a failed OBJ parse; parse errors get the line reached.
fn obj_error(e: tobj::LoadError, lines: usize, obj_path: &Path) -> SceneError {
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
        | L::InvalidPolygon => Some(lines.max(1)),
        _ => None,
    };
    SceneError::MalformedObj {
        message: e.to_string(),
        line,
        path: obj_path.to_path_buf(),
    }
}

/// Loads the MTL files named by `mtllib` from the scene's files for `tobj`,
/// keeping the first error (with its file) and the directory of each
/// material's MTL file (texture paths are relative to it).
struct MtlReader<'a> {
    src: &'a SceneFiles,
    obj: &'a ObjFile,
    error: RefCell<Option<SceneError>>,
    material_dir: RefCell<HashMap<String, String>>,
}

impl MtlReader<'_> {
    fn record(&self, e: SceneError) {
        let mut slot = self.error.borrow_mut();
        if slot.is_none() {
            *slot = Some(e);
        }
    }

    fn load(&self, p: &Path) -> tobj::MTLLoadResult {
        let (src, obj_path) = (self.src, &self.obj.path);
        let written = p.to_string_lossy();
        let Some(rel) = resolve_rel(&self.obj.dir, &written) else {
            self.record(SceneError::MalformedObj {
                message: format!("mtllib path {written:?} leaves the scene directory"),
                line: None,
                path: obj_path.clone(),
            });
            return Err(tobj::LoadError::OpenFileFailed);
        };
        let bytes = match src.read(&rel) {
            Ok(Some(b)) => b,
            Ok(None) => {
                self.record(SceneError::MissingFile {
                    what: format!("MTL file (mtllib {written:?} in {})", obj_path.display()),
                    path: src.path(&rel),
                });
                return Err(tobj::LoadError::OpenFileFailed);
            }
            Err(e) => {
                self.record(e);
                return Err(tobj::LoadError::ReadError);
            }
        };
        if let Err(message) = check_mtl(&bytes) {
            self.record(SceneError::MalformedMtl {
                message,
                path: src.path(&rel),
            });
            return Err(tobj::LoadError::MaterialParseError);
        }
        match tobj::load_mtl_buf(&mut Cursor::new(bytes)) {
            Ok((mats, map)) => {
                let mut dirs = self.material_dir.borrow_mut();
                for m in &mats {
                    dirs.insert(m.name.clone(), parent_rel(&rel).to_string());
                }
                Ok((mats, map))
            }
            Err(e) => {
                self.record(SceneError::MalformedMtl {
                    message: e.to_string(),
                    path: src.path(&rel),
                });
                Err(e)
            }
        }
    }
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
