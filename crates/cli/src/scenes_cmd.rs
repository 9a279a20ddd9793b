//! `rpf scenes ...` and `rpf bench ...`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rpf_scenes::{Camera, Frame, NavConfig, NavGrid, Renderer, Split, house, load_scene};

#[derive(Debug, Args)]
pub struct ScenesArgs {
    #[command(subcommand)]
    command: ScenesCommand,
}

#[derive(Debug, Subcommand)]
enum ScenesCommand {
    /// Generate procedural houses into <out>/<split>/<id>/.
    Generate {
        /// Split whose seeds to use.
        #[arg(long, value_parser = parse_split)]
        split: Split,
        /// Number of houses.
        #[arg(long)]
        count: u32,
        /// Index of the first house.
        #[arg(long, default_value_t = 0)]
        start: u32,
        /// Size class: standard (3-8 rooms) or large (8-12 rooms).
        #[arg(long, default_value = "standard", value_parser = parse_size)]
        size: house::HouseSize,
        /// Root directory of generated scenes.
        #[arg(long, default_value = "datasets/scenes")]
        out: PathBuf,
    },
    /// Print a scene's id, content hash, size and free space.
    Info {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
    },
    /// Print a scene's content hash.
    Hash {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
    },
    /// Draw the top-down occupancy map of a scene as PNG.
    Map {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
        /// Output PNG file.
        #[arg(long)]
        out: PathBuf,
        /// World variant r (removable objects with u < r are present).
        #[arg(long, default_value_t = 1.0)]
        variant: f64,
        /// Image pixels per grid cell.
        #[arg(long, default_value_t = 3)]
        px: u32,
    },
    /// Sample an episode (reference path and task) and print it as JSON.
    Episode(crate::episode_cmd::EpisodeArgs),
    /// Render a first-person view (RGB PNG, optionally depth PNG).
    Render {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
        /// Robot pose `x,y,theta` (metres, radians).
        #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
        pose: rpf_core::Pose,
        /// Output PNG file.
        #[arg(long)]
        out: PathBuf,
        /// Also write the depth image (grey, near = bright) to this PNG.
        #[arg(long)]
        depth: Option<PathBuf>,
        /// Image width in pixels.
        #[arg(long, default_value_t = 256)]
        width: u32,
        /// Image height in pixels.
        #[arg(long, default_value_t = 256)]
        height: u32,
        /// Horizontal field of view (degrees).
        #[arg(long, default_value_t = 60.0)]
        fov: f32,
        /// Downward tilt (degrees).
        #[arg(long, default_value_t = 15.0)]
        tilt: f32,
        /// Camera height (m).
        #[arg(long, default_value_t = 1.2)]
        eye_height: f32,
        /// World variant r.
        #[arg(long, default_value_t = 1.0)]
        variant: f64,
    },
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// House generation throughput.
    Generate {
        /// Houses to generate.
        #[arg(long, default_value_t = 8)]
        count: u32,
    },
    /// Renderer throughput on generated houses, one line per resolution.
    Render {
        /// Houses to average over (train split, indices 0..houses).
        #[arg(long, default_value_t = 3)]
        houses: u32,
        /// Seconds of rendering per house and resolution.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// RPF training-step throughput (forward + backward + Adam).
    Model {
        /// Widths preset: default, paper or all.
        #[arg(long, default_value = "all")]
        preset: String,
        /// Episodes per batch (J = 30, T = 40, 64x64).
        #[arg(long, default_value_t = 8)]
        episodes: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 3)]
        iterations: usize,
    },
    /// End-to-end dataset making throughput.
    Datagen(crate::datagen_cmd::BenchDatagenArgs),
    /// Expert search, geodesic fields and episode sampling throughput.
    Expert(crate::episode_cmd::BenchExpertArgs),
}

fn parse_split(s: &str) -> Result<Split, String> {
    s.parse()
}

