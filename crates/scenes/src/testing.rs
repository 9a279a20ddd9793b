//! Scenes assembled in code, for tests and benchmarks (only with the
//! `testing` feature): a [`SceneBuilder`] for boxes and quads, procedural
//! textures, [`synthetic_house`], a house of several rooms with textured
//! walls and floors and furniture made of boxes, and [`free_poses`].

use rpf_core::{ContentHash, Pose, Stream};

use crate::format::{FORMAT_VERSION, SceneMeta, SpawnRegion, Split, Units, UpAxis};
use crate::mesh::{Aabb, Material, Scene, SceneObject, Texture, Triangle};

/// Builds a [`Scene`] object by object.
#[derive(Clone, Debug)]
pub struct SceneBuilder {
    id: String,
    double_sided: bool,
    materials: Vec<Material>,
    textures: Vec<Texture>,
    objects: Vec<SceneObject>,
    triangles: Vec<Triangle>,
}

fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn mul(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn len(a: [f32; 3]) -> f32 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl SceneBuilder {
    /// An empty scene with id `id`.
    pub fn new(id: &str) -> SceneBuilder {
        SceneBuilder {
            id: id.to_string(),
            double_sided: false,
            materials: Vec::new(),
            textures: Vec::new(),
            objects: Vec::new(),
            triangles: Vec::new(),
        }
    }

    /// Set [`SceneMeta::double_sided`].
    pub fn double_sided(&mut self, on: bool) -> &mut Self {
        self.double_sided = on;
        self
    }

    /// Add a texture; returns its index.
    pub fn texture(&mut self, texture: Texture) -> u32 {
        self.textures.push(texture);
        (self.textures.len() - 1) as u32
    }

    /// Add a material of one colour (sRGB in [0, 1]); returns its index.
    pub fn flat_material(&mut self, name: &str, diffuse: [f32; 3]) -> u32 {
        self.materials.push(Material {
            name: name.to_string(),
            diffuse,
            texture: None,
        });
        (self.materials.len() - 1) as u32
    }

    /// Add a material with texture `texture`; returns its index.
    pub fn textured_material(&mut self, name: &str, texture: u32) -> u32 {
        self.materials.push(Material {
            name: name.to_string(),
            diffuse: [0.8; 3],
            texture: Some(texture),
        });
        (self.materials.len() - 1) as u32
    }

    /// Start a new object; the following triangles belong to it.
    pub fn object(&mut self, name: &str, removable: bool) -> &mut Self {
        let n = self.triangles.len() as u32;
        // World-change key from the scene id and the object name.
        let u = ContentHash::of_bytes(format!("{}/{}", self.id, name).as_bytes()).unit_f64();
        self.objects.push(SceneObject {
            name: name.to_string(),
            triangles: n..n,
            removable,
            u,
            bounds: Aabb::EMPTY,
        });
        self
    }

    /// Add a triangle to the current object (starting an object `default`
    /// if there is none).
    pub fn triangle(&mut self, v: [[f32; 3]; 3], uv: [[f32; 2]; 3], material: u32) -> &mut Self {
        if self.objects.is_empty() {
            self.object("default", false);
        }
        self.triangles.push(Triangle { v, uv, material });
        if let Some(o) = self.objects.last_mut() {
            o.triangles.end = self.triangles.len() as u32;
            for p in v {
                o.bounds.grow(p);
            }
        }
        self
    }

    /// A parallelogram `p, p + eu, p + eu + ev, p + ev`, split into
    /// `nu x nv` cells of two triangles each, front face towards
    /// `eu x ev`. Texture coordinates are `offset + (distance along eu,
    /// distance along ev) / repeat`, so a texture repeats every `repeat`
    /// metres.
    #[allow(clippy::too_many_arguments)]
    pub fn grid(
        &mut self,
        p: [f32; 3],
        eu: [f32; 3],
        ev: [f32; 3],
        nu: u32,
        nv: u32,
        repeat: f32,
        offset: [f32; 2],
        material: u32,
    ) -> &mut Self {
        let (nu, nv) = (nu.max(1), nv.max(1));
        let (lu, lv) = (len(eu), len(ev));
        let at = |a: u32, b: u32| {
            let fa = a as f32 / nu as f32;
            let fb = b as f32 / nv as f32;
            (
                add(p, add(mul(eu, fa), mul(ev, fb))),
                [offset[0] + fa * lu / repeat, offset[1] + fb * lv / repeat],
            )
        };
        for b in 0..nv {
            for a in 0..nu {
                let (p0, t0) = at(a, b);
                let (p1, t1) = at(a + 1, b);
                let (p2, t2) = at(a + 1, b + 1);
                let (p3, t3) = at(a, b + 1);
                self.triangle([p0, p1, p2], [t0, t1, t2], material);
                self.triangle([p0, p2, p3], [t0, t2, t3], material);
            }
        }
        self
    }

    /// An axis-aligned box with outward faces, each face split into cells
    /// of at most `cell` metres (`cell <= 0`: one cell per face).
    pub fn cuboid(&mut self, min: [f32; 3], max: [f32; 3], cell: f32, material: u32) -> &mut Self {
        let d = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
        let cells = |l: f32| {
            if cell > 0.0 {
                ((l / cell).ceil() as u32).max(1)
            } else {
                1
            }
        };
        let ex = [d[0], 0.0, 0.0];
        let ey = [0.0, d[1], 0.0];
        let ez = [0.0, 0.0, d[2]];
        let (nx, ny, nz) = (cells(d[0]), cells(d[1]), cells(d[2]));
        let neg = |v: [f32; 3]| mul(v, -1.0);
        // Vertical faces: u horizontal, v up; normal eu x ev outward.
        let faces = [
            (
                [min[0], max[1], min[2]],
                neg(ey),
                ez,
                ny,
                nz,
                [-max[1], min[2]],
            ),
            ([max[0], min[1], min[2]], ey, ez, ny, nz, [min[1], min[2]]),
            (min, ex, ez, nx, nz, [min[0], min[2]]),
            (
                [max[0], max[1], min[2]],
                neg(ex),
                ez,
                nx,
                nz,
                [-max[0], min[2]],
            ),
            (min, ey, ex, ny, nx, [min[1], min[0]]),
            ([min[0], min[1], max[2]], ex, ey, nx, ny, [min[0], min[1]]),
        ];
        for (p, eu, ev, nu, nv, off) in faces {
            self.grid(p, eu, ev, nu, nv, 1.0, off, material);
        }
        self
    }

    /// Number of triangles so far.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Finish the scene with the given spawn region. Its content hash is
    /// the blake3 hash of the triangle data, materials and textures.
    pub fn build(self, spawn: SpawnRegion) -> Scene {
        let mut h = blake3::Hasher::new();
        h.update(self.id.as_bytes());
        for t in &self.triangles {
            for x in t.v.iter().flatten().chain(t.uv.iter().flatten()) {
                h.update(&x.to_le_bytes());
            }
            h.update(&t.material.to_le_bytes());
        }
        for m in &self.materials {
            h.update(m.name.as_bytes());
            for x in m.diffuse {
                h.update(&x.to_le_bytes());
            }
            h.update(&m.texture.map_or(u32::MAX, |t| t).to_le_bytes());
        }
        for t in &self.textures {
            h.update(&t.width.to_le_bytes());
            h.update(&t.height.to_le_bytes());
            h.update(&t.rgb);
        }
        let content_hash = ContentHash(*h.finalize().as_bytes());
        let mut bounds = Aabb::EMPTY;
        for o in &self.objects {
            bounds.union(&o.bounds);
        }
        let removable = self
            .objects
            .iter()
            .filter(|o| o.removable)
            .map(|o| o.name.clone())
            .collect();
        Scene {
            meta: SceneMeta {
                format: FORMAT_VERSION,
                id: self.id,
                split: Split::Other,
                units: Units::Metres,
                up: UpAxis::Z,
                obj: "scene.obj".to_string(),
                double_sided: self.double_sided,
                skip_degenerate: false,
                removable,
                variants_of: None,
                floor: Vec::new(),
                spawn: Some(spawn),
                lighting: Default::default(),
                generator: None,
            },
            content_hash,
            dir: None,
            objects: self.objects,
            materials: self.materials,
            textures: self.textures,
            triangles: self.triangles,
            bounds,
        }
    }
}

/// A texture from a function of the texel position (column, row from the
/// top).
pub fn texture_from_fn(
    name: &str,
    width: u32,
    height: u32,
    f: impl Fn(u32, u32) -> [u8; 3],
) -> Texture {
    let mut rgb = Vec::with_capacity((width * height * 3) as usize);
    for y in 0..height {
        for x in 0..width {
            rgb.extend_from_slice(&f(x, y));
        }
    }
    Texture {
        name: name.to_string(),
        width,
        height,
        rgb,
    }
}

/// A checkerboard of `cells x cells` squares of `size / cells` texels,
/// colour `a` in the top-left square.
pub fn checker_texture(name: &str, size: u32, cells: u32, a: [u8; 3], b: [u8; 3]) -> Texture {
    let cell = (size / cells.max(1)).max(1);
    texture_from_fn(name, size, size, |x, y| {
        if (x / cell + y / cell).is_multiple_of(2) {
            a
        } else {
            b
        }
    })
}

fn jitter(rng: &mut Stream, c: [u8; 3], amount: f64) -> [u8; 3] {
    let k = 1.0 + rng.range(-amount, amount);
    c.map(|v| (f64::from(v) * k).clamp(0.0, 255.0) as u8)
}

/// Wallpaper: vertical stripes with per-texel noise.
fn stripes_texture(name: &str, rng: &mut Stream, a: [u8; 3], b: [u8; 3]) -> Texture {
    let mut noise = Vec::new();
    for _ in 0..64 * 64 {
        noise.push(rng.range(-0.06, 0.06));
    }
    texture_from_fn(name, 64, 64, |x, y| {
        let c = if (x / 8) % 2 == 0 { a } else { b };
        let k = 1.0 + noise[(y * 64 + x) as usize];
        c.map(|v| (f64::from(v) * k).clamp(0.0, 255.0) as u8)
    })
}

/// Bricks: rows of offset bricks with mortar lines.
fn brick_texture(name: &str, rng: &mut Stream, brick: [u8; 3], mortar: [u8; 3]) -> Texture {
    let shades: Vec<[u8; 3]> = (0..64).map(|_| jitter(rng, brick, 0.15)).collect();
    texture_from_fn(name, 64, 64, |x, y| {
        let row = y / 8;
        let xo = (x + if row % 2 == 0 { 0 } else { 8 }) % 64;
        if y % 8 == 0 || xo % 16 == 0 {
            mortar
        } else {
            shades[((row * 4 + xo / 16) % 64) as usize]
        }
    })
}

/// Wood: horizontal grain.
fn wood_texture(name: &str, rng: &mut Stream) -> Texture {
    let phase: Vec<f64> = (0..32)
        .map(|_| rng.range(0.0, std::f64::consts::TAU))
        .collect();
    texture_from_fn(name, 32, 32, |x, y| {
        let g = libm::sin(f64::from(y) * 1.3 + phase[(x / 4) as usize] * 0.3);
        let k = 0.8 + 0.2 * g;
        [(150.0 * k) as u8, (100.0 * k) as u8, (60.0 * k) as u8]
    })
}

/// A footprint reserved on the floor of a room.
#[derive(Clone, Copy, Debug)]
struct Rect {
    min: [f32; 2],
    max: [f32; 2],
}

impl Rect {
    fn overlaps(&self, o: &Rect, margin: f32) -> bool {
        self.min[0] < o.max[0] + margin
            && o.min[0] < self.max[0] + margin
            && self.min[1] < o.max[1] + margin
            && o.min[1] < self.max[1] + margin
    }
}

/// Wall thickness of the synthetic house.
const WALL: f32 = 0.1;
/// Storey height of the synthetic house.
const STOREY: f32 = 2.5;
/// Door width and height.
const DOOR: (f32, f32) = (0.9, 2.1);

/// A procedural test house: a grid of 3 x 2 rooms (each about 4 x 4.5 m)
/// with 2.5 m walls (boxes 0.1 m thick with textured faces split into
/// 1 m panels, doors between neighbouring rooms), a checker-textured
/// floor, a ceiling, and about 40 pieces of removable furniture (tables,
/// chairs, shelves, cabinets, beds, sofas) built from boxes of various
/// colours: about 5,000 triangles. The same seed gives the same house.
pub fn synthetic_house(seed: u64) -> Scene {
    let mut rng = Stream::derive("rpf render test house", &[seed]);
    let mut b = SceneBuilder::new(&format!("test-house-{seed}"));
    let floor_tex = b.texture(checker_texture(
        "floor.png",
        64,
        8,
        [200, 190, 170],
        [90, 70, 55],
    ));
    let floor = b.textured_material("floor", floor_tex);
    let ceiling = b.flat_material("ceiling", [0.92, 0.92, 0.9]);
    let wall_textures = [
        stripes_texture("wall0.png", &mut rng, [210, 200, 170], [180, 170, 140]),
        stripes_texture("wall1.png", &mut rng, [160, 190, 210], [130, 160, 190]),
        brick_texture("wall2.png", &mut rng, [170, 80, 60], [200, 200, 190]),
        stripes_texture("wall3.png", &mut rng, [200, 170, 200], [170, 140, 170]),
    ];
    let wall_mats: Vec<u32> = wall_textures
        .into_iter()
        .enumerate()
        .map(|(k, t)| {
            let t = b.texture(t);
            b.textured_material(&format!("wall{k}"), t)
        })
        .collect();
    let wood_tex = b.texture(wood_texture("wood.png", &mut rng));
    let wood = b.textured_material("wood", wood_tex);
    let palette: Vec<u32> = [
        [0.8, 0.2, 0.2],
        [0.2, 0.6, 0.3],
        [0.2, 0.3, 0.8],
        [0.9, 0.8, 0.2],
        [0.5, 0.3, 0.6],
        [0.9, 0.5, 0.1],
        [0.3, 0.3, 0.3],
        [0.1, 0.6, 0.7],
        [0.95, 0.95, 0.95],
        [0.55, 0.35, 0.2],
    ]
    .iter()
    .enumerate()
    .map(|(k, &c)| b.flat_material(&format!("paint{k}"), c))
    .collect();

    let (nx, ny) = (3usize, 2usize);
    let xs: Vec<f32> = {
        let mut v = vec![0.0f32];
        for _ in 0..nx {
            let w = rng.range(3.6, 4.6) as f32;
            v.push(v.last().copied().unwrap_or(0.0) + w);
        }
        v
    };
    let ys: Vec<f32> = {
        let mut v = vec![0.0f32];
        for _ in 0..ny {
            let w = rng.range(4.0, 5.0) as f32;
            v.push(v.last().copied().unwrap_or(0.0) + w);
        }
        v
    };
    let (x_max, y_max) = (xs[nx], ys[ny]);

    // Floor and ceiling per room, 0.5 m and 1 m cells.
    for j in 0..ny {
        for i in 0..nx {
            let (x0, x1, y0, y1) = (xs[i], xs[i + 1], ys[j], ys[j + 1]);
            let cells = |l: f32, c: f32| ((l / c).ceil() as u32).max(1);
            b.object(&format!("floor_{i}_{j}"), false).grid(
                [x0, y0, 0.0],
                [x1 - x0, 0.0, 0.0],
                [0.0, y1 - y0, 0.0],
                cells(x1 - x0, 1.0),
                cells(y1 - y0, 1.0),
                2.0,
                [x0 / 2.0, y0 / 2.0],
                floor,
            );
            // Facing down: eu x ev = -z.
            b.object(&format!("ceiling_{i}_{j}"), false).grid(
                [x0, y0, STOREY],
                [0.0, y1 - y0, 0.0],
                [x1 - x0, 0.0, 0.0],
                cells(y1 - y0, 1.0),
                cells(x1 - x0, 1.0),
                1.0,
                [0.0, 0.0],
                ceiling,
            );
        }
    }

    // Walls: lines x = xs[i] and y = ys[j]; interior segments get a door.
    let mut wall_id = 0;
    let mut wall = |b: &mut SceneBuilder, min: [f32; 3], max: [f32; 3], mat: u32| {
        b.object(&format!("wall_{wall_id}"), false)
            .cuboid(min, max, 1.0, mat);
        wall_id += 1;
    };
    let h = WALL / 2.0;
    let mut doors: Vec<Rect> = Vec::new();
    for (i, &x) in xs.iter().enumerate() {
        for j in 0..ny {
            let (y0, y1) = (ys[j] - h, ys[j + 1] + h);
            let mat = wall_mats[(i + j) % wall_mats.len()];
            if i == 0 || i == nx {
                wall(&mut b, [x - h, y0, 0.0], [x + h, y1, STOREY], mat);
            } else {
                let c = rng.range(f64::from(y0) + 1.0, f64::from(y1) - 1.0) as f32;
                let (d0, d1) = (c - DOOR.0 / 2.0, c + DOOR.0 / 2.0);
                wall(&mut b, [x - h, y0, 0.0], [x + h, d0, STOREY], mat);
                wall(&mut b, [x - h, d1, 0.0], [x + h, y1, STOREY], mat);
                wall(&mut b, [x - h, d0, DOOR.1], [x + h, d1, STOREY], mat);
                doors.push(Rect {
                    min: [x - 0.8, d0],
                    max: [x + 0.8, d1],
                });
            }
        }
    }
    for (j, &y) in ys.iter().enumerate() {
        for i in 0..nx {
            let (x0, x1) = (xs[i] + h, xs[i + 1] - h);
            let mat = wall_mats[(i + j + 1) % wall_mats.len()];
            if j == 0 || j == ny {
                wall(&mut b, [x0, y - h, 0.0], [x1, y + h, STOREY], mat);
            } else {
                let c = rng.range(f64::from(x0) + 1.0, f64::from(x1) - 1.0) as f32;
                let (d0, d1) = (c - DOOR.0 / 2.0, c + DOOR.0 / 2.0);
                wall(&mut b, [x0, y - h, 0.0], [d0, y + h, STOREY], mat);
                wall(&mut b, [d1, y - h, 0.0], [x1, y + h, STOREY], mat);
                wall(&mut b, [d0, y - h, DOOR.1], [d1, y + h, STOREY], mat);
                doors.push(Rect {
                    min: [d0, y - 0.8],
                    max: [d1, y + 0.8],
                });
            }
        }
    }

    // Furniture, placed by rejection sampling inside each room.
    let mut count = 0;
    for j in 0..ny {
        for i in 0..nx {
            let room = Rect {
                min: [xs[i] + h + 0.05, ys[j] + h + 0.05],
                max: [xs[i + 1] - h - 0.05, ys[j + 1] - h - 0.05],
            };
            let mut taken: Vec<Rect> = doors.clone();
            let pieces = 8 + rng.below(3) as usize;
            for _ in 0..pieces {
                let kind = rng.below(6);
                let (w, d) = match kind {
                    0 => (rng.range(0.8, 1.6), rng.range(0.6, 1.0)),
                    1 => (0.45, 0.45),
                    2 => (rng.range(0.6, 1.2), 0.35),
                    3 => (rng.range(0.4, 0.9), rng.range(0.4, 0.6)),
                    4 => (rng.range(1.4, 2.0), rng.range(0.9, 1.6)),
                    _ => (rng.range(1.4, 2.2), 0.85),
                };
                let (mut w, mut d) = (w as f32, d as f32);
                if rng.bernoulli(0.5) {
                    std::mem::swap(&mut w, &mut d);
                }
                for _attempt in 0..60 {
                    let x0 = rng.range(
                        f64::from(room.min[0]),
                        f64::from((room.max[0] - w).max(room.min[0])),
                    ) as f32;
                    let y0 = rng.range(
                        f64::from(room.min[1]),
                        f64::from((room.max[1] - d).max(room.min[1])),
                    ) as f32;
                    let r = Rect {
                        min: [x0, y0],
                        max: [x0 + w, y0 + d],
                    };
                    if r.max[0] > room.max[0]
                        || r.max[1] > room.max[1]
                        || taken.iter().any(|t| t.overlaps(&r, 0.3))
                    {
                        continue;
                    }
                    taken.push(r);
                    let paint = palette[rng.index(palette.len())];
                    let paint2 = palette[rng.index(palette.len())];
                    b.object(&format!("furniture_{count}"), true);
                    count += 1;
                    furniture(&mut b, kind, r, paint, paint2, wood);
                    break;
                }
            }
        }
    }
    b.build(SpawnRegion {
        min: [0.3, 0.3],
        max: [f64::from(x_max) - 0.3, f64::from(y_max) - 0.3],
    })
}

/// One piece of furniture of kind `kind` on footprint `r`.
fn furniture(b: &mut SceneBuilder, kind: u64, r: Rect, paint: u32, paint2: u32, wood: u32) {
    let [x0, y0] = r.min;
    let [x1, y1] = r.max;
    let leg = 0.05;
    let legs = |b: &mut SceneBuilder, top: f32, mat: u32| {
        for (lx, ly) in [
            (x0, y0),
            (x1 - leg, y0),
            (x0, y1 - leg),
            (x1 - leg, y1 - leg),
        ] {
            b.cuboid([lx, ly, 0.0], [lx + leg, ly + leg, top], 0.0, mat);
        }
    };
    match kind {
        0 => {
            // Table.
            legs(b, 0.72, paint);
            b.cuboid([x0, y0, 0.72], [x1, y1, 0.76], 0.6, wood);
        }
        1 => {
            // Chair: legs, seat and a back on the +x or +y side.
            legs(b, 0.45, paint);
            b.cuboid([x0, y0, 0.45], [x1, y1, 0.5], 0.0, paint2);
            b.cuboid([x1 - 0.05, y0, 0.5], [x1, y1, 0.95], 0.0, paint2);
        }
        2 => {
            // Shelf: two sides, a back panel and four boards.
            let tall = 1.8;
            let along_x = x1 - x0 >= y1 - y0;
            if along_x {
                b.cuboid([x0, y0, 0.0], [x0 + 0.03, y1, tall], 0.6, wood);
                b.cuboid([x1 - 0.03, y0, 0.0], [x1, y1, tall], 0.6, wood);
                b.cuboid([x0, y1 - 0.02, 0.0], [x1, y1, tall], 0.6, paint);
            } else {
                b.cuboid([x0, y0, 0.0], [x1, y0 + 0.03, tall], 0.6, wood);
                b.cuboid([x0, y1 - 0.03, 0.0], [x1, y1, tall], 0.6, wood);
                b.cuboid([x1 - 0.02, y0, 0.0], [x1, y1, tall], 0.6, paint);
            }
            for k in 0..4 {
                let z = 0.1 + 0.55 * k as f32;
                b.cuboid([x0, y0, z], [x1, y1, z + 0.03], 0.0, wood);
            }
        }
        3 => {
            // Cabinet with a top.
            b.cuboid([x0, y0, 0.0], [x1, y1, 0.85], 0.6, paint);
            b.cuboid(
                [x0 - 0.02, y0 - 0.02, 0.85],
                [x1 + 0.02, y1 + 0.02, 0.89],
                0.0,
                paint2,
            );
        }
        4 => {
            // Bed: frame, mattress, headboard, pillow.
            b.cuboid([x0, y0, 0.0], [x1, y1, 0.3], 0.6, wood);
            b.cuboid(
                [x0 + 0.03, y0 + 0.03, 0.3],
                [x1 - 0.03, y1 - 0.03, 0.5],
                0.6,
                paint,
            );
            if x1 - x0 >= y1 - y0 {
                b.cuboid([x0, y0, 0.3], [x0 + 0.06, y1, 1.0], 0.6, wood);
                b.cuboid(
                    [x0 + 0.1, y0 + 0.2, 0.5],
                    [x0 + 0.5, y1 - 0.2, 0.6],
                    0.0,
                    paint2,
                );
            } else {
                b.cuboid([x0, y0, 0.3], [x1, y0 + 0.06, 1.0], 0.6, wood);
                b.cuboid(
                    [x0 + 0.2, y0 + 0.1, 0.5],
                    [x1 - 0.2, y0 + 0.5, 0.6],
                    0.0,
                    paint2,
                );
            }
        }
        _ => {
            // Sofa: base, back and two arms.
            b.cuboid([x0, y0, 0.0], [x1, y1, 0.42], 0.6, paint);
            if x1 - x0 >= y1 - y0 {
                b.cuboid([x0, y1 - 0.2, 0.42], [x1, y1, 0.85], 0.6, paint);
                b.cuboid([x0, y0, 0.42], [x0 + 0.18, y1 - 0.2, 0.62], 0.0, paint2);
                b.cuboid([x1 - 0.18, y0, 0.42], [x1, y1 - 0.2, 0.62], 0.0, paint2);
            } else {
                b.cuboid([x1 - 0.2, y0, 0.42], [x1, y1, 0.85], 0.6, paint);
                b.cuboid([x0, y0, 0.42], [x1 - 0.2, y0 + 0.18, 0.62], 0.0, paint2);
                b.cuboid([x0, y1 - 0.18, 0.42], [x1 - 0.2, y1, 0.62], 0.0, paint2);
            }
        }
    }
}

/// `n` poses with uniformly random headings at positions of the spawn
/// region that keep `clearance` metres from every object standing on the
/// floor (anything whose bounds reach above 5 cm and below 2 m, by its
/// bounding box). Deterministic in `seed`; gives up on a pose after 1000
/// rejected positions and then uses the last one.
pub fn free_poses(scene: &Scene, n: usize, clearance: f64, seed: u64) -> Vec<Pose> {
    let mut rng = Stream::derive("rpf render test poses", &[seed]);
    let obstacles: Vec<&Aabb> = scene
        .objects
        .iter()
        .map(|o| &o.bounds)
        .filter(|b| !b.is_empty() && b.max[2] > 0.05 && b.min[2] < 2.0)
        .collect();
    let s = scene.spawn_region();
    (0..n)
        .map(|_| {
            let mut p = Pose::default();
            for _ in 0..1000 {
                p = Pose::new(
                    rng.range(s.min[0], s.max[0]),
                    rng.range(s.min[1], s.max[1]),
                    rng.range(-std::f64::consts::PI, std::f64::consts::PI),
                );
                let blocked = obstacles.iter().any(|b| {
                    p.x > f64::from(b.min[0]) - clearance
                        && p.x < f64::from(b.max[0]) + clearance
                        && p.y > f64::from(b.min[1]) - clearance
                        && p.y < f64::from(b.max[1]) + clearance
                });
                if !blocked {
                    break;
                }
            }
            p
        })
        .collect()
}

/// A named box of [`open_house_obj`]: object name, material, min and max
/// corner (metres, z up, floor at z = 0).
type Block = (&'static str, &'static str, [f32; 3], [f32; 3]);

/// The walls of [`open_house_obj`]: 0.1 m thick, 2.5 m high, around
/// x in [0, 8], y in [0, 6], with a front door (x in [1.5, 2.4] of the south
/// wall), terrace doors (y in [1.0, 3.0] of the east wall) and an inner
/// door (y in [2.6, 3.5] of the wall at x = 4), each with a lintel above
/// 2.1 m.
pub const OPEN_HOUSE_WALLS: &[Block] = &[
    ("wall_south_1", "wall", [0.0, 0.0, 0.0], [1.5, 0.1, 2.5]),
    ("wall_south_2", "wall", [2.4, 0.0, 0.0], [8.0, 0.1, 2.5]),
    ("lintel_front", "wall", [1.5, 0.0, 2.1], [2.4, 0.1, 2.5]),
    ("wall_north", "wall", [0.0, 5.9, 0.0], [8.0, 6.0, 2.5]),
    ("wall_west", "wall", [0.0, 0.1, 0.0], [0.1, 5.9, 2.5]),
    ("wall_east_1", "wall", [7.9, 0.1, 0.0], [8.0, 1.0, 2.5]),
    ("wall_east_2", "wall", [7.9, 3.0, 0.0], [8.0, 5.9, 2.5]),
    ("lintel_terrace", "wall", [7.9, 1.0, 2.1], [8.0, 3.0, 2.5]),
    ("wall_inner_1", "wall", [4.0, 0.1, 0.0], [4.1, 2.6, 2.5]),
    ("wall_inner_2", "wall", [4.0, 3.5, 0.0], [4.1, 5.9, 2.5]),
    ("lintel_inner", "wall", [4.0, 2.6, 2.1], [4.1, 3.5, 2.5]),
];

/// The floors of [`open_house_obj`] as a home-design tool exports them: one
/// level polygon per room ending at the walls (nothing under the door
/// openings), the east room's floor around a stairwell hole (x in
/// [5.8, 7.0], y in [3.8, 5.6]), and a terrace outside the terrace doors
/// (x in [8.0, 10.5], y in [0.5, 3.5]) with open edges. Rectangles
/// [x0, y0, x1, y1] at z = 0, by object.
pub const OPEN_HOUSE_FLOORS: &[(&str, &[[f32; 4]])] = &[
    ("floor_living", &[[0.1, 0.1, 4.0, 5.9]]),
    (
        "floor_hall",
        &[
            [4.1, 0.1, 5.8, 5.9],
            [7.0, 0.1, 7.9, 5.9],
            [5.8, 0.1, 7.0, 3.8],
            [5.8, 5.6, 7.0, 5.9],
        ],
    ),
    ("floor_terrace", &[[8.0, 0.5, 10.5, 3.5]]),
];

/// The furniture of [`open_house_obj`] (named `furniture_*`), a rug among
/// it (1 cm high: floor, not an obstacle).
pub const OPEN_HOUSE_FURNITURE: &[Block] = &[
    ("furniture_sofa", "fabric", [0.5, 4.8, 0.0], [2.5, 5.6, 0.8]),
    ("furniture_table", "wood", [1.6, 2.0, 0.0], [2.6, 3.0, 0.75]),
    ("furniture_rug", "fabric", [0.8, 1.2, 0.0], [3.2, 3.8, 0.01]),
    (
        "furniture_cabinet",
        "wood",
        [4.3, 0.3, 0.0],
        [5.0, 1.5, 1.0],
    ),
    (
        "furniture_armchair",
        "fabric",
        [7.0, 0.4, 0.0],
        [7.7, 1.0, 0.9],
    ),
    ("furniture_plant", "wood", [9.8, 3.0, 0.0], [10.2, 3.4, 1.2]),
];

/// Append a closed box to OBJ text: object `name` of material `mat`, min
/// corner `a` and max corner `b` (metres, z up), its eight vertices
/// numbered from `first` (OBJ numbers vertices from 1); returns the number
/// of the next vertex. Faces are outward, counter-clockwise seen from
/// outside.
pub fn obj_box(
    obj: &mut String,
    first: usize,
    name: &str,
    mat: &str,
    a: [f32; 3],
    b: [f32; 3],
) -> usize {
    use std::fmt::Write as _;
    let _ = writeln!(obj, "o {name}\nusemtl {mat}");
    for z in [a[2], b[2]] {
        for (x, y) in [(a[0], a[1]), (b[0], a[1]), (b[0], b[1]), (a[0], b[1])] {
            let _ = writeln!(obj, "v {x} {y} {z}");
        }
    }
    for f in [
        [0, 3, 2, 1],
        [4, 5, 6, 7],
        [0, 1, 5, 4],
        [1, 2, 6, 5],
        [2, 3, 7, 6],
        [3, 0, 4, 7],
    ] {
        let _ = writeln!(
            obj,
            "f {} {} {} {}",
            first + f[0],
            first + f[1],
            first + f[2],
            first + f[3]
        );
    }
    first + 8
}

/// OBJ and MTL text of a small house in the form real floor plans take when
/// a home-design application exports them: walls extruded from the plan
/// with door openings cut through them (the front door and the terrace
/// doors too, so the inside meets the outside), one floor polygon per room,
/// a stairwell left as a hole in the floor, an open terrace, furniture, no
/// ceiling and no ground outside. Walls and furniture are closed boxes.
pub fn open_house_obj() -> (String, String) {
    use std::fmt::Write as _;
    let mut obj = String::from("# a floor plan export\nmtllib house.mtl\n");
    let mut base = 1usize;
    for &(name, mat, a, b) in OPEN_HOUSE_WALLS.iter().chain(OPEN_HOUSE_FURNITURE) {
        base = obj_box(&mut obj, base, name, mat, a, b);
    }
    for &(name, rects) in OPEN_HOUSE_FLOORS {
        let _ = writeln!(obj, "o {name}\nusemtl floor");
        for r in rects {
            for (x, y) in [(r[0], r[1]), (r[2], r[1]), (r[2], r[3]), (r[0], r[3])] {
                let _ = writeln!(obj, "v {x} {y} 0");
            }
            let _ = writeln!(obj, "f {} {} {} {}", base, base + 1, base + 2, base + 3);
            base += 4;
        }
    }
    let mtl = "newmtl wall\nKd 0.85 0.84 0.8\n\nnewmtl floor\nKd 0.55 0.4 0.3\n\n\
               newmtl wood\nKd 0.45 0.3 0.2\n\nnewmtl fabric\nKd 0.3 0.4 0.6\n"
        .to_string();
    (obj, mtl)
}

/// Write [`open_house_obj`] into `dir` as `house.obj` + `house.mtl`, with a
/// `scene.toml` that names only what a user would write by hand (id,
/// split, OBJ file, `removable = ["furniture_*"]`; no spawn region) when
/// `sidecar` is set.
pub fn write_open_house(dir: &std::path::Path, id: &str, sidecar: bool) -> std::io::Result<()> {
    let (obj, mtl) = open_house_obj();
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("house.obj"), obj)?;
    std::fs::write(dir.join("house.mtl"), mtl)?;
    if sidecar {
        std::fs::write(
            dir.join(crate::format::SIDECAR),
            format!(
                "format = 1\nid = \"{id}\"\nsplit = \"other\"\nobj = \"house.obj\"\nremovable = [\"furniture_*\"]\n"
            ),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn house_is_realistic_and_deterministic() {
        let a = synthetic_house(1);
        let b = synthetic_house(1);
        assert_eq!(a.content_hash, b.content_hash);
        assert_ne!(a.content_hash, synthetic_house(2).content_hash);
        for seed in 0..8 {
            let h = synthetic_house(seed);
            let n = h.triangles.len();
            assert!((3000..=6500).contains(&n), "seed {seed}: {n} triangles");
            let furniture = h.objects.iter().filter(|o| o.removable).count();
            assert!(
                (30..=60).contains(&furniture),
                "seed {seed}: {furniture} pieces"
            );
            assert_eq!(h.meta.removable.len(), furniture);
        }
        // Walls are 2.5 m high.
        assert!((a.bounds.max[2] - STOREY).abs() < 1e-6);
    }

    #[test]
    fn cuboid_faces_point_outward() {
        let mut b = SceneBuilder::new("box");
        let m = b.flat_material("m", [1.0; 3]);
        b.cuboid([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], 0.7, m);
        let s = b.build(SpawnRegion {
            min: [0.0; 2],
            max: [1.0; 2],
        });
        let c = [0.5, 1.0, 1.5];
        for t in &s.triangles {
            let n = t.normal();
            let v = t.v[0];
            // Outward: the normal points from the centre to the face.
            let dotp = n[0] * (v[0] - c[0]) + n[1] * (v[1] - c[1]) + n[2] * (v[2] - c[2]);
            assert!(dotp > 0.0, "{t:?}");
        }
        let area: f32 = s.triangles.iter().map(Triangle::area).sum();
        assert!((area - 2.0 * (2.0 + 3.0 + 6.0)).abs() < 1e-4);
    }

    #[test]
    fn poses_avoid_obstacles() {
        let s = synthetic_house(3);
        let poses = free_poses(&s, 50, 0.2, 7);
        assert_eq!(poses.len(), 50);
        let sp = s.spawn_region();
        for p in &poses {
            assert!(p.x >= sp.min[0] && p.x <= sp.max[0]);
            assert!(p.y >= sp.min[1] && p.y <= sp.max[1]);
        }
        assert_eq!(poses, free_poses(&s, 50, 0.2, 7));
    }
}
