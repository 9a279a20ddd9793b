//! The expert: cost-to-go to a goal region and good actions at any pose.
//!
//! **Goal region.** The navigable cells whose centres lie within
//! [`GOAL_RADIUS`] = 0.20 m (half a forward step) of the goal position, with
//! any heading. A pose is inside it when the cell containing its position is
//! one of them. Half a step is small enough that the expert stops well
//! inside the 0.8 m success radius, and large enough that a run of 0.40 m
//! steps aimed at the goal passes through the region.
//!
//! **Cost-to-go.** A reverse breadth-first search from the goal states over
//! the [`Lattice`](crate::Lattice) gives every lattice state the least
//! number of noise-free actions that reach the goal region ([`CostField`],
//! `u16` per state, [`UNREACHABLE`] where there is none). Forward edges are robust (see
//! [`crate::lattice`]): their cost is 1 + the largest cost among the cells the
//! move can land in from anywhere in the start cell.
//!
//! **At a continuous pose** ([`Expert`]), each action's noise-free outcome
//! is simulated from the actual pose; a forward move that collides is never
//! good; each outcome is mapped to its lattice state. The value of the pose
//! is 0 inside the goal region and otherwise 1 + the least cost among the
//! outcomes; the good actions are the actions that attain it. Stay is good
//! only inside the goal region, where it is the only good action: staying
//! costs nothing there (the goal is absorbing), so every other action costs
//! more. All look-ups are O(1) apart from the forward collision check, which
//! walks the 8-9 cells of the move's segment.
//!
//! **Search.** The layers are computed on per-heading bitmaps, 64 cells a
//! word, in the band of rows next to the last layer (see
//! [`World::cost_field_into`]). The search is resumable: a bounded or lazy
//! field ([`World::cost_field_lazy_into`]) grows layer by layer on demand
//! ([`World::ensure_expert_at`], [`World::extend_field`]) and holds the
//! complete field's costs wherever it has reached, so an environment that
//! labels one pose at a time searches only as far as the robot goes.

use rpf_core::Pose;

use crate::action::{Action, ActionMask};
use crate::error::SimError;
use crate::lattice::HEADINGS;
use crate::world::World;

/// Radius (m) of the goal region around the goal position.
pub const GOAL_RADIUS: f64 = 0.20;

/// Cost of a state from which the goal region cannot be reached.
pub const UNREACHABLE: u16 = u16::MAX;

/// A lattice state: grid cell (column, row) and heading index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LatticeState {
    /// Grid column.
    pub cx: usize,
    /// Grid row.
    pub cy: usize,
    /// Heading index (0..12, k * 30 deg).
    pub k: usize,
}

/// Cost-to-go of every lattice state of one world to one goal region,
/// stored per heading over the lattice's padded grid (`u16`, O(1) look-up).
/// Reusable: [`World::cost_field_into`] overwrites it in place without
/// allocating.
#[derive(Clone, Debug, Default)]
pub struct CostField {
    goal: (f64, f64),
    /// Cost of heading k, padded cell p at `k * plane + p`.
    cost: Vec<u16>,
    plane: usize,
    stride: usize,
    pad: usize,
    /// Search scratch: per-heading bitmaps of visited states, of the
    /// current layer and of the next layer. After a search, `frontier`
    /// holds the last layer.
    visited: Vec<u64>,
    frontier: Vec<u64>,
    next: Vec<u64>,
    row_words: usize,
    words: usize,
    last_layer: u16,
    reached: usize,
    goal_states: usize,
    bound: u16,
    /// Rows of the last layer (padded), where the next one is looked for.
    lo_row: usize,
    hi_row: usize,
    /// The search found no further layer: every reachable state has its cost.
    complete: bool,
    /// Padded rows [start, end) outside which `cost` holds only
    /// `UNREACHABLE` and the bitmaps only zeros: what the next search on
    /// buffers of the same shape resets.
    dirty: (usize, usize),
}

impl CostField {
    /// An empty field, to be filled by [`World::cost_field_into`].
    pub fn new() -> CostField {
        CostField::default()
    }

    /// Goal position (m).
    pub fn goal(&self) -> (f64, f64) {
        self.goal
    }

    /// Cost of a lattice state ([`UNREACHABLE`] if it cannot reach the goal
    /// region or is not a lattice state).
    pub fn cost(&self, s: LatticeState) -> u16 {
        if self.cost.is_empty() || s.k >= HEADINGS {
            return UNREACHABLE;
        }
        let width = self.stride - 2 * self.pad;
        let height = self.plane / self.stride - 2 * self.pad;
        if s.cx >= width || s.cy >= height {
            return UNREACHABLE;
        }
        self.cost[s.k * self.plane + (s.cy + self.pad) * self.stride + s.cx + self.pad]
    }

