//! Furniture: mesh builders for many kinds of object and their placement
//! in rooms without blocking doorways or cutting the free space apart.

use rpf_core::Stream;

use super::build::{ObjBuilder, UvScale};
use super::layout::{Layout, RoomKind, Side, WALL_T};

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

/// A coarse free-space raster used while placing furniture: 10 cm cells,
/// walls and footprints grown by the robot radius plus a safety margin.
#[derive(Clone, Debug)]
pub(crate) struct FreeGrid {
    cell: f32,
    w: usize,
    h: usize,
    blocked: Vec<bool>,
}

/// Growth of obstacles in the coarse raster (robot radius + margin).
const GROW: f32 = 0.2;

impl FreeGrid {
    pub fn new(layout: &Layout) -> Self {
        let cell = 0.1;
        let w = (layout.width / cell).ceil() as usize;
        let h = (layout.depth / cell).ceil() as usize;
        let mut g = Self {
            cell,
            w,
            h,
            blocked: vec![true; w * h],
        };
        for y in 0..h {
            for x in 0..w {
                let (px, py) = g.center(x, y);
                let inside_room = layout.rooms.iter().any(|r| {
                    let [a, b, c, d] = r.inner();
                    px > a + GROW && px < c - GROW && py > b + GROW && py < d - GROW
                });
                let in_door = layout.doors.iter().any(|d| {
                    let (along, across) = if d.vertical { (py, px) } else { (px, py) };
                    along > d.d0 + GROW
                        && along < d.d1 - GROW
                        && (across - d.line).abs() < WALL_T / 2.0 + GROW + 0.05
                });
                g.blocked[y * w + x] = !(inside_room || in_door);
            }
        }
        g
    }

    fn center(&self, x: usize, y: usize) -> (f32, f32) {
        ((x as f32 + 0.5) * self.cell, (y as f32 + 0.5) * self.cell)
    }

    /// Block the cells of a footprint (grown); returns the changed cells.
    pub fn stamp(&mut self, f: &Footprint) -> Vec<usize> {
        let [x0, y0, x1, y1] = f.bounds();
        let m = GROW;
        let cx0 = ((x0 - m) / self.cell).floor().max(0.0) as usize;
        let cy0 = ((y0 - m) / self.cell).floor().max(0.0) as usize;
        let cx1 = (((x1 + m) / self.cell).ceil() as usize).min(self.w);
        let cy1 = (((y1 + m) / self.cell).ceil() as usize).min(self.h);
        let mut changed = Vec::new();
        for y in cy0..cy1 {
            for x in cx0..cx1 {
                let i = y * self.w + x;
                if self.blocked[i] {
                    continue;
                }
                let (px, py) = self.center(x, y);
                if f.contains(px, py, m) {
                    self.blocked[i] = true;
                    changed.push(i);
                }
            }
        }
        changed
    }

    pub fn unstamp(&mut self, cells: &[usize]) {
        for &i in cells {
            self.blocked[i] = false;
        }
    }

    /// Is all free space one 4-connected component?
    pub fn connected(&self) -> bool {
        let Some(start) = self.blocked.iter().position(|b| !b) else {
            return false;
        };
        let total = self.blocked.iter().filter(|b| !**b).count();
        let mut seen = vec![false; self.blocked.len()];
        let mut stack = vec![start];
        seen[start] = true;
        let mut n = 0;
        while let Some(c) = stack.pop() {
            n += 1;
            let (x, y) = (c % self.w, c / self.w);
            let mut push = |i: usize| {
                if !self.blocked[i] && !seen[i] {
                    seen[i] = true;
                    stack.push(i);
                }
            };
            if x > 0 {
                push(c - 1);
            }
            if x + 1 < self.w {
                push(c + 1);
            }
            if y > 0 {
                push(c - self.w);
            }
            if y + 1 < self.h {
                push(c + self.w);
            }
        }
        n == total
    }

