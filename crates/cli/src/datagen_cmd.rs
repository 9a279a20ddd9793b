//! `rpf datagen ...`.

use std::ops::Range;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rpf_datagen::config::DatagenConfig;
use rpf_datagen::policy::Behaviour;
use rpf_datagen::run::{self, RunOptions};
use rpf_shards::manifest::{DatasetManifest, ShardStatus};

use rpf_eval::RpfPolicy;

use crate::progress::progress_bar;

/// Make, check and assemble training datasets.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct DatagenArgs {
    #[command(subcommand)]
    command: Option<DatagenCommand>,
    #[command(flatten)]
    make: MakeArgs,
}

#[derive(Debug, Args)]
struct Locations {
    /// Root of datasets (shards go to <datasets>/<name>/shards/).
    #[arg(long, default_value = "datasets")]
    datasets: PathBuf,
    /// Directory of dataset manifests (<manifests>/<name>.json).
    #[arg(long, default_value = "manifests/datasets")]
    manifests: PathBuf,
}

/// The behaviour policy of the roll-outs.
#[derive(Debug, Args)]
struct PolicyArgs {
    /// Saved model directory (e.g. RUN_DIR/model of `rpf train`) that drives
    /// the roll-outs, mixed with the expert by --beta (a DAgger round). Its
    /// weights hash and beta are part of the shard keys.
    #[arg(long, value_name = "MODEL_DIR")]
    policy_checkpoint: Option<PathBuf>,
    /// Probability that the expert acts at a step when --policy-checkpoint is given.
    #[arg(long, default_value_t = 0.5, requires = "policy_checkpoint")]
    beta: f64,
    /// Dataset name instead of the config's (e.g. `default-dagger1`), so a
    /// DAgger round gets its own shards directory and manifest.
    #[arg(long)]
    name: Option<String>,
}

impl PolicyArgs {
    fn load(&self, cfg: &mut DatagenConfig) -> Result<Option<RpfPolicy>> {
        if let Some(n) = &self.name {
            cfg.name = n.clone();
        }
        if !(0.0..=1.0).contains(&self.beta) {
            bail!("--beta {} must be a probability in [0, 1]", self.beta);
        }
        let Some(dir) = &self.policy_checkpoint else {
            return Ok(None);
        };
        let p = RpfPolicy::load(dir)?;
        p.image_size()
            .expect("the policy checkpoint", cfg.camera.size())
            .with_context(|| format!("{} with datagen camera", dir.display()))?;
        Ok(Some(p))
    }
}

fn behaviour<'a>(cfg: &DatagenConfig, policy: Option<&'a RpfPolicy>, beta: f64) -> Behaviour<'a> {
    let learned = policy.map(|p| p as &dyn rpf_sim::policy::Policy);
    Behaviour::mixed(learned, beta, cfg.behaviour.random_action_rate)
}

#[derive(Debug, Args)]
struct MakeArgs {
    /// Datagen config (configs/datagen/*.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Only make shards A..B (for job arrays); combine with `rpf datagen gather`.
    #[arg(long, value_parser = parse_range)]
    shards: Option<Range<u32>>,
    /// Delete shard files that the config no longer owns.
    #[arg(long)]
    prune: bool,
    #[command(flatten)]
    policy: PolicyArgs,
    #[command(flatten)]
    loc: Locations,
}

#[derive(Debug, Subcommand)]
enum DatagenCommand {
    /// Check every shard of a manifest against its content hash; names the bad ones.
    Verify {
        /// Dataset manifest.
        #[arg(long)]
        manifest: PathBuf,
        /// Root of datasets.
        #[arg(long, default_value = "datasets")]
        datasets: PathBuf,
    },
    /// What a dataset's roll-outs did: executed actions that were good (a
    /// beta-0 DAgger round: the learner's accuracy on its own roll-outs),
    /// collisions, stays, episodes ending near the goal.
    Stats {
        /// Dataset manifest (an aggregate one too).
        #[arg(long)]
        manifest: PathBuf,
        /// Root of datasets.
        #[arg(long, default_value = "datasets")]
        datasets: PathBuf,
        /// Print JSON instead of a line.
        #[arg(long)]
        json: bool,
    },
    /// Build the manifest from shards made anywhere (e.g. by several jobs).
    Gather {
        /// Datagen config.
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        policy: PolicyArgs,
        #[command(flatten)]
        loc: Locations,
    },
}

fn parse_range(s: &str) -> Result<Range<u32>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("{s:?}: expected A..B"))?;
    let a: u32 = a.trim().parse().map_err(|e| format!("{s:?}: {e}"))?;
    let b: u32 = b.trim().parse().map_err(|e| format!("{s:?}: {e}"))?;
    if a >= b {
        return Err(format!("{s:?}: empty range"));
    }
    Ok(a..b)
}

