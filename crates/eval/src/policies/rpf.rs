//! RPF and its variants as a policy, from a saved model: the one adapter
//! between the network and the policy layer, used by evaluation, by
//! training's closed-loop validation and by datagen's DAgger roll-outs.
//!
//! The policy sees only images: the memory (reference images, actions and
//! poses relative to the reference start, or for homing the path to walk
//! and the walked start in the reference frame) and the current
//! observation. It never reads the true pose. Actions are the greedy (most
//! likely) action of the network at each step, unless a [`StopRule`] says
//! when to stay; the GRU state and the pointer carry from one step to the
//! next. A failing network step is an error that stops the run.

use std::path::Path;

use rpf_core::{ContentHash, ImageSize};
use rpf_model::burn::module::Module;
use rpf_model::burn::tensor::Device;
use rpf_model::{Controller, MemoryBatch, MemoryPoses, ModelCard, PathSpec, RpfModel};
use rpf_sim::action::Action;
use rpf_sim::policy::{Actor, EpisodeContext, Memory, Observation, Policy, PolicyError};

use crate::error::EvalError;

/// A trained network as a policy.
#[derive(Debug)]
pub struct RpfPolicy {
    model: RpfModel,
    card: ModelCard,
    stop: StopRule,
}

/// How the policy decides to stay, from the network's own action
/// probabilities (never from the pose). The default is the greedy action
/// and no latch: the policy of every result made before the rule existed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StopRule {
    /// Stay whenever the probability of stay is at least this (in (0, 1]),
    /// not only when stay is the most likely action. The expert labels stay
    /// good only close to the goal, so a network rarely makes stay its most
    /// likely action even where it gives it much weight.
    pub threshold: Option<f32>,
    /// Stay only where the probability of stay is at least this (in
    /// (0, 1]); where stay is the most likely action but less sure, take
    /// the most likely move instead. A stay is nearly always final (the view
    /// does not change), so an unsure stay short of the goal is an episode
    /// lost; this makes the policy walk on until it is sure.
    pub confidence: Option<f32>,
    /// Stay is a stop: once the policy has stayed it stays to the end of
    /// the episode (the network is not stepped any more).
    pub latch: bool,
}

impl StopRule {
    /// Check the threshold and the confidence, naming the problem.
    pub fn validate(&self) -> Result<(), String> {
        let in_range = |p: f32| p > 0.0 && p <= 1.0;
        match (self.threshold, self.confidence) {
            (Some(t), _) if !in_range(t) => Err(format!("stop threshold {t} is not in (0, 1]")),
            (_, Some(c)) if !in_range(c) => Err(format!("stop confidence {c} is not in (0, 1]")),
            (Some(t), Some(c)) if c > t => Err(format!(
                "stop confidence {c} is above the stop threshold {t}: stay would be both \
                 required and refused between them"
            )),
            _ => Ok(()),
        }
    }

    /// The action code at one step from the network's probabilities `p`
    /// (stay first) and its greedy action.
    fn choose(&self, p: &[f32], greedy: u8) -> u8 {
        let stay = Action::Stay.code();
        match (self.threshold, self.confidence) {
            (Some(t), _) if p[0] >= t => stay,
            (_, Some(c)) if greedy == stay && p[0] < c => most_likely_move(p),
            _ => greedy,
        }
    }
}

/// The most likely action other than stay (the first of equals).
fn most_likely_move(p: &[f32]) -> u8 {
    let mut best = 1;
    for (i, &q) in p.iter().enumerate().skip(2) {
        if q > p[best] {
            best = i;
        }
    }
    u8::try_from(best).expect("four actions")
}

impl RpfPolicy {
    /// Load a saved model directory (`weights.bpk` + `model.json`) on the
    /// CPU, checking its hashes.
    pub fn load(dir: &Path) -> Result<Self, EvalError> {
        let device = Device::flex();
        let model_err = |source| EvalError::Model {
            path: dir.to_path_buf(),
            source: Box::new(source),
        };
        let card = RpfModel::read_card(dir).map_err(model_err)?;
        let model = RpfModel::load(dir, &device).map_err(model_err)?;
        Ok(Self {
            model,
            card,
            stop: StopRule::default(),
        })
    }

    /// A policy from a model in memory (e.g. during training, to validate
    /// without saving). The model is moved to a plain device (no autodiff)
    /// if it is not on one.
    pub fn from_model(model: RpfModel) -> Result<Self, rpf_model::ModelError> {
        let model = model.valid();
        let card = model.card()?;
        Ok(Self {
            model,
            card,
            stop: StopRule::default(),
        })
    }

    /// The same network with another stop rule (part of the policy's keys
    /// when it is not the default).
    pub fn with_stop_rule(mut self, stop: StopRule) -> Result<Self, EvalError> {
        stop.validate().map_err(|message| EvalError::Options {
            policy: "rpf",
            message,
        })?;
        self.stop = stop;
        Ok(self)
    }

    /// The stop rule.
    pub fn stop_rule(&self) -> StopRule {
        self.stop
    }

    /// The model card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// Hash of the weights (part of result keys).
    pub fn weights_hash(&self) -> ContentHash {
        self.card.weights_blake3
    }

    /// The size of the images the model takes.
    pub fn image_size(&self) -> ImageSize {
        let [h, w] = self.card.resolution;
        ImageSize::new(w as u32, h as u32)
    }

