//! Evaluation for rpf: frozen episode manifests replayed by any policy, the
//! paper's baselines, metrics with bootstrap confidence intervals, and
//! reports (tables, plots, trajectory pictures).

pub mod baselines;
pub mod error;
pub mod policy;

pub use baselines::{ReconstructConfig, ReconstructPolicy, ServoingConfig, ServoingPolicy};
pub use error::EvalError;
pub use policy::{Actor, EpisodeContext, EvalPolicy, Memory, StepObs, WorldView};
