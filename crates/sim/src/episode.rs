//! Episodes: a reference path sampled in the demonstration world and the
//! task of following it or walking it back home in the execution world.
//!
//! **Reference path.** J noise-free optimal actions in the demonstration
//! world (r = 0.5 by default), sampled from a seed. Paths are planned on the
//! demonstration world's lattice restricted to cells with at least the
//! bucket's lower clearance edge ([`World::with_planning_clearance`]; the
//! full lattice for the `close` bucket), so that a path of the base bucket
//! keeps away from obstacles by construction:
//!
//! 1. a goal position g with at least that clearance
//!    ([`NavGrid::sample_free`](rpf_scenes::NavGrid::sample_free));
//! 2. one breadth-first search from g, stopped at cost J;
//! 3. a start: a lattice state of cost exactly J, chosen uniformly, placed
//!    at a uniform position inside its cell with its lattice heading (a
//!    multiple of 30 deg), whose value at that position is also J;
//! 4. J noise-free steps, each a uniformly chosen good action (seeded
//!    tie-breaking), each lowering the value by exactly one, so the path
//!    ends inside g's goal region after exactly J actions; poses p_0..p_J.
//!
//! Starts that fail step 3 or 4 (a replay may gain on its robust bound, see
//! [`crate::lattice`]), or whose path falls outside the clearance bucket,
//! are redrawn (up to 24 per goal); goals are redrawn up to 64 times.
//!
//! **Clearance buckets** ([`ClearanceBucket`]) classify a path by its
//! minimum clearance: the least distance from the robot's centre to an
//! obstacle over its poses and over points every 2.5 cm along its forward
//! moves, in the demonstration world (the navigable space itself starts at
//! the robot radius, 0.15 m). The base setting is `far`.
//!
//! **Tasks.** Following starts at p_0 with goal p_J. Homing starts at p_J
//! turned by 180 deg with goal p_0; the memory's actions are the reference
//! actions reversed with left and right swapped ([`homing_actions`]), whose
//! noise-free execution from the homing start visits the reference poses
//! backwards, each turned by 180 deg ([`homing_poses`]). The memory's images
//! are still those of the forward walk.
//!
//! **Execution world.** The episode runs in world variant `exec_r`. An
//! episode whose start is not navigable there, or whose goal cannot be
//! reached from it, is redrawn.
//!
//! **Random numbers.** Sampling draws from `Stream::derive("rpf-sim episode
//! v1", [first 8 bytes of the scene hash, seed])`; the actuation noise of an
//! episode uses `noise_seed` (= the episode seed) and its own per-step
//! streams ([`crate::noise`]).

use std::fmt;
use std::str::FromStr;

use rpf_core::{ContentHash, Pose, Stream, wrap_angle};
use serde::{Deserialize, Serialize};

use crate::action::{Action, STEP};
use crate::error::SimError;
use crate::expert::CostField;
use crate::lattice::heading_angle;
use crate::noise::{DEFAULT_NOISE, NoiseModel};
use crate::world::World;

/// World variant of demonstrations.
pub const DEMO_R: f64 = 0.5;

/// World variants of the world-change sweep.
pub const EXEC_RS: [f64; 5] = [0.1, 0.3, 0.5, 0.7, 0.9];

/// Reference length of the base setting.
pub const BASE_J: u32 = 30;

/// Path lengths of the length sweep.
pub const SWEEP_J: [u32; 3] = [30, 60, 90];

/// Label of the sampling streams.
pub const EPISODE_STREAM: &str = "rpf-sim episode v1";

/// Goals drawn before sampling gives up. Small homes hold few starts J
/// actions from any goal, so an episode may need hundreds of draws there;
/// the draws are sequential in one stream, so an episode found within
/// fewer draws is the same whatever the limit.
const MAX_GOALS: u32 = 1024;
const MAX_STARTS: u32 = 24;

/// Execution steps for a reference of `j` actions: ceil(4 j / 3), so that
/// J = 30 gets the base T = 40 (and 60 -> 80, 90 -> 120).
pub fn default_steps(j: u32) -> u32 {
    (4 * j).div_ceil(3)
}

