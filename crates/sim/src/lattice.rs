//! The (x, y, heading) lattice of the expert.
//!
//! A lattice state is a navigable grid cell and one of 12 headings
//! (k * 30 deg, k = 0..12). A continuous pose maps to the state of the cell
//! containing its position and the heading nearest to its own
//! ([`heading_index`]).
//!
//! Rotations move between headings of the same cell. A forward move is
//! modelled *robustly*: from heading k, the 0.40 m translation of the whole
//! cell square lands in a fixed set of destination cells `D_k` (one cell
//! when the displacement is a whole number of cells on both axes, else two
//! or four), and the move exists only if every cell whose interior meets
//! the region swept by the square (`O_k`, the hexagon between the square
//! and its translate) is navigable. Both sets are the same relative offsets
//! for every cell, so they are computed once per heading. The cost of a
//! forward edge is 1 plus the *largest* cost among its destinations, so a
//! lattice cost is an upper bound, valid from every point of the cell: a
//! noise-free forward from any position in the cell with heading exactly
//! k * 30 deg lands in `D_k` without collision. The noise-free replay of
//! good actions from a pose with a lattice heading therefore never
//! collides and reaches the goal region in at most the cost-to-go of the
//! start (up to floating-point rounding of positions lying exactly on a
//! cell edge).
//!
//! The lattice is built once per (scene, world variant), holds no goal, and
//! is shared read-only (`Send + Sync`) by every cost field computed on it.

use rpf_core::wrap_angle;
use rpf_scenes::NavGrid;

use crate::action::{STEP, TURN};

/// Number of lattice headings.
pub const HEADINGS: usize = 12;

/// Marker of "no compact cell".
pub(crate) const NO_CELL: u32 = u32::MAX;

/// Heading of lattice index `k`, wrapped to (-pi, pi].
pub fn heading_angle(k: usize) -> f64 {
    wrap_angle(k as f64 * TURN)
}

/// Nearest lattice heading index (0..12) of an angle.
pub fn heading_index(theta: f64) -> usize {
    (libm::round(theta / TURN) as i64).rem_euclid(HEADINGS as i64) as usize
}

/// Per-heading geometry of a forward move, in cell units.
#[derive(Clone, Debug)]
struct ForwardShape {
    /// Destination cells relative to the start cell.
    dest: Vec<(i32, i32)>,
    /// Cells met by the swept square, relative to the start cell.
    swept: Vec<(i32, i32)>,
}

/// Snap values within 1e-9 of an integer to it.
fn snap(v: f64) -> f64 {
    let r = v.round();
    if (v - r).abs() < 1e-9 { r } else { v }
}

impl ForwardShape {
    fn new(k: usize, cell: f64) -> ForwardShape {
        let a = k as f64 * TURN;
        let dx = snap(STEP / cell * libm::cos(a));
        let dy = snap(STEP / cell * libm::sin(a));
        let span = |v: f64| -> Vec<i32> {
            let f = v.floor() as i32;
            if v == v.floor() {
                vec![f]
            } else {
                vec![f, f + 1]
            }
        };
        let mut dest = Vec::new();
        for &oy in &span(dy) {
            for &ox in &span(dx) {
                dest.push((ox, oy));
            }
        }
        // Swept hexagon: the unit square and its translate by (dx, dy).
        let mut hull = Vec::with_capacity(8);
        for (cx, cy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            hull.push((cx, cy));
            hull.push((cx + dx, cy + dy));
        }
        // Separating axes: x, y and the normal of the sweep direction.
        let axes = [(1.0, 0.0), (0.0, 1.0), (-dy, dx)];
        let proj = |pts: &[(f64, f64)], ax: (f64, f64)| {
            pts.iter()
                .map(|p| p.0 * ax.0 + p.1 * ax.1)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                })
        };
        let x0 = dx.min(0.0).floor() as i32 - 1;
        let x1 = (dx.max(0.0) + 1.0).ceil() as i32 + 1;
        let y0 = dy.min(0.0).floor() as i32 - 1;
        let y1 = (dy.max(0.0) + 1.0).ceil() as i32 + 1;
        let mut swept = Vec::new();
        for j in y0..=y1 {
            for i in x0..=x1 {
                let (fi, fj) = (f64::from(i), f64::from(j));
                let sq = [
                    (fi, fj),
                    (fi + 1.0, fj),
                    (fi, fj + 1.0),
                    (fi + 1.0, fj + 1.0),
                ];
                let overlaps = axes.iter().all(|&ax| {
                    let (hl, hh) = proj(&hull, ax);
                    let (sl, sh) = proj(&sq, ax);
                    // Interiors meet: positive-length overlap on every axis.
                    let scale = (ax.0 * ax.0 + ax.1 * ax.1).sqrt();
                    hh > sl + 1e-9 * scale && sh > hl + 1e-9 * scale
                });
                if overlaps {
                    swept.push((i, j));
                }
            }
        }
        ForwardShape { dest, swept }
    }
}