fn read_config(path: &std::path::Path) -> Result<DatagenConfig> {
    DatagenConfig::read(path).with_context(|| format!("reading datagen config {}", path.display()))
}

#[allow(clippy::print_stdout)]
pub fn run(args: DatagenArgs) -> Result<()> {
    match args.command {
        Some(DatagenCommand::Verify { manifest, datasets }) => {
            let m = DatasetManifest::read(&manifest)
                .with_context(|| format!("reading {}", manifest.display()))?;
            let dir = datasets.join(&m.name);
            let bad = run::verify(&m, &dir);
            for (e, status) in &bad {
                let what = match status {
                    ShardStatus::Ok => continue,
                    ShardStatus::Missing => "missing".to_string(),
                    ShardStatus::HashMismatch { found } => format!(
                        "content hash {} != {}",
                        found.short(16),
                        e.file_hash.short(16)
                    ),
                    ShardStatus::Unreadable(m) => m.clone(),
                };
                println!(
                    "BAD shard {} ({}): {what}",
                    e.index,
                    rpf_shards::manifest::shard_path(&dir, &e.key).display()
                );
            }
            if !bad.is_empty() {
                bail!(
                    "{} of {} shards of {} failed verification",
                    bad.len(),
                    m.shards.len(),
                    m.name
                );
            }
            println!(
                "{}: {} shards, {} episodes: all verify",
                m.name,
                m.shards.len(),
                m.rows()
            );
        }
        Some(DatagenCommand::Stats {
            manifest,
            datasets,
            json,
        }) => {
            let m = DatasetManifest::read(&manifest)
                .with_context(|| format!("reading {}", manifest.display()))?;
            let s = rpf_datagen::stats::dataset_stats(&m, &datasets)
                .with_context(|| format!("reading the shards of {}", manifest.display()))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                println!(
                    "{}: {} episodes ({} homing), {} steps: executed action good {:.3}, collisions {:.3} of steps, {:.2} stays per episode, {:.3} ended within 0.8 m of the goal",
                    m.name,
                    s.episodes,
                    s.homing,
                    s.steps,
                    s.good_executed,
                    s.collisions,
                    s.stays_per_episode,
                    s.ended_near_goal
                );
            }
        }
        Some(DatagenCommand::Gather {
            config,
            policy,
            loc,
        }) => {
            let mut cfg = read_config(&config)?;
            let learned = policy.load(&mut cfg)?;
            let opts = RunOptions {
                datasets: loc.datasets,
                manifests: loc.manifests,
                ..RunOptions::default()
            };
            let m = run::gather(&cfg, &behaviour(&cfg, learned.as_ref(), policy.beta), &opts)
                .with_context(|| format!("gathering dataset {}", cfg.name))?;
            println!(
                "{}: {} shards, {} episodes -> {}",
                m.name,
                m.shards.len(),
                m.rows(),
                opts.manifest_path(&cfg).display()
            );
        }
        None => {
            let Some(config) = args.make.config else {
                bail!("rpf datagen needs --config FILE (or a subcommand: verify, gather)");
            };
            let mut cfg = read_config(&config)?;
            let learned = args.make.policy.load(&mut cfg)?;
            let behaviour = behaviour(&cfg, learned.as_ref(), args.make.policy.beta);
            let opts = RunOptions {
                datasets: args.make.loc.datasets,
                manifests: args.make.loc.manifests,
                shards: args.make.shards,
                prune: args.make.prune,
            };
            let range = opts.shards.clone().unwrap_or(0..cfg.shard_count());
            let total = u64::from(range.end - range.start) * u64::from(cfg.episodes_per_shard);
            let bar = progress_bar(total, &format!("episodes ({})", cfg.name));
            let report = run::run(&cfg, &behaviour, &opts, &|n| bar.inc(n)).with_context(|| {
                format!("making dataset {} from {}", cfg.name, config.display())
            })?;
            bar.finish_and_clear();
            println!(
                "{}: {} shards built, {} skipped (already made and verified); {} episodes in {:.1} s ({:.1} episodes/s, {:.1} MB)",
                cfg.name,
                report.built.len(),
                report.skipped.len(),
                report.episodes,
                report.seconds,
                report.episodes as f64 / report.seconds.max(1e-9),
                report.bytes as f64 / 1e6
            );
            for f in &report.stale {
                println!(
                    "stale: {} (not part of this config; --prune deletes it)",
                    f.display()
                );
            }
            for f in &report.pruned {
                println!("pruned: {}", f.display());
            }
            if let Some(m) = report.manifest {
                println!("manifest: {}", m.display());
            }
        }
    }
    Ok(())
}
