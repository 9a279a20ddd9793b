//! The files of a scene, in memory or in a directory, and the paths
//! written inside them.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use crate::error::SceneError;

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
    pub(super) fn read(&self, rel: &str) -> Result<Option<Vec<u8>>, SceneError> {
        Ok(self.files.get(rel).cloned())
    }

    /// The path shown in messages for the file `rel`.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.label.join(rel)
    }

    /// Total size in bytes.
    pub fn total_bytes(&self) -> usize {
        self.files.values().map(Vec::len).sum()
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

/// Normalise a path written inside a scene file (relative to `base_dir`,
/// itself relative to the scene directory) to a `/`-separated path relative
/// to the scene directory; `None` if it is absolute or leaves the scene.
pub(super) fn resolve_rel(base_dir: &str, written: &str) -> Option<String> {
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

pub(super) fn parent_rel(rel: &str) -> &str {
    rel.rfind('/').map(|i| &rel[..i]).unwrap_or("")
}