fn parse_size(s: &str) -> Result<house::HouseSize, String> {
    match s {
        "standard" => Ok(house::HouseSize::Standard),
        "large" => Ok(house::HouseSize::Large),
        _ => Err(format!(
            "unknown house size {s:?} (expected standard or large)"
        )),
    }
}

fn parse_pose(s: &str) -> Result<rpf_core::Pose, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("pose {s:?}: {e} (expected x,y,theta)"))?;
    match v.as_slice() {
        [x, y, t] if v.iter().all(|a| a.is_finite()) => Ok(rpf_core::Pose::new(*x, *y, *t)),
        _ => Err(format!(
            "pose {s:?}: expected three finite numbers x,y,theta"
        )),
    }
}

pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} [{{bar:40}}] {{pos}}/{{len}} ({{per_sec}}, eta {{eta}})"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

#[allow(clippy::print_stdout)]
pub fn run(args: ScenesArgs) -> Result<()> {
    match args.command {
        ScenesCommand::Generate {
            split,
            count,
            start,
            size,
            out,
        } => {
            let Some(end) = start.checked_add(count) else {
                bail!("--start {start} + --count {count} overflows");
            };
            let bar = progress_bar(u64::from(count), &format!("houses ({split})"));
            let outcomes =
                house::generate_split_sized(&out, split, size, start..end, &|| bar.inc(1))
                    .with_context(|| {
                        format!("generating {split} houses under {}", out.display())
                    })?;
            bar.finish_and_clear();
            let written = outcomes
                .iter()
                .filter(|o| matches!(o, house::GenOutcome::Written { .. }))
                .count();
            println!(
                "{split}: {written} written, {} unchanged, in {}",
                outcomes.len() - written,
                out.join(split.as_str()).display()
            );
        }
        ScenesCommand::Info { scene } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            println!("id:           {}", s.meta.id);
            println!("split:        {}", s.meta.split);
            println!("content hash: {}", s.content_hash);
            println!(
                "objects:      {} ({} removable)",
                s.objects.len(),
                s.objects.iter().filter(|o| o.removable).count()
            );
            println!("triangles:    {}", s.triangles.len());
            println!("textures:     {}", s.textures.len());
            println!(
                "bounds:       [{:.2}, {:.2}] x [{:.2}, {:.2}] m",
                s.bounds.min[0], s.bounds.max[0], s.bounds.min[1], s.bounds.max[1]
            );
            let cfg = NavConfig::default();
            for r in [0.1, 0.5, 0.9] {
                let g = NavGrid::build(&s, &s.variant(r), &cfg);
                println!(
                    "free area:    {:.1} m^2 at r = {r} ({} objects present)",
                    g.free_count() as f64 * cfg.cell * cfg.cell,
                    s.variant(r).count()
                );
            }
        }
        ScenesCommand::Hash { scene } => {
            let h = rpf_scenes::content_hash(&scene)
                .with_context(|| format!("hashing scene {}", scene.display()))?;
            println!("{h}");
        }
        ScenesCommand::Map {
            scene,
            out,
            variant,
            px,
        } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            let g = NavGrid::build(&s, &s.variant(variant), &NavConfig::default());
            g.map_image(px)
                .save(&out)
                .with_context(|| format!("writing {}", out.display()))?;
            println!("{}", out.display());
        }
        ScenesCommand::Episode(a) => crate::episode_cmd::run(a)?,
        ScenesCommand::Render {
            scene,
            pose,
            out,
            depth,
            width,
            height,
            fov,
            tilt,
            eye_height,
            variant,
        } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            let camera = Camera {
                width,
                height,
                hfov_deg: fov,
                tilt_deg: tilt,
                eye_height,
                ..Camera::default()
            };
            let renderer = Renderer::new(&s, &s.variant(variant));
            let mut frame = Frame::for_camera(&camera);
            renderer.render(&pose, &camera, &mut frame);
            frame
                .save_png(&out)
                .with_context(|| format!("writing {}", out.display()))?;
            if let Some(d) = depth {
                let far = frame.depth.iter().copied().fold(0.0f32, f32::max).max(1e-3);
                let img = image::GrayImage::from_fn(width, height, |i, j| {
                    let z = frame.depth_at(i, j);
                    image::Luma([if z > 0.0 {
                        (255.0 * (1.0 - z / far)) as u8
                    } else {
                        0
                    }])
                });
                img.save(&d)
                    .with_context(|| format!("writing {}", d.display()))?;
            }
            println!("{}", out.display());
        }
    }
    Ok(())
}

