//! `rpf eval ...`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rpf_eval::manifest::EvalManifest;
use rpf_eval::{EvalPolicy, freeze, policies, run, scenes};
use rpf_scenes::Camera;
use rpf_sim::metrics::BootstrapConfig;

use crate::scenes_cmd::progress_bar;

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
        /// Suite name (tiny, base-follow, base-home, noise-follow, noise-home,
        /// obstacle-follow, length-follow, world-change), or `all`.
        #[arg(long)]
        suite: String,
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
    /// Replay a manifest with a policy and write its results.
    Run {
        /// Eval manifest.
        #[arg(long)]
        manifest: PathBuf,
        /// Policy: expert, open-loop.
        #[arg(long)]
        policy: String,
        /// Results directory.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Root of generated scenes (missing houses are regenerated from their seeds).
        #[arg(long, default_value = "datasets/scenes")]
        scenes: PathBuf,
        /// Bootstrap resamples of the confidence intervals.
        #[arg(long, default_value_t = 1000)]
        resamples: u32,
    },
}

fn make_policy(name: &str) -> Result<Box<dyn EvalPolicy>> {
    Ok(match name {
        "expert" => Box::new(policies::ExpertEval),
        "open-loop" => Box::new(policies::OpenLoop),
        other => bail!("unknown policy {other:?} (expected expert or open-loop)"),
    })
}

#[allow(clippy::print_stdout)]
fn freeze_one(name: &str, out: &Path, scenes_root: &Path, resolution: u32) -> Result<()> {
    let Some(spec) = freeze::suite(name) else {
        let names: Vec<_> = freeze::suites().iter().map(|s| s.name).collect();
        bail!(
            "unknown suite {name:?} (expected one of {}, or all)",
            names.join(", ")
        );
    };
    let camera = Camera {
        width: resolution,
        height: resolution,
        ..Camera::default()
    };
    let m = freeze::freeze(&spec, scenes_root, &camera)
        .with_context(|| format!("freezing suite {name}"))?;
    let path = out.join(format!("{name}.json"));
    m.write(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "{name}: {} episodes in {} settings on {} scenes -> {}",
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
            if suite == "all" {
                for s in freeze::suites() {
                    freeze_one(s.name, &out, &scenes, resolution)?;
                }
            } else {
                freeze_one(&suite, &out, &scenes, resolution)?;
            }
        }
        EvalCommand::Run {
            manifest,
            policy,
            out,
            scenes: root,
            resamples,
        } => {
            let m = EvalManifest::read(&manifest)
                .with_context(|| format!("reading eval manifest {}", manifest.display()))?;
            let scenes = scenes::resolve_all(&m, &root, &manifest)?;
            let p = make_policy(&policy)?;
            let n = m.episodes.iter().filter(|e| p.supports(&e.episode)).count();
            let bar = progress_bar(n as u64, &format!("{} on {}", p.name(), m.name));
            let t0 = std::time::Instant::now();
            let bootstrap = BootstrapConfig { resamples, seed: 0 };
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
    }
    Ok(())
}
