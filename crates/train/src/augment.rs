//! Photometric augmentation of the training images (`[augment]` in a train
//! config): brightness, contrast, saturation and hue jitter, a box blur and
//! pixel noise, applied to the memory (reference) and observation images
//! of every episode of a batch before it reaches the network.
//!
//! # What is drawn
//!
//! Per episode, one set of parameters, shared by its reference and its
//! observations (one house, one light): a brightness factor in `[1 - b, 1 +
//! b]`, a contrast factor in `[1 - c, 1 + c]`, a saturation factor in `[1 -
//! s, 1 + s]`, a hue rotation in `[-h, h]` turns, a noise deviation in
//! `[0, noise]` (0-255 units) and, with probability `blur`, a 3x3 box blur.
//! The parameters come from the stream `("rpf augment v1", [seed, step,
//! reference key])`, so that episodes whose references are identical (roll-
//! outs of one demonstration) keep identical references after augmentation
//! and are still stored once in the batch; the noise of the observations
//! also depends on the episode's own seed.
//!
//! # Per pixel (values in [0, 1], in this order)
//!
//! ```text
//! blur        3x3 box mean, edges clamped            (when drawn)
//! brightness  x = x * b
//! contrast    x = m + (x - m) * c                    m: the image's mean luma
//! saturation  x = y + (x - y) * s                    y: the pixel's luma
//! hue         rotate (I, Q) of YIQ by the angle
//! noise       x = x + N(0, sigma / 255)              per channel
//! ```
//!
//! then clamped to [0, 1] and rounded to 8 bits. Each image is computed on
//! its own, in a fixed order: the result is the same whatever the number of
//! threads.

use rayon::prelude::*;
use rpf_core::Stream;
use rpf_shards::EpisodeRecord;
use serde::{Deserialize, Serialize};

/// `[augment]`: the ranges of the photometric jitter (each 0 turns it off).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    /// Brightness factors are drawn in `[1 - brightness, 1 + brightness]`.
    #[serde(default)]
    pub brightness: f64,
    /// Contrast factors are drawn in `[1 - contrast, 1 + contrast]`.
    #[serde(default)]
    pub contrast: f64,
    /// Saturation factors are drawn in `[1 - saturation, 1 + saturation]`.
    #[serde(default)]
    pub saturation: f64,
    /// Hue rotations are drawn in `[-hue, hue]` turns.
    #[serde(default)]
    pub hue: f64,
    /// Noise deviations are drawn in `[0, noise]` (0-255 units).
    #[serde(default)]
    pub noise: f64,
    /// Probability of a 3x3 box blur.
    #[serde(default)]
    pub blur: f64,
}

impl AugmentConfig {
    /// Why the ranges are unusable, if they are.
    pub fn problem(&self) -> Option<String> {
        let unit = [
            ("brightness", self.brightness),
            ("contrast", self.contrast),
            ("saturation", self.saturation),
            ("blur", self.blur),
        ];
        for (name, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Some(format!("augment.{name} = {v} must lie in [0, 1]"));
            }
        }
        if !(0.0..=0.5).contains(&self.hue) {
            return Some(format!(
                "augment.hue = {} must lie in [0, 0.5] turns",
                self.hue
            ));
        }
        if !(0.0..=64.0).contains(&self.noise) {
            return Some(format!(
                "augment.noise = {} must lie in [0, 64]",
                self.noise
            ));
        }
        None
    }
}

/// One episode's draw (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Params {
    brightness: f32,
    contrast: f32,
    saturation: f32,
    /// cos and sin of the hue rotation.
    hue: (f32, f32),
    sigma: f32,
    blur: bool,
}

impl Params {
    fn draw(cfg: &AugmentConfig, rng: &mut Stream) -> Params {
        let mut around_one = |r: f64| 1.0 + rng.range(-r, r) as f32;
        let brightness = around_one(cfg.brightness);
        let contrast = around_one(cfg.contrast);
        let saturation = around_one(cfg.saturation);
        let angle = rng.range(-cfg.hue, cfg.hue) * std::f64::consts::TAU;
        let sigma = rng.range(0.0, cfg.noise) as f32 / 255.0;
        let blur = rng.bernoulli(cfg.blur);
        Params {
            brightness,
            contrast,
            saturation,
            hue: (angle.cos() as f32, angle.sin() as f32),
            sigma,
            blur,
        }
    }
}