    /// A key with the model options that change behaviour for the same
    /// weights (only when set, so older keys stay as they were).
    fn with_options(&self, mut key: serde_json::Value) -> serde_json::Value {
        if self.model.config().clamp_pointer {
            key["clamp_pointer"] = serde_json::Value::Bool(true);
        }
        if self.model.config().memory_poses != MemoryPoses::Start {
            key["memory_poses"] = serde_json::json!(self.model.config().memory_poses);
        }
        if let Some(t) = self.stop.threshold {
            key["stop_threshold"] = serde_json::json!(t);
        }
        if let Some(c) = self.stop.confidence {
            key["stop_confidence"] = serde_json::json!(c);
        }
        if self.stop.latch {
            key["stop_latch"] = serde_json::Value::Bool(true);
        }
        key
    }

    fn error(&self, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> PolicyError {
        PolicyError::new(self.name(), e)
    }
}

/// The memory of one episode as a model batch of one.
pub fn memory_batch(m: &Memory) -> Result<MemoryBatch, rpf_model::ModelError> {
    let mut b = MemoryBatch::new(m.size.h(), m.size.w(), m.len());
    let r = b.push_reference(&m.ref_images, &m.ref_poses)?;
    b.push_path(PathSpec {
        reference: r,
        actions: &m.path_actions,
        poses: &m.path_poses,
        homing_start: m.homing.then_some(m.walk_start),
    })?;
    Ok(b)
}

/// One episode of the policy: the network with the episode's memory
/// encoded, and the GRU state and pointer it carries from step to step.
/// [`Policy::begin`] gives one that borrows the policy's network;
/// [`RpfPolicy::episode`] one that owns it (for a caller that keeps it
/// across calls, such as the Python package).
#[derive(Debug)]
pub struct RpfActor<'a> {
    controller: Controller<'a>,
    stop: StopRule,
    name: String,
    /// The policy has stopped (a latching stop rule and a stay taken).
    stopped: bool,
}

impl RpfActor<'_> {
    /// The action at the current view (`image`, RGB u8 H x W x 3) after
    /// `previous`, the action executed before it (None at the first step).
    pub fn act_on(
        &mut self,
        image: &[u8],
        previous: Option<Action>,
    ) -> Result<Action, PolicyError> {
        if self.stopped {
            return Ok(Action::Stay);
        }
        let fail = |e: rpf_model::ModelError| PolicyError::new(self.name.clone(), e);
        let previous = previous.map(|a| [a.code()]);
        let out = self
            .controller
            .step(image, previous.as_ref().map(|p| &p[..]))
            .map_err(fail)?;
        let code = self
            .stop
            .choose(&out.probabilities[..4], out.greedy_action(0));
        let action = Action::from_code(code).map_err(|e| PolicyError::new(self.name.clone(), e))?;
        self.stopped = self.stop.latch && action == Action::Stay;
        Ok(action)
    }
}

impl Actor for RpfActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        self.act_on(&obs.image.rgb, obs.previous)
    }
}

impl RpfPolicy {
    /// An episode of the policy on `memory` that owns a clone of the
    /// network (the weights are shared, not copied).
    pub fn episode(&self, memory: &Memory) -> Result<RpfActor<'static>, PolicyError> {
        self.image_size()
            .expect("the model", memory.size)
            .map_err(|e| self.error(e))?;
        let batch = memory_batch(memory).map_err(|e| self.error(e))?;
        let controller = self
            .model
            .clone()
            .into_controller(&batch)
            .map_err(|e| self.error(e))?;
        Ok(RpfActor {
            controller,
            stop: self.stop,
            name: self.name(),
            stopped: false,
        })
    }
}

impl Policy for RpfPolicy {
    fn name(&self) -> String {
        match self.card.variant.name() {
            "rpf" => "rpf".into(),
            v => format!("rpf-{v}"),
        }
    }

    fn key(&self) -> serde_json::Value {
        self.with_options(serde_json::json!({
            "policy": "rpf",
            "variant": self.card.variant,
            "weights_blake3": self.card.weights_blake3,
        }))
    }

    /// The form DAgger datasets were keyed with since their first round.
    fn shard_key(&self) -> serde_json::Value {
        self.with_options(serde_json::json!({
            "checkpoint": self.card.weights_blake3,
            "variant": self.card.variant,
        }))
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        self.image_size()
            .expect("the model", ctx.memory.size)
            .map_err(|e| self.error(e))?;
        let memory = memory_batch(ctx.memory).map_err(|e| self.error(e))?;
        let controller = self.model.controller(&memory).map_err(|e| self.error(e))?;
        Ok(Box::new(RpfActor {
            controller,
            stop: self.stop,
            name: self.name(),
            stopped: false,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stop_rule_chooses_from_the_probabilities() {
        let p = [0.4, 0.1, 0.35, 0.15];
        let greedy = 0;
        let rule = |threshold, confidence| StopRule {
            threshold,
            confidence,
            latch: false,
        };
        assert_eq!(rule(None, None).choose(&p, greedy), 0);
        // Unsure stays become the most likely move (right here).
        assert_eq!(rule(None, Some(0.5)).choose(&p, greedy), 2);
        assert_eq!(rule(None, Some(0.4)).choose(&p, greedy), 0);
        // A threshold still forces a stay where stay is not the greedy action.
        let q = [0.3, 0.1, 0.2, 0.4];
        assert_eq!(rule(Some(0.3), Some(0.25)).choose(&q, 3), 0);
        assert_eq!(rule(None, Some(0.5)).choose(&q, 3), 3);
        assert_eq!(most_likely_move(&[0.9, 0.05, 0.05, 0.0]), 1);
        assert_eq!(most_likely_move(&[0.1, 0.2, 0.3, 0.4]), 3);
    }
}
