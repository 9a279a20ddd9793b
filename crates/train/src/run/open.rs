//! Opening a run: the config and its inputs checked, the run directory
//! created (fresh) or checked against what it was made from (resume), the
//! validation sets loaded, and the model, optimizer and training state
//! restored from the newest checkpoint or made fresh.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use rpf_core::{ImageSize, fsio};
use rpf_eval::manifest::EvalManifest;
use rpf_model::burn::grad_clipping::GradientClippingConfig;
use rpf_model::burn::optim::{AdamConfig, ModuleOptimizer};
use rpf_model::burn::tensor::Device;
use rpf_model::{ModelCard, RpfModel};
use rpf_scenes::{Camera, Scene};
use rpf_shards::{DatasetManifest, EpisodeRecord};

use super::{
    CONFIG_FILE, DatasetRef, InitRef, Mode, RUN_FILE, RUN_FORMAT, RunRecord, VAL_EPISODES_FILE,
    code_version, invalid,
};
use crate::checkpoint::{self, TrainState};
use crate::config::TrainConfig;
use crate::data::{DataOrder, DatasetSource, read_shard};
use crate::error::{TrainError, io_err, serialise_err};
use crate::validate;

/// An opened run, ready to step.
pub(super) struct Opened {
    /// Its record (`RUN_DIR/run.json`).
    pub record: RunRecord,
    /// The training dataset.
    pub manifest: DatasetManifest,
    /// The size of its images (the model's).
    pub image: ImageSize,
    /// What validation runs on.
    pub val: Validation,
    /// The model, on the training device.
    pub model: RpfModel,
    /// The optimizer with its state.
    pub optim: ModuleOptimizer,
    /// The data order.
    pub order: DataOrder,
    /// The state of the checkpoint resumed from, if any.
    pub start: Option<TrainState>,
}

/// What validation runs on.
pub(super) struct Validation {
    /// The frozen closed-loop episodes (`RUN_DIR/val-episodes.json`).
    pub closed_loop: Option<EvalManifest>,
    /// Their scenes, by id.
    pub scenes: BTreeMap<String, Scene>,
    /// The episodes of the validation loss.
    pub episodes: Vec<EpisodeRecord>,
}

/// The datasets of a run, read and checked against the model's image size
/// before any file of the run is written.
struct Inputs {
    manifest: DatasetManifest,
    val: Option<(PathBuf, DatasetManifest)>,
    image: ImageSize,
}

/// Open the run in `out`: fresh or resumed (see the module docs).
pub(super) fn open(
    cfg: &TrainConfig,
    out: &Path,
    mode: Mode,
    device: &Device,
) -> Result<Opened, TrainError> {
    cfg.check()
        .map_err(|m| invalid("train config", &out.join(CONFIG_FILE), m))?;
    let inputs = resolve_inputs(cfg)?;
    let (record, closed_loop) = match mode {
        Mode::Fresh => create(cfg, out, &inputs)?,
        Mode::Resume => reopen(cfg, out, &inputs)?,
    };
    let val = validation_sets(cfg, out, &inputs, closed_loop)?;
    let found = match mode {
        Mode::Resume => checkpoint::find(out),
        Mode::Fresh => None,
    };
    let (model, optim, start) = restore(cfg, found, &record, device)?;
    let order = DataOrder::new(
        cfg.seed,
        inputs.manifest.shards.clone(),
        cfg.data.window_shards,
    );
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
    Ok(Opened {
        record,
        manifest: inputs.manifest,
        image: inputs.image,
        val,
        model,
        optim,
        order,
        start,
    })
}

fn read_manifest(path: &Path) -> Result<DatasetManifest, TrainError> {
    DatasetManifest::read(path).map_err(TrainError::Manifest)
}

/// Check that a dataset's images have the model's size.
fn check_image_size(m: &DatasetManifest, path: &Path, image: ImageSize) -> Result<(), TrainError> {
    let found = m
        .image_size()
        .map_err(|e| invalid("dataset manifest", path, e.to_string()))?;
    image
        .expect("the model", found)
        .map_err(|source| TrainError::Resolution {
            dataset: m.name.clone(),
            source,
            path: path.to_path_buf(),
        })
}

