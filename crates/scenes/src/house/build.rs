//! Assembling OBJ + MTL text from primitives (quads, boxes, prisms).

use std::collections::BTreeMap;
use std::fmt::Write as _;

/// One material of the MTL file.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Mtl {
    pub name: String,
    pub kd: [f32; 3],
    /// Texture path relative to the scene directory.
    pub map_kd: Option<String>,
}

/// A polygon (3 or more vertices, counter-clockwise from the front).
#[derive(Clone, Debug)]
struct Face {
    material: usize,
    verts: Vec<([f32; 3], [f32; 2])>,
}

#[derive(Clone, Debug)]
struct Object {
    name: String,
    faces: Vec<Face>,
}

/// Collects objects, faces and materials and writes them as OBJ + MTL.
#[derive(Clone, Debug, Default)]
pub(crate) struct ObjBuilder {
    objects: Vec<Object>,
    materials: Vec<Mtl>,
    material_index: BTreeMap<String, usize>,
    current: Option<usize>,
}

/// Texture-coordinate mapping for box and prism faces.
#[derive(Clone, Copy, Debug)]
pub(crate) struct UvScale(pub f32);

impl ObjBuilder {
    /// Register (or find) a material; returns its index.
    pub fn material(&mut self, m: Mtl) -> usize {
        if let Some(&i) = self.material_index.get(&m.name) {
            return i;
        }
        let i = self.materials.len();
        self.material_index.insert(m.name.clone(), i);
        self.materials.push(m);
        i
    }

    /// Start a new object; following faces belong to it.
    pub fn object(&mut self, name: &str) {
        self.objects.push(Object {
            name: name.to_string(),
            faces: Vec::new(),
        });
        self.current = Some(self.objects.len() - 1);
    }

    /// Add a polygon to the current object.
    pub fn polygon(&mut self, material: usize, verts: Vec<([f32; 3], [f32; 2])>) {
        let cur = self
            .current
            .expect("ObjBuilder::object must be called first");
        self.objects[cur].faces.push(Face { material, verts });
    }

    /// A planar quad from corner `o` spanned by edges `eu` and `ev`
    /// (front = eu x ev side). Texture coordinates: u along `eu`, v along
    /// `ev`, both in metres divided by `scale`, offset by `uv0`.
    pub fn quad(
        &mut self,
        material: usize,
        o: [f32; 3],
        eu: [f32; 3],
        ev: [f32; 3],
        uv0: [f32; 2],
        scale: [f32; 2],
    ) {
        let lu = len(eu) / scale[0];
        let lv = len(ev) / scale[1];
        let p = |a: f32, b: f32| {
            [
                o[0] + a * eu[0] + b * ev[0],
                o[1] + a * eu[1] + b * ev[1],
                o[2] + a * eu[2] + b * ev[2],
            ]
        };
        self.polygon(
            material,
            vec![
                (p(0.0, 0.0), [uv0[0], uv0[1]]),
                (p(1.0, 0.0), [uv0[0] + lu, uv0[1]]),
                (p(1.0, 1.0), [uv0[0] + lu, uv0[1] + lv]),
                (p(0.0, 1.0), [uv0[0], uv0[1] + lv]),
            ],
        );
    }

    /// An oriented box standing on z0: centre (cx, cy), half sizes (hx, hy)
    /// along its local axes rotated by `yaw`, from z0 to z1. The bottom face
    /// is omitted when the box rests on the floor (never visible).
    #[allow(clippy::too_many_arguments)]
    pub fn cuboid(
        &mut self,
        material: usize,
        cx: f32,
        cy: f32,
        yaw: f32,
        hx: f32,
        hy: f32,
        z0: f32,
        z1: f32,
        uv: UvScale,
    ) {
        let (s, c) = yaw.sin_cos();
        let ax = [c * hx, s * hx, 0.0];
        let ay = [-s * hy, c * hy, 0.0];
        let corner = |sx: f32, sy: f32, z: f32| {
            [
                cx + sx * ax[0] + sy * ay[0],
                cy + sx * ax[1] + sy * ay[1],
                z,
            ]
        };
        let h = z1 - z0;
        let sc = [uv.0, uv.0];
        let dx = [2.0 * ax[0], 2.0 * ax[1], 0.0];
        let dy = [2.0 * ay[0], 2.0 * ay[1], 0.0];
        let up = [0.0, 0.0, h];
        // Sides: -y, +x, +y, -x (counter-clockwise seen from outside).
        self.quad(
            material,
            corner(-1.0, -1.0, z0),
            dx,
            up,
            [0.0, z0 / uv.0],
            sc,
        );
        self.quad(
            material,
            corner(1.0, -1.0, z0),
            dy,
            up,
            [0.0, z0 / uv.0],
            sc,
        );
        self.quad(
            material,
            corner(1.0, 1.0, z0),
            neg(dx),
            up,
            [0.0, z0 / uv.0],
            sc,
        );
        self.quad(
            material,
            corner(-1.0, 1.0, z0),
            neg(dy),
            up,
            [0.0, z0 / uv.0],
            sc,
        );
        // Top.
        self.quad(material, corner(-1.0, -1.0, z1), dx, dy, [0.0, 0.0], sc);
        if z0 > 0.001 {
            self.quad(material, corner(-1.0, 1.0, z0), dx, neg(dy), [0.0, 0.0], sc);
        }
    }

