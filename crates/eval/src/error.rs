//! Errors of the eval crate; each names the file, scene or episode
//! concerned.

use std::path::PathBuf;

use rpf_sim::episode::Episode;
use rpf_sim::policy::RunError;

/// Errors from freezing, replaying or reporting evaluations.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written, or its content hash differs.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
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
    /// An episode names a scene or world variant that was not prepared.
    #[error("no world prepared for scene {scene:?} at r = {r}")]
    MissingWorld {
        /// Scene id.
        scene: String,
        /// World variant.
        r: f64,
    },
    /// An episode index outside a manifest.
    #[error("episode {index} is not in manifest {manifest} ({len} episodes)")]
    NoSuchEpisode {
        /// The index asked for.
        index: usize,
        /// Episodes in the manifest.
        len: usize,
        /// Manifest name.
        manifest: String,
    },
    /// A closed-loop run failed (the policy or the simulator).
    #[error("episode {index} (scene {scene}, seed {seed}): {source}")]
    Episode {
        /// Index of the episode in its manifest.
        index: usize,
        /// Scene id.
        scene: String,
        /// Episode seed.
        seed: u64,
        /// What failed.
        #[source]
        source: Box<RunError>,
    },
    /// A suite cannot be sampled on its houses.
    #[error("suite {suite}: {message}")]
    Freeze {
        /// Suite name.
        suite: String,
        /// What failed.
        message: String,
    },
    /// Options of a policy that cannot be used.
    #[error("policy {policy}: {message}")]
    Options {
        /// Policy name.
        policy: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A learned policy was named without a saved model.
    #[error("policy {policy} needs --checkpoint DIR (a saved model directory)")]
    NeedsCheckpoint {
        /// Policy name.
        policy: &'static str,
    },
    /// A saved model is another variant than the policy name requires.
    #[error("policy {policy} needs that variant, but the model is {found}: {}", path.display())]
    WrongVariant {
        /// Policy name.
        policy: &'static str,
        /// The model's variant.
        found: &'static str,
        /// The model directory.
        path: PathBuf,
    },
    /// A saved model could not be loaded.
    #[error("model {}: {source}", path.display())]
    Model {
        /// The model directory.
        path: PathBuf,
        /// What failed.
        #[source]
        source: Box<rpf_model::ModelError>,
    },
    /// A baseline's internal step failed (a broken invariant).
    #[error("policy {policy}: {message}")]
    Policy {
        /// Policy or component name.
        policy: String,
        /// What failed.
        message: String,
    },
    /// A picture could not be encoded.
    #[error("cannot encode {what}: {message}: {}", path.display())]
    Encode {
        /// What was being encoded.
        what: &'static str,
        /// What failed.
        message: String,
        /// The file it was for.
        path: PathBuf,
    },
    /// The simulator failed.
    #[error(transparent)]
    Sim(#[from] rpf_sim::error::SimError),
    /// A scene could not be loaded or generated.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
    /// A results key could not be computed.
    #[error(transparent)]
    Hash(#[from] rpf_core::HashError),
}

impl EvalError {
    /// The error of a closed-loop run of episode `index`.
    pub fn run(index: usize, episode: &Episode, source: impl Into<RunError>) -> Self {
        EvalError::Episode {
            index,
            scene: episode.scene_id.clone(),
            seed: episode.seed,
            source: Box::new(source.into()),
        }
    }
}
