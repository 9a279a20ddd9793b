//! Where furniture goes: the furniture plan of each room kind, and its
//! placement against walls, in corners or free-standing, never in front of
//! a doorway and never cutting the free space apart.

use rpf_core::Stream;

use super::grid::FreeGrid;
use super::{Footprint, Item, Kind};
use crate::house::layout::{Layout, RoomKind, Side};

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
        RoomKind::Hall => &[
            (Cabinet, Wall, 0, 1),
            (Bench, Wall, 0, 1),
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
    /// Added to the largest count of every entry of a room's plan whose
    /// count varies (furniture density: 0 for the textured houses).
    extra: usize,
    pub items: Vec<Item>,
}

impl<'a> Placer<'a> {
    pub fn new(layout: &'a Layout, extra: usize) -> Self {
        Self {
            layout,
            grid: FreeGrid::new(layout),
            keep_out: keep_outs(layout),
            extra,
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
                let hi = if hi > lo { hi + self.extra } else { hi };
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
            let seats = table_seats(rng, kind, w, d, cs);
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

/// Chair positions around a table of kind `kind` and size `w` x `d` for
/// chairs of size `cs`: (local x, local y, yaw the chair faces) each.
fn table_seats(rng: &mut Stream, kind: Kind, w: f32, d: f32, cs: f32) -> Vec<(f32, f32, f32)> {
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
    seats
}
