//! Errors of the shard format; each names the file concerned, last.

use std::path::PathBuf;

/// Errors from reading or writing shards and manifests.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// Parquet encoding or decoding failed, or a shard is malformed.
    #[error("bad shard: {message}: {}", path.display())]
    Parquet {
        /// What is wrong.
        message: String,
        /// The shard file.
        path: PathBuf,
    },
    /// Records do not fit the schema.
    #[error("episode data does not fit the shard schema: {0}")]
    Schema(String),
    /// A file could not be read or written, or does not have its
    /// recorded content hash.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
    /// A manifest is invalid.
    #[error("invalid {what}: {message}: {}", path.display())]
    Invalid {
        /// What kind of file.
        what: &'static str,
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// A manifest's recorded datagen config lacks what a reader needs, or
    /// holds it in another form.
    #[error("dataset {dataset}: {message}")]
    Config {
        /// Dataset name (the manifest's).
        dataset: String,
        /// What is missing or wrong.
        message: String,
    },
}
