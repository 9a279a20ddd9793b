//! Procedural texture images: floors, walls, furniture surfaces and
//! pictures. Every texture is tileable where it repeats (floors, walls
//! horizontally, furniture) and deterministic for a given stream.

use rpf_core::Stream;

/// An RGB image being painted.
#[derive(Clone, Debug)]
pub(crate) struct Img {
    pub w: usize,
    pub h: usize,
    pub px: Vec<[f32; 3]>,
}

impl Img {
    pub fn new(w: usize, h: usize, c: [f32; 3]) -> Self {
        Self {
            w,
            h,
            px: vec![c; w * h],
        }
    }

    fn set(&mut self, x: usize, y: usize, c: [f32; 3]) {
        self.px[y * self.w + x] = c;
    }

    /// PNG bytes (8-bit RGB).
    pub fn png(&self) -> Vec<u8> {
        let mut raw = Vec::with_capacity(self.w * self.h * 3);
        for p in &self.px {
            for c in p {
                raw.push((c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
            }
        }
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Default,
            image::codecs::png::FilterType::Adaptive,
        );
        image::ImageEncoder::write_image(
            enc,
            &raw,
            self.w as u32,
            self.h as u32,
            image::ExtendedColorType::Rgb8,
        )
        .expect("encoding a PNG into memory cannot fail");
        out
    }
}

/// HSV (h in turns, s, v in [0, 1]) to RGB.
pub(crate) fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
    let h = h.rem_euclid(1.0) * 6.0;
    let i = h.floor();
    let f = h - i;
    let p = v * (1.0 - s);
    let q = v * (1.0 - s * f);
    let t = v * (1.0 - s * (1.0 - f));
    let (r, g, b) = match i as i32 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r as f32, g as f32, b as f32]
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Periodic value noise: lattice of `period` x `period` random values,
/// smoothly interpolated; tileable over the unit square.
#[derive(Clone, Debug)]
struct Noise {
    period: usize,
    values: Vec<f32>,
}

impl Noise {
    fn new(rng: &mut Stream, period: usize) -> Self {
        let values = (0..period * period).map(|_| rng.uniform() as f32).collect();
        Self { period, values }
    }

    /// Noise at (u, v) in [0, 1)^2 (wrapping), value in [0, 1).
    fn at(&self, u: f32, v: f32) -> f32 {
        let p = self.period as f32;
        let x = u.rem_euclid(1.0) * p;
        let y = v.rem_euclid(1.0) * p;
        let (x0, y0) = (
            x.floor() as usize % self.period,
            y.floor() as usize % self.period,
        );
        let (x1, y1) = ((x0 + 1) % self.period, (y0 + 1) % self.period);
        let (fx, fy) = (x - x.floor(), y - y.floor());
        let sx = fx * fx * (3.0 - 2.0 * fx);
        let sy = fy * fy * (3.0 - 2.0 * fy);
        let g = |a: usize, b: usize| self.values[b * self.period + a];
        let top = g(x0, y0) + (g(x1, y0) - g(x0, y0)) * sx;
        let bot = g(x0, y1) + (g(x1, y1) - g(x0, y1)) * sx;
        top + (bot - top) * sy
    }

    /// Two octaves.
    fn fbm(&self, other: &Noise, u: f32, v: f32) -> f32 {
        0.65 * self.at(u, v) + 0.35 * other.at(u, v)
    }
}

/// Kinds of floor pattern.
pub(crate) const FLOOR_KINDS: &[&str] = &["planks", "tiles", "carpet", "checker", "parquet"];
/// Kinds of wall pattern.
pub(crate) const WALL_KINDS: &[&str] =
    &["paint", "stripes", "wainscot", "wallpaper", "brick", "band"];

