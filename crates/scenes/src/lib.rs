//! Indoor scenes for rpf: the on-disk scene format (OBJ + MTL + textures + a
//! sidecar), procedural houses, world variants, a CPU renderer and the
//! navigation grid.

pub mod format;
pub mod mesh;
pub mod render;

pub use format::{SceneMeta, Split};
pub use mesh::{Aabb, Material, ObjectMask, Scene, SceneObject, Texture, Triangle};
pub use render::{Camera, Frame, RenderBenchResult, Renderer, bench_render};
