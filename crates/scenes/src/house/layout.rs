//! House layouts: rooms from recursive splits of a rectangle, doorways
//! between adjacent rooms forming a connected graph.

use rpf_core::Stream;

/// Wall thickness (m).
pub(crate) const WALL_T: f32 = 0.12;
/// Wall height (m).
pub(crate) const WALL_H: f32 = 2.6;
/// Door opening height (m).
pub(crate) const DOOR_H: f32 = 2.1;

/// The layout family of a house style: room sizes, door widths, halls and
/// open-plan openings. [`LayoutStyle::CLASSIC`] draws exactly what the
/// textured houses always drew; the other families draw more, never less.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LayoutStyle {
    /// Smallest room side (m, between wall centre lines).
    pub min_side: f64,
    /// Where a room is cut, as fractions of its longer side.
    pub cut: (f64, f64),
    /// Door width range (m).
    pub door: (f64, f64),
    /// Probability of a door in a wall that the spanning tree does not need.
    pub extra_door: f64,
    /// Probability of a hall: a corridor 1.1-1.4 m wide along the house,
    /// rooms on both sides, doors to it placed first.
    pub hall: f64,
    /// Probability that a door becomes an open-plan opening 1.6-3.0 m wide.
    pub opening: f64,
}

impl LayoutStyle {
    /// The textured houses' layouts.
    pub const CLASSIC: LayoutStyle = LayoutStyle {
        min_side: 2.6,
        cut: (0.35, 0.65),
        door: (1.0, 1.35),
        extra_door: 0.3,
        hall: 0.0,
        opening: 0.0,
    };
}

/// What a room is used for; decides its furniture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RoomKind {
    Living,
    Bedroom,
    Kitchen,
    Dining,
    Office,
    Storage,
    /// A corridor (only in layouts with a hall).
    Hall,
}

/// A rectangular room between wall centre lines.
#[derive(Clone, Debug)]
pub(crate) struct Room {
    pub x0: f32,
    pub y0: f32,
    pub x1: f32,
    pub y1: f32,
    pub kind: RoomKind,
}

impl Room {
    /// Interior rectangle (inside the wall faces).
    pub fn inner(&self) -> [f32; 4] {
        let h = WALL_T / 2.0;
        [self.x0 + h, self.y0 + h, self.x1 - h, self.y1 - h]
    }

    pub fn area(&self) -> f32 {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
}

/// A doorway in the wall between rooms `a` and `b`.
#[derive(Clone, Debug)]
pub(crate) struct Door {
    pub a: usize,
    pub b: usize,
    /// The wall runs along y (constant x = `line`) if true, else along x.
    pub vertical: bool,
    /// Wall centre coordinate (x if vertical, else y).
    pub line: f32,
    /// Opening interval along the wall.
    pub d0: f32,
    pub d1: f32,
}

/// One inner wall side of a room: the line from `p` along unit direction
/// `e` for `len` metres, with the room on its left (e x z is the inward
/// normal).
#[derive(Clone, Debug)]
pub(crate) struct Side {
    pub p: [f32; 2],
    pub e: [f32; 2],
    pub len: f32,
    /// Door openings as intervals of the side parameter s in [0, len].
    pub openings: Vec<(f32, f32)>,
    /// On the outside of the house.
    pub exterior: bool,
}

impl Side {
    pub fn normal(&self) -> [f32; 2] {
        [self.e[1], -self.e[0]]
    }

    pub fn at(&self, s: f32) -> [f32; 2] {
        [self.p[0] + s * self.e[0], self.p[1] + s * self.e[1]]
    }

    /// The stretches `(s0, s1)` of wall between the openings.
    pub fn spans(&self) -> Vec<(f32, f32)> {
        let mut s = 0.0f32;
        let mut out = Vec::new();
        for &(a, c) in &self.openings {
            if a > s + 1e-3 {
                out.push((s, a));
            }
            s = s.max(c);
        }
        if self.len > s + 1e-3 {
            out.push((s, self.len));
        }
        out
    }
}

/// A house layout.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    pub width: f32,
    pub depth: f32,
    pub rooms: Vec<Room>,
    pub doors: Vec<Door>,
}

