//! Local features of the classical baselines: FAST-9 corners with BRIEF
//! descriptors (both from `imageproc`), and exact brute-force Hamming
//! matching.
//!
//! **Detection.** The RGB image is converted to 8-bit luma (BT.601 weights,
//! integer arithmetic). FAST-9 corners ([`imageproc::corners::corners_fast9`])
//! at a fixed threshold are kept where a BRIEF patch fits entirely inside
//! the image, thinned by non-maximum suppression of their scores
//! ([`imageproc::suppress::local_maxima`]) and the strongest
//! [`FeatureConfig::max_features`] are kept (ties broken by position, so the
//! selection is a pure function of the image).
//!
//! **Description.** 256-bit BRIEF ([`imageproc::binary_descriptors::brief`])
//! over the 31 x 31 patch around each corner, unrotated: the robot's camera
//! never rolls, so rotation invariance would only cost discrimination. The
//! test pairs are drawn once from a fixed [`Stream`] (isotropic Gaussian
//! around the patch centre, sigma 6.6 px as in imageproc's default), never
//! from a thread RNG, so descriptors are identical across runs and threads.
//!
//! **Matching.** Exhaustive nearest neighbour in Hamming distance with a
//! distance cap; [`match_mutual`] keeps pairs that are each other's nearest
//! neighbour. Ties go to the lower index. Exact and deterministic, which
//! imageproc's hashing matcher is not without care (it is approximate); at
//! a few hundred features per image exhaustive search is cheap.

use image::GrayImage;
use imageproc::binary_descriptors::brief::{TestPair, brief};
use imageproc::corners::{Corner, corners_fast9};
use imageproc::point::Point;
use imageproc::suppress::local_maxima;
use rpf_core::Stream;
use rpf_scenes::Frame;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// Descriptor length in bits.
pub const DESCRIPTOR_BITS: usize = 256;

/// Radius of the BRIEF patch (imageproc's patch is 31 x 31 pixels).
const PATCH_RADIUS: u32 = 15;

/// Label of the stream that draws the BRIEF test pairs.
pub const BRIEF_PAIRS_STREAM: &str = "rpf-eval brief pairs v1";

/// A 256-bit binary descriptor.
pub type Descriptor = [u64; 4];

/// Hamming distance between two descriptors.
#[inline]
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    (a[0] ^ b[0]).count_ones()
        + (a[1] ^ b[1]).count_ones()
        + (a[2] ^ b[2]).count_ones()
        + (a[3] ^ b[3]).count_ones()
}

/// Parameters of corner detection.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureConfig {
    /// FAST-9 intensity threshold (0..255).
    pub fast_threshold: u8,
    /// Radius (pixels) of the non-maximum suppression of corner scores.
    pub nms_radius: u32,
    /// Most corners kept per image (the strongest).
    pub max_features: usize,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            fast_threshold: 12,
            nms_radius: 2,
            max_features: 200,
        }
    }
}

/// Keypoints and descriptors of one image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Features {
    /// Keypoint pixel (column, row), integer positions of the corners.
    pub pixels: Vec<[u32; 2]>,
    /// One descriptor per keypoint.
    pub descriptors: Vec<Descriptor>,
}

impl Features {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// No feature at all.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Image coordinates of keypoint `i`: the centre of its pixel, the
    /// convention of the renderer's rays.
    pub fn point(&self, i: usize) -> [f64; 2] {
        let [x, y] = self.pixels[i];
        [f64::from(x) + 0.5, f64::from(y) + 0.5]
    }
}

/// A FAST + BRIEF extractor with fixed test pairs.
#[derive(Clone, Debug)]
pub struct Extractor {
    config: FeatureConfig,
    pairs: Vec<TestPair>,
}

impl Extractor {
    /// An extractor whose BRIEF test pairs come from
    /// `Stream::derive("rpf-eval brief pairs v1", [0])`.
    pub fn new(config: FeatureConfig) -> Extractor {
        let mut rng = Stream::derive(BRIEF_PAIRS_STREAM, &[0]);
        let diameter = 2 * PATCH_RADIUS + 1;
        let centre = f64::from(PATCH_RADIUS) + 1.0;
        let mut coord = || loop {
            let v = centre + 6.6 * rng.normal();
            if v >= 0.0 && v < f64::from(diameter) {
                return v as u32;
            }
        };
        let pairs = (0..DESCRIPTOR_BITS)
            .map(|_| {
                let (x0, y0, x1, y1) = (coord(), coord(), coord(), coord());
                TestPair {
                    p0: Point::new(x0, y0),
                    p1: Point::new(x1, y1),
                }
            })
            .collect();
        Extractor { config, pairs }
    }

