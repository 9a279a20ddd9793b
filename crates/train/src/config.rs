//! Training configs (`configs/train/*.toml`), overrides and the resolved,
//! hashed form a run records.
//!
//! A config is TOML with one root `seed` (model initialisation and data
//! order both derive from it), the run length and batch size, and sections
//! `[data]`, `[model]`, `[optim]`, `[checkpoint]` and `[val]`. Every field
//! is written out in the resolved config (`RUN_DIR/config.toml`), whose
//! blake3 ([`TrainConfig::hash`]) identifies the run: `--resume` refuses a
//! config that resolves to another hash.

use std::path::{Path, PathBuf};

use rpf_core::ContentHash;
use rpf_model::ModelConfig;
use serde::{Deserialize, Serialize};

use crate::augment::AugmentConfig;
use crate::error::TrainError;

mod section;

/// Where the training data comes from and how it is ordered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset manifest of the training shards.
    pub manifest: PathBuf,
    /// Root of datasets: shards are read from `<datasets>/<name>/shards/`,
    /// `<name>` being the manifest's dataset name.
    #[serde(default = "default_datasets")]
    pub datasets: PathBuf,
    /// Shards loaded and shuffled together (a window). Memory holds about
    /// two windows of decoded episodes, whatever the dataset's size.
    pub window_shards: usize,
}

fn default_datasets() -> PathBuf {
    PathBuf::from("datasets")
}

/// `[model]`: the network, as a [`ModelConfig`] under its own field names
/// (the variant defaults to `rpf`) but without `seed`, which is the run's
/// root seed; and the weights it starts from.
///
/// Written out as the config's fields in their order, then `init` when set:
/// the form (and so the hash) every run has recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelSection {
    /// The network. Its `seed` is not part of the section and reads as 0:
    /// [`TrainConfig::model_config`] gives the config seeded by the run.
    pub config: ModelConfig,
    /// Start from the weights of this saved model directory (e.g. the
    /// previous DAgger round's `RUN_DIR/model`) instead of a fresh
    /// initialisation. Its architecture must match this section.
    pub init: Option<PathBuf>,
    /// Start from fresh weights but phi's from this saved model directory
    /// (any variant with the same phi: widths, image size, fc_hidden,
    /// feature_dim), e.g. to train another variant's controller on the
    /// same frozen phi. Not with `init`.
    pub init_phi: Option<PathBuf>,
}

/// Learning-rate schedule after the warm-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// Constant at `lr`.
    Constant,
    /// Cosine decay from `lr` to `min_lr` at the last step.
    Cosine,
    /// Multiply by `gamma` every `step_size` steps.
    Step,
}

/// Adam, its learning rate schedule and gradient clipping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Peak learning rate.
    pub lr: f64,
    /// Schedule after the warm-up.
    pub schedule: Schedule,
    /// Linear warm-up from lr / warmup_steps to lr over this many steps.
    #[serde(default)]
    pub warmup_steps: u64,
    /// Final learning rate of the cosine schedule.
    #[serde(default)]
    pub min_lr: f64,
    /// Period of the step schedule.
    #[serde(default = "default_step_size")]
    pub step_size: u64,
    /// Factor of the step schedule.
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Clip each parameter tensor's gradient to this L2 norm (burn's
    /// per-tensor norm clipping); 0 turns clipping off.
    #[serde(default)]
    pub grad_clip_norm: f64,
    /// Weight of the auxiliary pointer loss (Huber between the memory
    /// pointer and the robot's true progress along the path, see
    /// `RpfModel::pointer_loss`); 0, the paper's training, leaves it out.
    /// Only the pointer variants use it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub pointer_loss: f64,
    /// Weight of the auxiliary localisation loss of a model with
    /// `localize` (cross-entropy of its localisation weights against the
    /// memory step nearest the true progress, see
    /// `RpfModel::localization_loss`); 0 leaves it out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub localize_loss: f64,
    /// Adam beta_1.
    #[serde(default = "default_beta_1")]
    pub beta_1: f64,
    /// Adam beta_2.
    #[serde(default = "default_beta_2")]
    pub beta_2: f64,
    /// Adam epsilon.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}
fn default_step_size() -> u64 {
    1000
}
fn default_gamma() -> f64 {
    0.5
}
fn default_beta_1() -> f64 {
    0.9
}
fn default_beta_2() -> f64 {
    0.999
}
fn default_epsilon() -> f64 {
    1.0e-8
}

