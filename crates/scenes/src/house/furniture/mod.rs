//! Furniture: mesh builders for many kinds of object and their placement
//! in rooms without blocking doorways or cutting the free space apart.
//!
//! `placement` decides where items go (checked on the coarse free-space
//! raster of `grid`); the other modules build the meshes, one file per
//! group of kinds.

mod beds;
mod decor;
mod grid;
mod kitchen;
mod placement;
mod seating;
mod storage;
mod tables;

use rpf_core::Stream;

use super::build::{ObjBuilder, UvScale};
pub(crate) use placement::Placer;

/// Materials available to furniture, by role (indices into the builder).
#[derive(Clone, Debug)]
pub(crate) struct Palette {
    pub woods: Vec<usize>,
    pub fabrics: Vec<usize>,
    pub plain: Vec<usize>,
    pub dark: usize,
    pub metal: usize,
    pub screen: usize,
    pub leaf: Vec<usize>,
    pub pot: Vec<usize>,
    pub book: Vec<usize>,
    pub paper: usize,
    pub rug: Vec<usize>,
    pub counter_top: usize,
}

/// An oriented footprint rectangle on the floor.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Footprint {
    pub cx: f32,
    pub cy: f32,
    pub yaw: f32,
    pub hx: f32,
    pub hy: f32,
}

impl Footprint {
    /// Axis-aligned bounds [x0, y0, x1, y1].
    pub fn bounds(&self) -> [f32; 4] {
        let (s, c) = self.yaw.sin_cos();
        let ex = (c * self.hx).abs() + (s * self.hy).abs();
        let ey = (s * self.hx).abs() + (c * self.hy).abs();
        [self.cx - ex, self.cy - ey, self.cx + ex, self.cy + ey]
    }

    /// Is the point inside, grown by `m` metres?
    pub fn contains(&self, x: f32, y: f32, m: f32) -> bool {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (x - self.cx, y - self.cy);
        let lx = c * dx + s * dy;
        let ly = -s * dx + c * dy;
        lx.abs() <= self.hx + m && ly.abs() <= self.hy + m
    }

    /// World point of local coordinates.
    pub fn local(&self, lx: f32, ly: f32) -> [f32; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.cx + c * lx - s * ly, self.cy + s * lx + c * ly]
    }
}

/// What an item is and how it is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Bed,
    Nightstand,
    Wardrobe,
    Bookshelf,
    Sofa,
    Armchair,
    Table,
    CoffeeTable,
    RoundTable,
    Chair,
    Desk,
    Cabinet,
    TvStand,
    Plant,
    Lamp,
    Counter,
    Fridge,
    Rug,
    Boxes,
    Bench,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Bed => "bed",
            Kind::Nightstand => "nightstand",
            Kind::Wardrobe => "wardrobe",
            Kind::Bookshelf => "bookshelf",
            Kind::Sofa => "sofa",
            Kind::Armchair => "armchair",
            Kind::Table => "table",
            Kind::CoffeeTable => "coffee_table",
            Kind::RoundTable => "round_table",
            Kind::Chair => "chair",
            Kind::Desk => "desk",
            Kind::Cabinet => "cabinet",
            Kind::TvStand => "tv_stand",
            Kind::Plant => "plant",
            Kind::Lamp => "lamp",
            Kind::Counter => "counter",
            Kind::Fridge => "fridge",
            Kind::Rug => "rug",
            Kind::Boxes => "boxes",
            Kind::Bench => "bench",
        }
    }

    /// Built-in items stay in every world variant; the rest is removable.
    pub fn removable(self) -> bool {
        !matches!(self, Kind::Counter | Kind::Fridge | Kind::Wardrobe)
    }

    /// Obstacles for the robot (rugs are flat).
    fn blocks(self) -> bool {
        self != Kind::Rug
    }

    /// Random (width, depth) in metres; width along the wall.
    fn size(self, rng: &mut Stream) -> (f32, f32) {
        let r = |rng: &mut Stream, a: f64, b: f64| rng.range(a, b) as f32;
        match self {
            Kind::Bed => {
                if rng.bernoulli(0.6) {
                    (r(rng, 1.4, 1.8), r(rng, 1.95, 2.1))
                } else {
                    (r(rng, 0.9, 1.0), r(rng, 1.95, 2.05))
                }
            }
            Kind::Nightstand => (r(rng, 0.4, 0.5), r(rng, 0.35, 0.45)),
            Kind::Wardrobe => (r(rng, 0.9, 1.6), r(rng, 0.55, 0.62)),
            Kind::Bookshelf => (r(rng, 0.7, 1.2), r(rng, 0.3, 0.4)),
            Kind::Sofa => (r(rng, 1.6, 2.3), r(rng, 0.8, 0.95)),
            Kind::Armchair => (r(rng, 0.75, 0.9), r(rng, 0.75, 0.9)),
            Kind::Table => (r(rng, 1.2, 1.8), r(rng, 0.75, 1.0)),
            Kind::CoffeeTable => (r(rng, 0.8, 1.2), r(rng, 0.45, 0.65)),
            Kind::RoundTable => {
                let d = r(rng, 0.8, 1.1);
                (d, d)
            }
            Kind::Chair => {
                let s = r(rng, 0.42, 0.5);
                (s, s)
            }
            Kind::Desk => (r(rng, 1.0, 1.5), r(rng, 0.55, 0.7)),
            Kind::Cabinet => (r(rng, 0.6, 1.5), r(rng, 0.4, 0.5)),
            Kind::TvStand => (r(rng, 1.2, 1.8), r(rng, 0.38, 0.45)),
            Kind::Plant => {
                let s = r(rng, 0.35, 0.6);
                (s, s)
            }
            Kind::Lamp => (0.4, 0.4),
            Kind::Counter => (r(rng, 1.8, 3.2), 0.62),
            Kind::Fridge => (r(rng, 0.65, 0.75), 0.68),
            Kind::Rug => (r(rng, 1.4, 2.4), r(rng, 1.0, 1.8)),
            Kind::Boxes => (r(rng, 0.4, 0.8), r(rng, 0.35, 0.6)),
            Kind::Bench => (r(rng, 1.0, 1.5), r(rng, 0.35, 0.45)),
        }
    }
}

