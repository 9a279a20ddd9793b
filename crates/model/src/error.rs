//! Errors of the model crate.

use std::path::PathBuf;

/// Errors from building, feeding, saving or loading a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The model configuration is inconsistent.
    #[error("invalid model config: {0}")]
    Config(String),
    /// A batch does not match its declared dimensions or holds values out of range.
    #[error("invalid batch: {0}")]
    Batch(String),
    /// A batch was made for another image resolution than the model's.
    #[error("batch images are {got_h}x{got_w} but the model expects {want_h}x{want_w}")]
    Resolution {
        /// Height of the batch's images.
        got_h: usize,
        /// Width of the batch's images.
        got_w: usize,
        /// Height the model was configured for.
        want_h: usize,
        /// Width the model was configured for.
        want_w: usize,
    },
    /// An unknown variant name.
    #[error("unknown model variant {0:?} (expected one of: {1})")]
    UnknownVariant(String, String),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
    /// The burn record could not be encoded or decoded or does not fit the model.
    #[error("model record: {message}: {}", path.display())]
    Record {
        /// What went wrong.
        message: String,
        /// The weights file concerned.
        path: PathBuf,
    },
    /// The model card could not be parsed or written.
    #[error("model card: {message}: {}", path.display())]
    Card {
        /// What went wrong.
        message: String,
        /// The card file concerned.
        path: PathBuf,
    },
    /// The loaded weights do not have the content hash recorded in the card.
    #[error("weights hash mismatch: card says {expected}, weights have {found}: {}", path.display())]
    WeightsMismatch {
        /// Hash recorded in the card.
        expected: rpf_core::ContentHash,
        /// Hash of the loaded weights.
        found: rpf_core::ContentHash,
        /// The weights file concerned.
        path: PathBuf,
    },
    /// A feature cache file is unreadable, corrupted or of another phi.
    #[error("feature cache: {message}: {}", path.display())]
    Features {
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// Reading tensor data back to the host failed.
    #[error("tensor data: {0}")]
    Data(String),
}