impl Layout {
    /// Random layout with `n_rooms` rooms (fewer if the rectangle cannot be
    /// split further), or None if the doors cannot connect every room.
    pub fn random(
        rng: &mut Stream,
        n_rooms: usize,
        room_area: (f64, f64),
        style: &LayoutStyle,
    ) -> Option<Layout> {
        let (width, depth) = outline(rng, n_rooms, room_area, style.min_side);
        // A hall is drawn only by styles that have them, so that the
        // classic layouts draw what they always drew.
        let hall = if style.hall > 0.0 && rng.bernoulli(style.hall) {
            hall_strip(rng, width, depth, style.min_side)
        } else {
            None
        };
        let rects = match hall {
            None => split_rects(rng, vec![[0.0, 0.0, width, depth]], n_rooms, style),
            Some((sides, strip)) => {
                let mut r = split_rects(rng, sides.to_vec(), n_rooms.saturating_sub(1), style);
                r.push(strip);
                r
            }
        };
        let mut rooms: Vec<Room> = rects
            .iter()
            .map(|r| Room {
                x0: r[0] as f32,
                y0: r[1] as f32,
                x1: r[2] as f32,
                y1: r[3] as f32,
                kind: RoomKind::Storage,
            })
            .collect();
        let n_plain = rooms.len() - usize::from(hall.is_some());
        assign_kinds(rng, &mut rooms[..n_plain]);
        if hall.is_some() {
            rooms[n_plain].kind = RoomKind::Hall;
        }
        let mut walls = shared_walls(&rooms);
        rng.shuffle(&mut walls);
        if hall.is_some() {
            // Doors to the hall first: the rooms open onto it.
            let h = n_plain;
            walls.sort_by_key(|w| w.a != h && w.b != h);
        }
        let doors = place_doors(rng, rooms.len(), &walls, style)?;
        Some(Layout {
            width: width as f32,
            depth: depth as f32,
            rooms,
            doors,
        })
    }

    /// The four inner wall sides of room `i`, with door openings.
    pub fn sides(&self, i: usize) -> Vec<Side> {
        let r = &self.rooms[i];
        let [ix0, iy0, ix1, iy1] = r.inner();
        let eq = |u: f32, v: f32| (u - v).abs() < 1e-4;
        // (start, direction, length, wall line, vertical?)
        let specs = [
            ([ix1, iy0], [-1.0, 0.0], ix1 - ix0, r.y0, false), // bottom, normal +y
            ([ix1, iy1], [0.0, -1.0], iy1 - iy0, r.x1, true),  // right, normal -x
            ([ix0, iy1], [1.0, 0.0], ix1 - ix0, r.y1, false),  // top, normal -y
            ([ix0, iy0], [0.0, 1.0], iy1 - iy0, r.x0, true),   // left, normal +x
        ];
        specs
            .iter()
            .map(|&(p, e, len, line, vertical)| {
                let mut openings = Vec::new();
                for d in &self.doors {
                    if (d.a == i || d.b == i) && d.vertical == vertical && eq(d.line, line) {
                        // Convert the door interval to the side parameter.
                        let (c0, c1) = if vertical {
                            (d.d0 - p[1], d.d1 - p[1])
                        } else {
                            (d.d0 - p[0], d.d1 - p[0])
                        };
                        let (s0, s1) = if (if vertical { e[1] } else { e[0] }) > 0.0 {
                            (c0, c1)
                        } else {
                            (-c1, -c0)
                        };
                        openings.push((s0.max(0.0), s1.min(len)));
                    }
                }
                openings.sort_by(|a, b| a.0.total_cmp(&b.0));
                let exterior = if vertical {
                    eq(line, 0.0) || eq(line, self.width)
                } else {
                    eq(line, 0.0) || eq(line, self.depth)
                };
                Side {
                    p,
                    e,
                    len,
                    openings,
                    exterior,
                }
            })
            .collect()
    }
}

/// Snap a length to 5 cm.
fn snap(v: f64) -> f64 {
    (v * 20.0).round() / 20.0
}

/// Width and depth of the house: the sum of `n_rooms` random room areas
/// as a rectangle of random aspect ratio.
fn outline(rng: &mut Stream, n_rooms: usize, room_area: (f64, f64), min_side: f64) -> (f64, f64) {
    let area: f64 = (0..n_rooms)
        .map(|_| rng.range(room_area.0, room_area.1))
        .sum();
    let aspect = rng.range(1.0, 1.7);
    let mut width = (area * aspect).sqrt();
    let mut depth = area / width;
    if rng.bernoulli(0.5) {
        std::mem::swap(&mut width, &mut depth);
    }
    (
        snap(width.max(min_side * 1.2)),
        snap(depth.max(min_side * 1.2)),
    )
}

