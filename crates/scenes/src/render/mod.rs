//! CPU renderer: RGB and depth images of a [`Scene`] seen by a robot's
//! pinhole camera.
//!
//! # Camera
//!
//! The camera of a [`Camera`] at [`Pose`] `(x, y, theta)` is at
//! `(x, y, eye_height)`, looks along heading `theta` pitched down by
//! `tilt_deg`, has square pixels, a horizontal field of view of `hfov_deg`
//! (the vertical one follows from the aspect ratio) and its principal point
//! at the image centre. Pixel `(i, j)` (column, row from the top) samples
//! the ray through its centre `(i + 0.5, j + 0.5)`.
//!
//! # Output
//!
//! A [`Frame`] holds the RGB image (8-bit sRGB, row 0 at the top) and the
//! depth image: metres along the optical axis of the nearest surface, `0.0`
//! (and black) where no surface lies between the `near` and `far` planes.
//!
//! # Shading
//!
//! Every triangle is flat shaded. With `n` its unit normal (the side that
//! faces the camera: the counter-clockwise front, or for a back face drawn
//! because of [`SceneMeta::double_sided`](crate::format::SceneMeta) the
//! flipped normal) and the fixed light direction
//! `L = (0.3, 0.5, 0.8) / |(0.3, 0.5, 0.8)|` (world, z up):
//!
//! ```text
//! s     = AMBIENT + DIFFUSE * (1 + n . L) / 2      AMBIENT = 0.35, DIFFUSE = 0.65
//! s256  = round(256 * s)                          (see shade_factor)
//! out_c = (albedo_c * s256 + 128) >> 8            per channel, albedo_c in 0..=255
//! ```
//!
//! The albedo is the texel (see below) or the material's diffuse colour
//! `round(255 * Kd)`; all of this happens on the sRGB-encoded values. The
//! wrapped ("half Lambert") term gives each of the six axis directions its
//! own brightness, so that one-colour boxes still show their shape: floor
//! 0.94, ceiling 0.41, walls facing +y 0.84, +x 0.77, -x 0.58, -y 0.51.
//!
//! # Texturing
//!
//! Texture coordinates are interpolated perspective-correctly, wrap around
//! (repeat) and follow the OBJ convention (v = 0 is the bottom row of the
//! image). Texels are point sampled from a mip chain (2x2 box filter in
//! linear light per level) whose level is chosen per pixel: `level =
//! floor(log2(2 rho^2) / 2)`, i.e. about `round(log2 rho)`, where `rho` is
//! the larger of the lengths of the screen-space derivatives of the texel
//! coordinates along x and y.
//!
//! # Method
//!
//! A bounding volume hierarchy over the present triangles is culled against
//! the view frustum and walked front to back. Each triangle facing the
//! camera is clipped in camera space against the near plane and, when it
//! reaches far off screen, against a guard band 8192 pixels around the
//! image, then rasterised with exact fixed-point edge functions (top-left
//! fill rule) into a visibility buffer of `1/z` and triangle ids. A resolve
//! pass then shades each covered pixel once from per-triangle plane
//! equations of `1/z`, `u/z` and `v/z` in screen space. Each frame is
//! rendered by one thread with fixed operation order, so the output is
//! bit-identical whatever the number of threads rendering other frames.

mod bvh;
mod raster;
pub mod testscene;
mod texture;

use std::fmt;
use std::path::Path;
use std::time::Instant;

use rpf_core::Pose;
use serde::{Deserialize, Serialize};
use wide::{CmpGt, f32x4, i32x4, u32x4};

use crate::mesh::{Aabb, ObjectMask, Scene};
use raster::{Plane, Poly, RowSink, V3, raster_triangle, snap};
use texture::{MipChain, pack};

/// Ambient term of the shading formula (module docs).
pub const AMBIENT: f32 = 0.35;
/// Diffuse term of the shading formula (module docs).
pub const DIFFUSE: f32 = 0.65;
/// Unnormalised direction towards the light (world, z up).
pub const LIGHT: [f32; 3] = [0.3, 0.5, 0.8];

/// Guard band in pixels around the image: triangles reaching beyond it are
/// clipped, which bounds the fixed-point coordinates.
const GUARD_PX: f32 = 8192.0;

/// Id of pixels that no triangle covers.
const NO_TRI: u32 = u32::MAX;
/// Texture index of untextured triangles.
const NO_TEX: u32 = u32::MAX;

/// The quantised shade factor `round(256 * s)` (0..=256) of a surface with
/// unit normal `n` facing the camera (module docs).
pub fn shade_factor(n: [f32; 3]) -> u32 {
    let l = (LIGHT[0] * LIGHT[0] + LIGHT[1] * LIGHT[1] + LIGHT[2] * LIGHT[2]).sqrt();
    let ndl = (n[0] * LIGHT[0] + n[1] * LIGHT[1] + n[2] * LIGHT[2]) / l;
    let s = AMBIENT + DIFFUSE * 0.5 * (1.0 + ndl.clamp(-1.0, 1.0));
    ((s * 256.0 + 0.5) as u32).min(256)
}

/// Apply a shade factor from [`shade_factor`] to an 8-bit albedo channel.
pub fn apply_shade(albedo: u8, factor: u32) -> u8 {
    ((u32::from(albedo) * factor + 128) >> 8).min(255) as u8
}

/// Shade a packed `0x00BBGGRR` colour: `(c * s + 128) >> 8` per channel.
#[inline(always)]
fn shade_packed(c: u32, s: u32) -> u32 {
    let rb = (((c & 0x00ff_00ff) * s + 0x0080_0080) >> 8) & 0x00ff_00ff;
    let g = (((c & 0x0000_ff00) * s + 0x0000_8000) >> 8) & 0x0000_ff00;
    rb | g
}

