//! The expert: cost-to-go to a goal region and good actions at any pose.
//!
//! **Goal region.** The navigable cells whose centres lie within
//! [`GOAL_RADIUS`] = 0.20 m (half a forward step) of the goal position, with
//! any heading. A pose is inside it when the cell containing its position is
//! one of them. Half a step is the largest radius that still makes the
//! expert stop close to the goal and the smallest one that a path of 0.40 m
//! steps cannot jump over when it heads for the goal.
//!
//! **Cost-to-go.** A reverse breadth-first search from the goal states over
//! the [`Lattice`](crate::Lattice) gives every lattice state the least number of noise-free
//! actions that reach the goal region ([`CostField`], `u16` per state,
//! [`UNREACHABLE`] where there is none). Forward edges are robust (see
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

use rpf_core::Pose;

use crate::action::{Action, ActionMask};
use crate::error::SimError;
use crate::lattice::{HEADINGS, NO_CELL};
use crate::world::World;

/// Radius (m) of the goal region around the goal position.
pub const GOAL_RADIUS: f64 = 0.20;

/// Cost of a state from which the goal region cannot be reached.
pub const UNREACHABLE: u16 = u16::MAX;

/// Cost-to-go of every lattice state of one world to one goal region.
/// Reusable: [`World::cost_field_into`] overwrites it in place without
/// allocating.
#[derive(Clone, Debug, Default)]
pub struct CostField {
    goal: (f64, f64),
    cost: Vec<u16>,
    /// Search scratch: per-heading bitmaps of visited states, of the
    /// current layer and of the next layer.
    visited: Vec<u64>,
    frontier: Vec<u64>,
    next: Vec<u64>,
    /// Reached states in order of cost.
    queue: Vec<u32>,
    reached: usize,
    goal_states: usize,
    bound: u16,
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

    /// Cost of a lattice state ([`UNREACHABLE`] if none).
    pub fn state_cost(&self, state: u32) -> u16 {
        self.cost[state as usize]
    }

