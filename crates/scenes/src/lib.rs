//! Indoor scenes for rpf: the on-disk scene format (OBJ + MTL + textures + a
//! sidecar), procedural houses, world variants, a CPU renderer and the
//! navigation grid.

pub mod error;
pub mod format;
pub mod house;
pub mod mesh;
pub mod nav;
pub mod render;

pub use error::SceneError;
pub use format::{SceneFiles, SceneMeta, Split, content_hash, load_scene};
pub use mesh::{Aabb, Material, ObjectMask, Scene, SceneObject, Texture, Triangle};
pub use nav::{NavConfig, NavGrid};
pub use render::{Camera, Frame, RenderBenchResult, Renderer, bench_render};
