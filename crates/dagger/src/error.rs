//! Errors of a DAgger run.

use std::path::PathBuf;

/// Why a DAgger run failed.
#[derive(Debug, thiserror::Error)]
pub enum DaggerError {
    /// The DAgger config is unreadable or invalid.
    #[error("invalid DAgger config {}: {message}", path.display())]
    Config {
        /// The config file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The DAgger config's values do not make a run.
    #[error("invalid DAgger config: {0}")]
    Invalid(String),
    /// A round's training failed.
    #[error("round {round}: training into {}", run.display())]
    Train {
        /// The round.
        round: u32,
        /// Its run directory.
        run: PathBuf,
        /// Why.
        #[source]
        source: Box<rpf_train::TrainError>,
    },
    /// A round's roll-outs failed.
    #[error("round {round}: roll-outs of {}", policy.display())]
    Rollouts {
        /// The round.
        round: u32,
        /// The model rolled out.
        policy: PathBuf,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A round finished without a model to roll out in the next one.
    #[error("round {round} left no model in {}", run.display())]
    NoModel {
        /// The round.
        round: u32,
        /// Its run directory.
        run: PathBuf,
    },
    /// A model could not be loaded, validated on the selection suites or
    /// run over the data for the feature cache.
    #[error("model {}", model.display())]
    Model {
        /// The model directory.
        model: PathBuf,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A dataset manifest could not be read, combined or written.
    #[error(transparent)]
    Shards(#[from] rpf_shards::ShardError),
    /// A file could not be written.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
}
