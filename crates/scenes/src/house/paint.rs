//! The flat-painted house styles ([`HouseStyle::Painted`],
//! [`HouseStyle::Open`], [`HouseStyle::Varied`]): every surface one colour, as in the exports of
//! home-design applications, so that shape and shading, not texture, tell
//! places apart. Room surfaces, furniture materials without textures,
//! skirting boards, and each house's light.

use rpf_core::Stream;

use super::build::ObjBuilder;
use super::furniture::Palette;
use super::layout::{Layout, LayoutStyle};
use super::palette::plain;
use super::shell::RoomSurfaces;
use super::textures::hsv;
use crate::format::{HouseStyle, Lighting};

/// What a style draws besides its surfaces: its layout family, room count
/// and area range, and furniture density.
#[derive(Clone, Copy, Debug)]
pub(super) struct StyleSpec {
    pub layout: LayoutStyle,
    /// Room count range (inclusive).
    pub rooms: (i64, i64),
    /// Room area range (m^2) that the house outline is summed from.
    pub area: (f64, f64),
    /// Added to the largest count of every variable furniture entry.
    pub extra_furniture: usize,
}

/// The spec of a standard-size house of `style`.
pub(super) fn spec(style: HouseStyle) -> StyleSpec {
    match style {
        HouseStyle::Textured | HouseStyle::Flat => StyleSpec {
            layout: LayoutStyle::CLASSIC,
            rooms: (3, 8),
            area: (11.0, 22.0),
            extra_furniture: 0,
        },
        // Furnished houses are painted ones but for their furniture, varied
        // ones but for their colours and light.
        HouseStyle::Painted | HouseStyle::Furnished | HouseStyle::Varied => StyleSpec {
            layout: LayoutStyle {
                min_side: 2.2,
                cut: (0.3, 0.7),
                door: (0.8, 0.95),
                extra_door: 0.15,
                hall: 0.5,
                opening: 0.1,
            },
            rooms: (3, 9),
            area: (6.0, 26.0),
            extra_furniture: 1,
        },
        HouseStyle::Open => StyleSpec {
            layout: LayoutStyle {
                min_side: 2.4,
                cut: (0.3, 0.7),
                door: (0.8, 0.9),
                extra_door: 0.2,
                hall: 0.6,
                opening: 0.5,
            },
            rooms: (3, 8),
            area: (8.0, 28.0),
            extra_furniture: 0,
        },
    }
}

/// Round to 3 decimals, so that sidecars read plainly.
fn r3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The light of a flat-painted house: ambient 0.2-0.5, ambient + diffuse
/// 0.85-1.0, from a random compass direction 25-80 degrees above the
/// horizon; in a varied house ambient 0.1-0.6, ambient + diffuse 0.65-1.0,
/// 15-85 degrees above the horizon.
pub(super) fn lighting(rng: &mut Stream, style: HouseStyle) -> Lighting {
    let varied = style == HouseStyle::Varied;
    let ambient = if varied {
        rng.range(0.1, 0.6)
    } else {
        rng.range(0.2, 0.5)
    };
    let total = if varied {
        rng.range(0.65, 1.0)
    } else {
        rng.range(0.85, 1.0)
    };
    let azimuth = rng.range(0.0, std::f64::consts::TAU);
    let elevation = if varied {
        rng.range(15.0, 85.0)
    } else {
        rng.range(25.0, 80.0)
    }
    .to_radians();
    let (c, s) = (elevation.cos(), elevation.sin());
    Lighting {
        ambient: r3(ambient),
        diffuse: r3(total - ambient),
        direction: [r3(c * azimuth.cos()), r3(c * azimuth.sin()), r3(s)],
    }
}

/// A neutral wall colour of `style`.
fn wall_colour(rng: &mut Stream, style: HouseStyle) -> [f32; 3] {
    match style {
        // Warm whites, creams, beiges, greiges; now and then a pale pastel.
        HouseStyle::Painted if rng.bernoulli(0.2) => {
            hsv(rng.uniform(), rng.range(0.08, 0.22), rng.range(0.78, 0.92))
        }
        HouseStyle::Painted => hsv(
            rng.range(0.06, 0.15),
            rng.range(0.02, 0.16),
            rng.range(0.74, 0.96),
        ),
        // Any hue, greyish to strong, pale to deep.
        HouseStyle::Varied => hsv(rng.uniform(), rng.range(0.0, 0.5), rng.range(0.42, 0.97)),
        // Cool whites and greys.
        _ => hsv(
            rng.range(0.52, 0.66),
            rng.range(0.0, 0.06),
            rng.range(0.7, 0.97),
        ),
    }
}

