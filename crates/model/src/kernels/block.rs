//! phi's layer as one fused CPU kernel: 3x3 convolution (padding 1,
//! stride 1) + bias + 2x2 max-pool + ReLU over channels-last (NHWC) f32
//! images, forward and backward, on the `gemm` crate.
//!
//! The forward pass writes each task's im2col patches (`[rows, 9 C_in]`,
//! row `(ky * 3 + kx) * C_in + ci`) into a buffer that stays in cache, runs
//! one GEMM against the `[9 C_in, C_out]` weight matrix on top of the bias
//! and pools the result in the same pass, keeping for every output value a
//! one-byte code of where its maximum came from (or that the ReLU zeroed
//! it). The backward pass scatters the output gradient through those codes,
//! recomputes the patches and runs one GEMM for the weight gradient
//! (`patches^T x dY`, the long pixel dimension as the GEMM's depth) and one
//! for the patch gradient, which it folds back into the input gradient.
//!
//! Work is split into tasks by shape alone (never by thread count), each
//! task's weight gradient is summed in task order, and every GEMM runs
//! single-threaded inside its task: the bytes of every output depend only
//! on the inputs, whatever the number of threads.

// The GEMM kernels take raw pointers; every call below passes pointers to
// live slices whose lengths cover the strides and sizes given.
#![allow(unsafe_code)]

use rayon::prelude::*;

/// Bytes of im2col patches one task works on: small enough to stay in a
/// core's L2 cache, large enough for the GEMM to run at speed.
const PATCH_BYTES: usize = 1 << 20;

/// The pooled value's code when the ReLU zeroed it (no gradient flows).
const ZEROED: u8 = 4;

/// Shapes of one fused layer: input `[n, h, w, c_in]` (NHWC), weight
/// `[c_out, c_in, 3, 3]`, bias `[c_out]`, output `[n, h / 2, w / 2, c_out]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockShape {
    /// Images.
    pub n: usize,
    /// Input height (even).
    pub h: usize,
    /// Input width (even).
    pub w: usize,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
}

impl BlockShape {
    /// Elements of the input.
    pub fn input_len(&self) -> usize {
        self.n * self.h * self.w * self.c_in
    }

    /// Elements of the weight.
    pub fn weight_len(&self) -> usize {
        self.c_out * self.c_in * 9
    }

    /// `[n, h / 2, w / 2, c_out]`.
    pub fn output_dims(&self) -> [usize; 4] {
        [self.n, self.h / 2, self.w / 2, self.c_out]
    }

    /// Elements of the output.
    pub fn output_len(&self) -> usize {
        self.output_dims().iter().product()
    }

    /// The GEMM depth of the forward pass, 9 C_in.
    fn depth(&self) -> usize {
        9 * self.c_in
    }

    fn check(&self, x: &[f32], weight: &[f32]) {
        assert!(
            self.h >= 2 && self.w >= 2 && self.h.is_multiple_of(2) && self.w.is_multiple_of(2),
            "conv block: {}x{} input, the 2x2 pool needs even sides",
            self.h,
            self.w
        );
        assert_eq!(x.len(), self.input_len(), "conv block: input length");
        assert_eq!(weight.len(), self.weight_len(), "conv block: weight length");
    }
}

/// `[C_out, C_in, 3, 3]` -> `[9 C_in, C_out]`, row `(ky * 3 + kx) * C_in + ci`.
fn weight_matrix(s: &BlockShape, weight: &[f32]) -> Vec<f32> {
    let (ci_n, co_n) = (s.c_in, s.c_out);
    let mut m = vec![0.0; s.weight_len()];
    for co in 0..co_n {
        for ci in 0..ci_n {
            for k in 0..9 {
                m[(k * ci_n + ci) * co_n + co] = weight[(co * ci_n + ci) * 9 + k];
            }
        }
    }
    m
}

