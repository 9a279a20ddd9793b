//! `rpf`: the command-line driver of the pipeline. Every subcommand parses
//! its arguments, shows progress and calls into the library crates.

mod bench_cmd;
mod dagger_cmd;
mod datagen_cmd;
mod episode_cmd;
mod eval_cmd;
mod model_cmd;
mod progress;
mod recipe_cmd;
mod scenes_cmd;
mod train_cmd;

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Robust visual path following: scenes, datasets, training and evaluation.
#[derive(Debug, Parser)]
#[command(name = "rpf", version, about)]
struct Cli {
    /// Worker threads for parallel stages (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Houses: generate, inspect, render, map.
    Scenes(scenes_cmd::ScenesArgs),
    /// Training data: rollouts into content-addressed Parquet shards.
    Datagen(datagen_cmd::DatagenArgs),
    /// Training: stream shards into the RPF network, validate, checkpoint, resume.
    Train(train_cmd::TrainArgs),
    /// DAgger: roll out the model being trained, label, aggregate, retrain; resumable.
    Dagger(dagger_cmd::DaggerArgs),
    /// The training recipe: every phase from expert data to the chosen policy; resumable.
    Recipe(recipe_cmd::RecipeArgs),
    /// Evaluation: frozen manifests, policies, results and reports.
    Eval(eval_cmd::EvalArgs),
    /// Saved models: inspect, average.
    Model(model_cmd::ModelArgs),
    /// Benchmarks that print throughput figures.
    Bench(bench_cmd::BenchArgs),
}

/// Output piped into a reader that stops early (`rpf scenes info ... |
/// head`) ends the process quietly with 141 (128 + SIGPIPE, as a shell
/// tool killed by the signal) instead of a panic and its backtrace.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let closed = info.payload_as_str().is_some_and(|m| {
            m.starts_with("failed printing to stdout") && m.contains("os error 32")
        });
        if closed {
            std::process::exit(141);
        }
        default(info);
    }));
}

/// Exit status: 0 on success, 1 on an error; `rpf train` stopped by a
/// signal (and `rpf dagger`, `rpf recipe`) exits with 128 + its number (130 for SIGINT,
/// 143 for SIGTERM).
fn main() -> Result<ExitCode> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("RPF_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    quiet_on_closed_stdout();
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| anyhow::anyhow!("cannot start {n} worker threads: {e}"))?;
    }
    let done = |r: Result<()>| r.map(|()| ExitCode::SUCCESS);
    match cli.command {
        Command::Scenes(a) => done(scenes_cmd::run(a)),
        Command::Datagen(a) => done(datagen_cmd::run(a)),
        Command::Train(a) => train_cmd::run(a),
        Command::Dagger(a) => dagger_cmd::run(a),
        Command::Recipe(a) => recipe_cmd::run(a),
        Command::Eval(a) => done(eval_cmd::run(a)),
        Command::Model(a) => done(model_cmd::run(a)),
        Command::Bench(a) => done(bench_cmd::run(a)),
    }
}
