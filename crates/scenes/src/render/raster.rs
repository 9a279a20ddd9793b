//! Polygon clipping in camera space and fixed-point triangle coverage.
//!
//! Coverage: vertices are snapped to 1/256 pixel; a pixel is covered when
//! its centre is inside the triangle or on a top or left edge (the top-left
//! rule of Direct3D and OpenGL), evaluated exactly with 64-bit edge
//! functions. Triangles that share an edge (with identical vertices) thus
//! cover every pixel along it exactly once.

/// Sub-pixel bits of the snapped vertex coordinates.
const SUB_BITS: u32 = 8;
const SUB: i64 = 1 << SUB_BITS;
const HALF: i64 = SUB / 2;

/// A vertex in camera space: x right, y up, z forward (metres).
pub(crate) type V3 = [f32; 3];

/// Most vertices a clipped triangle can have (3 + one per clip plane).
pub(crate) const MAX_POLY: usize = 9;

/// A convex polygon in camera space.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Poly {
    pub(crate) v: [V3; MAX_POLY],
    pub(crate) n: usize,
}

/// Signed distance to a clip plane (inside when >= 0).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Plane {
    /// z >= near.
    Near(f32),
    /// k * z - x >= 0.
    Right(f32),
    /// k * z + x >= 0.
    Left(f32),
    /// k * z - y >= 0.
    Top(f32),
    /// k * z + y >= 0.
    Bottom(f32),
}

impl Plane {
    #[inline(always)]
    fn dist(self, p: &V3) -> f32 {
        match self {
            Plane::Near(n) => p[2] - n,
            Plane::Right(k) => k * p[2] - p[0],
            Plane::Left(k) => k * p[2] + p[0],
            Plane::Top(k) => k * p[2] - p[1],
            Plane::Bottom(k) => k * p[2] + p[1],
        }
    }
}

