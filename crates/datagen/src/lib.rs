//! Training data for rpf: rollouts of a behaviour policy with expert labels,
//! written as content-addressed Parquet shards listed by dataset manifests
//! (the format of `rpf-shards`, which train reads without depending on
//! this crate).

pub mod bench;
pub mod config;
pub mod error;
pub mod policy;
pub mod rollout;
pub mod run;
pub mod stats;

pub use error::{DatagenError, HouseFailure};
