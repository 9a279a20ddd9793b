//! `rpf eval ...`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rpf_eval::freeze::{self, SuiteChoice};
use rpf_eval::manifest::EvalManifest;
use rpf_eval::policies::{self, PolicyName, StopRule};
use rpf_eval::{report, resolve, run};
use rpf_scenes::Camera;
use rpf_sim::metrics::BootstrapConfig;
use rpf_sim::policy::Policy;

use crate::progress::progress_bar;

/// Freeze, replay and report evaluations.
#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    command: EvalCommand,
}

#[derive(Debug, Subcommand)]
enum EvalCommand {
    /// Sample a suite's episodes on test houses and write its manifest.
    Freeze {
        /// Suite to freeze, or `all`.
        #[arg(long, value_enum)]
        suite: SuiteChoice,
        /// Directory of eval manifests.
        #[arg(long, default_value = "manifests/eval")]
        out: PathBuf,
        /// Root of generated scenes.
        #[arg(long, default_value = "datasets/scenes")]
        scenes: PathBuf,
        /// Observation camera width and height.
        #[arg(long, default_value_t = 64)]
        resolution: u32,
    },
    /// Sample a suite's episodes on your own scene directories (each with a
    /// scene.toml, see `rpf scenes init`) and write its manifest, which
    /// `rpf eval run` replays like the built-in ones.
    FreezeScenes {
        /// Suite name (the manifest is <out>/<name>.json).
        #[arg(long)]
        name: String,
        /// A scene directory; repeat for several.
        #[arg(long = "scene", required = true)]
        scenes: Vec<PathBuf>,
        /// Tasks: follow, home, or both.
        #[arg(long, default_value = "both", value_parser = parse_tasks)]
        task: TaskSet,
        /// Settings: `base` (n = 0.2, J = 30), `noise=N` (actuation noise),
        /// `length=X` (J = 30 X, T = ceil(4 J / 3)) or `r=R` (execution
        /// world variant, demonstrations at 0.5); repeat or separate with
        /// commas for several.
        #[arg(long = "setting", default_value = "base", value_delimiter = ',', value_parser = parse_setting)]
        settings: Vec<(freeze::Axis, f64)>,
        /// Episodes per scene, task and setting.
        #[arg(long, default_value_t = 20)]
        episodes_per_scene: usize,
        /// Seed of the episode sampling.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Directory of eval manifests.
        #[arg(long, default_value = "manifests/eval")]
        out: PathBuf,
        /// Observation camera width and height.
        #[arg(long, default_value_t = 64)]
        resolution: u32,
    },
    /// Replay a manifest with a policy and write its results.
    Run {
        /// Eval manifest.
        #[arg(long)]
        manifest: PathBuf,
        /// Policy (rpf and rpf-<variant> need --checkpoint; rpf-<variant>
        /// checks the model's variant).
        #[arg(long, value_enum)]
        policy: PolicyName,
        /// Saved model directory for learned policies.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Learned policies: stay whenever the network gives stay at least
        /// this probability (default: only when stay is its most likely
        /// action).
        #[arg(long)]
        stop_threshold: Option<f32>,
        /// Learned policies: stay only where the network gives stay at
        /// least this probability, else take its most likely move.
        #[arg(long)]
        stop_confidence: Option<f32>,
        /// Learned policies: stay is a stop (once stayed, stay to the end).
        #[arg(long)]
        stop_latch: bool,
        /// Results directory.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Root of generated scenes (missing houses are regenerated from their seeds).
        #[arg(long, default_value = "datasets/scenes")]
        scenes: PathBuf,
        /// Bootstrap resamples of the confidence intervals.
        #[arg(long, default_value_t = 1000)]
        resamples: u32,
        /// Run even if results for this manifest, policy and weights exist.
        #[arg(long)]
        force: bool,
    },
    /// Write the base table (Markdown) and the sweep plots (PNG, SVG) from results.
    Report {
        /// Results directory (as written by `rpf eval run`).
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "results/report")]
        out: PathBuf,
        /// A trained model to show, as LABEL=DIR (DIR holds model.json; the
        /// label names its column). Repeatable; when given, only these
        /// models' results appear beside the baselines and the expert.
        /// Without it every result appears, checkpoints told apart by their
        /// weights' hash.
        #[arg(long = "model", value_name = "LABEL=DIR")]
        models: Vec<String>,
    },
    /// Draw several noisy roll-outs of policies on one episode over the map.
    Trajectories {
        /// Eval manifest.
        #[arg(long)]
        manifest: PathBuf,
        /// Episode index in the manifest.
        #[arg(long)]
        episode: usize,
        /// Comma-separated policies.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "open-loop,expert"
        )]
        policies: Vec<PolicyName>,
        /// Saved model directory for a learned policy in --policies.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Roll-outs per policy.
        #[arg(long, default_value_t = 5)]
        rollouts: usize,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Root of generated scenes.
        #[arg(long, default_value = "datasets/scenes")]
        scenes: PathBuf,
    },
}

