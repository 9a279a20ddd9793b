//! `rpf dagger`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::ProgressBar;
use rpf_dagger::{DaggerConfig, DaggerEvent};

use crate::progress::{progress_bar, shards_made};
use crate::train_cmd::{TrainProgress, signal_status, stop_on_signals};

/// Run (or continue) DAgger: round 0 trains on expert data; each later
/// round rolls out the previous round's model mixed with the expert by the
/// config's beta schedule, labels every visited pose, aggregates all
/// rounds' data and continues training on it.
#[derive(Debug, Args)]
pub struct DaggerArgs {
    /// DAgger config (configs/dagger/*.toml).
    #[arg(long)]
    config: PathBuf,
    /// Output directory: round-K/ (training runs), manifests/ (the rounds'
    /// data and aggregates), dagger.json (per-round record). Running again
    /// continues where an interrupted run stopped.
    #[arg(long)]
    out: PathBuf,
}

#[allow(clippy::print_stdout)]
pub fn run(args: DaggerArgs) -> Result<ExitCode> {
    let cfg = DaggerConfig::read(&args.config)?;
    let stop = stop_on_signals()?;
    let mut train: Option<TrainProgress> = None;
    let mut rollouts: Option<ProgressBar> = None;
    let report = rpf_dagger::run(&cfg, &args.out, &stop, &mut |e| match e {
        DaggerEvent::Round { round, last, beta } => {
            if let Some(t) = train.as_mut() {
                t.finish();
            }
            train = Some(TrainProgress::new(&rpf_dagger::round_dir(
                &cfg, &args.out, round,
            )));
            match beta {
                None => println!("round 0 of {last}: training on expert data"),
                Some(b) => println!("round {round} of {last}: beta {b}"),
            }
        }
        DaggerEvent::Rollouts {
            dataset, episodes, ..
        } => rollouts = Some(progress_bar(episodes, &format!("roll-outs ({dataset})"))),
        DaggerEvent::RolloutProgress(n) => {
            if let Some(b) = &rollouts {
                b.inc(n);
            }
        }
        DaggerEvent::RolloutsDone(r) => {
            if let Some(b) = rollouts.take() {
                b.finish_and_clear();
            }
            println!("{}", shards_made("roll-outs", r));
        }
        DaggerEvent::Train(e) => {
            if let Some(t) = train.as_mut() {
                t.on_event(e);
            }
        }
        DaggerEvent::RoundDone(r) => {
            if let Some(t) = train.as_mut() {
                t.finish();
            }
            let best = r.best.map_or("-".to_string(), |b| {
                format!(
                    "step {}, closed-loop success {}, val loss {}",
                    b.step,
                    b.success.map_or("-".into(), |s| format!("{s:.3}")),
                    b.val_loss.map_or("-".into(), |l| format!("{l:.4}"))
                )
            });
            if let Some(s) = &r.rollouts {
                println!(
                    "  roll-outs: executed action good {:.3}, collisions {:.3} of steps, {:.3} ended within 0.8 m of the goal",
                    s.good_executed, s.collisions, s.ended_near_goal
                );
            }
            println!(
                "  round {} done: trained {} steps on {} episodes; model/: {best}",
                r.round, r.steps, r.trained_on_episodes
            );
        }
    });
    if let Some(t) = train.as_mut() {
        t.finish();
    }
    if let Some(b) = rollouts.take() {
        b.finish_and_clear();
    }
    let report = report.with_context(|| format!("DAgger into {}", args.out.display()))?;
    if report.interrupted {
        eprintln!(
            "interrupted after {} finished rounds; continue with the same command",
            report.rounds.len()
        );
        return Ok(ExitCode::from(report.signal.map_or(1, signal_status)));
    }
    println!(
        "DAgger done: {} rounds; model: {}; record: {}",
        report.rounds.len(),
        report
            .model()
            .map_or("-".to_string(), |d| d.display().to_string()),
        args.out.join(rpf_dagger::DAGGER_FILE).display()
    );
    Ok(ExitCode::SUCCESS)
}