    /// Free fraction of a rectangle.
    pub fn free_fraction(&self, r: [f32; 4]) -> f32 {
        let (mut free, mut all) = (0usize, 0usize);
        for y in 0..self.h {
            for x in 0..self.w {
                let (px, py) = self.center(x, y);
                if px > r[0] && px < r[2] && py > r[1] && py < r[3] {
                    all += 1;
                    if !self.blocked[y * self.w + x] {
                        free += 1;
                    }
                }
            }
        }
        if all == 0 {
            0.0
        } else {
            free as f32 / all as f32
        }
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

/// How an item is placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// Back against a wall, facing the room.
    Wall,
    /// In a corner.
    Corner,
    /// Free-standing, away from walls (with chairs for tables).
    Center,
}

/// The furniture list of a room kind: (kind, mode, min count, max count).
fn plan(kind: RoomKind) -> &'static [(Kind, Mode, usize, usize)] {
    use Kind::*;
    use Mode::*;
    match kind {
        RoomKind::Living => &[
            (Sofa, Wall, 1, 1),
            (TvStand, Wall, 0, 1),
            (Rug, Center, 0, 1),
            (CoffeeTable, Center, 1, 1),
            (Armchair, Wall, 0, 2),
            (Bookshelf, Wall, 0, 2),
            (Cabinet, Wall, 0, 1),
            (Plant, Corner, 1, 2),
            (Lamp, Corner, 0, 1),
        ],
        RoomKind::Bedroom => &[
            (Bed, Wall, 1, 1),
            (Wardrobe, Wall, 0, 1),
            (Nightstand, Wall, 1, 2),
            (Desk, Wall, 0, 1),
            (Cabinet, Wall, 0, 1),
            (Rug, Center, 0, 1),
            (Plant, Corner, 0, 1),
            (Lamp, Corner, 0, 1),
        ],
        RoomKind::Kitchen => &[
            (Counter, Wall, 1, 2),
            (Fridge, Wall, 0, 1),
            (Table, Center, 0, 1),
            (Plant, Corner, 0, 1),
            (Cabinet, Wall, 0, 1),
        ],
        RoomKind::Dining => &[
            (Rug, Center, 0, 1),
            (Table, Center, 1, 1),
            (Cabinet, Wall, 0, 2),
            (Bookshelf, Wall, 0, 1),
            (Plant, Corner, 1, 2),
            (Lamp, Corner, 0, 1),
        ],
        RoomKind::Office => &[
            (Desk, Wall, 1, 2),
            (Bookshelf, Wall, 1, 3),
            (Cabinet, Wall, 0, 1),
            (Armchair, Wall, 0, 1),
            (RoundTable, Center, 0, 1),
            (Plant, Corner, 0, 2),
        ],
        RoomKind::Storage => &[
            (Boxes, Wall, 1, 4),
            (Bookshelf, Wall, 0, 2),
            (Bench, Wall, 0, 1),
            (Wardrobe, Wall, 0, 1),
            (Plant, Corner, 0, 1),
        ],
    }
}

/// Door keep-out zones (axis-aligned rectangles) that furniture must not
/// touch: the opening plus 1.0 m into each room, widened by 0.3 m.
fn keep_outs(layout: &Layout) -> Vec<[f32; 4]> {
    layout
        .doors
        .iter()
        .map(|d| {
            let (a0, a1) = (d.d0 - 0.3, d.d1 + 0.3);
            let (c0, c1) = (d.line - 1.1, d.line + 1.1);
            if d.vertical {
                [c0, a0, c1, a1]
            } else {
                [a0, c0, a1, c1]
            }
        })
        .collect()
}

fn overlaps(a: [f32; 4], b: [f32; 4], gap: f32) -> bool {
    a[0] < b[2] + gap && b[0] < a[2] + gap && a[1] < b[3] + gap && b[1] < a[3] + gap
}

/// Furniture placement state for one house.
pub(crate) struct Placer<'a> {
    layout: &'a Layout,
    grid: FreeGrid,
    keep_out: Vec<[f32; 4]>,
    pub items: Vec<Item>,
}

impl<'a> Placer<'a> {
    pub fn new(layout: &'a Layout) -> Self {
        Self {
            layout,
            grid: FreeGrid::new(layout),
            keep_out: keep_outs(layout),
            items: Vec::new(),
        }
    }

