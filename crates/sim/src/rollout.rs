//! The simulator and the closed-loop execution of an episode.

use rpf_core::{Pose, Stream};

use crate::action::Action;
use crate::episode::Episode;
use crate::error::SimError;
use crate::expert::Expert;
use crate::noise::{NoiseModel, actuation_stream};
use crate::world::{Step, World};

/// What a policy may be told about the robot at a step. `pose` is the true
/// pose: learned policies must not read it (they see images), the expert
/// and the data pipeline do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimState {
    /// Steps taken so far.
    pub t: usize,
    /// True pose.
    pub pose: Pose,
    /// The previous step was a blocked forward move.
    pub collided: bool,
    /// Distance travelled so far (m).
    pub path_length: f64,
    /// Collisions so far.
    pub collisions: u32,
}

/// The record of an execution.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rollout {
    /// Poses visited: the start, then one per step.
    pub poses: Vec<Pose>,
    /// Actions executed.
    pub actions: Vec<Action>,
    /// Per step: the action was a blocked forward move.
    pub collisions: Vec<bool>,
    /// Distance travelled (m): the sum of the translations actually made.
    pub path_length: f64,
}

impl Rollout {
    /// The last pose.
    pub fn final_pose(&self) -> Pose {
        *self.poses.last().unwrap_or(&Pose::default())
    }

    /// Number of blocked forward moves.
    pub fn collision_count(&self) -> u32 {
        self.collisions.iter().filter(|&&c| c).count() as u32
    }
}

/// A robot stepping through one world with actuation noise. Step `t` draws
/// its noise from [`actuation_stream`]`(noise_seed, t)`, so a run replays
/// exactly from the same start, actions and seed.
#[derive(Clone, Debug)]
pub struct Simulator<'a> {
    world: &'a World,
    run: Detached,
}

impl<'a> Simulator<'a> {
    /// A robot at `start`.
    pub fn new(world: &'a World, start: Pose, noise: NoiseModel, noise_seed: u64) -> Self {
        Simulator {
            world,
            run: Detached {
                noise,
                noise_seed,
                state: SimState {
                    t: 0,
                    pose: start,
                    collided: false,
                    path_length: 0.0,
                    collisions: 0,
                },
                rollout: Rollout {
                    poses: vec![start],
                    actions: Vec::new(),
                    collisions: Vec::new(),
                    path_length: 0.0,
                },
            },
        }
    }

    /// A robot at an episode's start in its execution world, with its noise
    /// factor and seed. Fails if `world` is not the episode's execution
    /// world.
    pub fn for_episode(world: &'a World, episode: &Episode) -> Result<Self, SimError> {
        episode.check_world(world, episode.exec_r)?;
        let noise = NoiseModel::new(episode.noise)?;
        Ok(Simulator::new(
            world,
            episode.start,
            noise,
            episode.noise_seed,
        ))
    }

    /// Current state.
    pub fn state(&self) -> &SimState {
        &self.run.state
    }

    /// Execute one action.
    pub fn step(&mut self, action: Action) -> Step {
        self.run.step(self.world, action)
    }

    /// The record so far.
    pub fn rollout(&self) -> &Rollout {
        &self.run.rollout
    }

    /// End the run and return its record.
    pub fn finish(self) -> Rollout {
        self.run.rollout
    }

    /// The run without its world, to be stepped on later (for a caller
    /// that keeps a run between calls and cannot hold the world's borrow,
    /// such as an environment object).
    pub fn detach(self) -> Detached {
        self.run
    }
}

/// A run of [`Simulator`] apart from its world: its noise, seed, state and
/// record. Stepped in the world it was detached from, it goes on exactly
/// as the simulator would have.
#[derive(Clone, Debug, PartialEq)]
pub struct Detached {
    noise: NoiseModel,
    noise_seed: u64,
    state: SimState,
    rollout: Rollout,
}

impl Detached {
    /// The simulator again, in `world`.
    pub fn attach(self, world: &World) -> Simulator<'_> {
        Simulator { world, run: self }
    }

    /// Execute one action in `world` (the world the run was detached
    /// from: another one moves the same pose through other walls).
    pub fn step(&mut self, world: &World, action: Action) -> Step {
        let mut rng: Stream = actuation_stream(self.noise_seed, self.state.t as u64);
        let step = world.step(&self.state.pose, action, &self.noise, &mut rng);
        self.state.t += 1;
        self.state.pose = step.pose;
        self.state.collided = step.collided;
        self.state.path_length += step.translation;
        self.state.collisions += u32::from(step.collided);
        self.rollout.poses.push(step.pose);
        self.rollout.actions.push(action);
        self.rollout.collisions.push(step.collided);
        self.rollout.path_length = self.state.path_length;
        step
    }

    /// Current state.
    pub fn state(&self) -> &SimState {
        &self.state
    }

    /// The record so far.
    pub fn rollout(&self) -> &Rollout {
        &self.rollout
    }
}

/// Run an episode for its T steps in its execution world, asking `policy`
/// for an action at every step; the first error stops the run. This is the
/// one closed loop of the project: [`crate::policy::run_policy`] adds the
/// rendering of each view on top of it.
pub fn run_episode<F, E>(world: &World, episode: &Episode, mut policy: F) -> Result<Rollout, E>
where
    F: FnMut(usize, &SimState) -> Result<Action, E>,
    E: From<SimError>,
{
    let mut sim = Simulator::for_episode(world, episode)?;
    for t in 0..episode.t as usize {
        let state = *sim.state();
        let a = policy(t, &state)?;
        sim.step(a);
    }
    Ok(sim.finish())
}

/// Label of the expert's tie-breaking streams.
pub const EXPERT_TIES_STREAM: &str = "rpf-sim expert ties v1";

/// The expert as a policy: a uniformly random good action (seeded), stay
/// when the goal is unreachable.
#[derive(Clone, Debug)]
pub struct ExpertPolicy<'a> {
    expert: Expert<'a>,
    rng: Stream,
}

impl<'a> ExpertPolicy<'a> {
    /// The expert of a cost field; ties broken by the stream
    /// `Stream::derive("rpf-sim expert ties v1", [seed])`.
    pub fn new(expert: Expert<'a>, seed: u64) -> Self {
        ExpertPolicy {
            expert,
            rng: Stream::derive(EXPERT_TIES_STREAM, &[seed]),
        }
    }

    /// The expert policy with its tie stream as [`ExpertPolicy::into_ties`]
    /// left it: acts on as the policy it came from would have.
    pub fn resume(expert: Expert<'a>, ties: Stream) -> Self {
        ExpertPolicy { expert, rng: ties }
    }

    /// The tie-breaking stream, where the actions so far left it.
    pub fn into_ties(self) -> Stream {
        self.rng
    }

    /// The action at a pose.
    pub fn act(&mut self, pose: &Pose) -> Action {
        let good = self.expert.good_actions(pose);
        if good.is_empty() {
            return Action::Stay;
        }
        let i = self.rng.index(good.len() as usize);
        good.nth(i).unwrap_or(Action::Stay)
    }
}
