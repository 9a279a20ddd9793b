//! Kitchen fittings: counters and fridges.

use rpf_core::Stream;

use super::Parts;
use crate::house::build::ObjBuilder;

/// Build a kitchen counter: base, plinth, top, handles, wall cabinets and maybe
/// a sink or stove.
pub(super) fn counter(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, plain, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let body = plain;
    lbox(b, body, 0.0, 0.0, hx, hy - 0.02, 0.1, 0.88);
    lbox(b, pal.dark, 0.0, -0.05, hx, hy - 0.07, 0.0, 0.1);
    lbox(b, pal.counter_top, 0.0, 0.0, hx, hy, 0.88, 0.92);
    let doors = ((2.0 * hx) / 0.6).floor().max(1.0) as usize;
    let dw = 2.0 * hx / doors as f32;
    for k in 0..doors {
        let lx = -hx + dw * (k as f32 + 0.5);
        lbox(
            b,
            pal.metal,
            lx + dw * 0.3,
            hy - 0.01,
            0.01,
            0.012,
            0.7,
            0.8,
        );
    }
    // Wall cabinets above (out of the robot's reach).
    lbox(b, body, 0.0, -hy + 0.18, hx, 0.17, 1.45, 2.15);
    if rng.bernoulli(0.6) {
        // A sink or a stove on top.
        let lx = (rng.uniform() as f32 - 0.5) * hx;
        lbox(b, pal.metal, lx, 0.0, 0.25, 0.2, 0.92, 0.95);
    }
}

/// Build a fridge: body, door gap and handle.
pub(super) fn fridge(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = rng.range(1.7, 1.95) as f32;
    lbox(b, pal.paper, 0.0, 0.0, hx, hy, 0.0, h);
    lbox(
        b,
        pal.dark,
        0.0,
        hy + 0.003,
        hx - 0.01,
        0.004,
        h * 0.62,
        h * 0.625,
    );
    lbox(
        b,
        pal.metal,
        hx - 0.08,
        hy + 0.02,
        0.012,
        0.015,
        h * 0.3,
        h * 0.55,
    );
}