impl OptimConfig {
    /// Learning rate of the update made at step `step` (1-based) of a run
    /// of `total` steps.
    pub fn lr_at(&self, step: u64, total: u64) -> f64 {
        let w = self.warmup_steps;
        if step <= w {
            return self.lr * step as f64 / w as f64;
        }
        let k = step - w; // 1 ..= total - w
        match self.schedule {
            Schedule::Constant => self.lr,
            Schedule::Step => self.lr * self.gamma.powf(((k - 1) / self.step_size.max(1)) as f64),
            Schedule::Cosine => {
                let span = total.saturating_sub(w).max(1);
                let progress = (k.min(span) - 1) as f64 / (span.max(2) - 1) as f64;
                self.min_lr
                    + (self.lr - self.min_lr)
                        * 0.5
                        * (1.0 + (std::f64::consts::PI * progress).cos())
            }
        }
    }
}

/// When checkpoints are written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Write a checkpoint every this many steps (and at the end, and on
    /// interruption); 0 writes only those.
    pub every: u64,
}

/// Validation on the val split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValConfig {
    /// Validate every this many steps (and at the end); 0 turns validation off.
    pub every: u64,
    /// Dataset manifest of the validation shards (for the val loss).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub manifest: Option<PathBuf>,
    /// Validation episodes whose loss is measured (the first ones of the
    /// manifest, kept in memory).
    #[serde(default = "default_loss_episodes")]
    pub loss_episodes: usize,
    /// Closed-loop episodes per task (following, homing) run in the
    /// simulator on validation houses; 0 turns closed-loop validation off.
    #[serde(default)]
    pub closed_loop_episodes: usize,
    /// Validation houses (indices 0..houses of the val split) of the
    /// closed-loop episodes.
    #[serde(default = "default_houses")]
    pub closed_loop_houses: u32,
    /// Root of generated scenes (missing validation houses are generated there).
    #[serde(default = "default_scenes")]
    pub scenes: PathBuf,
    /// Which validated model `RUN_DIR/model` keeps.
    #[serde(default, skip_serializing_if = "Keep::is_default")]
    pub keep: Keep,
}

/// Which validated model a run keeps in `RUN_DIR/model`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Keep {
    /// The lowest validation loss (ties: closed-loop success).
    #[default]
    Best,
    /// The last validated one, i.e. the final weights. For DAgger rounds:
    /// their data comes from the learner's own mistakes, so a validation
    /// set of expert roll-outs prefers the weights that moved least.
    Last,
    /// The highest closed-loop success (ties: the lower validation loss).
    /// What a policy is judged by; needs enough closed-loop episodes
    /// (`val.closed_loop_episodes`, per task) to tell models apart.
    Success,
}

impl Keep {
    fn is_default(&self) -> bool {
        *self == Keep::Best
    }
}

fn default_loss_episodes() -> usize {
    64
}
fn default_houses() -> u32 {
    2
}
fn default_scenes() -> PathBuf {
    PathBuf::from("datasets/scenes")
}

/// A training config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Root seed: the model's initial weights and the data order derive from it.
    pub seed: u64,
    /// Optimizer steps of the run.
    pub steps: u64,
    /// Episodes per batch.
    pub batch_size: usize,
    /// Training data.
    pub data: DataConfig,
    /// The network.
    pub model: ModelSection,
    /// Optimizer.
    pub optim: OptimConfig,
    /// Checkpoints.
    pub checkpoint: CheckpointConfig,
    /// Validation.
    pub val: ValConfig,
    /// `[features]`: train with phi frozen on its cached features (absent:
    /// phi trains with the rest, as in every run before the section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<FeaturesConfig>,
    /// `[augment]`: photometric jitter, blur and noise of the training
    /// images ([`crate::augment`]); absent: the images as recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub augment: Option<AugmentConfig>,
}

/// `[features]`: phi is frozen at the weights of `model.init` and the rest
/// of the network trains on phi's features of the training images,
/// computed once per shard and kept under `cache` (content-addressed by
/// phi's weights and the shard file), instead of running phi at every
/// step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeaturesConfig {
    /// Root of the feature files: `<cache>/<phi hash>/<shard file hash>.features`.
    #[serde(default = "default_features_cache")]
    pub cache: PathBuf,
}

fn default_features_cache() -> PathBuf {
    PathBuf::from("datasets/features")
}

/// Why writing out a config cannot fail.
const SERIALISES: &str = "a train config serialises: no maps, and its paths come from TOML text \
     (TrainConfig::check refuses any other)";

fn invalid(path: &Path, message: String) -> TrainError {
    TrainError::Invalid {
        what: "train config",
        message,
        path: path.to_path_buf(),
    }
}

