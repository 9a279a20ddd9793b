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
    /// A file on disk does not match its manifest entry.
    #[error("content hash mismatch: expected {expected}, found {found}: {}", path.display())]
    HashMismatch {
        /// Expected hash.
        expected: String,
        /// Hash found.
        found: String,
        /// The file concerned.
        path: PathBuf,
    },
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
}

impl From<rpf_core::fsio::FsError> for ShardError {
    fn from(e: rpf_core::fsio::FsError) -> Self {
        match e {
            rpf_core::fsio::FsError::Io(e) => ShardError::Io(e),
            rpf_core::fsio::FsError::HashMismatch {
                path,
                expected,
                found,
            } => ShardError::HashMismatch {
                expected: expected.to_hex(),
                found: found.to_hex(),
                path,
            },
        }
    }
}
