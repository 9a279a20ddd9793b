//! Finding (or regenerating) the scenes of a manifest and checking them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use rpf_scenes::{Scene, format, house, load_scene};

use crate::error::EvalError;
use crate::manifest::{EvalManifest, SceneEntry};

/// Find a manifest scene in the directory it was frozen from (user scenes)
/// or under `root/<split>/<id>/`, or regenerate it from its generator seed
/// when it is not on disk (writing it there), and check its content hash.
/// A scene whose hash differs is refused, naming it.
pub fn resolve_scene(
    entry: &SceneEntry,
    root: &Path,
    manifest_path: &Path,
) -> Result<Scene, EvalError> {
    let under_root: PathBuf = root.join(entry.split.as_str()).join(&entry.id);
    let dir = match &entry.dir {
        Some(d) if d.is_dir() => d.clone(),
        _ => under_root,
    };
    let mismatch = |found: String| EvalError::SceneMismatch {
        scene: entry.id.clone(),
        expected: entry.hash.to_hex(),
        found,
        path: manifest_path.to_path_buf(),
    };
    if dir.is_dir() {
        let scene = load_scene(&dir)?;
        if scene.content_hash != entry.hash {
            return Err(mismatch(scene.content_hash.to_hex()));
        }
        return Ok(scene);
    }
    let Some(g) = &entry.generator else {
        return Err(EvalError::Invalid {
            what: "eval manifest",
            message: format!(
                "scene {:?} is not in {}{} and has no generator seed to rebuild it from",
                entry.id,
                dir.display(),
                entry
                    .dir
                    .as_ref()
                    .map(|d| format!(" nor in {}", d.display()))
                    .unwrap_or_default()
            ),
            path: manifest_path.to_path_buf(),
        });
    };
    if g.name != house::GENERATOR_NAME || g.version != house::GENERATOR_VERSION {
        return Err(mismatch(format!(
            "(cannot regenerate: made by {} version {}, this build has {} version {})",
            g.name,
            g.version,
            house::GENERATOR_NAME,
            house::GENERATOR_VERSION
        )));
    }
    let files = house::generate_house_with(&entry.id, entry.split, g.seed, g.size, g.style)?;
    let hash = files.content_hash();
    if hash != entry.hash {
        return Err(mismatch(hash.to_hex()));
    }
    if !files.write_new_to(&dir)? {
        // Another writer (a thread of this process, or another process)
        // placed the scene first: check what it placed.
        let scene = load_scene(&dir)?;
        if scene.content_hash != entry.hash {
            return Err(mismatch(scene.content_hash.to_hex()));
        }
        return Ok(scene);
    }
    let mut scene = format::load_from(&files)?;
    scene.dir = Some(dir);
    Ok(scene)
}

/// All scenes of a manifest by id, checked.
pub fn resolve_all(
    m: &EvalManifest,
    root: &Path,
    manifest_path: &Path,
) -> Result<BTreeMap<String, Scene>, EvalError> {
    let scenes: Vec<Scene> = m
        .scenes
        .par_iter()
        .map(|e| resolve_scene(e, root, manifest_path))
        .collect::<Result<_, _>>()?;
    Ok(scenes.into_iter().map(|s| (s.meta.id.clone(), s)).collect())
}
