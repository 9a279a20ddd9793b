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

use std::cmp::Reverse;
use std::collections::BinaryHeap;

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
        let grid = &self.grid;
        let (w, h) = (grid.width, grid.height);
        field.goal = goal;
        field.width = w;
        field.height = h;
        field.dist.clear();
        field.dist.resize(w * h, f32::INFINITY);
        let not_navigable = || SimError::GoalNotNavigable {
            x: goal.0,
            y: goal.1,
            scene: self.scene_id.clone(),
            r: self.r,
        };
        if !grid.is_free(goal.0, goal.1) {
            return Err(not_navigable());
        }
        let (gx, gy) = grid.cell_of(goal.0, goal.1).ok_or_else(not_navigable)?;
        let moves = stencil(grid.config.cell);
        let mut heap: BinaryHeap<Reverse<(u32, u32)>> = BinaryHeap::new();
        for qy in gy.saturating_sub(1)..=(gy + 1).min(h - 1) {
            for qx in gx.saturating_sub(1)..=(gx + 1).min(w - 1) {
                if !grid.is_free_cell(qx, qy) {
                    continue;
                }
                let (px, py) = grid.cell_center(qx, qy);
                if grid.segment_free(goal, (px, py)) {
                    let d = (px - goal.0).hypot(py - goal.1) as f32;
                    let i = qy * w + qx;
                    field.dist[i] = d;
                    heap.push(Reverse((d.to_bits(), i as u32)));
                }
            }
        }
        let free = |x: i64, y: i64| -> bool {
            x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && {
                grid.is_free_cell(x as usize, y as usize)
            }
        };
        while let Some(Reverse((bits, i))) = heap.pop() {
            let d = f32::from_bits(bits);
            let i = i as usize;
            if d > field.dist[i] {
                continue;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for m in &moves {
                let (nx, ny) = (x + i64::from(m.dx), y + i64::from(m.dy));
                if !free(nx, ny) {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                let nd = d + m.cost;
                if nd >= field.dist[j] {
                    continue;
                }
                if !m
                    .through
                    .iter()
                    .all(|&(ox, oy)| free(x + i64::from(ox), y + i64::from(oy)))
                {
                    continue;
                }
                field.dist[j] = nd;
                heap.push(Reverse((nd.to_bits(), j as u32)));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
