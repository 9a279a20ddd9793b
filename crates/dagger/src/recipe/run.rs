//! Running a recipe's phases.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rpf_core::ContentHash;
use rpf_datagen::config::DatagenConfig;
use rpf_datagen::run::RunOptions;
use rpf_datagen::stats::DatasetStats;
use rpf_eval::{EvalManifest, RpfPolicy};
use rpf_model::burn::tensor::Device;
use rpf_model::{RpfModel, Variant};
use rpf_scenes::Scene;
use rpf_shards::DatasetManifest;
use rpf_sim::episode::Task;
use rpf_sim::metrics::BootstrapConfig;
use rpf_train::checkpoint::Best;
use rpf_train::data::DatasetSource;
use rpf_train::features::{ShardFeatures, load_features};
use rpf_train::run::Event;
use rpf_train::{Stop, TrainConfig};
use serde::{Deserialize, Serialize};

use super::config::{Choose, PhaseConfig, PhaseKind, RecipeConfig};
use crate::error::DaggerError;
use crate::run::{DaggerEvent, Rollouts, quoted, roll_out, train_round, write_json};

/// The record of a recipe run, `OUT/recipe.json`.
pub const RECIPE_FILE: &str = "recipe.json";
/// The recipe's final model, `OUT/model` (a copy of the last phase's choice).
pub const MODEL_DIR: &str = "model";
/// Format of `recipe.json`.
pub const RECIPE_FORMAT: u32 = 1;

/// Throughputs on two cores that the time estimates start from (episodes
/// per second), corrected by what the run has measured so far.
mod rate {
    /// A training step of the whole network (configs/train/recipe.toml,
    /// augmented: 1.9-2.3 s per step of 8 measured in the homes recipes;
    /// the 10 used before put a full-network DAgger phase at a third of
    /// its time).
    pub const FULL: f64 = 4.0;
    /// A training step with phi frozen on cached features, of a controller
    /// of the default widths (memory 64, MLP 128, GRU 128).
    pub const FROZEN: f64 = 220.0;
    /// The sum of those widths.
    pub const FROZEN_WIDTH: f64 = 320.0;
    /// How a frozen step's cost grows with that sum: measured 220
    /// episodes/s at 320 and 85 at 640 (memory 128, MLP 256, GRU 256),
    /// 2^1.37 slower at twice the width.
    pub const FROZEN_EXPONENT: f64 = 1.37;
    /// Roll-outs driven by a model.
    pub const ROLLOUTS: f64 = 17.0;
    /// phi over an episode's images into the cache.
    pub const CACHE: f64 = 36.0;
    /// A closed-loop validation episode.
    pub const SELECT: f64 = 25.0;
}

/// A model a phase could keep, and how it did on the selection suites.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Its model directory.
    pub model: PathBuf,
    /// blake3 of its weights.
    pub weights_blake3: ContentHash,
    /// Closed-loop success over the following episodes of the suites.
    pub follow: Option<f64>,
    /// Closed-loop success over the homing episodes of the suites.
    pub home: Option<f64>,
    /// The mean of the two (of the one there is): what is chosen by.
    pub score: f64,
}

/// One training run of a phase (one per round for DAgger phases).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunPart {
    /// The DAgger round within the phase (1-based), if it is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub round: Option<u32>,
    /// The expert's share of the round's roll-outs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beta: Option<f64>,
    /// The round's new data and what its roll-outs did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rollouts: Option<RolloutRecord>,
    /// The round's roll-outs of the recipe's `more_rollouts`, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_rollouts: Vec<RolloutRecord>,
    /// The run directory.
    pub run: PathBuf,
    /// Steps trained.
    pub steps: u64,
    /// Episodes of the data it trained on.
    pub trained_on_episodes: u64,
    /// The in-run validation its `model/` holds.
    pub best: Option<Best>,
}

/// The roll-outs of one round.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutRecord {
    /// Their dataset manifest.
    pub data: PathBuf,
    /// Their episodes.
    pub episodes: u64,
    /// What they did.
    pub stats: DatasetStats,
}

/// The feature cache a phase filled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheRecord {
    /// blake3 of phi's weights (the cache directory's name).
    pub phi: ContentHash,
    /// Shards of the data.
    pub shards: usize,
    /// Shards whose features the session that finished the phase computed
    /// (the rest were in the cache already: this depends on what earlier
    /// sessions and other runs left there).
    pub computed: usize,
}

/// What one phase did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseRecord {
    /// 1-based.
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Its kind.
    pub kind: PhaseKind,
    /// Wall time, seconds (over every session it ran in).
    pub wall_s: f64,
    /// Episodes it added to the data.
    pub new_episodes: u64,
    /// Episodes of the data after it.
    pub data_episodes: u64,
    /// Its training runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub runs: Vec<RunPart>,
    /// The feature cache it filled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache: Option<CacheRecord>,
    /// The models it chose from, on the selection suites.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub candidates: Vec<Candidate>,
    /// The model after it (the next phase starts from it).
    pub chosen: Option<Candidate>,
    /// Everything it makes was there when this run came to it (made by
    /// another run into the same directory, without a record of its own):
    /// its wall time is the time it took to find it, not to make it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub found: bool,
}

/// The data the recipe made before its phases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataRecord {
    /// The expert data's manifest.
    pub expert: PathBuf,
    /// The manifests of the recipe's `more_data`, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more: Vec<PathBuf>,
    /// The episodes of all of it.
    pub episodes: u64,
    /// The validation-loss data's manifest.
    pub val: Option<PathBuf>,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// Time spent in a phase that has not finished.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// The phase (1-based; 0: the data).
    pub phase: usize,
    /// Seconds spent in it so far.
    pub wall_s: f64,
}

