//! Open loop: replay the memory's actions (the reference actions for
//! following, their reversal with left and right swapped for homing), then
//! stay. Uses nothing but the memory's actions.

use rpf_sim::action::Action;
use rpf_sim::policy::{Actor, EpisodeContext, Observation, Policy, PolicyError};

/// Open-loop replay of the memory's actions.
#[derive(Clone, Copy, Debug, Default)]
pub struct OpenLoop;

struct OpenLoopActor {
    actions: Vec<Action>,
}

impl Actor for OpenLoopActor {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        Ok(self.actions.get(obs.t).copied().unwrap_or(Action::Stay))
    }
}

impl Policy for OpenLoop {
    fn name(&self) -> String {
        "open-loop".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "open-loop" })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        let actions = ctx
            .memory
            .path_actions
            .iter()
            .map(|&a| Action::from_code(a))
            .collect::<Result<_, _>>()
            .map_err(|e| PolicyError::new(self.name(), e))?;
        Ok(Box::new(OpenLoopActor { actions }))
    }
}