    /// Number of states from which the goal region is reachable (goal
    /// states included).
    pub fn reached_states(&self) -> usize {
        self.reached
    }

    /// Number of goal states (goal cells x 12 headings).
    pub fn goal_states(&self) -> usize {
        self.goal_states
    }

    /// Largest cost the search went to: [`UNREACHABLE`] - 1 for a complete
    /// field; states beyond the bound of a bounded field read as
    /// unreachable.
    pub fn bound(&self) -> u16 {
        self.bound
    }

    /// Has the search run out of states: every state that can reach the
    /// goal region holds its cost, and the rest read [`UNREACHABLE`]
    /// because they are. False for a bounded or lazy field that stopped
    /// at its bound with states left beyond it.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// Largest cost of any reached state.
    pub fn max_cost(&self) -> u16 {
        self.last_layer
    }

    /// The states of the largest cost ([`CostField::max_cost`]), by
    /// heading, then row, then column: for a search bounded at J that
    /// reached J, every state J actions from the goal region.
    pub fn last_layer_states(&self) -> Vec<LatticeState> {
        let mut out = Vec::new();
        let rw = self.row_words;
        for k in 0..HEADINGS {
            let layer = &self.frontier[k * self.words..(k + 1) * self.words];
            for (local, &word) in layer.iter().enumerate() {
                let mut b = word;
                while b != 0 {
                    let col = (local % rw - 1) * 64 + b.trailing_zeros() as usize;
                    b &= b - 1;
                    out.push(LatticeState {
                        cx: col - self.pad,
                        cy: local / rw - self.pad,
                        k,
                    });
                }
            }
        }
        out
    }

    /// Cost at a padded cell and heading, for the world's own look-ups.
    #[inline]
    pub(crate) fn at(&self, padded: usize, k: usize) -> u16 {
        self.cost[k * self.plane + padded]
    }
}

/// `out[i] &= ` the bits of `src` at word i + 1 shifted so that bit c of
/// the result is bit c + ox there (|ox| < 64): `src` is the run of words
/// `out` reads, with one guard word before and after it that supplies the
/// neighbours.
fn and_shifted(out: &mut [u64], src: &[u64], ox: i32) {
    debug_assert_eq!(src.len(), out.len() + 2);
    match ox {
        0 => {
            for (o, &b) in out.iter_mut().zip(&src[1..]) {
                *o &= b;
            }
        }
        o if o > 0 => {
            let (a, b) = (o as u32, 64 - o as u32);
            for (o, (&x, &y)) in out.iter_mut().zip(src[1..].iter().zip(&src[2..])) {
                *o &= (x >> a) | (y << b);
            }
        }
        o => {
            let (a, b) = ((-o) as u32, (64 + o) as u32);
            for (o, (&x, &y)) in out.iter_mut().zip(src[1..].iter().zip(src)) {
                *o &= (x << a) | (y >> b);
            }
        }
    }
}

impl World {
    /// The cost field of a goal position.
    pub fn cost_field(&self, goal: (f64, f64)) -> Result<CostField, SimError> {
        let mut f = CostField::new();
        self.cost_field_into(goal, &mut f)?;
        Ok(f)
    }

    /// Compute the cost field of a goal position into `field`, reusing its
    /// buffers. Fails if no navigable cell lies in the goal region.
    pub fn cost_field_into(&self, goal: (f64, f64), field: &mut CostField) -> Result<(), SimError> {
        self.search(goal, UNREACHABLE - 1, field)
    }

    /// Like [`World::cost_field_into`], but the search stops at cost
    /// `max_cost`: states that need more actions read as unreachable. Much
    /// cheaper when only nearby states matter (episode sampling).
    pub fn cost_field_bounded_into(
        &self,
        goal: (f64, f64),
        max_cost: u16,
        field: &mut CostField,
    ) -> Result<(), SimError> {
        self.search(goal, max_cost.min(UNREACHABLE - 1), field)
    }

    /// A cost field computed only as far as it is asked: the goal region
    /// now, further layers by [`World::extend_field`] or
    /// [`World::ensure_expert_at`]. The search is the same layered search
    /// as [`World::cost_field_into`], resumed where it stopped, so every
    /// cost it holds is the complete field's, bit for bit; states beyond
    /// its current bound read as unreachable until it gets there.
    pub fn cost_field_lazy_into(
        &self,
        goal: (f64, f64),
        field: &mut CostField,
    ) -> Result<(), SimError> {
        self.search(goal, 0, field)
    }