    /// Try to add items (a group is accepted or rejected as a whole).
    fn try_add(&mut self, room: usize, group: &[Item]) -> bool {
        let inner = self.layout.rooms[room].inner();
        for it in group {
            let b = it.at.bounds();
            if b[0] < inner[0] - 1e-3
                || b[1] < inner[1] - 1e-3
                || b[2] > inner[2] + 1e-3
                || b[3] > inner[3] + 1e-3
            {
                return false;
            }
            if it.kind.blocks() && self.keep_out.iter().any(|k| overlaps(*k, b, 0.0)) {
                return false;
            }
            let clash = |other: &Item| {
                let same_layer = it.kind.blocks() == other.kind.blocks();
                same_layer && overlaps(other.at.bounds(), b, 0.05)
            };
            if self.items.iter().any(clash) {
                return false;
            }
        }
        for (i, a) in group.iter().enumerate() {
            for c in &group[i + 1..] {
                if a.kind.blocks()
                    && c.kind.blocks()
                    && overlaps(a.at.bounds(), c.at.bounds(), 0.02)
                {
                    return false;
                }
            }
        }
        let mut changed = Vec::new();
        for it in group.iter().filter(|it| it.kind.blocks()) {
            changed.extend(self.grid.stamp(&it.at));
        }
        let ok = self.grid.connected() && self.grid.free_fraction(inner) > 0.35;
        if !ok {
            self.grid.unstamp(&changed);
            return false;
        }
        self.items.extend(group.iter().cloned());
        true
    }

    /// Furnish every room.
    pub fn furnish(&mut self, rng: &mut Stream) {
        for room in 0..self.layout.rooms.len() {
            let kind = self.layout.rooms[room].kind;
            let sides = self.layout.sides(room);
            for &(k, mode, lo, hi) in plan(kind) {
                let count = lo + rng.index(hi - lo + 1);
                for _ in 0..count {
                    for _attempt in 0..25 {
                        let group = match mode {
                            Mode::Wall => self.wall_item(rng, &sides, k),
                            Mode::Corner => self.corner_item(rng, room, k),
                            Mode::Center => self.center_item(rng, room, k),
                        };
                        if let Some(g) = group
                            && self.try_add(room, &g)
                        {
                            break;
                        }
                    }
                }
            }
        }
    }

    fn wall_item(&self, rng: &mut Stream, sides: &[Side], kind: Kind) -> Option<Vec<Item>> {
        let (w, d) = kind.size(rng);
        let total: f32 = sides.iter().map(|s| s.len).sum();
        let mut pick = rng.uniform() as f32 * total;
        let side = sides.iter().find(|s| {
            pick -= s.len;
            pick <= 0.0
        })?;
        if side.len < w + 0.1 {
            return None;
        }
        let s = 0.05 + w / 2.0 + rng.uniform() as f32 * (side.len - w - 0.1);
        if side
            .openings
            .iter()
            .any(|&(a, b)| s + w / 2.0 > a - 0.1 && s - w / 2.0 < b + 0.1)
        {
            return None;
        }
        let n = side.normal();
        let p = side.at(s);
        let gap = 0.01;
        let yaw = (-side.e[1]).atan2(-side.e[0]);
        let at = Footprint {
            cx: p[0] + n[0] * (d / 2.0 + gap),
            cy: p[1] + n[1] * (d / 2.0 + gap),
            yaw,
            hx: w / 2.0,
            hy: d / 2.0,
        };
        let mut group = vec![Item { kind, at }];
        if kind == Kind::Desk {
            // A chair in front of the desk, facing it.
            let cs = 0.46;
            let c = at.local(0.0, d / 2.0 + 0.15 + cs / 2.0);
            group.push(Item {
                kind: Kind::Chair,
                at: Footprint {
                    cx: c[0],
                    cy: c[1],
                    yaw: yaw + std::f32::consts::PI,
                    hx: cs / 2.0,
                    hy: cs / 2.0,
                },
            });
        }
        Some(group)
    }

    fn corner_item(&self, rng: &mut Stream, room: usize, kind: Kind) -> Option<Vec<Item>> {
        let (w, d) = kind.size(rng);
        let [x0, y0, x1, y1] = self.layout.rooms[room].inner();
        let m = 0.03;
        let (cx, cy) = match rng.index(4) {
            0 => (x0 + m + w / 2.0, y0 + m + d / 2.0),
            1 => (x1 - m - w / 2.0, y0 + m + d / 2.0),
            2 => (x1 - m - w / 2.0, y1 - m - d / 2.0),
            _ => (x0 + m + w / 2.0, y1 - m - d / 2.0),
        };
        Some(vec![Item {
            kind,
            at: Footprint {
                cx,
                cy,
                yaw: 0.0,
                hx: w / 2.0,
                hy: d / 2.0,
            },
        }])
    }

