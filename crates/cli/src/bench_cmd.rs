//! `rpf bench ...`: each benchmark lives in the crate it measures; this
//! module parses the arguments and prints the figures.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rpf_model::BenchPreset;
use rpf_sim::bench::{ExpertBenchOptions, expert_header, expert_house};
use rpf_sim::{ClearanceBucket, Task};

/// Benchmarks that print throughput figures.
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
        /// House style (textured, painted, open, flat, furnished, varied).
        #[arg(long, default_value = "textured")]
        style: rpf_scenes::house::HouseStyle,
        /// Seconds of rendering per house and resolution.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// RPF training-step throughput (forward + backward + Adam).
    Model {
        /// Widths preset.
        #[arg(long, value_enum, default_value_t = BenchPreset::All)]
        preset: BenchPreset,
        /// Episodes per batch (J = 30, T = 40, 64x64).
        #[arg(long, default_value_t = 8)]
        episodes: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 3)]
        iterations: usize,
    },
    /// End-to-end dataset making throughput.
    Datagen {
        /// Datagen config to measure.
        #[arg(long, default_value = "configs/datagen/default.toml")]
        config: PathBuf,
        /// Houses to use (from the config's split).
        #[arg(long, default_value_t = 2)]
        houses: u32,
        /// Shards per house.
        #[arg(long, default_value_t = 2)]
        shards: u32,
    },
    /// Expert search, geodesic fields and episode sampling throughput.
    Expert {
        /// Houses (train split, from index 0).
        #[arg(long, default_value_t = 2)]
        houses: u32,
        /// Episodes sampled per house.
        #[arg(long, default_value_t = 200)]
        episodes: u64,
        /// Task of the sampled episodes: follow or home.
        #[arg(long, default_value = "follow", value_parser = parse_task)]
        task: Task,
        /// Clearance bucket of the sampled episodes: far, mid, near, close.
        #[arg(long, default_value = "far", value_parser = parse_bucket)]
        bucket: ClearanceBucket,
    },
}

pub fn parse_task(s: &str) -> Result<Task, String> {
    s.parse()
}

pub fn parse_bucket(s: &str) -> Result<ClearanceBucket, String> {
    s.parse()
}

#[allow(clippy::print_stdout)]
pub fn run(args: BenchArgs) -> Result<()> {
    match args.command {
        BenchCommand::Generate { count } => println!("{}", rpf_scenes::bench::generate(count)?),
        BenchCommand::Render {
            houses,
            style,
            seconds,
        } => {
            println!(
                "{}",
                rpf_scenes::bench::render_styled(houses, style, seconds)?
            )
        }
        BenchCommand::Model {
            preset,
            episodes,
            iterations,
        } => {
            let options = rpf_model::BenchOptions {
                episodes,
                iterations,
                ..rpf_model::BenchOptions::default()
            };
            let device = rpf_model::burn::tensor::Device::flex().autodiff();
            for config in preset.configs() {
                let report = rpf_model::bench_training(&config, &options, &device)?;
                println!("{report}");
                println!("{}", report.breakdown());
            }
        }
        BenchCommand::Datagen {
            config,
            houses,
            shards,
        } => {
            let cfg = rpf_datagen::config::DatagenConfig::read(&config)
                .with_context(|| format!("reading datagen config {}", config.display()))?;
            println!("{}", rpf_datagen::bench::bench(cfg, houses, shards)?);
        }
        BenchCommand::Expert {
            houses,
            episodes,
            task,
            bucket,
        } => {
            let o = ExpertBenchOptions {
                houses,
                episodes,
                task,
                bucket,
            };
            println!("{}", expert_header(rayon::current_num_threads()));
            for index in 0..houses {
                println!("{}", expert_house(index, &o)?);
            }
        }
    }
    Ok(())
}
