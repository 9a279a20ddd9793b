//! Decoration: plants, lamps, rugs.

use rpf_core::Stream;

use super::Parts;
use crate::house::build::ObjBuilder;

/// Build a potted plant: pot and foliage.
pub(super) fn plant(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, uv, .. } = *p;
    let hx = f.hx;
    let pot = pal.pot[rng.index(pal.pot.len())];
    let leaf = pal.leaf[rng.index(pal.leaf.len())];
    let r = hx * 0.55;
    let ph = rng.range(0.25, 0.45) as f32;
    b.prism(pot, f.cx, f.cy, r * 0.8, r, 0.0, ph, 8, uv);
    let fr = hx * rng.range(0.85, 1.0) as f32;
    let fh = rng.range(0.35, 0.8) as f32;
    b.ellipsoid(
        leaf,
        [f.cx, f.cy, ph + fh * 0.5],
        [fr, fr, fh * 0.6],
        7,
        4,
        uv,
    );
}

/// Build a floor lamp: foot, pole and shade.
pub(super) fn lamp(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, uv, .. } = *p;
    let h = rng.range(1.4, 1.7) as f32;
    b.prism(pal.dark, f.cx, f.cy, 0.15, 0.15, 0.0, 0.03, 8, uv);
    b.prism(pal.metal, f.cx, f.cy, 0.02, 0.02, 0.03, h, 5, uv);
    b.prism(pal.paper, f.cx, f.cy, 0.2, 0.13, h - 0.05, h + 0.25, 8, uv);
}

/// Build a rug: a thin slab in a rug material.
pub(super) fn rug(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let m = pal.rug[rng.index(pal.rug.len())];
    lbox(b, m, 0.0, 0.0, hx, hy, 0.0, 0.012);
}