    fn center_item(&self, rng: &mut Stream, room: usize, kind: Kind) -> Option<Vec<Item>> {
        let (w, d) = kind.size(rng);
        let [x0, y0, x1, y1] = self.layout.rooms[room].inner();
        let rotated = rng.bernoulli(0.5);
        let (ex, ey) = if rotated {
            (d / 2.0, w / 2.0)
        } else {
            (w / 2.0, d / 2.0)
        };
        let pad = if kind == Kind::Rug { 0.3 } else { 0.75 };
        let (ax, bx) = (x0 + pad + ex, x1 - pad - ex);
        let (ay, by) = (y0 + pad + ey, y1 - pad - ey);
        if ax > bx || ay > by {
            return None;
        }
        let cx = ax + (bx - ax) * rng.uniform() as f32;
        let cy = ay + (by - ay) * rng.uniform() as f32;
        let yaw = if rotated {
            std::f32::consts::FRAC_PI_2
        } else {
            0.0
        };
        let at = Footprint {
            cx,
            cy,
            yaw,
            hx: w / 2.0,
            hy: d / 2.0,
        };
        let mut group = vec![Item { kind, at }];
        if matches!(kind, Kind::Table | Kind::RoundTable) {
            let cs = rng.range(0.42, 0.48) as f32;
            let mut seats: Vec<(f32, f32, f32)> = Vec::new(); // local x, local y, facing yaw
            let off = |h: f32| h + 0.05 + cs / 2.0;
            if kind == Kind::RoundTable {
                let n = 2 + rng.index(3);
                let a0 = rng.uniform() as f32 * std::f32::consts::TAU;
                for i in 0..n {
                    let a = a0 + std::f32::consts::TAU * i as f32 / n as f32;
                    let r = off(w / 2.0);
                    seats.push((r * a.cos(), r * a.sin(), a + std::f32::consts::PI));
                }
            } else {
                let per_side = if w > 1.4 { 2 } else { 1 };
                for k in 0..per_side {
                    let lx = if per_side == 1 {
                        0.0
                    } else {
                        (k as f32 - 0.5) * w * 0.5
                    };
                    if rng.bernoulli(0.85) {
                        seats.push((lx, off(d / 2.0), -std::f32::consts::FRAC_PI_2));
                    }
                    if rng.bernoulli(0.85) {
                        seats.push((lx, -off(d / 2.0), std::f32::consts::FRAC_PI_2));
                    }
                }
                if rng.bernoulli(0.5) {
                    seats.push((off(w / 2.0), 0.0, std::f32::consts::PI));
                }
                if rng.bernoulli(0.5) {
                    seats.push((-off(w / 2.0), 0.0, 0.0));
                }
            }
            for (lx, ly, face) in seats {
                let c = at.local(lx, ly);
                // Chairs face the table: local +y of the chair points at it.
                group.push(Item {
                    kind: Kind::Chair,
                    at: Footprint {
                        cx: c[0],
                        cy: c[1],
                        yaw: yaw + face - std::f32::consts::FRAC_PI_2,
                        hx: cs / 2.0,
                        hy: cs / 2.0,
                    },
                });
            }
        }
        Some(group)
    }
}