/// Intrinsics and mounting of the robot's camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view in degrees.
    pub hfov_deg: f32,
    /// Height of the optical centre above the floor in metres.
    pub eye_height: f32,
    /// Downward pitch in degrees.
    pub tilt_deg: f32,
    /// Near clipping distance in metres (along the optical axis).
    pub near: f32,
    /// Far clipping distance in metres (along the optical axis).
    pub far: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            width: 64,
            height: 64,
            hfov_deg: 60.0,
            eye_height: 1.2,
            tilt_deg: 15.0,
            near: 0.05,
            far: 50.0,
        }
    }
}

impl Camera {
    /// Focal length in pixels (the same along x and y).
    pub fn focal_px(&self) -> f32 {
        let half = (f64::from(self.hfov_deg) * 0.5).to_radians();
        (0.5 * f64::from(self.width) / libm::tan(half)) as f32
    }

    /// Vertical field of view in degrees.
    pub fn vfov_deg(&self) -> f32 {
        let f = f64::from(self.focal_px());
        (2.0 * libm::atan(0.5 * f64::from(self.height) / f)).to_degrees() as f32
    }

    /// The camera's position and axes for a pose: `(eye, right, up,
    /// forward)`, world coordinates. A point `p` has camera coordinates
    /// `((p - eye) . right, (p - eye) . up, (p - eye) . forward)`, the last
    /// being the depth reported by the renderer; it projects to pixel
    /// coordinates `(w / 2 + f x / z, h / 2 - f y / z)` with `f` =
    /// [`Camera::focal_px`].
    pub fn frame_axes(&self, pose: &Pose) -> ([f32; 3], [f32; 3], [f32; 3], [f32; 3]) {
        let (s, c) = libm::sincos(pose.theta);
        let (st, ct) = libm::sincos(f64::from(self.tilt_deg).to_radians());
        let eye = [pose.x as f32, pose.y as f32, self.eye_height];
        let right = [s as f32, -c as f32, 0.0];
        let up = [(st * c) as f32, (st * s) as f32, ct as f32];
        let forward = [(ct * c) as f32, (ct * s) as f32, -st as f32];
        (eye, right, up, forward)
    }
}

/// What the resolve pass needs of a triangle that reached the visibility
/// buffer. Screen-space planes `[a, b, c]` take the value `a i + b j + c` at
/// pixel `(i, j)`: `s/z` and `t/z` (texel coordinates of level 0). The
/// screen derivatives of `s` are `ds/dx = z^2 (kx y + mx)` and `ds/dy =
/// z^2 (my - kx x)` (index 0; index 1 for `t`).
#[derive(Clone, Copy, Debug, Default)]
struct VisTri {
    s: [f32; 3],
    t: [f32; 3],
    kx: [f32; 2],
    mx: [f32; 2],
    my: [f32; 2],
    /// Index into the renderer's mip chains, or [`NO_TEX`].
    tex: u32,
    /// Packed shaded colour (untextured) or shade factor (textured).
    color: u32,
}

/// A rendered image with depth, plus scratch buffers reused from frame to
/// frame (no allocation in steady state).
#[derive(Clone)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB bytes, row-major, row 0 at the top, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis in metres, `0.0` where nothing is hit;
    /// same layout as `rgb` with one value per pixel.
    pub depth: Vec<f32>,
    inv_z: Vec<f32>,
    ids: Vec<u32>,
    tiles: Vec<f32>,
    tris: Vec<VisTri>,
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl Frame {
    /// A black frame of the given size.
    pub fn new(width: u32, height: u32) -> Frame {
        let n = width as usize * height as usize;
        Frame {
            width,
            height,
            rgb: vec![0; 3 * n],
            depth: vec![0.0; n],
            inv_z: vec![0.0; n],
            ids: vec![NO_TRI; n],
            tiles: vec![0.0; (width as usize).div_ceil(TILE) * (height as usize).div_ceil(TILE)],
            tris: Vec::new(),
        }
    }

    /// A frame sized for a camera.
    pub fn for_camera(camera: &Camera) -> Frame {
        Frame::new(camera.width, camera.height)
    }

    fn resize(&mut self, width: u32, height: u32) {
        let n = width as usize * height as usize;
        if self.width != width
            || self.height != height
            || self.rgb.len() != 3 * n
            || self.depth.len() != n
            || self.ids.len() != n
            || self.inv_z.len() != n
        {
            *self = Frame::new(width, height);
        }
    }

    /// The RGB pixel at column `i`, row `j`.
    pub fn pixel(&self, i: u32, j: u32) -> [u8; 3] {
        let k = 3 * (j as usize * self.width as usize + i as usize);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }

    /// The depth at column `i`, row `j`.
    pub fn depth_at(&self, i: u32, j: u32) -> f32 {
        self.depth[j as usize * self.width as usize + i as usize]
    }

    /// The RGB image as an `image` buffer.
    pub fn to_rgb_image(&self) -> image::RgbImage {
        image::RgbImage::from_raw(self.width, self.height, self.rgb.clone())
            .unwrap_or_else(|| image::RgbImage::new(self.width, self.height))
    }

    /// Write the RGB image as a PNG file.
    pub fn save_png(&self, path: impl AsRef<Path>) -> image::ImageResult<()> {
        self.to_rgb_image()
            .save_with_format(path, image::ImageFormat::Png)
    }
}

