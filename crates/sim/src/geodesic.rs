//! Geodesic distance (m) to a goal through navigable space, for the
//! metrics.
//!
//! **Method.** Dijkstra's algorithm over navigable cell centres with a
//! 48-direction stencil: every move (a, b) with max(|a|, |b|) <= 4 cells and
//! gcd(|a|, |b|) = 1, of cost its Euclidean length, allowed when every cell
//! its segment touches is navigable. The field is seeded with the exact
//! distance from the goal point to the centres of the navigable cells of
//! the 3 x 3 block around it that it sees. A query at a point returns the
//! straight-line distance when the segment to the goal is collision-free,
//! else the least `field(q) + |p - q|` over the navigable cells q of the
//! 3 x 3 block around the point that it sees.
//!
//! **Error.** A path made of stencil moves is a real collision-free
//! polyline, so the result never underestimates the geodesic distance
//! through navigable cells. Its overestimate comes from the directions the
//! stencil lacks: the widest angular gap is 14.04 deg (between (1, 0) and
//! (4, 1)), so a straight stretch costs at most 1 / cos(7.02 deg) - 1 =
//! [`MAX_RELATIVE_ERROR`] = 0.76 % more than its length; bends around
//! obstacle corners add at most about one cell (5 cm) each because the
//! path runs through cell centres. (8-connected Dijkstra would overestimate
//! by up to 8.2 %.)

use crate::error::SimError;
use crate::world::World;

/// Half-size of the Dijkstra stencil in cells.
pub const STENCIL_RADIUS: i32 = 4;

/// Largest relative overestimate of a straight distance by the stencil:
/// 1 / cos(atan(1/4) / 2) - 1.
pub const MAX_RELATIVE_ERROR: f64 = 0.0076;

#[derive(Clone, Debug)]
struct Move {
    dx: i32,
    dy: i32,
    cost: f32,
    /// Cells touched by the segment between the two centres, endpoints
    /// excluded.
    through: Vec<(i32, i32)>,
}

fn gcd(a: i32, b: i32) -> i32 {
    if b == 0 { a.abs() } else { gcd(b, a % b) }
}

