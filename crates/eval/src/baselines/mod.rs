//! The paper's classical baselines (section 4.2), and the local features
//! and camera geometry they share:
//!
//! - [`features`]: FAST-9 corners with BRIEF descriptors from `imageproc`,
//!   exhaustive Hamming matching;
//! - [`geometry`]: the robot camera's projection and a 3-DoF pose solver
//!   (two-point RANSAC, Gauss-Newton refinement).
//!
//! Everything is deterministic: all randomness comes from fixed
//! [`rpf_core::Stream`]s, matching is exhaustive with index tie-breaks, and
//! nothing iterates a hash map into a result.

pub mod features;
pub mod geometry;
