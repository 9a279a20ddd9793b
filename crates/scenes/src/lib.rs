//! Indoor scenes for rpf: the on-disk scene format (OBJ + MTL + textures + a
//! sidecar), procedural houses, world variants, a CPU renderer and the
//! navigation grid.
//!
//! # Cargo features
//!
//! - `testing` (off by default): the `testing` module: scenes assembled in
//!   code for tests and benchmarks (a scene builder, procedural textures, a
//!   synthetic house and random free poses). It is not part of the scene
//!   pipeline; this crate's own tests and examples turn it on through a
//!   dev-dependency on the crate itself.

pub mod bench;
pub mod diagnose;
pub mod error;
pub mod format;
pub mod house;
pub mod init;
pub mod mesh;
pub mod nav;
pub mod render;
#[cfg(feature = "testing")]
pub mod testing;

pub use diagnose::{Diagnosis, diagnose, diagnose_grid};
pub use error::SceneError;
pub use format::{SceneFiles, SceneMeta, Split, content_hash, load_scene};
pub use mesh::{Aabb, Material, ObjectMask, Scene, SceneObject, Texture, Triangle};
pub use nav::{NavConfig, NavGrid};
pub use render::{Camera, Frame, RenderBenchResult, Renderer, bench_render};