/// The inverse of [`weight_matrix`].
fn weight_from_matrix(s: &BlockShape, m: &[f32]) -> Vec<f32> {
    let (ci_n, co_n) = (s.c_in, s.c_out);
    let mut weight = vec![0.0; s.weight_len()];
    for co in 0..co_n {
        for ci in 0..ci_n {
            for k in 0..9 {
                weight[(co * ci_n + ci) * 9 + k] = m[(k * ci_n + ci) * co_n + co];
            }
        }
    }
    weight
}

/// The im2col row of input pixel `(img, y, x)`: its 3x3 neighbourhood,
/// zero outside the image. For each `ky` the three `kx` taps are three
/// neighbouring pixels, contiguous in NHWC.
fn patch_row(s: &BlockShape, input: &[f32], img: usize, y: usize, x: usize, dst: &mut [f32]) {
    let c = s.c_in;
    for (ky, d) in dst.chunks_exact_mut(3 * c).enumerate() {
        let Some(yy) = (y + ky).checked_sub(1).filter(|&yy| yy < s.h) else {
            d.fill(0.0);
            continue;
        };
        let row = &input[(img * s.h + yy) * s.w * c..(img * s.h + yy + 1) * s.w * c];
        if x >= 1 && x + 1 < s.w {
            d.copy_from_slice(&row[(x - 1) * c..(x + 2) * c]);
        } else {
            for (kx, tap) in d.chunks_exact_mut(c).enumerate() {
                match (x + kx).checked_sub(1).filter(|&xx| xx < s.w) {
                    Some(xx) => tap.copy_from_slice(&row[xx * c..(xx + 1) * c]),
                    None => tap.fill(0.0),
                }
            }
        }
    }
}

/// Adds an im2col row's gradient back onto the input gradient of pixel
/// `(img, y, x)`'s neighbourhood (`dx` holds images from `img0` on).
fn unpatch_row(s: &BlockShape, src: &[f32], dx: &mut [f32], img: usize, y: usize, x: usize) {
    let c = s.c_in;
    for (ky, d) in src.chunks_exact(3 * c).enumerate() {
        let Some(yy) = (y + ky).checked_sub(1).filter(|&yy| yy < s.h) else {
            continue;
        };
        let row = &mut dx[(img * s.h + yy) * s.w * c..(img * s.h + yy + 1) * s.w * c];
        for (kx, tap) in d.chunks_exact(c).enumerate() {
            if let Some(xx) = (x + kx).checked_sub(1).filter(|&xx| xx < s.w) {
                for (o, g) in row[xx * c..(xx + 1) * c].iter_mut().zip(tap) {
                    *o += g;
                }
            }
        }
    }
}

