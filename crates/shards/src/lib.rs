//! The training-data format of rpf: Parquet shards of episodes (one row per
//! episode, documented in `docs/FORMAT.md`) and the dataset manifests that
//! list them by content key. `rpf-datagen` writes it, `rpf-train` reads it;
//! neither depends on the other.

pub mod error;
pub mod manifest;
pub mod shard;

pub use error::ShardError;
pub use manifest::{DatasetManifest, SceneRef, ShardEntry, ShardStatus, shard_path};
pub use shard::{EpisodeRecord, ShardReader};