/// Per-triangle constants used before rasterisation (hot data).
#[derive(Clone, Copy, Debug)]
struct TriGeom {
    v: [[f32; 3]; 3],
    /// Unit normal of the front face.
    n: [f32; 3],
    /// Plane offset: `n . p + d = 0` on the triangle.
    d: f32,
}

/// Per-triangle constants used once a triangle covers pixels.
#[derive(Clone, Copy, Debug)]
struct TriAttr {
    /// World-space gradients of the texel coordinates s (columns) and t
    /// (rows from the top) of level 0, and their values at the origin:
    /// `s(p) = gs . p + cs`.
    gs: [f32; 3],
    cs: f32,
    gt: [f32; 3],
    ct: f32,
    tex: u32,
    /// Packed shaded colour (untextured) or shade factor (textured) of the
    /// front and the back face.
    front: u32,
    back: u32,
}

/// A scene prepared for rendering one world variant: the present objects'
/// triangles in a bounding volume hierarchy, texture mip chains and
/// per-triangle constants. Immutable, so it can be shared by threads that
/// each render into their own [`Frame`].
pub struct Renderer {
    nodes: Vec<bvh::Node>,
    geom: Vec<TriGeom>,
    attrs: Vec<TriAttr>,
    textures: Vec<MipChain>,
    double_sided: bool,
    bounds: Aabb,
}