/// `dst[m, n] = alpha * dst + lhs[m, k] x rhs[k, n]`, single-threaded, with
/// element `(i, j)` of each operand at `i * rs + j * cs`.
#[allow(clippy::too_many_arguments)]
fn gemm(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    (dst_rs, dst_cs): (usize, usize),
    accumulate: bool,
    lhs: &[f32],
    (lhs_rs, lhs_cs): (usize, usize),
    rhs: &[f32],
    (rhs_rs, rhs_cs): (usize, usize),
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rs: usize, cs: usize, rows: usize, cols: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(
        last(dst_rs, dst_cs, m, n) < dst.len(),
        "gemm: dst too short"
    );
    if k > 0 {
        assert!(
            last(lhs_rs, lhs_cs, m, k) < lhs.len(),
            "gemm: lhs too short"
        );
        assert!(
            last(rhs_rs, rhs_cs, k, n) < rhs.len(),
            "gemm: rhs too short"
        );
    }
    let signed = |v: usize| isize::try_from(v).expect("stride fits isize");
    // SAFETY: the assertions above keep every element the strides and sizes
    // address inside the three slices; `dst` is borrowed mutably and does
    // not alias `lhs` or `rhs`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            signed(dst_cs),
            signed(dst_rs),
            accumulate,
            lhs.as_ptr(),
            signed(lhs_cs),
            signed(lhs_rs),
            rhs.as_ptr(),
            signed(rhs_cs),
            signed(rhs_rs),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Forward: the pooled, rectified output `[n, h / 2, w / 2, c_out]` and the
/// code of each output value (0-3: which pixel of its 2x2 window was the
/// maximum, row-major; 4: zeroed by the ReLU), which [`backward`] takes.
pub fn forward(s: BlockShape, x: &[f32], weight: &[f32], bias: &[f32]) -> (Vec<f32>, Vec<u8>) {
    s.check(x, weight);
    assert_eq!(bias.len(), s.c_out, "conv block: bias length");
    let wm = weight_matrix(&s, weight);
    let (k, co_n) = (s.depth(), s.c_out);
    let (oh, ow) = (s.h / 2, s.w / 2);
    // A band is one output row: two input rows of one image.
    let band_rows = 2 * s.w;
    let band_out = ow * co_n;
    let per_task = (PATCH_BYTES / (band_rows * k * 4)).max(1);
    let mut out = vec![0.0; s.output_len()];
    let mut codes = vec![0u8; s.output_len()];
    out.par_chunks_mut(per_task * band_out)
        .zip(codes.par_chunks_mut(per_task * band_out))
        .enumerate()
        .for_each_init(
            || (Vec::new(), Vec::new()),
            |(patches, pre), (task, (out, codes))| {
                let first = task * per_task;
                let bands = out.len() / band_out;
                let rows = bands * band_rows;
                patches.resize(rows * k, 0.0);
                pre.resize(rows * co_n, 0.0);
                for b in 0..bands {
                    let (img, oy) = ((first + b) / oh, (first + b) % oh);
                    for dy in 0..2 {
                        for xx in 0..s.w {
                            let r = (2 * b + dy) * s.w + xx;
                            patch_row(&s, x, img, 2 * oy + dy, xx, &mut patches[r * k..][..k]);
                        }
                    }
                }
                for row in pre.chunks_exact_mut(co_n) {
                    row.copy_from_slice(bias);
                }
                gemm(
                    (rows, co_n, k),
                    pre,
                    (co_n, 1),
                    true,
                    patches,
                    (k, 1),
                    &wm,
                    (co_n, 1),
                );
                pool(&s, pre, out, codes);
            },
        );
    (out, codes)
}

/// 2x2 max-pool + ReLU of whole bands of pre-activations `[bands * 2 w,
/// c_out]` into `[bands * w / 2, c_out]`, with the codes of [`forward`].
fn pool(s: &BlockShape, pre: &[f32], out: &mut [f32], codes: &mut [u8]) {
    let (co_n, w, ow) = (s.c_out, s.w, s.w / 2);
    for (b, (out, codes)) in out
        .chunks_exact_mut(ow * co_n)
        .zip(codes.chunks_exact_mut(ow * co_n))
        .enumerate()
    {
        let top = &pre[2 * b * w * co_n..(2 * b + 1) * w * co_n];
        let bottom = &pre[(2 * b + 1) * w * co_n..(2 * b + 2) * w * co_n];
        for ox in 0..ow {
            let window = [
                &top[2 * ox * co_n..][..co_n],
                &top[(2 * ox + 1) * co_n..][..co_n],
                &bottom[2 * ox * co_n..][..co_n],
                &bottom[(2 * ox + 1) * co_n..][..co_n],
            ];
            let out = &mut out[ox * co_n..][..co_n];
            let codes = &mut codes[ox * co_n..][..co_n];
            for co in 0..co_n {
                let (mut best, mut at) = (window[0][co], 0u8);
                for (i, v) in window.iter().enumerate().skip(1) {
                    if v[co] > best {
                        best = v[co];
                        at = i as u8;
                    }
                }
                if best > 0.0 {
                    out[co] = best;
                    codes[co] = at;
                } else {
                    out[co] = 0.0;
                    codes[co] = ZEROED;
                }
            }
        }
    }
}

/// Gradients of one fused layer.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockGrads {
    /// `[n, h, w, c_in]`, when asked for.
    pub x: Option<Vec<f32>>,
    /// `[c_out, c_in, 3, 3]`.
    pub weight: Vec<f32>,
    /// `[c_out]`.
    pub bias: Vec<f32>,
}