/// Following or homing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Retrace the path from its start to its end.
    Follow,
    /// Walk the path back from its end to its start.
    Home,
}

impl Task {
    /// `follow` or `home`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Task::Follow => "follow",
            Task::Home => "home",
        }
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Task {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "follow" => Ok(Task::Follow),
            "home" => Ok(Task::Home),
            _ => Err(format!("unknown task {s:?}: expected follow or home")),
        }
    }
}

/// Minimum-clearance class of a reference path. Edges (m, lower inclusive,
/// upper exclusive): far [0.40, inf) is the base setting; mid [0.30, 0.40),
/// near [0.20, 0.30) and close [0.15, 0.20) are the harder buckets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClearanceBucket {
    /// At least 0.40 m from every obstacle (base setting).
    Far,
    /// Closest approach in [0.30, 0.40) m.
    Mid,
    /// Closest approach in [0.20, 0.30) m.
    Near,
    /// Closest approach in [0.15, 0.20) m.
    Close,
}

impl ClearanceBucket {
    /// All buckets, from far to close.
    pub const ALL: [ClearanceBucket; 4] = [
        ClearanceBucket::Far,
        ClearanceBucket::Mid,
        ClearanceBucket::Near,
        ClearanceBucket::Close,
    ];

    /// Lower (inclusive) and upper (exclusive) edge in metres.
    pub fn edges(&self) -> (f64, f64) {
        match self {
            ClearanceBucket::Far => (0.40, f64::INFINITY),
            ClearanceBucket::Mid => (0.30, 0.40),
            ClearanceBucket::Near => (0.20, 0.30),
            ClearanceBucket::Close => (0.15, 0.20),
        }
    }

    /// Does a minimum clearance fall in this bucket?
    pub fn contains(&self, clearance: f64) -> bool {
        let (lo, hi) = self.edges();
        clearance >= lo && clearance < hi
    }

    /// Lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            ClearanceBucket::Far => "far",
            ClearanceBucket::Mid => "mid",
            ClearanceBucket::Near => "near",
            ClearanceBucket::Close => "close",
        }
    }
}

impl fmt::Display for ClearanceBucket {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ClearanceBucket {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ClearanceBucket::ALL
            .into_iter()
            .find(|b| b.as_str() == s)
            .ok_or_else(|| {
                format!("unknown clearance bucket {s:?}: expected far, mid, near or close")
            })
    }
}

/// A noise-free reference path: J actions and the J + 1 poses along it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Actions a_0..a_{J-1}.
    pub actions: Vec<Action>,
    /// Poses p_0..p_J: p_{j+1} is the noise-free outcome of a_j at p_j.
    pub poses: Vec<Pose>,
}

/// The memory's actions for homing: the reference actions reversed, with
/// left and right swapped.
pub fn homing_actions(actions: &[Action]) -> Vec<Action> {
    actions.iter().rev().map(|a| a.mirrored()).collect()
}

/// The poses of the homing walk: the reference poses reversed, each turned
/// by 180 deg.
pub fn homing_poses(poses: &[Pose]) -> Vec<Pose> {
    poses
        .iter()
        .rev()
        .map(|p| Pose::new(p.x, p.y, wrap_angle(p.theta + std::f64::consts::PI)))
        .collect()
}

/// The memory of an episode without its images (see
/// [`Episode::memory_spec`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MemorySpec {
    /// World poses of the J memory images.
    pub view_poses: Vec<Pose>,
    /// The same poses relative to the reference start.
    pub ref_poses: Vec<Pose>,
    /// Reference actions.
    pub ref_actions: Vec<Action>,
    /// Actions of the path to walk.
    pub path_actions: Vec<Action>,
    /// Poses of the path to walk relative to the walked start.
    pub path_poses: Vec<Pose>,
    /// The memory's viewpoints differ from the walked path (homing).
    pub homing: bool,
    /// The walked start in the reference start frame (zero for following).
    pub walk_start: Pose,
}

