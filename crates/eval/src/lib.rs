//! Evaluation for rpf: frozen episode manifests replayed by any policy,
//! every policy of the paper's comparison (the expert, open loop, visual
//! servoing, 3D reconstruction, RPF and its variants; [`policies`]),
//! metrics with bootstrap confidence intervals, and reports (tables, plots,
//! trajectory pictures).
//!
//! Policies implement the policy layer of `rpf-sim`
//! ([`rpf_sim::policy::Policy`]) and run through its one closed loop; the
//! `testing` feature adds a small closed-loop bed for tests and
//! benchmarks ([`testing`]).

pub mod error;
pub mod freeze;
pub mod manifest;
pub mod policies;
pub mod report;
pub mod resolve;
pub mod run;
#[cfg(feature = "testing")]
pub mod testing;

pub use error::EvalError;
pub use manifest::EvalManifest;
pub use policies::{
    PolicyName, ReconstructConfig, ReconstructPolicy, RpfActor, RpfPolicy, ServoingConfig,
    ServoingPolicy,
};