/// The expert's lattice over one world variant's navigable cells.
///
/// Cells are addressed in a copy of the grid padded by a border wider than
/// any forward move, so that neighbour look-ups need no bounds checks.
#[derive(Clone, Debug)]
pub struct Lattice {
    width: usize,
    height: usize,
    /// Border (cells) added on every side of the grid.
    pad: usize,
    /// Padded row length.
    stride: usize,
    /// Least clearance (m) of a lattice cell.
    min_clearance: f64,
    /// Padded grid cell -> compact cell id, or [`NO_CELL`].
    index: Vec<u32>,
    /// Compact cell id -> padded grid cell.
    cells: Vec<u32>,
    /// Compact cell id -> bit k set if the forward move from heading k
    /// exists.
    forward: Vec<u16>,
    shapes: Vec<ForwardShape>,
    /// Words per bitmap row: the padded row's bits plus one zero guard
    /// word on each side.
    row_words: usize,
    /// Per heading: bitmap of the cells whose forward move exists (row r,
    /// column c at word `r * row_words + 1 + c / 64`, bit `c % 64`).
    forward_bits: Vec<Vec<u64>>,
}

impl Lattice {
    /// Build the lattice of a navigation grid: every navigable cell, 12
    /// headings, rotations and robust forward moves.
    pub fn build(grid: &NavGrid) -> Lattice {
        Lattice::build_with_clearance(grid, 0.0)
    }

    /// Build the lattice of the navigable cells whose clearance is at least
    /// `min_clearance` metres (a planning restriction: reference paths of a
    /// clearance bucket are planned on such a lattice). Forward moves must
    /// sweep only such cells.
    pub fn build_with_clearance(grid: &NavGrid, min_clearance: f64) -> Lattice {
        let (w, h) = (grid.width, grid.height);
        let shapes: Vec<ForwardShape> = (0..HEADINGS)
            .map(|k| ForwardShape::new(k, grid.config.cell))
            .collect();
        let reach = shapes
            .iter()
            .flat_map(|s| s.swept.iter())
            .map(|&(x, y)| x.unsigned_abs().max(y.unsigned_abs()) as usize)
            .max()
            .unwrap_or(0);
        let pad = reach + 1;
        let stride = w + 2 * pad;
        let padded = |cx: usize, cy: usize| (cy + pad) * stride + cx + pad;
        let mut cells = Vec::with_capacity(grid.free_count());
        let mut index = vec![NO_CELL; stride * (h + 2 * pad)];
        for &c in grid.free_cells() {
            let (cx, cy) = (c as usize % w, c as usize / w);
            if f64::from(grid.clearance_cell(cx, cy)) < min_clearance {
                continue;
            }
            let p = padded(cx, cy);
            index[p] = cells.len() as u32;
            cells.push(p as u32);
        }
        let delta = |(ox, oy): (i32, i32)| oy as isize * stride as isize + ox as isize;
        let swept: Vec<Vec<isize>> = shapes
            .iter()
            .map(|s| s.swept.iter().map(|&o| delta(o)).collect())
            .collect();
        let rows = h + 2 * pad;
        let row_words = stride.div_ceil(64) + 2;
        let mut forward = vec![0u16; cells.len()];
        let mut forward_bits = vec![vec![0u64; rows * row_words]; HEADINGS];
        for (id, &p) in cells.iter().enumerate() {
            let (row, col) = (p as usize / stride, p as usize % stride);
            for k in 0..HEADINGS {
                let ok = swept[k]
                    .iter()
                    .all(|&d| index[(p as isize + d) as usize] != NO_CELL);
                if ok {
                    forward[id] |= 1 << k;
                    forward_bits[k][row * row_words + 1 + col / 64] |= 1 << (col % 64);
                }
            }
        }
        Lattice {
            width: w,
            height: h,
            pad,
            stride,
            min_clearance,
            index,
            cells,
            forward,
            shapes,
            row_words,
            forward_bits,
        }
    }

    /// Least clearance (m) of the cells of this lattice (0 = every
    /// navigable cell).
    pub fn min_clearance(&self) -> f64 {
        self.min_clearance
    }

    /// Number of lattice cells.
    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// Number of states (cells x 12 headings).
    pub fn state_count(&self) -> usize {
        self.cells.len() * HEADINGS
    }

