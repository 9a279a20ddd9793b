//! Errors of the eval crate; each names the file or scene concerned.

use std::path::PathBuf;

/// Errors from freezing, replaying or reporting evaluations.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// A manifest or results file is malformed.
    #[error("invalid {what}: {message}: {}", path.display())]
    Invalid {
        /// What kind of file.
        what: &'static str,
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// A scene named by a manifest does not match its recorded hash.
    #[error("scene {scene:?} has content hash {found}, but the manifest was frozen with {expected}; refusing to replay {}", path.display())]
    SceneMismatch {
        /// Scene id.
        scene: String,
        /// Hash in the manifest.
        expected: String,
        /// Hash of the scene found or regenerated.
        found: String,
        /// The manifest.
        path: PathBuf,
    },
    /// A policy cannot run an episode.
    #[error("policy {policy}: {message}")]
    Policy {
        /// Policy name.
        policy: String,
        /// What failed.
        message: String,
    },
    /// The simulator failed.
    #[error(transparent)]
    Sim(#[from] rpf_sim::error::SimError),
    /// A scene could not be loaded or generated.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
}

impl From<rpf_core::fsio::FsError> for EvalError {
    fn from(e: rpf_core::fsio::FsError) -> Self {
        match e {
            rpf_core::fsio::FsError::Io(e) => EvalError::Io(e),
            rpf_core::fsio::FsError::HashMismatch {
                path,
                expected,
                found,
            } => EvalError::Invalid {
                what: "file",
                message: format!("content hash {found} differs from the recorded {expected}"),
                path,
            },
        }
    }
}
