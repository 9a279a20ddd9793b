//! Evaluation for rpf: frozen episode manifests replayed by any policy, the
//! paper's baselines, metrics with bootstrap confidence intervals, and
//! reports (tables, plots, trajectory pictures).

pub mod baselines;
pub mod error;
pub mod freeze;
pub mod learned;
pub mod manifest;
pub mod policies;
pub mod policy;
pub mod report;
pub mod run;
pub mod scenes;

pub use baselines::{ReconstructConfig, ReconstructPolicy, ServoingConfig, ServoingPolicy};
pub use error::EvalError;
pub use learned::RpfPolicy;
pub use manifest::EvalManifest;
pub use policy::{Actor, EpisodeContext, EvalPolicy, Memory, StepObs, WorldView};