/// One episode: everything needed to replay it, frozen in manifests.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Scene id.
    pub scene_id: String,
    /// Content hash of the scene's files.
    pub scene_hash: ContentHash,
    /// Following or homing.
    pub task: Task,
    /// Reference length in actions.
    pub j: u32,
    /// Execution steps.
    pub t: u32,
    /// The demonstration.
    pub reference: Reference,
    /// Execution start pose.
    pub start: Pose,
    /// Goal pose (only its position matters).
    pub goal: Pose,
    /// World variant of the demonstration.
    pub demo_r: f64,
    /// World variant of the execution.
    pub exec_r: f64,
    /// Actuation noise factor.
    pub noise: f64,
    /// Seed of the actuation noise streams.
    pub noise_seed: u64,
    /// Minimum-clearance bucket of the reference path.
    pub bucket: ClearanceBucket,
    /// Minimum clearance (m) of the reference path in the demonstration
    /// world.
    pub min_clearance: f64,
    /// The seed the episode was sampled from.
    pub seed: u64,
}

impl Episode {
    /// The memory's actions: the reference actions for following, their
    /// homing reversal for homing.
    pub fn memory_actions(&self) -> Vec<Action> {
        match self.task {
            Task::Follow => self.reference.actions.clone(),
            Task::Home => homing_actions(&self.reference.actions),
        }
    }

    /// The poses a noise-free execution of the memory's actions visits from
    /// the start in an unchanged world.
    pub fn memory_path_poses(&self) -> Vec<Pose> {
        match self.task {
            Task::Follow => self.reference.poses.clone(),
            Task::Home => homing_poses(&self.reference.poses),
        }
    }

    /// What a policy's memory holds for this episode, without images:
    /// the J view poses (world frame) at which the memory images are taken
    /// (reference poses p_0..p_{J-1}, the view before each reference action,
    /// for both tasks: homing memories hold the forward-walk views), those
    /// poses relative to the reference start, the actions and poses
    /// (relative to the walked start) of the path to walk, and for homing
    /// the walked start in the reference start frame.
    pub fn memory_spec(&self) -> MemorySpec {
        let j = self.reference.actions.len();
        let p0 = self.reference.poses[0];
        let view_poses: Vec<Pose> = self.reference.poses[..j].to_vec();
        let ref_poses: Vec<Pose> = view_poses.iter().map(|p| p.relative_to(&p0)).collect();
        let ref_actions: Vec<Action> = self.reference.actions.clone();
        match self.task {
            Task::Follow => MemorySpec {
                view_poses,
                path_poses: ref_poses.clone(),
                ref_poses,
                path_actions: ref_actions.clone(),
                ref_actions,
                homing: false,
                walk_start: Pose::default(),
            },
            Task::Home => {
                let hp = homing_poses(&self.reference.poses);
                let s = hp[0];
                MemorySpec {
                    view_poses,
                    ref_poses,
                    path_actions: homing_actions(&ref_actions),
                    ref_actions,
                    path_poses: hp[..j].iter().map(|p| p.relative_to(&s)).collect(),
                    homing: true,
                    walk_start: s.relative_to(&p0),
                }
            }
        }
    }

    /// Fail unless `world` is variant `r` of this episode's scene.
    pub fn check_world(&self, world: &World, r: f64) -> Result<(), SimError> {
        if world.scene_hash != self.scene_hash || world.scene_id != self.scene_id {
            return Err(SimError::WrongScene {
                episode_scene: self.scene_id.clone(),
                episode_hash: self.scene_hash.to_hex(),
                hash: world.scene_hash.to_hex(),
                scene: world.scene_id.clone(),
            });
        }
        if (world.r - r).abs() > 1e-9 {
            return Err(SimError::BadConfig {
                message: format!(
                    "world variant r = {} given where r = {r} is needed",
                    world.r
                ),
                scene: world.scene_id.clone(),
            });
        }
        Ok(())
    }
}

/// What episodes to sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeConfig {
    /// Following or homing.
    pub task: Task,
    /// Reference length J (actions).
    pub j: u32,
    /// Execution steps T.
    pub t: u32,
    /// Minimum-clearance bucket.
    pub bucket: ClearanceBucket,
    /// Demonstration world variant.
    pub demo_r: f64,
    /// Execution world variant.
    pub exec_r: f64,
    /// Actuation noise factor.
    pub noise: f64,
}

