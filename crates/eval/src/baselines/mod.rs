//! The paper's classical baselines (section 4.2):
//!
//! - [`ServoingPolicy`]: visual servoing: virtually execute each action,
//!   take the one whose predicted view best matches the current target
//!   reference image by local features; advance the target by ground-truth
//!   proximity ([`servoing`]).
//! - [`ReconstructPolicy`]: 3D reconstruction and localisation: a sparse
//!   map from dense, high-resolution demonstration views with known poses;
//!   localise each view by feature matching and a 3-DoF RANSAC pose solver;
//!   plan over free space around the reference path; rotate left when lost
//!   ([`reconstruct`]).
//!
//! Both use FAST-9 corners with BRIEF descriptors from `imageproc`
//! ([`features`]) and are deterministic: all randomness comes from fixed
//! [`rpf_core::Stream`]s, matching is exhaustive with index tie-breaks, and
//! nothing iterates a hash map into a result.

pub mod features;
pub mod geometry;
pub mod reconstruct;
pub mod servoing;
#[doc(hidden)]
pub mod testing;

pub use reconstruct::{ReconstructConfig, ReconstructPolicy};
pub use servoing::{ServoingConfig, ServoingPolicy};
