//! Texture mip chains and point sampling with wrap-around.

use wide::{CmpGt, f32x4, i32x4};

use crate::mesh::Texture;

/// One level of a mip chain.
#[derive(Clone, Copy, Debug)]
struct Level {
    /// Offset of the level's first texel in [`MipChain::texels`].
    offset: u32,
    width: u32,
    height: u32,
    /// log2 of the width (power-of-two chains).
    shift: u32,
    /// Texels of this level per texel of level 0 (non-power-of-two chains).
    scale_x: f32,
    scale_y: f32,
}

/// A texture converted for sampling: texels packed as `0x00BBGGRR`, all
/// levels in one buffer, level 0 first. Each level halves the previous one
/// (rounding down, at least 1) and averages 2x2 blocks in linear light.
#[derive(Clone, Debug)]
pub(crate) struct MipChain {
    texels: Vec<u32>,
    levels: Vec<Level>,
    /// `levels[l].offset` for every level.
    offsets: Vec<u32>,
    /// Per level (32 entries, the last level repeated): offset, width - 1,
    /// height - 1 and log2 of the width.
    pub(crate) table: [[u32; 4]; 32],
    /// Both dimensions of level 0 are powers of two: wrap by masking.
    pow2: bool,
    /// Level 0 size as floats (texture coordinates are scaled by it).
    pub(crate) size: [f32; 2],
}

/// sRGB-encoded value in [0, 1] to linear light (IEC 61966-2-1).
pub(crate) fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        libm::pow((c + 0.055) / 1.055, 2.4)
    }
}

/// Linear light (clamped to [0, 1]) to an sRGB-encoded value in [0, 1].
pub(crate) fn linear_to_srgb(l: f64) -> f64 {
    let l = l.clamp(0.0, 1.0);
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * libm::pow(l, 1.0 / 2.4) - 0.055
    }
}

