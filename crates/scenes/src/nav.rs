//! Navigation: occupancy grid, clearance map, free-space sampling and
//! segment collision queries.
//!
//! The occupancy grid marks every cell (default 5 cm) that geometry crosses
//! between just above the floor (`z_min`) and the robot's height (`z_max`).
//! A Euclidean distance transform gives each cell its clearance (distance to
//! the nearest obstacle); cells closer than the robot radius are blocked.
//! Floors decide what is walkable: where the scene has floor surfaces
//! (upward-facing faces within a step of z = 0), a cell with no floor under
//! its centre is an obstacle, after gaps narrower than
//! [`NavConfig::floor_gap`] (door thresholds between two room floors) are
//! closed; so the outside of a house, a stairwell hole or the space past an
//! open terrace edge are never navigable. Of the remaining cells, the
//! navigable space is the 4-connected component with the most cells inside
//! the scene's spawn region (the whole grid when the sidecar names none):
//! the inside of the house, not pockets inside furniture. Scenes without any
//! floor surface keep the older rule (the outside is the component that
//! touches the grid border, and is never chosen).

use rpf_core::{Pose, Stream};
use serde::{Deserialize, Serialize};

use crate::mesh::{ObjectMask, Scene};

/// Parameters of the occupancy grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavConfig {
    /// Cell size in metres.
    pub cell: f64,
    /// Geometry below this height (m) is floor, not obstacle.
    pub z_min: f64,
    /// Geometry above this height (m) is out of the robot's reach.
    pub z_max: f64,
    /// Robot radius (m): cells nearer than this to an obstacle are blocked.
    pub robot_radius: f64,
    /// Extra border around the scene bounds (m).
    pub margin: f64,
    /// Floorless gaps narrower than this (m) between floor surfaces are
    /// closed (morphological closing with a disc of half this diameter):
    /// the strip under a door opening when each room's floor ends at its
    /// walls. Holes and edges wider than this stay obstacles.
    #[serde(default = "default_floor_gap")]
    pub floor_gap: f64,
    /// Cut the grid to the scene's floor (cells without floor are
    /// obstacles). On by default; off gives the older grid, in which only
    /// geometry is an obstacle.
    #[serde(default = "default_use_floor")]
    pub use_floor: bool,
}

fn default_use_floor() -> bool {
    true
}

fn default_floor_gap() -> f64 {
    0.4
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            cell: 0.05,
            z_min: 0.05,
            z_max: 1.4,
            robot_radius: 0.15,
            margin: 0.5,
            floor_gap: default_floor_gap(),
            use_floor: true,
        }
    }
}

/// Occupancy grid with clearance and navigable space of one world variant.
#[derive(Clone, Debug)]
pub struct NavGrid {
    /// Parameters it was built with.
    pub config: NavConfig,
    /// World coordinates of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    /// Number of columns (x).
    pub width: usize,
    /// Number of rows (y).
    pub height: usize,
    /// Raw occupancy: geometry crosses the cell.
    obstacle: Vec<bool>,
    /// Distance (m) from the cell centre to the nearest obstacle cell,
    /// minus half a cell (0 on obstacles).
    clearance: Vec<f32>,
    /// Navigable: clearance >= robot radius and in the main component.
    free: Vec<bool>,
    /// Indices of navigable cells, ascending.
    free_cells: Vec<u32>,
    /// Spawn rectangle [x0, y0, x1, y1] that selects the main component.
    spawn: Option<[f64; 4]>,
    /// Cells with a walkable floor under them (after closing narrow gaps);
    /// None when the scene has no floor surface at all.
    floor: Option<Vec<bool>>,
}

/// Squared Euclidean distance transform of a 1-D sampled function
/// (Felzenszwalb and Huttenlocher 2012).
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        if f[q].is_infinite() && f[v[k]].is_infinite() {
            // Both infinite: the parabola of q never wins over v[k] unless
            // v[k] is infinite too, in which case keep the older one.
            continue;
        }
        loop {
            let p = v[k];
            let s = if f[p].is_infinite() {
                f64::NEG_INFINITY
            } else if f[q].is_infinite() {
                f64::INFINITY
            } else {
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64))
                    / (2.0 * q as f64 - 2.0 * p as f64)
            };
            if s <= z[k] {
                if k == 0 {
                    v[0] = q;
                    z[0] = f64::NEG_INFINITY;
                    z[1] = f64::INFINITY;
                    break;
                }
                k -= 1;
            } else {
                if s.is_infinite() && s > 0.0 {
                    break;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *dq = if f[p].is_infinite() {
            f64::INFINITY
        } else {
            let dx = q as f64 - p as f64;
            dx * dx + f[p]
        };
    }
}