/// A hall along the longer side of the house: the two rectangles beside it
/// and the corridor itself, or None if the house is too narrow for rooms
/// of `min_side` on both sides.
fn hall_strip(
    rng: &mut Stream,
    width: f64,
    depth: f64,
    min_side: f64,
) -> Option<([[f64; 4]; 2], [f64; 4])> {
    let c = snap(rng.range(1.1, 1.4));
    let along_x = width >= depth;
    let across = if along_x { depth } else { width };
    let room = across - c;
    if room < 2.0 * min_side {
        return None;
    }
    let a = snap(min_side + rng.uniform() * (room - 2.0 * min_side));
    Some(if along_x {
        (
            [[0.0, 0.0, width, a], [0.0, a + c, width, depth]],
            [0.0, a, width, a + c],
        )
    } else {
        (
            [[0.0, 0.0, a, depth], [a + c, 0.0, width, depth]],
            [a, 0.0, a + c, depth],
        )
    })
}

/// Split rectangles [x0, y0, x1, y1] into up to `n_rooms` rectangles, one
/// cut at a time.
fn split_rects(
    rng: &mut Stream,
    mut rects: Vec<[f64; 4]>,
    n_rooms: usize,
    style: &LayoutStyle,
) -> Vec<[f64; 4]> {
    while rects.len() < n_rooms {
        if !split_largest(rng, &mut rects, style) {
            break;
        }
    }
    rects
}

/// Split the largest splittable rectangle along its longer side; false if
/// none can be split.
fn split_largest(rng: &mut Stream, rects: &mut Vec<[f64; 4]>, style: &LayoutStyle) -> bool {
    let min_side = style.min_side;
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by(|&a, &b| {
        let aa = (rects[a][2] - rects[a][0]) * (rects[a][3] - rects[a][1]);
        let bb = (rects[b][2] - rects[b][0]) * (rects[b][3] - rects[b][1]);
        bb.total_cmp(&aa).then(a.cmp(&b))
    });
    for &i in &order {
        let [x0, y0, x1, y1] = rects[i];
        let (w, h) = (x1 - x0, y1 - y0);
        let along_x = if (w - h).abs() < 0.5 {
            rng.bernoulli(0.5)
        } else {
            w > h
        };
        let span = if along_x { w } else { h };
        if span < 2.0 * min_side {
            continue;
        }
        let lo = (style.cut.0 * span).max(min_side);
        let hi = (style.cut.1 * span).min(span - min_side);
        if lo > hi {
            continue;
        }
        let cut = snap(rng.range(lo, hi));
        if along_x {
            rects[i] = [x0, y0, x0 + cut, y1];
            rects.push([x0 + cut, y0, x1, y1]);
        } else {
            rects[i] = [x0, y0, x1, y0 + cut];
            rects.push([x0, y0 + cut, x1, y1]);
        }
        return true;
    }
    false
}

/// A wall shared by two rooms, long enough for a door.
#[derive(Clone, Copy, Debug)]
struct SharedWall {
    a: usize,
    b: usize,
    /// The wall runs along y (at x = `line`).
    vertical: bool,
    line: f32,
    /// The shared stretch along the wall.
    lo: f32,
    hi: f32,
}

/// Adjacent pairs of rooms with enough shared wall for a door.
fn shared_walls(rooms: &[Room]) -> Vec<SharedWall> {
    let mut walls = Vec::new();
    for i in 0..rooms.len() {
        for j in i + 1..rooms.len() {
            let (a, b) = (&rooms[i], &rooms[j]);
            let eq = |u: f32, v: f32| (u - v).abs() < 1e-4;
            let wall = |vertical: bool, line: f32, lo: f32, hi: f32| SharedWall {
                a: i,
                b: j,
                vertical,
                line,
                lo,
                hi,
            };
            if eq(a.x1, b.x0) || eq(b.x1, a.x0) {
                let line = if eq(a.x1, b.x0) { a.x1 } else { a.x0 };
                let (lo, hi) = (a.y0.max(b.y0), a.y1.min(b.y1));
                if hi - lo >= 1.8 {
                    walls.push(wall(true, line, lo, hi));
                }
            } else if eq(a.y1, b.y0) || eq(b.y1, a.y0) {
                let line = if eq(a.y1, b.y0) { a.y1 } else { a.y0 };
                let (lo, hi) = (a.x0.max(b.x0), a.x1.min(b.x1));
                if hi - lo >= 1.8 {
                    walls.push(wall(false, line, lo, hi));
                }
            }
        }
    }
    walls
}

