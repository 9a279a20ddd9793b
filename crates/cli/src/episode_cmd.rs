//! `rpf scenes episode ...` and `rpf bench expert`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use rayon::prelude::*;
use rpf_core::Pose;
use rpf_scenes::{Split, house, load_scene};
use rpf_sim::{
    Action, ClearanceBucket, CostField, Episode, EpisodeConfig, ExpertPolicy, GOAL_RADIUS,
    GeodesicField, Sampler, Task, World, default_steps, run_episode,
};
use serde::Serialize;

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

fn parse_task(s: &str) -> Result<Task, String> {
    s.parse()
}

fn parse_bucket(s: &str) -> Result<ClearanceBucket, String> {
    s.parse()
}

/// What `rpf scenes episode` prints: the episode and derived values.
#[derive(Serialize)]
struct EpisodeReport<'a> {
    #[serde(flatten)]
    episode: &'a Episode,
    memory: Memory,
    expert: ExpertSummary,
}

#[derive(Serialize)]
struct Memory {
    /// Actions given to the agent (reversed and mirrored for homing).
    actions: Vec<Action>,
    /// Poses of the memory's images, in memory order.
    view_poses: Vec<Pose>,
}

#[derive(Serialize)]
struct ExpertSummary {
    /// Expert value (actions) of the start in the execution world.
    cost_to_go: u32,
    /// Geodesic distance (m) start -> goal in the execution world.
    geodesic_distance: f64,
    /// Radius (m) of the expert's goal region.
    goal_radius: f64,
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
    let expert = exec.expert(sampler.exec_field())?;
    let geo = exec.geodesic_field((episode.goal.x, episode.goal.y))?;
    let report = EpisodeReport {
        episode: &episode,
        memory: Memory {
            actions: episode.memory_actions(),
            view_poses: episode.memory_view_poses(),
        },
        expert: ExpertSummary {
            cost_to_go: expert
                .value(&episode.start)
                .context("start cannot reach the goal")?,
            geodesic_distance: geo
                .distance(exec, episode.start.x, episode.start.y)
                .context("start has no geodesic distance to the goal")?,
            goal_radius: GOAL_RADIUS,
        },
    };
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.draw {
        draw(exec, &episode, sampler.exec_field(), args.px)?
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

type Rgb = [u8; 3];

fn put(img: &mut image::RgbImage, x: i64, y: i64, c: Rgb) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, image::Rgb(c));
    }
}

fn dot(img: &mut image::RgbImage, (x, y): (f64, f64), r: f64, c: Rgb) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, x as i64 + dx, y as i64 + dy, c);
            }
        }
    }
}

fn line(img: &mut image::RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb) {
    let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        dot(img, (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)), 0.6, c);
    }
}

fn ring(img: &mut image::RgbImage, centre: (f64, f64), r: f64, c: Rgb) {
    let n = (r * 8.0).ceil().max(16.0) as usize;
    for i in 0..n {
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        put(
            img,
            (centre.0 + r * a.cos()) as i64,
            (centre.1 + r * a.sin()) as i64,
            c,
        );
    }
}

fn path(img: &mut image::RgbImage, world: &World, poses: &[Pose], px: u32, c: Rgb) {
    let pix: Vec<(f64, f64)> = poses
        .iter()
        .map(|p| world.grid.map_pixel(p.x, p.y, px))
        .collect();
    for w in pix.windows(2) {
        line(img, w[0], w[1], c);
    }
    for p in &pix {
        dot(img, *p, 1.2, c);
    }
}

/// The execution world's map with the episode drawn on it.
fn draw(world: &World, episode: &Episode, field: &CostField, px: u32) -> Result<image::RgbImage> {
    let mut img = world.grid.map_image(px);
    let scale = f64::from(px) / world.grid.config.cell;
    // One noisy expert run and one noisy open-loop run.
    let expert = world.expert(field)?;
    let mut policy = ExpertPolicy::new(expert, episode.seed);
    let run = run_episode(world, episode, |_, s| policy.act(&s.pose))?;
    let memory = episode.memory_actions();
    let open = run_episode(world, episode, |t, _| {
        memory.get(t).copied().unwrap_or(Action::Stay)
    })?;
    path(&mut img, world, &open.poses, px, [200, 0, 200]);
    path(&mut img, world, &run.poses, px, [240, 140, 0]);
    path(&mut img, world, &episode.reference.poses, px, [30, 70, 230]);
    let goal = world.grid.map_pixel(episode.goal.x, episode.goal.y, px);
    ring(&mut img, goal, GOAL_RADIUS * scale, [220, 0, 0]);
    dot(&mut img, goal, 2.5, [220, 0, 0]);
    let s = episode.start;
    let start = world.grid.map_pixel(s.x, s.y, px);
    let tip = world
        .grid
        .map_pixel(s.x + 0.3 * s.theta.cos(), s.y + 0.3 * s.theta.sin(), px);
    line(&mut img, start, tip, [0, 160, 0]);
    dot(&mut img, start, 2.5, [0, 160, 0]);
    Ok(img)
}

