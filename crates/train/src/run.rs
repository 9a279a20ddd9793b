//! A training run: open (set up or resume) the run directory, then step,
//! log, validate and checkpoint until the run's last step.
//!
//! - `open`: the config and inputs checked, the run directory created or
//!   checked against its record, the model, optimizer and training state
//!   restored;
//! - `step`: one optimisation step;
//! - `validation`: one validation, keeping the best model;
//! - [`checkpoint`]: the checkpoint format, written after steps here.

mod open;
mod step;
mod validation;

use std::path::{Path, PathBuf};

use rpf_core::ContentHash;
use rpf_model::RpfModel;
use rpf_model::burn::module::Module;
use rpf_model::burn::optim::ModuleOptimizer;
use rpf_model::burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, Best, TrainState};
use crate::config::TrainConfig;
use crate::data::{Cursor, DataOrder, DatasetSource, EpisodeStream};
use crate::error::TrainError;
use crate::features::{ShardFeatures, load_features};
use crate::metrics::{Jsonl, METRICS_FILE, StepRecord, VAL_FILE, ValRecord};
use crate::stop::Stop;

/// The resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// The run record in a run directory.
pub const RUN_FILE: &str = "run.json";
/// The frozen closed-loop validation episodes in a run directory.
pub const VAL_EPISODES_FILE: &str = "val-episodes.json";
/// The final or best-validation model in a run directory.
pub const MODEL_DIR: &str = "model";
/// Run record format version.
pub const RUN_FORMAT: u32 = 1;

/// The code that trains: crate version and, when the build was given
/// `RPF_GIT_DESCRIBE` (the Makefile passes `git describe`), the commit.
pub fn code_version() -> String {
    match option_env!("RPF_GIT_DESCRIBE") {
        Some(d) if !d.is_empty() => format!("rpf-train {} ({d})", env!("CARGO_PKG_VERSION")),
        _ => format!("rpf-train {}", env!("CARGO_PKG_VERSION")),
    }
}

/// A dataset a run reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetRef {
    /// Manifest path as configured.
    pub manifest: PathBuf,
    /// Dataset name.
    pub name: String,
    /// blake3 of the manifest's canonical JSON.
    pub hash: ContentHash,
    /// Shards.
    pub shards: usize,
    /// Episodes.
    pub episodes: u64,
}

/// The model a run started from (`model.init`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitRef {
    /// Model directory as configured.
    pub dir: PathBuf,
    /// blake3 of its weights.
    pub weights_blake3: ContentHash,
}

/// `RUN_DIR/run.json`: what a run was made from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Always [`RUN_FORMAT`].
    pub format: u32,
    /// blake3 of the resolved config (`config.toml`).
    pub config_hash: ContentHash,
    /// The training dataset.
    pub dataset: DatasetRef,
    /// The validation dataset (val loss).
    pub val_dataset: Option<DatasetRef>,
    /// blake3 of `val-episodes.json` (closed-loop validation).
    pub val_episodes_hash: Option<ContentHash>,
    /// The initial weights, when not freshly initialised.
    pub init: Option<InitRef>,
    /// The model phi's initial weights came from (`model.init_phi`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_phi: Option<InitRef>,
    /// Code version.
    pub code_version: String,
    /// Start time, seconds since the Unix epoch (not part of any hash).
    pub started_unix_s: u64,
}

/// How to start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// A new run in an empty (or absent) directory.
    Fresh,
    /// Continue the run in the directory from its newest checkpoint.
    Resume,
}