    /// Costs of all states, `cell id * 12 + heading`.
    pub fn costs(&self) -> &[u16] {
        &self.cost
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

    /// The states of cost `c`, in search order (reached states are stored
    /// sorted by cost).
    pub fn states_with_cost(&self, c: u16) -> &[u32] {
        let q = &self.queue[..self.reached];
        let lo = q.partition_point(|&s| self.cost[s as usize] < c);
        let hi = q.partition_point(|&s| self.cost[s as usize] <= c);
        &q[lo..hi]
    }
}

/// The bits of a bitmap row shifted so that bit c of the result is bit
/// c + ox of the row at word `j` (|ox| < 64; guard words supply the
/// neighbours).
#[inline]
fn shifted(bits: &[u64], j: usize, ox: i32) -> u64 {
    match ox {
        0 => bits[j],
        o if o > 0 => (bits[j] >> o) | (bits[j + 1] << (64 - o)),
        o => (bits[j] << -o) | (bits[j - 1] >> (64 + o)),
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
        let n = lat.state_count();
        let (rows, rw, pad) = lat.bitmap_shape();
        let stride = lat.stride();
        let words = rows * rw;
        field.goal = goal;
        field.bound = max_cost;
        field.cost.clear();
        field.cost.resize(n, UNREACHABLE);
        field.queue.clear();
        field.queue.reserve(n);
        let mut visited = std::mem::take(&mut field.visited);
        let mut frontier = std::mem::take(&mut field.frontier);
        let mut next = std::mem::take(&mut field.next);
        for b in [&mut visited, &mut frontier, &mut next] {
            b.clear();
            b.resize(HEADINGS * words, 0);
        }
        let bit_of = |cx: usize, cy: usize| {
            let (row, col) = (cy + pad, cx + pad);
            (row * rw + 1 + col / 64, 1u64 << (col % 64))
        };
        // Goal states.
        let grid = &self.grid;
        let reach = (GOAL_RADIUS / grid.config.cell).ceil() as i64 + 1;
        if let Some((gx, gy)) = grid.cell_of(goal.0, goal.1) {
            for cy in (gy as i64 - reach)..=(gy as i64 + reach) {
                for cx in (gx as i64 - reach)..=(gx as i64 + reach) {
                    if cx < 0 || cy < 0 {
                        continue;
                    }
                    let (cx, cy) = (cx as usize, cy as usize);
                    let Some(id) = lat.cell_id(cx, cy) else {
                        continue;
                    };
                    let (x, y) = grid.cell_center(cx, cy);
                    if (x - goal.0).hypot(y - goal.1) <= GOAL_RADIUS {
                        let (w, bit) = bit_of(cx, cy);
                        for k in 0..HEADINGS {
                            let s = id * HEADINGS as u32 + k as u32;
                            field.cost[s as usize] = 0;
                            field.queue.push(s);
                            visited[k * words + w] |= bit;
                            frontier[k * words + w] |= bit;
                        }
                    }
                }
            }
        }
        field.goal_states = field.queue.len();
        if field.queue.is_empty() {
            field.reached = 0;
            (field.visited, field.frontier, field.next) = (visited, frontier, next);
            return Err(SimError::GoalNotNavigable {
                x: goal.0,
                y: goal.1,
                scene: self.scene_id.clone(),
                r: self.r,
            });
        }
        let index = lat.padded_index();
        let mut v = 0u16;
        while v < max_cost {
            let mut any = 0u64;
            for k in 0..HEADINGS {
                let (kl, kr) = ((k + HEADINGS - 1) % HEADINGS, (k + 1) % HEADINGS);
                let fwd = lat.forward_bits(k);
                let dests = lat.forward_destinations(k);
                let vis = &visited[k * words..(k + 1) * words];
                let fl = &frontier[kl * words..(kl + 1) * words];
                let fr = &frontier[kr * words..(kr + 1) * words];
                let out = &mut next[k * words..(k + 1) * words];
                for r in pad..rows - pad {
                    for w in 1..rw - 1 {
                        let i = r * rw + w;
                        let mut acc = fwd[i];
                        for &(ox, oy) in dests {
                            if acc == 0 {
                                break;
                            }
                            let j = (r as isize + oy as isize) as usize * rw + w;
                            acc &= shifted(vis, j, ox);
                        }
                        let new = (acc | fl[i] | fr[i]) & !vis[i];
                        out[i] = new;
                        any |= new;
                    }
                }
            }
            if any == 0 {
                break;
            }
            v += 1;
            for k in 0..HEADINGS {
                for i in k * words..(k + 1) * words {
                    let mut b = next[i];
                    if b == 0 {
                        continue;
                    }
                    visited[i] |= b;
                    let local = i - k * words;
                    let (row, w) = (local / rw, local % rw);
                    let col0 = (w - 1) * 64;
                    while b != 0 {
                        let col = col0 + b.trailing_zeros() as usize;
                        b &= b - 1;
                        let id = index[row * stride + col];
                        debug_assert_ne!(id, NO_CELL);
                        let s = id as usize * HEADINGS + k;
                        field.cost[s] = v;
                        field.queue.push(s as u32);
                    }
                }
            }
            std::mem::swap(&mut frontier, &mut next);
        }
        field.reached = field.queue.len();
        (field.visited, field.frontier, field.next) = (visited, frontier, next);
        Ok(())
    }

    /// The expert of a cost field computed on this world.
    pub fn expert<'a>(&'a self, field: &'a CostField) -> Result<Expert<'a>, SimError> {
        if field.cost.len() != self.lattice.state_count() {
            return Err(SimError::FieldMismatch {
                expected: self.lattice.state_count(),
                found: field.cost.len(),
                scene: self.scene_id.clone(),
                r: self.r,
            });
        }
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
        let s = self.world.state_of(pose)?;
        let c = self.field.cost[s as usize];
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