    /// The detection parameters.
    pub fn config(&self) -> &FeatureConfig {
        &self.config
    }

    /// Corners kept for description: inside the patch margin, local maxima
    /// of their score, strongest first.
    pub fn detect(&self, gray: &GrayImage) -> Vec<Corner> {
        let (w, h) = gray.dimensions();
        // BRIEF needs PATCH_RADIUS + 1 pixels on the low side; its box
        // averages reach 4 more pixels on the high side.
        let lo = PATCH_RADIUS + 1;
        if w < 2 * lo + 4 || h < 2 * lo + 4 {
            return Vec::new();
        }
        let (xmax, ymax) = (w - lo - 4, h - lo - 4);
        // FAST reads a circle of radius 3: scan only the crop that can hold
        // kept corners.
        let (cx0, cy0) = (lo - 3, lo - 3);
        let crop =
            image::imageops::crop_imm(gray, cx0, cy0, xmax + 4 - cx0, ymax + 4 - cy0).to_image();
        let corners: Vec<Corner> = corners_fast9(&crop, self.config.fast_threshold)
            .into_iter()
            .map(|c| Corner::new(c.x + cx0, c.y + cy0, c.score))
            .filter(|c| c.x >= lo && c.y >= lo && c.x <= xmax && c.y <= ymax)
            .collect();
        let mut kept = local_maxima(&corners, self.config.nms_radius);
        kept.sort_by(|a, b| {
            b.score
                .total_cmp(&a.score)
                .then(a.y.cmp(&b.y))
                .then(a.x.cmp(&b.x))
        });
        kept.truncate(self.config.max_features);
        kept
    }

    /// Detect and describe.
    pub fn extract(&self, gray: &GrayImage) -> Result<Features, EvalError> {
        let corners = self.detect(gray);
        self.describe(gray, &corners)
    }

    /// Detect and describe an RGB frame.
    pub fn extract_frame(&self, frame: &Frame) -> Result<Features, EvalError> {
        self.extract(&to_gray(frame))
    }

    /// BRIEF descriptors of given corners (which must respect the patch
    /// margin, as those of [`Extractor::detect`] do).
    pub fn describe(&self, gray: &GrayImage, corners: &[Corner]) -> Result<Features, EvalError> {
        if corners.is_empty() {
            return Ok(Features::default());
        }
        let points: Vec<Point<u32>> = corners.iter().map(|c| Point::new(c.x, c.y)).collect();
        let (desc, _) =
            brief(gray, &points, DESCRIPTOR_BITS, Some(&self.pairs)).map_err(|message| {
                EvalError::Policy {
                    policy: "features".into(),
                    message: format!("BRIEF failed: {message}"),
                }
            })?;
        let mut out = Features {
            pixels: Vec::with_capacity(desc.len()),
            descriptors: Vec::with_capacity(desc.len()),
        };
        for d in desc {
            let mut words = [0u64; 4];
            for (k, chunk) in d.bits.iter().take(2).enumerate() {
                words[2 * k] = *chunk as u64;
                words[2 * k + 1] = (*chunk >> 64) as u64;
            }
            out.pixels.push([d.corner.x, d.corner.y]);
            out.descriptors.push(words);
        }
        Ok(out)
    }
}

/// 8-bit luma of an RGB frame: (77 R + 150 G + 29 B + 128) >> 8.
pub fn to_gray(frame: &Frame) -> GrayImage {
    let data: Vec<u8> = frame
        .rgb
        .chunks_exact(3)
        .map(|p| {
            ((77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2]) + 128) >> 8) as u8
        })
        .collect();
    GrayImage::from_raw(frame.width, frame.height, data)
        .unwrap_or_else(|| GrayImage::new(frame.width, frame.height))
}