/// Backward of [`forward`]: `grad` is the gradient of the output, `codes`
/// what [`forward`] returned; the input gradient only when `need_x`.
pub fn backward(
    s: BlockShape,
    x: &[f32],
    weight: &[f32],
    codes: &[u8],
    grad: &[f32],
    need_x: bool,
) -> BlockGrads {
    s.check(x, weight);
    assert_eq!(codes.len(), s.output_len(), "conv block: codes length");
    assert_eq!(grad.len(), s.output_len(), "conv block: gradient length");
    let wm = weight_matrix(&s, weight);
    let (k, co_n) = (s.depth(), s.c_out);
    let image_rows = s.h * s.w;
    let per_task = (PATCH_BYTES / (image_rows * k * 4)).max(1);
    let image_in = image_rows * s.c_in;
    let image_out = s.output_len() / s.n.max(1);

    let task = |t: usize, dx: Option<&mut [f32]>, bufs: &mut (Vec<f32>, Vec<f32>, Vec<f32>)| {
        let (patches, dpre, dpatches) = bufs;
        let first = t * per_task;
        let images = per_task.min(s.n - first);
        let rows = images * image_rows;
        dpre.clear();
        dpre.resize(rows * co_n, 0.0);
        let mut db = vec![0.0f32; co_n];
        let (oh, ow) = (s.h / 2, s.w / 2);
        for li in 0..images {
            let base = (first + li) * image_out;
            for oy in 0..oh {
                for ox in 0..ow {
                    let at = base + (oy * ow + ox) * co_n;
                    for co in 0..co_n {
                        let code = codes[at + co];
                        if code < ZEROED {
                            let g = grad[at + co];
                            db[co] += g;
                            let (dy, dx) = (usize::from(code >> 1), usize::from(code & 1));
                            let r = (li * s.h + 2 * oy + dy) * s.w + 2 * ox + dx;
                            dpre[r * co_n + co] = g;
                        }
                    }
                }
            }
        }
        patches.resize(rows * k, 0.0);
        for li in 0..images {
            for y in 0..s.h {
                for xx in 0..s.w {
                    let r = (li * s.h + y) * s.w + xx;
                    patch_row(&s, x, first + li, y, xx, &mut patches[r * k..][..k]);
                }
            }
        }
        // dW [k, c_out] = patches^T [k, rows] x dpre [rows, c_out].
        let mut dw = vec![0.0f32; k * co_n];
        gemm(
            (k, co_n, rows),
            &mut dw,
            (co_n, 1),
            false,
            patches,
            (1, k),
            dpre,
            (co_n, 1),
        );
        if let Some(dx) = dx {
            // dpatches [rows, k] = dpre [rows, c_out] x W^T [c_out, k].
            dpatches.resize(rows * k, 0.0);
            gemm(
                (rows, k, co_n),
                dpatches,
                (k, 1),
                false,
                dpre,
                (co_n, 1),
                &wm,
                (1, co_n),
            );
            for li in 0..images {
                for y in 0..s.h {
                    for xx in 0..s.w {
                        let r = (li * s.h + y) * s.w + xx;
                        unpatch_row(&s, &dpatches[r * k..][..k], dx, li, y, xx);
                    }
                }
            }
        }
        (dw, db)
    };

    let new_bufs = || (Vec::new(), Vec::new(), Vec::new());
    // Each task's (weight-matrix gradient, bias gradient).
    type Partials = Vec<(Vec<f32>, Vec<f32>)>;
    let (dx, partials): (Option<Vec<f32>>, Partials) = if need_x {
        let mut dx = vec![0.0f32; s.input_len()];
        let partials = dx
            .par_chunks_mut(per_task * image_in)
            .enumerate()
            .map_init(new_bufs, |bufs, (t, dx)| task(t, Some(dx), bufs))
            .collect();
        (Some(dx), partials)
    } else {
        let partials = (0..s.n.div_ceil(per_task))
            .into_par_iter()
            .map_init(new_bufs, |bufs, t| task(t, None, bufs))
            .collect();
        (None, partials)
    };

    let mut dwm = vec![0.0f32; k * co_n];
    let mut db = vec![0.0f32; co_n];
    for (w, b) in &partials {
        for (acc, v) in dwm.iter_mut().zip(w) {
            *acc += v;
        }
        for (acc, v) in db.iter_mut().zip(b) {
            *acc += v;
        }
    }
    BlockGrads {
        x: dx,
        weight: weight_from_matrix(&s, &dwm),
        bias: db,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic pseudo-random sequence in [-1, 1).
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (0..n)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// The layer computed the plain way, in f64: conv, bias, pool, ReLU.
    fn reference_pre(s: &BlockShape, x: &[f32], weight: &[f32], bias: &[f32]) -> Vec<f64> {
        let mut pre = vec![0.0f64; s.n * s.h * s.w * s.c_out];
        for img in 0..s.n {
            for y in 0..s.h {
                for xx in 0..s.w {
                    for co in 0..s.c_out {
                        let mut acc = f64::from(bias[co]);
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (sy, sx) = (y as isize + ky - 1, xx as isize + kx - 1);
                                if sy < 0 || sx < 0 || sy >= s.h as isize || sx >= s.w as isize {
                                    continue;
                                }
                                for ci in 0..s.c_in {
                                    let xi = ((img * s.h + sy as usize) * s.w + sx as usize)
                                        * s.c_in
                                        + ci;
                                    let wi =
                                        ((co * s.c_in + ci) * 3 + ky as usize) * 3 + kx as usize;
                                    acc += f64::from(x[xi]) * f64::from(weight[wi]);
                                }
                            }
                        }
                        pre[((img * s.h + y) * s.w + xx) * s.c_out + co] = acc;
                    }
                }
            }
        }
        pre
    }

    fn reference_out(s: &BlockShape, pre: &[f64]) -> Vec<f64> {
        let [n, oh, ow, co_n] = s.output_dims();
        let mut out = vec![0.0; s.output_len()];
        for img in 0..n {
            for oy in 0..oh {
                for ox in 0..ow {
                    for co in 0..co_n {
                        let at = |y: usize, x: usize| pre[((img * s.h + y) * s.w + x) * co_n + co];
                        let m = at(2 * oy, 2 * ox)
                            .max(at(2 * oy, 2 * ox + 1))
                            .max(at(2 * oy + 1, 2 * ox))
                            .max(at(2 * oy + 1, 2 * ox + 1));
                        out[((img * oh + oy) * ow + ox) * co_n + co] = m.max(0.0);
                    }
                }
            }
        }
        out
    }

    /// sum(out * g) in f64, the scalar whose gradient the tests check.
    fn objective(s: &BlockShape, x: &[f32], w: &[f32], b: &[f32], g: &[f32]) -> f64 {
        let out = reference_out(s, &reference_pre(s, x, w, b));
        out.iter().zip(g).map(|(o, g)| o * f64::from(*g)).sum()
    }

    fn shapes() -> Vec<BlockShape> {
        vec![
            BlockShape {
                n: 3,
                h: 6,
                w: 8,
                c_in: 3,
                c_out: 5,
            },
            BlockShape {
                n: 2,
                h: 4,
                w: 4,
                c_in: 7,
                c_out: 4,
            },
            BlockShape {
                n: 1,
                h: 2,
                w: 2,
                c_in: 2,
                c_out: 3,
            },
        ]
    }

    #[test]
    fn forward_matches_the_plain_convolution_pool_and_relu() {
        let (mut zeroed, mut passed) = (0, 0);
        for s in shapes() {
            let x = values(s.input_len(), 1);
            let w = values(s.weight_len(), 2);
            let b = values(s.c_out, 3);
            let (out, codes) = forward(s, &x, &w, &b);
            let want = reference_out(&s, &reference_pre(&s, &x, &w, &b));
            assert_eq!(out.len(), want.len());
            for (i, (o, r)) in out.iter().zip(&want).enumerate() {
                assert!(
                    (f64::from(*o) - r).abs() < 1e-5,
                    "{s:?} output {i}: {o} vs {r}"
                );
                assert_eq!(codes[i] == ZEROED, *o == 0.0, "{s:?} code {i}");
            }
            zeroed += codes.iter().filter(|&&c| c == ZEROED).count();
            passed += codes.iter().filter(|&&c| c < ZEROED).count();
        }
        assert!(zeroed > 0 && passed > 0, "{zeroed} zeroed, {passed} passed");
    }

    #[test]
    fn backward_matches_finite_differences() {
        for s in shapes() {
            let x = values(s.input_len(), 4);
            let w = values(s.weight_len(), 5);
            let b = values(s.c_out, 6);
            let g = values(s.output_len(), 7);
            let (_, codes) = forward(s, &x, &w, &b);
            let grads = backward(s, &x, &w, &codes, &g, true);
            let eps = 1e-3f32;
            let numeric = |f: &dyn Fn(f32) -> f64| (f(eps) - f(-eps)) / f64::from(2.0 * eps);
            let check = |name: &str, analytic: &[f32], base: &[f32], at: &dyn Fn(&[f32]) -> f64| {
                for i in (0..base.len()).step_by(base.len().div_ceil(40)) {
                    let d = numeric(&|e| {
                        let mut v = base.to_vec();
                        v[i] += e;
                        at(&v)
                    });
                    let a = f64::from(analytic[i]);
                    assert!(
                        (a - d).abs() < 2e-2 * (1.0 + d.abs()),
                        "{s:?} d{name}[{i}]: analytic {a}, numeric {d}"
                    );
                }
            };
            check("x", grads.x.as_ref().unwrap(), &x, &|v| {
                objective(&s, v, &w, &b, &g)
            });
            check("w", &grads.weight, &w, &|v| objective(&s, &x, v, &b, &g));
            check("b", &grads.bias, &b, &|v| objective(&s, &x, &w, v, &g));
            let without_x = backward(s, &x, &w, &codes, &g, false);
            assert_eq!(without_x.x, None);
            assert_eq!(without_x.weight, grads.weight);
            assert_eq!(without_x.bias, grads.bias);
        }
    }

    #[test]
    fn many_tasks_give_the_same_bytes_on_any_thread_count() {
        // 64x64x3 images: about two images per task, so 9 images make
        // several tasks and a partial last one.
        let s = BlockShape {
            n: 9,
            h: 64,
            w: 64,
            c_in: 3,
            c_out: 8,
        };
        let x = values(s.input_len(), 8);
        let w = values(s.weight_len(), 9);
        let b = values(s.c_out, 10);
        let g = values(s.output_len(), 11);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (out, codes) = forward(s, &x, &w, &b);
                let grads = backward(s, &x, &w, &codes, &g, true);
                (out, codes, grads)
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
        // Each image alone gives its slice of the batched output.
        let image = s.input_len() / s.n;
        let single = BlockShape { n: 1, ..s };
        let (alone, _) = forward(single, &x[4 * image..5 * image], &w, &b);
        let per = s.output_len() / s.n;
        assert_eq!(alone, one.0[4 * per..5 * per]);
    }
}