impl EpisodeConfig {
    /// The base setting of a task: J = 30, T = 40, far from obstacles,
    /// r = 0.5 for both worlds, noise 0.2.
    pub fn base(task: Task) -> EpisodeConfig {
        EpisodeConfig {
            task,
            j: BASE_J,
            t: default_steps(BASE_J),
            bucket: ClearanceBucket::Far,
            demo_r: DEMO_R,
            exec_r: DEMO_R,
            noise: DEFAULT_NOISE,
        }
    }

    /// Same setting with reference length `j` and T = [`default_steps`]`(j)`.
    pub fn with_length(mut self, j: u32) -> EpisodeConfig {
        self.j = j;
        self.t = default_steps(j);
        self
    }
}

/// Counters of one sampling call.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleStats {
    /// Goals drawn (one search each in the demonstration world).
    pub goals: u32,
    /// Starts tried.
    pub starts: u32,
    /// Searches run in the execution world.
    pub exec_searches: u32,
}

/// A [`Sampler`] apart from its worlds: see [`Sampler::detach`].
#[derive(Debug)]
pub struct SamplerParts {
    planner: Option<World>,
    config: EpisodeConfig,
    scene_hash: ContentHash,
    demo_field: CostField,
    exec_field: CostField,
    lazy_exec: bool,
}

impl SamplerParts {
    /// The sampler again, on the worlds it was made for (checked as
    /// [`Sampler::new`] checks them; another scene is refused).
    pub fn attach<'a>(self, demo: &'a World, exec: &'a World) -> Result<Sampler<'a>, SimError> {
        let c = self.config;
        if demo.scene_hash != self.scene_hash
            || exec.scene_hash != self.scene_hash
            || (demo.r - c.demo_r).abs() > 1e-9
            || (exec.r - c.exec_r).abs() > 1e-9
        {
            return Err(SimError::BadConfig {
                message: format!(
                    "a sampler of demo_r = {} / exec_r = {} attached to other worlds (r = {} / {})",
                    c.demo_r, c.exec_r, demo.r, exec.r
                ),
                scene: demo.scene_id.clone(),
            });
        }
        Ok(Sampler {
            demo,
            planner: self.planner,
            exec,
            config: c,
            demo_field: self.demo_field,
            exec_field: self.exec_field,
            lazy_exec: self.lazy_exec,
        })
    }
}

/// Samples episodes of one configuration on a demonstration world and an
/// execution world (the same world when the variants are equal). Holds the
/// reusable cost fields; after [`Sampler::sample`], [`Sampler::exec_field`]
/// is the execution world's cost field of the episode's goal, ready for
/// labelling.
#[derive(Debug)]
pub struct Sampler<'a> {
    demo: &'a World,
    /// The demonstration world restricted to the bucket's lower clearance
    /// edge, when that is above the robot radius.
    planner: Option<World>,
    exec: &'a World,
    config: EpisodeConfig,
    demo_field: CostField,
    exec_field: CostField,
    lazy_exec: bool,
}

impl<'a> Sampler<'a> {
    /// A sampler. Fails if the worlds are not the configured variants of
    /// one scene or the configuration is invalid.
    pub fn new(demo: &'a World, exec: &'a World, config: EpisodeConfig) -> Result<Self, SimError> {
        let bad = |message: String| SimError::BadConfig {
            message,
            scene: demo.scene_id.clone(),
        };
        if demo.scene_hash != exec.scene_hash || demo.scene_id != exec.scene_id {
            return Err(bad(format!(
                "demonstration and execution worlds come from different scenes ({} and {})",
                demo.scene_id, exec.scene_id
            )));
        }
        if (demo.r - config.demo_r).abs() > 1e-9 || (exec.r - config.exec_r).abs() > 1e-9 {
            return Err(bad(format!(
                "worlds r = {} / {} given for demo_r = {} / exec_r = {}",
                demo.r, exec.r, config.demo_r, config.exec_r
            )));
        }
        if config.j == 0 || config.j >= u32::from(u16::MAX) {
            return Err(bad(format!(
                "reference length J = {} out of range",
                config.j
            )));
        }
        if config.t == 0 {
            return Err(bad("T = 0 execution steps".into()));
        }
        NoiseModel::new(config.noise)?;
        let (lo, _) = config.bucket.edges();
        let planner =
            (lo > demo.grid.config.robot_radius + 1e-9).then(|| demo.with_planning_clearance(lo));
        Ok(Sampler {
            demo,
            planner,
            exec,
            config,
            demo_field: CostField::new(),
            exec_field: CostField::new(),
            lazy_exec: false,
        })
    }