/// Doors in the shared walls, in their (shuffled) order: every wall that
/// joins two not yet connected groups of rooms gets one (a random spanning
/// tree), the others with probability 0.3. None if the rooms do not end up
/// connected.
fn place_doors(
    rng: &mut Stream,
    n_rooms: usize,
    walls: &[SharedWall],
    style: &LayoutStyle,
) -> Option<Vec<Door>> {
    let mut parent: Vec<usize> = (0..n_rooms).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        p[x] = r;
        r
    }
    let mut doors = Vec::new();
    for w in walls {
        let (ri, rj) = (find(&mut parent, w.a), find(&mut parent, w.b));
        let tree = ri != rj;
        if tree || rng.bernoulli(style.extra_door) {
            if tree {
                parent[ri] = rj;
            }
            let margin = WALL_T / 2.0 + 0.2;
            let mut width = rng.range(style.door.0, style.door.1) as f32;
            if style.opening > 0.0 && rng.bernoulli(style.opening) {
                let room = w.hi - w.lo - 2.0 * margin;
                width = width.max((rng.range(1.6, 3.0) as f32).min(room));
            }
            let (a, b) = (w.lo + margin, w.hi - margin - width);
            let d0 = if b > a {
                a + (b - a) * rng.uniform() as f32
            } else {
                a
            };
            doors.push(Door {
                a: w.a,
                b: w.b,
                vertical: w.vertical,
                line: w.line,
                d0,
                d1: d0 + width,
            });
        }
    }
    let root = find(&mut parent, 0);
    if (0..n_rooms).any(|i| find(&mut parent, i) != root) {
        return None;
    }
    Some(doors)
}

fn assign_kinds(rng: &mut Stream, rooms: &mut [Room]) {
    let mut order: Vec<usize> = (0..rooms.len()).collect();
    order.sort_by(|&a, &b| rooms[b].area().total_cmp(&rooms[a].area()).then(a.cmp(&b)));
    let mut pool = [
        RoomKind::Bedroom,
        RoomKind::Kitchen,
        RoomKind::Office,
        RoomKind::Dining,
        RoomKind::Bedroom,
        RoomKind::Storage,
        RoomKind::Living,
        RoomKind::Office,
    ];
    rng.shuffle(&mut pool[1..]);
    for (k, &i) in order.iter().enumerate() {
        rooms[i].kind = if k == 0 {
            RoomKind::Living
        } else {
            pool[(k - 1) % pool.len()]
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halls_and_door_widths_follow_the_layout_style() {
        let style = LayoutStyle {
            min_side: 2.2,
            cut: (0.3, 0.7),
            door: (0.8, 0.95),
            extra_door: 0.0,
            hall: 1.0,
            opening: 0.0,
        };
        let mut halls = 0;
        for seed in 0..20u64 {
            let mut rng = Stream::derive("layout test", &[seed]);
            let Some(l) = Layout::random(&mut rng, 6, (8.0, 20.0), &style) else {
                continue;
            };
            for d in &l.doors {
                let w = d.d1 - d.d0;
                assert!((0.8..=0.95).contains(&w), "door {w} m");
            }
            let hall: Vec<&Room> = l
                .rooms
                .iter()
                .filter(|r| r.kind == RoomKind::Hall)
                .collect();
            assert!(hall.len() <= 1);
            if let Some(h) = hall.first() {
                halls += 1;
                let narrow = (h.x1 - h.x0).min(h.y1 - h.y0);
                let long = (h.x1 - h.x0).max(h.y1 - h.y0);
                assert!(
                    (1.1 - 1e-4..=1.4 + 1e-4).contains(&narrow),
                    "hall {narrow} m wide"
                );
                assert!(
                    (long - l.width.max(l.depth)).abs() < 1e-4,
                    "the hall spans the house"
                );
                // Every room but the hall is at least min_side on each side.
                for r in l.rooms.iter().filter(|r| r.kind != RoomKind::Hall) {
                    assert!((r.x1 - r.x0).min(r.y1 - r.y0) >= 2.2 - 1e-4);
                }
            }
        }
        assert!(halls >= 15, "only {halls} of 20 layouts had a hall");
        // The classic family never draws a hall.
        for seed in 0..20u64 {
            let mut rng = Stream::derive("layout test", &[seed]);
            if let Some(l) = Layout::random(&mut rng, 6, (11.0, 22.0), &LayoutStyle::CLASSIC) {
                assert!(l.rooms.iter().all(|r| r.kind != RoomKind::Hall));
            }
        }
    }
}