    /// A vertical prism with `n` sides (a low-poly cylinder), radius r,
    /// possibly tapering to `r_top`.
    #[allow(clippy::too_many_arguments)]
    pub fn prism(
        &mut self,
        material: usize,
        cx: f32,
        cy: f32,
        r: f32,
        r_top: f32,
        z0: f32,
        z1: f32,
        n: usize,
        uv: UvScale,
    ) {
        let ring = |rad: f32, z: f32| -> Vec<[f32; 3]> {
            (0..n)
                .map(|k| {
                    let a = std::f32::consts::TAU * k as f32 / n as f32;
                    [cx + rad * a.cos(), cy + rad * a.sin(), z]
                })
                .collect()
        };
        let lo = ring(r, z0);
        let hi = ring(r_top, z1);
        let circ = std::f32::consts::TAU * r / uv.0;
        for k in 0..n {
            let k1 = (k + 1) % n;
            let u0 = circ * k as f32 / n as f32;
            let u1 = circ * (k + 1) as f32 / n as f32;
            self.polygon(
                material,
                vec![
                    (lo[k], [u0, z0 / uv.0]),
                    (lo[k1], [u1, z0 / uv.0]),
                    (hi[k1], [u1, z1 / uv.0]),
                    (hi[k], [u0, z1 / uv.0]),
                ],
            );
        }
        if r_top > 0.001 {
            let top: Vec<_> = hi
                .iter()
                .map(|p| (*p, [(p[0] - cx) / uv.0, (p[1] - cy) / uv.0]))
                .collect();
            self.polygon(material, top);
        }
        if z0 > 0.001 {
            let bottom: Vec<_> = lo
                .iter()
                .rev()
                .map(|p| (*p, [(p[0] - cx) / uv.0, (p[1] - cy) / uv.0]))
                .collect();
            self.polygon(material, bottom);
        }
    }

    /// A low-poly ellipsoid (latitude-longitude mesh).
    #[allow(clippy::too_many_arguments)]
    pub fn ellipsoid(
        &mut self,
        material: usize,
        c: [f32; 3],
        r: [f32; 3],
        seg: usize,
        rings: usize,
        uv: UvScale,
    ) {
        let point = |i: usize, j: usize| -> [f32; 3] {
            let phi = std::f32::consts::PI * i as f32 / rings as f32 - std::f32::consts::FRAC_PI_2;
            let th = std::f32::consts::TAU * j as f32 / seg as f32;
            [
                c[0] + r[0] * phi.cos() * th.cos(),
                c[1] + r[1] * phi.cos() * th.sin(),
                c[2] + r[2] * phi.sin(),
            ]
        };
        let tex = |p: [f32; 3]| [(p[0] + p[1]) / uv.0, p[2] / uv.0];
        for i in 0..rings {
            for j in 0..seg {
                let a = point(i, j);
                let b = point(i, j + 1);
                let cc = point(i + 1, j + 1);
                let d = point(i + 1, j);
                if i == 0 {
                    self.polygon(material, vec![(a, tex(a)), (cc, tex(cc)), (d, tex(d))]);
                } else if i + 1 == rings {
                    self.polygon(material, vec![(a, tex(a)), (b, tex(b)), (d, tex(d))]);
                } else {
                    self.polygon(
                        material,
                        vec![(a, tex(a)), (b, tex(b)), (cc, tex(cc)), (d, tex(d))],
                    );
                }
            }
        }
    }

    /// The OBJ and MTL texts. Vertices and texture coordinates are written
    /// with 4 decimals and shared within the file where equal.
    pub fn write(&self, mtl_name: &str) -> (String, String) {
        let mut obj = String::new();
        let _ = writeln!(obj, "# rpf procedural house\nmtllib {mtl_name}");
        let mut v_index: BTreeMap<String, usize> = BTreeMap::new();
        let mut vt_index: BTreeMap<String, usize> = BTreeMap::new();
        let mut body = String::new();
        let mut vs = String::new();
        for o in &self.objects {
            let _ = writeln!(body, "o {}", o.name);
            let mut current_mat = usize::MAX;
            for f in &o.faces {
                if f.material != current_mat {
                    current_mat = f.material;
                    let _ = writeln!(body, "usemtl {}", self.materials[f.material].name);
                }
                body.push('f');
                for (p, t) in &f.verts {
                    let pk = format!("{:.4} {:.4} {:.4}", fix(p[0]), fix(p[1]), fix(p[2]));
                    let n = v_index.len() + 1;
                    let vi = *v_index.entry(pk.clone()).or_insert_with(|| {
                        let _ = writeln!(vs, "v {pk}");
                        n
                    });
                    let tk = format!("{:.4} {:.4}", fix(t[0]), fix(t[1]));
                    let n = vt_index.len() + 1;
                    let ti = *vt_index.entry(tk.clone()).or_insert_with(|| {
                        let _ = writeln!(vs, "vt {tk}");
                        n
                    });
                    let _ = write!(body, " {vi}/{ti}");
                }
                body.push('\n');
            }
        }
        obj.push_str(&vs);
        obj.push_str(&body);
        let mut mtl = String::from("# rpf procedural house materials\n");
        for m in &self.materials {
            let _ = writeln!(mtl, "\nnewmtl {}", m.name);
            let _ = writeln!(mtl, "Kd {:.4} {:.4} {:.4}", m.kd[0], m.kd[1], m.kd[2]);
            if let Some(t) = &m.map_kd {
                let _ = writeln!(mtl, "map_Kd {t}");
            }
        }
        (obj, mtl)
    }
}

/// Avoid writing "-0.0000".
fn fix(x: f32) -> f32 {
    if x.abs() < 0.00005 { 0.0 } else { x }
}

fn len(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn neg(v: [f32; 3]) -> [f32; 3] {
    [-v[0], -v[1], -v[2]]
}
