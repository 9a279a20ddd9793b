//! A training run: set up or resume the run directory, stream batches,
//! step Adam, log, validate, checkpoint.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rpf_core::{ContentHash, fsio};
use rpf_eval::manifest::EvalManifest;
use rpf_model::burn::grad_clipping::GradientClippingConfig;
use rpf_model::burn::module::Module;
use rpf_model::burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use rpf_model::burn::tensor::Device;
use rpf_model::{ModelCard, RpfModel};
use rpf_scenes::{Camera, Scene};
use rpf_shards::{DatasetManifest, EpisodeRecord};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, Best, TrainState};
use crate::config::{Keep, TrainConfig};
use crate::data::{
    Cursor, DataOrder, DatasetSource, EpisodeStream, make_batch, progress_targets, read_shard,
};
use crate::error::{TrainError, io_err};
use crate::metrics::{Jsonl, METRICS_FILE, StepRecord, VAL_FILE, ValRecord};
use crate::validate::{self, host, pointer_lag, scalar};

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
    /// Stopped by the stop flag before the end.
    pub interrupted: bool,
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

fn read_run(path: &Path) -> Result<RunRecord, TrainError> {
    let bytes = fsio::read(path)?;
    serde_json::from_slice(&bytes).map_err(|e| invalid("run record", path, e.to_string()))
}

/// Read a run directory's resolved config (`RUN_DIR/config.toml`), e.g.
/// to resume it.
pub fn run_config(run_dir: &Path) -> Result<TrainConfig, TrainError> {
    TrainConfig::read(&run_dir.join(CONFIG_FILE), &[])
}

fn dataset_ref(path: &Path, m: &DatasetManifest) -> DatasetRef {
    DatasetRef {
        manifest: path.to_path_buf(),
        name: m.name.clone(),
        hash: m.hash(),
        shards: m.shards.len(),
        episodes: m.rows(),
    }
}

/// The camera a dataset was made with (from the datagen config recorded
/// in its manifest), if recorded.
fn dataset_camera(m: &DatasetManifest) -> Option<Camera> {
    m.config
        .get("camera")
        .and_then(|c| serde_json::from_value(c.clone()).ok())
}

fn check_camera(
    m: &DatasetManifest,
    path: &Path,
    image: (usize, usize),
) -> Result<Option<Camera>, TrainError> {
    let cam = dataset_camera(m);
    if let Some(c) = &cam {
        let (h, w) = (c.height as usize, c.width as usize);
        if (h, w) != image {
            return Err(TrainError::Resolution {
                dataset: m.name.clone(),
                got_w: w,
                got_h: h,
                want_w: image.1,
                want_h: image.0,
                path: path.to_path_buf(),
            });
        }
    }
    Ok(cam)
}

fn read_manifest(path: &Path) -> Result<DatasetManifest, TrainError> {
    DatasetManifest::read(path).map_err(TrainError::Manifest)
}

/// The first `n` episodes of a manifest, in manifest order.
fn first_episodes(
    m: &DatasetManifest,
    datasets: &Path,
    image: (usize, usize),
    n: usize,
) -> Result<Vec<EpisodeRecord>, TrainError> {
    let source = DatasetSource::new(m, datasets, image);
    let never = AtomicBool::new(false);
    let mut out = Vec::new();
    for e in &m.shards {
        if out.len() >= n {
            break;
        }
        let mut eps = read_shard(&source.dir, &source.name, e, image, &never)?;
        eps.truncate(n - out.len());
        out.extend(eps);
    }
    Ok(out)
}

fn optimizer(cfg: &TrainConfig) -> ModuleOptimizer {
    let o = &cfg.optim;
    let mut a = AdamConfig::new()
        .with_beta_1(o.beta_1 as f32)
        .with_beta_2(o.beta_2 as f32)
        .with_epsilon(o.epsilon as f32);
    if o.grad_clip_norm > 0.0 {
        a = a.with_grad_clipping(Some(GradientClippingConfig::Norm(o.grad_clip_norm as f32)));
    }
    a.init()
}