impl fmt::Debug for Renderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Renderer")
            .field("triangles", &self.geom.len())
            .field("nodes", &self.nodes.len())
            .field("textures", &self.textures.len())
            .field("double_sided", &self.double_sided)
            .field("bounds", &self.bounds)
            .finish()
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn scale(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn srgb8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

impl Renderer {
    /// Prepare the triangles of the objects present in `present`.
    /// Zero-area and non-finite triangles are skipped; a material or
    /// texture index out of range renders mid grey or the diffuse colour.
    pub fn new(scene: &Scene, present: &ObjectMask) -> Renderer {
        let textures_in: Vec<Option<MipChain>> = scene.textures.iter().map(MipChain::new).collect();
        let mut remap = vec![NO_TEX; textures_in.len()];
        let mut textures = Vec::new();
        for (k, t) in textures_in.into_iter().enumerate() {
            if let Some(t) = t {
                remap[k] = textures.len() as u32;
                textures.push(t);
            }
        }
        let mut geom = Vec::new();
        let mut attrs = Vec::new();
        let mut boxes = Vec::new();
        let mut bounds = Aabb::EMPTY;
        for (_, tri) in scene.present_triangles(present) {
            let finite = tri.v.iter().flatten().all(|x| x.is_finite())
                && tri.uv.iter().flatten().all(|x| x.is_finite());
            let c = tri.cross();
            let len2 = dot(c, c);
            if !finite || len2.is_nan() || len2 <= 0.0 || !len2.is_finite() {
                continue;
            }
            let n = scale(c, 1.0 / len2.sqrt());
            let d = -dot(n, tri.v[0]);
            let material = scene.materials.get(tri.material as usize);
            let tex = material
                .and_then(|m| m.texture)
                .and_then(|t| remap.get(t as usize).copied())
                .unwrap_or(NO_TEX);
            let diffuse = material.map_or([0.5; 3], |m| m.diffuse);
            let rgb = pack(diffuse.map(srgb8));
            let sf = shade_factor(n);
            let sb = shade_factor(scale(n, -1.0));
            let (front, back) = if tex == NO_TEX {
                (shade_packed(rgb, sf), shade_packed(rgb, sb))
            } else {
                (sf, sb)
            };
            // Gradients of the texel coordinates over the triangle's plane.
            let (mut gs, mut cs, mut gt, mut ct) = ([0.0; 3], 0.0, [0.0; 3], 0.0);
            if tex != NO_TEX {
                let [w, h] = textures[tex as usize].size;
                let st: Vec<[f64; 2]> = tri
                    .uv
                    .iter()
                    .map(|uv| {
                        [
                            f64::from(uv[0]) * f64::from(w),
                            -f64::from(uv[1]) * f64::from(h),
                        ]
                    })
                    .collect();
                let v: Vec<[f64; 3]> = tri.v.iter().map(|p| p.map(f64::from)).collect();
                let e1 = [v[1][0] - v[0][0], v[1][1] - v[0][1], v[1][2] - v[0][2]];
                let e2 = [v[2][0] - v[0][0], v[2][1] - v[0][1], v[2][2] - v[0][2]];
                let nn = cross64(e1, e2);
                let nn2 = dot64(nn, nn);
                let a = cross64(e2, nn);
                let b = cross64(nn, e1);
                let grad = |k: usize| -> ([f32; 3], f32) {
                    let d1 = st[1][k] - st[0][k];
                    let d2 = st[2][k] - st[0][k];
                    let g = [
                        (d1 * a[0] + d2 * b[0]) / nn2,
                        (d1 * a[1] + d2 * b[1]) / nn2,
                        (d1 * a[2] + d2 * b[2]) / nn2,
                    ];
                    let mut c0 = st[0][k] - dot64(g, v[0]);
                    // Shift by whole periods so that the coordinates are
                    // at least one period above 0 over the triangle (the
                    // sampler's floor then sees small positive values).
                    let period = if k == 0 { f64::from(w) } else { f64::from(h) };
                    let lo = st.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                    c0 -= period * ((lo / period).floor() - 1.0);
                    (g.map(|x| x as f32), c0 as f32)
                };
                (gs, cs) = grad(0);
                (gt, ct) = grad(1);
            }
            let mut b = Aabb::EMPTY;
            for p in tri.v {
                b.grow(p);
            }
            bounds.union(&b);
            boxes.push(b);
            geom.push(TriGeom { v: tri.v, n, d });
            attrs.push(TriAttr {
                gs,
                cs,
                gt,
                ct,
                tex,
                front,
                back,
            });
        }
        let (nodes, order) = bvh::build(&boxes);
        let geom = order.iter().map(|&i| geom[i as usize]).collect();
        let attrs = order.iter().map(|&i| attrs[i as usize]).collect();
        Renderer {
            nodes,
            geom,
            attrs,
            textures,
            double_sided: scene.meta.double_sided,
            bounds,
        }
    }

    /// Number of triangles prepared (present, non-degenerate).
    pub fn triangle_count(&self) -> usize {
        self.geom.len()
    }

    /// Bounds of the prepared triangles.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Render the view from `pose` into `frame` (resized to the camera's
    /// size if needed, which allocates).
    pub fn render(&self, pose: &Pose, camera: &Camera, frame: &mut Frame) {
        frame.resize(camera.width, camera.height);
        let view = View::new(pose, camera);
        frame.inv_z.fill(view.inv_far);
        frame.ids.fill(NO_TRI);
        frame.tiles.fill(view.inv_far);
        frame.tris.clear();
        if !self.nodes.is_empty() && !self.geom.is_empty() && view.width > 0 && view.height > 0 {
            self.raster_pass(&view, frame);
        }
        self.resolve(&view, frame);
    }

    fn raster_pass(&self, view: &View, frame: &mut Frame) {
        let mut stack = [(0u32, 0u8); 2 * bvh::MAX_DEPTH + 4];
        let mut sp = 1;
        stack[0] = (0, (1 << 6) - 1);
        let mut target = Target {
            inv_z: &mut frame.inv_z,
            ids: &mut frame.ids,
            tiles: &mut frame.tiles,
            tris: &mut frame.tris,
        };
        while sp > 0 {
            sp -= 1;
            let (ni, mut mask) = stack[sp];
            let node = &self.nodes[ni as usize];
            if mask != 0 {
                let mut outside = false;
                for (k, p) in view.planes.iter().enumerate() {
                    if mask & (1 << k) == 0 {
                        continue;
                    }
                    // Corner farthest along the plane normal, and nearest.
                    let mut far = p[3];
                    let mut near = p[3];
                    for a in 0..3 {
                        let (hi, lo) = if p[a] >= 0.0 {
                            (node.max[a], node.min[a])
                        } else {
                            (node.min[a], node.max[a])
                        };
                        far += p[a] * hi;
                        near += p[a] * lo;
                    }
                    if far < 0.0 {
                        outside = true;
                        break;
                    }
                    if near >= 0.0 {
                        mask &= !(1 << k);
                    }
                }
                if outside {
                    continue;
                }
            }
            if target.box_occluded(view, node) {
                continue;
            }
            if node.count > 0 {
                let start = node.start as usize;
                let end = start + node.count as usize;
                for ti in start..end {
                    self.draw_triangle(ti, view, &mut target);
                }
            } else {
                // Front to back: the child on the camera's side first.
                let (first, second) = if view.forward[node.axis as usize] >= 0.0 {
                    (node.start, node.start + 1)
                } else {
                    (node.start + 1, node.start)
                };
                if sp + 2 <= stack.len() {
                    stack[sp] = (second, mask);
                    stack[sp + 1] = (first, mask);
                    sp += 2;
                }
            }
        }
    }

    #[inline(always)]
    fn draw_triangle(&self, ti: usize, view: &View, target: &mut Target<'_>) {
        let g = &self.geom[ti];
        let side = dot(g.n, view.eye) + g.d;
        let front = side > 0.0;
        if !front && (!self.double_sided || side >= 0.0 || side.is_nan()) {
            return;
        }
        let c = [view.cam(g.v[0]), view.cam(g.v[1]), view.cam(g.v[2])];
        let oc = [
            view.outcode(&c[0]),
            view.outcode(&c[1]),
            view.outcode(&c[2]),
        ];
        if oc[0] & oc[1] & oc[2] & CULL_BITS != 0 {
            return;
        }
        // 1/z over the triangle's plane: N . d / (N . V0) for camera-space
        // normal N, vertex V0 and ray direction d = (x, y, 1).
        let zv = scale(view.rot(g.n), -1.0 / side);
        let zp = view.pixel_plane(zv);
        let id = target.tris.len() as u32;
        let mut wrote = false;
        let any = oc[0] | oc[1] | oc[2];
        if any & CLIP_BITS == 0 {
            let p = c.map(|v| view.project(&v));
            wrote |= target.fill(p, zp, id, view);
        } else {
            let mut poly = Poly::triangle(c);
            if any & OUT_NEAR != 0 {
                poly.clip(Plane::Near(view.near));
            }
            if any & GUARD_BITS != 0 {
                poly.clip(Plane::Right(view.gx));
                poly.clip(Plane::Left(view.gx));
                poly.clip(Plane::Top(view.gy));
                poly.clip(Plane::Bottom(view.gy));
            }
            if poly.n >= 3 {
                let p0 = view.project(&poly.v[0]);
                let mut prev = view.project(&poly.v[1]);
                for v in &poly.v[2..poly.n] {
                    let p = view.project(v);
                    wrote |= target.fill([p0, prev, p], zp, id, view);
                    prev = p;
                }
            }
        }
        if !wrote {
            return;
        }
        let a = &self.attrs[ti];
        let mut rec = VisTri {
            tex: a.tex,
            color: if front { a.front } else { a.back },
            ..VisTri::default()
        };
        if a.tex != NO_TEX {
            // s/z = (R gs) . d + (s(eye)) * (1/z), likewise t.
            let ks = dot(a.gs, view.eye) + a.cs;
            let kt = dot(a.gt, view.eye) + a.ct;
            let rs = view.rot(a.gs);
            let rt = view.rot(a.gt);
            let sp = view.pixel_plane([rs[0] + ks * zv[0], rs[1] + ks * zv[1], rs[2] + ks * zv[2]]);
            let tp = view.pixel_plane([rt[0] + kt * zv[0], rt[1] + kt * zv[1], rt[2] + kt * zv[2]]);
            // d(s)/dx = (As iz - Az sz) / iz^2 with iz = 1/z, sz = s/z: the
            // numerator is linear in y alone; d(s)/dy's in x alone.
            let [za, zb, zc] = zp;
            rec.kx = [sp[0] * zb - za * sp[1], tp[0] * zb - za * tp[1]];
            rec.mx = [sp[0] * zc - za * sp[2], tp[0] * zc - za * tp[2]];
            rec.my = [sp[1] * zc - zb * sp[2], tp[1] * zc - zb * tp[2]];
            rec.s = sp;
            rec.t = tp;
        }
        target.tris.push(rec);
    }

    fn resolve(&self, view: &View, frame: &mut Frame) {
        let w = view.width;
        if w == 0 {
            return;
        }
        let tris = &frame.tris;
        let rows = frame
            .rgb
            .chunks_exact_mut(3 * w)
            .zip(frame.depth.chunks_exact_mut(w))
            .zip(frame.ids.chunks_exact(w).zip(frame.inv_z.chunks_exact(w)));
        for (j, ((rgb, depth), (ids, inv_z))) in rows.enumerate() {
            let y = j as u32 as f32;
            let mut i = 0;
            // Runs of pixels of one triangle.
            while i < w {
                let id = ids[i];
                let mut e = i + 1;
                while e < w && ids[e] == id {
                    e += 1;
                }
                let px = &mut rgb[3 * i..3 * e];
                let d = &mut depth[i..e];
                let iz = &inv_z[i..e];
                match tris.get(id as usize) {
                    None => {
                        px.fill(0);
                        d.fill(0.0);
                    }
                    Some(t) if t.tex == NO_TEX => {
                        let c = t.color.to_le_bytes();
                        for ((p, d), &iz) in px.chunks_exact_mut(3).zip(d.iter_mut()).zip(iz) {
                            p.copy_from_slice(&c[..3]);
                            *d = 1.0 / iz;
                        }
                    }
                    Some(t) => self.resolve_textured(t, i, y, px, d, iz),
                }
                i = e;
            }
        }
    }

    /// Shade a run of pixels of one textured triangle, starting at column
    /// `i0` of row `y`.
    #[inline(always)]
    fn resolve_textured(
        &self,
        t: &VisTri,
        i0: usize,
        y: f32,
        px: &mut [u8],
        depth: &mut [f32],
        inv_z: &[f32],
    ) {
        let Some(tex) = self.textures.get(t.tex as usize) else {
            return;
        };
        let srow = t.s[1] * y + t.s[2];
        let trow = t.t[1] * y + t.t[2];
        let lsx = t.kx[0] * y + t.mx[0];
        let ltx = t.kx[1] * y + t.mx[1];
        let rx = lsx * lsx + ltx * ltx;
        let mut x = i0 as u32 as f32;
        for ((p, d), &iz) in px.chunks_exact_mut(3).zip(depth.iter_mut()).zip(inv_z) {
            let z = 1.0 / iz;
            *d = z;
            let s = (t.s[0] * x + srow) * z;
            let tt = (t.t[0] * x + trow) * z;
            let lsy = t.my[0] - t.kx[0] * x;
            let lty = t.my[1] - t.kx[1] * x;
            let ry = lsy * lsy + lty * lty;
            let z2 = z * z;
            // 2 rho^2 and level floor(log2(2 rho^2) / 2) from its exponent.
            let r2 = 2.0 * (z2 * z2) * if rx > ry { rx } else { ry };
            let level = ((r2.to_bits() >> 23) & 0xff).saturating_sub(127) >> 1;
            let c = shade_packed(tex.sample(s, tt, level as usize), t.color);
            p.copy_from_slice(&c.to_le_bytes()[..3]);
            x += 1.0;
        }
    }
}

fn cross64(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot64(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

// Outcode bits of camera-space vertices.
const OUT_NEAR: u8 = 1;
const OUT_FAR: u8 = 2;
const OUT_LEFT: u8 = 4;
const OUT_RIGHT: u8 = 8;
const OUT_BOTTOM: u8 = 16;
const OUT_TOP: u8 = 32;
/// Outside the guard band (any side).
const OUT_GUARD: u8 = 64;
const CULL_BITS: u8 = OUT_NEAR | OUT_FAR | OUT_LEFT | OUT_RIGHT | OUT_BOTTOM | OUT_TOP;
const GUARD_BITS: u8 = OUT_GUARD;
const CLIP_BITS: u8 = OUT_NEAR | OUT_GUARD;

/// Per-frame camera constants.
struct View {
    eye: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    forward: [f32; 3],
    f: f32,
    cx: f32,
    cy: f32,
    near: f32,
    far: f32,
    inv_near: f32,
    inv_far: f32,
    /// Frustum half-widths x/z and y/z at the image border and at the
    /// guard band.
    kx: f32,
    ky: f32,
    gx: f32,
    gy: f32,
    width: usize,
    height: usize,
    /// World-space frustum planes `(n, d)`, inside when `n . p + d >= 0`:
    /// near, far, left, right, bottom, top.
    planes: [[f32; 4]; 6],
}

impl View {
    fn new(pose: &Pose, camera: &Camera) -> View {
        let (eye, right, up, forward) = camera.frame_axes(pose);
        let f = camera.focal_px();
        let cx = 0.5 * camera.width as f32;
        let cy = 0.5 * camera.height as f32;
        let near = camera.near.max(1e-4);
        let far = camera.far.max(near * 1.0001);
        let kx = cx / f;
        let ky = cy / f;
        let gx = (cx + GUARD_PX) / f;
        let gy = (cy + GUARD_PX) / f;
        let plane = |n: [f32; 3], off: f32| [n[0], n[1], n[2], off - dot(n, eye)];
        let comb = |a: f32, b: f32, u: [f32; 3]| {
            [
                a * forward[0] + b * u[0],
                a * forward[1] + b * u[1],
                a * forward[2] + b * u[2],
            ]
        };
        let planes = [
            plane(forward, -near),
            plane(scale(forward, -1.0), far),
            plane(comb(kx, 1.0, right), 0.0),
            plane(comb(kx, -1.0, right), 0.0),
            plane(comb(ky, 1.0, up), 0.0),
            plane(comb(ky, -1.0, up), 0.0),
        ];
        View {
            eye,
            right,
            up,
            forward,
            f,
            cx,
            cy,
            near,
            far,
            inv_near: 1.0 / near,
            inv_far: 1.0 / far,
            kx,
            ky,
            gx,
            gy,
            width: camera.width as usize,
            height: camera.height as usize,
            planes,
        }
    }

    /// World point to camera coordinates.
    #[inline(always)]
    fn cam(&self, p: [f32; 3]) -> V3 {
        let d = sub(p, self.eye);
        [dot(d, self.right), dot(d, self.up), dot(d, self.forward)]
    }

    /// World direction to camera coordinates.
    #[inline(always)]
    fn rot(&self, v: [f32; 3]) -> [f32; 3] {
        [dot(v, self.right), dot(v, self.up), dot(v, self.forward)]
    }

    #[inline(always)]
    fn outcode(&self, c: &V3) -> u8 {
        let [x, y, z] = *c;
        let mut o = 0;
        o |= u8::from(z < self.near) * OUT_NEAR;
        o |= u8::from(z > self.far) * OUT_FAR;
        o |= u8::from(x < -self.kx * z) * OUT_LEFT;
        o |= u8::from(x > self.kx * z) * OUT_RIGHT;
        o |= u8::from(y < -self.ky * z) * OUT_BOTTOM;
        o |= u8::from(y > self.ky * z) * OUT_TOP;
        let g = x.abs() > self.gx * z || y.abs() > self.gy * z;
        o |= u8::from(g) * OUT_GUARD;
        o
    }

    /// Camera point (in front of the near plane, inside the guard band) to
    /// snapped pixel coordinates.
    #[inline(always)]
    fn project(&self, c: &V3) -> [i64; 2] {
        let iz = self.f / c[2];
        [snap(self.cx + c[0] * iz), snap(self.cy - c[1] * iz)]
    }

    /// Screen plane `(a, b, c)` of a function `w . (x, y, 1)` of the camera
    /// ray direction, evaluated at pixel centres: `a i + b j + c`.
    #[inline(always)]
    fn pixel_plane(&self, w: [f32; 3]) -> [f32; 3] {
        let a = w[0] / self.f;
        let b = -w[1] / self.f;
        let c = w[2] + a * (0.5 - self.cx) + b * (0.5 - self.cy);
        [a, b, c]
    }
}

/// Side of the square tiles of the hierarchical depth test, in pixels.
const TILE: usize = 8;

/// The visibility buffer being written.
struct Target<'a> {
    inv_z: &'a mut [f32],
    ids: &'a mut [u32],
    /// Per tile of `TILE x TILE` pixels, the smallest (farthest) `1/z` of
    /// its pixels.
    tiles: &'a mut [f32],
    tris: &'a mut Vec<VisTri>,
}

impl Target<'_> {
    /// Depth-test and write one snapped triangle; true if a pixel passed.
    #[inline(always)]
    fn fill(&mut self, p: [[i64; 2]; 3], zp: [f32; 3], id: u32, view: &View) -> bool {
        let mut sink = Fill {
            inv_z: &mut *self.inv_z,
            ids: &mut *self.ids,
            tiles: &*self.tiles,
            width: view.width,
            tiles_x: view.width.div_ceil(TILE),
            zp,
            inv_near: view.inv_near,
            id,
            wrote: false,
            area: [0; 4],
        };
        raster_triangle(p, view.width, view.height, &mut sink);
        let (wrote, [i0, i1, j0, j1]) = (sink.wrote, sink.area);
        if wrote {
            self.update_tiles(view, i0, i1, j0, j1);
        }
        wrote
    }

    /// Is the box certainly hidden: in front of the near plane, with its
    /// nearest point behind everything already drawn over its screen
    /// rectangle (one pixel of margin, and 0.1 % in `1/z`)?
    #[inline(always)]
    fn box_occluded(&self, view: &View, node: &bvh::Node) -> bool {
        let c0 = view.cam(node.min);
        let d = sub(node.max, node.min);
        // Camera-space images of the box's edges along world x, y, z.
        let ex = [
            d[0] * view.right[0],
            d[0] * view.up[0],
            d[0] * view.forward[0],
        ];
        let ey = [
            d[1] * view.right[1],
            d[1] * view.up[1],
            d[1] * view.forward[1],
        ];
        let ez = [
            d[2] * view.right[2],
            d[2] * view.up[2],
            d[2] * view.forward[2],
        ];
        let lanes = |k: usize, base: f32| {
            let lo = f32x4::from([base, base + ex[k], base + ey[k], base + ex[k] + ey[k]]);
            (lo, lo + f32x4::from(ez[k]))
        };
        let (x0, x1) = lanes(0, c0[0]);
        let (y0, y1) = lanes(1, c0[1]);
        let (z0, z1) = lanes(2, c0[2]);
        let zmin = z0.fast_min(z1).to_array();
        let zmin = zmin[0].min(zmin[1]).min(zmin[2].min(zmin[3]));
        if zmin.is_nan() || zmin <= view.near {
            return false;
        }
        let f = f32x4::from(view.f);
        let (q0, q1) = (f / z0, f / z1);
        let (px0, px1) = (x0 * q0, x1 * q1);
        let (py0, py1) = (y0 * q0, y1 * q1);
        let pxmin = px0.fast_min(px1).to_array();
        let pxmax = px0.fast_max(px1).to_array();
        let pymin = py0.fast_min(py1).to_array();
        let pymax = py0.fast_max(py1).to_array();
        let min4 = |a: [f32; 4]| a[0].min(a[1]).min(a[2].min(a[3]));
        let max4 = |a: [f32; 4]| a[0].max(a[1]).max(a[2].max(a[3]));
        // Pixel rectangle (screen y grows downwards).
        let lo_x = view.cx + min4(pxmin) - 1.0;
        let hi_x = view.cx + max4(pxmax) + 1.0;
        let lo_y = view.cy - max4(pymax) - 1.0;
        let hi_y = view.cy - min4(pymin) + 1.0;
        let (w, h) = (view.width as f32, view.height as f32);
        if !(lo_x < w && hi_x >= 0.0 && lo_y < h && hi_y >= 0.0) {
            return false;
        }
        let tile = |v: f32, n: usize| (v.max(0.0) as usize).min(n - 1) / TILE;
        let (tx0, tx1) = (tile(lo_x, view.width), tile(hi_x, view.width));
        let (ty0, ty1) = (tile(lo_y, view.height), tile(hi_y, view.height));
        let near = 1.001 / zmin;
        let tiles_x = view.width.div_ceil(TILE);
        for ty in ty0..=ty1 {
            for &t in &self.tiles[ty * tiles_x + tx0..=ty * tiles_x + tx1] {
                if t < near {
                    return false;
                }
            }
        }
        true
    }

    /// Recompute the tiles overlapping pixels `[i0, i1] x [j0, j1]`.
    fn update_tiles(&mut self, view: &View, i0: usize, i1: usize, j0: usize, j1: usize) {
        let (w, h) = (view.width, view.height);
        let tiles_x = w.div_ceil(TILE);
        for ty in j0 / TILE..=j1 / TILE {
            for tx in i0 / TILE..=i1 / TILE {
                let (x0, y0) = (tx * TILE, ty * TILE);
                let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
                let mut m = f32::INFINITY;
                if x1 - x0 == TILE {
                    let mut v = f32x4::from(f32::INFINITY);
                    for y in y0..y1 {
                        let row = &self.inv_z[y * w + x0..y * w + x0 + TILE];
                        let (c, _) = row.as_chunks::<4>();
                        for q in c {
                            v = v.fast_min(f32x4::from(*q));
                        }
                    }
                    let a = v.to_array();
                    m = a[0].min(a[1]).min(a[2].min(a[3]));
                } else {
                    for y in y0..y1 {
                        for &z in &self.inv_z[y * w + x0..y * w + x1] {
                            m = m.min(z);
                        }
                    }
                }
                self.tiles[ty * tiles_x + tx] = m;
            }
        }
    }
}

/// Depth test and write of one triangle's pixels: `1/z` from its screen
/// plane, clamped to `1/near`, kept when nearer than the stored value.
struct Fill<'a> {
    inv_z: &'a mut [f32],
    ids: &'a mut [u32],
    tiles: &'a [f32],
    width: usize,
    tiles_x: usize,
    zp: [f32; 3],
    inv_near: f32,
    id: u32,
    wrote: bool,
    /// The pixel box given to `visible`.
    area: [usize; 4],
}

