//! Writing a scene's files to a directory.

use std::path::Path;

use super::SceneFiles;
use crate::error::SceneError;

impl SceneFiles {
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
}
