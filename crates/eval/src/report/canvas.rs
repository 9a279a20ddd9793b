//! A tiny two-backend canvas: every drawing call is written both as SVG
//! (vector, real text) and into an RGB raster (PNG, 8x8 bitmap font), so
//! that plots come out identically in both formats without system fonts.

use std::fmt::Write as _;

use image::{Rgb, RgbImage};

/// An RGB colour.
pub type Color = [u8; 3];

/// Where text is anchored horizontally.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    /// Text starts at x.
    Start,
    /// Text is centred on x.
    Middle,
    /// Text ends at x.
    End,
}

/// A canvas drawing to SVG and PNG at once.
#[derive(Debug)]
pub struct Canvas {
    w: u32,
    h: u32,
    svg: String,
    img: RgbImage,
}

fn hex(c: Color) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Canvas {
    /// A white canvas.
    pub fn new(w: u32, h: u32) -> Self {
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Helvetica, Arial, sans-serif">"#
        );
        let _ = writeln!(svg, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        Self {
            w,
            h,
            svg,
            img: RgbImage::from_pixel(w, h, Rgb([255, 255, 255])),
        }
    }

    fn blend(&mut self, x: i64, y: i64, c: Color, a: f32) {
        if x < 0 || y < 0 || x >= i64::from(self.w) || y >= i64::from(self.h) {
            return;
        }
        let p = self.img.get_pixel_mut(x as u32, y as u32);
        for k in 0..3 {
            p.0[k] = (f32::from(p.0[k]) * (1.0 - a) + f32::from(c[k]) * a).round() as u8;
        }
    }

    /// A polyline of `width` pixels.
    pub fn polyline(&mut self, pts: &[(f64, f64)], c: Color, width: f64, dashed: bool) {
        if pts.len() < 2 {
            return;
        }
        let mut d = String::new();
        for (i, p) in pts.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.1},{:.1}",
                if i == 0 { "M" } else { " L" },
                p.0,
                p.1
            );
        }
        let dash = if dashed {
            r#" stroke-dasharray="4 3""#
        } else {
            ""
        };
        let _ = writeln!(
            self.svg,
            r#"<path d="{d}" fill="none" stroke="{}" stroke-width="{width}" stroke-linejoin="round"{dash}/>"#,
            hex(c)
        );
        let r = (width / 2.0).max(0.5);
        for s in pts.windows(2) {
            let (x0, y0) = s[0];
            let (x1, y1) = s[1];
            let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
            let n = (len * 2.0).ceil().max(1.0) as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                if dashed && ((t * len) as i64 / 4) % 2 == 1 {
                    continue;
                }
                let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                self.dot(x, y, r, c, 1.0);
            }
        }
    }

    fn dot(&mut self, x: f64, y: f64, r: f64, c: Color, a: f32) {
        let (x0, x1) = ((x - r).floor() as i64, (x + r).ceil() as i64);
        let (y0, y1) = ((y - r).floor() as i64, (y + r).ceil() as i64);
        for py in y0..=y1 {
            for px in x0..=x1 {
                let d = ((px as f64 + 0.5 - x).powi(2) + (py as f64 + 0.5 - y).powi(2)).sqrt();
                let cov = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                if cov > 0.0 {
                    self.blend(px, py, c, cov * a);
                }
            }
        }
    }

    /// A filled circle (marker).
    pub fn circle(&mut self, x: f64, y: f64, r: f64, c: Color) {
        let _ = writeln!(
            self.svg,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r}" fill="{}"/>"#,
            hex(c)
        );
        self.dot(x, y, r, c, 1.0);
    }

    /// A filled polygon with opacity `alpha`.
    pub fn polygon(&mut self, pts: &[(f64, f64)], c: Color, alpha: f32) {
        if pts.len() < 3 {
            return;
        }
        let mut d = String::new();
        for (i, p) in pts.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.1},{:.1}",
                if i == 0 { "M" } else { " L" },
                p.0,
                p.1
            );
        }
        let _ = writeln!(
            self.svg,
            r#"<path d="{d} Z" fill="{}" fill-opacity="{alpha}" stroke="none"/>"#,
            hex(c)
        );
        let ymin = pts
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i64;
        let ymax = pts
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(f64::from(self.h)) as i64;
        let mut xs = Vec::new();
        for y in ymin..ymax {
            let yc = y as f64 + 0.5;
            xs.clear();
            for i in 0..pts.len() {
                let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
                if (a.1 <= yc) != (b.1 <= yc) {
                    xs.push(a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0));
                }
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                for x in pair[0].round() as i64..pair[1].round() as i64 {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    /// An axis-aligned rectangle outline or fill.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, c: Color, fill: bool) {
        if fill {
            let _ = writeln!(
                self.svg,
                r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{}"/>"#,
                hex(c)
            );
            for py in y.round() as i64..(y + h).round() as i64 {
                for px in x.round() as i64..(x + w).round() as i64 {
                    self.blend(px, py, c, 1.0);
                }
            }
        } else {
            self.polyline(
                &[(x, y), (x + w, y), (x + w, y + h), (x, y + h), (x, y)],
                c,
                1.0,
                false,
            );
        }
    }

    /// Text with its baseline at y; `size` is the SVG font size (the
    /// raster font is 8 px per glyph, doubled from size 14 up).
    pub fn text(&mut self, x: f64, y: f64, s: &str, size: f64, c: Color, anchor: Anchor) {
        let a = match anchor {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        };
        let _ = writeln!(
            self.svg,
            r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}" fill="{}" text-anchor="{a}">{}</text>"#,
            hex(c),
            esc(s)
        );
        let scale: i64 = if size >= 14.0 { 2 } else { 1 };
        let gw = 8 * scale;
        let width = s.chars().count() as i64 * gw;
        let x0 = match anchor {
            Anchor::Start => x as i64,
            Anchor::Middle => x as i64 - width / 2,
            Anchor::End => x as i64 - width,
        };
        let top = y as i64 - 7 * scale;
        for (i, ch) in s.chars().enumerate() {
            let code = ch as usize;
            let glyph = if code < 128 {
                font8x8::legacy::BASIC_LEGACY[code]
            } else {
                font8x8::legacy::BASIC_LEGACY[b'?' as usize]
            };
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.blend(
                                    x0 + i as i64 * gw + col * scale + dx,
                                    top + row as i64 * scale + dy,
                                    c,
                                    1.0,
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// Paste an image (SVG: embedded as PNG data is not supported; the
    /// SVG gets a grey placeholder rectangle).
    pub fn image(&mut self, x: u32, y: u32, src: &RgbImage) {
        let _ = writeln!(
            self.svg,
            r##"<rect x="{x}" y="{y}" width="{}" height="{}" fill="#dddddd"/>"##,
            src.width(),
            src.height()
        );
        image::imageops::overlay(&mut self.img, src, i64::from(x), i64::from(y));
    }

    /// Finish: (SVG text, raster image).
    pub fn finish(mut self) -> (String, RgbImage) {
        self.svg.push_str("</svg>\n");
        (self.svg, self.img)
    }
}
