//! Behaviour policies: what drives the robot while the expert labels.
//!
//! Round 0 is the expert with random actions injected at a configurable
//! rate (so the data shows recovery from drift). Later rounds (DAgger) hand
//! in a learned policy through [`LearnedPolicy`], mixed with the expert by a
//! probability beta; its identity (e.g. the checkpoint's hash) becomes part
//! of every shard key. datagen never depends on the model: the trait is
//! implemented where the model lives.

use rpf_scenes::Frame;
use rpf_sim::action::{Action, ActionMask};
use rpf_sim::episode::Episode;

use crate::shard::EpisodeRecord;

/// What a learned policy sees at one step. `observation` is the only view
/// of the world it may use; the true pose stays with the simulator.
#[derive(Debug)]
pub struct StepInput<'a> {
    /// Step index.
    pub t: usize,
    /// The current first-person view.
    pub observation: &'a Frame,
}

/// One episode of a learned policy (holds its recurrent state).
pub trait EpisodeActor {
    /// The action at this step. Called at every step of the roll-out, also
    /// when the expert or a random action is executed instead (so that a
    /// recurrent policy sees every observation).
    fn act(&mut self, input: &StepInput<'_>) -> Action;
}

/// A learned behaviour policy, e.g. a trained checkpoint.
pub trait LearnedPolicy: Sync {
    /// Identity of the policy (e.g. `{"checkpoint": "<blake3>"}`), part of
    /// the shard keys.
    fn key(&self) -> serde_json::Value;
    /// Start an episode given its memory: `memory` holds the reference and
    /// path fields of the record that is being made (roll-out fields are
    /// still empty).
    fn begin<'a>(&'a self, episode: &Episode, memory: &EpisodeRecord)
    -> Box<dyn EpisodeActor + 'a>;
}

/// The behaviour of a datagen run.
#[derive(Clone, Copy)]
pub struct Behaviour<'a> {
    /// Learned policy for DAgger rounds (None: the expert drives).
    pub learned: Option<&'a dyn LearnedPolicy>,
    /// Probability that the expert acts at a step when a learned policy is
    /// given.
    pub beta: f64,
    /// Probability of a random action (left, right or forward) at a step.
    pub random_action_rate: f64,
}

impl std::fmt::Debug for Behaviour<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Behaviour")
            .field("learned", &self.learned.map(|l| l.key()))
            .field("beta", &self.beta)
            .field("random_action_rate", &self.random_action_rate)
            .finish()
    }
}

impl Behaviour<'_> {
    /// Identity for shard keys.
    pub fn key(&self) -> serde_json::Value {
        match self.learned {
            None => {
                serde_json::json!({ "policy": "expert", "random_action_rate": self.random_action_rate })
            }
            Some(l) => serde_json::json!({
                "policy": l.key(),
                "beta": self.beta,
                "random_action_rate": self.random_action_rate,
            }),
        }
    }
}

/// Pick uniformly among the set bits of a mask (`u` in [0, 1)).
pub fn pick(mask: ActionMask, u: f64) -> Option<Action> {
    let n = mask.len() as usize;
    if n == 0 {
        return None;
    }
    mask.nth(((u * n as f64) as usize).min(n - 1))
}
