//! The paper's classical baselines (section 4.2):
//!
//! - [`ServoingPolicy`]: visual servoing: virtually execute each action,
//!   take the one whose predicted view best matches the current target
//!   reference image by local features; advance the target by ground-truth
//!   proximity ([`servoing`]).
//!
//! It uses FAST-9 corners with BRIEF descriptors from `imageproc`
//! ([`features`]) and is deterministic: all randomness comes from fixed
//! [`rpf_core::Stream`]s, matching is exhaustive with index tie-breaks, and
//! nothing iterates a hash map into a result. [`geometry`] holds the robot
//! camera's projection and a 3-DoF pose solver.

pub mod features;
pub mod geometry;
pub mod servoing;

pub use servoing::{ServoingConfig, ServoingPolicy};
