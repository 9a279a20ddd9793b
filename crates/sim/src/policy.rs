//! The policy layer: what every policy is given and the one closed loop
//! that runs it.
//!
//! - [`Memory`]: the demonstration as the paper's policies see it (the
//!   reference images rendered in the demonstration world, the reference
//!   actions and poses, the path to walk), built once from
//!   [`Episode::memory_spec`];
//! - [`EpisodeContext`]: everything available when an episode starts;
//! - [`Observation`]: one step as a policy sees it;
//! - [`Policy`] and [`Actor`]: a policy is started once per episode and then
//!   asked for one action per step; both can fail, and a failure stops the
//!   run ([`PolicyError`]), it never turns into an action;
//! - [`run_policy`]: the closed loop (render the view at the true pose, ask
//!   the actor, step the simulator) on top of [`run_episode`].
//!
//! Evaluation, the DAgger roll-outs of datagen and the tests all run
//! episodes through [`run_policy`]. Privileged information is explicit: an
//! [`Observation`] holds the image and the simulator state, and each
//! policy documents what it reads; learned policies read only images.

use rpf_core::{ImageSize, Pose};
use rpf_scenes::{Camera, Frame, Renderer, Scene};

use crate::action::Action;
use crate::episode::{Episode, MemorySpec};
use crate::error::SimError;
use crate::expert::CostField;
use crate::rollout::{Rollout, SimState, run_episode};
use crate::world::World;

/// A world variant with its renderer.
#[derive(Clone, Copy, Debug)]
pub struct WorldView<'a> {
    /// Navigation grid, lattice and dynamics.
    pub world: &'a World,
    /// Renderer of the same variant.
    pub renderer: &'a Renderer,
}

/// The memory a policy is given: the demonstration rendered at the
/// observation camera, with poses as `f32` triples `[x, y, theta]` (the
/// form the shards store and the network reads).
#[derive(Clone, Debug, PartialEq)]
pub struct Memory {
    /// Size of the images.
    pub size: ImageSize,
    /// `[J, H, W, 3]` reference images (the view at reference pose j, before
    /// action j), in the demonstration world.
    pub ref_images: Vec<u8>,
    /// Pose of reference image j relative to the reference start.
    pub ref_poses: Vec<[f32; 3]>,
    /// Reference action codes.
    pub ref_actions: Vec<u8>,
    /// Action codes of the path to walk (homing: reversed, left/right
    /// swapped).
    pub path_actions: Vec<u8>,
    /// Poses of the path to walk relative to the walked start.
    pub path_poses: Vec<[f32; 3]>,
    /// The memory's viewpoints differ from the walked path (homing).
    pub homing: bool,
    /// The walked start in the reference start frame (zero for following).
    pub walk_start: [f32; 3],
}

/// A pose as the `f32` triple memories and shards store.
pub fn pose_f32(p: &Pose) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.theta as f32]
}

impl Memory {
    /// The memory of `episode` at `camera`, its images rendered with
    /// `renderer` (the demonstration world's) into `frame` and copied out.
    pub fn render(
        episode: &Episode,
        renderer: &Renderer,
        camera: &Camera,
        frame: &mut Frame,
    ) -> Memory {
        let m = episode.memory_spec();
        let size = camera.size();
        let mut ref_images = Vec::with_capacity(size.rgb_len() * m.view_poses.len());
        for p in &m.view_poses {
            renderer.render(p, camera, frame);
            ref_images.extend_from_slice(&frame.rgb);
        }
        Memory::of_views(&m, size, ref_images)
    }

    /// The memory of an episode's [`MemorySpec`] with its views already
    /// rendered (`ref_images`: `[J, H, W, 3]` at `size`, the views at
    /// `spec.view_poses`), e.g. given back by an environment.
    pub fn of_views(m: &MemorySpec, size: ImageSize, ref_images: Vec<u8>) -> Memory {
        let codes = |a: &[Action]| a.iter().map(|a| a.code()).collect::<Vec<u8>>();
        Memory {
            size,
            ref_images,
            ref_poses: m.ref_poses.iter().map(pose_f32).collect(),
            ref_actions: codes(&m.ref_actions),
            path_actions: codes(&m.path_actions),
            path_poses: m.path_poses.iter().map(pose_f32).collect(),
            homing: m.homing,
            walk_start: pose_f32(&m.walk_start),
        }
    }

