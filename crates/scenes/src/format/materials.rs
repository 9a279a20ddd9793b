//! The materials of a scene and the texture images they name.

use std::collections::HashMap;
use std::path::Path;

use super::SceneFiles;
use super::files::resolve_rel;
use crate::error::SceneError;
use crate::mesh::{Material, Texture};

/// Diffuse colour of materials without `Kd` and of the default material.
pub(super) const DEFAULT_DIFFUSE: [f32; 3] = [0.8, 0.8, 0.8];

/// Convert the MTL materials, in order, loading each texture once.
/// `material_dir` gives the directory of each material's MTL file.
pub(super) fn load_materials(
    src: &SceneFiles,
    obj_path: &Path,
    materials: &[tobj::Material],
    material_dir: &HashMap<String, String>,
) -> Result<(Vec<Material>, Vec<Texture>), SceneError> {
    let mut out_materials = Vec::with_capacity(materials.len() + 1);
    let mut textures = Textures::default();
    for m in materials {
        let texture = match &m.diffuse_texture {
            None => None,
            Some(value) => {
                let base = material_dir
                    .get(&m.name)
                    .expect("obj::MtlReader records the directory of every material");
                Some(textures.get_or_load(src, &m.name, base, value)?)
            }
        };
        let d = m.diffuse.unwrap_or(DEFAULT_DIFFUSE);
        if d.iter().any(|c| !c.is_finite()) {
            return Err(SceneError::MalformedMtl {
                message: format!("material {:?} has a non-finite Kd", m.name),
                path: obj_path.to_path_buf(),
            });
        }
        out_materials.push(Material {
            name: m.name.clone(),
            diffuse: d.map(|c| c.clamp(0.0, 1.0)),
            texture,
        });
    }
    Ok((out_materials, textures.list))
}

/// The textures loaded so far, each once, by path relative to the scene.
#[derive(Default)]
struct Textures {
    list: Vec<Texture>,
    index: HashMap<String, u32>,
}

impl Textures {
    /// The index of the texture of a `map_Kd` statement `value` of
    /// `material`, whose MTL file lies in `base`; loaded on first use.
    fn get_or_load(
        &mut self,
        src: &SceneFiles,
        material: &str,
        base: &str,
        value: &str,
    ) -> Result<u32, SceneError> {
        let written = texture_file_name(value);
        let rel = resolve_rel(base, written).ok_or_else(|| SceneError::Texture {
            material: material.to_string(),
            message: format!("map_Kd path {written:?} leaves the scene directory"),
            path: src.path(base),
        })?;
        if let Some(&i) = self.index.get(&rel) {
            return Ok(i);
        }
        let texture = read_texture(src, material, &rel)?;
        let i = self.list.len() as u32;
        self.list.push(texture);
        self.index.insert(rel, i);
        Ok(i)
    }
}

/// Read and decode the texture image `rel` of `material`.
fn read_texture(src: &SceneFiles, material: &str, rel: &str) -> Result<Texture, SceneError> {
    let tex_path = src.path(rel);
    let bytes = src.read(rel)?.ok_or_else(|| SceneError::Texture {
        material: material.to_string(),
        message: "file not found".into(),
        path: tex_path.clone(),
    })?;
    let img = image::load_from_memory(&bytes).map_err(|e| SceneError::Texture {
        material: material.to_string(),
        message: format!("cannot decode image: {e}"),
        path: tex_path.clone(),
    })?;
    let rgb = img.to_rgb8();
    if rgb.width() == 0 || rgb.height() == 0 {
        return Err(SceneError::Texture {
            material: material.to_string(),
            message: "image has no pixels".into(),
            path: tex_path,
        });
    }
    Ok(Texture {
        name: rel.to_string(),
        width: rgb.width(),
        height: rgb.height(),
        rgb: rgb.into_raw(),
    })
}

/// The file name in a `map_Kd` statement: options (`-s 1 1 1 ...`) are
/// skipped by taking the last word when the value starts with `-`.
fn texture_file_name(value: &str) -> &str {
    let v = value.trim();
    if v.starts_with('-') {
        v.split_whitespace().last().unwrap_or(v)
    } else {
        v
    }
}