/// Point where segment `a` (inside, distance `da` >= 0) to `b` (outside,
/// `db` < 0) crosses the plane. Always called with the inside end first, so
/// the two triangles sharing an edge compute the same point.
#[inline(always)]
fn cross_point(a: &V3, da: f32, b: &V3, db: f32) -> V3 {
    let t = da / (da - db);
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

impl Poly {
    pub(crate) fn triangle(v: [V3; 3]) -> Poly {
        let mut p = Poly {
            v: [[0.0; 3]; MAX_POLY],
            n: 3,
        };
        p.v[..3].copy_from_slice(&v);
        p
    }

    /// Clip against one plane (Sutherland-Hodgman).
    pub(crate) fn clip(&mut self, plane: Plane) {
        let n = self.n;
        if n == 0 {
            return;
        }
        let mut d = [0.0f32; MAX_POLY];
        let mut any_out = false;
        for (k, dk) in d.iter_mut().enumerate().take(n) {
            *dk = plane.dist(&self.v[k]);
            any_out |= dk.is_nan() || *dk < 0.0;
        }
        if !any_out {
            return;
        }
        let mut out = [[0.0f32; 3]; MAX_POLY];
        let mut m = 0;
        for k in 0..n {
            let j = if k + 1 == n { 0 } else { k + 1 };
            let (a, b) = (&self.v[k], &self.v[j]);
            let (da, db) = (d[k], d[j]);
            let a_in = da >= 0.0;
            let b_in = db >= 0.0;
            if a_in && m < MAX_POLY {
                out[m] = *a;
                m += 1;
            }
            if a_in != b_in && m < MAX_POLY {
                out[m] = if a_in {
                    cross_point(a, da, b, db)
                } else {
                    cross_point(b, db, a, da)
                };
                m += 1;
            }
        }
        self.v = out;
        self.n = if m >= 3 { m } else { 0 };
    }
}

/// Snap a pixel coordinate to the fixed-point grid (round to nearest), as
/// the renderer's vertex stage does four at a time.
#[cfg(test)]
pub(crate) fn snap(p: f32) -> i64 {
    let s = p * SUB as f32 + 0.5;
    let i = s as i64;
    i - i64::from((i as f32) > s)
}

/// Receives the pixels a triangle may cover.
pub(crate) trait RowSink {
    /// Called first with the triangle's pixel box (inclusive bounds, inside
    /// the image); returning false skips the triangle.
    fn visible(&mut self, _i0: usize, _i1: usize, _j0: usize, _j1: usize) -> bool {
        true
    }
    /// Rows `j0..=j1`, pixels `i0..i0 + n` of each: pixel `i0 + k` of row
    /// `j0 + r` is covered iff [`covers`]`(w + r b, a, k)`, which is exact
    /// (and fits in `i32`) for any `k` within 8 pixels of the range.
    #[allow(clippy::too_many_arguments)]
    fn masked_box(
        &mut self,
        i0: usize,
        n: usize,
        j0: usize,
        j1: usize,
        w: [i32; 3],
        a: [i32; 3],
        b: [i32; 3],
    );
    /// Pixels `i0..i1` of row `j`, all covered (never empty).
    fn span(&mut self, j: usize, i0: usize, i1: usize);
}

/// Coverage of the `k`-th pixel of a masked row.
#[cfg(test)]
pub(crate) fn covers(w: [i32; 3], a: [i32; 3], k: i32) -> bool {
    ((w[0] + a[0] * k) | (w[1] + a[1] * k) | (w[2] + a[2] * k)) >= 0
}

/// Largest unclamped extent (sub-pixel units) of a triangle rasterised
/// with 32-bit edge functions: within 8 pixels of its box every edge
/// function is below `2 * (EXT + 8 * SUB)^2 = 2^31` in magnitude.
const SMALL_EXTENT: i64 = (1 << 15) - 8 * SUB;

/// Feed `sink` the rows of pixels covered by the triangle with snapped
/// vertices `p` (either orientation; zero-area triangles cover nothing),
/// clipped to a `width` x `height` image. Triangles whose box is under 128
/// pixels both ways come as masked rows of their box, larger ones as exact
/// spans (found by integer division per row).
#[inline(always)]
pub(crate) fn raster_triangle(
    p: [[i64; 2]; 3],
    width: usize,
    height: usize,
    sink: &mut impl RowSink,
) {
    let [a, mut b, mut c] = p;
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area == 0 {
        return;
    }
    if area < 0 {
        std::mem::swap(&mut b, &mut c);
    }
    let min_x = a[0].min(b[0]).min(c[0]);
    let max_x = a[0].max(b[0]).max(c[0]);
    let min_y = a[1].min(b[1]).min(c[1]);
    let max_y = a[1].max(b[1]).max(c[1]);
    // Pixels whose centres (i * SUB + HALF) lie inside the box.
    let i0 = ((min_x - HALF + SUB - 1) >> SUB_BITS).max(0);
    let i1 = ((max_x - HALF) >> SUB_BITS).min(width as i64 - 1);
    let j0 = ((min_y - HALF + SUB - 1) >> SUB_BITS).max(0);
    let j1 = ((max_y - HALF) >> SUB_BITS).min(height as i64 - 1);
    if i0 > i1 || j0 > j1 || !sink.visible(i0 as usize, i1 as usize, j0 as usize, j1 as usize) {
        return;
    }
    let x0 = i0 * SUB + HALF;
    let y0 = j0 * SUB + HALF;
    // Edge functions w(x, y) = A x + B y + C, >= 0 inside; non-top-left
    // edges get a bias of -1 so that points exactly on them are outside.
    let edge = |p: [i64; 2], q: [i64; 2]| -> (i64, i64, i64) {
        let ea = p[1] - q[1];
        let eb = q[0] - p[0];
        let top_left = ea > 0 || (ea == 0 && eb > 0);
        let w = ea * (x0 - p[0]) + eb * (y0 - p[1]) - i64::from(!top_left);
        (ea * SUB, eb * SUB, w)
    };
    let e = [edge(b, c), edge(c, a), edge(a, b)];
    let n = (i1 - i0 + 1) as usize;
    let i0 = i0 as usize;
    if max_x - min_x < SMALL_EXTENT && max_y - min_y < SMALL_EXTENT {
        let a = e.map(|e| e.0 as i32);
        let b = e.map(|e| e.1 as i32);
        let w = e.map(|e| e.2 as i32);
        sink.masked_box(i0, n, j0 as usize, j1 as usize, w, a, b);
    } else {
        let mut w = e.map(|e| e.2);
        let last = n as i64 - 1;
        for j in j0 as usize..=j1 as usize {
            let (mut lo, mut hi) = (0i64, last);
            for k in 0..3 {
                let (ea, wk) = (e[k].0, w[k]);
                if ea > 0 {
                    // w + ea k >= 0  <=>  k >= ceil(-w / ea)
                    lo = lo.max(-wk.div_euclid(ea));
                } else if ea < 0 {
                    // w + ea k >= 0  <=>  k <= floor(w / -ea)
                    hi = hi.min(wk.div_euclid(-ea));
                } else if wk < 0 {
                    hi = -1;
                }
            }
            if lo <= hi {
                sink.span(j, i0 + lo as usize, i0 + hi as usize + 1);
            }
            for k in 0..3 {
                w[k] += e[k].1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Count {
        w: usize,
        count: Vec<u32>,
    }

    impl RowSink for Count {
        fn masked_box(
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
                for k in 0..n {
                    self.count[j * self.w + i0 + k] += u32::from(covers(w, a, k as i32));
                }
                for e in 0..3 {
                    w[e] += b[e];
                }
            }
        }
        fn span(&mut self, j: usize, i0: usize, i1: usize) {
            assert!(i1 > i0);
            for c in &mut self.count[j * self.w + i0..j * self.w + i1] {
                *c += 1;
            }
        }
    }

    /// Coverage counts of a set of triangles given in pixel coordinates.
    fn coverage(tris: &[[[f32; 2]; 3]], w: usize, h: usize) -> Vec<u32> {
        let mut sink = Count {
            w,
            count: vec![0u32; w * h],
        };
        for t in tris {
            let p = t.map(|v| [snap(v[0]), snap(v[1])]);
            raster_triangle(p, w, h, &mut sink);
        }
        sink.count
    }

    /// A jittered grid mesh covering [lo, hi]^2, both diagonals directions,
    /// vertices shared exactly between neighbours.
    fn grid(lo: f32, hi: f32, n: usize, seed: u32) -> Vec<[[f32; 2]; 3]> {
        let mut s = seed;
        let mut rnd = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        let step = (hi - lo) / n as f32;
        let mut pts = vec![[0.0f32; 2]; (n + 1) * (n + 1)];
        for y in 0..=n {
            for x in 0..=n {
                let inner = x > 0 && y > 0 && x < n && y < n;
                let (jx, jy) = if inner { (rnd(), rnd()) } else { (0.0, 0.0) };
                pts[y * (n + 1) + x] = [
                    lo + step * (x as f32 + 0.6 * jx),
                    lo + step * (y as f32 + 0.6 * jy),
                ];
            }
        }
        let mut tris = Vec::new();
        for y in 0..n {
            for x in 0..n {
                let p00 = pts[y * (n + 1) + x];
                let p10 = pts[y * (n + 1) + x + 1];
                let p01 = pts[(y + 1) * (n + 1) + x];
                let p11 = pts[(y + 1) * (n + 1) + x + 1];
                if (x + y) % 2 == 0 {
                    tris.push([p00, p10, p11]);
                    tris.push([p11, p01, p00]);
                } else {
                    tris.push([p00, p10, p01]);
                    tris.push([p10, p11, p01]);
                }
            }
        }
        tris
    }

    #[test]
    fn shared_edges_cover_each_pixel_once() {
        for seed in 0..20 {
            // The mesh spans beyond the image, so every pixel is inside.
            let tris = grid(-3.3, 40.7, 17, seed);
            let count = coverage(&tris, 32, 32);
            assert!(count.iter().all(|&c| c == 1), "seed {seed}: {count:?}");
        }
    }

    #[test]
    fn large_triangles_take_the_span_path_without_cracks() {
        // Cells of about 100 pixels: boxes above 128 pixels use exact spans,
        // smaller ones masked rows; both must agree along shared edges.
        for seed in 0..10 {
            let tris = grid(-150.3, 450.7, 5, seed);
            let count = coverage(&tris, 300, 200);
            assert!(count.iter().all(|&c| c == 1), "seed {seed}");
        }
    }

    #[test]
    fn pixel_centres_on_edges_follow_top_left_rule() {
        // Axis-aligned square exactly on pixel centres: [0.5, 4.5]^2 covers
        // centres 0.5..3.5 (left and top edges in, right and bottom out).
        let a = [0.5, 0.5];
        let b = [4.5, 0.5];
        let c = [4.5, 4.5];
        let d = [0.5, 4.5];
        let count = coverage(&[[a, b, c], [a, c, d]], 8, 8);
        for j in 0..8 {
            for i in 0..8 {
                let want = u32::from(i < 4 && j < 4);
                assert_eq!(count[j * 8 + i], want, "pixel {i},{j}");
            }
        }
    }

    #[test]
    fn huge_and_degenerate_triangles() {
        let big = 3.0e6;
        let count = coverage(&[[[-big, -big], [big, -big], [0.0, big]]], 16, 16);
        assert!(count.iter().all(|&c| c == 1));
        let count = coverage(&[[[1.0, 1.0], [5.0, 5.0], [9.0, 9.0]]], 16, 16);
        assert!(count.iter().all(|&c| c == 0));
    }

    #[test]
    fn near_clip_keeps_front_part() {
        let mut p = Poly::triangle([[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]);
        p.clip(Plane::Near(0.1));
        assert_eq!(p.n, 4);
        assert!(p.v[..p.n].iter().all(|v| v[2] >= 0.1 - 1e-6));
        let mut q = Poly::triangle([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, -2.0]]);
        q.clip(Plane::Near(0.1));
        assert_eq!(q.n, 0);
    }
}
