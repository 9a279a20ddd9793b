//! The learned half of rpf: the Robust Path Following network of Kumar et
//! al. (NeurIPS 2018, section 3) in burn, with homing feature synthesis and
//! the paper's comparison variants.
//!
//! See `README.md` beside this crate for the architecture, the tensor shapes
//! and the variants. In short:
//!
//! - [`ModelConfig`] and [`Variant`] say what to build; [`RpfModel::new`]
//!   builds it with deterministic weights from `config.seed`.
//! - [`EpisodeBatch`] is the host-side batch the trainer fills;
//!   [`RpfModel::prepare`] turns it into [`BatchTensors`].
//! - [`RpfModel::forward`] is the teacher-forced training forward over whole
//!   episodes and [`RpfModel::loss`] the imitation loss and accuracy
//!   (`rpf-train` steps an optimizer on it; [`adam`] is the paper's).
//! - [`Controller`] is the step-wise closed-loop API: one observation per
//!   call, carrying (h, eta) from one to the next; it gives the same outputs
//!   as the batched forward.
//! - [`RpfModel::save`] / [`RpfModel::load`] write and read burn records
//!   with a [`ModelCard`].
//! - [`bench_training`] measures training throughput.

mod average;
mod batch;
mod bench;
mod config;
mod error;
mod features;
mod init;
pub mod kernels;
mod model;
mod step;
mod store;
pub mod synthetic;
mod train;

pub use batch::{
    BatchTensors, EpisodeBatch, FEEDBACK_DIM, ImageKey, MemoryBatch, NUM_ACTIONS, POSITION_SCALE_M,
    PathSpec, pose_features,
};
pub use bench::{BenchOptions, BenchPreset, BenchReport, PhaseTimes, bench_training};
pub use config::{MemoryPoses, ModelConfig, Variant};
pub use error::ModelError;
pub use features::{FeatureCache, image_key};
pub use model::{
    Encoder, ForwardOutput, LossOutput, Mlp, NearestNeighbour, PHI_CHUNK_BYTES, Phi, Policy,
    RpfModel, Synthesis, read_weights,
};
pub use step::{Controller, StepOutput};
pub use store::{CARD_FILE, CARD_FORMAT, ModelCard, WEIGHTS_FILE};
pub use train::adam;

/// The burn API this crate is written against, re-exported so that users
/// name the same types (`Device`, `Tensor`, optimizers).
pub use burn;
