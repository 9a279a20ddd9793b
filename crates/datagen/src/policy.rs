//! Behaviour policies: what drives the robot while the expert labels.
//!
//! Round 0 is the expert with random actions injected at a configurable
//! rate (so the data shows recovery from drift). Later rounds (DAgger) hand
//! in a learned policy, any [`Policy`] of the policy layer (in practice the
//! RPF adapter of `rpf-eval`), mixed with the expert by a probability beta;
//! its identity ([`Policy::shard_key`]: the weights' hash) becomes part of
//! every shard key. datagen never depends on the model: it sees the policy
//! only through the trait.

use rpf_core::Stream;
use rpf_sim::action::{Action, ActionMask};
use rpf_sim::expert::Expert;
use rpf_sim::policy::{Actor, Observation, Policy, PolicyError};

/// The behaviour of a datagen run.
#[derive(Clone, Copy)]
pub struct Behaviour<'a> {
    /// Learned policy for DAgger rounds (None: the expert drives).
    pub learned: Option<&'a dyn Policy>,
    /// Probability that the expert acts at a step when a learned policy is
    /// given.
    pub beta: f64,
    /// Probability of a random action (left, right or forward) at a step.
    pub random_action_rate: f64,
}

impl std::fmt::Debug for Behaviour<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Behaviour")
            .field("learned", &self.learned.map(|l| l.shard_key()))
            .field("beta", &self.beta)
            .field("random_action_rate", &self.random_action_rate)
            .finish()
    }
}

impl<'a> Behaviour<'a> {
    /// The expert with random actions injected at `random_action_rate`
    /// (round 0).
    pub fn expert(random_action_rate: f64) -> Self {
        Behaviour {
            learned: None,
            beta: 1.0,
            random_action_rate,
        }
    }

    /// `learned` mixed with the expert by `beta` (a DAgger round), or the
    /// expert alone when there is no learned policy.
    pub fn mixed(learned: Option<&'a dyn Policy>, beta: f64, random_action_rate: f64) -> Self {
        match learned {
            None => Behaviour::expert(random_action_rate),
            Some(l) => Behaviour {
                learned: Some(l),
                beta,
                random_action_rate,
            },
        }
    }

    /// Identity for shard keys.
    pub fn key(&self) -> serde_json::Value {
        match self.learned {
            None => {
                serde_json::json!({ "policy": "expert", "random_action_rate": self.random_action_rate })
            }
            Some(l) => serde_json::json!({
                "policy": l.shard_key(),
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

/// The actor that drives a datagen roll-out: at every step it labels the
/// true pose with the expert's good actions and records the observation,
/// then executes a random action (with probability `random_action_rate`),
/// the learned policy's (with probability 1 - beta, when there is one) or a
/// good action. The learned actor sees every observation, whoever acts, so
/// that its recurrent state follows the whole roll-out.
pub(crate) struct BehaviourActor<'a> {
    pub(crate) expert: Expert<'a>,
    pub(crate) learned: Option<Box<dyn Actor + 'a>>,
    pub(crate) beta: f64,
    pub(crate) random_action_rate: f64,
    /// The stay region (goal position, radius), when the config sets one.
    pub(crate) stay: Option<((f64, f64), f64)>,
    /// Per-episode stream of mixing, random injection and tie-breaks.
    pub(crate) rng: Stream,
    /// Observations so far, `[t, H, W, 3]`.
    pub(crate) obs_images: Vec<u8>,
    /// Good-action masks so far.
    pub(crate) good: Vec<u8>,
}

impl Actor for BehaviourActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        self.obs_images.extend_from_slice(&obs.image.rgb);
        let pose = obs.true_pose();
        let good = match self.stay {
            Some(((gx, gy), r)) if (pose.x - gx).hypot(pose.y - gy) <= r => {
                ActionMask::only(Action::Stay)
            }
            _ => self.expert.good_actions(&pose),
        };
        // Fixed draw order per step: mixing, random injection, tie-break.
        let u_mix = self.rng.uniform();
        let u_random = self.rng.uniform();
        let u_pick = self.rng.uniform();
        let learned = match self.learned.as_mut() {
            Some(a) => Some(a.act(obs)?),
            None => None,
        };
        let action = if u_random < self.random_action_rate {
            [Action::Left, Action::Right, Action::Forward][((u_pick * 3.0) as usize).min(2)]
        } else {
            match learned {
                Some(a) if u_mix >= self.beta => a,
                _ => pick(good, u_pick).unwrap_or(Action::Stay),
            }
        };
        self.good.push(good.0);
        Ok(action)
    }
}