impl Fill<'_> {
    /// Depth test of rows `j0..=j1` from column `i0` on, for the pixels
    /// that pass the edge functions `w` (values at `(i0, j0)`) with steps
    /// `a` along x and `b` along y, four at a time. The pixels tested are
    /// `n` rounded up to a multiple of four, moved left if needed to stay
    /// inside the row: the exact edge tests reject the extra ones.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn kernel(
        &mut self,
        i0: usize,
        n: usize,
        j0: usize,
        j1: usize,
        w: [i32; 3],
        a: [i32; 3],
        b: [i32; 3],
    ) {
        let n4 = (n + 3) & !3;
        if n4 > self.width {
            self.narrow(i0, n, j0, j1, w, a, b);
            return;
        }
        let first = i0.min(self.width - n4);
        let back = (i0 - first) as i32;
        let za = f32x4::from(self.zp[0]);
        let inv_near = f32x4::from(self.inv_near);
        let id = u32x4::from(self.id);
        let lanes = |w: i32, a: i32| {
            let w = w - back * a;
            i32x4::from([w, w + a, w + 2 * a, w + 3 * a])
        };
        let (mut r0, mut r1, mut r2) = (lanes(w[0], a[0]), lanes(w[1], a[1]), lanes(w[2], a[2]));
        let (s0, s1, s2) = (
            i32x4::from(4 * a[0]),
            i32x4::from(4 * a[1]),
            i32x4::from(4 * a[2]),
        );
        let (b0, b1, b2) = (i32x4::from(b[0]), i32x4::from(b[1]), i32x4::from(b[2]));
        let x_first = f32x4::from(first as u32 as f32) + f32x4::from([0.0, 1.0, 2.0, 3.0]);
        let four = f32x4::from(4.0);
        let minus_one = i32x4::from(-1);
        let mut any = i32x4::from(0);
        for j in j0..=j1 {
            let start = j * self.width + first;
            let zs = &mut self.inv_z[start..start + n4];
            let is = &mut self.ids[start..start + n4];
            let zrow = f32x4::from(self.zp[1] * j as u32 as f32 + self.zp[2]);
            let (zc, _) = zs.as_chunks_mut::<4>();
            let (ic, _) = is.as_chunks_mut::<4>();
            let (mut w0, mut w1, mut w2) = (r0, r1, r2);
            let mut x = x_first;
            for (z4, i4) in zc.iter_mut().zip(ic.iter_mut()) {
                let old = f32x4::from(*z4);
                let v = (za * x + zrow).fast_min(inv_near);
                let covered = (w0 | w1 | w2).cmp_gt(minus_one);
                let pass = covered & bytemuck::cast::<f32x4, i32x4>(v.cmp_gt(old));
                any |= pass;
                let pf: f32x4 = bytemuck::cast(pass);
                let pu: u32x4 = bytemuck::cast(pass);
                *z4 = pf.blend(v, old).to_array();
                *i4 = pu.blend(id, u32x4::from(*i4)).to_array();
                w0 += s0;
                w1 += s1;
                w2 += s2;
                x += four;
            }
            r0 += b0;
            r1 += b1;
            r2 += b2;
        }
        self.wrote |= any.any();
    }

    /// The same test one pixel at a time, for images narrower than the
    /// rounded-up row.
    #[cold]
    #[allow(clippy::too_many_arguments)]
    fn narrow(
        &mut self,
        i0: usize,
        n: usize,
        j0: usize,
        j1: usize,
        mut w: [i32; 3],
        a: [i32; 3],
        b: [i32; 3],
    ) {
        for j in j0..=j1 {
            let start = j * self.width + i0;
            let zrow = self.zp[1] * j as u32 as f32 + self.zp[2];
            let [mut w0, mut w1, mut w2] = w;
            for k in 0..n {
                let v = (self.zp[0] * (i0 + k) as u32 as f32 + zrow).min(self.inv_near);
                let z = &mut self.inv_z[start + k];
                if (w0 | w1 | w2) >= 0 && v > *z {
                    *z = v;
                    self.ids[start + k] = self.id;
                    self.wrote = true;
                }
                w0 += a[0];
                w1 += a[1];
                w2 += a[2];
            }
            for e in 0..3 {
                w[e] += b[e];
            }
        }
    }
}