    /// Continue a field's search up to cost `max_cost` (or until it is
    /// complete). A field of another world (another lattice shape) is
    /// refused.
    pub fn extend_field(&self, field: &mut CostField, max_cost: u16) -> Result<(), SimError> {
        self.check_field(field)?;
        self.layers(field, max_cost.min(UNREACHABLE - 1));
        Ok(())
    }

    /// Extend a lazy field until the expert's value and good actions at
    /// `pose` are the complete field's: the pose is in the goal region, or
    /// one of the outcomes of turning or moving forward holds its cost (the
    /// states beyond the bound all cost more than any state within it, so
    /// the least outcome cost and the actions attaining it are already
    /// final), or the search is complete. A no-op on a complete field.
    pub fn ensure_expert_at(&self, field: &mut CostField, pose: &Pose) -> Result<(), SimError> {
        self.check_field(field)?;
        let outcomes = [Action::Left, Action::Right, Action::Forward].map(|a| {
            let step = self.step_nominal(pose, a);
            if step.collided {
                None
            } else {
                self.padded_state_of(&step.pose)
            }
        });
        let here = self.padded_state_of(pose);
        loop {
            if field.complete || here.is_some_and(|(p, k)| field.at(p, k) == 0) {
                return Ok(());
            }
            if outcomes
                .iter()
                .flatten()
                .any(|&(p, k)| field.at(p, k) != UNREACHABLE)
            {
                return Ok(());
            }
            let next = field.last_layer.saturating_add(1);
            self.layers(field, next.min(UNREACHABLE - 1));
            if field.last_layer < next && !field.complete {
                // Bound reached without completing (cannot happen below
                // UNREACHABLE - 1, but never loop forever).
                return Ok(());
            }
        }
    }

    fn check_field(&self, field: &CostField) -> Result<(), SimError> {
        let (rows, _, _) = self.lattice.bitmap_shape();
        let expected = HEADINGS * rows * self.lattice.stride();
        if field.cost.len() != expected || field.stride != self.lattice.stride() {
            return Err(SimError::FieldMismatch {
                expected,
                found: field.cost.len(),
                scene: self.scene_id.clone(),
                r: self.r,
            });
        }
        Ok(())
    }

    /// Layered breadth-first search on per-heading bitmaps of the padded
    /// grid: layer v + 1 holds the unvisited states that rotate into layer v,
    /// and those whose forward move exists and whose destination cells (of
    /// the same heading) are all visited, which makes the forward cost
    /// 1 + the largest destination cost. 64 cells per machine word.
    fn search(
        &self,
        goal: (f64, f64),
        max_cost: u16,
        field: &mut CostField,
    ) -> Result<(), SimError> {
        let lat = &self.lattice;
        let (rows, rw, pad) = lat.bitmap_shape();
        let stride = lat.stride();
        let plane = rows * stride;
        let words = rows * rw;
        // Buffers of this shape need resetting only in the rows the last
        // search wrote.
        let same_shape = field.cost.len() == HEADINGS * plane
            && field.plane == plane
            && field.stride == stride
            && field.row_words == rw
            && field.words == words
            && [&field.visited, &field.frontier, &field.next]
                .iter()
                .all(|b| b.len() == HEADINGS * words);
        field.goal = goal;
        field.bound = max_cost;
        field.plane = plane;
        field.stride = stride;
        field.pad = pad;
        field.row_words = rw;
        field.words = words;
        field.last_layer = 0;
        let mut visited = std::mem::take(&mut field.visited);
        let mut frontier = std::mem::take(&mut field.frontier);
        let mut next = std::mem::take(&mut field.next);
        if same_shape {
            let (a, b) = std::mem::take(&mut field.dirty);
            for k in 0..HEADINGS {
                field.cost[k * plane + a * stride..k * plane + b * stride].fill(UNREACHABLE);
                for bits in [&mut visited, &mut frontier, &mut next] {
                    bits[k * words + a * rw..k * words + b * rw].fill(0);
                }
            }
        } else {
            field.cost.clear();
            field.cost.resize(HEADINGS * plane, UNREACHABLE);
            for b in [&mut visited, &mut frontier, &mut next] {
                b.clear();
                b.resize(HEADINGS * words, 0);
            }
            field.dirty = (0, 0);
        }
        // Goal states.
        let grid = &self.grid;
        let reach = (GOAL_RADIUS / grid.config.cell).ceil() as i64 + 1;
        let mut goal_cells = 0;
        let (mut lo_row, mut hi_row) = (usize::MAX, 0);
        if let Some((gx, gy)) = grid.cell_of(goal.0, goal.1) {
            for cy in (gy as i64 - reach)..=(gy as i64 + reach) {
                for cx in (gx as i64 - reach)..=(gx as i64 + reach) {
                    if cx < 0 || cy < 0 {
                        continue;
                    }
                    let (cx, cy) = (cx as usize, cy as usize);
                    if lat.cell_id(cx, cy).is_none() {
                        continue;
                    }
                    let (x, y) = grid.cell_center(cx, cy);
                    if (x - goal.0).hypot(y - goal.1) <= GOAL_RADIUS {
                        let (row, col) = (cy + pad, cx + pad);
                        let (w, bit) = (row * rw + 1 + col / 64, 1u64 << (col % 64));
                        for k in 0..HEADINGS {
                            field.cost[k * plane + row * stride + col] = 0;
                            visited[k * words + w] |= bit;
                            frontier[k * words + w] |= bit;
                        }
                        goal_cells += 1;
                        lo_row = lo_row.min(row);
                        hi_row = hi_row.max(row);
                    }
                }
            }
        }
        field.goal_states = goal_cells * HEADINGS;
        field.reached = field.goal_states;
        if goal_cells == 0 {
            (field.visited, field.frontier, field.next) = (visited, frontier, next);
            return Err(SimError::GoalNotNavigable {
                x: goal.0,
                y: goal.1,
                scene: self.scene_id.clone(),
                r: self.r,
            });
        }
        field.lo_row = lo_row;
        field.hi_row = hi_row;
        field.dirty = (lo_row, hi_row + 1);
        field.complete = false;
        (field.visited, field.frontier, field.next) = (visited, frontier, next);
        self.layers(field, max_cost);
        Ok(())
    }

