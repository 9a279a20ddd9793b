//! Errors of the train crate; each names the file concerned, last.

use std::path::PathBuf;

/// Errors from configuring, running, checkpointing or resuming training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// A file could not be read or written, or does not have its recorded
    /// content hash.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
    /// A record could not be serialised (e.g. a path that is not UTF-8);
    /// nothing was written.
    #[error("cannot write {what}: {message}: {}", path.display())]
    Serialise {
        /// What kind of record.
        what: &'static str,
        /// What went wrong.
        message: String,
        /// The file it was for.
        path: PathBuf,
    },
    /// A config, run record, checkpoint or metrics file is invalid or does
    /// not fit the run.
    #[error("invalid {what}: {message}: {}", path.display())]
    Invalid {
        /// What kind of file.
        what: &'static str,
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// A shard could not be read, or does not match its manifest entry.
    #[error("shard {index} of dataset {dataset}: {source}")]
    Shard {
        /// Dataset name.
        dataset: String,
        /// Index of the shard in the manifest.
        index: u32,
        /// What went wrong (names the shard file); boxed to keep every
        /// result small.
        #[source]
        source: Box<rpf_shards::ShardError>,
    },
    /// A dataset manifest could not be read.
    #[error(transparent)]
    Manifest(rpf_shards::ShardError),
    /// The dataset's images do not have the model's size.
    #[error(
        "dataset {dataset}: {source} (set model.image_width and model.image_height to the \
         dataset's camera): {}",
        path.display()
    )]
    Resolution {
        /// Dataset name.
        dataset: String,
        /// The model's size and the dataset's.
        #[source]
        source: rpf_core::SizeMismatch,
        /// The dataset manifest (or shard) concerned.
        path: PathBuf,
    },
    /// The loss became NaN or infinite; nothing was written for this step.
    #[error(
        "training stopped at step {step}: the loss is {value} (not finite); {}; {}",
        last_finite.map_or("no finite loss before it".to_string(), |(s, l)| format!("last finite loss {l} at step {s}")),
        checkpoint.map_or("no checkpoint was written".to_string(), |s| format!("the last checkpoint (step {s}) is intact")),
    )]
    NonFinite {
        /// The step whose loss is not finite.
        step: u64,
        /// The loss value.
        value: f64,
        /// The last finite loss and its step.
        last_finite: Option<(u64, f64)>,
        /// Step of the last checkpoint on disk.
        checkpoint: Option<u64>,
    },
    /// An update produced non-finite weights; no checkpoint was written.
    #[error(
        "training stopped at step {step}: the updated weights hold NaN or infinite values; {}",
        checkpoint.map_or("no checkpoint was written".to_string(), |s| format!("the last checkpoint (step {s}) is intact")),
    )]
    NonFiniteWeights {
        /// The step whose update produced them.
        step: u64,
        /// Step of the last checkpoint on disk.
        checkpoint: Option<u64>,
    },
    /// The model failed (batch, record, shapes).
    #[error("model: {0}")]
    Model(#[from] rpf_model::ModelError),
    /// A saved model could not be used.
    #[error("model {}: {source}", path.display())]
    SavedModel {
        /// What went wrong.
        #[source]
        source: rpf_model::ModelError,
        /// The model directory.
        path: PathBuf,
    },
    /// Closed-loop validation failed.
    #[error("closed-loop validation: {0}")]
    Eval(#[from] rpf_eval::EvalError),
    /// The background reader stopped unexpectedly.
    #[error("the shard reader thread stopped: {0}")]
    Reader(String),
}

pub(crate) fn io_err<'a>(
    op: &'static str,
    path: &'a std::path::Path,
) -> impl FnOnce(std::io::Error) -> TrainError + 'a {
    move |source| TrainError::Io(rpf_core::fsio::io_error(op, path)(source))
}

pub(crate) fn serialise_err<'a>(
    what: &'static str,
    path: &'a std::path::Path,
) -> impl FnOnce(serde_json::Error) -> TrainError + 'a {
    move |e| TrainError::Serialise {
        what,
        message: e.to_string(),
        path: path.to_path_buf(),
    }
}