/// Augment the images of `records` in place for optimisation step `step`.
pub fn augment(cfg: &AugmentConfig, seed: u64, step: u64, records: &mut [EpisodeRecord]) {
    records.par_iter_mut().for_each(|r| {
        let key = crate::data::reference_key(r);
        let k = &key.0;
        let word = |i: usize| u64::from_le_bytes(k[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
        let mut rng = Stream::derive("rpf augment v1", &[seed, step, word(0), word(1)]);
        let p = Params::draw(cfg, &mut rng);
        let (h, w) = (usize::from(r.height), usize::from(r.width));
        let mut ref_noise = rng.child("reference", &[]);
        for img in r.ref_images.chunks_exact_mut(h * w * 3) {
            apply(&p, img, h, w, &mut ref_noise);
        }
        let mut obs_noise = rng.child("observations", &[r.seed, r.episode]);
        for img in r.obs_images.chunks_exact_mut(h * w * 3) {
            apply(&p, img, h, w, &mut obs_noise);
        }
    });
}

/// Rec. 601 luma.
fn luma(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// Augment one `[h, w, 3]` image.
fn apply(p: &Params, img: &mut [u8], h: usize, w: usize, rng: &mut Stream) {
    let mut px: Vec<[f32; 3]> = img
        .chunks_exact(3)
        .map(|c| [0, 1, 2].map(|k| f32::from(c[k]) / 255.0))
        .collect();
    if p.blur {
        px = box_blur(&px, h, w);
    }
    let mean = px.iter().map(|&c| luma(c)).sum::<f32>() / px.len().max(1) as f32;
    let (cos, sin) = p.hue;
    for (c, out) in px.iter().zip(img.chunks_exact_mut(3)) {
        let mut v = c.map(|x| x * p.brightness);
        let m = mean * p.brightness;
        v = v.map(|x| m + (x - m) * p.contrast);
        let y = luma(v);
        v = v.map(|x| y + (x - y) * p.saturation);
        if sin != 0.0 {
            // YIQ: rotate the chroma plane.
            let y = luma(v);
            let i = 0.596 * v[0] - 0.274 * v[1] - 0.322 * v[2];
            let q = 0.211 * v[0] - 0.523 * v[1] + 0.312 * v[2];
            let (i, q) = (i * cos - q * sin, i * sin + q * cos);
            v = [
                y + 0.956 * i + 0.621 * q,
                y - 0.272 * i - 0.647 * q,
                y - 1.106 * i + 1.703 * q,
            ];
        }
        for k in 0..3 {
            let n = if p.sigma > 0.0 {
                rng.normal() as f32 * p.sigma
            } else {
                0.0
            };
            out[k] = ((v[k] + n).clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
}

/// 3x3 box mean with clamped edges.
fn box_blur(px: &[[f32; 3]], h: usize, w: usize) -> Vec<[f32; 3]> {
    let mut out = vec![[0.0; 3]; px.len()];
    for y in 0..h {
        for x in 0..w {
            let mut s = [0.0f32; 3];
            for dy in [-1i64, 0, 1] {
                for dx in [-1i64, 0, 1] {
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                    let c = px[yy * w + xx];
                    for k in 0..3 {
                        s[k] += c[k];
                    }
                }
            }
            out[y * w + x] = s.map(|v| v / 9.0);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(cfg: &AugmentConfig, seed: u64) -> Params {
        Params::draw(cfg, &mut Stream::derive("test", &[seed]))
    }

    #[test]
    fn zero_ranges_leave_images_as_they_are() {
        let cfg = AugmentConfig {
            brightness: 0.0,
            contrast: 0.0,
            saturation: 0.0,
            hue: 0.0,
            noise: 0.0,
            blur: 0.0,
        };
        let p = params(&cfg, 1);
        let mut img: Vec<u8> = (0..4 * 4 * 3).map(|i| (i * 13 % 256) as u8).collect();
        let before = img.clone();
        apply(&p, &mut img, 4, 4, &mut Stream::derive("n", &[0]));
        assert_eq!(img, before);
    }

    #[test]
    fn each_jitter_does_what_it_says() {
        let none = AugmentConfig {
            brightness: 0.0,
            contrast: 0.0,
            saturation: 0.0,
            hue: 0.0,
            noise: 0.0,
            blur: 0.0,
        };
        let grey_red = || {
            let mut v = Vec::new();
            for i in 0..16 {
                v.extend(if i % 2 == 0 {
                    [200u8, 60, 60]
                } else {
                    [90, 90, 90]
                });
            }
            v
        };
        let run = |p: Params| {
            let mut img = grey_red();
            apply(&p, &mut img, 4, 4, &mut Stream::derive("n", &[0]));
            img
        };
        let base = params(&none, 0);
        // Brightness scales every channel.
        let dim = run(Params {
            brightness: 0.5,
            ..base
        });
        assert!((i32::from(dim[0]) - 100).abs() <= 1 && (i32::from(dim[3]) - 45).abs() <= 1);
        // Zero saturation makes every pixel grey.
        let grey = run(Params {
            saturation: 0.0,
            ..base
        });
        assert!(
            grey.chunks(3)
                .all(|c| c[0].abs_diff(c[1]) <= 1 && c[1].abs_diff(c[2]) <= 1)
        );
        // Zero contrast makes every pixel the mean luma.
        let flat = run(Params {
            contrast: 0.0,
            saturation: 0.0,
            ..base
        });
        assert!(flat.chunks(3).all(|c| c[0].abs_diff(flat[0]) <= 1));
        // A hue half turn moves red away from red; luma stays.
        let half = std::f32::consts::PI;
        let turned = run(Params {
            hue: (half.cos(), half.sin()),
            ..base
        });
        assert!(turned[0] < 150 && turned[1] > 60);
        // Blur mixes neighbours.
        let blurred = run(Params { blur: true, ..base });
        assert!(blurred[0] < 200 && blurred[3] > 90);
        // Noise changes pixels, and the same stream gives the same noise.
        let noisy = Params {
            sigma: 10.0 / 255.0,
            ..base
        };
        assert_ne!(run(noisy), grey_red());
        assert_eq!(run(noisy), run(noisy));
    }

    #[test]
    fn out_of_range_settings_are_named() {
        let mut c = AugmentConfig {
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.05,
            noise: 4.0,
            blur: 0.2,
        };
        assert!(c.problem().is_none());
        c.saturation = 1.5;
        assert!(c.problem().unwrap().contains("augment.saturation"));
        c.saturation = 0.2;
        c.hue = 0.7;
        assert!(c.problem().unwrap().contains("augment.hue"));
        c.hue = 0.05;
        c.noise = -1.0;
        assert!(c.problem().unwrap().contains("augment.noise"));
    }
}