/// Apply `key=value` overrides to a parsed TOML table. Keys are dotted
/// paths (`optim.lr`, `val.every`); values are TOML (`1e-3`, `true`,
/// `[8, 16]`, `"rpf"`), and anything that does not parse as TOML is taken
/// as a string.
pub fn apply_overrides(
    table: &mut toml::Table,
    overrides: &[String],
    path: &Path,
) -> Result<(), TrainError> {
    for o in overrides {
        let (key, value) = o
            .split_once('=')
            .ok_or_else(|| invalid(path, format!("override {o:?} is not key=value")))?;
        let key = key.trim();
        let value = value.trim();
        let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or_else(|| toml::Value::String(value.to_string())),
            Err(_) => toml::Value::String(value.to_string()),
        };
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(invalid(
                path,
                format!("override key {key:?} is not a dotted path"),
            ));
        }
        let mut t = &mut *table;
        for p in &parts[..parts.len() - 1] {
            let entry = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = entry.as_table_mut().ok_or_else(|| {
                invalid(path, format!("override {key:?}: {p:?} is not a section"))
            })?;
        }
        t.insert(parts[parts.len() - 1].to_string(), parsed);
    }
    Ok(())
}

impl TrainConfig {
    /// Read a config file and apply overrides (`path` names it in errors).
    pub fn read(path: &Path, overrides: &[String]) -> Result<Self, TrainError> {
        let text =
            std::fs::read_to_string(path).map_err(crate::error::io_err("reading config", path))?;
        Self::parse(&text, overrides, path)
    }