/// Build the mesh of an item as one OBJ object.
pub(crate) fn build_item(b: &mut ObjBuilder, pal: &Palette, rng: &mut Stream, it: &Item) {
    let f = it.at;
    let uv = UvScale(0.6);
    let wood = pal.woods[rng.index(pal.woods.len())];
    let fabric = pal.fabrics[rng.index(pal.fabrics.len())];
    let plain = pal.plain[rng.index(pal.plain.len())];
    // A box in item-local coordinates: centre (lx, ly), half sizes, z range.
    let lbox =
        |b: &mut ObjBuilder, m: usize, lx: f32, ly: f32, hx: f32, hy: f32, z0: f32, z1: f32| {
            let c = f.local(lx, ly);
            b.cuboid(m, c[0], c[1], f.yaw, hx, hy, z0, z1, uv);
        };
    let (hx, hy) = (f.hx, f.hy);
    match it.kind {
        Kind::Bed => {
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
        Kind::Nightstand | Kind::Cabinet => {
            let h = if it.kind == Kind::Nightstand {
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
        Kind::Wardrobe => {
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
        Kind::Bookshelf => {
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
        Kind::Sofa | Kind::Armchair => {
            let seat_h = rng.range(0.4, 0.46) as f32;
            let back_h = rng.range(0.78, 0.95) as f32;
            let arm = 0.14;
            lbox(b, fabric, 0.0, 0.05, hx - arm, hy - 0.05, 0.08, seat_h);
            lbox(b, fabric, 0.0, -hy + 0.1, hx, 0.1, 0.08, back_h);
            lbox(
                b,
                fabric,
                -hx + arm / 2.0,
                0.0,
                arm / 2.0,
                hy,
                0.08,
                seat_h + 0.18,
            );
            lbox(
                b,
                fabric,
                hx - arm / 2.0,
                0.0,
                arm / 2.0,
                hy,
                0.08,
                seat_h + 0.18,
            );
            for (lx, ly) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                lbox(
                    b,
                    pal.dark,
                    lx * (hx - 0.05),
                    ly * (hy - 0.05),
                    0.03,
                    0.03,
                    0.0,
                    0.08,
                );
            }
            if it.kind == Kind::Sofa {
                let n = if hx > 1.0 { 3 } else { 2 };
                let cw = (2.0 * (hx - arm)) / n as f32;
                for k in 0..n {
                    let lx = -hx + arm + cw * (k as f32 + 0.5);
                    lbox(
                        b,
                        plain,
                        lx,
                        -hy + 0.28,
                        cw / 2.0 - 0.03,
                        0.08,
                        seat_h,
                        seat_h + 0.35,
                    );
                }
            }
        }
        Kind::Table | Kind::CoffeeTable | Kind::Desk => {
            let h = match it.kind {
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
            if it.kind == Kind::Desk {
                lbox(b, plain, hx - 0.22, 0.0, 0.2, hy - 0.03, 0.0, h - 0.04);
                if rng.bernoulli(0.6) {
                    // A monitor.
                    lbox(b, pal.screen, 0.0, -hy * 0.4, 0.25, 0.02, h + 0.1, h + 0.42);
                    lbox(b, pal.dark, 0.0, -hy * 0.4, 0.03, 0.05, h, h + 0.1);
                }
            }
        }
        Kind::RoundTable => {
            let h = rng.range(0.72, 0.76) as f32;
            let top = if rng.bernoulli(0.7) { wood } else { plain };
            b.prism(top, f.cx, f.cy, hx, hx, h - 0.04, h, 10, uv);
            b.prism(pal.dark, f.cx, f.cy, 0.05, 0.05, 0.03, h - 0.04, 6, uv);
            b.prism(pal.dark, f.cx, f.cy, hx * 0.5, hx * 0.5, 0.0, 0.03, 8, uv);
        }
        Kind::Chair => {
            let seat = rng.range(0.43, 0.47) as f32;
            let m = if rng.bernoulli(0.5) { wood } else { plain };
            lbox(b, m, 0.0, 0.0, hx, hy, seat - 0.04, seat);
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                lbox(
                    b,
                    m,
                    sx * (hx - 0.03),
                    sy * (hy - 0.03),
                    0.018,
                    0.018,
                    0.0,
                    seat - 0.04,
                );
            }
            // Back rest on the side away from the table (local -y).
            lbox(
                b,
                m,
                0.0,
                -hy + 0.02,
                hx,
                0.02,
                seat,
                seat + rng.range(0.4, 0.5) as f32,
            );
        }
        Kind::TvStand => {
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
        Kind::Plant => {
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
        Kind::Lamp => {
            let h = rng.range(1.4, 1.7) as f32;
            b.prism(pal.dark, f.cx, f.cy, 0.15, 0.15, 0.0, 0.03, 8, uv);
            b.prism(pal.metal, f.cx, f.cy, 0.02, 0.02, 0.03, h, 5, uv);
            b.prism(pal.paper, f.cx, f.cy, 0.2, 0.13, h - 0.05, h + 0.25, 8, uv);
        }
        Kind::Counter => {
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
        Kind::Fridge => {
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
        Kind::Rug => {
            let m = pal.rug[rng.index(pal.rug.len())];
            lbox(b, m, 0.0, 0.0, hx, hy, 0.0, 0.012);
        }
        Kind::Boxes => {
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
        Kind::Bench => {
            let h = rng.range(0.42, 0.48) as f32;
            lbox(b, wood, 0.0, 0.0, hx, hy, h - 0.05, h);
            lbox(b, wood, -hx + 0.05, 0.0, 0.03, hy - 0.02, 0.0, h - 0.05);
            lbox(b, wood, hx - 0.05, 0.0, 0.03, hy - 0.02, 0.0, h - 0.05);
        }
    }
}
