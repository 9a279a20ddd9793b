//! `rpf scenes episode ...`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use rpf_scenes::load_scene;
use rpf_sim::{ClearanceBucket, EpisodeConfig, Sampler, Task, World, default_steps};

use crate::bench_cmd::{parse_bucket, parse_task};

/// Sample one episode of a scene and print it as JSON.
#[derive(Debug, Args)]
pub struct EpisodeArgs {
    /// Scene directory.
    #[arg(long)]
    scene: PathBuf,
    /// Episode seed.
    #[arg(long)]
    seed: u64,
    /// Task: follow (start -> end) or home (end -> start).
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Reference length J in actions.
    #[arg(long, default_value_t = 30)]
    j: u32,
    /// Execution steps T (default: ceil(4 J / 3), 40 for J = 30).
    #[arg(long)]
    t: Option<u32>,
    /// Actuation noise factor n.
    #[arg(long, default_value_t = 0.2)]
    noise: f64,
    /// Minimum-clearance bucket of the reference path: far, mid, near, close.
    #[arg(long, default_value = "far", value_parser = parse_bucket)]
    bucket: ClearanceBucket,
    /// World variant of the demonstration.
    #[arg(long, default_value_t = 0.5)]
    demo_r: f64,
    /// World variant of the execution.
    #[arg(long, default_value_t = 0.5)]
    exec_r: f64,
    /// Draw the episode on the execution world's top-down map (PNG):
    /// reference path blue, start green, goal and its region red, one
    /// noisy expert run orange, one noisy open-loop run of the memory's
    /// actions magenta.
    #[arg(long)]
    draw: Option<PathBuf>,
    /// Image pixels per grid cell of the drawing.
    #[arg(long, default_value_t = 3)]
    px: u32,
}

#[allow(clippy::print_stdout)]
pub fn run(args: EpisodeArgs) -> Result<()> {
    let scene = load_scene(&args.scene)
        .with_context(|| format!("loading scene {}", args.scene.display()))?;
    let demo = World::build(&scene, args.demo_r);
    let exec_separate = (args.exec_r - args.demo_r).abs() > 1e-12;
    let exec_world = exec_separate.then(|| World::build(&scene, args.exec_r));
    let exec = exec_world.as_ref().unwrap_or(&demo);
    let config = EpisodeConfig {
        task: args.task,
        j: args.j,
        t: args.t.unwrap_or_else(|| default_steps(args.j)),
        bucket: args.bucket,
        demo_r: args.demo_r,
        exec_r: args.exec_r,
        noise: args.noise,
    };
    let mut sampler = Sampler::new(&demo, exec, config)?;
    let (episode, _) = sampler
        .sample(args.seed)
        .with_context(|| format!("sampling episode {} of {}", args.seed, args.scene.display()))?;
    let report = rpf_sim::summary::EpisodeSummary::of(&episode, exec, sampler.exec_field())?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.draw {
        let img = rpf_eval::report::episode_picture(exec, &episode, sampler.exec_field(), args.px)?;
        rpf_eval::report::write_png(path, &img)?;
    }
    Ok(())
}
