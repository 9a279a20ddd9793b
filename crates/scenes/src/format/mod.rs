//! The on-disk scene format: a directory with an OBJ file, its MTL file(s),
//! texture images and a `scene.toml` sidecar.
//!
//! The module is split by concern: the sidecar's types and checks
//! (`sidecar`), the files of a scene in memory and on disk (`files`,
//! `write`), content hashes (`hash`), and loading (`load`), which reads the
//! OBJ and MTL files (`obj`), materials and textures (`materials`) and the
//! triangles of the objects (`geometry`). Everything public is re-exported
//! here.

mod files;
mod flatten;
mod geometry;
mod hash;
mod load;
mod materials;
mod obj;
mod sidecar;
mod write;

pub use files::{SceneFiles, list_files};
pub use flatten::{mean_colour, with_mean_colours};
pub use geometry::MIN_TRIANGLE_AREA;
pub use hash::{content_hash, object_u};
pub use load::{load_from, load_scene};
pub use sidecar::{
    FORMAT_VERSION, GeneratorInfo, HouseSize, HouseStyle, Lighting, SIDECAR, SceneMeta,
    SpawnRegion, Split, Units, UpAxis, glob_match, read_meta,
};
