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

/// Pictures and windows of every room, 1-3 per room where free wall allows;
/// with `flat` (the flat-painted styles) 0-2, drawn as plain geometry: a
/// framed pane for a window, a canvas of one or two colours for a picture.
pub(super) fn pictures_and_windows(
    b: &mut ObjBuilder,
    tex: &mut Textures,
    pal: &Palette,
    layout: &Layout,
    items: &[Item],
    flat: bool,
    rng: &mut Stream,
) {
    let mut pictures = 0usize;
    let mut windows = 0usize;
    for i in 0..layout.rooms.len() {
        let sides = layout.sides(i);
        let want = if flat { rng.index(3) } else { 1 + rng.index(3) };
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
                if flat {
                    plain_window(b, pal, side, &spot, windows);
                } else {
                    window(b, tex, rng, side, &spot, windows);
                }
                windows += 1;
            } else {
                b.object(&format!("picture_{pictures:02}"));
                if flat {
                    plain_picture(b, pal, rng, side, &spot, pictures);
                } else {
                    picture(b, tex, pal, rng, side, &spot, pictures);
                }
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
    let (w, h) = (spot.w, spot.h);
    let m = tex.add(b, "picture", k, &textures::picture(rng));
    b.quad(m, o, eu, [0.0, 0.0, h], [0.0, 0.0], [w, h]);
    frame_edges(b, pal, side, spot);
}

/// The top and right edges of a picture's frame, which give it some depth.
fn frame_edges(b: &mut ObjBuilder, pal: &Palette, side: &Side, spot: &Spot) {
    let (_, eu) = corner_and_width(side, spot);
    let (w, h, z0) = (spot.w, spot.h, spot.z0);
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

/// Window number `k` of a flat-painted house: a pale pane inside a frame
/// in the palette's first plain colour, a mullion across the middle.
fn plain_window(b: &mut ObjBuilder, pal: &Palette, side: &Side, spot: &Spot, k: usize) {
    let (o, eu) = corner_and_width(side, spot);
    let (w, h) = (spot.w, spot.h);
    let glass = super::palette::plain(b, &format!("glass_{k}"), [0.72, 0.8, 0.86]);
    let frame = pal.plain[0];
    let f = 0.06f32;
    let e = [eu[0] / w, eu[1] / w, 0.0];
    let at = |s: f32, z: f32| [o[0] + e[0] * s, o[1] + e[1] * s, o[2] + z];
    let n = side.normal();
    // The pane a little behind the frame.
    let back = [o[0] - n[0] * OFF * 0.5, o[1] - n[1] * OFF * 0.5, o[2]];
    b.quad(glass, back, eu, [0.0, 0.0, h], [0.0, 0.0], [1.0, 1.0]);
    let bar = |b: &mut ObjBuilder, s: f32, z: f32, bw: f32, bh: f32| {
        b.quad(
            frame,
            at(s, z),
            [e[0] * bw, e[1] * bw, 0.0],
            [0.0, 0.0, bh],
            [0.0, 0.0],
            [1.0, 1.0],
        );
    };
    bar(b, 0.0, 0.0, w, f);
    bar(b, 0.0, h - f, w, f);
    bar(b, 0.0, f, f, h - 2.0 * f);
    bar(b, w - f, f, f, h - 2.0 * f);
    bar(b, w / 2.0 - f / 2.0, f, f, h - 2.0 * f);
}

/// Picture number `k` of a flat-painted house: a canvas of one colour, or
/// two side by side, with the frame edges of a textured picture.
fn plain_picture(
    b: &mut ObjBuilder,
    pal: &Palette,
    rng: &mut Stream,
    side: &Side,
    spot: &Spot,
    k: usize,
) {
    let (o, eu) = corner_and_width(side, spot);
    let h = spot.h;
    let c0 = textures::hsv(rng.uniform(), rng.range(0.1, 0.5), rng.range(0.3, 0.9));
    let m0 = super::palette::plain(b, &format!("canvas_{k}"), c0);
    if rng.bernoulli(0.5) {
        let c1 = textures::hsv(rng.uniform(), rng.range(0.1, 0.5), rng.range(0.3, 0.9));
        let m1 = super::palette::plain(b, &format!("canvas_{k}_b"), c1);
        let half = [eu[0] / 2.0, eu[1] / 2.0, 0.0];
        b.quad(m0, o, half, [0.0, 0.0, h], [0.0, 0.0], [1.0, 1.0]);
        let mid = [o[0] + half[0], o[1] + half[1], o[2]];
        b.quad(m1, mid, half, [0.0, 0.0, h], [0.0, 0.0], [1.0, 1.0]);
    } else {
        b.quad(m0, o, eu, [0.0, 0.0, h], [0.0, 0.0], [1.0, 1.0]);
    }
    frame_edges(b, pal, side, spot);
}
