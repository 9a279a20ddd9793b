//! Writing a scene's files to a directory.

use std::path::{Path, PathBuf};

use super::SceneFiles;
use crate::error::SceneError;

/// A path beside `dir` unique to this process and call (threads included),
/// its parent created.
fn sibling(dir: &Path) -> Result<PathBuf, SceneError> {
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(SceneError::io("creating directory", parent))?;
    let name = dir.file_name().unwrap_or("scene".as_ref());
    Ok(rpf_core::fsio::temp_path(&parent.join(name), name))
}

impl SceneFiles {
    /// Write the files into a fresh temporary sibling of `dir` and return it.
    fn write_temporary(&self, dir: &Path) -> Result<PathBuf, SceneError> {
        let tmp = sibling(dir)?;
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
        Ok(tmp)
    }

    /// Write the scene to `dir`, replacing any previous content as a whole:
    /// the files are written to a temporary sibling directory, which is then
    /// renamed into place, so a reader never sees a half-written scene.
    pub fn write_to(&self, dir: &Path) -> Result<(), SceneError> {
        let tmp = self.write_temporary(dir)?;
        let old = sibling(dir)?;
        if dir.exists() {
            std::fs::rename(dir, &old).map_err(SceneError::io("moving old scene aside", dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(SceneError::io("renaming scene into place", dir))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(SceneError::io("removing old scene", &old))?;
        }
        Ok(())
    }

    /// Write the scene to `dir` unless a scene is already there, never
    /// moving an existing one: for writers that may race to place the same
    /// scene (threads or processes regenerating a manifest's scenes). The
    /// scene appears whole or not at all. Returns `false` when another writer
    /// placed `dir` first; its content is the caller's to check.
    pub fn write_new_to(&self, dir: &Path) -> Result<bool, SceneError> {
        let tmp = self.write_temporary(dir)?;
        match std::fs::rename(&tmp, dir) {
            Ok(()) => Ok(true),
            Err(_) if dir.is_dir() => {
                std::fs::remove_dir_all(&tmp)
                    .map_err(SceneError::io("removing temporary directory", &tmp))?;
                Ok(false)
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                Err(SceneError::io("renaming scene into place", dir)(e))
            }
        }
    }
}
