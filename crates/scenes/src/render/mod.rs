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
//! flipped normal) and the scene's light ([`Lighting`], in the sidecar;
//! by default direction `L = (0.3, 0.5, 0.8) / |(0.3, 0.5, 0.8)|`, world,
//! z up, `AMBIENT = 0.35`, `DIFFUSE = 0.65`):
//!
//! ```text
//! s     = AMBIENT + DIFFUSE * (1 + n . L) / 2
//! s256  = round(256 * s)                          (see shade_factor)
//! out_c = (albedo_c * s256 + 128) >> 8            per channel, albedo_c in 0..=255
//! ```
//!
//! The albedo is the texel (see below) or the material's diffuse colour
//! `round(255 * Kd)`; all of this happens on the sRGB-encoded values. The
//! wrapped ("half Lambert") term gives each of the six axis directions its
//! own brightness, so that one-colour boxes still show their shape (under
//! the default light: floor 0.94, ceiling 0.41, walls facing +y 0.84, +x
//! 0.77, -x 0.58, -y 0.51).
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
//! [`Renderer::new`] puts the present objects' triangles in a bounding
//! volume hierarchy (binned surface area heuristic, leaves of up to 8) and
//! precomputes per triangle its plane, shade factors or shaded colour, and
//! the world-space gradients of its texel coordinates; textures become mip
//! chains. [`Renderer::render`] then, on the calling thread:
//!
//! 1. walks the hierarchy front to back, skipping nodes outside the view
//!    frustum (near and far planes included) and nodes hidden behind what
//!    is already drawn (hierarchical depth test against 8x8-pixel tiles
//!    that keep their farthest `1/z`);
//! 2. skips triangles whose back faces the camera (unless double sided),
//!    transforms the three vertices to camera space, culls triangles
//!    outside a frustum plane, clips those crossing the near plane in
//!    camera space, and those reaching beyond a guard band of 8192 pixels
//!    around the image against its sides, so that the snapped coordinates
//!    stay small;
//! 3. snaps vertices to 1/256 pixel and rasterises with exact integer edge
//!    functions and the top-left fill rule (shared edges: no cracks, no
//!    pixel twice); after a hierarchical depth test of its pixel box, each
//!    triangle's `1/z`, a plane in screen space computed from the
//!    unclipped triangle, is depth tested four pixels at a time into a
//!    visibility buffer of `1/z` and triangle ids;
//! 4. resolves each pixel once: depth `z = 1 / (1/z)`, and the colour from
//!    the triangle's shaded colour or from its screen-space planes of
//!    `s/z` and `t/z` (perspective-correct texel coordinates) and the
//!    screen derivatives of `s` and `t` (mip level), four pixels at a time
//!    for power-of-two textures.
//!
//! SIMD goes through the `wide` crate (safe, portable lanes). Each frame is
//! rendered by one thread with a fixed order of operations, so the output
//! is bit-identical whatever the number of threads rendering other frames
//! into their own [`Frame`]s; a `Frame` allocates only when its size
//! changes.

mod bvh;
mod raster;
mod resolve;
pub(crate) mod texture;
mod vbuf;

use std::fmt;
use std::path::Path;
use std::time::Instant;

use rpf_core::Pose;
use serde::{Deserialize, Serialize};
use wide::{CmpGt, CmpLt, f32x4, i32x4};

use crate::format::Lighting;
use crate::mesh::{Aabb, ObjectMask, Scene};
use raster::{MAX_POLY, Plane, Poly, V3};
use resolve::resolve_pow2;
use texture::{MipChain, pack};
use vbuf::{TILE, Target};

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
/// unit normal `n` facing the camera, under the default light (module
/// docs).
pub fn shade_factor(n: [f32; 3]) -> u32 {
    Shading::DEFAULT.factor(n)
}

/// A scene's light ([`Lighting`]) in the renderer's single precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    ambient: f32,
    diffuse: f32,
    light: [f32; 3],
}

impl Shading {
    /// The default light: [`AMBIENT`], [`DIFFUSE`], [`LIGHT`].
    pub const DEFAULT: Shading = Shading {
        ambient: AMBIENT,
        diffuse: DIFFUSE,
        light: LIGHT,
    };

    /// The shading of a sidecar's light (the default one gives
    /// [`Shading::DEFAULT`] exactly).
    pub fn of(l: &Lighting) -> Shading {
        if l.is_default() {
            return Shading::DEFAULT;
        }
        Shading {
            ambient: l.ambient as f32,
            diffuse: l.diffuse as f32,
            light: l.direction.map(|v| v as f32),
        }
    }

    /// The quantised shade factor `round(256 * s)` (0..=256) of a surface
    /// with unit normal `n` facing the camera (module docs).
    pub fn factor(&self, n: [f32; 3]) -> u32 {
        let [lx, ly, lz] = self.light;
        let l = (lx * lx + ly * ly + lz * lz).sqrt();
        let ndl = (n[0] * lx + n[1] * ly + n[2] * lz) / l;
        let s = self.ambient + self.diffuse * 0.5 * (1.0 + ndl.clamp(-1.0, 1.0));
        ((s * 256.0 + 0.5) as u32).min(256)
    }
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
    /// The image size.
    pub fn size(&self) -> rpf_core::ImageSize {
        rpf_core::ImageSize::new(self.width, self.height)
    }

