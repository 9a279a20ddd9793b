//! Beds.

use rpf_core::Stream;

use super::Parts;
use crate::house::build::ObjBuilder;

/// Build the bed: frame, mattress, headboard, blanket and pillows.
pub(super) fn bed(b: &mut ObjBuilder, p: &Parts, rng: &mut Stream) {
    let Parts {
        pal,
        f,
        wood,
        fabric,
        ..
    } = *p;
    let lbox = p.lbox();
    let (hx, hy) = (f.hx, f.hy);
    let frame = wood;
    lbox(b, frame, 0.0, 0.0, hx, hy, 0.0, 0.3);
    let mattress = pal.plain[rng.index(pal.plain.len())];
    lbox(
        b,
        mattress,
        0.0,
        0.03,
        hx - 0.04,
        hy - 0.07,
        0.3,
        rng.range(0.5, 0.58) as f32,
    );
    lbox(
        b,
        frame,
        0.0,
        -hy + 0.04,
        hx,
        0.04,
        0.0,
        rng.range(0.9, 1.2) as f32,
    );
    lbox(b, fabric, 0.0, hy * 0.3, hx - 0.05, hy * 0.65, 0.45, 0.62);
    let pillows = if hx > 0.6 { 2 } else { 1 };
    for k in 0..pillows {
        let lx = if pillows == 1 {
            0.0
        } else {
            (k as f32 - 0.5) * hx
        };
        lbox(
            b,
            pal.paper,
            lx,
            -hy + 0.3,
            hx / pillows as f32 - 0.08,
            0.17,
            0.55,
            0.68,
        );
    }
}
