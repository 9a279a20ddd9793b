//! A coarse free-space raster for placing furniture.

use super::Footprint;
use crate::house::layout::{Layout, WALL_T};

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
