//! A world variant of a scene: its navigation grid, its expert lattice and
//! the motion of the robot in it.

use rpf_core::{ContentHash, Pose, Stream, wrap_angle};
use std::sync::OnceLock;

use rpf_scenes::{NavConfig, NavGrid, Scene};

use crate::action::Action;
use crate::expert::LatticeState;
use crate::lattice::{Lattice, heading_index};
use crate::noise::{Actuation, NoiseModel};

/// One world variant `r` of a scene, ready for simulation: built once and
/// shared (it is `Send + Sync`; wrap it in an `Arc`) by every episode,
/// cost field and geodesic field that uses it.
#[derive(Clone, Debug)]
pub struct World {
    /// Scene id.
    pub scene_id: String,
    /// Content hash of the scene's files.
    pub scene_hash: ContentHash,
    /// World variant: removable objects with u < r are present.
    pub r: f64,
    /// Occupancy, clearance and navigable space.
    pub grid: NavGrid,
    /// The expert's (cell, heading) lattice over `grid`.
    pub lattice: Lattice,
    /// The geodesic search's moves open from each cell (one bit per
    /// stencil move), made at the first search and kept.
    pub(crate) geodesic_moves: OnceLock<Vec<u64>>,
}

/// The outcome of one action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Pose after the action.
    pub pose: Pose,
    /// A forward move was blocked: the robot did not move at all.
    pub collided: bool,
    /// Distance travelled (m): 0 for rotations, stays and collisions.
    pub translation: f64,
}

impl World {
    /// Build world variant `r` of a scene with the default navigation grid
    /// (5 cm cells, robot radius 0.15 m).
    pub fn build(scene: &Scene, r: f64) -> World {
        let grid = NavGrid::build(scene, &scene.variant(r), &NavConfig::default());
        World::from_grid(&scene.meta.id, scene.content_hash, r, grid)
    }

    /// A world from an existing grid (e.g. a hand-made occupancy raster).
    pub fn from_grid(scene_id: &str, scene_hash: ContentHash, r: f64, grid: NavGrid) -> World {
        let lattice = Lattice::build(&grid);
        World {
            scene_id: scene_id.to_string(),
            scene_hash,
            r,
            grid,
            lattice,
            geodesic_moves: OnceLock::new(),
        }
    }

    /// The same world planned on a restricted lattice: only navigable cells
    /// with at least `min_clearance` metres of clearance
    /// ([`Lattice::build_with_clearance`]). Motion and collisions are those
    /// of the full world.
    pub fn with_planning_clearance(&self, min_clearance: f64) -> World {
        World {
            scene_id: self.scene_id.clone(),
            scene_hash: self.scene_hash,
            r: self.r,
            grid: self.grid.clone(),
            lattice: Lattice::build_with_clearance(&self.grid, min_clearance),
            geodesic_moves: OnceLock::new(),
        }
    }

    /// Apply a realised motion: turn, then (forward only) translate along
    /// the new heading. A forward move whose segment touches a cell that is
    /// not navigable ([`NavGrid::segment_free`]) leaves the robot exactly
    /// where it was, heading included, and is flagged as a collision.
    pub fn apply(&self, pose: &Pose, action: Action, motion: Actuation) -> Step {
        match action {
            Action::Stay => Step {
                pose: *pose,
                collided: false,
                translation: 0.0,
            },
            Action::Left | Action::Right => Step {
                pose: Pose::new(pose.x, pose.y, wrap_angle(pose.theta + motion.turn)),
                collided: false,
                translation: 0.0,
            },
            Action::Forward => {
                let theta = wrap_angle(pose.theta + motion.turn);
                let x = pose.x + motion.translation * libm::cos(theta);
                let y = pose.y + motion.translation * libm::sin(theta);
                if self.grid.segment_free((pose.x, pose.y), (x, y)) {
                    Step {
                        pose: Pose::new(x, y, theta),
                        collided: false,
                        translation: motion.translation,
                    }
                } else {
                    Step {
                        pose: *pose,
                        collided: true,
                        translation: 0.0,
                    }
                }
            }
        }
    }

    /// One noisy step: draw the motion from `rng`, then apply it.
    pub fn step(&self, pose: &Pose, action: Action, noise: &NoiseModel, rng: &mut Stream) -> Step {
        let motion = noise.sample(action, rng);
        self.apply(pose, action, motion)
    }

    /// One noise-free step.
    pub fn step_nominal(&self, pose: &Pose, action: Action) -> Step {
        self.apply(pose, action, Actuation::nominal(action))
    }

    /// The lattice state of a continuous pose: the lattice cell containing
    /// its position and the nearest of the 12 headings. None if the
    /// position is not on the lattice (not navigable).
    pub fn state_of(&self, pose: &Pose) -> Option<LatticeState> {
        let (cx, cy) = self.grid.cell_of(pose.x, pose.y)?;
        self.lattice.cell_id(cx, cy)?;
        Some(LatticeState {
            cx,
            cy,
            k: heading_index(pose.theta),
        })
    }

    /// [`World::state_of`] as (padded cell, heading), for field look-ups.
    #[inline]
    pub(crate) fn padded_state_of(&self, pose: &Pose) -> Option<(usize, usize)> {
        let (cx, cy) = self.grid.cell_of(pose.x, pose.y)?;
        let p = self.lattice.padded_cell(cx, cy);
        self.lattice
            .is_padded_cell(p)
            .then(|| (p, heading_index(pose.theta)))
    }

    /// Can the robot stand at this position?
    pub fn is_navigable(&self, x: f64, y: f64) -> bool {
        self.grid.is_free(x, y)
    }
}