/// A floor texture covering `1 / repeat` metres per image side.
pub(crate) fn floor(rng: &mut Stream, kind: &str, base: [f32; 3], accent: [f32; 3]) -> Img {
    let n = 64;
    let mut img = Img::new(n, n, base);
    let fine = Noise::new(rng, 16);
    let coarse = Noise::new(rng, 4);
    match kind {
        "planks" => {
            let rows = [4usize, 6, 8][rng.index(3)];
            let shades: Vec<f32> = (0..rows).map(|_| rng.range(0.8, 1.15) as f32).collect();
            let offsets: Vec<f32> = (0..rows).map(|_| rng.uniform() as f32).collect();
            let grain = Noise::new(rng, 32);
            for y in 0..n {
                let r = y * rows / n;
                let in_row = (y * rows) % n;
                for x in 0..n {
                    let u = x as f32 / n as f32;
                    let v = y as f32 / n as f32;
                    let g = grain.at(u * 0.25 + offsets[r], v * 4.0);
                    let mut c = scale(base, shades[r] * (0.85 + 0.3 * g));
                    // Board ends every half texture, staggered by row.
                    let end = ((u + offsets[r]) * 2.0).fract();
                    if in_row < rows.max(1) / 2 + 1 || end < 0.015 {
                        c = scale(c, 0.55);
                    }
                    img.set(x, y, c);
                }
            }
        }
        "tiles" => {
            let k = [2usize, 4][rng.index(2)];
            let grout = mix(base, [0.9, 0.9, 0.88], 0.6);
            let alt = rng.bernoulli(0.5);
            for y in 0..n {
                for x in 0..n {
                    let (tx, ty) = (x * k / n, y * k / n);
                    let (ix, iy) = ((x * k) % n, (y * k) % n);
                    let cell = if alt && (tx + ty) % 2 == 1 {
                        accent
                    } else {
                        base
                    };
                    let nz = fine.at(x as f32 / n as f32, y as f32 / n as f32);
                    let mut c = scale(cell, 0.92 + 0.16 * nz);
                    if ix < 2 || iy < 2 {
                        c = grout;
                    }
                    img.set(x, y, c);
                }
            }
        }
        "carpet" => {
            let speck = Noise::new(rng, 32);
            for y in 0..n {
                for x in 0..n {
                    let (u, v) = (x as f32 / n as f32, y as f32 / n as f32);
                    let t = speck.at(u, v) * 0.6 + coarse.at(u, v) * 0.4;
                    img.set(x, y, mix(scale(base, 0.8), scale(accent, 1.1), t * t));
                }
            }
        }
        "checker" => {
            let light = mix(base, [1.0, 1.0, 1.0], 0.5);
            let dark = scale(accent, 0.6);
            for y in 0..n {
                for x in 0..n {
                    let (u, v) = (x as f32 / n as f32, y as f32 / n as f32);
                    let c = if (x * 2 / n + y * 2 / n) % 2 == 0 {
                        light
                    } else {
                        dark
                    };
                    let vein = (fine.fbm(&coarse, u, v) * 12.0).sin().abs();
                    img.set(x, y, scale(c, 0.88 + 0.12 * vein));
                }
            }
        }
        _ => {
            // Parquet: 4x4 blocks of alternating stripe direction.
            let b = n / 4;
            for y in 0..n {
                for x in 0..n {
                    let (bx, by) = (x / b, y / b);
                    let (ix, iy) = (x % b, y % b);
                    let along = if (bx + by) % 2 == 0 { ix } else { iy };
                    let strip = along * 4 / b;
                    let shade = 0.85 + 0.08 * strip as f32;
                    let nz = fine.at(x as f32 / n as f32, y as f32 / n as f32);
                    let mut c = scale(
                        mix(base, accent, 0.2 * strip as f32 / 3.0),
                        shade * (0.9 + 0.2 * nz),
                    );
                    if ix == 0 || iy == 0 {
                        c = scale(c, 0.6);
                    }
                    img.set(x, y, c);
                }
            }
        }
    }
    img
}