    /// The search's layers after the last one, up to cost `max_cost`: layer
    /// v + 1 from the visited states and layer v, as [`World::search`]
    /// describes. Resumable: everything it needs is in the field.
    fn layers(&self, field: &mut CostField, max_cost: u16) {
        if field.complete {
            return;
        }
        let lat = &self.lattice;
        let (rows, rw, pad) = lat.bitmap_shape();
        let stride = lat.stride();
        let plane = rows * stride;
        let words = rows * rw;
        let mut visited = std::mem::take(&mut field.visited);
        let mut frontier = std::mem::take(&mut field.frontier);
        let mut next = std::mem::take(&mut field.next);
        let (mut lo_row, mut hi_row) = (field.lo_row, field.hi_row);
        let mut v = field.last_layer;
        // A state enters layer v + 1 only within `reach` rows of layer v
        // (the longest forward move), so each layer scans that band.
        let reach = pad - 1;
        while v < max_cost {
            let r0 = lo_row.saturating_sub(reach).max(pad);
            let r1 = (hi_row + reach + 1).min(rows - pad);
            let (d0, d1) = (field.dirty.0.min(r0), field.dirty.1.max(r1));
            field.dirty = (d0, d1);
            let mut any = 0u64;
            for k in 0..HEADINGS {
                let (kl, kr) = ((k + HEADINGS - 1) % HEADINGS, (k + 1) % HEADINGS);
                let fwd = lat.forward_bits(k);
                let dests = lat.forward_destinations(k);
                let vis = &visited[k * words..(k + 1) * words];
                let fl = &frontier[kl * words..(kl + 1) * words];
                let fr = &frontier[kr * words..(kr + 1) * words];
                let out = &mut next[k * words..(k + 1) * words];
                // The band as one run of words (the guard words at either
                // end of a row hold no state, so they stay zero), a pass
                // per destination: straight loops the compiler vectorises.
                let (lo, hi) = (r0 * rw, r1 * rw);
                let out = &mut out[lo..hi];
                for ((o, &f), &seen) in out.iter_mut().zip(&fwd[lo..hi]).zip(&vis[lo..hi]) {
                    *o = f & !seen;
                }
                for &(ox, oy) in dests {
                    let j = (lo as isize + oy as isize * rw as isize) as usize;
                    and_shifted(out, &vis[j - 1..j + out.len() + 1], ox);
                }
                for (((o, &l), &r), &seen) in out
                    .iter_mut()
                    .zip(&fl[lo..hi])
                    .zip(&fr[lo..hi])
                    .zip(&vis[lo..hi])
                {
                    *o = (*o | l | r) & !seen;
                    any |= *o;
                }
            }
            // Rows outside the band of the previous layer may still hold
            // bits two layers old in `next` (the old frontier): clear them
            // (outside the rows searched so far they are zero).
            for k in 0..HEADINGS {
                next[k * words + d0 * rw..k * words + r0 * rw].fill(0);
                next[k * words + r1 * rw..k * words + d1 * rw].fill(0);
            }
            if any == 0 {
                field.complete = true;
                break;
            }
            v += 1;
            (lo_row, hi_row) = (usize::MAX, 0);
            let mut reached = 0;
            for k in 0..HEADINGS {
                let cost = &mut field.cost[k * plane..(k + 1) * plane];
                let fresh = &next[k * words..(k + 1) * words];
                let seen = &mut visited[k * words..(k + 1) * words];
                for r in r0..r1 {
                    for w in 1..rw - 1 {
                        let i = r * rw + w;
                        let mut b = fresh[i];
                        if b == 0 {
                            continue;
                        }
                        seen[i] |= b;
                        reached += b.count_ones() as usize;
                        lo_row = lo_row.min(r);
                        hi_row = hi_row.max(r);
                        let cells = &mut cost[r * stride + (w - 1) * 64..];
                        while b != 0 {
                            cells[b.trailing_zeros() as usize] = v;
                            b &= b - 1;
                        }
                    }
                }
            }
            field.reached += reached;
            std::mem::swap(&mut frontier, &mut next);
        }
        field.last_layer = v;
        field.bound = if field.complete {
            UNREACHABLE - 1
        } else {
            field.bound.max(v)
        };
        field.lo_row = lo_row;
        field.hi_row = hi_row;
        (field.visited, field.frontier, field.next) = (visited, frontier, next);
    }