    /// Keep the execution world's cost field lazy
    /// ([`World::cost_field_lazy_into`]): the sampler searches it only as
    /// far as the start's reachability needs, and whoever labels the
    /// episode extends it at each pose with [`World::ensure_expert_at`]
    /// before asking the expert there. Same episodes, same labels, less
    /// search when the robot stays near the path (an environment stepping
    /// one episode at a time); off by default, where every pose's label is
    /// read from a complete field.
    pub fn with_lazy_exec_field(mut self, lazy: bool) -> Self {
        self.lazy_exec = lazy;
        self
    }

    /// The configuration.
    pub fn config(&self) -> &EpisodeConfig {
        &self.config
    }

    /// The sampler without its worlds' borrows (its planning world and
    /// cost fields kept), to sample on later with [`SamplerParts::attach`]:
    /// for a caller that samples episode after episode across calls (an
    /// environment object) without building the planning world each time.
    pub fn detach(self) -> SamplerParts {
        SamplerParts {
            planner: self.planner,
            config: self.config,
            scene_hash: self.demo.scene_hash,
            demo_field: self.demo_field,
            exec_field: self.exec_field,
            lazy_exec: self.lazy_exec,
        }
    }

    /// The execution world's cost field of the last sampled episode's goal.
    pub fn exec_field(&self) -> &CostField {
        &self.exec_field
    }

    /// Exchange the execution world's cost field for `field`: the last
    /// sampled episode's field goes to the caller without a copy, and the
    /// sampler searches its next one into the buffers it was given.
    pub fn swap_exec_field(&mut self, field: &mut CostField) {
        std::mem::swap(&mut self.exec_field, field);
    }

    /// The demonstration world's cost field of the last goal drawn.
    pub fn demo_field(&self) -> &CostField {
        &self.demo_field
    }

