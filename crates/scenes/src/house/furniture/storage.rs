//! Storage: nightstands and cabinets, wardrobes, bookshelves, TV stands and
//! boxes.

use rpf_core::Stream;

use super::{Kind, Parts};
use crate::house::build::ObjBuilder;

/// Build a nightstand or cabinet: a body with drawer fronts.
pub(super) fn cabinet(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream, kind: Kind) {
    let Parts {
        pal,
        f,
        wood,
        plain,
        ..
    } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = if kind == Kind::Nightstand {
        rng.range(0.5, 0.6)
    } else {
        rng.range(0.7, 1.05)
    } as f32;
    let body = if rng.bernoulli(0.5) { wood } else { plain };
    lbox(b, body, 0.0, 0.0, hx, hy, 0.0, h);
    let drawers = 1 + rng.index(3);
    for k in 0..drawers {
        let z0 = 0.08 + (h - 0.12) * k as f32 / drawers as f32;
        let z1 = 0.08 + (h - 0.12) * (k + 1) as f32 / drawers as f32 - 0.03;
        lbox(b, pal.dark, 0.0, hy + 0.005, hx - 0.04, 0.008, z0, z1);
    }
}

/// Build a wardrobe: a tall body with a door gap and two handles.
pub(super) fn wardrobe(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, wood, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = rng.range(1.9, 2.2) as f32;
    lbox(b, wood, 0.0, 0.0, hx, hy, 0.0, h);
    lbox(
        b,
        pal.dark,
        -hx * 0.04,
        hy + 0.005,
        0.01,
        0.01,
        0.05,
        h - 0.05,
    );
    lbox(
        b,
        pal.metal,
        -0.05,
        hy + 0.02,
        0.01,
        0.015,
        h * 0.45,
        h * 0.6,
    );
    lbox(
        b,
        pal.metal,
        0.05 - hx * 0.08,
        hy + 0.02,
        0.01,
        0.015,
        h * 0.45,
        h * 0.6,
    );
}

/// Build a bookshelf: sides, back, shelves and groups of books.
pub(super) fn bookshelf(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, wood, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = rng.range(1.5, 2.0) as f32;
    let t = 0.025;
    lbox(b, wood, -hx + t, 0.0, t, hy, 0.0, h);
    lbox(b, wood, hx - t, 0.0, t, hy, 0.0, h);
    lbox(b, wood, 0.0, -hy + 0.01, hx - 2.0 * t, 0.01, 0.0, h);
    let shelves = 4 + rng.index(2);
    for k in 0..=shelves {
        let z = 0.05 + (h - 0.08) * k as f32 / shelves as f32;
        lbox(b, wood, 0.0, 0.0, hx - 2.0 * t, hy, z, z + t);
        if k < shelves {
            // Books in a few groups of different colours and heights.
            let gap = (h - 0.08) / shelves as f32;
            let mut x = -hx + 2.0 * t + 0.02;
            while x < hx - 2.0 * t - 0.1 {
                let wgrp = rng.range(0.1, 0.3) as f32;
                let x1 = (x + wgrp).min(hx - 2.0 * t - 0.02);
                if rng.bernoulli(0.8) {
                    let bh = gap * rng.range(0.55, 0.85) as f32;
                    let m = pal.book[rng.index(pal.book.len())];
                    lbox(
                        b,
                        m,
                        0.5 * (x + x1),
                        0.0,
                        0.5 * (x1 - x),
                        hy * 0.8,
                        z + t,
                        z + t + bh,
                    );
                }
                x = x1 + 0.01;
            }
        }
    }
}

/// Build a TV stand: a low body with a screen on a foot.
pub(super) fn tv_stand(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, wood, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let h = rng.range(0.45, 0.55) as f32;
    lbox(b, wood, 0.0, 0.0, hx, hy, 0.0, h);
    let tw = (hx * rng.range(0.6, 0.8) as f32).min(0.8);
    let th = tw * 0.58;
    lbox(
        b,
        pal.screen,
        0.0,
        -hy * 0.2,
        tw,
        0.03,
        h + 0.08,
        h + 0.08 + 2.0 * th / 2.0,
    );
    lbox(b, pal.dark, 0.0, -hy * 0.2, 0.08, 0.06, h, h + 0.08);
}

/// Build a stack of 1-3 boxes, each smaller than the one below.
pub(super) fn boxes(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts { pal, f, plain, .. } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let n = 1 + rng.index(3);
    let mut z = 0.0;
    let mut sx = hx;
    let mut sy = hy;
    for _ in 0..n {
        let h = rng.range(0.25, 0.45) as f32;
        let m = if rng.bernoulli(0.5) { pal.paper } else { plain };
        lbox(b, m, 0.0, 0.0, sx, sy, z, z + h);
        z += h;
        sx *= rng.range(0.7, 0.95) as f32;
        sy *= rng.range(0.7, 0.95) as f32;
    }
}
