//! The triangles of a scene: OBJ geometry converted to world coordinates,
//! checked, grouped into objects.

use std::collections::HashMap;
use std::path::Path;

use super::materials::DEFAULT_DIFFUSE;
use super::{SIDECAR, SceneFiles, SceneMeta, UpAxis, object_u};
use crate::error::SceneError;
use crate::mesh::{Aabb, Material, SceneObject, Triangle};

/// Smallest triangle area (m^2) that is not considered degenerate.
pub const MIN_TRIANGLE_AREA: f32 = 1e-10;

/// Triangles grouped by object name, in order of first appearance.
#[derive(Default)]
pub(super) struct Objects {
    list: Vec<(String, Vec<Triangle>)>,
    index: HashMap<String, usize>,
}

impl Objects {
    /// The triangle list of object `name`, created empty on first use.
    fn entry(&mut self, name: &str) -> &mut Vec<Triangle> {
        let i = match self.index.get(name) {
            Some(&i) => i,
            None => {
                self.index.insert(name.to_string(), self.list.len());
                self.list.push((name.to_string(), Vec::new()));
                self.list.len() - 1
            }
        };
        &mut self.list[i].1
    }
}

/// OBJ coordinates to world coordinates (metres, z up).
#[derive(Clone, Copy)]
struct ToWorld {
    scale: f32,
    up: UpAxis,
}

impl ToWorld {
    fn apply(self, p: [f32; 3]) -> [f32; 3] {
        let scale = self.scale;
        let p = [p[0] * scale, p[1] * scale, p[2] * scale];
        match self.up {
            UpAxis::Z => p,
            UpAxis::Y => [p[0], -p[2], p[1]],
        }
    }
}

/// Convert every model's triangles, grouped by object. Faces without a
/// known material get a default one, appended to `materials` when used.
pub(super) fn triangles_by_object(
    meta: &SceneMeta,
    obj_path: &Path,
    models: &[tobj::Model],
    materials: &mut Vec<Material>,
) -> Result<Objects, SceneError> {
    let to_world = ToWorld {
        scale: meta.units.to_metres(),
        up: meta.up,
    };
    let mut objects = Objects::default();
    let mut need_default = false;
    for model in models {
        let material = match model.mesh.material_id {
            Some(id) if id < materials.len() => id as u32,
            _ => {
                need_default = true;
                materials.len() as u32
            }
        };
        add_model(meta, obj_path, to_world, model, material, &mut objects)?;
    }
    if need_default {
        materials.push(Material {
            name: "default".into(),
            diffuse: DEFAULT_DIFFUSE,
            texture: None,
        });
    }
    Ok(objects)
}

/// Check and convert the triangles of one model into its object.
fn add_model(
    meta: &SceneMeta,
    obj_path: &Path,
    to_world: ToWorld,
    model: &tobj::Model,
    material: u32,
    objects: &mut Objects,
) -> Result<(), SceneError> {
    let mesh = &model.mesh;
    let name = if model.name.is_empty() {
        "unnamed_object".to_string()
    } else {
        model.name.clone()
    };
    let geometry_err = |message: String| SceneError::Geometry {
        object: name.clone(),
        message,
        path: obj_path.to_path_buf(),
    };
    if let Some(i) = mesh.positions.iter().position(|v| !v.is_finite()) {
        return Err(geometry_err(format!(
            "vertex {} has a non-finite coordinate",
            i / 3 + 1
        )));
    }
    if let Some(i) = mesh.texcoords.iter().position(|v| !v.is_finite()) {
        return Err(geometry_err(format!(
            "texture coordinate {} is not finite",
            i / 2 + 1
        )));
    }
    let has_uv = mesh.texcoords.len() / 2 >= mesh.positions.len() / 3;
    let list = objects.entry(&name);
    for (f, tri) in mesh.indices.chunks_exact(3).enumerate() {
        let mut t = Triangle {
            v: [[0.0; 3]; 3],
            uv: [[0.0; 2]; 3],
            material,
        };
        for k in 0..3 {
            let i = tri[k] as usize;
            t.v[k] = to_world.apply([
                mesh.positions[3 * i],
                mesh.positions[3 * i + 1],
                mesh.positions[3 * i + 2],
            ]);
            if has_uv {
                t.uv[k] = [mesh.texcoords[2 * i], mesh.texcoords[2 * i + 1]];
            }
        }
        if t.area() < MIN_TRIANGLE_AREA || !t.area().is_finite() {
            if meta.skip_degenerate {
                continue;
            }
            return Err(geometry_err(format!(
                "triangle {} has zero area (set skip_degenerate = true in {SIDECAR} to drop such triangles)",
                f + 1
            )));
        }
        list.push(t);
    }
    Ok(())
}

/// Refuse a scene without triangles, and removable objects (named in the
/// sidecar) without triangles.
pub(super) fn check_objects(
    src: &SceneFiles,
    meta: &SceneMeta,
    obj_path: &Path,
    objects: &Objects,
) -> Result<(), SceneError> {
    if objects.list.iter().all(|(_, t)| t.is_empty()) {
        return Err(SceneError::Empty {
            path: obj_path.to_path_buf(),
        });
    }
    // Every entry (a name or a pattern) must match an object with triangles.
    let missing: Vec<String> = meta
        .removable
        .iter()
        .filter(|p| {
            !objects
                .list
                .iter()
                .any(|(name, t)| !t.is_empty() && super::sidecar::glob_match(p, name))
        })
        .cloned()
        .collect();
    if !missing.is_empty() {
        return Err(SceneError::MissingObjects {
            names: missing,
            path: src.path(SIDECAR),
        });
    }
    for p in &meta.floor {
        let any = objects
            .list
            .iter()
            .any(|(name, t)| !t.is_empty() && super::sidecar::glob_match(p, name));
        if !any {
            return Err(SceneError::Sidecar {
                message: format!("floor entry {p:?} matches no object of the OBJ file"),
                path: src.path(SIDECAR),
            });
        }
    }
    Ok(())
}

/// The scene's triangles, object by object, its objects (those with
/// triangles) and its bounds.
pub(super) fn into_scene_objects(
    meta: &SceneMeta,
    objects: Objects,
) -> (Vec<Triangle>, Vec<SceneObject>, Aabb) {
    let mut triangles = Vec::new();
    let mut out = Vec::new();
    let mut bounds = Aabb::EMPTY;
    for (name, tris) in objects.list {
        if tris.is_empty() {
            continue;
        }
        let start = triangles.len() as u32;
        let mut ob = Aabb::EMPTY;
        for t in &tris {
            for v in t.v {
                ob.grow(v);
            }
        }
        triangles.extend(tris);
        bounds.union(&ob);
        out.push(SceneObject {
            removable: meta.is_removable(&name),
            u: object_u(meta.variant_key(), &name),
            name,
            triangles: start..triangles.len() as u32,
            bounds: ob,
        });
    }
    (triangles, out, bounds)
}
