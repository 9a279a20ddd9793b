//! Shared types of rpf.
//!
//! Everything here is small and dependency-light so that every other crate
//! can use it without pulling in rendering, data or learning code:
//!
//! - [`ContentHash`] and [`canonical_hash`]: blake3 content keys of files and
//!   of canonical serialisations (never paths or timestamps);
//! - [`rng::Stream`]: the project's seeded random number generator, whose
//!   output is fixed forever (xoshiro256** seeded through blake3), so that a
//!   seed written in a manifest replays the same numbers in any version;
//! - [`fsio`]: atomic file writes (temp file + rename) and hash-verified reads;
//! - [`Pose`]: a planar robot pose in metres and radians;
//! - [`ImageSize`]: the size of the robot's images.

pub mod fsio;
pub mod hash;
pub mod image;
pub mod pose;
pub mod rng;

pub use hash::{ContentHash, HashError, canonical_hash};
pub use image::{ImageSize, SizeMismatch};
pub use pose::{Pose, wrap_angle};
pub use rng::Stream;