    /// Number of reference steps J.
    pub fn len(&self) -> usize {
        self.ref_actions.len()
    }

    /// Whether the memory is empty.
    pub fn is_empty(&self) -> bool {
        self.ref_actions.is_empty()
    }
}

/// Everything available when an episode starts.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeContext<'a> {
    /// The episode (reference actions and poses, start, goal, variants,
    /// noise).
    pub episode: &'a Episode,
    /// The scene.
    pub scene: &'a Scene,
    /// The demonstration world: a policy may render extra views of the
    /// demonstration along the reference poses (e.g. the denser, higher
    /// resolution views of the 3D reconstruction baseline).
    pub demo: WorldView<'a>,
    /// The execution world (privileged: for the expert, and for virtual
    /// execution by visual servoing).
    pub exec: WorldView<'a>,
    /// The expert's cost-to-go towards the episode's goal in the execution
    /// world (privileged: for the expert and the data pipeline's labels).
    pub exec_field: &'a CostField,
    /// The observation camera.
    pub camera: &'a Camera,
    /// The memory at the observation camera.
    pub memory: &'a Memory,
}

/// One step as a policy sees it.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    /// Step index.
    pub t: usize,
    /// The current first-person view at the observation camera.
    pub image: &'a Frame,
    /// Privileged simulator state (true pose, collision flag). Learned
    /// policies never read it; see each policy's documentation.
    pub state: &'a SimState,
    /// The action executed before this observation (None at the first
    /// one): what the robot commanded, which may not be what this policy
    /// chose (a DAgger roll-out mixes in the expert). Not privileged.
    pub previous: Option<Action>,
}

impl Observation<'_> {
    /// The true pose (privileged).
    pub fn true_pose(&self) -> Pose {
        self.state.pose
    }
}

/// A policy failed to start an episode or to choose an action.
#[derive(Debug, thiserror::Error)]
#[error("policy {policy}: {source}")]
pub struct PolicyError {
    /// Name of the policy.
    pub policy: String,
    /// What failed.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl PolicyError {
    /// An error of `policy` from any error value.
    pub fn new(
        policy: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self {
            policy: policy.into(),
            source: source.into(),
        }
    }
}

/// A policy running one episode (holds its per-episode state).
pub trait Actor {
    /// The action at this step.
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError>;
}

/// A policy: started once per episode, then asked for one action per step.
pub trait Policy: Sync {
    /// Short name (`expert`, `open-loop`, `servoing`, `reconstruct`, `rpf`,
    /// `rpf-<variant>`).
    fn name(&self) -> String;
    /// Identity for result keys: parameters and, for learned policies, the
    /// weights' hash.
    fn key(&self) -> serde_json::Value;
    /// Identity as a behaviour policy of a dataset (part of shard keys);
    /// the same as [`Policy::key`] unless a policy keeps an older form.
    fn shard_key(&self) -> serde_json::Value {
        self.key()
    }
    /// Whether the policy can run this kind of episode (visual servoing
    /// cannot home: there are no images to servo to).
    fn supports(&self, episode: &Episode) -> bool {
        let _ = episode;
        true
    }
    /// Start an episode.
    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError>;
}

/// Why a closed-loop run stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The policy failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The simulator refused the episode.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// Run `actor` on the episode of `ctx` for its T steps: at every step the
/// view at the true pose is rendered in the execution world into `frame`,
/// the actor chooses, and the simulator executes the action with the
/// episode's noise. The first error stops the run.
pub fn run_policy(
    ctx: &EpisodeContext<'_>,
    actor: &mut dyn Actor,
    frame: &mut Frame,
) -> Result<Rollout, RunError> {
    let exec = ctx.exec;
    let mut previous = None;
    run_episode(exec.world, ctx.episode, |t, state| {
        exec.renderer.render(&state.pose, ctx.camera, frame);
        let action = actor
            .act(&Observation {
                t,
                image: frame,
                state,
                previous,
            })
            .map_err(RunError::from)?;
        previous = Some(action);
        Ok(action)
    })
}
