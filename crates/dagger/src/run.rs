//! Running the rounds.

use std::path::{Path, PathBuf};

use rpf_datagen::config::DatagenConfig;
use rpf_datagen::policy::Behaviour;
use rpf_datagen::run::{self as datagen, RunOptions};
use rpf_datagen::stats::{DatasetStats, dataset_stats};
use rpf_eval::RpfPolicy;
use rpf_shards::DatasetManifest;
use rpf_train::checkpoint::Best;
use rpf_train::run::{Event, Mode, RUN_FILE};
use rpf_train::{Stop, TrainConfig, TrainReport, train};
use serde::{Deserialize, Serialize};

use crate::config::DaggerConfig;
use crate::error::DaggerError;

/// The per-round record of a DAgger run, `OUT/dagger.json`.
pub const DAGGER_FILE: &str = "dagger.json";

/// What one round did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// 0 for the expert-data round.
    pub round: u32,
    /// The expert's share of the actions in its roll-outs (None: round 0,
    /// the train config's own data).
    pub beta: Option<f64>,
    /// The manifest of the round's new data.
    pub data: PathBuf,
    /// Episodes of the round's new data.
    pub episodes: u64,
    /// What the round's roll-outs did (None for round 0): how often the
    /// executed action was good (at beta 0 the learner's accuracy on its
    /// own roll-outs; at beta b about b + (1 - b) times it), collisions,
    /// episodes ending near the goal.
    pub rollouts: Option<DatasetStats>,
    /// The manifest the round trained on (round 0: its own data; later:
    /// the aggregate of rounds 0..=round).
    pub trained_on: PathBuf,
    /// Episodes of that manifest.
    pub trained_on_episodes: u64,
    /// The round's training run.
    pub run: PathBuf,
    /// Steps of the round's training.
    pub steps: u64,
    /// The validation its `model/` holds (step, closed-loop success, loss).
    pub best: Option<Best>,
}

/// What a DAgger run did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaggerReport {
    /// The finished rounds, round 0 first.
    pub rounds: Vec<RoundRecord>,
    /// Stopped by the stop request before the last round finished; run it
    /// again to continue.
    pub interrupted: bool,
    /// The signal that stopped it, if one did.
    pub signal: Option<i32>,
}

impl DaggerReport {
    /// The last finished round's model directory.
    pub fn model(&self) -> Option<PathBuf> {
        self.rounds.last().map(|r| r.run.join("model"))
    }
}