/// A floor colour of `style`.
fn floor_colour(rng: &mut Stream, style: HouseStyle) -> [f32; 3] {
    match (style, rng.index(3)) {
        // Wood tones, light to mid.
        (HouseStyle::Painted, 0) => hsv(
            rng.range(0.05, 0.1),
            rng.range(0.3, 0.6),
            rng.range(0.45, 0.8),
        ),
        // Beige and grey tiles, pale carpets.
        (HouseStyle::Painted, 1) => hsv(
            rng.range(0.06, 0.14),
            rng.range(0.03, 0.2),
            rng.range(0.6, 0.9),
        ),
        (HouseStyle::Painted, _) => hsv(rng.uniform(), rng.range(0.0, 0.08), rng.range(0.5, 0.85)),
        // Wood of any depth, or any colour from near black to pale.
        (HouseStyle::Varied, 0) => hsv(
            rng.range(0.03, 0.12),
            rng.range(0.2, 0.7),
            rng.range(0.15, 0.85),
        ),
        (HouseStyle::Varied, _) => hsv(rng.uniform(), rng.range(0.0, 0.6), rng.range(0.1, 0.9)),
        // Dark wood and dark concrete.
        (_, 0) => hsv(
            rng.range(0.04, 0.09),
            rng.range(0.25, 0.55),
            rng.range(0.18, 0.38),
        ),
        (_, 1) => hsv(
            rng.range(0.5, 0.65),
            rng.range(0.0, 0.06),
            rng.range(0.2, 0.4),
        ),
        // Pale grey.
        _ => hsv(
            rng.range(0.5, 0.65),
            rng.range(0.0, 0.05),
            rng.range(0.6, 0.85),
        ),
    }
}

/// Every room's floor, wall and ceiling colours: in a painted house most
/// rooms share the house's floor; in an open one, half the rooms paint one
/// wall in an accent colour, in a varied one 0.4 of them (and its ceilings
/// may be tinted). Skirting and door frames in one trim colour.
pub(super) fn room_surfaces(
    b: &mut ObjBuilder,
    layout: &Layout,
    style: HouseStyle,
    rng: &mut Stream,
) -> RoomSurfaces {
    let shared_floor = floor_colour(rng, style);
    let trim = match style {
        HouseStyle::Painted if rng.bernoulli(0.3) => hsv(
            rng.range(0.05, 0.1),
            rng.range(0.3, 0.55),
            rng.range(0.35, 0.65),
        ),
        HouseStyle::Varied => hsv(rng.uniform(), rng.range(0.0, 0.5), rng.range(0.15, 0.97)),
        _ => hsv(
            rng.range(0.0, 1.0),
            rng.range(0.0, 0.04),
            rng.range(0.88, 0.97),
        ),
    };
    let trim = plain(b, "trim", trim);
    let mut s = RoomSurfaces {
        floor: Vec::new(),
        wall: Vec::new(),
        ceiling: Vec::new(),
        accent: Vec::new(),
        trim: Some(trim),
    };
    for i in 0..layout.rooms.len() {
        let floor = if rng.bernoulli(0.65) {
            shared_floor
        } else {
            floor_colour(rng, style)
        };
        s.floor.push(plain(b, &format!("floor_{i}"), floor));
        s.wall
            .push(plain(b, &format!("wall_{i}"), wall_colour(rng, style)));
        let ceiling = if style == HouseStyle::Varied {
            hsv(rng.uniform(), rng.range(0.0, 0.25), rng.range(0.6, 0.98))
        } else {
            hsv(rng.uniform(), rng.range(0.0, 0.04), rng.range(0.9, 0.98))
        };
        s.ceiling.push(plain(b, &format!("ceiling_{i}"), ceiling));
        let accent = match style {
            HouseStyle::Open => rng.bernoulli(0.5),
            HouseStyle::Varied => rng.bernoulli(0.4),
            _ => false,
        };
        let accent = accent.then(|| {
            let c = if style == HouseStyle::Varied {
                hsv(rng.uniform(), rng.range(0.2, 0.9), rng.range(0.2, 0.9))
            } else {
                hsv(rng.uniform(), rng.range(0.3, 0.6), rng.range(0.45, 0.8))
            };
            (rng.index(4), plain(b, &format!("accent_{i}"), c))
        });
        s.accent.push(accent);
    }
    s
}

