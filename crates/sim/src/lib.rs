//! Robot simulation for rpf (docs/DESIGN.md, sections 3 and 4):
//!
//! - [`action`]: the four macro-actions (stay, left 30 deg, right 30 deg,
//!   forward 0.40 m) and 4-bit action masks;
//! - [`noise`]: the truncated-normal actuation noise with factor n and its
//!   per-step random streams;
//! - [`world`]: a world variant of a scene ([`World`]: navigation grid +
//!   expert lattice, built once and shared) and the robot's motion in it,
//!   with collisions;
//! - [`lattice`] and [`expert`]: the (cell, heading) lattice, reverse
//!   breadth-first cost-to-go to a goal region ([`CostField`]) and good
//!   actions at continuous poses ([`Expert`]);
//! - [`geodesic`]: geodesic distance fields for the metrics;
//! - [`episode`]: reference paths, following and homing tasks, clearance
//!   buckets and the serde [`Episode`] frozen in manifests;
//! - [`rollout`]: the simulator ([`Simulator`]), the one closed loop
//!   ([`run_episode`]) and the expert's action choice ([`ExpertPolicy`]);
//! - [`policy`]: the policy layer: [`Memory`], [`EpisodeContext`],
//!   [`Observation`], the [`Policy`] and [`Actor`] traits and the rendering
//!   closed loop [`run_policy`] that evaluation, datagen and tests share;
//! - [`metrics`]: success, SPL, normalised distance, and aggregation with
//!   seeded bootstrap intervals.
//!
//! A typical use:
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use rpf_sim::{EpisodeConfig, Sampler, Task, World, run_episode, ExpertPolicy};
//! let files = rpf_scenes::house::generate_house(rpf_scenes::Split::Train, 0)?;
//! let scene = rpf_scenes::format::load_from(&files)?;
//! let world = World::build(&scene, 0.5); // demonstration = execution world
//! let mut sampler = Sampler::new(&world, &world, EpisodeConfig::base(Task::Follow))?;
//! let (episode, _) = sampler.sample(7)?;
//! let mut expert = ExpertPolicy::new(world.expert(sampler.exec_field())?, episode.seed);
//! let rollout = run_episode(&world, &episode, |_, s| {
//!     Ok::<_, rpf_sim::SimError>(expert.act(&s.pose))
//! })?;
//! let geo = world.geodesic_field((episode.goal.x, episode.goal.y))?;
//! let m = rpf_sim::EpisodeMetrics::of_rollout(&world, &geo, &episode.start, &rollout)?;
//! # let _ = m; Ok(()) }
//! ```

pub mod action;
pub mod bench;
pub mod episode;
pub mod error;
pub mod expert;
pub mod geodesic;
pub mod lattice;
pub mod metrics;
pub mod noise;
pub mod policy;
pub mod rollout;
pub mod summary;
pub mod world;

pub use action::{Action, ActionMask, STEP, TURN};
pub use episode::{
    ClearanceBucket, Episode, EpisodeConfig, Reference, SampleStats, Sampler, SamplerParts, Task,
    default_steps, homing_actions, homing_poses,
};
pub use error::SimError;
pub use expert::{CostField, Expert, GOAL_RADIUS, LatticeState, UNREACHABLE};
pub use geodesic::GeodesicField;
pub use lattice::{HEADINGS, Lattice, heading_angle, heading_index};
pub use metrics::{Aggregate, BootstrapConfig, EpisodeMetrics, Estimate, aggregate};
pub use noise::{Actuation, NoiseModel, actuation_stream};
pub use policy::{
    Actor, EpisodeContext, Memory, Observation, Policy, PolicyError, RunError, WorldView,
    run_policy,
};
pub use rollout::{Detached, ExpertPolicy, Rollout, SimState, Simulator, run_episode};
pub use world::{Step, World};