/// What a recipe run did, `OUT/recipe.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecipeReport {
    /// Always [`RECIPE_FORMAT`].
    pub format: u32,
    /// The recipe config.
    pub config: PathBuf,
    /// blake3 of the resolved recipe and variant: a run directory holds
    /// one recipe.
    pub config_hash: ContentHash,
    /// The network variant.
    pub variant: Variant,
    /// The saved model whose phi the first phase started from.
    pub start_phi: Option<Candidate>,
    /// The saved model the recipe continued (all its weights).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_model: Option<Candidate>,
    /// The data made first (None until it is).
    pub data: Option<DataRecord>,
    /// The finished phases.
    pub phases: Vec<PhaseRecord>,
    /// The unfinished phase's time so far.
    pub partial: Option<Partial>,
    /// Wall time of the data and every finished phase, seconds.
    pub wall_s: f64,
    /// The recipe's model (`OUT/model`), once every phase is done.
    pub model: Option<Candidate>,
    /// Stopped by the stop request; run again to continue.
    pub interrupted: bool,
    /// The signal that stopped it, if one did.
    pub signal: Option<i32>,
}

/// What a recipe run reports while it works.
#[derive(Debug)]
pub enum RecipeEvent<'a> {
    /// The expert or validation data is being made or checked.
    Data {
        /// Its dataset name.
        dataset: &'a str,
    },
    /// A phase starts.
    Phase {
        /// 1-based.
        index: usize,
        /// Phases of the recipe.
        total: usize,
        /// The phase.
        phase: &'a PhaseConfig,
        /// Estimated seconds left for the whole recipe, this phase included.
        left_s: f64,
    },
    /// A training run starts in this directory.
    Run(&'a Path),
    /// A roll-out or training event (DAgger rounds, training runs).
    Dagger(DaggerEvent<'a>),
    /// The feature file of one shard was read or computed.
    Features(ShardFeatures),
    /// A candidate model is being validated.
    Select {
        /// Its model directory.
        model: &'a Path,
        /// Episodes of the selection suites.
        episodes: usize,
    },
    /// One validation episode finished.
    SelectProgress,
    /// A candidate was validated.
    Selected(&'a Candidate),
    /// A phase finished.
    PhaseDone {
        /// Its record.
        record: &'a PhaseRecord,
        /// Estimated seconds left for the rest of the recipe.
        left_s: f64,
    },
}

/// How a recipe runs.
#[derive(Clone, Debug, Default)]
pub struct RecipeOptions {
    /// Train this network variant (e.g. the twin without visual memory)
    /// instead of the train config's.
    pub variant: Option<Variant>,
}

/// A validation suite, read and with its scenes.
struct Suite {
    manifest: EvalManifest,
    scenes: BTreeMap<String, Scene>,
}

/// What the phases work on.
struct State {
    /// The data so far, in the order it was made.
    parts: Vec<DatasetManifest>,
    /// The manifest of all of it.
    data: PathBuf,
    /// The current model (None before the first phase without start_phi
    /// or start_model).
    model: Option<Candidate>,
    /// `model.*` overrides in force.
    model_overrides: Vec<String>,
    /// DAgger rounds so far over the whole recipe.
    rounds: u32,
}

fn err_config(path: &Path, e: impl std::fmt::Display) -> DaggerError {
    DaggerError::Config {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn read_datagen(path: &Path) -> Result<DatagenConfig, DaggerError> {
    DatagenConfig::read(path).map_err(|e| err_config(path, e))
}

/// A recipe run in `out`: its config and what each part takes.
struct Recipe<'a> {
    cfg: &'a RecipeConfig,
    out: &'a Path,
    variant: Variant,
    base: TrainConfig,
    rollouts: Option<DatagenConfig>,
    more_rollouts: Vec<DatagenConfig>,
    suites: Vec<Suite>,
    val_manifest: Option<PathBuf>,
    /// Units of work this process has done (training steps, shards,
    /// feature files) rather than only finding what an earlier one made.
    work: Cell<u64>,
}

impl Recipe<'_> {
    /// Whether to stop now: on a stop request, once this process has done
    /// some work (so that a run stopped at every chance still progresses:
    /// finding finished work again never counts as a step).
    fn stop_now(&self, stop: &dyn Stop) -> bool {
        self.work.get() > 0 && stop.requested()
    }

    /// Note one unit of work done by this process.
    fn mark_work(&self) {
        self.work.set(self.work.get() + 1);
    }

    /// Forward a roll-out or training event, noting a training step as work.
    fn forward(&self, e: DaggerEvent<'_>, on_event: &mut dyn FnMut(RecipeEvent<'_>)) {
        if matches!(e, DaggerEvent::Train(Event::Step(_))) {
            self.mark_work();
        }
        on_event(RecipeEvent::Dagger(e));
    }

    /// The roll-out configs of a DAgger round: `rollouts`, then
    /// `more_rollouts`.
    fn templates(&self) -> impl Iterator<Item = &DatagenConfig> {
        self.rollouts.iter().chain(&self.more_rollouts)
    }

    /// The name of the dataset `template` rolls out in `round` of `phase`
    /// (the variant's name added for a variant other than RPF).
    fn round_dataset(&self, template: &DatagenConfig, phase: &PhaseConfig, round: u32) -> String {
        let name = format!("{}-{}-r{round}", template.name, phase.name);
        match self.variant {
            Variant::Rpf => name,
            v => format!("{name}-{}", v.name()),
        }
    }

    /// Episodes a DAgger round rolls out.
    fn rollout_episodes(&self) -> u64 {
        self.templates().map(episodes_of).sum()
    }

    fn manifests(&self) -> PathBuf {
        self.out.join("manifests")
    }

    fn datagen_opts(&self) -> RunOptions {
        RunOptions {
            datasets: self.base.data.datasets.clone(),
            manifests: self.manifests(),
            shards: None,
            prune: false,
        }
    }

    fn run_dir(&self, index: usize, phase: &PhaseConfig, round: Option<u32>) -> PathBuf {
        let dir = self.out.join(format!("{index}-{}", phase.name));
        match round {
            Some(r) => dir.join(format!("round-{r}")),
            None => dir,
        }
    }

    /// The train config of a run of phase `index` (1-based) on `data`.
    fn train_config(
        &self,
        index: usize,
        phase: &PhaseConfig,
        round: u32,
        data: &Path,
        model_overrides: &[String],
        start: &Start,
    ) -> Result<TrainConfig, DaggerError> {
        let mut o: Vec<String> = model_overrides.to_vec();
        o.extend(phase.model.iter().cloned());
        o.extend(phase.set.iter().cloned());
        o.push(format!("model.variant=\"{}\"", self.variant.name()));
        o.push(format!("data.manifest={}", quoted(data)));
        o.push(format!("steps={}", phase.steps.max(1)));
        let seed = self.base.seed + 1000 * index as u64 + u64::from(round);
        o.push(format!("seed={seed}"));
        if let Some(v) = &self.val_manifest {
            o.push(format!("val.manifest={}", quoted(v)));
        }
        let frozen = phase.kind.frozen();
        if frozen {
            o.push(format!("features.cache={}", quoted(&self.cfg.features)));
        }
        match start {
            Start::Fresh => {}
            Start::Init(m) => o.push(format!("model.init={}", quoted(m))),
            Start::Phi(m) => o.push(format!("model.init_phi={}", quoted(m))),
        }
        self.cfg.read_train(&o)
    }

    /// Validate a model on the selection suites (results under `OUT/val`,
    /// reused when they exist).
    fn select(
        &self,
        model: &Path,
        on_event: &mut dyn FnMut(RecipeEvent<'_>),
    ) -> Result<Candidate, DaggerError> {
        let eval_err = |e: rpf_eval::EvalError| DaggerError::Model {
            model: model.to_path_buf(),
            source: Box::new(e),
        };
        let policy = RpfPolicy::load(model).map_err(eval_err)?;
        let bootstrap = BootstrapConfig {
            resamples: 1000,
            seed: 0,
        };
        let val = self.out.join("val");
        let episodes = self
            .suites
            .iter()
            .map(|s| rpf_eval::run::supported(&s.manifest, &policy))
            .sum();
        on_event(RecipeEvent::Select { model, episodes });
        let mut tally = [(0.0, 0usize); 2];
        for s in &self.suites {
            let m = &s.manifest;
            let results = match rpf_eval::run::existing_results(&val, m, &policy, &bootstrap)
                .map_err(eval_err)?
            {
                Some(json) => rpf_eval::run::read_results(&json).map_err(eval_err)?,
                None => {
                    let (tx, rx) = std::sync::mpsc::channel::<()>();
                    let done = std::thread::scope(|scope| {
                        let worker = scope.spawn(|| {
                            let tx = std::sync::Mutex::new(tx);
                            rpf_eval::run::evaluate(m, &s.scenes, &policy, &bootstrap, &|| {
                                // A closed receiver only means nobody listens.
                                let _ = tx.lock().map(|t| t.send(()));
                            })
                        });
                        for () in rx {
                            on_event(RecipeEvent::SelectProgress);
                        }
                        worker.join()
                    });
                    let (results, eps) = match done {
                        Ok(r) => r.map_err(eval_err)?,
                        Err(panic) => std::panic::resume_unwind(panic),
                    };
                    rpf_eval::run::write_results(&val, &results, &eps).map_err(eval_err)?;
                    results
                }
            };
            for setting in &results.settings {
                let Some(a) = &setting.aggregate else {
                    continue;
                };
                let t = match setting.setting.task {
                    Task::Follow => 0,
                    Task::Home => 1,
                };
                tally[t].0 += a.success.value * a.episodes as f64;
                tally[t].1 += a.episodes;
            }
        }
        let rate = |(s, n): (f64, usize)| (n > 0).then(|| s / n as f64);
        let (follow, home) = (rate(tally[0]), rate(tally[1]));
        let got: Vec<f64> = [follow, home].into_iter().flatten().collect();
        let score = got.iter().sum::<f64>() / got.len().max(1) as f64;
        let c = Candidate {
            model: model.to_path_buf(),
            weights_blake3: policy.weights_hash(),
            follow,
            home,
            score,
        };
        on_event(RecipeEvent::Selected(&c));
        Ok(c)
    }

    /// The estimated seconds of phase `i` (0-based) when the data holds
    /// `data_episodes`.
    fn estimate_s(&self, i: usize, data_episodes: u64) -> f64 {
        let phase = &self.cfg.phase[i];
        let batch = override_value(&phase.set, "batch_size").unwrap_or(self.base.batch_size as f64);
        // The controller's widths in force: the base config's, then every
        // phase's `model` overrides up to this one, the last one winning.
        let m = &self.base.model.config;
        let overrides: Vec<String> = self.cfg.phase[..=i]
            .iter()
            .flat_map(|p| p.model.iter().cloned())
            .collect();
        let width: f64 = [
            ("model.memory_dim", m.memory_dim),
            ("model.mlp_hidden", m.mlp_hidden),
            ("model.gru_hidden", m.gru_hidden),
        ]
        .iter()
        .map(|&(k, d)| override_value(&overrides, k).unwrap_or(d as f64))
        .sum();
        let frozen_rate = frozen_rate(width);
        // Every rate is one of episodes of the base length (J = 30, T =
        // 40): an episode of T steps costs T / 40 of one.
        let select_eps: f64 = self
            .suites
            .iter()
            .flat_map(|s| &s.manifest.episodes)
            .map(|e| f64::from(e.episode.t) / BASE_T)
            .sum::<f64>()
            / rate::SELECT;
        let rollout_eps = self.rollout_episodes() as f64;
        let rollout_len = if rollout_eps > 0.0 {
            self.templates()
                .map(|r| episodes_of(r) as f64 * mean_length(r))
                .sum::<f64>()
                / rollout_eps
        } else {
            1.0
        };
        let rounds = phase.beta.len() as f64;
        // The rounds train on the data so far and the roll-outs added to
        // it, half of the phase's on average.
        let added = rollout_eps * rounds / 2.0;
        let train_len = if phase.beta.is_empty() || data_episodes as f64 + added == 0.0 {
            1.0
        } else {
            (data_episodes as f64 + added * rollout_len) / (data_episodes as f64 + added)
        };
        let train = phase.steps as f64 * batch * train_len
            / if phase.kind.frozen() {
                frozen_rate
            } else {
                rate::FULL
            };
        let cache = data_episodes as f64 / rate::CACHE;
        let rollouts = rollout_eps * rollout_len;
        match phase.kind {
            PhaseKind::Train | PhaseKind::Frozen => train + 2.0 * select_eps,
            PhaseKind::Refresh => train + cache + 2.0 * select_eps,
            PhaseKind::Cache => cache,
            PhaseKind::Dagger => rounds * (rollouts / rate::ROLLOUTS + train + select_eps),
            PhaseKind::FrozenDagger => {
                rounds * (rollouts / rate::ROLLOUTS + rollouts / rate::CACHE + train + select_eps)
            }
        }
    }

    /// Estimated seconds of phases `from..` (0-based), the data holding
    /// `data_episodes` at `from`.
    fn left_s(&self, from: usize, mut data_episodes: u64) -> f64 {
        let per_round = self.rollout_episodes();
        let mut s = 0.0;
        for (i, p) in self.cfg.phase.iter().enumerate().skip(from) {
            s += self.estimate_s(i, data_episodes);
            data_episodes += per_round * p.beta.len() as u64;
        }
        s
    }
}

/// Episodes a datagen config makes.
fn episodes_of(cfg: &DatagenConfig) -> u64 {
    u64::from(cfg.shard_count()) * u64::from(cfg.episodes_per_shard)
}

/// Execution steps of an episode of the base length the rates are
/// measured on (J = 30, T = ceil(4 J / 3)).
const BASE_T: f64 = 40.0;

/// A dataset's mean episode length in base episodes: its T (or ceil(4 J /
/// 3) of each J it draws from, uniformly) over [`BASE_T`].
fn mean_length(cfg: &DatagenConfig) -> f64 {
    let e = &cfg.episodes;
    let js = e.j.values();
    let t = |j: u32| f64::from(e.t.unwrap_or((4 * j).div_ceil(3)));
    js.iter().map(|&j| t(j)).sum::<f64>() / js.len().max(1) as f64 / BASE_T
}

/// Episodes per second of a frozen step of a controller whose memory,
/// MLP and GRU widths sum to `width`.
fn frozen_rate(width: f64) -> f64 {
    rate::FROZEN / (width / rate::FROZEN_WIDTH).powf(rate::FROZEN_EXPONENT)
}

/// The value of the last `KEY=VALUE` override of `key` in `set`, as a
/// number (None when none sets it or its value is not a number).
fn override_value(set: &[String], key: &str) -> Option<f64> {
    set.iter().rev().find_map(|s| {
        let (k, v) = s.split_once('=')?;
        (k.trim() == key).then(|| v.trim().parse::<f64>().ok())?
    })
}

/// Where a run's weights start.
enum Start {
    /// Fresh weights.
    Fresh,
    /// All of a saved model's (`model.init`).
    Init(PathBuf),
    /// phi's of a saved model, the rest fresh (`model.init_phi`).
    Phi(PathBuf),
}

/// The train runs' model directory of a run.
fn model_of(run: &Path) -> PathBuf {
    run.join("model")
}

/// How much longer the phases run in this process took than estimated
/// (1 before any has).
fn correction(measured: f64, estimated: f64) -> f64 {
    if estimated > 0.0 {
        measured / estimated
    } else {
        1.0
    }
}

/// Copy the chosen model into `OUT/model`.
fn publish(out: &Path, chosen: &Candidate) -> Result<Candidate, DaggerError> {
    let src = chosen.model.clone();
    let io = |op: &'static str, path: &Path| {
        let path = path.to_path_buf();
        move |e: std::io::Error| rpf_train::TrainError::Io(rpf_core::fsio::io_error(op, &path)(e))
    };
    rpf_train::checkpoint::replace_dir(out, MODEL_DIR, rpf_model::CARD_FILE, |tmp| {
        for entry in std::fs::read_dir(&src).map_err(io("reading", &src))? {
            let entry = entry.map_err(io("reading", &src))?;
            let to = tmp.join(entry.file_name());
            std::fs::copy(entry.path(), &to).map_err(io("copying to", &to))?;
        }
        Ok(())
    })
    .map_err(|source| DaggerError::Train {
        round: 0,
        run: out.to_path_buf(),
        source: Box::new(source),
    })?;
    Ok(Candidate {
        model: out.join(MODEL_DIR),
        ..chosen.clone()
    })
}

/// The `model.*` overrides that give a train config the architecture of
/// `start_model` (every field of its config but the variant, which the
/// recipe sets, and the seed, which a run's root seed gives).
fn start_model_overrides(
    cfg: &RecipeConfig,
    config: &Path,
) -> Result<(Vec<String>, Option<Variant>), DaggerError> {
    let Some(dir) = &cfg.start_model else {
        return Ok((Vec::new(), None));
    };
    let card =
        RpfModel::read_card(dir).map_err(|e| err_config(config, format!("start_model: {e}")))?;
    let value = toml::Value::try_from(&card.config)
        .map_err(|e| err_config(config, format!("start_model: {e}")))?;
    let toml::Value::Table(fields) = value else {
        return Err(err_config(config, "start_model: its config is not a table"));
    };
    let overrides = fields
        .iter()
        .filter(|(k, _)| k.as_str() != "variant" && k.as_str() != "seed")
        .map(|(k, v)| format!("model.{k}={v}"))
        .collect();
    Ok((overrides, Some(card.config.variant)))
}

/// Read and check everything the recipe names (see [`run`]); the scenes
/// of the selection suites are resolved (missing houses generated) only
/// when `resolve` is set.
fn open<'a>(
    cfg: &'a RecipeConfig,
    config: &Path,
    opts: &RecipeOptions,
    out: &'a Path,
    resolve: bool,
) -> Result<(Recipe<'a>, Vec<DatagenConfig>, Option<DatagenConfig>), DaggerError> {
    cfg.check().map_err(|m| err_config(config, m))?;
    let base = cfg.read_train(&[])?;
    let (start_overrides, start_variant) = start_model_overrides(cfg, config)?;
    if let (Some(asked), Some(has)) = (opts.variant, start_variant)
        && asked != has
    {
        return Err(err_config(
            config,
            format!(
                "--variant {} cannot continue start_model, a {} model",
                asked.name(),
                has.name()
            ),
        ));
    }
    let variant = opts
        .variant
        .or(start_variant)
        .unwrap_or(base.model.config.variant);
    let data_cfgs = std::iter::once(&cfg.data)
        .chain(&cfg.more_data)
        .map(|p| read_datagen(p))
        .collect::<Result<Vec<_>, _>>()?;
    let val_cfg = cfg.val_data.as_deref().map(read_datagen).transpose()?;
    let rollouts = cfg.rollouts.as_deref().map(read_datagen).transpose()?;
    let more_rollouts = cfg
        .more_rollouts
        .iter()
        .map(|p| read_datagen(p))
        .collect::<Result<Vec<_>, _>>()?;
    // Every dataset a run writes has a name of its own (a round's
    // roll-outs are named after their config).
    let mut names: Vec<(&str, &Path)> = Vec::new();
    let named = data_cfgs
        .iter()
        .zip(std::iter::once(&cfg.data).chain(&cfg.more_data))
        .chain(rollouts.iter().zip(cfg.rollouts.iter()))
        .chain(more_rollouts.iter().zip(&cfg.more_rollouts));
    for (d, path) in named {
        if let Some((_, other)) = names.iter().find(|(n, _)| *n == d.name) {
            return Err(err_config(
                config,
                format!(
                    "{} and {} both name their dataset {:?}: the recipe's datasets need names of their own",
                    other.display(),
                    path.display(),
                    d.name
                ),
            ));
        }
        names.push((&d.name, path));
    }
    let mut suites = Vec::new();
    for path in &cfg.select.suites {
        let manifest = EvalManifest::read(path).map_err(|e| err_config(path, e))?;
        let scenes = if resolve {
            rpf_eval::resolve::resolve_all(&manifest, &cfg.select.scenes, path)
                .map_err(|e| err_config(path, e))?
        } else {
            BTreeMap::new()
        };
        suites.push(Suite { manifest, scenes });
    }
    if let Some(dir) = &cfg.start_phi {
        RpfModel::read_card(dir).map_err(|e| err_config(config, format!("start_phi: {e}")))?;
    }
    let probe = Path::new("recipe-check.json");
    let recipe = Recipe {
        cfg,
        out,
        variant,
        val_manifest: val_cfg
            .as_ref()
            .map(|v| out.join("manifests").join(format!("{}.json", v.name))),
        base,
        rollouts,
        more_rollouts,
        suites,
        work: Cell::new(0),
    };
    // Every phase's train config, with its overrides, before anything runs.
    if recipe.base.model.init.is_some()
        || recipe.base.model.init_phi.is_some()
        || recipe.base.features.is_some()
    {
        return Err(err_config(
            &cfg.train,
            "a recipe's train config sets no model.init, model.init_phi or [features]: the recipe chooses each run's start and which runs freeze phi",
        ));
    }
    let mut model_overrides: Vec<String> = start_overrides;
    for (i, p) in cfg.phase.iter().enumerate() {
        if p.kind.trains() {
            let start = match (i, p.kind, &cfg.start_phi) {
                (0, PhaseKind::Train, _) if cfg.start_model.is_some() => {
                    Start::Init(probe.to_path_buf())
                }
                (0, PhaseKind::Train, None) => Start::Fresh,
                (0, PhaseKind::Train, Some(m)) => Start::Phi(m.clone()),
                _ if p.fresh_controller => Start::Phi(probe.to_path_buf()),
                _ => Start::Init(probe.to_path_buf()),
            };
            recipe.train_config(i + 1, p, 0, probe, &model_overrides, &start)?;
        }
        model_overrides.extend(p.model.iter().cloned());
    }
    Ok((recipe, data_cfgs, val_cfg))
}