/// The materials that furniture draws from, all plain: wood tones, muted
/// fabrics, whites and greys (in a varied house: [`varied_palette`]).
pub(super) fn palette(b: &mut ObjBuilder, style: HouseStyle, rng: &mut Stream) -> Palette {
    if style == HouseStyle::Varied {
        return varied_palette(b, rng);
    }
    let open = style == HouseStyle::Open;
    let woods = (0..3)
        .map(|i| {
            let c = hsv(
                rng.range(0.05, 0.1),
                rng.range(0.3, 0.6),
                if open {
                    rng.range(0.2, 0.6)
                } else {
                    rng.range(0.35, 0.8)
                },
            );
            plain(b, &format!("wood_{i}"), c)
        })
        .collect();
    let fabrics = (0..4)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.05, 0.35), rng.range(0.3, 0.85));
            plain(b, &format!("fabric_{i}"), c)
        })
        .collect();
    let rug = (0..2)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.05, 0.3), rng.range(0.35, 0.8));
            plain(b, &format!("rug_{i}"), c)
        })
        .collect();
    let plain_mats = (0..3)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.0, 0.08), rng.range(0.6, 0.95));
            plain(b, &format!("plain_{i}"), c)
        })
        .collect();
    let leaf = (0..2)
        .map(|i| {
            let c = hsv(
                rng.range(0.22, 0.38),
                rng.range(0.35, 0.7),
                rng.range(0.3, 0.55),
            );
            plain(b, &format!("leaf_{i}"), c)
        })
        .collect();
    let pot = vec![
        plain(b, "pot_0", hsv(rng.uniform(), 0.05, 0.9)),
        plain(b, "pot_1", hsv(rng.uniform(), 0.1, 0.45)),
    ];
    let book = (0..6)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.1, 0.5), rng.range(0.35, 0.85));
            plain(b, &format!("book_{i}"), c)
        })
        .collect();
    Palette {
        woods,
        fabrics,
        plain: plain_mats,
        dark: plain(b, "dark", [0.15, 0.14, 0.13]),
        metal: plain(b, "metal", [0.66, 0.67, 0.69]),
        screen: plain(b, "screen", [0.06, 0.06, 0.08]),
        leaf,
        pot,
        book,
        paper: plain(b, "paper", [0.93, 0.92, 0.89]),
        rug,
        counter_top: plain(
            b,
            "counter_top",
            hsv(rng.uniform(), 0.04, rng.range(0.4, 0.92)),
        ),
    }
}

/// The furniture materials of a varied house, all plain: woods of any
/// depth, fabrics, rugs and plain finishes of any colour, greyish to
/// saturated, and metal, screens and paper of varied tone.
fn varied_palette(b: &mut ObjBuilder, rng: &mut Stream) -> Palette {
    let any = |rng: &mut Stream, sat: (f64, f64), val: (f64, f64)| {
        hsv(
            rng.uniform(),
            rng.range(sat.0, sat.1),
            rng.range(val.0, val.1),
        )
    };
    let named = |b: &mut ObjBuilder, rng: &mut Stream, name: &str, n: usize, sat, val| {
        (0..n)
            .map(|i| {
                let c = any(rng, sat, val);
                plain(b, &format!("{name}_{i}"), c)
            })
            .collect::<Vec<_>>()
    };
    let woods = (0..3)
        .map(|i| {
            let c = hsv(
                rng.range(0.02, 0.13),
                rng.range(0.15, 0.75),
                rng.range(0.12, 0.88),
            );
            plain(b, &format!("wood_{i}"), c)
        })
        .collect();
    let fabrics = named(b, rng, "fabric", 4, (0.0, 0.85), (0.12, 0.92));
    let rug = named(b, rng, "rug", 2, (0.0, 0.85), (0.15, 0.9));
    let plain_mats = named(b, rng, "plain", 3, (0.0, 0.6), (0.1, 0.97));
    let leaf = (0..2)
        .map(|i| {
            let c = hsv(
                rng.range(0.18, 0.42),
                rng.range(0.3, 0.85),
                rng.range(0.2, 0.65),
            );
            plain(b, &format!("leaf_{i}"), c)
        })
        .collect();
    let pot = named(b, rng, "pot", 2, (0.0, 0.7), (0.2, 0.92));
    let book = named(b, rng, "book", 6, (0.1, 0.9), (0.2, 0.9));
    let grey = |rng: &mut Stream, val: (f64, f64)| any(rng, (0.0, 0.1), val);
    let dark = grey(rng, (0.05, 0.25));
    let metal = grey(rng, (0.45, 0.85));
    let screen = grey(rng, (0.02, 0.12));
    let paper = grey(rng, (0.8, 0.96));
    let counter = grey(rng, (0.15, 0.95));
    Palette {
        woods,
        fabrics,
        plain: plain_mats,
        dark: plain(b, "dark", dark),
        metal: plain(b, "metal", metal),
        screen: plain(b, "screen", screen),
        leaf,
        pot,
        book,
        paper: plain(b, "paper", paper),
        rug,
        counter_top: plain(b, "counter_top", counter),
    }
}

/// Skirting height and depth (m).
const SKIRT_H: f32 = 0.08;
const SKIRT_D: f32 = 0.015;

/// Skirting boards along every stretch of wall between openings, one
/// object per room, in the trim material.
pub(super) fn skirting(b: &mut ObjBuilder, layout: &Layout, trim: usize) {
    for i in 0..layout.rooms.len() {
        b.object(&format!("room{i}_skirting"));
        for side in layout.sides(i) {
            for (s0, s1) in side.spans() {
                let n = side.normal();
                let p = side.at(s0);
                let along = [side.e[0] * (s1 - s0), side.e[1] * (s1 - s0), 0.0];
                let out = [n[0] * SKIRT_D, n[1] * SKIRT_D, 0.0];
                let front = [p[0] + out[0], p[1] + out[1], 0.0];
                b.quad(
                    trim,
                    front,
                    along,
                    [0.0, 0.0, SKIRT_H],
                    [0.0, 0.0],
                    [1.0, 1.0],
                );
                b.quad(
                    trim,
                    [p[0], p[1], SKIRT_H],
                    out,
                    along,
                    [0.0, 0.0],
                    [1.0, 1.0],
                );
            }
        }
    }
}
