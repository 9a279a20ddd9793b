//! Hashes of the format: the content hash of a scene's files and the
//! world-change key of its objects.

use std::path::Path;

use rpf_core::ContentHash;

use super::SceneFiles;
use crate::error::SceneError;

impl SceneFiles {
    /// Content hash of these files (equal to [`content_hash`] of the
    /// directory they are written to).
    pub fn content_hash(&self) -> ContentHash {
        hash_entries(self.files.iter().map(|(k, v)| (k.as_str(), v.as_slice())))
    }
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

/// The world-change key of an object: u in [0, 1) from the scene id and the
/// object name (blake3, derived key "rpf world variant v1").
pub fn object_u(scene_id: &str, object: &str) -> f64 {
    let mut h = blake3::Hasher::new_derive_key("rpf world variant v1");
    h.update(&(scene_id.len() as u64).to_le_bytes());
    h.update(scene_id.as_bytes());
    h.update(object.as_bytes());
    ContentHash(*h.finalize().as_bytes()).unit_f64()
}