/// Expert and episode-sampling throughput on generated houses.
#[derive(Debug, Args)]
pub struct BenchExpertArgs {
    /// Houses (train split, from index 0).
    #[arg(long, default_value_t = 2)]
    houses: u32,
    /// Episodes sampled per house.
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Task of the sampled episodes.
    #[arg(long, default_value = "follow", value_parser = parse_task)]
    task: Task,
    /// Clearance bucket of the sampled episodes.
    #[arg(long, default_value = "far", value_parser = parse_bucket)]
    bucket: ClearanceBucket,
}

fn ms(t: Instant, n: f64) -> f64 {
    t.elapsed().as_secs_f64() * 1e3 / n
}

#[allow(clippy::print_stdout)]
pub fn bench_expert(args: BenchExpertArgs) -> Result<()> {
    let threads = rayon::current_num_threads();
    println!(
        "house      cells  states   grid ms  lattice ms  search ms  bounded ms  geodesic ms  \
         labels/s (1 core)  episodes/s (1 core)  episodes/s ({threads} threads)  goals/ep  starts/ep"
    );
    for index in 0..args.houses {
        let files = house::generate_house(Split::Train, index)?;
        let scene = rpf_scenes::format::load_from(&files)?;
        let t = Instant::now();
        let reps = 5;
        for _ in 0..reps {
            std::hint::black_box(rpf_scenes::NavGrid::build(
                &scene,
                &scene.variant(0.5),
                &rpf_scenes::NavConfig::default(),
            ));
        }
        let grid_ms = ms(t, f64::from(reps));
        let world = World::build(&scene, 0.5);
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(rpf_sim::Lattice::build(&world.grid));
        }
        let lattice_ms = ms(t, f64::from(reps));
        let mut rng = rpf_core::Stream::derive("rpf bench expert", &[u64::from(index)]);
        let goals: Vec<(f64, f64)> = (0..20)
            .filter_map(|_| world.grid.sample_free(&mut rng, 0.3))
            .collect();
        let n = goals.len() as f64;
        let mut field = CostField::new();
        let t = Instant::now();
        for g in &goals {
            world.cost_field_into(*g, &mut field)?;
        }
        let search_ms = ms(t, n);
        let t = Instant::now();
        for g in &goals {
            world.cost_field_bounded_into(*g, 30, &mut field)?;
        }
        let bounded_ms = ms(t, n);
        let mut geo = GeodesicField::default();
        let t = Instant::now();
        for g in &goals {
            world.geodesic_field_into(*g, &mut geo)?;
        }
        let geodesic_ms = ms(t, n);
        // Good-action look-ups at random navigable poses.
        world.cost_field_into(goals[0], &mut field)?;
        let expert = world.expert(&field)?;
        let poses: Vec<Pose> = (0..100_000)
            .filter_map(|_| world.grid.sample_pose(&mut rng, 0.15))
            .collect();
        let t = Instant::now();
        let mut hits = 0u32;
        for p in &poses {
            hits += expert.good_actions(p).len();
        }
        std::hint::black_box(hits);
        let labels = poses.len() as f64 / t.elapsed().as_secs_f64();
        let mut config = EpisodeConfig::base(args.task);
        config.bucket = args.bucket;
        let t = Instant::now();
        let mut sampler = Sampler::new(&world, &world, config)?;
        let (mut goals_drawn, mut starts_tried) = (0u64, 0u64);
        for seed in 0..args.episodes {
            let (_, stats) = sampler.sample(seed)?;
            goals_drawn += u64::from(stats.goals);
            starts_tried += u64::from(stats.starts);
        }
        let eps1 = args.episodes as f64 / t.elapsed().as_secs_f64();
        let t = Instant::now();
        let chunk = args.episodes.div_ceil(threads as u64).max(1);
        let starts: Vec<u64> = (0..args.episodes).step_by(chunk as usize).collect();
        starts.into_par_iter().try_for_each(|first| -> Result<()> {
            let mut sampler = Sampler::new(&world, &world, config)?;
            for seed in first..(first + chunk).min(args.episodes) {
                sampler.sample(seed)?;
            }
            Ok(())
        })?;
        let epsn = args.episodes as f64 / t.elapsed().as_secs_f64();
        println!(
            "{:<10} {:>5}  {:>6}  {:>7.2}  {:>10.2}  {:>9.2}  {:>10.2}  {:>11.2}  {:>17.0}  {:>19.0}  {:>19.0}  {:>8.2}  {:>9.2}",
            scene.meta.id,
            world.lattice.cell_count(),
            world.lattice.state_count(),
            grid_ms,
            lattice_ms,
            search_ms,
            bounded_ms,
            geodesic_ms,
            labels,
            eps1,
            epsn,
            goals_drawn as f64 / args.episodes as f64,
            starts_tried as f64 / args.episodes as f64
        );
    }
    Ok(())
}