#[allow(clippy::print_stdout)]
pub fn bench(args: BenchArgs) -> Result<()> {
    match args.command {
        BenchCommand::Generate { count } => {
            let t = std::time::Instant::now();
            let mut tris = 0usize;
            let mut bytes = 0usize;
            for i in 0..count {
                let files = house::generate_house(Split::Train, i)?;
                bytes += files.total_bytes();
                tris += rpf_scenes::format::load_from(&files)?.triangles.len();
            }
            let dt = t.elapsed().as_secs_f64();
            println!(
                "generate: {:.1} houses/s on 1 core ({:.0} triangles, {:.0} kB per house)",
                f64::from(count) / dt,
                tris as f64 / f64::from(count),
                bytes as f64 / f64::from(count) / 1e3
            );
        }
        BenchCommand::Expert(a) => crate::episode_cmd::bench_expert(a)?,
        BenchCommand::Datagen(a) => crate::datagen_cmd::bench(a)?,
        BenchCommand::Model {
            preset,
            episodes,
            iterations,
        } => {
            use rpf_model::{BenchOptions, ModelConfig, bench_training};
            let presets = match preset.as_str() {
                "default" => vec![ModelConfig::default()],
                "paper" => vec![ModelConfig::paper()],
                "all" => vec![ModelConfig::default(), ModelConfig::paper()],
                other => bail!("unknown preset {other:?} (expected default, paper or all)"),
            };
            let options = BenchOptions {
                episodes,
                iterations,
                ..BenchOptions::default()
            };
            let device = rpf_model::burn::tensor::Device::flex().autodiff();
            for config in presets {
                let report = bench_training(&config, &options, &device)?;
                println!("{report}");
                println!("{}", report.breakdown());
            }
        }
        BenchCommand::Render { houses, seconds } => {
            let scenes: Vec<_> = (0..houses)
                .map(|i| {
                    let files = house::generate_house(Split::Train, i)?;
                    Ok(rpf_scenes::format::load_from(&files)?)
                })
                .collect::<Result<_>>()?;
            let tris: usize = scenes.iter().map(|s| s.triangles.len()).sum();
            for size in [64u32, 128] {
                let camera = Camera {
                    width: size,
                    height: size,
                    ..Camera::default()
                };
                let mut frames = 0u64;
                let mut secs = 0.0;
                for s in &scenes {
                    let mask = s.variant(0.5);
                    let renderer = Renderer::new(s, &mask);
                    let grid = NavGrid::build(s, &mask, &NavConfig::default());
                    let mut rng = rpf_core::Stream::derive("rpf bench render", &[]);
                    let poses: Vec<_> = (0..256)
                        .filter_map(|_| grid.sample_pose(&mut rng, 0.2))
                        .collect();
                    let r = rpf_scenes::bench_render(&renderer, &poses, &camera, seconds);
                    frames += r.frames;
                    secs += r.seconds;
                }
                println!(
                    "render {size}x{size}: {:.0} frames/s per core",
                    frames as f64 / secs
                );
            }
            println!(
                "({houses} generated train houses, world variant r = 0.5, {:.0} triangles on average, random free poses)",
                tris as f64 / f64::from(houses.max(1))
            );
        }
    }
    Ok(())
}