    /// Parse config text and apply overrides.
    pub fn parse(text: &str, overrides: &[String], path: &Path) -> Result<Self, TrainError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| invalid(path, e.message().to_string()))?;
        apply_overrides(&mut table, overrides, path)?;
        // Through text: the `toml::Value` deserializer of toml 0.9 lets
        // unknown fields of nested tables pass, the text one refuses them.
        let text = toml::to_string(&table).map_err(|e| invalid(path, e.to_string()))?;
        let c: TrainConfig =
            toml::from_str(&text).map_err(|e| invalid(path, e.message().to_string()))?;
        c.check().map_err(|m| invalid(path, m))?;
        Ok(c)
    }

    /// Check ranges and consistency.
    pub fn check(&self) -> Result<(), String> {
        if self.steps == 0 {
            return Err("steps must be positive".into());
        }
        if self.batch_size == 0 {
            return Err("batch_size must be positive".into());
        }
        if self.data.window_shards == 0 {
            return Err("data.window_shards must be positive".into());
        }
        let o = &self.optim;
        if !(o.lr.is_finite() && o.lr > 0.0) {
            return Err(format!("optim.lr = {} must be positive", o.lr));
        }
        if !(o.min_lr.is_finite() && o.min_lr >= 0.0 && o.min_lr <= o.lr) {
            return Err(format!("optim.min_lr = {} must lie in [0, lr]", o.min_lr));
        }
        if !(o.gamma.is_finite() && o.gamma > 0.0) || o.step_size == 0 {
            return Err("optim.gamma and optim.step_size must be positive".into());
        }
        if !(o.pointer_loss.is_finite() && o.pointer_loss >= 0.0) {
            return Err(format!(
                "optim.pointer_loss = {} must be >= 0",
                o.pointer_loss
            ));
        }
        if !(o.localize_loss.is_finite() && o.localize_loss >= 0.0) {
            return Err(format!(
                "optim.localize_loss = {} must be >= 0",
                o.localize_loss
            ));
        }
        if o.localize_loss > 0.0 && !self.model.config.localize {
            return Err("optim.localize_loss needs model.localize = true".into());
        }
        if !(o.grad_clip_norm.is_finite() && o.grad_clip_norm >= 0.0) {
            return Err(format!(
                "optim.grad_clip_norm = {} must be >= 0",
                o.grad_clip_norm
            ));
        }
        if !(0.0..1.0).contains(&o.beta_1) || !(0.0..1.0).contains(&o.beta_2) || o.epsilon <= 0.0 {
            return Err(
                "optim.beta_1 and beta_2 must lie in [0, 1), epsilon must be positive".into(),
            );
        }
        if self.val.every > 0 && self.val.manifest.is_none() && self.val.closed_loop_episodes == 0 {
            return Err(
                "val.every > 0 needs val.manifest (val loss) or val.closed_loop_episodes > 0"
                    .into(),
            );
        }
        if self.val.keep == Keep::Success
            && self.val.every > 0
            && self.val.closed_loop_episodes == 0
        {
            return Err(
                "val.keep = \"success\" needs closed-loop validation (val.closed_loop_episodes > 0)"
                    .into(),
            );
        }
        if self.val.closed_loop_episodes > 0 && self.val.closed_loop_houses == 0 {
            return Err("val.closed_loop_houses must be positive".into());
        }
        if self.model.init.is_some() && self.model.init_phi.is_some() {
            return Err("model.init and model.init_phi exclude each other".into());
        }
        if self.features.is_some() && self.model.init.is_none() && self.model.init_phi.is_none() {
            return Err(
                "[features] freezes phi at the weights of model.init (or model.init_phi), which is not set"
                    .into(),
            );
        }
        if let Some(a) = &self.augment {
            if let Some(problem) = a.problem() {
                return Err(problem);
            }
            if self.features.is_some() {
                return Err(
                    "[augment] changes the images phi sees, but with [features] phi's features are cached from the images as recorded: augment the phases that train phi"
                        .into(),
                );
            }
        }
        self.model_config()
            .validate()
            .map_err(|e| format!("model: {e}"))?;
        // What `to_toml` and `hash` rely on: a parsed config always passes
        // (its paths come from TOML text, its integers fit TOML's).
        toml::to_string(self).map_err(|e| format!("the config cannot be written: {e}"))?;
        serde_json::to_vec(self).map_err(|e| format!("the config cannot be written: {e}"))?;
        Ok(())
    }

    /// The model config of the run: the `[model]` section seeded by the
    /// root seed.
    pub fn model_config(&self) -> ModelConfig {
        self.model.config.clone().with_seed(self.seed)
    }

    /// The resolved config as TOML (what `RUN_DIR/config.toml` holds).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect(SERIALISES)
    }

    /// blake3 of the canonical JSON of the resolved config.
    pub fn hash(&self) -> ContentHash {
        rpf_core::canonical_hash("rpf train config v1", self).expect(SERIALISES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
seed = 3
steps = 10
batch_size = 2
[data]
manifest = "m.json"
window_shards = 1
[model]
conv_widths = [4, 8]
image_height = 16
image_width = 16
fc_hidden = 8
feature_dim = 8
memory_dim = 8
mlp_hidden = 8
gru_hidden = 8
[optim]
lr = 1e-3
schedule = "cosine"
warmup_steps = 2
min_lr = 1e-5
[checkpoint]
every = 5
[val]
every = 0
"#;

    #[test]
    fn overrides_resolve_and_round_trip() {
        let p = Path::new("t.toml");
        let c = TrainConfig::parse(
            TEXT,
            &[
                "optim.lr=2e-3".into(),
                "model.variant=plain-gru".into(),
                "steps = 12".into(),
            ],
            p,
        )
        .unwrap();
        assert_eq!(c.optim.lr, 2e-3);
        assert_eq!(c.steps, 12);
        assert_eq!(c.model.config.variant, rpf_model::Variant::PlainGru);
        assert_eq!(c.model_config().seed, 3);
        let back = TrainConfig::parse(&c.to_toml(), &[], p).unwrap();
        assert_eq!(back, c);
        assert_eq!(back.hash(), c.hash());
        let e = TrainConfig::parse(TEXT, &["optim.lrr=1".into()], p).unwrap_err();
        assert!(
            e.to_string().contains("lrr") && e.to_string().contains("t.toml"),
            "{e}"
        );
        let e = TrainConfig::parse(TEXT, &["model.image_height=18".into()], p).unwrap_err();
        assert!(e.to_string().contains("divisible"), "{e}");
    }

    #[test]
    fn schedules() {
        let p = Path::new("t.toml");
        let c = TrainConfig::parse(TEXT, &[], p).unwrap();
        let o = &c.optim;
        assert_eq!(o.lr_at(1, 10), 0.5e-3);
        assert_eq!(o.lr_at(2, 10), 1e-3);
        assert!((o.lr_at(3, 10) - 1e-3).abs() < 1e-12);
        assert!((o.lr_at(10, 10) - 1e-5).abs() < 1e-12);
        assert!(o.lr_at(6, 10) < o.lr_at(5, 10));
        let s = OptimConfig {
            schedule: Schedule::Step,
            warmup_steps: 0,
            step_size: 3,
            gamma: 0.1,
            ..o.clone()
        };
        assert_eq!(s.lr_at(3, 10), 1e-3);
        assert!((s.lr_at(4, 10) - 1e-4).abs() < 1e-15);
    }
}
