//! Writing the visibility buffer: hierarchical depth tiles and the
//! four-pixel depth-test kernel.

use wide::{CmpGt, f32x4, i32x4, u32x4};

use super::raster::{RowSink, raster_triangle};
use super::{View, VisTri, bvh, sub};

/// Side of the square tiles of the hierarchical depth test, in pixels.
pub(super) const TILE: usize = 8;

/// The visibility buffer being written.
pub(super) struct Target<'a> {
    pub(super) inv_z: &'a mut [f32],
    pub(super) ids: &'a mut [u32],
    /// Per tile of `TILE x TILE` pixels, the smallest (farthest) `1/z` of
    /// its pixels.
    pub(super) tiles: &'a mut [f32],
    pub(super) tris: &'a mut Vec<VisTri>,
}

impl Target<'_> {
    /// Depth-test and write one snapped triangle; true if a pixel passed.
    #[inline(always)]
    pub(super) fn fill(&mut self, p: [[i64; 2]; 3], zp: [f32; 3], id: u32, view: &View) -> bool {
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
    pub(super) fn box_occluded(&self, view: &View, node: &bvh::Node) -> bool {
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
    /// the `n` requested widened by at most 3 on either side, inside the
    /// row: the exact edge tests reject the extra ones.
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
        // Groups of four aligned to columns 4k when the row allows, so
        // that later reads of whole tiles match these stores.
        let (lo, hi) = (i0 & !3, (i0 + n + 3) & !3);
        let (first, n4) = if hi <= self.width {
            (lo, hi - lo)
        } else {
            let n4 = (n + 3) & !3;
            if n4 > self.width {
                self.narrow(i0, n, j0, j1, w, a, b);
                return;
            }
            (i0.min(self.width - n4), n4)
        };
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
