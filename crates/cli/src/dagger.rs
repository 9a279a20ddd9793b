//! A trained checkpoint as datagen's behaviour policy (DAgger rounds).
//!
//! datagen and the model never depend on each other: datagen defines the
//! [`LearnedPolicy`] interface, this adapter implements it with a saved
//! model. Its identity (the weights' blake3 and the variant) enters the
//! shard keys through `Behaviour::key`, with beta.

use std::path::Path;

use anyhow::{Context, Result, bail};
use rpf_datagen::policy::{EpisodeActor, LearnedPolicy, StepInput};
use rpf_datagen::shard::EpisodeRecord;
use rpf_model::burn::tensor::Device;
use rpf_model::{Controller, MemoryBatch, ModelCard, PathSpec, RpfModel};
use rpf_sim::action::Action;
use rpf_sim::episode::Episode;

/// A saved model driving datagen roll-outs (greedy actions).
#[derive(Debug)]
pub struct CheckpointPolicy {
    model: RpfModel,
    card: ModelCard,
}

impl CheckpointPolicy {
    /// Load a saved model directory (e.g. `RUN_DIR/model`) on the CPU.
    pub fn load(dir: &Path) -> Result<Self> {
        let card = RpfModel::read_card(dir)
            .with_context(|| format!("reading model card in {}", dir.display()))?;
        let model = RpfModel::load(dir, &Device::flex())
            .with_context(|| format!("loading model {}", dir.display()))?;
        Ok(Self { model, card })
    }

    /// Check that the model takes the camera's images.
    pub fn check_resolution(&self, width: u32, height: u32) -> Result<()> {
        let [h, w] = self.card.resolution;
        if (h, w) != (height as usize, width as usize) {
            bail!(
                "the policy checkpoint takes {w}x{h} images but the datagen camera gives {width}x{height}"
            );
        }
        Ok(())
    }
}

fn memory(rec: &EpisodeRecord) -> Result<MemoryBatch, rpf_model::ModelError> {
    let mut m = MemoryBatch::new(
        usize::from(rec.height),
        usize::from(rec.width),
        rec.ref_len(),
    );
    let r = m.push_reference(&rec.ref_images, &rec.ref_poses)?;
    m.push_path(PathSpec {
        reference: r,
        actions: &rec.path_actions,
        poses: &rec.path_poses,
        homing_start: rec.homing.then_some(rec.walk_start),
    })?;
    Ok(m)
}

struct Actor<'a> {
    controller: Option<Controller<'a>>,
}

impl EpisodeActor for Actor<'_> {
    fn act(&mut self, input: &StepInput<'_>) -> Action {
        let Some(c) = self.controller.as_mut() else {
            return Action::Stay;
        };
        match c.step(&input.observation.rgb) {
            Ok(out) => Action::from_code(out.greedy_action(0)).unwrap_or(Action::Stay),
            Err(e) => {
                tracing::error!("policy checkpoint step failed: {e}");
                self.controller = None;
                Action::Stay
            }
        }
    }
}

impl LearnedPolicy for CheckpointPolicy {
    fn key(&self) -> serde_json::Value {
        serde_json::json!({
            "checkpoint": self.card.weights_blake3,
            "variant": self.card.variant,
        })
    }

    fn begin<'a>(&'a self, _episode: &Episode, rec: &EpisodeRecord) -> Box<dyn EpisodeActor + 'a> {
        let controller = memory(rec)
            .and_then(|m| self.model.controller(&m))
            .map_err(|e| tracing::error!("policy checkpoint cannot start an episode: {e}"))
            .ok();
        Box::new(Actor { controller })
    }
}
