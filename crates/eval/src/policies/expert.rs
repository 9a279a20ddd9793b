//! The expert: a good action at the true pose in the execution world,
//! ties broken by a stream seeded from the episode's noise seed. It reads
//! the true pose and the execution world's cost-to-go: an upper bound, not
//! a competitor.

use rpf_sim::action::Action;
use rpf_sim::policy::{Actor, EpisodeContext, Observation, Policy, PolicyError};
use rpf_sim::rollout::ExpertPolicy;

/// The expert as an evaluated policy.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExpertEval;

struct ExpertActor<'a> {
    policy: ExpertPolicy<'a>,
}

impl Actor for ExpertActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        Ok(self.policy.act(&obs.true_pose()))
    }
}

impl Policy for ExpertEval {
    fn name(&self) -> String {
        "expert".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "expert" })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        let expert = ctx
            .exec
            .world
            .expert(ctx.exec_field)
            .map_err(|e| PolicyError::new(self.name(), e))?;
        Ok(Box::new(ExpertActor {
            policy: ExpertPolicy::new(expert, ctx.episode.noise_seed),
        }))
    }
}
