//! Pictures and windows on free stretches of wall: landmarks that make
//! rooms recognisable.

use rpf_core::Stream;

use super::build::ObjBuilder;
use super::furniture::{self, Item, Palette};
use super::layout::{Layout, Side};
use super::palette::Textures;
use super::textures;

/// A free spot on a wall for a picture or a window.
struct Spot {
    window: bool,
    /// Width, height and bottom height (metres).
    w: f32,
    h: f32,
    z0: f32,
    /// Position of the centre along the side.
    s: f32,
}

/// Pictures and windows of every room, 1-3 per room where free wall allows.
pub(super) fn pictures_and_windows(
    b: &mut ObjBuilder,
    tex: &mut Textures,
    pal: &Palette,
    layout: &Layout,
    items: &[Item],
    rng: &mut Stream,
) {
    let mut pictures = 0usize;
    let mut windows = 0usize;
    for i in 0..layout.rooms.len() {
        let sides = layout.sides(i);
        let want = 1 + rng.index(3);
        let mut placed = 0;
        for _ in 0..12 {
            if placed >= want {
                break;
            }
            let side = &sides[rng.index(sides.len())];
            let Some(spot) = free_spot(rng, side, items) else {
                continue;
            };
            if spot.window {
                b.object(&format!("window_{windows:02}"));
                window(b, tex, rng, side, &spot, windows);
                windows += 1;
            } else {
                b.object(&format!("picture_{pictures:02}"));
                picture(b, tex, pal, rng, side, &spot, pictures);
                pictures += 1;
            }
            placed += 1;
        }
    }
}

/// Draw a window (on exterior sides) or picture and a spot for it on
/// `side`; `None` if it does not fit, overlaps an opening or is blocked by
/// furniture.
fn free_spot(rng: &mut Stream, side: &Side, items: &[Item]) -> Option<Spot> {
    let window = side.exterior && rng.bernoulli(0.4);
    let (w, h, z0) = if window {
        (
            rng.range(0.7, 1.3) as f32,
            rng.range(0.9, 1.2) as f32,
            0.95f32,
        )
    } else {
        (
            rng.range(0.35, 0.9) as f32,
            rng.range(0.3, 0.7) as f32,
            rng.range(1.25, 1.55) as f32,
        )
    };
    if side.len < w + 0.4 {
        return None;
    }
    let s = 0.2 + w / 2.0 + rng.uniform() as f32 * (side.len - w - 0.4);
    if side
        .openings
        .iter()
        .any(|&(a, c)| s + w / 2.0 > a - 0.15 && s - w / 2.0 < c + 0.15)
    {
        return None;
    }
    let n = side.normal();
    let near_furniture = items.iter().any(|it| {
        (0..=8).any(|k| {
            let t = s - w / 2.0 + w * k as f32 / 8.0;
            let p = side.at(t);
            it.kind != furniture::Kind::Rug
                && it.at.contains(p[0] + n[0] * 0.1, p[1] + n[1] * 0.1, 0.25)
        })
    });
    if near_furniture {
        return None;
    }
    Some(Spot {
        window,
        w,
        h,
        z0,
        s,
    })
}

/// Offset of pictures and windows from the wall (metres).
const OFF: f32 = 0.012;

/// Lower left corner (just off the wall) and width vector of a spot.
fn corner_and_width(side: &Side, spot: &Spot) -> ([f32; 3], [f32; 3]) {
    let n = side.normal();
    let p = side.at(spot.s - spot.w / 2.0);
    let o = [p[0] + n[0] * OFF, p[1] + n[1] * OFF, spot.z0];
    let eu = [side.e[0] * spot.w, side.e[1] * spot.w, 0.0];
    (o, eu)
}

/// Window number `k`: a textured quad.
fn window(
    b: &mut ObjBuilder,
    tex: &mut Textures,
    rng: &mut Stream,
    side: &Side,
    spot: &Spot,
    k: usize,
) {
    let (o, eu) = corner_and_width(side, spot);
    let (w, h) = (spot.w, spot.h);
    let m = tex.add(b, "window", k, &textures::window(rng));
    b.quad(m, o, eu, [0.0, 0.0, h], [0.0, 0.0], [w, h]);
}

/// Picture number `k`: a textured quad and two frame edges that give it
/// some depth.
fn picture(
    b: &mut ObjBuilder,
    tex: &mut Textures,
    pal: &Palette,
    rng: &mut Stream,
    side: &Side,
    spot: &Spot,
    k: usize,
) {
    let (o, eu) = corner_and_width(side, spot);
    let (w, h, z0) = (spot.w, spot.h, spot.z0);
    let m = tex.add(b, "picture", k, &textures::picture(rng));
    b.quad(m, o, eu, [0.0, 0.0, h], [0.0, 0.0], [w, h]);
    let n = side.normal();
    let p = side.at(spot.s - w / 2.0);
    let back = [p[0], p[1], z0];
    let nn = [n[0] * OFF, n[1] * OFF, 0.0];
    b.quad(
        pal.dark,
        [back[0], back[1], z0 + h],
        eu,
        nn,
        [0.0, 0.0],
        [1.0, 1.0],
    );
    let q = side.at(spot.s + w / 2.0);
    b.quad(
        pal.dark,
        [q[0], q[1], z0],
        nn,
        [0.0, 0.0, h],
        [0.0, 0.0],
        [1.0, 1.0],
    );
}
