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
        /// Policy: expert, open-loop, servoing, reconstruct, rpf (any variant; needs --checkpoint).
        #[arg(long)]
        policy: String,
        /// Saved model directory for learned policies.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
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
        #[arg(long, default_value = "open-loop,expert")]
        policies: String,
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

fn make_policy_with(name: &str, checkpoint: Option<&Path>) -> Result<Box<dyn EvalPolicy>> {
    if name == "rpf" || name.starts_with("rpf-") {
        let Some(dir) = checkpoint else {
            bail!("policy {name} needs --checkpoint DIR (a saved model directory)");
        };
        let p = rpf_eval::RpfPolicy::load(dir)
            .with_context(|| format!("loading model {}", dir.display()))?;
        if name != "rpf" && p.name() != name {
            bail!("{} holds a {} model, not {name}", dir.display(), p.name());
        }
        return Ok(Box::new(p));
    }
    make_policy(name)
}

fn make_policy(name: &str) -> Result<Box<dyn EvalPolicy>> {
    Ok(match name {
        "expert" => Box::new(policies::ExpertEval),
        "open-loop" => Box::new(policies::OpenLoop),
        "servoing" => Box::new(rpf_eval::baselines::ServoingPolicy::default()),
        "reconstruct" => Box::new(rpf_eval::baselines::ReconstructPolicy::default()),
        other => {
            bail!("unknown policy {other:?} (expected expert, open-loop, servoing or reconstruct)")
        }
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
            checkpoint,
            out,
            scenes: root,
            resamples,
            force,
        } => {
            let m = EvalManifest::read(&manifest)
                .with_context(|| format!("reading eval manifest {}", manifest.display()))?;
            let scenes = scenes::resolve_all(&m, &root, &manifest)?;
            let p = make_policy_with(&policy, checkpoint.as_deref())?;
            let bootstrap = BootstrapConfig { resamples, seed: 0 };
            let key = run::results_key(&m.hash(), p.as_ref());
            let stem = format!("{}-{}", p.name(), key.short(12));
            let (json, jsonl) = (
                out.join(&m.name).join(format!("{stem}.json")),
                out.join(&m.name).join(format!("{stem}.episodes.jsonl")),
            );
            if !force
                && let (Ok(r), Ok(e)) = (run::read_results(&json), run::read_episodes(&jsonl))
                && r.key == key
                && r.bootstrap == bootstrap
                && e.len() == m.episodes.iter().filter(|x| p.supports(&x.episode)).count()
            {
                println!(
                    "{} on {}: skipped, results for this manifest, policy and weights exist: {}",
                    p.name(),
                    m.name,
                    json.display()
                );
                return Ok(());
            }
            let n = m.episodes.iter().filter(|e| p.supports(&e.episode)).count();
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
        EvalCommand::Report { results, out } => report(&results, &out)?,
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
fn report(results: &Path, out: &Path) -> Result<()> {
    let all = rpf_eval::report::collect(results)
        .with_context(|| format!("reading results under {}", results.display()))?;
    if all.is_empty() {
        bail!(
            "no results under {} (run `rpf eval run` first)",
            results.display()
        );
    }
    let mut md = String::from("# Results\n\n");
    if all.contains_key("base-follow") || all.contains_key("base-home") {
        md.push_str("## Base setting (following and homing, n = 0.2, J = 30, T = 40)\n\n");
        md.push_str(&rpf_eval::report::base_table(&all));
        md.push('\n');
    }
    if let Some((svg, png)) = rpf_eval::report::sweep_figure(&all) {
        let (ps, pp) = (out.join("sweeps.svg"), out.join("sweeps.png"));
        rpf_core::fsio::atomic_write(&ps, svg.as_bytes())
            .with_context(|| format!("writing {}", ps.display()))?;
        let mut bytes = Vec::new();
        png.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )?;
        rpf_core::fsio::atomic_write(&pp, &bytes)
            .with_context(|| format!("writing {}", pp.display()))?;
        md.push_str("## Sweeps\n\n![sweeps](sweeps.png)\n\n");
    }
    md.push_str("## Every suite\n\n");
    md.push_str(&rpf_eval::report::suite_tables(&all));
    let p = out.join("report.md");
    rpf_core::fsio::atomic_write(&p, md.as_bytes())
        .with_context(|| format!("writing {}", p.display()))?;
    println!("{}", p.display());
    Ok(())
}

#[allow(clippy::print_stdout)]
fn trajectories(
    manifest: &Path,
    episode: usize,
    policies: &str,
    checkpoint: Option<&Path>,
    rollouts: usize,
    out: &Path,
    root: &Path,
) -> Result<()> {
    let m = EvalManifest::read(manifest)
        .with_context(|| format!("reading eval manifest {}", manifest.display()))?;
    let scenes = scenes::resolve_all(&m, root, manifest)?;
    let e = m
        .episodes
        .get(episode)
        .with_context(|| format!("episode {episode} is not in {}", manifest.display()))?;
    let mut runs = Vec::new();
    for name in policies.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let p = make_policy_with(name, checkpoint)?;
        if !p.supports(&e.episode) {
            continue;
        }
        runs.push((
            p.name(),
            run::noisy_rollouts(&m, &scenes, episode, p.as_ref(), rollouts)?,
        ));
    }
    let scene = &scenes[&e.episode.scene_id];
    let grid = rpf_scenes::NavGrid::build(
        scene,
        &scene.variant(e.episode.exec_r),
        &rpf_scenes::NavConfig::default(),
    );
    let start = e.episode.start;
    let path: Vec<rpf_core::Pose> = e
        .episode
        .memory_spec()
        .path_poses
        .iter()
        .map(|p| start.compose(p))
        .chain(std::iter::once(e.episode.goal))
        .collect();
    let img = rpf_eval::report::trajectory_picture(&grid, &path, &runs, &e.episode.goal, 3);
    img.save(out)
        .with_context(|| format!("writing {}", out.display()))?;
    println!("{}", out.display());
    Ok(())
}
