//! The interface every evaluated policy implements.
//!
//! A policy is started once per episode with an [`EpisodeContext`] and then
//! asked for one action per step. Learned policies and the 3D
//! reconstruction baseline see only images (the memory's and the current
//! observation); the expert (an upper bound) and visual servoing (as in the
//! paper, it executes candidate actions virtually and advances its target
//! by ground-truth proximity) also read the true pose. Each policy
//! documents which privileged information it uses.

use rpf_core::Pose;
use rpf_scenes::{Camera, Frame, Renderer, Scene};
use rpf_sim::action::Action;
use rpf_sim::episode::Episode;
use rpf_sim::expert::CostField;
use rpf_sim::rollout::SimState;
use rpf_sim::world::World;

use crate::error::EvalError;

/// A world variant with its renderer.
#[derive(Debug)]
pub struct WorldView<'a> {
    /// Navigation grid, lattice and dynamics.
    pub world: &'a World,
    /// Renderer of the same variant.
    pub renderer: &'a Renderer,
}

/// The memory a policy is given: the demonstration as the paper's policies
/// see it, rendered at the observation camera.
#[derive(Clone, Debug)]
pub struct Memory {
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// `[J, H, W, 3]` reference images (the view at reference pose j, before
    /// action j), in the demonstration world.
    pub ref_images: Vec<u8>,
    /// Pose of reference image j relative to the reference start.
    pub ref_poses: Vec<[f32; 3]>,
    /// Reference actions.
    pub ref_actions: Vec<u8>,
    /// Actions of the path to walk (homing: reversed, left/right swapped).
    pub path_actions: Vec<u8>,
    /// Poses of the path to walk relative to the walked start.
    pub path_poses: Vec<[f32; 3]>,
    /// The memory's viewpoints differ from the walked path.
    pub homing: bool,
    /// The walked start in the reference start frame.
    pub walk_start: [f32; 3],
}

/// Everything available when an episode starts.
#[derive(Debug)]
pub struct EpisodeContext<'a> {
    /// The frozen episode (reference actions and poses, start, goal,
    /// variants, noise).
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
    /// world (privileged: for the expert only).
    pub exec_field: &'a CostField,
    /// The observation camera.
    pub camera: &'a Camera,
    /// The memory at the observation camera.
    pub memory: &'a Memory,
}

/// One step as a policy sees it.
#[derive(Debug)]
pub struct StepObs<'a> {
    /// Step index.
    pub t: usize,
    /// The current first-person view at the observation camera.
    pub image: &'a Frame,
    /// Privileged simulator state (true pose, collision flag). Learned
    /// policies never read it; see each policy's documentation.
    pub state: &'a SimState,
}

impl StepObs<'_> {
    /// The true pose (privileged).
    pub fn true_pose(&self) -> Pose {
        self.state.pose
    }
}

/// A policy running one episode.
pub trait Actor {
    /// The action at this step.
    fn act(&mut self, obs: &StepObs<'_>) -> Action;
}

/// A policy that can be evaluated.
pub trait EvalPolicy: Sync {
    /// Short name (`expert`, `open-loop`, `servoing`, `reconstruct`, `rpf`, ...).
    fn name(&self) -> String;
    /// Identity for result keys: parameters and, for learned policies, the
    /// checkpoint's hash.
    fn key(&self) -> serde_json::Value;
    /// Whether the policy can run this kind of episode (visual servoing
    /// cannot home: there are no images to servo to).
    fn supports(&self, episode: &Episode) -> bool {
        let _ = episode;
        true
    }
    /// Start an episode.
    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, EvalError>;
}