/// Squared distance (in cells) from every cell to the nearest `true` cell.
fn distance_transform(obstacle: &[bool], w: usize, h: usize) -> Vec<f64> {
    let mut grid: Vec<f64> = obstacle
        .iter()
        .map(|&o| if o { 0.0 } else { f64::INFINITY })
        .collect();
    let n = w.max(h);
    let mut f = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    // Columns.
    for x in 0..w {
        for y in 0..h {
            f[y] = grid[y * w + x];
        }
        edt_1d(&f[..h], &mut d[..h], &mut v, &mut z);
        for y in 0..h {
            grid[y * w + x] = d[y];
        }
    }
    // Rows.
    for y in 0..h {
        f[..w].copy_from_slice(&grid[y * w..y * w + w]);
        edt_1d(&f[..w], &mut d[..w], &mut v, &mut z);
        grid[y * w..y * w + w].copy_from_slice(&d[..w]);
    }
    grid
}

/// Clip a polygon to `sign * (p[2] - z) >= 0`.
fn clip_z(poly: &[[f64; 3]], z: f64, keep_above: bool) -> Vec<[f64; 3]> {
    let inside = |p: &[f64; 3]| if keep_above { p[2] >= z } else { p[2] <= z };
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let (ia, ib) = (inside(&a), inside(&b));
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (z - a[2]) / (b[2] - a[2]);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), z]);
        }
    }
    out
}

/// The segment where a triangle crosses the plane at height z, if any, as
/// [x0, y0, x1, y1, sign]: sign +1 if the surface faces -x (a left-to-right
/// scan enters the solid behind it), -1 if it faces +x.
fn slice_triangle(t: &crate::mesh::Triangle, z: f64) -> Option<[f64; 5]> {
    let v: Vec<[f64; 3]> = t.v.iter().map(|p| p.map(f64::from)).collect();
    let mut pts = Vec::with_capacity(2);
    for k in 0..3 {
        let (a, b) = (v[k], v[(k + 1) % 3]);
        if (a[2] >= z) != (b[2] >= z) {
            let u = (z - a[2]) / (b[2] - a[2]);
            pts.push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
        }
    }
    let nx = f64::from(t.cross()[0]);
    if pts.len() == 2 && nx != 0.0 {
        let sign = if nx < 0.0 { 1.0 } else { -1.0 };
        Some([pts[0][0], pts[0][1], pts[1][0], pts[1][1], sign])
    } else {
        None
    }
}