impl RowSink for Fill<'_> {
    /// Hierarchical depth test: the nearest `1/z` of the triangle's plane
    /// over the box (at a corner; the rounded evaluation is monotone) against
    /// the farthest of each overlapped tile.
    #[inline(always)]
    fn visible(&mut self, i0: usize, i1: usize, j0: usize, j1: usize) -> bool {
        self.area = [i0, i1, j0, j1];
        let [za, zb, zc] = self.zp;
        let x = if za > 0.0 { i1 } else { i0 } as u32 as f32;
        let y = if zb > 0.0 { j1 } else { j0 } as u32 as f32;
        let near = za * x + (zb * y + zc);
        for ty in j0 / TILE..=j1 / TILE {
            let row = &self.tiles[ty * self.tiles_x..(ty + 1) * self.tiles_x];
            for &t in &row[i0 / TILE..=i1 / TILE] {
                if t < near {
                    return true;
                }
            }
        }
        false
    }

    #[inline(always)]
    fn masked_box(
        &mut self,
        i0: usize,
        n: usize,
        j0: usize,
        j1: usize,
        w: [i32; 3],
        a: [i32; 3],
        b: [i32; 3],
    ) {
        self.kernel(i0, n, j0, j1, w, a, b);
    }

    #[inline(always)]
    fn span(&mut self, j: usize, i0: usize, i1: usize) {
        // Two edges bounding the span exactly: k >= 0 and k <= n - 1.
        let n = i1 - i0;
        self.kernel(i0, n, j, j, [0, n as i32 - 1, 0], [1, -1, 0], [0; 3]);
    }
}

