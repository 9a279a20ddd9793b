//! Seating: sofas and armchairs, chairs, benches.

use rpf_core::Stream;

use super::{Kind, Parts};
use crate::house::build::ObjBuilder;

/// Build a sofa or armchair: seat, back, arms, feet and (sofas) cushions.
pub(super) fn sofa(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream, kind: Kind) {
    let Parts {
        pal,
        f,
        fabric,
        plain,
        ..
    } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let seat_h = rng.range(0.4, 0.46) as f32;
    let back_h = rng.range(0.78, 0.95) as f32;
    let arm = 0.14;
    lbox(b, fabric, 0.0, 0.05, hx - arm, hy - 0.05, 0.08, seat_h);
    lbox(b, fabric, 0.0, -hy + 0.1, hx, 0.1, 0.08, back_h);
    lbox(
        b,
        fabric,
        -hx + arm / 2.0,
        0.0,
        arm / 2.0,
        hy,
        0.08,
        seat_h + 0.18,
    );
    lbox(
        b,
        fabric,
        hx - arm / 2.0,
        0.0,
        arm / 2.0,
        hy,
        0.08,
        seat_h + 0.18,
    );
    for (lx, ly) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        lbox(
            b,
            pal.dark,
            lx * (hx - 0.05),
            ly * (hy - 0.05),
            0.03,
            0.03,
            0.0,
            0.08,
        );
    }
    if kind == Kind::Sofa {
        let n = if hx > 1.0 { 3 } else { 2 };
        let cw = (2.0 * (hx - arm)) / n as f32;
        for k in 0..n {
            let lx = -hx + arm + cw * (k as f32 + 0.5);
            lbox(
                b,
                plain,
                lx,
                -hy + 0.28,
                cw / 2.0 - 0.03,
                0.08,
                seat_h,
                seat_h + 0.35,
            );
        }
    }
}

/// Build a chair: seat, legs and a back rest on its local -y side.
pub(super) fn chair(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { f, wood, plain, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let seat = rng.range(0.43, 0.47) as f32;
    let m = if rng.bernoulli(0.5) { wood } else { plain };
    lbox(b, m, 0.0, 0.0, hx, hy, seat - 0.04, seat);
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        lbox(
            b,
            m,
            sx * (hx - 0.03),
            sy * (hy - 0.03),
            0.018,
            0.018,
            0.0,
            seat - 0.04,
        );
    }
    // Back rest on the side away from the table (local -y).
    lbox(
        b,
        m,
        0.0,
        -hy + 0.02,
        hx,
        0.02,
        seat,
        seat + rng.range(0.4, 0.5) as f32,
    );
}

/// Build a bench: a top on two slab legs.
pub(super) fn bench(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { f, wood, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = rng.range(0.42, 0.48) as f32;
    lbox(b, wood, 0.0, 0.0, hx, hy, h - 0.05, h);
    lbox(b, wood, -hx + 0.05, 0.0, 0.03, hy - 0.02, 0.0, h - 0.05);
    lbox(b, wood, hx - 0.05, 0.0, 0.03, hy - 0.02, 0.0, h - 0.05);
}