impl NavGrid {
    /// Build the grid of a world variant.
    pub fn build(scene: &Scene, present: &ObjectMask, config: &NavConfig) -> NavGrid {
        let b = scene.bounds;
        let cell = config.cell;
        let sp = scene.spawn_region();
        let origin = [
            (f64::from(b.min[0]) - config.margin).min(sp.min[0] - config.margin),
            (f64::from(b.min[1]) - config.margin).min(sp.min[1] - config.margin),
        ];
        let maxx = (f64::from(b.max[0]) + config.margin).max(sp.max[0] + config.margin);
        let maxy = (f64::from(b.max[1]) + config.margin).max(sp.max[1] + config.margin);
        let width = (((maxx - origin[0]) / cell).ceil() as usize).max(1);
        let height = (((maxy - origin[1]) / cell).ceil() as usize).max(1);
        let mut grid = NavGrid {
            config: *config,
            origin,
            width,
            height,
            obstacle: vec![false; width * height],
            clearance: Vec::new(),
            free: Vec::new(),
            free_cells: Vec::new(),
            spawn: scene
                .meta
                .spawn
                .map(|s| [s.min[0], s.min[1], s.max[0], s.max[1]]),
            floor: None,
        };
        // Interiors of closed objects: slice each object at a few heights
        // and fill where the winding number of the outline is positive,
        // counting a crossing +1 where the surface faces the scan's start
        // (entering a solid) and -1 where it faces away (leaving it). Rows
        // whose crossings do not balance (open surfaces) are left alone, and
        // inward-facing shells such as the walls around a room are not
        // filled.
        let slices = [
            config.z_min + 0.0131,
            0.5 * (config.z_min + config.z_max) + 0.0071,
            config.z_max - 0.0173,
        ];
        for (i, o) in scene.objects.iter().enumerate() {
            if !present.present(i) {
                continue;
            }
            let tris = &scene.triangles[o.triangles.start as usize..o.triangles.end as usize];
            for &z in &slices {
                if f64::from(o.bounds.min[2]) > z || f64::from(o.bounds.max[2]) < z {
                    continue;
                }
                let segments: Vec<[f64; 5]> =
                    tris.iter().filter_map(|t| slice_triangle(t, z)).collect();
                grid.fill_winding(&segments);
            }
        }
        for (_, t) in scene.present_triangles(present) {
            let poly: Vec<[f64; 3]> = t.v.iter().map(|v| v.map(f64::from)).collect();
            let poly = clip_z(&poly, config.z_min, true);
            if poly.is_empty() {
                continue;
            }
            let poly = clip_z(&poly, config.z_max, false);
            if poly.is_empty() {
                continue;
            }
            grid.mark_polygon(&poly);
        }
        grid.mark_floorless(scene, present);
        grid.finish();
        grid
    }

    /// Rasterise the scene's walkable floor (upward-facing faces, at most
    /// 45 degrees from level, lying within `z_min` of z = 0, of the present
    /// objects the sidecar's `floor` patterns match, or of every present
    /// object when it names none), close gaps narrower than `floor_gap`,
    /// and make every cell without floor an obstacle. A scene without any
    /// floor face is left as it is.
    fn mark_floorless(&mut self, scene: &Scene, present: &ObjectMask) {
        if !self.config.use_floor {
            return;
        }
        let (w, h) = (self.width, self.height);
        let step = self.config.z_min;
        let mut floor = vec![false; w * h];
        let mut any = false;
        for (i, o) in scene.objects.iter().enumerate() {
            if !present.present(i) || !scene.meta.is_floor(&o.name) {
                continue;
            }
            if f64::from(o.bounds.min[2]) > step || f64::from(o.bounds.max[2]) < -step {
                continue;
            }
            for t in &scene.triangles[o.triangles.start as usize..o.triangles.end as usize] {
                let n = t.cross();
                let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let level = t.v.iter().all(|v| f64::from(v[2]).abs() <= step);
                if norm > 0.0 && n[2] >= std::f32::consts::FRAC_1_SQRT_2 * norm && level {
                    any |= self.fill_triangle(t, &mut floor);
                }
            }
        }
        if !any {
            return;
        }
        // Closing: dilate by r, then erode by r (distances between centres).
        let r = 0.5 * self.config.floor_gap / self.config.cell;
        let r2 = r * r;
        if r > 0.0 {
            let to_floor = distance_transform(&floor, w, h);
            let outside: Vec<bool> = to_floor.iter().map(|&d| d > r2).collect();
            let to_outside = distance_transform(&outside, w, h);
            for (f, &d) in floor.iter_mut().zip(&to_outside) {
                *f |= d > r2;
            }
        }
        for (o, &f) in self.obstacle.iter_mut().zip(&floor) {
            *o |= !f;
        }
        self.floor = Some(floor);
    }

