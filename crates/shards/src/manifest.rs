//! Dataset manifests: which shards make a dataset, by content key.
//!
//! `manifests/datasets/<name>.json` lists every shard of a dataset with its
//! key (what determines its content), the blake3 hash of the file's bytes,
//! its row count and the scenes it was made from. Shard files live at
//! `<dataset dir>/shards/<key>.parquet`; the manifest never records absolute
//! paths or times, so it is identical whichever machine made the shards.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rpf_core::{ContentHash, ImageSize};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::ShardError;

/// Manifest format version.
pub const MANIFEST_FORMAT: u32 = 1;

/// A scene a shard was made from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub struct SceneRef {
    /// Scene id.
    pub id: String,
    /// Scene content hash.
    pub hash: ContentHash,
}

/// One shard of a dataset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardEntry {
    /// Position of the shard in the dataset.
    pub index: u32,
    /// Content key: blake3 of everything that determines the shard.
    pub key: ContentHash,
    /// blake3 of the shard file's bytes.
    pub file_hash: ContentHash,
    /// Episodes in the shard.
    pub rows: u64,
    /// Size of the file in bytes.
    pub bytes: u64,
    /// Scenes the episodes come from.
    pub scenes: Vec<SceneRef>,
    /// The dataset whose directory holds the shard file, when it is not the
    /// manifest's own: the shards of an aggregate manifest
    /// ([`DatasetManifest::aggregate`]) stay where their datasets made
    /// them. Absent (and left out of the JSON) for a dataset's own shards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
}

impl ShardEntry {
    /// The dataset whose directory holds the shard, for a manifest named
    /// `manifest_name`.
    pub fn dataset_name<'a>(&'a self, manifest_name: &'a str) -> &'a str {
        self.dataset.as_deref().unwrap_or(manifest_name)
    }
}

/// A dataset manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetManifest {
    /// Manifest format version.
    pub format: u32,
    /// Dataset name.
    pub name: String,
    /// blake3 of the canonical resolved config.
    pub config_hash: ContentHash,
    /// The resolved config.
    pub config: serde_json::Value,
    /// Shards in index order.
    pub shards: Vec<ShardEntry>,
}

impl DatasetManifest {
    /// Total episodes.
    pub fn rows(&self) -> u64 {
        self.shards.iter().map(|s| s.rows).sum()
    }

    /// Hash of the manifest's canonical JSON (what a training run records).
    pub fn hash(&self) -> ContentHash {
        ContentHash::of_bytes(&self.to_json())
    }