/// What a run reports as it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// Training starts (or resumes) after `step` of `total` steps.
    Start {
        /// Steps already done.
        step: u64,
        /// Steps of the run.
        total: u64,
        /// Episodes per epoch.
        episodes_per_epoch: u64,
        /// Whether it resumed from a checkpoint.
        resumed: bool,
    },
    /// The feature file of one training shard was read or computed (runs
    /// with `[features]`, before the first step).
    Features(ShardFeatures),
    /// A training step finished.
    Step(&'a StepRecord),
    /// A validation finished.
    Validation(&'a ValRecord),
    /// A checkpoint was written after `step`.
    Checkpoint {
        /// Its step.
        step: u64,
    },
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Steps done.
    pub step: u64,
    /// Steps of the run.
    pub total: u64,
    /// Stopped by the stop request before the end (a checkpoint holds
    /// the state to resume from).
    pub interrupted: bool,
    /// The signal that stopped it (its number: 2 for SIGINT, 15 for
    /// SIGTERM), when a signal did.
    pub signal: Option<i32>,
    /// Loss of the last step.
    pub last_loss: Option<f64>,
    /// Best validation.
    pub best: Option<Best>,
    /// The run's model directory (`RUN_DIR/model`), once written.
    pub model_dir: Option<PathBuf>,
}

fn invalid(what: &'static str, path: &Path, message: String) -> TrainError {
    TrainError::Invalid {
        what,
        message,
        path: path.to_path_buf(),
    }
}

/// Read a run directory's resolved config (`RUN_DIR/config.toml`), e.g.
/// to resume it.
pub fn run_config(run_dir: &Path) -> Result<TrainConfig, TrainError> {
    TrainConfig::read(&run_dir.join(CONFIG_FILE), &[])
}

/// How far a run has come: what its report, checkpoints and errors say.
#[derive(Clone, Debug, Default)]
struct Progress {
    /// Optimizer steps done.
    step: u64,
    /// Best validation so far.
    best: Option<Best>,
    /// Loss of the last step.
    last_loss: Option<f64>,
    /// The last finite loss and its step.
    last_finite: Option<(u64, f64)>,
    /// Step of the last checkpoint on disk.
    last_checkpoint: Option<u64>,
    /// Whether this process wrote `RUN_DIR/model`.
    wrote_model: bool,
}

impl Progress {
    /// The progress a checkpoint's state records.
    fn resumed(s: &TrainState) -> Self {
        Self {
            step: s.step,
            best: s.best,
            last_loss: Some(s.last_loss),
            last_finite: Some((s.step, s.last_loss)),
            last_checkpoint: Some(s.step),
            wrote_model: false,
        }
    }

    /// After a step (its loss is finite).
    fn stepped(&mut self, r: &StepRecord) {
        self.step = r.step;
        self.last_loss = Some(r.loss);
        self.last_finite = Some((r.step, r.loss));
    }

    /// The report of a run of `total` steps in `out` that stops here.
    fn report(&self, out: &Path, total: u64, stopped_by: Option<&dyn Stop>) -> TrainReport {
        let model_dir = out.join(MODEL_DIR);
        TrainReport {
            step: self.step,
            total,
            interrupted: stopped_by.is_some(),
            signal: stopped_by.and_then(|s| s.signal()),
            last_loss: self.last_loss,
            best: self.best,
            model_dir: model_dir.is_dir().then_some(model_dir),
        }
    }
}

/// Replace `RUN_DIR/model` with `model`.
fn write_model_dir(run_dir: &Path, model: &RpfModel) -> Result<(), TrainError> {
    checkpoint::replace_dir(run_dir, MODEL_DIR, rpf_model::CARD_FILE, |tmp| {
        model
            .valid()
            .save(tmp)
            .map(|_| ())
            .map_err(|source| TrainError::SavedModel {
                source,
                path: tmp.to_path_buf(),
            })
    })
}

/// Refuse to go on with non-finite weights (nothing is written).
fn check_weights(model: &RpfModel, progress: &Progress) -> Result<(), TrainError> {
    if checkpoint::weights_finite(model) {
        Ok(())
    } else {
        Err(TrainError::NonFiniteWeights {
            step: progress.step,
            checkpoint: progress.last_checkpoint,
        })
    }
}

/// What a checkpoint after a step needs besides the model and optimizer.
struct CheckpointInputs<'a> {
    record: &'a RunRecord,
    order: &'a DataOrder,
    cursor: Cursor,
    last: &'a StepRecord,
}

