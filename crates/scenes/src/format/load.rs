//! Loading a scene: sidecar, OBJ and MTL files, materials and textures,
//! triangles grouped into objects.

use std::path::Path;

use super::{SceneFiles, geometry, materials, obj, read_meta};
use crate::error::SceneError;
use crate::mesh::Scene;

/// Load a scene directory.
pub fn load_scene(dir: &Path) -> Result<Scene, SceneError> {
    let files = SceneFiles::read_dir(dir)?;
    let mut scene = load_from(&files)?;
    scene.dir = Some(dir.to_path_buf());
    Ok(scene)
}

/// Load a scene from its files (in memory).
pub fn load_from(src: &SceneFiles) -> Result<Scene, SceneError> {
    let meta = read_meta(src)?;
    let obj = obj::read_obj(src, &meta)?;
    let parsed = obj::parse_obj(src, &obj)?;
    let (mut materials, textures) =
        materials::load_materials(src, &obj.path, &parsed.materials, &parsed.material_dir)?;
    let objects = geometry::triangles_by_object(&meta, &obj.path, &parsed.models, &mut materials)?;
    geometry::check_objects(src, &meta, &obj.path, &objects)?;
    let (triangles, objects, bounds) = geometry::into_scene_objects(&meta, objects);
    Ok(Scene {
        content_hash: src.content_hash(),
        meta,
        dir: None,
        objects,
        materials,
        textures,
        triangles,
        bounds,
    })
}
