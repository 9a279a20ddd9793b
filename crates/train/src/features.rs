//! The feature cache of a frozen-phi run (`[features]` in the config):
//! phi's features of every image of the training shards, one file per
//! shard at `<cache>/<phi hash>/<shard file hash>.features` (the format is
//! [`rpf_model::FeatureCache`]'s). A file is made once, atomically, the
//! first time a run with that phi reads the shard, and reused by every
//! later run, round or resume with the same phi; its checksum and phi are
//! checked when it is read.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use rpf_core::ContentHash;
use rpf_model::{FeatureCache, RpfModel};
use rpf_shards::{DatasetManifest, ShardEntry};

use crate::data::{DatasetSource, read_shard};
use crate::error::TrainError;

/// Extension of feature files.
pub const FEATURES_EXT: &str = "features";

/// The feature file of a shard for the phi hashed `phi`.
pub fn feature_path(cache: &Path, phi: ContentHash, shard: &ShardEntry) -> PathBuf {
    cache
        .join(phi.to_hex())
        .join(format!("{}.{FEATURES_EXT}", shard.file_hash.to_hex()))
}

/// What [`load_features`] did with one shard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardFeatures {
    /// Shards done so far (this one included).
    pub done: usize,
    /// Shards of the manifest.
    pub total: usize,
    /// Its file was computed now (false: read from the cache).
    pub computed: bool,
}

/// The features of every image of `manifest`'s shards under phi of
/// `model`: each shard's feature file read, or computed from the shard and
/// written. `on_shard` is called after each shard.
pub fn load_features(
    model: &RpfModel,
    manifest: &DatasetManifest,
    source: &DatasetSource,
    cache: &Path,
    stop: &AtomicBool,
    on_shard: &mut dyn FnMut(ShardFeatures),
) -> Result<FeatureCache, TrainError> {
    let phi = model.phi_hash()?;
    let dim = model.config().feature_dim;
    let mut all = FeatureCache::new(phi, dim);
    let total = manifest.shards.len();
    for (i, entry) in manifest.shards.iter().enumerate() {
        let path = feature_path(cache, phi, entry);
        let computed = !path.is_file();
        let shard = if computed {
            let (name, dir) = source.locate(entry);
            let records = read_shard(&dir, name, entry, source.image, stop)?;
            let mut images = Vec::new();
            for r in &records {
                images.extend_from_slice(&r.ref_images);
                images.extend_from_slice(&r.obs_images);
            }
            let mut shard = FeatureCache::new(phi, dim);
            model.fill_cache(&mut shard, &images)?;
            shard.write_file(&path)?;
            shard
        } else {
            FeatureCache::read_file(&path, phi, dim)?
        };
        all.merge(&shard)?;
        on_shard(ShardFeatures {
            done: i + 1,
            total,
            computed,
        });
    }
    Ok(all)
}
