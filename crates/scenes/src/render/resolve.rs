//! The textured resolve for power-of-two textures, four pixels at a time.

use wide::{CmpGt, f32x4, i32x4, u16x8, u32x4};

use super::VisTri;
use super::texture::MipChain;

/// [`Renderer::resolve_textured`] for power-of-two textures (and rows of
/// at least 4 pixels), four pixels at a time. Per lane it computes exactly
/// what the scalar path computes: level `l` texel `(floor(s) >> l) & (w_l -
/// 1)` is `floor(s 2^-l) & (w_l - 1)` (scaling by a power of two is exact),
/// the in-level index `row w_l + col` is exact in `f32` below 2^24 texels,
/// and shading is the same integer formula in 16-bit lanes. A run's last
/// group of four is moved left to end with the run (recomputing identical
/// values); runs shorter than four use a window of the row and store only
/// their own pixels.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn resolve_pow2(
    tex: &MipChain,
    offsets: &[u32],
    t: &VisTri,
    i0: usize,
    i1: usize,
    y: f32,
    rgb: &mut [u8],
    depth: &mut [f32],
    inv_z: &[f32],
) {
    let lsx = t.kx[0] * y + t.mx[0];
    let ltx = t.kx[1] * y + t.mx[1];
    let q = Pow2Quad {
        tex,
        offsets,
        last: i32x4::from(offsets.len() as i32 - 1),
        w0: f32x4::from(tex.size[0]),
        h0: f32x4::from(tex.size[1]),
        sa: f32x4::from(t.s[0]),
        ta: f32x4::from(t.t[0]),
        srow: f32x4::from(t.s[1] * y + t.s[2]),
        trow: f32x4::from(t.t[1] * y + t.t[2]),
        rx: f32x4::from(lsx * lsx + ltx * ltx),
        kx0: f32x4::from(t.kx[0]),
        kx1: f32x4::from(t.kx[1]),
        my0: f32x4::from(t.my[0]),
        my1: f32x4::from(t.my[1]),
        shade: u16x8::from(t.color as u16),
    };
    let group = |k: usize| q.group(inv_z, k);
    if i1 - i0 >= 4 {
        let mut k = i0;
        loop {
            let (z, c) = group(k);
            if let Ok(d) = <&mut [f32; 4]>::try_from(&mut depth[k..k + 4]) {
                *d = z.to_array();
            }
            let c = c.to_array();
            let p = &mut rgb[3 * k..3 * k + 12];
            // Overlapping 4-byte stores; each pixel's fourth byte is
            // overwritten by the next pixel.
            p[0..4].copy_from_slice(&c[0].to_le_bytes());
            p[3..7].copy_from_slice(&c[1].to_le_bytes());
            p[6..10].copy_from_slice(&c[2].to_le_bytes());
            p[9..12].copy_from_slice(&c[3].to_le_bytes()[..3]);
            if k + 4 == i1 {
                break;
            }
            k = (k + 4).min(i1 - 4);
        }
    } else {
        let k = i0.min(inv_z.len() - 4);
        let (z, c) = group(k);
        let (z, c) = (z.to_array(), c.to_array());
        for i in i0..i1 {
            depth[i] = z[i - k];
            rgb[3 * i..3 * i + 3].copy_from_slice(&c[i - k].to_le_bytes()[..3]);
        }
    }
}

/// Per-run constants of [`resolve_pow2`].
struct Pow2Quad<'a> {
    tex: &'a MipChain,
    offsets: &'a [u32],
    last: i32x4,
    w0: f32x4,
    h0: f32x4,
    sa: f32x4,
    ta: f32x4,
    srow: f32x4,
    trow: f32x4,
    rx: f32x4,
    kx0: f32x4,
    kx1: f32x4,
    my0: f32x4,
    my1: f32x4,
    shade: u16x8,
}