/// Result of [`bench_render`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderBenchResult {
    /// Frames rendered in the timed part.
    pub frames: u64,
    /// Wall-clock seconds of the timed part.
    pub seconds: f64,
    /// `frames / seconds`.
    pub frames_per_second: f64,
}

/// Render `poses` round robin on the calling thread for at least
/// `min_seconds` (after one warm-up pass over the poses) and report the
/// rate. With no poses nothing is rendered and the rate is 0.
pub fn bench_render(
    renderer: &Renderer,
    poses: &[Pose],
    camera: &Camera,
    min_seconds: f64,
) -> RenderBenchResult {
    let mut frame = Frame::for_camera(camera);
    if poses.is_empty() {
        return RenderBenchResult {
            frames: 0,
            seconds: 0.0,
            frames_per_second: 0.0,
        };
    }
    for p in poses {
        renderer.render(p, camera, &mut frame);
        std::hint::black_box(&frame);
    }
    let start = Instant::now();
    let mut frames = 0u64;
    let mut seconds;
    loop {
        for p in poses {
            renderer.render(std::hint::black_box(p), camera, &mut frame);
            std::hint::black_box(&frame);
        }
        frames += poses.len() as u64;
        seconds = start.elapsed().as_secs_f64();
        if seconds >= min_seconds {
            break;
        }
    }
    RenderBenchResult {
        frames,
        seconds,
        frames_per_second: frames as f64 / seconds.max(1e-12),
    }
}