/// The nearest descriptor of `set` to `d` within `max_distance` (inclusive):
/// (index, distance); the lower index wins ties.
///
/// Candidates are screened on their first 64 bits: one whose first word
/// differs in more than `max_distance / 4 + 10` bits is skipped. A
/// descriptor within `max_distance` has about a quarter of its differences
/// in that word, so the screen practically never drops a match (for
/// `max_distance` = 50 it needs 23 of at most 50 differences to fall in one
/// quarter of the bits), while unrelated descriptors (32 +- 4 differences
/// per word) are rejected after one word, which makes the search about
/// three times faster.
#[inline]
pub fn nearest(d: &Descriptor, set: &[Descriptor], max_distance: u32) -> Option<(usize, u32)> {
    let gate = max_distance / 4 + 10;
    let mut best = (usize::MAX, max_distance + 1);
    for (i, s) in set.iter().enumerate() {
        let h0 = (d[0] ^ s[0]).count_ones();
        if h0 > gate {
            continue;
        }
        let h = h0
            + (d[1] ^ s[1]).count_ones()
            + (d[2] ^ s[2]).count_ones()
            + (d[3] ^ s[3]).count_ones();
        if h < best.1 {
            best = (i, h);
        }
    }
    (best.0 != usize::MAX).then_some(best)
}

/// Mutual nearest neighbours between `a` and `b` within `max_distance`:
/// `(index in a, index in b, distance)`, in order of `a`.
pub fn match_mutual(
    a: &[Descriptor],
    b: &[Descriptor],
    max_distance: u32,
) -> Vec<(usize, usize, u32)> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    // Best match in a of every descriptor of b, then best in b of every a.
    let mut best_b = vec![(u32::MAX, usize::MAX); b.len()];
    let mut best_a = vec![(u32::MAX, usize::MAX); a.len()];
    for (i, da) in a.iter().enumerate() {
        for (j, db) in b.iter().enumerate() {
            let h = hamming(da, db);
            if h < best_a[i].0 {
                best_a[i] = (h, j);
            }
            if h < best_b[j].0 {
                best_b[j] = (h, i);
            }
        }
    }
    best_a
        .iter()
        .enumerate()
        .filter_map(|(i, &(h, j))| {
            (h <= max_distance && j != usize::MAX && best_b[j].1 == i).then_some((i, j, h))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn textured(w: u32, h: u32, shift: u32) -> GrayImage {
        let mut rng = Stream::derive("test texture", &[1]);
        let blocks: Vec<u8> = (0..64 * 64).map(|_| (rng.below(256)) as u8).collect();
        GrayImage::from_fn(w, h, |x, y| {
            let (bx, by) = (((x + shift) / 6) % 64, (y / 6) % 64);
            image::Luma([blocks[(by * 64 + bx) as usize]])
        })
    }

    #[test]
    fn detection_is_deterministic_and_inside_the_margin() {
        let ex = Extractor::new(FeatureConfig::default());
        let img = textured(128, 128, 0);
        let a = ex.extract(&img).unwrap();
        let b = Extractor::new(FeatureConfig::default())
            .extract(&img)
            .unwrap();
        assert_eq!(a, b);
        assert!(a.len() > 50, "{} features", a.len());
        assert!(a.len() <= 200);
        for p in &a.pixels {
            assert!(p[0] >= 16 && p[1] >= 16 && p[0] <= 128 - 20 && p[1] <= 128 - 20);
        }
    }

    #[test]
    fn shifted_image_matches_with_the_shift() {
        let ex = Extractor::new(FeatureConfig::default());
        let a = ex.extract(&textured(128, 128, 0)).unwrap();
        let b = ex.extract(&textured(128, 128, 12)).unwrap();
        let m = match_mutual(&a.descriptors, &b.descriptors, 40);
        assert!(m.len() > 30, "{} matches", m.len());
        let good = m
            .iter()
            .filter(|&&(i, j, _)| {
                let (pa, pb) = (a.pixels[i], b.pixels[j]);
                pa[0] as i64 - pb[0] as i64 == 12 && pa[1] == pb[1]
            })
            .count();
        assert!(good * 10 >= m.len() * 9, "{good} of {} consistent", m.len());
    }

    #[test]
    fn hamming_and_nearest() {
        let a = [0u64, 0, 0, 0];
        let b = [1u64, 3, 0, u64::MAX];
        assert_eq!(hamming(&a, &b), 67);
        assert_eq!(nearest(&a, &[b, a, a], 10), Some((1, 0)));
        assert_eq!(nearest(&a, &[b], 10), None);
    }
}
