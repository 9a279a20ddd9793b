//! RPF and its variants as evaluated policies, from a saved model.
//!
//! The policy sees only images: the memory (reference images, actions and
//! poses relative to the reference start, or for homing the path to walk
//! and the walked start in the reference frame) and the current
//! observation. It never reads the true pose. Actions are the greedy
//! (most likely) action of the network at each step; the GRU state and the
//! pointer carry from one step to the next.

use std::path::Path;

use rpf_core::ContentHash;
use rpf_model::burn::module::Module;
use rpf_model::burn::tensor::Device;
use rpf_model::{Controller, MemoryBatch, ModelCard, PathSpec, RpfModel};
use rpf_sim::action::Action;

use crate::error::EvalError;
use crate::policy::{Actor, EpisodeContext, EvalPolicy, StepObs};

/// A trained network as a policy.
#[derive(Debug)]
pub struct RpfPolicy {
    model: RpfModel,
    card: ModelCard,
}

fn model_err(e: rpf_model::ModelError) -> EvalError {
    EvalError::Policy {
        policy: "rpf".into(),
        message: e.to_string(),
    }
}

impl RpfPolicy {
    /// Load a saved model directory (`weights.bpk` + `model.json`) on the
    /// CPU, checking its hashes.
    pub fn load(dir: &Path) -> Result<Self, EvalError> {
        let device = Device::flex();
        let card = RpfModel::read_card(dir).map_err(model_err)?;
        let model = RpfModel::load(dir, &device).map_err(model_err)?;
        Ok(Self { model, card })
    }

    /// A policy from a model in memory (e.g. during training, to validate
    /// without saving). The model is moved to a plain device (no autodiff)
    /// if it is not on one.
    pub fn from_model(model: RpfModel) -> Result<Self, EvalError> {
        let model = model.valid();
        let card = model.card().map_err(model_err)?;
        Ok(Self { model, card })
    }

    /// The model card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// Hash of the weights (part of result keys).
    pub fn weights_hash(&self) -> ContentHash {
        self.card.weights_blake3
    }
}

/// The memory of one episode as a model batch of one.
pub fn memory_batch(ctx: &EpisodeContext<'_>) -> Result<MemoryBatch, rpf_model::ModelError> {
    let m = ctx.memory;
    let j = m.ref_actions.len();
    let mut b = MemoryBatch::new(m.height, m.width, j);
    let r = b.push_reference(&m.ref_images, &m.ref_poses)?;
    b.push_path(PathSpec {
        reference: r,
        actions: &m.path_actions,
        poses: &m.path_poses,
        homing_start: m.homing.then_some(m.walk_start),
    })?;
    Ok(b)
}

struct RpfActor<'a> {
    controller: Controller<'a>,
    failed: bool,
}

impl Actor for RpfActor<'_> {
    fn act(&mut self, obs: &StepObs<'_>) -> Action {
        if self.failed {
            return Action::Stay;
        }
        match self.controller.step(&obs.image.rgb) {
            Ok(out) => Action::from_code(out.greedy_action(0)).unwrap_or(Action::Stay),
            Err(e) => {
                tracing::error!("rpf controller step failed: {e}");
                self.failed = true;
                Action::Stay
            }
        }
    }
}

impl EvalPolicy for RpfPolicy {
    fn name(&self) -> String {
        match self.card.variant.name() {
            "rpf" => "rpf".into(),
            v => format!("rpf-{v}"),
        }
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({
            "policy": "rpf",
            "variant": self.card.variant,
            "weights_blake3": self.card.weights_blake3,
        })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, EvalError> {
        let c = self.model.config();
        if (ctx.memory.height, ctx.memory.width) != (c.image_height, c.image_width) {
            return Err(EvalError::Policy {
                policy: self.name(),
                message: format!(
                    "the model takes {}x{} images but the manifest's camera gives {}x{}",
                    c.image_width, c.image_height, ctx.memory.width, ctx.memory.height
                ),
            });
        }
        let memory = memory_batch(ctx).map_err(model_err)?;
        let controller = self.model.controller(&memory).map_err(model_err)?;
        Ok(Box::new(RpfActor {
            controller,
            failed: false,
        }))
    }
}
