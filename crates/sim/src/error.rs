//! Errors of the simulation crate. Every variant that concerns a world
//! names its scene (id and world variant r), last.

/// Errors from simulation, the expert, episode sampling and metrics.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// An action code outside 0..4.
    #[error("invalid action code {code}: expected 0 stay, 1 left, 2 right or 3 forward")]
    BadAction {
        /// The code read.
        code: u8,
    },
    /// A noise factor outside [0, 1).
    #[error("invalid noise factor {n}: expected a finite value in [0, 1)")]
    BadNoise {
        /// The factor given.
        n: f64,
    },
    /// No navigable cell lies within the goal radius of a goal.
    #[error(
        "goal ({x:.3}, {y:.3}) has no navigable cell within its goal region: scene {scene} at r = {r}"
    )]
    GoalNotNavigable {
        /// Goal x (m).
        x: f64,
        /// Goal y (m).
        y: f64,
        /// Scene id.
        scene: String,
        /// World variant.
        r: f64,
    },
    /// A pose from which the goal cannot be reached.
    #[error(
        "goal ({gx:.3}, {gy:.3}) is unreachable from ({x:.3}, {y:.3}): scene {scene} at r = {r}"
    )]
    Unreachable {
        /// Start x (m).
        x: f64,
        /// Start y (m).
        y: f64,
        /// Goal x (m).
        gx: f64,
        /// Goal y (m).
        gy: f64,
        /// Scene id.
        scene: String,
        /// World variant.
        r: f64,
    },
    /// A cost or distance field used with a world it was not computed on.
    #[error(
        "field computed on another world (expected {expected} states or cells, found {found}): scene {scene} at r = {r}"
    )]
    FieldMismatch {
        /// Size the world expects.
        expected: usize,
        /// Size of the field.
        found: usize,
        /// Scene id.
        scene: String,
        /// World variant.
        r: f64,
    },
    /// An episode's parameters are invalid.
    #[error("invalid episode configuration: {message}: scene {scene}")]
    BadConfig {
        /// What is wrong.
        message: String,
        /// Scene id.
        scene: String,
    },
    /// An episode belongs to another scene or world than the one given.
    #[error(
        "episode of scene {episode_scene} (hash {episode_hash}) run in scene {scene} (hash {hash})"
    )]
    WrongScene {
        /// Scene id recorded in the episode.
        episode_scene: String,
        /// Scene hash recorded in the episode.
        episode_hash: String,
        /// Hash of the world given.
        hash: String,
        /// Scene id of the world given.
        scene: String,
    },
    /// No episode satisfying the configuration was found.
    #[error(
        "no episode found after {attempts} attempts (seed {seed}): {reason}: scene {scene}, whose navigable area is {navigable_m2:.1} m^2 (`rpf scenes info` and `rpf scenes map` show where it is)"
    )]
    SamplingFailed {
        /// Goals tried.
        attempts: u32,
        /// The episode seed.
        seed: u64,
        /// Why the last attempt failed.
        reason: String,
        /// Scene id.
        scene: String,
        /// Navigable area of the demonstration world (m^2).
        navigable_m2: f64,
    },
    /// A metric that would not be a finite number.
    #[error("metric undefined: {message}: scene {scene}")]
    Metric {
        /// What is wrong.
        message: String,
        /// Scene id (empty for aggregates over several scenes).
        scene: String,
    },
    /// A scene could not be generated or loaded.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
}