/// Write a checkpoint after the step `c.last`.
fn save_checkpoint(
    out: &Path,
    model: &RpfModel,
    optim: &ModuleOptimizer,
    progress: &mut Progress,
    c: CheckpointInputs<'_>,
) -> Result<(), TrainError> {
    check_weights(model, progress)?;
    let state = TrainState {
        format: checkpoint::CHECKPOINT_FORMAT,
        step: progress.step,
        cursor: c.cursor,
        rng: c
            .order
            .shuffle_stream(c.cursor.epoch, c.cursor.window)
            .state(),
        lr_step: progress.step,
        lr: c.last.lr,
        last_loss: c.last.loss,
        best: progress.best,
        config_hash: c.record.config_hash,
        dataset_hash: c.record.dataset.hash,
        weights_blake3: None,
        optimizer_blake3: None,
    };
    checkpoint::write(out, model, optim, &state)?;
    progress.last_checkpoint = Some(progress.step);
    Ok(())
}

/// Train: a fresh run into `out`, or (`Mode::Resume`) the continuation of
/// the run there from its newest checkpoint, which gives exactly the
/// losses and weights of an uninterrupted run. A `stop` request (e.g. from
/// a signal handler, see [`crate::stop::SignalFlag`]) ends the run after
/// the current step with a checkpoint; the report then says it was
/// interrupted, and by which signal.
pub fn train(
    cfg: &TrainConfig,
    out: &Path,
    mode: Mode,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<TrainReport, TrainError> {
    let device = Device::flex().autodiff();
    let open::Opened {
        record,
        manifest,
        image,
        val,
        mut model,
        mut optim,
        order,
        start,
    } = open::open(cfg, out, mode, &device)?;
    let cursor = match &start {
        Some(s) => s.cursor,
        // A fresh run starts at the beginning of its first epoch.
        None => Default::default(),
    };
    let mut progress = start
        .as_ref()
        .map_or_else(Progress::default, Progress::resumed);
    let mut metrics = Jsonl::resume(&out.join(METRICS_FILE), progress.step)?;
    let mut val_log = Jsonl::resume(&out.join(VAL_FILE), progress.step)?;
    let total = cfg.steps;
    on_event(Event::Start {
        step: progress.step,
        total,
        episodes_per_epoch: order.episodes_per_epoch(),
        resumed: start.is_some(),
    });
    if progress.step >= total {
        return Ok(progress.report(out, total, None));
    }

    let source = DatasetSource::new(&manifest, &cfg.data.datasets, image);
    // Frozen phi: its features of every training image, before the first step.
    let features = match &cfg.features {
        Some(f) => {
            let no_stop = std::sync::atomic::AtomicBool::new(false);
            let mut report = |s: ShardFeatures| on_event(Event::Features(s));
            Some(load_features(
                &model,
                &manifest,
                &source,
                &f.cache,
                &no_stop,
                &mut report,
            )?)
        }
        None => None,
    };
    // A frozen-phi run reads each shard once and keeps its images' keys.
    let mut stream = if features.is_some() {
        EpisodeStream::keyed(order.clone(), source, cursor)?
    } else {
        EpisodeStream::start(order.clone(), source, cursor)?
    };
    while progress.step < total {
        let (updated, rec) = step::step(
            cfg,
            model,
            &mut optim,
            &mut stream,
            &progress,
            features.as_ref(),
        )?;
        model = updated;
        progress.stepped(&rec);
        metrics.append(&rec)?;
        on_event(Event::Step(&rec));

        let last = progress.step == total;
        let interrupted = stop.requested();
        if cfg.val.every > 0 && (progress.step.is_multiple_of(cfg.val.every) || last) {
            let v = validation::validate(cfg, out, &model, &val, &mut progress)?;
            val_log.append(&v)?;
            on_event(Event::Validation(&v));
        }
        let due = cfg.checkpoint.every > 0 && progress.step.is_multiple_of(cfg.checkpoint.every);
        if due || last || interrupted {
            let inputs = CheckpointInputs {
                record: &record,
                order: &order,
                cursor: stream.cursor(),
                last: &rec,
            };
            save_checkpoint(out, &model, &optim, &mut progress, inputs)?;
            on_event(Event::Checkpoint {
                step: progress.step,
            });
        }
        if interrupted && !last {
            return Ok(progress.report(out, total, Some(stop)));
        }
    }
    drop(stream);
    // Without validation the run's model is the final one.
    if progress.best.is_none() && !progress.wrote_model {
        check_weights(&model, &progress)?;
        write_model_dir(out, &model)?;
    }
    Ok(progress.report(out, total, None))
}