    /// Canonical pretty JSON with a trailing newline.
    pub fn to_json(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self)
            .expect("a manifest serialises to JSON: strings, numbers, hashes and a JSON value");
        v.push(b'\n');
        v
    }

    /// One manifest over the shards of several datasets (DAgger's rounds
    /// trained together): every shard of `parts`, in order, renumbered,
    /// each naming the dataset directory that holds it. The config records
    /// the parts (name, config hash, manifest hash) and their common
    /// camera; the parts must share the image size.
    pub fn aggregate(name: &str, parts: &[DatasetManifest]) -> Result<Self, ShardError> {
        let first = parts.first().ok_or_else(|| ShardError::Config {
            dataset: name.to_string(),
            message: "an aggregate of no datasets".into(),
        })?;
        let size = first.image_size()?;
        let mut shards = Vec::new();
        let mut listed = Vec::new();
        for part in parts {
            let other = part.image_size()?;
            if other != size {
                return Err(ShardError::Config {
                    dataset: name.to_string(),
                    message: format!(
                        "{} has {other} images, {} has {size}",
                        part.name, first.name
                    ),
                });
            }
            for entry in &part.shards {
                let dataset = entry.dataset_name(&part.name).to_string();
                shards.push(ShardEntry {
                    index: u32::try_from(shards.len()).expect("fewer than 2^32 shards"),
                    dataset: Some(dataset),
                    ..entry.clone()
                });
            }
            listed.push(serde_json::json!({
                "name": part.name,
                "config_hash": part.config_hash,
                "manifest_hash": part.hash(),
            }));
        }
        let camera = first.config.get("camera").cloned().unwrap_or_default();
        let config = serde_json::json!({ "aggregate": listed, "camera": camera });
        let canonical = serde_json::to_vec(&config).expect("JSON values serialise");
        Ok(Self {
            format: MANIFEST_FORMAT,
            name: name.to_string(),
            config_hash: ContentHash::of_bytes(&canonical),
            config,
            shards,
        })
    }

    /// A section of the datagen config recorded in the manifest (e.g.
    /// `camera`), read as `T`; an error names the dataset when the section
    /// is absent or has another form.
    pub fn config_section<T: DeserializeOwned>(&self, key: &str) -> Result<T, ShardError> {
        let err = |message: String| ShardError::Config {
            dataset: self.name.clone(),
            message,
        };
        let value = self
            .config
            .get(key)
            .ok_or_else(|| err(format!("its config records no `{key}`")))?;
        T::deserialize(value).map_err(|e| err(format!("its config's `{key}`: {e}")))
    }

    /// The size of the dataset's images: the camera's `width` and `height`
    /// in the recorded datagen config (`config.camera`).
    pub fn image_size(&self) -> Result<ImageSize, ShardError> {
        /// The part of a datagen camera that fixes the image size.
        #[derive(Deserialize)]
        struct CameraSize {
            width: u32,
            height: u32,
        }
        let c: CameraSize = self.config_section("camera")?;
        Ok(ImageSize::new(c.width, c.height))
    }

    /// Read a manifest.
    pub fn read(path: &Path) -> Result<Self, ShardError> {
        let bytes = rpf_core::fsio::read(path)?;
        let m: DatasetManifest =
            serde_json::from_slice(&bytes).map_err(|e| ShardError::Invalid {
                what: "dataset manifest",
                message: e.to_string(),
                path: path.to_path_buf(),
            })?;
        if m.format != MANIFEST_FORMAT {
            return Err(ShardError::Invalid {
                what: "dataset manifest",
                message: format!(
                    "format {} is not supported (expected {MANIFEST_FORMAT})",
                    m.format
                ),
                path: path.to_path_buf(),
            });
        }
        let mut seen = BTreeMap::new();
        for s in &m.shards {
            if let Some(prev) = seen.insert(s.index, s.key) {
                return Err(ShardError::Invalid {
                    what: "dataset manifest",
                    message: format!(
                        "shard index {} appears twice ({} and {})",
                        s.index,
                        prev.short(12),
                        s.key.short(12)
                    ),
                    path: path.to_path_buf(),
                });
            }
        }
        Ok(m)
    }

    /// Write atomically.
    pub fn write(&self, path: &Path) -> Result<(), ShardError> {
        rpf_core::fsio::atomic_write(path, &self.to_json())?;
        Ok(())
    }
}

/// Path of a shard file inside a dataset directory.
pub fn shard_path(dataset_dir: &Path, key: &ContentHash) -> PathBuf {
    dataset_dir
        .join("shards")
        .join(format!("{}.parquet", key.to_hex()))
}

/// Result of checking one shard against its manifest entry.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ShardStatus {
    /// Present, hash and row count match.
    Ok,
    /// No file at the shard's path.
    Missing,
    /// The file's bytes do not hash to the recorded value.
    HashMismatch {
        /// Hash of the file on disk.
        found: ContentHash,
    },
    /// The file cannot be read as a shard or has the wrong row count.
    Unreadable(String),
}

/// Check one shard file against its entry: content hash first, then that
/// the footer reads and the row count matches.
pub fn check_shard(dataset_dir: &Path, entry: &ShardEntry) -> ShardStatus {
    let path = shard_path(dataset_dir, &entry.key);
    if !path.is_file() {
        return ShardStatus::Missing;
    }
    match rpf_core::fsio::hash_file(&path) {
        Err(e) => ShardStatus::Unreadable(e.to_string()),
        Ok(h) if h != entry.file_hash => ShardStatus::HashMismatch { found: h },
        Ok(_) => match crate::shard::ShardReader::open(&path) {
            Err(e) => ShardStatus::Unreadable(e.to_string()),
            Ok(r) if r.rows != entry.rows => {
                ShardStatus::Unreadable(format!("{} rows, manifest says {}", r.rows, entry.rows))
            }
            Ok(_) => ShardStatus::Ok,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(config: serde_json::Value) -> DatasetManifest {
        DatasetManifest {
            format: MANIFEST_FORMAT,
            name: "tiny".into(),
            config_hash: ContentHash::of_bytes(b"config"),
            config,
            shards: Vec::new(),
        }
    }

    #[test]
    fn the_image_size_is_read_from_the_recorded_camera() {
        let m = manifest(serde_json::json!({
            "camera": {"width": 48, "height": 32, "hfov_deg": 60.0}
        }));
        assert_eq!(m.image_size().unwrap(), ImageSize::new(48, 32));
        for config in [
            serde_json::json!({"seed": 1}),
            serde_json::json!({"camera": {"width": 48}}),
        ] {
            let e = manifest(config).image_size().unwrap_err().to_string();
            assert!(e.contains("dataset tiny") && e.contains("camera"), "{e}");
        }
    }
}