/// Linear light in [0, 1] to an 8-bit sRGB value.
fn linear_to_srgb8(l: f64) -> u8 {
    (linear_to_srgb(l) * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

/// Pack an RGB triple as `0x00BBGGRR`.
pub(crate) fn pack(rgb: [u8; 3]) -> u32 {
    u32::from(rgb[0]) | (u32::from(rgb[1]) << 8) | (u32::from(rgb[2]) << 16)
}

/// Largest integers not above `a` and `b` (clamped to +-2^30 first, NaN
/// to -2^30), with one vector conversion (`f32::floor` is a library call
/// on baseline x86-64 and `as` casts saturate).
#[inline(always)]
pub(crate) fn floor2(a: f32, b: f32) -> [i32; 2] {
    const LIM: f32 = 1_073_741_824.0;
    let v = f32x4::from([a, b, 0.0, 0.0])
        .fast_max(f32x4::from(-LIM))
        .fast_min(f32x4::from(LIM));
    let i = v.fast_trunc_int();
    let adj: i32x4 = bytemuck::cast(i.round_float().cmp_gt(v));
    let r = (i + adj).to_array();
    [r[0], r[1]]
}

impl MipChain {
    /// Build the chain of a texture; `None` if its buffer does not match its
    /// size (the material then falls back to its diffuse colour).
    pub(crate) fn new(tex: &Texture) -> Option<MipChain> {
        let (w0, h0) = (tex.width, tex.height);
        if w0 == 0 || h0 == 0 || tex.rgb.len() != (w0 as usize) * (h0 as usize) * 3 {
            return None;
        }
        let lut: Vec<f64> = (0..256)
            .map(|i| srgb_to_linear(f64::from(i) / 255.0))
            .collect();
        let mut texels: Vec<u32> = tex
            .rgb
            .chunks_exact(3)
            .map(|c| pack([c[0], c[1], c[2]]))
            .collect();
        let mut levels = vec![Level {
            offset: 0,
            width: w0,
            height: h0,
            shift: w0.trailing_zeros(),
            scale_x: 1.0,
            scale_y: 1.0,
        }];
        let (mut w, mut h) = (w0, h0);
        let mut prev_linear: Vec<[f64; 3]> = tex
            .rgb
            .chunks_exact(3)
            .map(|c| {
                [
                    lut[usize::from(c[0])],
                    lut[usize::from(c[1])],
                    lut[usize::from(c[2])],
                ]
            })
            .collect();
        while w > 1 || h > 1 {
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            let mut next = Vec::with_capacity((nw * nh) as usize);
            for y in 0..nh {
                for x in 0..nw {
                    let mut acc = [0.0f64; 3];
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let sx = (2 * x + dx).min(w - 1);
                        let sy = (2 * y + dy).min(h - 1);
                        let p = prev_linear[(sy * w + sx) as usize];
                        for k in 0..3 {
                            acc[k] += p[k];
                        }
                    }
                    next.push([0.25 * acc[0], 0.25 * acc[1], 0.25 * acc[2]]);
                }
            }
            levels.push(Level {
                offset: texels.len() as u32,
                width: nw,
                height: nh,
                shift: nw.trailing_zeros(),
                scale_x: nw as f32 / w0 as f32,
                scale_y: nh as f32 / h0 as f32,
            });
            texels.extend(next.iter().map(|p| {
                pack([
                    linear_to_srgb8(p[0]),
                    linear_to_srgb8(p[1]),
                    linear_to_srgb8(p[2]),
                ])
            }));
            prev_linear = next;
            (w, h) = (nw, nh);
        }
        let offsets = levels.iter().map(|l| l.offset).collect();
        let mut table = [[0u32; 4]; 32];
        for (k, e) in table.iter_mut().enumerate() {
            let l = levels[k.min(levels.len() - 1)];
            *e = [l.offset, l.width - 1, l.height - 1, l.shift];
        }
        Some(MipChain {
            table,
            texels,
            levels,
            offsets,
            pow2: w0.is_power_of_two() && h0.is_power_of_two(),
            size: [w0 as f32, h0 as f32],
        })
    }

    /// The texel at level-0 texel coordinates `(s, t)` (column, row from the
    /// top; any real value, wrapped around) of level `level` (clamped to the
    /// chain).
    /// For power-of-two chains of at most 2^24 texels per level: the level
    /// offsets into [`MipChain::texel`] indices, for the vector sampler.
    pub(crate) fn pow2_offsets(&self) -> Option<&[u32]> {
        let ok = self.pow2 && self.size[0] * self.size[1] <= 16_777_216.0;
        ok.then_some(&self.offsets[..])
    }

    /// Texel `i` of the concatenated levels (0 when out of range).
    #[inline(always)]
    pub(crate) fn texel(&self, i: usize) -> u32 {
        self.texels.get(i).copied().unwrap_or(0)
    }

    #[inline(always)]
    pub(crate) fn sample(&self, s: f32, t: f32, level: usize) -> u32 {
        let l = level.min(self.levels.len() - 1);
        let lv = self.levels[l];
        let i = if self.pow2 {
            let [x, y] = floor2(s, t);
            let x = ((x >> l) as u32) & (lv.width - 1);
            let y = ((y >> l) as u32) & (lv.height - 1);
            lv.offset + (y << lv.shift) + x
        } else {
            let [x, y] = floor2(s * lv.scale_x, t * lv.scale_y);
            let x = x.rem_euclid(lv.width as i32) as u32;
            let y = y.rem_euclid(lv.height as i32) as u32;
            lv.offset + y * lv.width + x
        };
        self.texels.get(i as usize).copied().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> Texture {
        let mut rgb = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgb.extend_from_slice(&f(x, y));
            }
        }
        Texture {
            name: "t.png".into(),
            width: w,
            height: h,
            rgb,
        }
    }

    #[test]
    fn chain_sizes_and_average() {
        let t = tex(
            8,
            4,
            |x, y| if (x + y) % 2 == 0 { [255; 3] } else { [0; 3] },
        );
        let m = MipChain::new(&t).unwrap();
        let sizes: Vec<_> = m.levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sizes, vec![(8, 4), (4, 2), (2, 1), (1, 1)]);
        // Half white, half black in linear light is sRGB 188.
        assert_eq!(m.sample(0.0, 0.0, 1), pack([188; 3]));
        assert_eq!(m.sample(0.0, 0.0, 3), pack([188; 3]));
        assert_eq!(m.sample(0.0, 0.0, 0), pack([255; 3]));
        assert_eq!(m.sample(1.0, 0.0, 0), pack([0; 3]));
    }

    #[test]
    fn wraps_both_ways() {
        let t = tex(4, 4, |x, y| [x as u8, y as u8, 0]);
        let m = MipChain::new(&t).unwrap();
        assert_eq!(m.sample(-0.5, -0.5, 0), pack([3, 3, 0]));
        assert_eq!(m.sample(4.5, 9.2, 0), pack([0, 1, 0]));
        let t = tex(3, 5, |x, y| [x as u8, y as u8, 0]);
        let m = MipChain::new(&t).unwrap();
        assert!(!m.pow2);
        assert_eq!(m.sample(-0.5, -0.5, 0), pack([2, 4, 0]));
        assert_eq!(m.sample(7.5, 10.2, 0), pack([1, 0, 0]));
    }

    #[test]
    fn rejects_bad_buffer() {
        let mut t = tex(2, 2, |_, _| [1, 2, 3]);
        t.rgb.pop();
        assert!(MipChain::new(&t).is_none());
    }

    #[test]
    fn floor_matches_std() {
        for x in [-2.5f32, -1.0, -0.25, 0.0, 0.3, 1.0, 7.99, -7.99, 1e6 + 0.5] {
            assert_eq!(
                floor2(x, -x),
                [x.floor() as i32, (-x).floor() as i32],
                "{x}"
            );
        }
        assert_eq!(floor2(f32::NAN, 3e12), [-(1 << 30), 1 << 30]);
    }
}
