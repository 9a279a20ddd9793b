//! In-memory scene representation shared by the loader, the generator, the
//! renderer and the navigation code.
//!
//! Conventions: metres, right-handed, z up, the floor at z = 0. Triangles are
//! stored in world coordinates, grouped by object; their vertices are in
//! counter-clockwise order seen from the front (OBJ convention).

use std::ops::Range;
use std::path::PathBuf;

use rpf_core::ContentHash;

use crate::format::SceneMeta;

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: [f32; 3],
    /// Maximum corner.
    pub max: [f32; 3],
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf); growing it by any point gives
    /// that point.
    pub const EMPTY: Aabb = Aabb {
        min: [f32::INFINITY; 3],
        max: [f32::NEG_INFINITY; 3],
    };

    /// Grow to contain a point.
    pub fn grow(&mut self, p: [f32; 3]) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    /// Grow to contain another box.
    pub fn union(&mut self, other: &Aabb) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(other.min[k]);
            self.max[k] = self.max[k].max(other.max[k]);
        }
    }

    /// True if no point was ever added.
    pub fn is_empty(&self) -> bool {
        (0..3).any(|k| self.min[k] > self.max[k])
    }

    /// Centre point.
    pub fn center(&self) -> [f32; 3] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }
}

/// One triangle in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Vertex positions (metres, z up), counter-clockwise from the front.
    pub v: [[f32; 3]; 3],
    /// Texture coordinates per vertex (OBJ convention: v = 0 is the bottom
    /// row of the image); wrap around (repeat) outside [0, 1].
    pub uv: [[f32; 2]; 3],
    /// Index into [`Scene::materials`].
    pub material: u32,
}

impl Triangle {
    /// Unnormalised normal (cross product of the edges); its length is
    /// twice the area.
    pub fn cross(&self) -> [f32; 3] {
        let [a, b, c] = self.v;
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ]
    }

    /// Area in square metres.
    pub fn area(&self) -> f32 {
        let n = self.cross();
        0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    }

    /// Unit normal (zero for a degenerate triangle).
    pub fn normal(&self) -> [f32; 3] {
        let n = self.cross();
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l > 0.0 {
            [n[0] / l, n[1] / l, n[2] / l]
        } else {
            [0.0; 3]
        }
    }
}

/// A surface material: a diffuse colour, optionally replaced by a texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name in the MTL file.
    pub name: String,
    /// Diffuse colour `Kd` in [0, 1] (sRGB-encoded, as written in the file).
    pub diffuse: [f32; 3],
    /// Index into [`Scene::textures`] (`map_Kd`); when present the texture
    /// colour replaces `diffuse`.
    pub texture: Option<u32>,
}

/// A texture image, RGB 8-bit (sRGB), row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Path relative to the scene directory, with `/` separators.
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

/// A named object of the OBJ file (`o` or `g` statement).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// Name in the OBJ file.
    pub name: String,
    /// Its triangles in [`Scene::triangles`].
    pub triangles: Range<u32>,
    /// Listed as removable furniture in the sidecar.
    pub removable: bool,
    /// The object's world-change key u in [0, 1): a removable object is
    /// present in world variant r iff u < r (docs/DESIGN.md section 2). Derived from
    /// the scene id and the object name, so it never changes when other
    /// objects change.
    pub u: f64,
    /// Bounding box of its triangles.
    pub bounds: Aabb,
}

/// A loaded scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Sidecar metadata.
    pub meta: SceneMeta,
    /// blake3 over the canonical content of all files of the scene
    /// directory (see [`crate::format::content_hash`]).
    pub content_hash: ContentHash,
    /// Directory it was loaded from, if any.
    pub dir: Option<PathBuf>,
    /// Objects in OBJ order.
    pub objects: Vec<SceneObject>,
    /// Materials referenced by triangles.
    pub materials: Vec<Material>,
    /// Texture images referenced by materials.
    pub textures: Vec<Texture>,
    /// All triangles, grouped by object.
    pub triangles: Vec<Triangle>,
    /// Bounds of all triangles.
    pub bounds: Aabb,
}

impl Scene {
    /// Where robots may be placed: the sidecar's spawn region, or the
    /// scene's top-down bounds when it names none.
    pub fn spawn_region(&self) -> crate::format::SpawnRegion {
        self.meta.spawn.unwrap_or(crate::format::SpawnRegion {
            min: [f64::from(self.bounds.min[0]), f64::from(self.bounds.min[1])],
            max: [f64::from(self.bounds.max[0]), f64::from(self.bounds.max[1])],
        })
    }
}

/// Which objects exist in one world variant.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ObjectMask(pub Vec<bool>);

impl ObjectMask {
    /// Is object `i` present?
    pub fn present(&self, i: usize) -> bool {
        self.0.get(i).copied().unwrap_or(false)
    }

    /// Number of present objects.
    pub fn count(&self) -> usize {
        self.0.iter().filter(|&&b| b).count()
    }
}

impl Scene {
    /// Every object present (r = 1).
    pub fn all_objects(&self) -> ObjectMask {
        ObjectMask(vec![true; self.objects.len()])
    }

    /// The objects present in world variant `r`: fixed objects always,
    /// removable object i iff u_i < r. Variants are nested: r <= r' implies
    /// variant(r) is a subset of variant(r').
    pub fn variant(&self, r: f64) -> ObjectMask {
        ObjectMask(
            self.objects
                .iter()
                .map(|o| !o.removable || o.u < r)
                .collect(),
        )
    }

    /// Triangles of the present objects, with the index of their object.
    pub fn present_triangles<'a>(
        &'a self,
        mask: &'a ObjectMask,
    ) -> impl Iterator<Item = (usize, &'a Triangle)> + 'a {
        self.objects
            .iter()
            .enumerate()
            .filter(move |(i, _)| mask.present(*i))
            .flat_map(move |(i, o)| {
                self.triangles[o.triangles.start as usize..o.triangles.end as usize]
                    .iter()
                    .map(move |t| (i, t))
            })
    }

    /// Index of an object by name.
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }
}
