//! The simple policies: the expert (an upper bound) and open loop.

use rpf_sim::action::Action;
use rpf_sim::expert::Expert;
use rpf_sim::rollout::ExpertPolicy;

use crate::error::EvalError;
use crate::policy::{Actor, EpisodeContext, EvalPolicy, StepObs};

/// The expert: a good action at the true pose in the execution world,
/// ties broken by a stream seeded from the episode's noise seed. It reads
/// the true pose and the execution world's cost-to-go: an upper bound, not
/// a competitor.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExpertEval;

struct ExpertActor<'a> {
    policy: ExpertPolicy<'a>,
}

impl Actor for ExpertActor<'_> {
    fn act(&mut self, obs: &StepObs<'_>) -> Action {
        self.policy.act(&obs.true_pose())
    }
}

impl EvalPolicy for ExpertEval {
    fn name(&self) -> String {
        "expert".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "expert" })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, EvalError> {
        let expert: Expert<'a> = ctx.exec.world.expert(ctx.exec_field)?;
        Ok(Box::new(ExpertActor {
            policy: ExpertPolicy::new(expert, ctx.episode.noise_seed),
        }))
    }
}

/// Open loop: replay the memory's actions (the reference actions for
/// following, their reversal with left and right swapped for homing), then
/// stay. Uses nothing but the memory's actions.
#[derive(Clone, Copy, Debug, Default)]
pub struct OpenLoop;

struct OpenLoopActor {
    actions: Vec<u8>,
}

impl Actor for OpenLoopActor {
    fn act(&mut self, obs: &StepObs<'_>) -> Action {
        self.actions
            .get(obs.t)
            .and_then(|&a| Action::from_code(a).ok())
            .unwrap_or(Action::Stay)
    }
}

impl EvalPolicy for OpenLoop {
    fn name(&self) -> String {
        "open-loop".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "open-loop" })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, EvalError> {
        Ok(Box::new(OpenLoopActor {
            actions: ctx.memory.path_actions.clone(),
        }))
    }
}