/// A wall texture: u repeats along the wall, v spans floor (v = 0, bottom
/// row of the image) to ceiling (v = 1, top row).
pub(crate) fn wall(rng: &mut Stream, kind: &str, base: [f32; 3], accent: [f32; 3]) -> Img {
    let (w, h) = (64usize, 128usize);
    let mut img = Img::new(w, h, base);
    let fine = Noise::new(rng, 16);
    let skirting = scale(accent, 0.5);
    let stripes = 2 + rng.index(4);
    let split = rng.range(0.3, 0.42) as f32;
    let band_lo = rng.range(0.45, 0.6) as f32;
    let band_hi = band_lo + rng.range(0.05, 0.15) as f32;
    let motif = [4usize, 8][rng.index(2)];
    for y in 0..h {
        // Height above the floor as a fraction of the wall (0 at the floor).
        let z = 1.0 - (y as f32 + 0.5) / h as f32;
        for x in 0..w {
            let u = x as f32 / w as f32;
            let nz = fine.at(u, z * 2.0);
            let mut c = scale(base, 0.94 + 0.1 * nz);
            match kind {
                "stripes" if (x * stripes * 2 / w) % 2 == 1 => {
                    c = scale(mix(base, accent, 0.5), 0.94 + 0.1 * nz);
                }
                "wainscot" => {
                    if z < split {
                        let panel = (x * 4) % w < 2;
                        c = scale(accent, if panel { 0.7 } else { 0.95 + 0.08 * nz });
                    } else if z < split + 0.015 {
                        c = scale(accent, 0.6);
                    }
                }
                "wallpaper" => {
                    let cx = (x * motif) % w;
                    let cy = (y * motif * 2) % h;
                    let dx = (cx as f32 - w as f32 / 2.0).abs() / (w as f32 / 2.0);
                    let dy = (cy as f32 - h as f32 / 2.0).abs() / (h as f32 / 2.0);
                    if dx + dy < 0.45 {
                        c = mix(c, accent, 0.7);
                    }
                }
                "brick" => {
                    let rows = 16;
                    let r = y * rows / h;
                    let iy = (y * rows) % h;
                    let off = if r % 2 == 0 { 0 } else { w / 4 };
                    let ix = (x + off) % (w / 2);
                    let b = Noise::at(
                        &fine,
                        ((x + off) / (w / 2)) as f32 / 8.0,
                        r as f32 / rows as f32,
                    );
                    c = scale(mix(base, accent, 0.3 * b), 0.9 + 0.15 * nz);
                    if iy < h / rows / 3 || ix < 2 {
                        c = [0.75, 0.73, 0.7];
                    }
                }
                "band" if z > band_lo && z < band_hi => {
                    c = scale(accent, 0.95 + 0.1 * nz);
                }
                _ => {}
            }
            if z < 0.035 {
                c = skirting;
            }
            img.set(x, y, c);
        }
    }
    img
}

/// Kinds of furniture surface.
pub(crate) fn surface(rng: &mut Stream, kind: &str, base: [f32; 3]) -> Img {
    let n = 32;
    let mut img = Img::new(n, n, base);
    let fine = Noise::new(rng, 8);
    let grain = Noise::new(rng, 16);
    for y in 0..n {
        for x in 0..n {
            let (u, v) = (x as f32 / n as f32, y as f32 / n as f32);
            let c = match kind {
                "wood" => {
                    let g = (grain.at(u * 0.5, v) * 20.0 + u * 6.0).sin() * 0.5 + 0.5;
                    scale(base, 0.8 + 0.3 * g)
                }
                "fabric" => {
                    let weave = if (x + y) % 2 == 0 { 1.0 } else { 0.9 };
                    scale(base, weave * (0.9 + 0.15 * fine.at(u, v)))
                }
                _ => scale(base, 0.93 + 0.1 * fine.at(u, v)),
            };
            img.set(x, y, c);
        }
    }
    img
}

