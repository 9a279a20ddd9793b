//! Training data for rpf: rollouts of a behaviour policy with expert labels,
//! written as content-addressed Parquet shards listed by dataset manifests.

pub mod config;
pub mod error;
pub mod manifest;
pub mod policy;
pub mod rollout;
pub mod run;
pub mod shard;

pub use error::DatagenError;
pub use shard::{EpisodeRecord, ShardReader};