/// Does the segment from (0.5, 0.5) to (a + 0.5, b + 0.5) meet the closed
/// square [i, i + 1] x [j, j + 1]? (Slab test, cell units.)
fn touches(a: i32, b: i32, i: i32, j: i32) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (o, d, lo) in [
        (0.5, f64::from(a), f64::from(i)),
        (0.5, f64::from(b), f64::from(j)),
    ] {
        let hi = lo + 1.0;
        if d == 0.0 {
            if o < lo || o > hi {
                return false;
            }
        } else {
            let (mut ta, mut tb) = ((lo - o) / d, (hi - o) / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
    }
    t0 <= t1
}

fn stencil(cell: f64) -> Vec<Move> {
    let r = STENCIL_RADIUS;
    let mut moves = Vec::new();
    for b in -r..=r {
        for a in -r..=r {
            if (a, b) == (0, 0) || gcd(a, b) != 1 {
                continue;
            }
            let mut through = Vec::new();
            for j in b.min(0)..=b.max(0) {
                for i in a.min(0)..=a.max(0) {
                    if (i, j) != (0, 0) && (i, j) != (a, b) && touches(a, b, i, j) {
                        through.push((i, j));
                    }
                }
            }
            moves.push(Move {
                dx: a,
                dy: b,
                cost: (f64::from(a).hypot(f64::from(b)) * cell) as f32,
                through,
            });
        }
    }
    moves
}

/// Geodesic distances of every grid cell centre to one goal point.
#[derive(Clone, Debug, Default)]
pub struct GeodesicField {
    goal: (f64, f64),
    width: usize,
    height: usize,
    dist: Vec<f32>,
    /// The search's bucket queue, kept between searches.
    queue: Vec<Vec<u32>>,
}

impl GeodesicField {
    /// Goal position (m).
    pub fn goal(&self) -> (f64, f64) {
        self.goal
    }

    /// Distance of a cell centre, None if not navigable or unreachable.
    pub fn cell_distance(&self, cx: usize, cy: usize) -> Option<f64> {
        if cx >= self.width || cy >= self.height {
            return None;
        }
        let d = self.dist[cy * self.width + cx];
        d.is_finite().then_some(f64::from(d))
    }

    /// Geodesic distance (m) from a point to the goal; None if the point is
    /// not navigable or cannot reach the goal. `world` must be the world
    /// the field was computed on.
    pub fn distance(&self, world: &World, x: f64, y: f64) -> Option<f64> {
        let grid = &world.grid;
        if grid.width != self.width || grid.height != self.height || !grid.is_free(x, y) {
            return None;
        }
        let (gx, gy) = self.goal;
        if grid.segment_free((x, y), (gx, gy)) {
            return Some((x - gx).hypot(y - gy));
        }
        let (cx, cy) = grid.cell_of(x, y)?;
        let mut best: Option<f64> = None;
        for qy in cy.saturating_sub(1)..=(cy + 1).min(self.height - 1) {
            for qx in cx.saturating_sub(1)..=(cx + 1).min(self.width - 1) {
                let Some(d) = self.cell_distance(qx, qy) else {
                    continue;
                };
                let (px, py) = grid.cell_center(qx, qy);
                if (qx, qy) != (cx, cy) && !grid.segment_free((x, y), (px, py)) {
                    continue;
                }
                let total = d + (x - px).hypot(y - py);
                if best.is_none_or(|b| total < b) {
                    best = Some(total);
                }
            }
        }
        best
    }
}

impl World {
    /// The geodesic distance field of a goal point.
    pub fn geodesic_field(&self, goal: (f64, f64)) -> Result<GeodesicField, SimError> {
        let mut f = GeodesicField::default();
        self.geodesic_field_into(goal, &mut f)?;
        Ok(f)
    }

    /// Compute the geodesic field of a goal point into `field`, reusing its
    /// buffer. Fails if the goal is not navigable.
    pub fn geodesic_field_into(
        &self,
        goal: (f64, f64),
        field: &mut GeodesicField,
    ) -> Result<(), SimError> {
        self.search_geodesic(goal, field, None)
    }

    /// Geodesic distances (m) from `points` to `goal`: bit for bit what
    /// [`GeodesicField::distance`] of the full field gives at each, but the
    /// search stops as soon as every cell those queries read is final (a
    /// cell's distance never changes once Dijkstra has taken it from the
    /// queue), and runs not at all when every point sees the goal. The
    /// metrics need two distances per episode (start and end), so this is
    /// what they use; `scratch` keeps the buffer between calls (it holds a
    /// partial field afterwards: use it for nothing else). Fails if the goal
    /// is not navigable.
    pub fn geodesic_distances(
        &self,
        goal: (f64, f64),
        points: &[(f64, f64)],
        scratch: &mut GeodesicField,
    ) -> Result<Vec<Option<f64>>, SimError> {
        let grid = &self.grid;
        self.goal_cell(goal)?;
        let mut out: Vec<Option<f64>> = vec![None; points.len()];
        let mut needed = Vec::new();
        let mut via_field = Vec::new();
        for (i, &(x, y)) in points.iter().enumerate() {
            if !grid.is_free(x, y) {
                continue;
            }
            if grid.segment_free((x, y), goal) {
                out[i] = Some((x - goal.0).hypot(y - goal.1));
                continue;
            }
            let Some((cx, cy)) = grid.cell_of(x, y) else {
                continue;
            };
            via_field.push(i);
            for qy in cy.saturating_sub(1)..=(cy + 1).min(grid.height - 1) {
                for qx in cx.saturating_sub(1)..=(cx + 1).min(grid.width - 1) {
                    if grid.is_free_cell(qx, qy) {
                        needed.push(qy * grid.width + qx);
                    }
                }
            }
        }
        if via_field.is_empty() {
            return Ok(out);
        }
        needed.sort_unstable();
        needed.dedup();
        self.search_geodesic(goal, scratch, Some(&needed))?;
        for i in via_field {
            let (x, y) = points[i];
            out[i] = scratch.distance(self, x, y);
        }
        Ok(out)
    }

    /// The grid cell of a search's goal; fails if the goal is not
    /// navigable.
    fn goal_cell(&self, goal: (f64, f64)) -> Result<(usize, usize), SimError> {
        let grid = &self.grid;
        grid.cell_of(goal.0, goal.1)
            .filter(|_| grid.is_free(goal.0, goal.1))
            .ok_or_else(|| SimError::GoalNotNavigable {
                x: goal.0,
                y: goal.1,
                scene: self.scene_id.clone(),
                r: self.r,
            })
    }

    /// Bit k of cell i: stencil move k from cell i ends on a navigable
    /// cell and every cell its segment touches is navigable. Made once per
    /// world (at its first geodesic search) and kept.
    fn geodesic_moves(&self, moves: &[Move]) -> &[u64] {
        assert!(
            moves.len() <= 64,
            "the stencil has more moves than a mask has bits"
        );
        self.geodesic_moves.get_or_init(|| {
            let grid = &self.grid;
            let (w, h) = (grid.width, grid.height);
            let free = |x: i64, y: i64| -> bool {
                x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && {
                    grid.is_free_cell(x as usize, y as usize)
                }
            };
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as i64, (i / w) as i64);
                    if !free(x, y) {
                        return 0;
                    }
                    let mut mask = 0u64;
                    for (k, m) in moves.iter().enumerate() {
                        let (nx, ny) = (x + i64::from(m.dx), y + i64::from(m.dy));
                        if free(nx, ny)
                            && m.through
                                .iter()
                                .all(|&(ox, oy)| free(x + i64::from(ox), y + i64::from(oy)))
                        {
                            mask |= 1 << k;
                        }
                    }
                    mask
                })
                .collect()
        })
    }

    /// Dijkstra from the goal into `field`; with `stop_after`, the sorted
    /// indices of cells whose final distances are all that is wanted, it
    /// returns once every one of them has been taken from the queue.
    ///
    /// The queue is a bucket queue: bucket k holds the cells whose
    /// tentative distance lies in [k b, (k + 1) b), b half the shortest
    /// move, and the buckets are emptied in order. A cell relaxes only
    /// cells at least one move further, so into a later bucket, and every
    /// cell of a bucket is final once the buckets before it are done: the
    /// order within a bucket does not matter, each cell's distance is the
    /// least of its final neighbours' plus the move, as with a heap (the
    /// values are bit for bit those of a binary-heap Dijkstra, tested).
    /// Entries are cell indices: a cell is queued again only when an
    /// improvement moves it to another bucket, and an entry is live when
    /// its bucket is that of the cell's distance.
    fn search_geodesic(
        &self,
        goal: (f64, f64),
        field: &mut GeodesicField,
        stop_after: Option<&[usize]>,
    ) -> Result<(), SimError> {
        let grid = &self.grid;
        let (w, h) = (grid.width, grid.height);
        field.goal = goal;
        field.width = w;
        field.height = h;
        field.dist.clear();
        field.dist.resize(w * h, f32::INFINITY);
        let (gx, gy) = self.goal_cell(goal)?;
        let moves = stencil(grid.config.cell);
        let shortest = moves
            .iter()
            .map(|m| f64::from(m.cost))
            .fold(f64::INFINITY, f64::min);
        // Bucket k = floor(d / b), by a multiplication: a move adds at
        // least 2 b, far more than the rounding of the product, so a cell
        // still relaxes only cells of later buckets.
        let per_width = 1.0 / (0.5 * shortest);
        let GeodesicField { dist, queue, .. } = field;
        queue.iter_mut().for_each(Vec::clear);
        let bucket_of = |d: f32| (f64::from(d) * per_width) as usize;
        let push = |queue: &mut Vec<Vec<u32>>, k: usize, i: usize| {
            if k >= queue.len() {
                queue.resize_with(k + 1, Vec::new);
            }
            queue[k].push(i as u32);
        };
        for qy in gy.saturating_sub(1)..=(gy + 1).min(h - 1) {
            for qx in gx.saturating_sub(1)..=(gx + 1).min(w - 1) {
                if !grid.is_free_cell(qx, qy) {
                    continue;
                }
                let (px, py) = grid.cell_center(qx, qy);
                if grid.segment_free(goal, (px, py)) {
                    let d = (px - goal.0).hypot(py - goal.1) as f32;
                    let i = qy * w + qx;
                    dist[i] = d;
                    push(queue, bucket_of(d), i);
                }
            }
        }
        // The moves open from each cell, as bits, and what a move adds to
        // a cell index and to a distance: the relaxations below are the
        // open moves in stencil order, as a check of every move would find.
        let open = self.geodesic_moves(&moves);
        let offsets: Vec<isize> = moves
            .iter()
            .map(|m| m.dy as isize * w as isize + m.dx as isize)
            .collect();
        let costs: Vec<f32> = moves.iter().map(|m| m.cost).collect();
        let mut remaining = stop_after.map_or(0, <[usize]>::len);
        let mut bucket = 0;
        'search: while bucket < queue.len() {
            while let Some(i) = queue[bucket].pop() {
                let i = i as usize;
                let d = dist[i];
                // A cell has one entry in each bucket its distance passed
                // through; only the one of its final bucket is live.
                if bucket_of(d) != bucket {
                    continue;
                }
                if let Some(wanted) = stop_after
                    && wanted.binary_search(&i).is_ok()
                {
                    remaining -= 1;
                    if remaining == 0 {
                        break 'search;
                    }
                }
                let mut rest = open[i];
                while rest != 0 {
                    let k = rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    let j = i.wrapping_add_signed(offsets[k]);
                    let nd = d + costs[k];
                    let old = dist[j];
                    if nd < old {
                        dist[j] = nd;
                        // Still in the bucket it is queued in: no new entry.
                        let k = bucket_of(nd);
                        if old == f32::INFINITY || bucket_of(old) != k {
                            push(queue, k, j);
                        }
                    }
                }
            }
            bucket += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    use super::*;
    use rpf_core::{ContentHash, Stream};
    use rpf_scenes::{NavConfig, NavGrid};

    /// The search as first written: a binary heap, every stencil move
    /// checked at every cell taken from it.
    fn plain_field(world: &World, goal: (f64, f64)) -> Vec<f32> {
        let grid = &world.grid;
        let (w, h) = (grid.width, grid.height);
        let mut dist = vec![f32::INFINITY; w * h];
        let (gx, gy) = grid.cell_of(goal.0, goal.1).unwrap();
        let mut heap = BinaryHeap::new();
        for qy in gy.saturating_sub(1)..=(gy + 1).min(h - 1) {
            for qx in gx.saturating_sub(1)..=(gx + 1).min(w - 1) {
                let (px, py) = grid.cell_center(qx, qy);
                if grid.is_free_cell(qx, qy) && grid.segment_free(goal, (px, py)) {
                    let d = (px - goal.0).hypot(py - goal.1) as f32;
                    dist[qy * w + qx] = d;
                    heap.push(Reverse((d.to_bits(), (qy * w + qx) as u32)));
                }
            }
        }
        let free = |x: i64, y: i64| {
            x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && {
                grid.is_free_cell(x as usize, y as usize)
            }
        };
        let moves = stencil(grid.config.cell);
        while let Some(Reverse((bits, i))) = heap.pop() {
            let (d, i) = (f32::from_bits(bits), i as usize);
            if d > dist[i] {
                continue;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for m in &moves {
                let (nx, ny) = (x + i64::from(m.dx), y + i64::from(m.dy));
                let through = m
                    .through
                    .iter()
                    .all(|&(ox, oy)| free(x + i64::from(ox), y + i64::from(oy)));
                if !free(nx, ny) || !through {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if d + m.cost < dist[j] {
                    dist[j] = d + m.cost;
                    heap.push(Reverse((dist[j].to_bits(), j as u32)));
                }
            }
        }
        dist
    }

    #[test]
    fn the_bucketed_search_over_open_moves_is_bit_for_bit_the_plain_one() {
        // A 6 x 5 m room cluttered with random blocks (walls, pillars,
        // gaps a robot may or may not pass).
        let mut rng = Stream::derive("test geodesic moves", &[]);
        let (nx, ny) = (120, 100);
        let mut obstacle = vec![false; nx * ny];
        for _ in 0..40 {
            let (x0, y0) = (rng.index(nx), rng.index(ny));
            let (bw, bh) = (1 + rng.index(20), 1 + rng.index(4));
            let (bw, bh) = if rng.uniform() < 0.5 {
                (bw, bh)
            } else {
                (bh, bw)
            };
            for y in y0..(y0 + bh).min(ny) {
                for x in x0..(x0 + bw).min(nx) {
                    obstacle[y * nx + x] = true;
                }
            }
        }
        let grid = NavGrid::from_occupancy(obstacle, nx, ny, [0.0, 0.0], &NavConfig::default());
        let world = World::from_grid("room", ContentHash::of_bytes(b"room"), 0.5, grid);
        let mut compared = 0;
        for _ in 0..6 {
            let goal = world.grid.sample_free(&mut rng, 0.0).unwrap();
            let field = world.geodesic_field(goal).unwrap();
            let want = plain_field(&world, goal);
            assert_eq!(field.dist.len(), want.len());
            for (a, b) in field.dist.iter().zip(&want) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
            compared += want.iter().filter(|d| d.is_finite()).count();
        }
        assert!(compared > 10_000, "{compared} reachable cells compared");
    }

    #[test]
    fn stencil_shape() {
        let s = stencil(0.05);
        assert_eq!(s.len(), 48);
        let diag = s.iter().find(|m| (m.dx, m.dy) == (1, 1)).unwrap();
        // The diagonal passes through a corner: both side cells count.
        let mut t = diag.through.clone();
        t.sort();
        assert_eq!(t, vec![(0, 1), (1, 0)]);
        let knight = s.iter().find(|m| (m.dx, m.dy) == (2, 1)).unwrap();
        let mut t = knight.through.clone();
        t.sort();
        assert_eq!(t, vec![(1, 0), (1, 1)]);
        let straight = s.iter().find(|m| (m.dx, m.dy) == (1, 0)).unwrap();
        assert!(straight.through.is_empty());
        // The stated bound matches the widest angular gap.
        let gap = (0.25f64).atan();
        assert!((1.0 / (gap / 2.0).cos() - 1.0 - MAX_RELATIVE_ERROR).abs() < 1e-4);
    }
}
