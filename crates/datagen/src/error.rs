//! Errors of the datagen crate; each names the file concerned, last.

use std::path::PathBuf;

/// Errors from making, reading or checking datasets.
#[derive(Debug, thiserror::Error)]
pub enum DatagenError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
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
    /// A config or manifest is invalid.
    #[error("invalid {what}: {message}: {}", path.display())]
    Invalid {
        /// What kind of file.
        what: &'static str,
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// An episode could not be made.
    #[error("episode {index} of shard {shard} in scene {scene:?}: {message}")]
    Episode {
        /// Scene id.
        scene: String,
        /// Shard index.
        shard: u32,
        /// Episode index in the shard.
        index: u32,
        /// What failed.
        message: String,
    },
    /// A shard or manifest could not be read or written.
    #[error(transparent)]
    Shard(#[from] rpf_shards::ShardError),
    /// A scene could not be loaded.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
}

impl From<rpf_core::fsio::FsError> for DatagenError {
    fn from(e: rpf_core::fsio::FsError) -> Self {
        match e {
            rpf_core::fsio::FsError::Io(e) => DatagenError::Io(e),
            rpf_core::fsio::FsError::HashMismatch {
                path,
                expected,
                found,
            } => DatagenError::HashMismatch {
                expected: expected.to_hex(),
                found: found.to_hex(),
                path,
            },
        }
    }
}
