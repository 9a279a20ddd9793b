//! Errors of the datagen crate; each names the file concerned, last.

use std::path::PathBuf;

/// Errors from making, reading or checking datasets.
#[derive(Debug, thiserror::Error)]
pub enum DatagenError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// A file could not be read or written, or does not have its
    /// recorded content hash.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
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
    /// A house changed on disk while its shards were being made.
    #[error(
        "scene {id} changed on disk while the dataset was being made (content hash {found}, planned with {expected}): {}",
        path.display()
    )]
    SceneChanged {
        /// Scene id.
        id: String,
        /// The content hash the shards were planned with.
        expected: rpf_core::ContentHash,
        /// The content hash of the scene loaded to make them.
        found: rpf_core::ContentHash,
        /// The scene directory.
        path: PathBuf,
    },
    /// A shard or manifest could not be read or written.
    #[error(transparent)]
    Shard(#[from] rpf_shards::ShardError),
    /// A scene could not be loaded.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
}