    /// Sample the episode of a seed (deterministic).
    pub fn sample(&mut self, seed: u64) -> Result<(Episode, SampleStats), SimError> {
        let cfg = self.config;
        let demo = self.demo;
        let planner = self.planner.as_ref().unwrap_or(demo);
        let (lo, _) = cfg.bucket.edges();
        let mut hash_word = [0u8; 8];
        hash_word.copy_from_slice(&demo.scene_hash.0[..8]);
        let mut rng = Stream::derive(EPISODE_STREAM, &[u64::from_le_bytes(hash_word), seed]);
        let mut stats = SampleStats::default();
        let mut reason = String::from("no goal drawn");
        let j = cfg.j;
        for _ in 0..MAX_GOALS {
            let Some(goal) = demo.grid.sample_free(&mut rng, lo) else {
                reason = format!("no navigable position with clearance >= {lo} m");
                break;
            };
            stats.goals += 1;
            if let Err(e) = planner.cost_field_bounded_into(goal, j as u16, &mut self.demo_field) {
                reason = e.to_string();
                continue;
            }
            let candidates = if self.demo_field.max_cost() == j as u16 {
                self.demo_field.last_layer_states()
            } else {
                Vec::new()
            };
            if candidates.is_empty() {
                reason = format!("no start {j} actions from the goal");
                continue;
            }
            let grid = &demo.grid;
            for _ in 0..MAX_STARTS {
                stats.starts += 1;
                let s = candidates[rng.index(candidates.len())];
                let (cx, cy) = (s.cx, s.cy);
                let cell = grid.config.cell;
                let x = grid.origin[0] + (cx as f64 + rng.uniform()) * cell;
                let y = grid.origin[1] + (cy as f64 + rng.uniform()) * cell;
                let start = Pose::new(x, y, heading_angle(s.k));
                let Some(reference) = walk(planner, &self.demo_field, j, start, &mut rng) else {
                    reason = "reference walk did not take exactly J optimal actions".into();
                    continue;
                };
                let min_clearance = path_clearance(demo, &reference);
                if !cfg.bucket.contains(min_clearance) {
                    reason = format!(
                        "minimum clearance {min_clearance:.3} m outside bucket {}",
                        cfg.bucket
                    );
                    continue;
                }
                let first = reference.poses[0];
                let last = reference.poses[j as usize];
                let (start, goal) = match cfg.task {
                    Task::Follow => (first, last),
                    Task::Home => (
                        Pose::new(
                            last.x,
                            last.y,
                            wrap_angle(last.theta + std::f64::consts::PI),
                        ),
                        first,
                    ),
                };
                stats.exec_searches += 1;
                let searched = if self.lazy_exec {
                    self.exec
                        .cost_field_lazy_into((goal.x, goal.y), &mut self.exec_field)
                        .and_then(|()| self.exec.ensure_expert_at(&mut self.exec_field, &start))
                } else {
                    self.exec
                        .cost_field_into((goal.x, goal.y), &mut self.exec_field)
                };
                if let Err(e) = searched {
                    reason = e.to_string();
                    continue;
                }
                let reachable = self
                    .exec
                    .expert(&self.exec_field)
                    .is_ok_and(|ex| ex.value(&start).is_some());
                if !reachable {
                    reason = format!(
                        "goal unreachable from the start in the execution world r = {}",
                        cfg.exec_r
                    );
                    continue;
                }
                let episode = Episode {
                    scene_id: demo.scene_id.clone(),
                    scene_hash: demo.scene_hash,
                    task: cfg.task,
                    j,
                    t: cfg.t,
                    reference,
                    start,
                    goal,
                    demo_r: cfg.demo_r,
                    exec_r: cfg.exec_r,
                    noise: cfg.noise,
                    noise_seed: seed,
                    bucket: cfg.bucket,
                    min_clearance,
                    seed,
                };
                return Ok((episode, stats));
            }
        }
        Err(SimError::SamplingFailed {
            attempts: stats.goals,
            seed,
            reason,
            scene: demo.scene_id.clone(),
            navigable_m2: demo.grid.navigable_area(),
        })
    }
}

/// Walk J good actions noise-free from `start`; None unless the value drops
/// by exactly one per step from J to 0.
fn walk(
    world: &World,
    field: &CostField,
    j: u32,
    start: Pose,
    rng: &mut Stream,
) -> Option<Reference> {
    let ex = world.expert(field).ok()?;
    if ex.value(&start)? != j {
        return None;
    }
    let mut poses = Vec::with_capacity(j as usize + 1);
    let mut actions = Vec::with_capacity(j as usize);
    poses.push(start);
    let mut pose = start;
    for left in (0..j).rev() {
        let good = ex.good_actions(&pose);
        if good.is_empty() || good.contains(Action::Stay) {
            return None;
        }
        let a = good.nth(rng.index(good.len() as usize))?;
        let step = world.step_nominal(&pose, a);
        if step.collided || ex.value(&step.pose)? != left {
            return None;
        }
        pose = step.pose;
        actions.push(a);
        poses.push(pose);
    }
    Some(Reference { actions, poses })
}

/// Minimum clearance (m) of a path in a world: over its poses and over
/// points at most 2.5 cm apart along each forward move.
pub fn path_clearance(world: &World, reference: &Reference) -> f64 {
    let grid = &world.grid;
    let mut min = f64::INFINITY;
    for p in &reference.poses {
        min = min.min(grid.clearance(p.x, p.y));
    }
    let n = (STEP / (0.5 * grid.config.cell)).ceil() as usize;
    for w in reference.poses.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.distance(&b) == 0.0 {
            continue;
        }
        for i in 1..n {
            let t = i as f64 / n as f64;
            min = min.min(grid.clearance(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)));
        }
    }
    min
}