/// The tasks of `--task`.
#[derive(Clone, Debug)]
struct TaskSet(Vec<rpf_sim::episode::Task>);

fn parse_tasks(s: &str) -> Result<TaskSet, String> {
    use rpf_sim::episode::Task;
    match s {
        "both" => Ok(TaskSet(vec![Task::Follow, Task::Home])),
        t => t.parse::<Task>().map(|t| TaskSet(vec![t])),
    }
}

fn parse_setting(s: &str) -> Result<(freeze::Axis, f64), String> {
    let value = |v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("setting {s:?}: {v:?} is not a number"))
    };
    match s.split_once('=') {
        None if s == "base" => Ok((freeze::Axis::Base, 0.0)),
        Some(("noise", v)) => Ok((freeze::Axis::Noise, value(v)?)),
        Some(("length", v)) => {
            let x = value(v)?;
            if x > 0.0 && (f64::from(freeze::BASE_J) * x).round() >= 1.0 {
                Ok((freeze::Axis::PathLength, x))
            } else {
                Err(format!(
                    "setting {s:?}: length is a positive multiple of the base J = {}",
                    freeze::BASE_J
                ))
            }
        }
        Some(("r", v)) => {
            let r = value(v)?;
            if (0.0..=1.0).contains(&r) {
                Ok((freeze::Axis::WorldChange, r))
            } else {
                Err(format!("setting {s:?}: r must lie in [0, 1]"))
            }
        }
        _ => Err(format!(
            "unknown setting {s:?} (expected base, noise=N, length=X or r=R)"
        )),
    }
}

#[allow(clippy::print_stdout)]
fn freeze_one(
    spec: &freeze::SuiteSpec,
    out: &Path,
    scenes_root: &Path,
    resolution: u32,
) -> Result<()> {
    let m = freeze::freeze(spec, scenes_root, &square_camera(resolution))
        .with_context(|| format!("freezing suite {}", spec.name))?;
    write_manifest(&m, out)
}

/// The observation camera at `resolution` x `resolution`.
fn square_camera(resolution: u32) -> Camera {
    Camera {
        width: resolution,
        height: resolution,
        ..Camera::default()
    }
}

/// Write a frozen manifest as `<out>/<name>.json` and say what it holds.
#[allow(clippy::print_stdout)]
fn write_manifest(m: &EvalManifest, out: &Path) -> Result<()> {
    let path = out.join(format!("{}.json", m.name));
    m.write(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "{}: {} episodes in {} settings on {} scenes -> {}",
        m.name,
        m.episodes.len(),
        m.settings.len(),
        m.scenes.len(),
        path.display()
    );
    Ok(())
}

