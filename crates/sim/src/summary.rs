//! What `rpf scenes episode` prints about a sampled episode: the episode,
//! what its memory holds (without images) and the expert's view of it.

use rpf_core::Pose;
use serde::Serialize;

use crate::action::Action;
use crate::episode::Episode;
use crate::error::SimError;
use crate::expert::{CostField, GOAL_RADIUS};
use crate::world::World;

/// An episode with derived values, serialised as JSON.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeSummary<'a> {
    /// The episode.
    #[serde(flatten)]
    pub episode: &'a Episode,
    /// The memory's actions and image poses.
    pub memory: MemoryOutline,
    /// The expert's view of the start.
    pub expert: ExpertSummary,
}

/// A memory without its images.
#[derive(Clone, Debug, Serialize)]
pub struct MemoryOutline {
    /// Actions given to the agent (reversed and mirrored for homing).
    pub actions: Vec<Action>,
    /// World poses of the memory's images (the forward-walk views
    /// p_0..p_{J-1}, for homing too).
    pub view_poses: Vec<Pose>,
}

/// The expert's view of an episode's start.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ExpertSummary {
    /// Expert value (actions) of the start in the execution world.
    pub cost_to_go: u32,
    /// Geodesic distance (m) start -> goal in the execution world.
    pub geodesic_distance: f64,
    /// Radius (m) of the expert's goal region.
    pub goal_radius: f64,
}

impl<'a> EpisodeSummary<'a> {
    /// The summary of `episode` in its execution world `exec`, whose
    /// cost-to-go towards the goal is `field`.
    pub fn of(episode: &'a Episode, exec: &World, field: &CostField) -> Result<Self, SimError> {
        let start = episode.start;
        let goal = (episode.goal.x, episode.goal.y);
        let unreachable = || SimError::Unreachable {
            x: start.x,
            y: start.y,
            gx: goal.0,
            gy: goal.1,
            scene: exec.scene_id.clone(),
            r: exec.r,
        };
        let cost_to_go = exec.expert(field)?.value(&start).ok_or_else(unreachable)?;
        let geodesic_distance = exec
            .geodesic_field(goal)?
            .distance(exec, start.x, start.y)
            .ok_or_else(unreachable)?;
        Ok(EpisodeSummary {
            episode,
            memory: MemoryOutline {
                actions: episode.memory_actions(),
                view_poses: episode.memory_spec().view_poses,
            },
            expert: ExpertSummary {
                cost_to_go,
                geodesic_distance,
                goal_radius: GOAL_RADIUS,
            },
        })
    }
}