    /// Mark the cells whose centre lies inside a triangle's top-down
    /// projection; returns whether any did.
    fn fill_triangle(&self, t: &crate::mesh::Triangle, floor: &mut [bool]) -> bool {
        let p: Vec<[f64; 2]> =
            t.v.iter()
                .map(|v| [f64::from(v[0]), f64::from(v[1])])
                .collect();
        let cell = self.config.cell;
        let lo = |k: usize| p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min);
        let hi = |k: usize| p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max);
        let range = |k: usize, n: usize| {
            let a = ((lo(k) - self.origin[k]) / cell - 0.5).ceil().max(0.0) as usize;
            let b = ((hi(k) - self.origin[k]) / cell - 0.5).floor();
            (
                a,
                if b < 0.0 {
                    None
                } else {
                    Some((b as usize).min(n - 1))
                },
            )
        };
        let edge = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
            (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        };
        let area = edge(p[0], p[1], p[2]);
        if area == 0.0 {
            return false;
        }
        let ((x0, x1), (y0, y1)) = (range(0, self.width), range(1, self.height));
        let (Some(x1), Some(y1)) = (x1, y1) else {
            return false;
        };
        let mut hit = false;
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let c = self.cell_center(cx, cy);
                let c = [c.0, c.1];
                let e = [
                    edge(p[0], p[1], c),
                    edge(p[1], p[2], c),
                    edge(p[2], p[0], c),
                ];
                let inside = if area > 0.0 {
                    e.iter().all(|&v| v >= 0.0)
                } else {
                    e.iter().all(|&v| v <= 0.0)
                };
                if inside {
                    floor[cy * self.width + cx] = true;
                    hit = true;
                }
            }
        }
        hit
    }

    /// Whether the grid was cut to the scene's floor (the scene has floor
    /// surfaces).
    pub fn has_floor(&self) -> bool {
        self.floor.is_some()
    }

    /// Area (m^2) of the cells with walkable floor under them (after gap
    /// closing); None for a scene without floor surfaces.
    pub fn floor_area(&self) -> Option<f64> {
        let a = self.config.cell * self.config.cell;
        self.floor
            .as_ref()
            .map(|f| f.iter().filter(|&&x| x).count() as f64 * a)
    }

    /// Whether a cell has walkable floor under it (every cell of a grid
    /// without floor information).
    pub fn is_floor_cell(&self, cx: usize, cy: usize) -> bool {
        self.floor.as_ref().is_none_or(|f| f[cy * self.width + cx])
    }

    /// Navigable area in m^2.
    pub fn navigable_area(&self) -> f64 {
        self.free_count() as f64 * self.config.cell * self.config.cell
    }

    /// Build a grid from a raw occupancy raster (row-major, row 0 at
    /// `origin[1]`), e.g. for hand-made test worlds. The navigable space is
    /// the largest open component that does not touch the grid border (or
    /// the largest one if all do).
    pub fn from_occupancy(
        obstacle: Vec<bool>,
        width: usize,
        height: usize,
        origin: [f64; 2],
        config: &NavConfig,
    ) -> NavGrid {
        assert_eq!(obstacle.len(), width * height, "occupancy size");
        let mut grid = NavGrid {
            config: *config,
            origin,
            width,
            height,
            obstacle,
            clearance: Vec::new(),
            free: Vec::new(),
            free_cells: Vec::new(),
            spawn: None,
            floor: None,
        };
        grid.finish();
        grid
    }

    fn finish(&mut self) {
        let (w, h) = (self.width, self.height);
        let sq = distance_transform(&self.obstacle, w, h);
        let half = 0.5 * self.config.cell;
        self.clearance = sq
            .iter()
            .map(|&d| {
                if d.is_infinite() {
                    f32::MAX
                } else {
                    (d.sqrt() * self.config.cell - half).max(0.0) as f32
                }
            })
            .collect();
        let open: Vec<bool> = self
            .clearance
            .iter()
            .map(|&c| f64::from(c) >= self.config.robot_radius)
            .collect();
        // Label 4-connected components of open cells.
        let mut label = vec![u32::MAX; w * h];
        let mut sizes: Vec<usize> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..w * h {
            if !open[start] || label[start] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            let mut size = 0usize;
            label[start] = id;
            stack.push(start);
            while let Some(c) = stack.pop() {
                size += 1;
                let (x, y) = (c % w, c / w);
                let mut visit = |n: usize| {
                    if open[n] && label[n] == u32::MAX {
                        label[n] = id;
                        stack.push(n);
                    }
                };
                if x > 0 {
                    visit(c - 1);
                }
                if x + 1 < w {
                    visit(c + 1);
                }
                if y > 0 {
                    visit(c - w);
                }
                if y + 1 < h {
                    visit(c + w);
                }
            }
            sizes.push(size);
        }
        self.free = vec![false; w * h];
        self.free_cells.clear();
        if sizes.is_empty() {
            return;
        }
        // Main component: most cells inside the spawn region; never one that
        // touches the grid border (the outside of a closed house).
        let spawn = self.spawn_cells();
        let mut inside = vec![0usize; sizes.len()];
        let mut touches_border = vec![false; sizes.len()];
        for y in 0..h {
            for x in 0..w {
                let l = label[y * w + x];
                if l == u32::MAX {
                    continue;
                }
                if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                    touches_border[l as usize] = true;
                }
                if x >= spawn.0 && x <= spawn.2 && y >= spawn.1 && y <= spawn.3 {
                    inside[l as usize] += 1;
                }
            }
        }
        // With floors the outside is an obstacle; a component at the border
        // is then floor that reaches the grid's edge, and may be the house.
        let floored = self.floor.is_some();
        let best = (0..sizes.len())
            .filter(|&i| inside[i] > 0)
            .max_by_key(|&i| {
                (
                    floored || !touches_border[i],
                    inside[i],
                    std::cmp::Reverse(i),
                )
            });
        let Some(best) = best else {
            return;
        };
        for (i, &l) in label.iter().enumerate() {
            if l == best as u32 {
                self.free[i] = true;
                self.free_cells.push(i as u32);
            }
        }
    }

    /// Inclusive cell range (x0, y0, x1, y1) of the spawn region. Set by
    /// [`NavGrid::build`]; hand-made grids use the whole grid.
    fn spawn_cells(&self) -> (usize, usize, usize, usize) {
        match self.spawn {
            Some([x0, y0, x1, y1]) => {
                let c0 = self.cell_of(x0, y0);
                let c1 = self.cell_of(x1, y1);
                match (c0, c1) {
                    (Some(a), Some(b)) => (a.0, a.1, b.0, b.1),
                    _ => (0, 0, self.width - 1, self.height - 1),
                }
            }
            None => (0, 0, self.width - 1, self.height - 1),
        }
    }

    /// Cell (column, row) containing a world point, if inside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.origin[0]) / self.config.cell).floor();
        let cy = ((y - self.origin[1]) / self.config.cell).floor();
        if cx >= 0.0 && cy >= 0.0 && (cx as usize) < self.width && (cy as usize) < self.height {
            Some((cx as usize, cy as usize))
        } else {
            None
        }
    }

    /// World coordinates of a cell centre.
    pub fn cell_center(&self, cx: usize, cy: usize) -> (f64, f64) {
        (
            self.origin[0] + (cx as f64 + 0.5) * self.config.cell,
            self.origin[1] + (cy as f64 + 0.5) * self.config.cell,
        )
    }

    /// Raw occupancy of a cell.
    pub fn is_obstacle_cell(&self, cx: usize, cy: usize) -> bool {
        self.obstacle[cy * self.width + cx]
    }

    /// Navigability of a cell.
    pub fn is_free_cell(&self, cx: usize, cy: usize) -> bool {
        self.free[cy * self.width + cx]
    }

    /// Clearance of a cell in metres (capped at `f32::MAX` if the grid has
    /// no obstacle at all).
    pub fn clearance_cell(&self, cx: usize, cy: usize) -> f32 {
        self.clearance[cy * self.width + cx]
    }

    /// Can the robot's centre be at this point?
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        self.cell_of(x, y)
            .is_some_and(|(cx, cy)| self.is_free_cell(cx, cy))
    }

    /// Clearance (m) at a point; 0 outside the grid.
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        self.cell_of(x, y)
            .map(|(cx, cy)| f64::from(self.clearance_cell(cx, cy)))
            .unwrap_or(0.0)
    }

    /// Number of navigable cells.
    pub fn free_count(&self) -> usize {
        self.free_cells.len()
    }

    /// Navigable cell indices (row-major `cy * width + cx`), ascending.
    pub fn free_cells(&self) -> &[u32] {
        &self.free_cells
    }

    /// Does the straight segment from `a` to `b` stay in navigable space?
    /// Every cell the segment touches (exact grid traversal) must be free.
    pub fn segment_free(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let mut ok = true;
        self.traverse(a, b, |cx, cy| {
            if !self.is_free_cell(cx, cy) {
                ok = false;
            }
            ok
        }) && ok
    }

    /// Visit the cells a segment passes through, in order (Amanatides and
    /// Woo). Returns false if the segment leaves the grid or `visit`
    /// returned false.
    fn traverse(
        &self,
        a: (f64, f64),
        b: (f64, f64),
        mut visit: impl FnMut(usize, usize) -> bool,
    ) -> bool {
        let Some((mut cx, mut cy)) = self.cell_of(a.0, a.1) else {
            return false;
        };
        let Some((ex, ey)) = self.cell_of(b.0, b.1) else {
            return false;
        };
        if !visit(cx, cy) {
            return false;
        }
        let s = self.config.cell;
        let dx = b.0 - a.0;
        let dy = b.1 - a.1;
        let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
        let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
        let next_boundary = |c: usize, step: i64, o: f64| -> f64 {
            let k = if step > 0 { c as f64 + 1.0 } else { c as f64 };
            o + k * s
        };
        let mut t_max_x = if dx != 0.0 {
            (next_boundary(cx, step_x, self.origin[0]) - a.0) / dx
        } else {
            f64::INFINITY
        };
        let mut t_max_y = if dy != 0.0 {
            (next_boundary(cy, step_y, self.origin[1]) - a.1) / dy
        } else {
            f64::INFINITY
        };
        let t_dx = if dx != 0.0 {
            s / dx.abs()
        } else {
            f64::INFINITY
        };
        let t_dy = if dy != 0.0 {
            s / dy.abs()
        } else {
            f64::INFINITY
        };
        let max_steps = self.width + self.height + 4;
        for _ in 0..max_steps {
            if cx == ex && cy == ey {
                return true;
            }
            // When the segment passes exactly through a corner, visit both
            // neighbours so that no diagonal gap is jumped.
            if (t_max_x - t_max_y).abs() < 1e-12 {
                let nx = cx as i64 + step_x;
                let ny = cy as i64 + step_y;
                if nx < 0 || ny < 0 || nx as usize >= self.width || ny as usize >= self.height {
                    return false;
                }
                if !visit(nx as usize, cy) || !visit(cx, ny as usize) {
                    return false;
                }
                cx = nx as usize;
                cy = ny as usize;
                t_max_x += t_dx;
                t_max_y += t_dy;
            } else if t_max_x < t_max_y {
                let nx = cx as i64 + step_x;
                if nx < 0 || nx as usize >= self.width {
                    return false;
                }
                cx = nx as usize;
                t_max_x += t_dx;
            } else {
                let ny = cy as i64 + step_y;
                if ny < 0 || ny as usize >= self.height {
                    return false;
                }
                cy = ny as usize;
                t_max_y += t_dy;
            }
            if t_max_x.min(t_max_y) > 1.0 + 1e-9 && (cx != ex || cy != ey) {
                // Floating-point drift: finish at the end cell.
                if !visit(cx, cy) {
                    return false;
                }
                cx = ex;
                cy = ey;
            }
            if !visit(cx, cy) {
                return false;
            }
        }
        true
    }

    /// Mark cells whose centres have a positive winding number with
    /// respect to `segments` ([x0, y0, x1, y1, sign] each).
    fn fill_winding(&mut self, segments: &[[f64; 5]]) {
        if segments.is_empty() {
            return;
        }
        let s = self.config.cell;
        let (ymin, ymax) = segments
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), g| {
                (lo.min(g[1]).min(g[3]), hi.max(g[1]).max(g[3]))
            });
        let r0 = (((ymin - self.origin[1]) / s - 0.5).ceil().max(0.0)) as usize;
        let r1 = ((ymax - self.origin[1]) / s - 0.5).floor();
        if r1 < 0.0 {
            return;
        }
        let r1 = (r1 as usize).min(self.height.saturating_sub(1));
        let mut xs: Vec<(f64, i32)> = Vec::new();
        for row in r0..=r1 {
            let yc = self.origin[1] + (row as f64 + 0.5) * s;
            xs.clear();
            for g in segments {
                let (ya, yb) = (g[1], g[3]);
                // Half-open rule so a shared endpoint counts once.
                if (ya <= yc) != (yb <= yc) {
                    xs.push((g[0] + (yc - ya) / (yb - ya) * (g[2] - g[0]), g[4] as i32));
                }
            }
            if xs.len() < 2 || xs.iter().map(|x| x.1).sum::<i32>() != 0 {
                continue;
            }
            xs.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
            let mut winding = 0;
            for k in 0..xs.len() - 1 {
                winding += xs[k].1;
                if winding <= 0 {
                    continue;
                }
                let (x0, x1) = (xs[k].0, xs[k + 1].0);
                let c0 = (((x0 - self.origin[0]) / s - 0.5).ceil().max(0.0)) as usize;
                let c1 = ((x1 - self.origin[0]) / s - 0.5).floor();
                if c1 < 0.0 {
                    continue;
                }
                let c1 = (c1 as usize).min(self.width.saturating_sub(1));
                for c in c0..=c1 {
                    self.obstacle[row * self.width + c] = true;
                }
            }
        }
    }

    /// Mark the cells covered by a (convex) polygon projected on the floor:
    /// its edges by exact traversal and its interior by cell centres.
    fn mark_polygon(&mut self, poly: &[[f64; 3]]) {
        let n = poly.len();
        let mut cells = Vec::new();
        for i in 0..n {
            let a = (poly[i][0], poly[i][1]);
            let b = (poly[(i + 1) % n][0], poly[(i + 1) % n][1]);
            self.traverse(a, b, |cx, cy| {
                cells.push((cx, cy));
                true
            });
            if let Some(c) = self.cell_of(a.0, a.1) {
                cells.push(c);
            }
        }
        for (cx, cy) in cells {
            self.obstacle[cy * self.width + cx] = true;
        }
        // Interior: rows whose centre lies within the polygon's y range.
        let (ymin, ymax) = poly
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[1]), hi.max(p[1]))
            });
        let s = self.config.cell;
        let r0 = (((ymin - self.origin[1]) / s - 0.5).ceil().max(0.0)) as usize;
        let r1 = ((ymax - self.origin[1]) / s - 0.5).floor();
        if r1 < 0.0 {
            return;
        }
        let r1 = (r1 as usize).min(self.height.saturating_sub(1));
        for row in r0..=r1 {
            let yc = self.origin[1] + (row as f64 + 0.5) * s;
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for i in 0..n {
                let a = poly[i];
                let b = poly[(i + 1) % n];
                if (a[1] <= yc && b[1] >= yc) || (b[1] <= yc && a[1] >= yc) {
                    let x = if (b[1] - a[1]).abs() < 1e-15 {
                        lo = lo.min(a[0].min(b[0]));
                        hi = hi.max(a[0].max(b[0]));
                        continue;
                    } else {
                        a[0] + (yc - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
                    };
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            if lo > hi {
                continue;
            }
            let c0 = (((lo - self.origin[0]) / s - 0.5).ceil().max(0.0)) as usize;
            let c1 = ((hi - self.origin[0]) / s - 0.5).floor();
            if c1 < 0.0 {
                continue;
            }
            let c1 = (c1 as usize).min(self.width.saturating_sub(1));
            for c in c0..=c1 {
                self.obstacle[row * self.width + c] = true;
            }
        }
    }

    /// A uniformly random navigable position with at least `min_clearance`
    /// metres of clearance, or None if there is none. Deterministic for a
    /// given stream state.
    pub fn sample_free(&self, rng: &mut Stream, min_clearance: f64) -> Option<(f64, f64)> {
        let candidates: Vec<u32> = self
            .free_cells
            .iter()
            .copied()
            .filter(|&i| f64::from(self.clearance[i as usize]) >= min_clearance)
            .collect();
        if candidates.is_empty() {
            return None;
        }
        for _ in 0..64 {
            let i = *rng.choose(&candidates)? as usize;
            let (cx, cy) = (i % self.width, i / self.width);
            let x = self.origin[0] + (cx as f64 + rng.uniform()) * self.config.cell;
            let y = self.origin[1] + (cy as f64 + rng.uniform()) * self.config.cell;
            if self.is_free(x, y) {
                return Some((x, y));
            }
        }
        None
    }

    /// A random navigable pose (position as [`NavGrid::sample_free`], heading
    /// uniform in [-pi, pi)).
    pub fn sample_pose(&self, rng: &mut Stream, min_clearance: f64) -> Option<Pose> {
        let (x, y) = self.sample_free(rng, min_clearance)?;
        let theta = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        Some(Pose::new(x, y, theta))
    }

    /// 4-connected components of navigable-or-not open space (clearance >=
    /// robot radius) whose area is at least `min_area` square metres, as
    /// their cell counts, largest first. A well-formed house has exactly one.
    pub fn open_components(&self, min_area: f64) -> Vec<usize> {
        let (w, h) = (self.width, self.height);
        let open: Vec<bool> = self
            .clearance
            .iter()
            .map(|&c| f64::from(c) >= self.config.robot_radius)
            .collect();
        let spawn = self.spawn_cells();
        let mut seen = vec![false; w * h];
        let mut out = Vec::new();
        let mut stack = Vec::new();
        let min_cells = (min_area / (self.config.cell * self.config.cell)).ceil() as usize;
        for start in 0..w * h {
            if !open[start] || seen[start] {
                continue;
            }
            let (sx, sy) = (start % w, start / w);
            let mut size = 0;
            let mut border = false;
            let mut in_spawn = false;
            seen[start] = true;
            stack.push(start);
            while let Some(c) = stack.pop() {
                size += 1;
                let (x, y) = (c % w, c / w);
                border |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                in_spawn |= x >= spawn.0 && x <= spawn.2 && y >= spawn.1 && y <= spawn.3;
                for (nx, ny, ok) in [
                    (x.wrapping_sub(1), y, x > 0),
                    (x + 1, y, x + 1 < w),
                    (x, y.wrapping_sub(1), y > 0),
                    (x, y + 1, y + 1 < h),
                ] {
                    if ok {
                        let n = ny * w + nx;
                        if open[n] && !seen[n] {
                            seen[n] = true;
                            stack.push(n);
                        }
                    }
                }
            }
            let _ = (sx, sy);
            if (!border || self.floor.is_some()) && in_spawn && size >= min_cells {
                out.push(size);
            }
        }
        out.sort_unstable_by(|a, b| b.cmp(a));
        out
    }

    /// A top-down picture of the grid, `px` image pixels per cell, north
    /// (+y) up: obstacles black, cells too close to obstacles grey,
    /// navigable space white shaded by clearance (darker near obstacles),
    /// open space outside the navigable area pale red, cells without floor
    /// (obstacles too) dark blue.
    pub fn map_image(&self, px: u32) -> image::RgbImage {
        let px = px.max(1);
        let (w, h) = (self.width as u32, self.height as u32);
        let mut img = image::RgbImage::new(w * px, h * px);
        for cy in 0..self.height {
            for cx in 0..self.width {
                let i = cy * self.width + cx;
                let floorless = self.floor.as_ref().is_some_and(|f| !f[i]);
                let c = if floorless {
                    [40, 48, 90]
                } else if self.obstacle[i] {
                    [20, 20, 20]
                } else if self.free[i] {
                    let k = (f64::from(self.clearance[i]) / 1.0).min(1.0);
                    let v = (200.0 + 55.0 * k) as u8;
                    [v, v, v]
                } else if f64::from(self.clearance[i]) >= self.config.robot_radius {
                    [235, 190, 190]
                } else {
                    [150, 150, 150]
                };
                let row = (self.height - 1 - cy) as u32;
                for dy in 0..px {
                    for dx in 0..px {
                        img.put_pixel(cx as u32 * px + dx, row * px + dy, image::Rgb(c));
                    }
                }
            }
        }
        img
    }

    /// Image pixel (column, row) of a world point in [`NavGrid::map_image`]
    /// at `px` pixels per cell.
    pub fn map_pixel(&self, x: f64, y: f64, px: u32) -> (f64, f64) {
        let fx = (x - self.origin[0]) / self.config.cell * f64::from(px);
        let fy = (self.height as f64 - (y - self.origin[1]) / self.config.cell) * f64::from(px);
        (fx, fy)
    }
}
