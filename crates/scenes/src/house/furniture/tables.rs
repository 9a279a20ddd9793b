//! Tables: dining and coffee tables, desks, round tables.

use rpf_core::Stream;

use super::{Kind, Parts};
use crate::house::build::ObjBuilder;

/// Build a table, coffee table or desk: top and legs; desks get a drawer block
/// and maybe a monitor.
pub(super) fn table(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream, kind: Kind) {
    let Parts {
        pal,
        f,
        wood,
        plain,
        ..
    } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = match kind {
        Kind::CoffeeTable => rng.range(0.38, 0.46),
        _ => rng.range(0.72, 0.77),
    } as f32;
    let top = if rng.bernoulli(0.7) { wood } else { plain };
    lbox(b, top, 0.0, 0.0, hx, hy, h - 0.04, h);
    let leg = 0.03;
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        lbox(
            b,
            top,
            sx * (hx - 0.06),
            sy * (hy - 0.06),
            leg,
            leg,
            0.0,
            h - 0.04,
        );
    }
    if kind == Kind::Desk {
        lbox(b, plain, hx - 0.22, 0.0, 0.2, hy - 0.03, 0.0, h - 0.04);
        if rng.bernoulli(0.6) {
            // A monitor.
            lbox(b, pal.screen, 0.0, -hy * 0.4, 0.25, 0.02, h + 0.1, h + 0.42);
            lbox(b, pal.dark, 0.0, -hy * 0.4, 0.03, 0.05, h, h + 0.1);
        }
    }
}

/// Build a round table: top, column and foot.
pub(super) fn round_table(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts {
        pal,
        f,
        uv,
        wood,
        plain,
        ..
    } = *p;
    let hx = f.hx;
    let h = rng.range(0.72, 0.76) as f32;
    let top = if rng.bernoulli(0.7) { wood } else { plain };
    b.prism(top, f.cx, f.cy, hx, hx, h - 0.04, h, 10, uv);
    b.prism(pal.dark, f.cx, f.cy, 0.05, 0.05, 0.03, h - 0.04, 6, uv);
    b.prism(pal.dark, f.cx, f.cy, hx * 0.5, hx * 0.5, 0.0, 0.03, 8, uv);
}