impl Pow2Quad<'_> {
    /// [`Pow2Quad::quad`] of columns `k..k + 4` of a row's `1/z`.
    #[inline(always)]
    fn group(&self, inv_z: &[f32], k: usize) -> (f32x4, u32x4) {
        let iz: &[f32; 4] = inv_z[k..k + 4].try_into().unwrap_or(&[1.0; 4]);
        let x = f32x4::from(k as u32 as f32) + f32x4::from([0.0, 1.0, 2.0, 3.0]);
        self.quad(f32x4::from(*iz), x)
    }

    /// Depth and shaded colour of four pixels at columns `x` with stored
    /// `1/z` values `iz`.
    #[inline(always)]
    fn quad(&self, iz: f32x4, x: f32x4) -> (f32x4, u32x4) {
        let one = f32x4::from(1.0);
        let lim = f32x4::from(1_073_741_824.0);
        let floor = |v: f32x4| {
            let v = v.fast_max(-lim).fast_min(lim);
            let i = v.fast_trunc_int();
            i + bytemuck::cast::<f32x4, i32x4>(i.round_float().cmp_gt(v))
        };
        let z = one / iz;
        let s = (self.sa * x + self.srow) * z;
        let t = (self.ta * x + self.trow) * z;
        let lsy = self.my0 - self.kx0 * x;
        let lty = self.my1 - self.kx1 * x;
        let ry = lsy * lsy + lty * lty;
        let z2 = z * z;
        let r2 = f32x4::from(2.0) * (z2 * z2) * self.rx.fast_max(ry);
        let bits: i32x4 = bytemuck::cast(r2);
        let e: i32x4 = (bits >> 23_i32) & i32x4::from(0xff);
        let e: i32x4 = (e - i32x4::from(127)).max(i32x4::from(0));
        let level: i32x4 = (e >> 1_i32).min(self.last);
        let l = level.to_array();
        let mut c = [0u32; 4];
        if l[0] == l[1] && l[2] == l[3] && l[0] == l[2] {
            // One level for the four pixels: (floor(s) >> l) & (w_l - 1).
            let l = l[0] as usize & 31;
            let [off, wm, hm, shift] = self.tex.table[l];
            let col = (floor(s) >> l as i32) & i32x4::from(wm as i32);
            let row = (floor(t) >> l as i32) & i32x4::from(hm as i32);
            let idx = ((row << shift as i32) + col + i32x4::from(off as i32)).to_array();
            for q in 0..4 {
                c[q] = self.tex.texel(idx[q] as u32 as usize);
            }
            return (z, self.shade(c));
        }
        // 2^-level, and the level's size (at least 1).
        let scale: f32x4 = bytemuck::cast((i32x4::from(127) - level) << 23_i32);
        let wl = (self.w0 * scale).fast_max(one);
        let hl = (self.h0 * scale).fast_max(one);
        let col = floor(s * scale) & (wl.fast_trunc_int() - i32x4::from(1));
        let row = floor(t * scale) & (hl.fast_trunc_int() - i32x4::from(1));
        let within = (row.round_float() * wl + col.round_float()).fast_trunc_int();
        let k = within.to_array();
        for q in 0..4 {
            let off = self.offsets.get(l[q] as usize).copied().unwrap_or(0);
            c[q] = self.tex.texel(off.wrapping_add(k[q] as u32) as usize);
        }
        (z, self.shade(c))
    }

    /// `(c * s + 128) >> 8` per channel, in 16-bit lanes.
    #[inline(always)]
    fn shade(&self, c: [u32; 4]) -> u32x4 {
        let c = u32x4::from(c);
        let half = u16x8::from(0x80);
        let rb: u16x8 = bytemuck::cast(c & u32x4::from(0x00ff_00ff));
        let g: u16x8 = bytemuck::cast((c >> 8_u32) & u32x4::from(0xff));
        let rb: u32x4 = bytemuck::cast((rb * self.shade + half) >> 8_u16);
        let g: u32x4 = bytemuck::cast((g * self.shade + half) >> 8_u16);
        rb | (g << 8_u32)
    }
}