/// What a DAgger run reports while it works.
#[derive(Debug)]
pub enum DaggerEvent<'a> {
    /// A round starts.
    Round {
        /// The round.
        round: u32,
        /// The last round.
        last: u32,
        /// The expert's share (None for round 0).
        beta: Option<f64>,
    },
    /// The round's roll-outs start: `episodes` to make or find.
    Rollouts {
        /// The round.
        round: u32,
        /// The dataset name.
        dataset: &'a str,
        /// Episodes of the dataset.
        episodes: u64,
    },
    /// `n` more roll-out episodes made.
    RolloutProgress(u64),
    /// The round's roll-outs are done.
    RolloutsDone(&'a datagen::RunReport),
    /// An event of the round's training.
    Train(Event<'a>),
    /// A round finished.
    RoundDone(&'a RoundRecord),
}

/// The run directory of a round: `OUT/round-K` (round 0: the config's
/// `round0` when it names one).
pub fn round_dir(cfg: &DaggerConfig, out: &Path, round: u32) -> PathBuf {
    match (&cfg.round0, round) {
        (Some(dir), 0) => dir.clone(),
        _ => out.join(format!("round-{round}")),
    }
}

pub(crate) fn mode(dir: &Path) -> Mode {
    if dir.join(RUN_FILE).is_file() {
        Mode::Resume
    } else {
        Mode::Fresh
    }
}

pub(crate) fn quoted(path: &Path) -> String {
    serde_json::to_string(&path.display().to_string()).expect("a string serialises")
}

pub(crate) fn train_round(
    round: u32,
    cfg: &TrainConfig,
    dir: &Path,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(DaggerEvent<'_>),
) -> Result<TrainReport, DaggerError> {
    train(cfg, dir, mode(dir), stop, &mut |e| {
        on_event(DaggerEvent::Train(e))
    })
    .map_err(|source| DaggerError::Train {
        round,
        run: dir.to_path_buf(),
        source: Box::new(source),
    })
}

fn read_train_config(cfg: &DaggerConfig, overrides: &[String]) -> Result<TrainConfig, DaggerError> {
    TrainConfig::read(&cfg.train, overrides).map_err(|e| DaggerError::Config {
        path: cfg.train.clone(),
        message: e.to_string(),
    })
}

/// Write a record as pretty JSON, atomically.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DaggerError> {
    let mut json = serde_json::to_vec_pretty(value).expect("a record serialises");
    json.push(b'\n');
    rpf_core::fsio::atomic_write(path, &json)?;
    Ok(())
}

/// What one round's roll-outs made.
pub(crate) struct Rollouts {
    /// Their dataset manifest's path.
    pub data: PathBuf,
    /// The manifest.
    pub manifest: DatasetManifest,
    /// What the roll-outs did.
    pub stats: DatasetStats,
    /// Shards made now (the rest existed).
    pub built: usize,
}

/// Roll out the model in `policy_dir` mixed with the expert (`beta`) on
/// the episodes of `rollouts` (its name and seed already the round's),
/// labelling every visited pose: shards under `opts.datasets`, the
/// manifest under `opts.manifests`. Shards that exist and verify are kept.
/// Without a model the expert drives (with the config's random actions).
pub(crate) fn roll_out(
    round: u32,
    rollouts: &DatagenConfig,
    policy_dir: Option<&Path>,
    beta: f64,
    opts: &RunOptions,
    on_event: &mut dyn FnMut(DaggerEvent<'_>),
) -> Result<Rollouts, DaggerError> {
    let rollout_err = |source: Box<dyn std::error::Error + Send + Sync>| DaggerError::Rollouts {
        round,
        policy: policy_dir.map_or_else(|| PathBuf::from("expert"), Path::to_path_buf),
        source,
    };
    let policy = match policy_dir {
        Some(dir) => Some(RpfPolicy::load(dir).map_err(|e| rollout_err(Box::new(e)))?),
        None => None,
    };
    let learned = policy.as_ref().map(|p| p as &dyn rpf_sim::policy::Policy);
    let behaviour = Behaviour::mixed(learned, beta, rollouts.behaviour.random_action_rate);
    on_event(DaggerEvent::Rollouts {
        round,
        dataset: &rollouts.name,
        episodes: u64::from(rollouts.shard_count()) * u64::from(rollouts.episodes_per_shard),
    });
    // Roll-outs of the round run on their own thread pool only through
    // the datagen's rayon loop; progress is forwarded as counts.
    let (tx, rx) = std::sync::mpsc::channel::<u64>();
    let made = std::thread::scope(|s| {
        let worker = s.spawn(|| {
            let tx = std::sync::Mutex::new(tx);
            datagen::run(rollouts, &behaviour, opts, &|n| {
                // A closed receiver only means nobody listens any more.
                let _ = tx.lock().map(|t| t.send(n));
            })
        });
        for n in rx {
            on_event(DaggerEvent::RolloutProgress(n));
        }
        worker.join()
    });
    let made = match made {
        Ok(result) => result.map_err(|e| rollout_err(Box::new(e)))?,
        Err(panic) => std::panic::resume_unwind(panic),
    };
    on_event(DaggerEvent::RolloutsDone(&made));
    let data = opts.manifest_path(rollouts);
    let manifest = DatasetManifest::read(&data)?;
    let stats = dataset_stats(&manifest, &opts.datasets).map_err(|e| rollout_err(Box::new(e)))?;
    Ok(Rollouts {
        data,
        manifest,
        stats,
        built: made.built.len(),
    })
}

/// Run (or continue) the DAgger rounds of `cfg` into `out`: round `k`
/// trains in `OUT/round-k`, its roll-outs' manifest and the aggregate go
/// to `OUT/manifests/`, their shards under the train config's
/// `data.datasets`. A round whose training already finished is kept as it
/// is; an interrupted one resumes from its checkpoint.
pub fn run(
    cfg: &DaggerConfig,
    out: &Path,
    stop: &dyn Stop,
    on_event: &mut dyn FnMut(DaggerEvent<'_>),
) -> Result<DaggerReport, DaggerError> {
    cfg.check().map_err(DaggerError::Invalid)?;
    // Every config a later round needs is read before round 0 trains, so a
    // mistake in one is reported at once, not after round 0's training.
    let template = DatagenConfig::read(&cfg.rollouts).map_err(|e| DaggerError::Config {
        path: cfg.rollouts.clone(),
        message: e.to_string(),
    })?;
    read_train_config(cfg, &cfg.round_overrides)?;
    let last = cfg.rounds();
    let mut report = DaggerReport {
        rounds: Vec::new(),
        interrupted: false,
        signal: None,
    };
    let stopped = |mut report: DaggerReport| {
        report.interrupted = true;
        report.signal = stop.signal();
        report
    };

    // Round 0: the train config as it is.
    on_event(DaggerEvent::Round {
        round: 0,
        last,
        beta: None,
    });
    let base = read_train_config(cfg, &[])?;
    let dir = round_dir(cfg, out, 0);
    let trained = train_round(0, &base, &dir, stop, on_event)?;
    if trained.interrupted {
        return Ok(stopped(report));
    }
    let expert = DatasetManifest::read(&base.data.manifest)?;
    let record = RoundRecord {
        round: 0,
        beta: None,
        data: base.data.manifest.clone(),
        episodes: expert.rows(),
        rollouts: None,
        trained_on: base.data.manifest.clone(),
        trained_on_episodes: expert.rows(),
        run: dir.clone(),
        steps: trained.total,
        best: trained.best,
    };
    on_event(DaggerEvent::RoundDone(&record));
    report.rounds.push(record);
    write_json(&out.join(DAGGER_FILE), &report)?;
    let mut parts = vec![expert];

    let manifests = out.join("manifests");
    for round in 1..=last {
        let beta = cfg.beta[round as usize - 1];
        on_event(DaggerEvent::Round {
            round,
            last,
            beta: Some(beta),
        });
        let previous = round_dir(cfg, out, round - 1);
        let policy_dir = previous.join("model");
        if !policy_dir.is_dir() {
            return Err(DaggerError::NoModel {
                round: round - 1,
                run: previous,
            });
        }
        let mut rollouts = template.clone();
        rollouts.name = format!("{}-r{round}", template.name);
        rollouts.seed = template.seed + u64::from(round);
        let opts = RunOptions {
            datasets: base.data.datasets.clone(),
            manifests: manifests.clone(),
            shards: None,
            prune: false,
        };
        let made = roll_out(round, &rollouts, Some(&policy_dir), beta, &opts, on_event)?;
        let (data, new, stats) = (made.data, made.manifest, made.stats);
        let episodes = new.rows();
        parts.push(new);

        let aggregate = DatasetManifest::aggregate(&format!("{}-all", rollouts.name), &parts)?;
        let aggregate_path = manifests.join(format!("{}.json", aggregate.name));
        aggregate.write(&aggregate_path)?;

        let mut overrides = vec![
            format!("data.manifest={}", quoted(&aggregate_path)),
            format!("steps={}", cfg.steps),
        ];
        overrides.extend(cfg.round_overrides.iter().cloned());
        let mut train_cfg = read_train_config(cfg, &overrides)?;
        // The previous round's model holds every weight, phi included, so
        // a round-0 config that took phi from elsewhere (`model.init_phi`)
        // starts its later rounds from that model alone.
        train_cfg.model.init = Some(policy_dir.clone());
        train_cfg.model.init_phi = None;
        train_cfg.check().map_err(|message| DaggerError::Config {
            path: cfg.train.clone(),
            message,
        })?;
        let dir = round_dir(cfg, out, round);
        let trained = train_round(round, &train_cfg, &dir, stop, on_event)?;
        if trained.interrupted {
            return Ok(stopped(report));
        }
        let record = RoundRecord {
            round,
            beta: Some(beta),
            data,
            episodes,
            rollouts: Some(stats),
            trained_on: aggregate_path,
            trained_on_episodes: aggregate.rows(),
            run: dir,
            steps: trained.total,
            best: trained.best,
        };
        on_event(DaggerEvent::RoundDone(&record));
        report.rounds.push(record);
        write_json(&out.join(DAGGER_FILE), &report)?;
        if stop.requested() {
            return Ok(stopped(report));
        }
    }
    Ok(report)
}