/// An abstract picture (a landmark): not tileable, saturated colours.
pub(crate) fn picture(rng: &mut Stream) -> Img {
    let n = 32;
    let hue = rng.uniform();
    let pal: Vec<[f32; 3]> = (0..4)
        .map(|i| {
            hsv(
                hue + 0.25 * i as f64 + rng.range(-0.05, 0.05),
                rng.range(0.5, 1.0),
                rng.range(0.45, 1.0),
            )
        })
        .collect();
    let mut img = Img::new(n, n, pal[0]);
    match rng.index(5) {
        0 => {
            // Rectangles.
            for _ in 0..6 {
                let (x0, y0) = (rng.index(n), rng.index(n));
                let (x1, y1) = (
                    (x0 + 4 + rng.index(n / 2)).min(n),
                    (y0 + 4 + rng.index(n / 2)).min(n),
                );
                let c = pal[1 + rng.index(3)];
                for y in y0..y1 {
                    for x in x0..x1 {
                        img.set(x, y, c);
                    }
                }
            }
        }
        1 => {
            // Concentric circles.
            let (cx, cy) = (
                rng.range(0.3, 0.7) * n as f64,
                rng.range(0.3, 0.7) * n as f64,
            );
            let ring = rng.range(2.0, 5.0);
            for y in 0..n {
                for x in 0..n {
                    let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                    img.set(x, y, pal[(d / ring) as usize % 4]);
                }
            }
        }
        2 => {
            // Landscape: sky, hills, sun.
            let horizon = rng.range(0.4, 0.7) * n as f64;
            let sky = hsv(rng.range(0.5, 0.65), 0.5, 0.95);
            let (sx, sy) = (
                rng.range(0.2, 0.8) * n as f64,
                rng.range(0.1, 0.3) * n as f64,
            );
            for y in 0..n {
                for x in 0..n {
                    let hill = horizon + 3.0 * ((x as f64) * 0.3 + hue * 10.0).sin();
                    let c = if (y as f64) > hill {
                        pal[1]
                    } else if ((x as f64 - sx).powi(2) + (y as f64 - sy).powi(2)).sqrt() < 4.0 {
                        [1.0, 0.9, 0.3]
                    } else {
                        sky
                    };
                    img.set(x, y, c);
                }
            }
        }
        3 => {
            // Diagonal stripes.
            let width = 2 + rng.index(5);
            let dir = rng.bernoulli(0.5);
            for y in 0..n {
                for x in 0..n {
                    let k = if dir { x + y } else { x + n - y };
                    img.set(x, y, pal[(k / width) % 4]);
                }
            }
        }
        _ => {
            // Blobs.
            let a = Noise::new(rng, 4);
            let b = Noise::new(rng, 8);
            for y in 0..n {
                for x in 0..n {
                    let t = a.fbm(&b, x as f32 / n as f32, y as f32 / n as f32);
                    img.set(x, y, pal[((t * 4.0) as usize).min(3)]);
                }
            }
        }
    }
    // A dark frame.
    for i in 0..n {
        for (x, y) in [(i, 0), (i, n - 1), (0, i), (n - 1, i)] {
            img.set(x, y, [0.12, 0.1, 0.08]);
        }
    }
    img
}

/// Sky seen through a window.
pub(crate) fn window(rng: &mut Stream) -> Img {
    let n = 32;
    let top = hsv(rng.range(0.55, 0.62), rng.range(0.3, 0.6), 1.0);
    let bottom = hsv(rng.range(0.2, 0.35), 0.4, 0.7);
    let mut img = Img::new(n, n, top);
    for y in 0..n {
        for x in 0..n {
            let t = y as f32 / n as f32;
            let mut c = mix(top, [0.95, 0.97, 1.0], t);
            if t > 0.75 {
                c = bottom;
            }
            if x == n / 2 || y == n / 2 || x < 2 || y < 2 || x >= n - 2 || y >= n - 2 {
                c = [0.95, 0.95, 0.93];
            }
            img.set(x, y, c);
        }
    }
    img
}