/// The checks [`run`] makes before it makes anything: the recipe's values,
/// every config it names, every phase's train config with its overrides,
/// and its selection suites (read, their scenes not resolved).
pub fn check(cfg: &RecipeConfig, config: &Path, opts: &RecipeOptions) -> Result<(), DaggerError> {
    open(cfg, config, opts, Path::new("OUT"), false).map(|_| ())
}

/// Run (or continue) the recipe `cfg` (read from `config`) into `out`.
///
/// Every config the recipe names, every phase's train config with its
/// overrides and every validation suite is read and checked before
/// anything is made. Then the expert and validation data are made (or
/// found), and the phases run in order: each starts from the model the
/// phase before it chose. Everything a phase makes is content-addressed
/// (shards, training runs, feature files, validation results), so a run
/// stopped anywhere and started again with the same command continues
/// where it stopped and ends with what an uninterrupted run makes; the
/// wall time of every finished phase is kept from the session it ran in.
pub fn run(
    cfg: &RecipeConfig,
    config: &Path,
    opts: &RecipeOptions,
    out: &Path,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(RecipeEvent<'_>),
) -> Result<RecipeReport, DaggerError> {
    let (recipe, data_cfgs, val_cfg) = open(cfg, config, opts, out, true)?;
    let variant = recipe.variant;
    let start_phi = match &cfg.start_phi {
        Some(dir) => Some(recipe.select(dir, on_event)?),
        None => None,
    };
    let start_model = match &cfg.start_model {
        Some(dir) => Some(recipe.select(dir, on_event)?),
        None => None,
    };
    let (start_overrides, _) = start_model_overrides(cfg, config)?;

    std::fs::create_dir_all(out).map_err(|e| err_config(out, e))?;
    let config_hash = rpf_core::canonical_hash("rpf recipe v1", &(cfg, variant.name()))
        .expect("a recipe serialises");
    let record_path = out.join(RECIPE_FILE);
    let previous: Option<RecipeReport> = match std::fs::read(&record_path) {
        Ok(bytes) => {
            let r: RecipeReport =
                serde_json::from_slice(&bytes).map_err(|e| err_config(&record_path, e))?;
            if r.config_hash != config_hash {
                return Err(err_config(
                    &record_path,
                    format!(
                        "this directory holds a run of another recipe or variant ({}, {}): choose another --out",
                        r.config.display(),
                        r.variant.name()
                    ),
                ));
            }
            Some(r)
        }
        Err(_) => None,
    };
    // Time already spent in the unit that was interrupted.
    let carried = |unit: usize| {
        previous
            .as_ref()
            .and_then(|p| p.partial)
            .filter(|p| p.phase == unit)
            .map_or(0.0, |p| p.wall_s)
    };
    let mut report = RecipeReport {
        format: RECIPE_FORMAT,
        config: config.to_path_buf(),
        config_hash,
        variant,
        start_phi: start_phi.clone(),
        start_model: start_model.clone(),
        data: None,
        phases: Vec::new(),
        partial: None,
        wall_s: 0.0,
        model: None,
        interrupted: false,
        signal: None,
    };
    let stopped = |mut report: RecipeReport, unit: usize, since: Instant, carried: f64| {
        report.interrupted = true;
        report.signal = stop.signal();
        report.partial = Some(Partial {
            phase: unit,
            wall_s: carried + since.elapsed().as_secs_f64(),
        });
        write_json(&record_path, &report).map(|()| report)
    };

    // The data.
    let t0 = Instant::now();
    let dopts = recipe.datagen_opts();
    let mut expert: Vec<Rollouts> = Vec::new();
    for d in &data_cfgs {
        on_event(RecipeEvent::Data { dataset: &d.name });
        expert.push(roll_out(0, d, None, 1.0, &dopts, &mut |e| {
            on_event(RecipeEvent::Dagger(e))
        })?);
    }
    let mut built: usize = expert.iter().map(|e| e.built).sum();
    if let Some(v) = &val_cfg {
        on_event(RecipeEvent::Data { dataset: &v.name });
        built += roll_out(0, v, None, 1.0, &dopts, &mut |e| {
            on_event(RecipeEvent::Dagger(e))
        })?
        .built;
    }
    if built > 0 {
        recipe.mark_work();
    }
    let data_wall = previous
        .as_ref()
        .and_then(|p| p.data.as_ref())
        .map_or_else(|| carried(0) + t0.elapsed().as_secs_f64(), |d| d.wall_s);
    let parts: Vec<DatasetManifest> = expert.iter().map(|e| e.manifest.clone()).collect();
    // With more expert data, the first phase's data is all of it.
    let data = if parts.len() > 1 {
        let all = DatasetManifest::aggregate(&format!("{}-with-more", data_cfgs[0].name), &parts)?;
        let path = recipe.manifests().join(format!("{}.json", all.name));
        all.write(&path)?;
        path
    } else {
        expert[0].data.clone()
    };
    report.data = Some(DataRecord {
        expert: expert[0].data.clone(),
        more: expert[1..].iter().map(|e| e.data.clone()).collect(),
        episodes: parts.iter().map(|p| p.rows()).sum(),
        val: recipe.val_manifest.clone(),
        wall_s: data_wall,
    });
    report.wall_s = data_wall;
    write_json(&record_path, &report)?;
    if recipe.stop_now(stop) {
        return stopped(report, 1, Instant::now(), carried(1));
    }

    let mut state = State {
        data,
        parts,
        model: start_model.or(start_phi),
        model_overrides: start_overrides,
        rounds: 0,
    };
    // The measured and estimated seconds of the phases run in this process.
    let (mut measured, mut estimated) = (0.0, 0.0);
    let total = cfg.phase.len();
    for (i, phase) in cfg.phase.iter().enumerate() {
        let index = i + 1;
        let t = Instant::now();
        let work_before = recipe.work.get();
        let carried_s = carried(index);
        let episodes_now: u64 = state.parts.iter().map(|p| p.rows()).sum();
        on_event(RecipeEvent::Phase {
            index,
            total,
            phase,
            left_s: correction(measured, estimated) * recipe.left_s(i, episodes_now),
        });
        let done = run_phase(&recipe, index, phase, &mut state, stop, on_event)?;
        let Some(mut record) = done else {
            return stopped(report, index, t, carried_s);
        };
        let took = t.elapsed().as_secs_f64();
        let earlier = previous
            .as_ref()
            .and_then(|p| p.phases.get(i))
            .filter(|r| r.name == record.name);
        record.wall_s = match earlier {
            // Finished in an earlier session: its time then.
            Some(r) => r.wall_s,
            None => {
                // Only phases this process worked in tell how fast it is
                // (one found finished takes seconds whatever its estimate).
                if recipe.work.get() > work_before {
                    measured += took;
                    estimated += recipe.estimate_s(i, episodes_now);
                } else if carried_s == 0.0 {
                    record.found = true;
                }
                carried_s + took
            }
        };
        if let Some(r) = earlier {
            record.found = r.found;
        }
        report.wall_s += record.wall_s;
        let left = if index < total {
            correction(measured, estimated) * recipe.left_s(index, record.data_episodes)
        } else {
            0.0
        };
        report.phases.push(record);
        write_json(&record_path, &report)?;
        on_event(RecipeEvent::PhaseDone {
            record: report.phases.last().expect("just pushed"),
            left_s: left,
        });
        if recipe.stop_now(stop) && index < total {
            return stopped(report, index + 1, Instant::now(), carried(index + 1));
        }
    }
    let chosen = state
        .model
        .as_ref()
        .expect("a checked recipe trains a model");
    report.model = Some(publish(out, chosen)?);
    write_json(&record_path, &report)?;
    Ok(report)
}

/// Run one phase; None when a stop request ended it early.
fn run_phase(
    recipe: &Recipe<'_>,
    index: usize,
    phase: &PhaseConfig,
    state: &mut State,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(RecipeEvent<'_>),
) -> Result<Option<PhaseRecord>, DaggerError> {
    let before: u64 = state.parts.iter().map(|p| p.rows()).sum();
    let mut record = PhaseRecord {
        index,
        name: phase.name.clone(),
        kind: phase.kind,
        wall_s: 0.0,
        new_episodes: 0,
        data_episodes: before,
        runs: Vec::new(),
        cache: None,
        candidates: Vec::new(),
        chosen: state.model.clone(),
        found: false,
    };
    let incoming = state.model.clone();
    let mut trained: Vec<PathBuf> = Vec::new();
    // Rounds' models scored as they came (see below).
    let mut scored: Vec<Candidate> = Vec::new();
    let datasets = recipe.base.data.datasets.clone();
    match phase.kind {
        PhaseKind::Cache => {
            let model = state.model.as_ref().expect("checked: a model before it");
            let Some(c) = cache(recipe, &model.model, &state.data, &datasets, stop, on_event)?
            else {
                return Ok(None);
            };
            record.cache = Some(c);
            return Ok(Some(record));
        }
        PhaseKind::Train | PhaseKind::Frozen | PhaseKind::Refresh => {
            let dir = recipe.run_dir(index, phase, None);
            let from = state.model.as_ref().map(|m| m.model.clone());
            let start = match (phase.kind, phase.fresh_controller, from) {
                // The first phase: fresh weights, phi from start_phi, or
                // all of start_model.
                (PhaseKind::Train, _, Some(m))
                    if index == 1 && recipe.cfg.start_model.is_none() =>
                {
                    Start::Phi(m)
                }
                (_, true, Some(m)) => Start::Phi(m),
                (_, _, Some(m)) => Start::Init(m),
                (_, _, None) => Start::Fresh,
            };
            let c = recipe.train_config(
                index,
                phase,
                0,
                &state.data,
                &state.model_overrides,
                &start,
            )?;
            on_event(RecipeEvent::Run(&dir));
            let episodes = state.parts.iter().map(|p| p.rows()).sum();
            let r = train_round(0, &c, &dir, stop, &mut |e| recipe.forward(e, on_event))?;
            if r.interrupted {
                return Ok(None);
            }
            record.runs.push(RunPart {
                round: None,
                beta: None,
                rollouts: None,
                more_rollouts: Vec::new(),
                run: dir.clone(),
                steps: r.total,
                trained_on_episodes: episodes,
                best: r.best,
            });
            trained.push(model_of(&dir));
        }
        PhaseKind::Dagger | PhaseKind::FrozenDagger => {
            let first = recipe
                .rollouts
                .as_ref()
                .expect("checked: rollouts for rounds");
            let mut current = state
                .model
                .as_ref()
                .map(|m| m.model.clone())
                .expect("checked: a model before it");
            for (k, &beta) in phase.beta.iter().enumerate() {
                let round = u32::try_from(k + 1).expect("few rounds");
                state.rounds += 1;
                // The round's roll-outs of each template: named after it,
                // the phase and the round, seeded by its seed plus the
                // round's number over the whole recipe.
                let mut made: Vec<RolloutRecord> = Vec::new();
                for template in recipe.templates() {
                    let mut rc = template.clone();
                    rc.name = recipe.round_dataset(template, phase, round);
                    rc.seed = template.seed + u64::from(state.rounds);
                    let r = roll_out(
                        state.rounds,
                        &rc,
                        Some(&current),
                        beta,
                        &recipe.datagen_opts(),
                        &mut |e| on_event(RecipeEvent::Dagger(e)),
                    )?;
                    if r.built > 0 {
                        recipe.mark_work();
                    }
                    made.push(RolloutRecord {
                        data: r.data,
                        episodes: r.manifest.rows(),
                        stats: r.stats,
                    });
                    state.parts.push(r.manifest);
                }
                let aggregate = DatasetManifest::aggregate(
                    &format!("{}-all", recipe.round_dataset(first, phase, round)),
                    &state.parts,
                )?;
                let path = recipe.manifests().join(format!("{}.json", aggregate.name));
                aggregate.write(&path)?;
                state.data = path;
                if recipe.stop_now(stop) {
                    return Ok(None);
                }
                let dir = recipe.run_dir(index, phase, Some(round));
                let c = recipe.train_config(
                    index,
                    phase,
                    round,
                    &state.data,
                    &state.model_overrides,
                    &Start::Init(current.clone()),
                )?;
                on_event(RecipeEvent::Run(&dir));
                let r = train_round(round, &c, &dir, stop, &mut |e| recipe.forward(e, on_event))?;
                if r.interrupted {
                    return Ok(None);
                }
                let mut records = made.into_iter();
                record.runs.push(RunPart {
                    round: Some(round),
                    beta: Some(beta),
                    rollouts: records.next(),
                    more_rollouts: records.collect(),
                    run: dir.clone(),
                    steps: r.total,
                    trained_on_episodes: aggregate.rows(),
                    best: r.best,
                });
                current = model_of(&dir);
                trained.push(current.clone());
                if phase.choose == Choose::Best {
                    // Each round's model on the selection suites as soon as
                    // it is trained (the results kept under OUT/val): the
                    // progress shows every round's score, and a stopped
                    // run keeps them.
                    scored.push(recipe.select(&current, on_event)?);
                    if recipe.stop_now(stop) {
                        return Ok(None);
                    }
                }
            }
        }
    }
    state.model_overrides.extend(phase.model.iter().cloned());
    record.data_episodes = state.parts.iter().map(|p| p.rows()).sum();
    record.new_episodes = record.data_episodes - before;

    // The phase's model, chosen on the selection suites.
    let mut candidates = Vec::new();
    // A network that starts new (the first phase, which may take phi of
    // start_phi, or a fresh controller) does not go back to the model it
    // took weights from.
    let starts_new = phase.fresh_controller
        || (index == 1 && phase.kind == PhaseKind::Train && recipe.cfg.start_model.is_none());
    if phase.choose == Choose::Best
        && !starts_new
        && let Some(m) = &incoming
    {
        candidates.push(recipe.select(&m.model, on_event)?);
    }
    let last = trained.len();
    for (k, dir) in trained.iter().enumerate() {
        if phase.choose == Choose::Last && k + 1 < last {
            continue;
        }
        match scored.iter().find(|c| c.model == *dir) {
            Some(c) => candidates.push(c.clone()),
            None => candidates.push(recipe.select(dir, on_event)?),
        }
        if recipe.stop_now(stop) {
            return Ok(None);
        }
    }
    if phase.average {
        // The mean of the phase's start (unless the network started new)
        // and every model it trained.
        let mut members: Vec<PathBuf> = Vec::new();
        if !starts_new && let Some(m) = &incoming {
            members.push(m.model.clone());
        }
        members.extend(trained.iter().cloned());
        if members.len() >= 2 {
            let dir = model_of(&recipe.run_dir(index, phase, None).join("average"));
            average_models(&members, &dir)?;
            candidates.push(recipe.select(&dir, on_event)?);
            if recipe.stop_now(stop) {
                return Ok(None);
            }
        }
    }
    let mut best: Option<&Candidate> = None;
    for c in &candidates {
        if best.is_none_or(|b| c.score > b.score) {
            best = Some(c);
        }
    }
    let chosen = best.cloned().expect("a phase that trains has a candidate");
    state.model = Some(chosen.clone());
    record.chosen = Some(chosen);
    record.candidates = candidates;

    // A refreshed phi: the cache of all the data for the chosen model.
    if phase.kind == PhaseKind::Refresh {
        let m = state.model.as_ref().expect("just chosen").model.clone();
        let Some(c) = cache(recipe, &m, &state.data, &datasets, stop, on_event)? else {
            return Ok(None);
        };
        record.cache = Some(c);
    }
    Ok(Some(record))
}

/// The uniform mean of the weights of the models in `members`, saved in
/// `dir` (rewritten each time: the members are the phase's own models, so
/// a resumed run writes the same bytes).
fn average_models(members: &[PathBuf], dir: &Path) -> Result<(), DaggerError> {
    let device = Device::flex();
    let models: Vec<RpfModel> = members
        .iter()
        .map(|m| {
            RpfModel::load(m, &device).map_err(|e| DaggerError::Model {
                model: m.clone(),
                source: Box::new(e),
            })
        })
        .collect::<Result<_, _>>()?;
    let pairs: Vec<(&RpfModel, f64)> = models.iter().map(|m| (m, 1.0)).collect();
    let model_err = |e: rpf_model::ModelError| DaggerError::Model {
        model: dir.to_path_buf(),
        source: Box::new(e),
    };
    let mean = RpfModel::average(&pairs).map_err(model_err)?;
    mean.save(dir).map_err(model_err)?;
    Ok(())
}

/// phi's features of every image of `data` under the model in `model`,
/// into the feature cache, one shard at a time (a stop request is honoured
/// between shards, every file written being complete); None when a stop
/// request ended it early.
fn cache(
    recipe: &Recipe<'_>,
    model: &Path,
    data: &Path,
    datasets: &Path,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(RecipeEvent<'_>),
) -> Result<Option<CacheRecord>, DaggerError> {
    let model_err = |e: rpf_model::ModelError| DaggerError::Model {
        model: model.to_path_buf(),
        source: Box::new(e),
    };
    let m = RpfModel::load(model, &Device::flex()).map_err(model_err)?;
    let phi = m.phi_hash().map_err(model_err)?;
    let manifest = DatasetManifest::read(data)?;
    let source = DatasetSource::new(&manifest, datasets, m.config().image_size());
    let never = std::sync::atomic::AtomicBool::new(false);
    let total = manifest.shards.len();
    let header = DatasetManifest {
        shards: Vec::new(),
        ..manifest.clone()
    };
    let mut computed = 0;
    for (i, entry) in manifest.shards.iter().enumerate() {
        let path = rpf_train::features::feature_path(&recipe.cfg.features, phi, entry);
        let made = !path.is_file();
        if made {
            let one = DatasetManifest {
                shards: vec![entry.clone()],
                ..header.clone()
            };
            load_features(&m, &one, &source, &recipe.cfg.features, &never, &mut |_| {}).map_err(
                |source| DaggerError::Train {
                    round: 0,
                    run: model.to_path_buf(),
                    source: Box::new(source),
                },
            )?;
            computed += 1;
            recipe.mark_work();
        }
        on_event(RecipeEvent::Features(ShardFeatures {
            done: i + 1,
            total,
            computed: made,
        }));
        if recipe.stop_now(stop) && i + 1 < total {
            return Ok(None);
        }
    }
    Ok(Some(CacheRecord {
        phi,
        shards: total,
        computed,
    }))
}

#[cfg(test)]
mod tests {
    use rpf_datagen::config::Lengths;

    use super::*;

    #[test]
    fn a_wider_controller_is_estimated_at_its_measured_speed() {
        assert!((frozen_rate(320.0) - 220.0).abs() < 1e-9);
        // Memory 128, MLP 256, GRU 256: measured at 85 episodes/s.
        let wide = frozen_rate(640.0);
        assert!((wide - 85.0).abs() < 2.0, "{wide}");
        assert!(frozen_rate(480.0) < 220.0 && frozen_rate(480.0) > wide);
    }

    #[test]
    fn long_roll_outs_are_estimated_at_their_length() {
        let mut cfg: DatagenConfig = toml::from_str(include_str!(
            "../../../../configs/datagen/recipe-rollouts-large.toml"
        ))
        .unwrap();
        // J = 20, 30, 45, 60, 90: T = 27, 40, 60, 80, 120.
        assert!((mean_length(&cfg) - 327.0 / 200.0).abs() < 1e-9);
        cfg.episodes.j = Lengths::One(30);
        assert!((mean_length(&cfg) - 1.0).abs() < 1e-9);
        cfg.episodes.t = Some(80);
        assert!((mean_length(&cfg) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn the_last_override_of_a_key_is_the_one_in_force() {
        let set: Vec<String> = ["batch_size=8", "optim.lr=1e-3", " batch_size = 16 "]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(override_value(&set, "batch_size"), Some(16.0));
        assert_eq!(override_value(&set, "optim.lr"), Some(1e-3));
        assert_eq!(override_value(&set, "steps"), None);
        assert_eq!(
            override_value(&["model.variant=\"rpf\"".into()], "model.variant"),
            None
        );
    }
}