    /// The expert of a cost field computed on this world.
    pub fn expert<'a>(&'a self, field: &'a CostField) -> Result<Expert<'a>, SimError> {
        self.check_field(field)?;
        Ok(Expert { world: self, field })
    }
}

/// Expert queries at continuous poses: a world and a cost field on it.
#[derive(Clone, Copy, Debug)]
pub struct Expert<'a> {
    world: &'a World,
    field: &'a CostField,
}

impl<'a> Expert<'a> {
    /// The world.
    pub fn world(&self) -> &'a World {
        self.world
    }

    /// The cost field.
    pub fn field(&self) -> &'a CostField {
        self.field
    }

    /// Lattice cost of the state of `pose`; None if the position is not
    /// navigable or the goal is unreachable from that state.
    pub fn state_cost(&self, pose: &Pose) -> Option<u16> {
        let (padded, k) = self.world.padded_state_of(pose)?;
        let c = self.field.at(padded, k);
        (c != UNREACHABLE).then_some(c)
    }

    /// Is the pose inside the goal region?
    pub fn in_goal(&self, pose: &Pose) -> bool {
        self.state_cost(pose) == Some(0)
    }

    /// Lattice cost of the noise-free outcome of each action from `pose`
    /// (index = action code), None where the move collides, leaves the
    /// navigable space or cannot reach the goal. Stay's entry is the cost of
    /// the pose itself.
    pub fn outcome_costs(&self, pose: &Pose) -> [Option<u16>; 4] {
        let mut out = [None; 4];
        for a in Action::ALL {
            let step = self.world.step_nominal(pose, a);
            if step.collided {
                continue;
            }
            out[a.code() as usize] = self.state_cost(&step.pose);
        }
        out
    }

    /// Value of a pose: 0 inside the goal region, else 1 + the least
    /// lattice cost among the outcomes of rotating or moving forward; None
    /// if the goal cannot be reached. For a pose with a lattice heading it
    /// is at most [`Expert::state_cost`].
    pub fn value(&self, pose: &Pose) -> Option<u32> {
        self.value_and_good(pose).map(|(v, _)| v)
    }

    /// The good actions at a pose (empty if the goal cannot be reached).
    pub fn good_actions(&self, pose: &Pose) -> ActionMask {
        self.value_and_good(pose)
            .map(|(_, m)| m)
            .unwrap_or(ActionMask::EMPTY)
    }

    /// Value and good actions together.
    pub fn value_and_good(&self, pose: &Pose) -> Option<(u32, ActionMask)> {
        let here = self.state_cost(pose);
        if here == Some(0) {
            return Some((0, ActionMask::only(Action::Stay)));
        }
        let costs = self.outcome_costs(pose);
        let best = [Action::Left, Action::Right, Action::Forward]
            .iter()
            .filter_map(|a| costs[a.code() as usize])
            .min()?;
        let mut mask = ActionMask::EMPTY;
        for a in [Action::Left, Action::Right, Action::Forward] {
            if costs[a.code() as usize] == Some(best) {
                mask.insert(a);
            }
        }
        Some((1 + u32::from(best), mask))
    }
}