fn load_init(
    cfg: &TrainConfig,
    dir: &Path,
    device: &Device,
) -> Result<(RpfModel, ModelCard), TrainError> {
    let saved = |source| TrainError::SavedModel {
        source,
        path: dir.to_path_buf(),
    };
    let card = RpfModel::read_card(dir).map_err(saved)?;
    let want = cfg.model_config();
    if card.config.clone().with_seed(want.seed) != want {
        return Err(invalid(
            "initial model",
            dir,
            format!(
                "it is a {} {} model at {}x{}, the config asks for {} {} at {}x{} (or other sizes differ)",
                card.variant,
                card.widths,
                card.resolution[1],
                card.resolution[0],
                want.variant,
                want.widths_label(),
                want.image_width,
                want.image_height
            ),
        ));
    }
    let model = RpfModel::load(dir, device).map_err(saved)?;
    Ok((model, card))
}

/// Everything resolved before any file of the run is written.
struct Inputs {
    manifest: DatasetManifest,
    camera: Option<Camera>,
    val: Option<(PathBuf, DatasetManifest)>,
    image: (usize, usize),
}

fn resolve_inputs(cfg: &TrainConfig) -> Result<Inputs, TrainError> {
    let image = (cfg.model.config.image_height, cfg.model.config.image_width);
    let manifest = read_manifest(&cfg.data.manifest)?;
    let camera = check_camera(&manifest, &cfg.data.manifest, image)?;
    let val = match &cfg.val.manifest {
        Some(p) if cfg.val.every > 0 => {
            let m = read_manifest(p)?;
            check_camera(&m, p, image)?;
            Some((p.clone(), m))
        }
        _ => None,
    };
    Ok(Inputs {
        manifest,
        camera,
        val,
        image,
    })
}

fn write_model_dir(run_dir: &Path, model: &RpfModel) -> Result<PathBuf, TrainError> {
    checkpoint::replace_dir(run_dir, MODEL_DIR, rpf_model::CARD_FILE, |tmp| {
        model
            .valid()
            .save(tmp)
            .map(|_| ())
            .map_err(|source| TrainError::SavedModel {
                source,
                path: tmp.to_path_buf(),
            })
    })?;
    Ok(run_dir.join(MODEL_DIR))
}