    /// Number of states with a forward move.
    pub fn forward_count(&self) -> usize {
        self.forward.iter().map(|m| m.count_ones() as usize).sum()
    }

    /// Compact id of grid cell (cx, cy), if it is a lattice cell.
    pub fn cell_id(&self, cx: usize, cy: usize) -> Option<u32> {
        if cx >= self.width || cy >= self.height {
            return None;
        }
        let id = self.index[(cy + self.pad) * self.stride + cx + self.pad];
        (id != NO_CELL).then_some(id)
    }

    /// Grid cell (cx, cy) of a compact id.
    pub fn cell_xy(&self, id: u32) -> (usize, usize) {
        let p = self.cells[id as usize] as usize;
        (p % self.stride - self.pad, p / self.stride - self.pad)
    }

    /// Does the forward move from heading `k` of compact cell `id` exist?
    pub fn has_forward(&self, id: u32, k: usize) -> bool {
        self.forward[id as usize] & (1 << k) != 0
    }

    /// Destination offsets (cells) of a forward move with heading `k`.
    pub fn forward_destinations(&self, k: usize) -> &[(i32, i32)] {
        &self.shapes[k].dest
    }

    /// Offsets of the cells that must be lattice cells for a forward move
    /// with heading `k`.
    pub fn forward_swept(&self, k: usize) -> &[(i32, i32)] {
        &self.shapes[k].swept
    }

    /// Padded index of grid cell (cx, cy) (inside the grid).
    #[inline]
    pub(crate) fn padded_cell(&self, cx: usize, cy: usize) -> usize {
        (cy + self.pad) * self.stride + cx + self.pad
    }

    /// Is this padded cell a lattice cell?
    #[inline]
    pub(crate) fn is_padded_cell(&self, p: usize) -> bool {
        self.index[p] != NO_CELL
    }

    /// Bitmap geometry: (padded rows, words per row, border width).
    pub(crate) fn bitmap_shape(&self) -> (usize, usize, usize) {
        (self.height + 2 * self.pad, self.row_words, self.pad)
    }

    /// Padded row length in cells.
    pub(crate) fn stride(&self) -> usize {
        self.stride
    }

    /// Bitmap of the cells whose heading-`k` forward move exists.
    pub(crate) fn forward_bits(&self, k: usize) -> &[u64] {
        &self.forward_bits[k]
    }

    /// Grid dimensions (columns, rows).
    pub fn grid_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_index_rounds_and_wraps() {
        assert_eq!(heading_index(0.0), 0);
        assert_eq!(heading_index(TURN), 1);
        assert_eq!(heading_index(-TURN), 11);
        assert_eq!(heading_index(std::f64::consts::PI), 6);
        assert_eq!(heading_index(-std::f64::consts::PI), 6);
        assert_eq!(heading_index(0.2 * TURN), 0);
        assert_eq!(heading_index(0.8 * TURN), 1);
        for k in 0..HEADINGS {
            assert_eq!(heading_index(heading_angle(k)), k);
        }
    }

    #[test]
    fn forward_shapes() {
        // 0.40 m at 5 cm cells: 8 cells east, exactly.
        let east = ForwardShape::new(0, 0.05);
        assert_eq!(east.dest, vec![(8, 0)]);
        // Cardinal sweep: the row of cells 0..=8, nothing beside it.
        let mut s = east.swept.clone();
        s.sort();
        assert_eq!(s, (0..=8).map(|i| (i, 0)).collect::<Vec<_>>());
        // 90 degrees: 8 cells north.
        assert_eq!(ForwardShape::new(3, 0.05).dest, vec![(0, 8)]);
        // 30 degrees: (6.93, 4) cells -> two destination cells.
        let d30 = ForwardShape::new(1, 0.05);
        assert_eq!(d30.dest, vec![(6, 4), (7, 4)]);
        assert!(d30.swept.contains(&(0, 0)) && d30.swept.contains(&(7, 4)));
        // 45-ish headings do not exist; 60 degrees: (4, 6.93).
        assert_eq!(ForwardShape::new(2, 0.05).dest, vec![(4, 6), (4, 7)]);
        // 210 degrees: (-6.93, -4).
        assert_eq!(ForwardShape::new(7, 0.05).dest, vec![(-7, -4), (-6, -4)]);
        for k in 0..HEADINGS {
            let s = ForwardShape::new(k, 0.05);
            for d in &s.dest {
                assert!(
                    s.swept.contains(d),
                    "heading {k}: destination {d:?} not swept"
                );
            }
        }
    }
}
