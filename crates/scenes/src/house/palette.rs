//! The materials of a house: registering plain and textured materials, and
//! the palette that furniture draws its materials from.

use std::collections::BTreeMap;

use rpf_core::Stream;

use super::build::{Mtl, ObjBuilder};
use super::furniture::Palette;
use super::textures::{self, Img, hsv};

fn png_name(kind: &str, i: usize) -> String {
    format!("textures/{kind}_{i}.png")
}

/// The texture images of a house by file path, each registered as a
/// material of its own.
#[derive(Default)]
pub(super) struct Textures {
    pub files: BTreeMap<String, Vec<u8>>,
}

impl Textures {
    /// Add image `img` as `textures/<kind>_<i>.png` and material
    /// `<kind>_<i>`; returns the material.
    pub fn add(&mut self, b: &mut ObjBuilder, kind: &str, i: usize, img: &Img) -> usize {
        let path = png_name(kind, i);
        self.files.insert(path.clone(), img.png());
        b.material(Mtl {
            name: format!("{kind}_{i}"),
            kd: [1.0, 1.0, 1.0],
            map_kd: Some(path),
        })
    }
}

/// Register a plain (untextured) material; returns it.
pub(super) fn plain(b: &mut ObjBuilder, name: &str, kd: [f32; 3]) -> usize {
    b.material(Mtl {
        name: name.to_string(),
        kd,
        map_kd: None,
    })
}

/// The materials that furniture draws from (woods, fabrics, rugs, plain
/// colours, ...).
pub(super) fn palette(b: &mut ObjBuilder, tex: &mut Textures, rng: &mut Stream) -> Palette {
    let woods = (0..3)
        .map(|i| {
            let c = hsv(
                rng.range(0.05, 0.11),
                rng.range(0.35, 0.75),
                rng.range(0.3, 0.85),
            );
            tex.add(b, "wood", i, &textures::surface(rng, "wood", c))
        })
        .collect();
    let fabrics = (0..4)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.25, 0.8), rng.range(0.35, 0.9));
            tex.add(b, "fabric", i, &textures::surface(rng, "fabric", c))
        })
        .collect();
    let rug = (0..2)
        .map(|i| {
            let c = hsv(rng.uniform(), rng.range(0.3, 0.8), rng.range(0.3, 0.8));
            tex.add(b, "rug", i, &textures::surface(rng, "fabric", c))
        })
        .collect();
    let plain_mats = (0..3)
        .map(|i| {
            let c = if i == 0 {
                hsv(rng.uniform(), rng.range(0.0, 0.1), rng.range(0.8, 0.95))
            } else {
                hsv(rng.uniform(), rng.range(0.2, 0.7), rng.range(0.4, 0.9))
            };
            plain(b, &format!("plain_{i}"), c)
        })
        .collect();
    let leaf = (0..2)
        .map(|i| {
            plain(
                b,
                &format!("leaf_{i}"),
                hsv(
                    rng.range(0.22, 0.38),
                    rng.range(0.5, 0.85),
                    rng.range(0.3, 0.6),
                ),
            )
        })
        .collect();
    let pot = vec![
        plain(b, "pot_0", [0.72, 0.38, 0.24]),
        plain(b, "pot_1", hsv(rng.uniform(), 0.2, 0.85)),
    ];
    let book = (0..6)
        .map(|i| {
            plain(
                b,
                &format!("book_{i}"),
                hsv(rng.uniform(), rng.range(0.4, 0.9), rng.range(0.3, 0.85)),
            )
        })
        .collect();
    Palette {
        woods,
        fabrics,
        plain: plain_mats,
        dark: plain(b, "dark", [0.12, 0.11, 0.1]),
        metal: plain(b, "metal", [0.62, 0.63, 0.66]),
        screen: plain(b, "screen", [0.05, 0.05, 0.08]),
        leaf,
        pot,
        book,
        paper: plain(b, "paper", [0.93, 0.91, 0.86]),
        rug,
        counter_top: plain(
            b,
            "counter_top",
            hsv(rng.uniform(), 0.05, rng.range(0.3, 0.8)),
        ),
    }
}