/// Train: a fresh run into `out`, or (`Mode::Resume`) the continuation of
/// the run there from its newest checkpoint, which gives exactly the
/// losses and weights of an uninterrupted run. Setting `stop` (e.g. from a
/// signal handler) ends the run after the current step with a checkpoint.
pub fn train(
    cfg: &TrainConfig,
    out: &Path,
    mode: Mode,
    stop: &AtomicBool,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<TrainReport, TrainError> {
    cfg.check()
        .map_err(|m| invalid("train config", &out.join(CONFIG_FILE), m))?;
    let device = Device::flex().autodiff();
    let inputs = resolve_inputs(cfg)?;
    let run_path = out.join(RUN_FILE);
    let val_path = out.join(VAL_EPISODES_FILE);
    let closed_loop_on = cfg.val.every > 0 && cfg.val.closed_loop_episodes > 0;

    // The run directory: created, or checked against what it was made from.
    let (record, val_manifest) = match mode {
        Mode::Fresh => {
            if run_path.exists() {
                return Err(invalid(
                    "run directory",
                    &run_path,
                    "it already holds a run: pass --resume to continue it, or choose another output directory".into(),
                ));
            }
            let init = match &cfg.model.init {
                Some(dir) => {
                    let (_, card) = load_init(cfg, dir, &Device::flex())?;
                    Some(InitRef {
                        dir: dir.clone(),
                        weights_blake3: card.weights_blake3,
                    })
                }
                None => None,
            };
            std::fs::create_dir_all(out).map_err(io_err("creating run directory", out))?;
            let val_manifest = if closed_loop_on {
                let camera = inputs.camera.clone().unwrap_or(Camera {
                    width: inputs.image.1 as u32,
                    height: inputs.image.0 as u32,
                    ..Camera::default()
                });
                let m = validate::freeze_closed_loop(
                    cfg.val.closed_loop_episodes,
                    cfg.val.closed_loop_houses,
                    &cfg.val.scenes,
                    &camera,
                )?;
                m.write(&val_path)?;
                Some(m)
            } else {
                None
            };
            fsio::atomic_write(&out.join(CONFIG_FILE), cfg.to_toml().as_bytes())?;
            let record = RunRecord {
                format: RUN_FORMAT,
                config_hash: cfg.hash(),
                dataset: dataset_ref(&cfg.data.manifest, &inputs.manifest),
                val_dataset: inputs.val.as_ref().map(|(p, m)| dataset_ref(p, m)),
                val_episodes_hash: val_manifest.as_ref().map(|m| m.hash()),
                init,
                code_version: code_version(),
                started_unix_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs())
                    .unwrap_or(0),
            };
            let mut json = serde_json::to_vec_pretty(&record).unwrap_or_default();
            json.push(b'\n');
            fsio::atomic_write(&run_path, &json)?;
            (record, val_manifest)
        }
        Mode::Resume => {
            if !run_path.is_file() {
                return Err(invalid(
                    "run directory",
                    &run_path,
                    "there is no run to resume (no run record)".into(),
                ));
            }
            let record = read_run(&run_path)?;
            if record.config_hash != cfg.hash() {
                return Err(invalid(
                    "train config",
                    &out.join(CONFIG_FILE),
                    format!(
                        "the config resolves to hash {}, the run was started with {}; resume with the run's own config (leave out --config and --set)",
                        cfg.hash().short(16),
                        record.config_hash.short(16)
                    ),
                ));
            }
            if record.dataset.hash != inputs.manifest.hash() {
                return Err(invalid(
                    "dataset manifest",
                    &cfg.data.manifest,
                    format!(
                        "it has hash {}, the run was started on {}; a changed dataset cannot be resumed exactly (start a new run with --init)",
                        inputs.manifest.hash().short(16),
                        record.dataset.hash.short(16)
                    ),
                ));
            }
            if let (Some(r), Some((p, m))) = (&record.val_dataset, &inputs.val)
                && r.hash != m.hash()
            {
                return Err(invalid(
                    "validation manifest",
                    p,
                    format!(
                        "it has hash {}, the run was started with {}",
                        m.hash().short(16),
                        r.hash.short(16)
                    ),
                ));
            }
            let val_manifest = if closed_loop_on {
                let m = EvalManifest::read(&val_path)?;
                if Some(m.hash()) != record.val_episodes_hash {
                    return Err(invalid(
                        "closed-loop validation episodes",
                        &val_path,
                        "they differ from those the run was started with".into(),
                    ));
                }
                Some(m)
            } else {
                None
            };
            (record, val_manifest)
        }
    };
    let dataset_hash = record.dataset.hash;
    let scenes: BTreeMap<String, Scene> = match &val_manifest {
        Some(m) => rpf_eval::scenes::resolve_all(m, &cfg.val.scenes, &val_path)?,
        None => BTreeMap::new(),
    };
    let val_episodes = match &inputs.val {
        Some((_, m)) => first_episodes(m, &cfg.data.datasets, inputs.image, cfg.val.loss_episodes)?,
        None => Vec::new(),
    };

    // Model, optimizer and state: from the checkpoint or fresh.
    let found = match mode {
        Mode::Resume => checkpoint::find(out),
        Mode::Fresh => None,
    };
    let (mut model, mut optim, start) = match found {
        Some(dir) => {
            let l = checkpoint::read(&dir, &device, optimizer(cfg))?;
            if l.state.config_hash != record.config_hash || l.state.dataset_hash != dataset_hash {
                return Err(invalid(
                    "checkpoint",
                    &dir,
                    "it was written by another run (config or dataset hash differs)".into(),
                ));
            }
            (l.model, l.optimizer, Some(l.state))
        }
        None => {
            let model = match &cfg.model.init {
                Some(dir) => {
                    let (m, card) = load_init(cfg, dir, &device)?;
                    if record.init.as_ref().map(|i| i.weights_blake3) != Some(card.weights_blake3) {
                        return Err(invalid(
                            "initial model",
                            dir,
                            "its weights changed since the run was started".into(),
                        ));
                    }
                    m
                }
                None => RpfModel::new(&cfg.model_config(), &device)?,
            };
            (model, optimizer(cfg), None)
        }
    };
    let order = DataOrder::new(
        cfg.seed,
        inputs.manifest.shards.clone(),
        cfg.data.window_shards,
    );
    let cursor = start.as_ref().map(|s| s.cursor).unwrap_or_default();
    if let Some(s) = &start {
        let expected = order
            .shuffle_stream(s.cursor.epoch, s.cursor.window)
            .state();
        if s.rng != expected {
            return Err(invalid(
                "checkpoint",
                &out.join(checkpoint::CHECKPOINT_DIR),
                "its data RNG state is not the one this build derives for its cursor (the data order changed)".into(),
            ));
        }
    }
    let mut step = start.as_ref().map_or(0, |s| s.step);
    let mut best = start.as_ref().and_then(|s| s.best);
    let mut last_loss = start.as_ref().map(|s| s.last_loss);
    let mut last_finite = start.as_ref().map(|s| (s.step, s.last_loss));
    let mut last_checkpoint = start.as_ref().map(|s| s.step);
    let mut metrics = Jsonl::resume(&out.join(METRICS_FILE), step)?;
    let mut val_log = Jsonl::resume(&out.join(VAL_FILE), step)?;
    let total = cfg.steps;
    on_event(Event::Start {
        step,
        total,
        episodes_per_epoch: order.episodes_per_epoch(),
        resumed: start.is_some(),
    });
    let model_dir = out.join(MODEL_DIR);
    if step >= total {
        return Ok(TrainReport {
            step,
            total,
            interrupted: false,
            last_loss,
            best,
            model_dir: model_dir.is_dir().then_some(model_dir),
        });
    }

    let source = DatasetSource::new(&inputs.manifest, &cfg.data.datasets, inputs.image);
    let mut stream = EpisodeStream::start(order.clone(), source, cursor)?;
    let uses_pointer = cfg.model.config.variant.uses_pointer();
    let mut wrote_model = false;
    while step < total {
        let t0 = Instant::now();
        let records = stream.next_episodes(cfg.batch_size)?;
        let next = step + 1;
        let lr = cfg.optim.lr_at(next, total);
        let batch = make_batch(&records)?;
        let tensors = model.prepare(&batch)?;
        let output = model.forward(&tensors);
        let loss = model.loss(&output, &tensors)?;
        let value = scalar(loss.loss.clone())?;
        if !value.is_finite() {
            return Err(TrainError::NonFinite {
                step: next,
                value,
                last_finite,
                checkpoint: last_checkpoint,
            });
        }
        let mut objective = loss.loss.clone();
        let (mut lag, mut err, mut pointer_loss) = (None, None, None);
        if uses_pointer {
            let eta = host(output.eta.clone())?;
            let progress = progress_targets(&records, batch.steps);
            let (l, e) = pointer_lag(&records, &progress, &eta, batch.steps);
            (lag, err) = (Some(l), Some(e));
            if cfg.optim.pointer_loss > 0.0 {
                let p = model.pointer_loss(&output, &tensors, progress)?;
                pointer_loss = Some(scalar(p.clone())?);
                objective = objective + p * (cfg.optim.pointer_loss as f32);
            }
        }
        let grads = GradientsParams::from_grads(objective.backward(), &model);
        model = optim.step(lr, model, grads);
        step = next;
        last_loss = Some(value);
        last_finite = Some((step, value));
        let seconds = t0.elapsed().as_secs_f64();
        let rec = StepRecord {
            step,
            epoch: stream.cursor().epoch,
            loss: value,
            accuracy: loss.accuracy,
            pointer_lag: lag,
            pointer_error: err,
            pointer_loss,
            lr,
            episodes: records.len(),
            counted_steps: loss.steps,
            episodes_per_s: records.len() as f64 / seconds.max(1e-9),
            seconds,
        };
        drop(records);
        metrics.append(&rec)?;
        on_event(Event::Step(&rec));

        let last = step == total;
        let interrupted = stop.load(Ordering::Relaxed);
        if cfg.val.every > 0 && (step.is_multiple_of(cfg.val.every) || last) {
            let t0 = Instant::now();
            let loss = if val_episodes.is_empty() {
                None
            } else {
                Some(validate::loss_over(&model, &val_episodes, cfg.batch_size)?)
            };
            let closed = match &val_manifest {
                Some(m) => Some(validate::closed_loop(&model, m, &scenes)?),
                None => None,
            };
            let this = Best {
                step,
                success: closed.as_ref().map(|c| c.1),
                val_loss: loss.map(|l| l.loss),
            };
            let is_best = cfg.val.keep == Keep::Last || best.is_none_or(|b| this.beats(&b));
            if is_best && checkpoint::weights_finite(&model) {
                write_model_dir(out, &model)?;
                wrote_model = true;
                best = Some(this);
            }
            let (closed_loop, success, spl) = match closed {
                Some((per, s, p)) => (per, Some(s), Some(p)),
                None => (Vec::new(), None, None),
            };
            let v = ValRecord {
                step,
                val_loss: loss.map(|l| l.loss),
                val_accuracy: loss.map(|l| l.accuracy),
                val_pointer_lag: loss.and_then(|l| l.pointer_lag),
                val_episodes: loss.map_or(0, |l| l.episodes),
                success,
                spl,
                closed_loop,
                best: best.is_some_and(|b| b.step == step),
                seconds: t0.elapsed().as_secs_f64(),
            };
            val_log.append(&v)?;
            on_event(Event::Validation(&v));
        }
        let due = cfg.checkpoint.every > 0 && step.is_multiple_of(cfg.checkpoint.every);
        if due || last || interrupted {
            if !checkpoint::weights_finite(&model) {
                return Err(TrainError::NonFiniteWeights {
                    step,
                    checkpoint: last_checkpoint,
                });
            }
            let cursor: Cursor = stream.cursor();
            let state = TrainState {
                format: checkpoint::CHECKPOINT_FORMAT,
                step,
                cursor,
                rng: order.shuffle_stream(cursor.epoch, cursor.window).state(),
                lr_step: step,
                lr,
                last_loss: value,
                best,
                config_hash: record.config_hash,
                dataset_hash,
                weights_blake3: checkpoint::UNSET,
                optimizer_blake3: checkpoint::UNSET,
            };
            checkpoint::write(out, &model, &optim, &state)?;
            last_checkpoint = Some(step);
            on_event(Event::Checkpoint { step });
        }
        if interrupted && !last {
            return Ok(TrainReport {
                step,
                total,
                interrupted: true,
                last_loss,
                best,
                model_dir: model_dir.is_dir().then_some(model_dir),
            });
        }
    }
    drop(stream);
    // Without validation the run's model is the final one.
    if best.is_none() && !wrote_model {
        if !checkpoint::weights_finite(&model) {
            return Err(TrainError::NonFiniteWeights {
                step,
                checkpoint: last_checkpoint,
            });
        }
        write_model_dir(out, &model)?;
    }
    Ok(TrainReport {
        step,
        total,
        interrupted: false,
        last_loss,
        best,
        model_dir: Some(model_dir),
    })
}