#[allow(clippy::print_stdout)]
pub fn run(args: EvalArgs) -> Result<()> {
    match args.command {
        EvalCommand::Freeze {
            suite,
            out,
            scenes,
            resolution,
        } => {
            for spec in suite.specs() {
                freeze_one(&spec, &out, &scenes, resolution)?;
            }
        }
        EvalCommand::FreezeScenes {
            name,
            scenes,
            task,
            settings,
            episodes_per_scene,
            seed,
            out,
            resolution,
        } => {
            if name.is_empty() || name.contains(['/', '\\']) {
                anyhow::bail!("suite name {name:?} must be non-empty, without slashes");
            }
            let mut all = Vec::new();
            for &t in &task.0 {
                for &(axis, v) in &settings {
                    all.push((t, axis, v));
                }
            }
            let suite = freeze::SceneSuite {
                description: format!(
                    "{} episode(s) per scene and setting on {} user scene(s): {}",
                    episodes_per_scene,
                    scenes.len(),
                    scenes
                        .iter()
                        .map(|d| d.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                name,
                settings: all,
                episodes_per_scene,
                seed,
            };
            let m = freeze::freeze_scenes(&suite, &scenes, &square_camera(resolution))
                .with_context(|| format!("freezing suite {}", suite.name))?;
            write_manifest(&m, &out)?;
        }
        EvalCommand::Run {
            manifest,
            policy,
            checkpoint,
            stop_threshold,
            stop_confidence,
            stop_latch,
            out,
            scenes: root,
            resamples,
            force,
        } => {
            let m = EvalManifest::read(&manifest)
                .with_context(|| format!("reading eval manifest {}", manifest.display()))?;
            let scenes = resolve::resolve_all(&m, &root, &manifest)?;
            let stop = StopRule {
                threshold: stop_threshold,
                confidence: stop_confidence,
                latch: stop_latch,
            };
            let p = policies::load_with(policy, checkpoint.as_deref(), stop)?;
            let bootstrap = BootstrapConfig { resamples, seed: 0 };
            if !force && let Some(json) = run::existing_results(&out, &m, p.as_ref(), &bootstrap)? {
                println!(
                    "{} on {}: skipped, results for this manifest, policy and weights exist: {}",
                    p.name(),
                    m.name,
                    json.display()
                );
                return Ok(());
            }
            let n = run::supported(&m, p.as_ref());
            let bar = progress_bar(n as u64, &format!("{} on {}", p.name(), m.name));
            let t0 = std::time::Instant::now();
            let (results, episodes) =
                run::evaluate(&m, &scenes, p.as_ref(), &bootstrap, &|| bar.inc(1)).with_context(
                    || format!("evaluating {} on {}", p.name(), manifest.display()),
                )?;
            bar.finish_and_clear();
            let (json, _) = run::write_results(&out, &results, &episodes)?;
            let dt = t0.elapsed().as_secs_f64();
            for s in &results.settings {
                match &s.aggregate {
                    Some(a) => println!(
                        "{:>10} {:>12}: success {:.3} [{:.3}, {:.3}]  SPL {:.3}  median norm. dist {:.3}  ({} episodes)",
                        p.name(),
                        s.setting.label,
                        a.success.value,
                        a.success.lo,
                        a.success.hi,
                        a.spl.value,
                        a.median_normalised_distance.value,
                        a.episodes
                    ),
                    None => println!("{:>10} {:>12}: not supported", p.name(), s.setting.label),
                }
            }
            println!(
                "{} episodes in {dt:.1} s ({:.1} episodes/s) -> {}",
                episodes.len(),
                episodes.len() as f64 / dt,
                json.display()
            );
        }
        EvalCommand::Report {
            results,
            out,
            models,
        } => {
            let named = models
                .iter()
                .map(|m| named_model(m))
                .collect::<Result<Vec<_>>>()?;
            let p = report::write_report_of(&results, &out, &named)
                .with_context(|| format!("reporting the results under {}", results.display()))?;
            println!("{}", p.display());
        }
        EvalCommand::Trajectories {
            manifest,
            episode,
            policies,
            checkpoint,
            rollouts,
            out,
            scenes: root,
        } => trajectories(
            &manifest,
            episode,
            &policies,
            checkpoint.as_deref(),
            rollouts,
            &out,
            &root,
        )?,
    }
    Ok(())
}

#[allow(clippy::print_stdout)]
fn trajectories(
    manifest: &Path,
    episode: usize,
    names: &[PolicyName],
    checkpoint: Option<&Path>,
    rollouts: usize,
    out: &Path,
    root: &Path,
) -> Result<()> {
    let m = EvalManifest::read(manifest)
        .with_context(|| format!("reading eval manifest {}", manifest.display()))?;
    let scenes = resolve::resolve_all(&m, root, manifest)?;
    let loaded = names
        .iter()
        .map(|&n| policies::load(n, checkpoint))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&dyn Policy> = loaded.iter().map(|p| p.as_ref()).collect();
    let img = report::trajectories(&m, &scenes, episode, &refs, rollouts, 3)
        .with_context(|| format!("drawing episode {episode} of {}", manifest.display()))?;
    report::write_png(out, &img)?;
    println!("{}", out.display());
    Ok(())
}

/// `LABEL=DIR` of `rpf eval report --model`: the label and the weights'
/// hash from DIR's model card.
fn named_model(arg: &str) -> Result<report::NamedModel> {
    let (label, dir) = arg
        .split_once('=')
        .with_context(|| format!("--model {arg}: expected LABEL=DIR"))?;
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if label.is_empty() || !label.chars().all(ok) {
        anyhow::bail!("--model {arg}: the label must be letters, digits, '-', '_' or '.'");
    }
    let card = rpf_model::RpfModel::read_card(Path::new(dir))
        .with_context(|| format!("--model {arg}: reading the model card in {dir}"))?;
    Ok(report::NamedModel {
        label: label.to_string(),
        weights: card.weights_blake3.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_bad_ones_say_why() {
        assert_eq!(parse_setting("base"), Ok((freeze::Axis::Base, 0.0)));
        assert_eq!(
            parse_setting("length=2"),
            Ok((freeze::Axis::PathLength, 2.0))
        );
        assert_eq!(parse_setting("noise=0.4"), Ok((freeze::Axis::Noise, 0.4)));
        let refused = |s: &str, what: &str| {
            let e = parse_setting(s).unwrap_err();
            assert!(e.contains(what), "{e:?} should say {what:?}");
        };
        refused("length=0", "positive multiple");
        refused("length=x", "not a number");
        refused("r=2", "[0, 1]");
        refused("speed=1", "length=X");
    }
}