/// A placed item.
#[derive(Clone, Debug)]
pub(crate) struct Item {
    pub kind: Kind,
    pub at: Footprint,
}

/// What the mesh builders of an item share: its footprint, the texture
/// scale and the materials drawn for it.
#[derive(Clone, Copy)]
struct Parts<'a> {
    pal: &'a Palette,
    f: Footprint,
    uv: UvScale,
    wood: usize,
    fabric: usize,
    plain: usize,
}

impl Parts<'_> {
    /// A box in item-local coordinates: `(b, material, lx, ly, hx, hy, z0,
    /// z1)` builds the box of centre (lx, ly), half sizes (hx, hy) and z
    /// range z0..z1.
    fn lbox(&self) -> impl Fn(&mut ObjBuilder, usize, f32, f32, f32, f32, f32, f32) + use<> {
        let (f, uv) = (self.f, self.uv);
        move |b: &mut ObjBuilder, m: usize, lx: f32, ly: f32, hx: f32, hy: f32, z0: f32, z1: f32| {
            let c = f.local(lx, ly);
            b.cuboid(m, c[0], c[1], f.yaw, hx, hy, z0, z1, uv);
        }
    }
}

/// Build the mesh of an item as one OBJ object.
pub(crate) fn build_item(b: &mut ObjBuilder, pal: &Palette, rng: &mut Stream, it: &Item) {
    // Every item draws a wood, a fabric and a plain material, in this order,
    // whether it uses them or not.
    let wood = pal.woods[rng.index(pal.woods.len())];
    let fabric = pal.fabrics[rng.index(pal.fabrics.len())];
    let plain = pal.plain[rng.index(pal.plain.len())];
    let p = Parts {
        pal,
        f: it.at,
        uv: UvScale(0.6),
        wood,
        fabric,
        plain,
    };
    match it.kind {
        Kind::Bed => beds::bed(b, &p, rng),
        Kind::Nightstand | Kind::Cabinet => storage::cabinet(b, &p, rng, it.kind),
        Kind::Wardrobe => storage::wardrobe(b, &p, rng),
        Kind::Bookshelf => storage::bookshelf(b, &p, rng),
        Kind::TvStand => storage::tv_stand(b, &p, rng),
        Kind::Boxes => storage::boxes(b, &p, rng),
        Kind::Sofa | Kind::Armchair => seating::sofa(b, &p, rng, it.kind),
        Kind::Chair => seating::chair(b, &p, rng),
        Kind::Bench => seating::bench(b, &p, rng),
        Kind::Table | Kind::CoffeeTable | Kind::Desk => tables::table(b, &p, rng, it.kind),
        Kind::RoundTable => tables::round_table(b, &p, rng),
        Kind::Counter => kitchen::counter(b, &p, rng),
        Kind::Fridge => kitchen::fridge(b, &p, rng),
        Kind::Plant => decor::plant(b, &p, rng),
        Kind::Lamp => decor::lamp(b, &p, rng),
        Kind::Rug => decor::rug(b, &p, rng),
    }
}