    /// Focal length in pixels (the same along x and y); the field of view
    /// is taken within [0.001, 179] degrees.
    pub fn focal_px(&self) -> f32 {
        let fov = f64::from(self.hfov_deg);
        let fov = if fov.is_nan() {
            60.0
        } else {
            fov.clamp(1e-3, 179.0)
        };
        let half = (fov * 0.5).to_radians();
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

    /// The depth as a grey image: near is bright, the farthest hit dark,
    /// nothing hit black.
    pub fn depth_image(&self) -> image::GrayImage {
        let far = self.depth.iter().copied().fold(0.0f32, f32::max).max(1e-3);
        image::GrayImage::from_fn(self.width, self.height, |i, j| {
            let z = self.depth_at(i, j);
            image::Luma([if z > 0.0 {
                (255.0 * (1.0 - z / far)) as u8
            } else {
                0
            }])
        })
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
        let shading = Shading::of(&scene.meta.lighting);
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
            let sf = shading.factor(n);
            let sb = shading.factor(scale(n, -1.0));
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
        let mut stack = [0u32; 2 * bvh::MAX_DEPTH + 4];
        let mut sp = 1;
        let mut target = Target {
            inv_z: &mut frame.inv_z,
            ids: &mut frame.ids,
            tiles: &mut frame.tiles,
            tris: &mut frame.tris,
        };
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if view.box_outside(node) {
                continue;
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
                    stack[sp] = second;
                    stack[sp + 1] = first;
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
        // The three vertices in camera space, one per lane.
        let (x, y, z) = view.cam3(&g.v);
        let (cull, clip) = view.classify(x, y, z);
        if cull {
            return;
        }
        // 1/z over the triangle's plane: N . d / (N . V0) for camera-space
        // normal N, vertex V0 and ray direction d = (x, y, 1).
        let zv = scale(view.rot(g.n), -1.0 / side);
        let zp = view.pixel_plane(zv);
        let id = target.tris.len() as u32;
        let mut wrote = false;
        if clip == 0 {
            let p = view.project4(x, y, z);
            wrote |= target.fill([p[0], p[1], p[2]], zp, id, view);
        } else {
            let (xa, ya, za) = (x.to_array(), y.to_array(), z.to_array());
            let c = [0, 1, 2].map(|k| [xa[k], ya[k], za[k]]);
            let mut poly = Poly::triangle(c);
            if clip & OUT_NEAR != 0 {
                poly.clip(Plane::Near(view.near));
            }
            if clip & OUT_GUARD != 0 {
                poly.clip(Plane::Right(view.gx));
                poly.clip(Plane::Left(view.gx));
                poly.clip(Plane::Top(view.gy));
                poly.clip(Plane::Bottom(view.gy));
            }
            if poly.n >= 3 {
                // Projected with the same lane arithmetic as unclipped
                // triangles, so shared vertices snap identically.
                let mut p = [[0i64; 2]; MAX_POLY + 3];
                for k in (0..poly.n).step_by(4) {
                    let lane = |c: usize| {
                        f32x4::from([0, 1, 2, 3].map(|q| poly.v[(k + q).min(poly.n - 1)][c]))
                    };
                    let q = view.project4(lane(0), lane(1), lane(2));
                    p[k..k + 4].copy_from_slice(&q);
                }
                for k in 2..poly.n {
                    wrote |= target.fill([p[0], p[k - 1], p[k]], zp, id, view);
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
                match tris.get(id as usize) {
                    None => {
                        rgb[3 * i..3 * e].fill(0);
                        depth[i..e].fill(0.0);
                    }
                    Some(t) if t.tex == NO_TEX => {
                        let c = t.color.to_le_bytes();
                        let px = &mut rgb[3 * i..3 * e];
                        for ((p, d), &iz) in px
                            .chunks_exact_mut(3)
                            .zip(depth[i..e].iter_mut())
                            .zip(&inv_z[i..e])
                        {
                            p.copy_from_slice(&c[..3]);
                            *d = 1.0 / iz;
                        }
                    }
                    Some(t) => self.resolve_textured(t, i, e, y, rgb, depth, inv_z),
                }
                i = e;
            }
        }
    }

    /// Shade pixels `i0..i1` of row `y` (given whole), one textured
    /// triangle's run.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn resolve_textured(
        &self,
        t: &VisTri,
        i0: usize,
        i1: usize,
        y: f32,
        rgb: &mut [u8],
        depth: &mut [f32],
        inv_z: &[f32],
    ) {
        let Some(tex) = self.textures.get(t.tex as usize) else {
            return;
        };
        if let Some(offsets) = tex.pow2_offsets()
            && inv_z.len() >= 4
        {
            resolve_pow2(tex, offsets, t, i0, i1, y, rgb, depth, inv_z);
            return;
        }
        let px = &mut rgb[3 * i0..3 * i1];
        let depth = &mut depth[i0..i1];
        let inv_z = &inv_z[i0..i1];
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

/// Some vertex lies behind the near plane.
const OUT_NEAR: u8 = 1;
/// Some vertex lies outside the guard band.
const OUT_GUARD: u8 = 2;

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
    /// World-space frustum planes `n . p + d >= 0` (near, far, left,
    /// right, bottom, top and two always true), as lanes of `[nx, ny, nz,
    /// d]`.
    planes: [[f32x4; 4]; 2],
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
        let p = [
            plane(forward, -near),
            plane(scale(forward, -1.0), far),
            plane(comb(kx, 1.0, right), 0.0),
            plane(comb(kx, -1.0, right), 0.0),
            plane(comb(ky, 1.0, up), 0.0),
            plane(comb(ky, -1.0, up), 0.0),
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let soa =
            |b: usize| [0, 1, 2, 3].map(|c| f32x4::from([0, 1, 2, 3].map(|k| p[4 * b + k][c])));
        let planes = [soa(0), soa(1)];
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

    /// Is the box entirely outside one of the frustum planes? (Its corner
    /// farthest along a plane's normal gives `d + sum max(n lo, n hi)`.)
    #[inline(always)]
    fn box_outside(&self, b: &bvh::Node) -> bool {
        let mut out = 0;
        for [nx, ny, nz, d] in self.planes {
            let far =
                |n: f32x4, lo: f32, hi: f32| (n * f32x4::from(lo)).fast_max(n * f32x4::from(hi));
            let v = d
                + far(nx, b.min[0], b.max[0])
                + far(ny, b.min[1], b.max[1])
                + far(nz, b.min[2], b.max[2]);
            out |= v.cmp_lt(f32x4::from(0.0)).move_mask();
        }
        out != 0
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

    /// The three vertices of a triangle in camera space, one per lane (the
    /// fourth repeats the third), with the same arithmetic as [`View::cam`].
    #[inline(always)]
    fn cam3(&self, v: &[[f32; 3]; 3]) -> (f32x4, f32x4, f32x4) {
        let lane =
            |c: usize| f32x4::from([v[0][c], v[1][c], v[2][c], v[2][c]]) - f32x4::from(self.eye[c]);
        let (dx, dy, dz) = (lane(0), lane(1), lane(2));
        let axis =
            |a: [f32; 3]| dx * f32x4::from(a[0]) + dy * f32x4::from(a[1]) + dz * f32x4::from(a[2]);
        (axis(self.right), axis(self.up), axis(self.forward))
    }

    /// For three camera-space vertices (lanes 0 to 2): is the triangle
    /// outside one frustum plane, and which clip bits ([`OUT_NEAR`],
    /// [`OUT_GUARD`]) does any vertex have.
    #[inline(always)]
    fn classify(&self, x: f32x4, y: f32x4, z: f32x4) -> (bool, u8) {
        let (kx, ky) = (f32x4::from(self.kx), f32x4::from(self.ky));
        let (gx, gy) = (f32x4::from(self.gx), f32x4::from(self.gy));
        let m = |v: f32x4| v.move_mask() & 7;
        let near = m(z.cmp_lt(f32x4::from(self.near)));
        let planes = [
            near,
            m(z.cmp_gt(f32x4::from(self.far))),
            m(x.cmp_lt(-kx * z)),
            m(x.cmp_gt(kx * z)),
            m(y.cmp_lt(-ky * z)),
            m(y.cmp_gt(ky * z)),
        ];
        let cull = planes.contains(&7);
        let guard = m(x.abs().cmp_gt(gx * z) | y.abs().cmp_gt(gy * z));
        let clip = if near != 0 { OUT_NEAR } else { 0 } | if guard != 0 { OUT_GUARD } else { 0 };
        (cull, clip)
    }

    /// Four camera points (in front of the near plane, inside the guard
    /// band) to snapped pixel coordinates: `(w/2 + f x/z, h/2 - f y/z)` to
    /// the nearest 1/256 pixel.
    #[inline(always)]
    fn project4(&self, x: f32x4, y: f32x4, z: f32x4) -> [[i64; 2]; 4] {
        let iz = f32x4::from(self.f) / z;
        let sub = f32x4::from(256.0);
        let half = f32x4::from(0.5);
        let lim = f32x4::from(1_073_741_824.0);
        let snap = |p: f32x4| {
            let v = (p * sub + half).fast_max(-lim).fast_min(lim);
            let i = v.fast_trunc_int();
            (i + bytemuck::cast::<f32x4, i32x4>(i.round_float().cmp_gt(v))).to_array()
        };
        let px = snap(f32x4::from(self.cx) + x * iz);
        let py = snap(f32x4::from(self.cy) - y * iz);
        [0, 1, 2, 3].map(|k| [i64::from(px[k]), i64::from(py[k])])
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