fn resolve_inputs(cfg: &TrainConfig) -> Result<Inputs, TrainError> {
    let image = cfg.model_config().image_size();
    let manifest = read_manifest(&cfg.data.manifest)?;
    check_image_size(&manifest, &cfg.data.manifest, image)?;
    let val = match &cfg.val.manifest {
        Some(p) if cfg.val.every > 0 => {
            let m = read_manifest(p)?;
            check_image_size(&m, p, image)?;
            Some((p.clone(), m))
        }
        _ => None,
    };
    Ok(Inputs {
        manifest,
        val,
        image,
    })
}

fn closed_loop_on(cfg: &TrainConfig) -> bool {
    cfg.val.every > 0 && cfg.val.closed_loop_episodes > 0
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

/// A new run in `out`: the run directory, the frozen closed-loop episodes,
/// the resolved config and the run record.
fn create(
    cfg: &TrainConfig,
    out: &Path,
    inputs: &Inputs,
) -> Result<(RunRecord, Option<EvalManifest>), TrainError> {
    let run_path = out.join(RUN_FILE);
    if run_path.exists() {
        return Err(invalid(
            "run directory",
            &run_path,
            "it already holds a run: pass --resume to continue it, or choose another output directory".into(),
        ));
    }
    // The starting model is loaded (and checked against the config)
    // before the run directory is made.
    let (_, start) = starting_model(cfg, &Device::flex())?;
    let (init, init_phi) = match start {
        Some((Start::Init, r)) => (Some(r), None),
        Some((Start::Phi, r)) => (None, Some(r)),
        None => (None, None),
    };
    std::fs::create_dir_all(out).map_err(io_err("creating run directory", out))?;
    let closed_loop = if closed_loop_on(cfg) {
        // At the training data's camera.
        let camera: Camera = inputs
            .manifest
            .config_section("camera")
            .map_err(|e| invalid("dataset manifest", &cfg.data.manifest, e.to_string()))?;
        let m = validate::freeze_closed_loop(
            cfg.val.closed_loop_episodes,
            cfg.val.closed_loop_houses,
            &cfg.val.scenes,
            &camera,
        )?;
        m.write(&out.join(VAL_EPISODES_FILE))?;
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
        val_episodes_hash: closed_loop.as_ref().map(|m| m.hash()),
        init,
        init_phi,
        code_version: code_version(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
    };
    let mut json =
        serde_json::to_vec_pretty(&record).map_err(serialise_err("the run record", &run_path))?;
    json.push(b'\n');
    fsio::atomic_write(&run_path, &json)?;
    Ok((record, closed_loop))
}

fn read_run(path: &Path) -> Result<RunRecord, TrainError> {
    let bytes = fsio::read(path)?;
    serde_json::from_slice(&bytes).map_err(|e| invalid("run record", path, e.to_string()))
}

/// The run in `out`, checked against what it was made from: the config,
/// the datasets and the frozen closed-loop episodes.
fn reopen(
    cfg: &TrainConfig,
    out: &Path,
    inputs: &Inputs,
) -> Result<(RunRecord, Option<EvalManifest>), TrainError> {
    let run_path = out.join(RUN_FILE);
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
    let closed_loop = if closed_loop_on(cfg) {
        let val_path = out.join(VAL_EPISODES_FILE);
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
    Ok((record, closed_loop))
}

/// The scenes of the closed-loop episodes and the episodes of the
/// validation loss.
fn validation_sets(
    cfg: &TrainConfig,
    out: &Path,
    inputs: &Inputs,
    closed_loop: Option<EvalManifest>,
) -> Result<Validation, TrainError> {
    let scenes = match &closed_loop {
        Some(m) => {
            rpf_eval::resolve::resolve_all(m, &cfg.val.scenes, &out.join(VAL_EPISODES_FILE))?
        }
        None => BTreeMap::new(),
    };
    let episodes = match &inputs.val {
        Some((_, m)) => first_episodes(m, &cfg.data.datasets, inputs.image, cfg.val.loss_episodes)?,
        None => Vec::new(),
    };
    Ok(Validation {
        closed_loop,
        scenes,
        episodes,
    })
}

/// The first `n` episodes of a manifest, in manifest order.
fn first_episodes(
    m: &DatasetManifest,
    datasets: &Path,
    image: ImageSize,
    n: usize,
) -> Result<Vec<EpisodeRecord>, TrainError> {
    let source = DatasetSource::new(m, datasets, image);
    let never = AtomicBool::new(false);
    let mut out = Vec::new();
    for e in &m.shards {
        if out.len() >= n {
            break;
        }
        let (name, dir) = source.locate(e);
        let mut eps = read_shard(&dir, name, e, image, &never)?;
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

/// Which saved model a run starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Start {
    /// Every weight (`model.init`).
    Init,
    /// phi's weights in a fresh model (`model.init_phi`).
    Phi,
}

/// The model a run starts from before its first step: `model.init`'s,
/// fresh weights with `model.init_phi`'s phi, or fresh weights; with what
/// it was started from (for the run record).
fn starting_model(
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(RpfModel, Option<(Start, InitRef)>), TrainError> {
    let from = |dir: &PathBuf, card: &ModelCard| InitRef {
        dir: dir.clone(),
        weights_blake3: card.weights_blake3,
    };
    if let Some(dir) = &cfg.model.init {
        let (model, card) = load_init(cfg, dir, device)?;
        return Ok((model, Some((Start::Init, from(dir, &card)))));
    }
    let fresh = RpfModel::new(&cfg.model_config(), device)?;
    let Some(dir) = &cfg.model.init_phi else {
        return Ok((fresh, None));
    };
    let card = RpfModel::read_card(dir).map_err(saved(dir))?;
    let source = RpfModel::load(dir, device).map_err(saved(dir))?;
    let model = fresh
        .with_phi_from(&source)
        .map_err(|e| invalid("model.init_phi", dir, e.to_string()))?;
    Ok((model, Some((Start::Phi, from(dir, &card)))))
}

/// A saved model directory's error.
fn saved(dir: &Path) -> impl Fn(rpf_model::ModelError) -> TrainError + '_ {
    move |source| TrainError::SavedModel {
        source,
        path: dir.to_path_buf(),
    }
}

/// The model of `model.init`, checked against the config's architecture.
fn load_init(
    cfg: &TrainConfig,
    dir: &Path,
    device: &Device,
) -> Result<(RpfModel, ModelCard), TrainError> {
    let saved = saved(dir);
    let card = RpfModel::read_card(dir).map_err(&saved)?;
    let want = cfg.model_config();
    if card.config.clone().with_seed(want.seed) != want {
        return Err(invalid(
            "initial model",
            dir,
            format!(
                "it is a {} {} model at {}x{}, the config asks for {} {} at {} (or other sizes differ)",
                card.variant,
                card.widths,
                card.resolution[1],
                card.resolution[0],
                want.variant,
                want.widths_label(),
                want.image_size(),
            ),
        ));
    }
    let model = RpfModel::load(dir, device).map_err(saved)?;
    Ok((model, card))
}

/// The model, optimizer and state to start from: the checkpoint `found`
/// (which must belong to the run), or else the starting model
/// ([`starting_model`], whose saved weights must be those the run was
/// started with).
fn restore(
    cfg: &TrainConfig,
    found: Option<PathBuf>,
    record: &RunRecord,
    device: &Device,
) -> Result<(RpfModel, ModuleOptimizer, Option<TrainState>), TrainError> {
    if let Some(dir) = found {
        let l = checkpoint::read(&dir, device, optimizer(cfg))?;
        if l.state.config_hash != record.config_hash || l.state.dataset_hash != record.dataset.hash
        {
            return Err(invalid(
                "checkpoint",
                &dir,
                "it was written by another run (config or dataset hash differs)".into(),
            ));
        }
        return Ok((l.model, l.optimizer, Some(l.state)));
    }
    let (model, start) = starting_model(cfg, device)?;
    if let Some((kind, found)) = start {
        let (recorded, what) = match kind {
            Start::Init => (&record.init, "initial model"),
            Start::Phi => (&record.init_phi, "model.init_phi"),
        };
        if recorded.as_ref().map(|i| i.weights_blake3) != Some(found.weights_blake3) {
            return Err(invalid(
                what,
                &found.dir,
                "its weights changed since the run was started".into(),
            ));
        }
    }
    Ok((model, optimizer(cfg), None))
}
