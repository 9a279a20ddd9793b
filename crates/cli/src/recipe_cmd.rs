//! `rpf recipe`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::ProgressBar;
use rpf_dagger::DaggerEvent;
use rpf_dagger::recipe::{self, Candidate, RecipeConfig, RecipeEvent, RecipeOptions};

use crate::progress::{progress_bar, shards_made};
use crate::train_cmd::{TrainProgress, parse_variant, signal_status, stop_on_signals};

/// Train a policy by a recipe (configs/recipe/*.toml): make the expert
/// data, then run the recipe's phases (full-network training and DAgger
/// rounds, the feature cache, frozen-phi controller phases and rounds, phi
/// refreshes), each phase's model chosen by closed-loop success on the
/// validation suites. Ctrl-C or SIGTERM stops it (exit 130 or 143); the
/// same command continues where it stopped.
#[derive(Debug, Args)]
pub struct RecipeArgs {
    /// Recipe config (configs/recipe/*.toml).
    #[arg(long)]
    config: PathBuf,
    /// Output directory: recipe.json, the phases' runs, manifests/, val/,
    /// model/ (the recipe's model).
    #[arg(long)]
    out: PathBuf,
    /// Model variant of every phase (e.g. no-visual-memory for the twin
    /// without visual memory), instead of the train config's.
    #[arg(long, value_parser = parse_variant)]
    variant: Option<rpf_model::Variant>,
}

/// Seconds as `1 h 05 min`, `12 min 30 s` or `40 s`.
pub(crate) fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, (s % 3600) / 60, s % 60) {
        (0, 0, sec) => format!("{sec} s"),
        (0, m, sec) => format!("{m} min {sec:02} s"),
        (h, m, _) => format!("{h} h {m:02} min"),
    }
}

fn score(c: &Candidate) -> String {
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    format!(
        "following {}, homing {} (mean {:.3})",
        f(c.follow),
        f(c.home),
        c.score
    )
}

#[allow(clippy::print_stdout)]
pub fn run(args: RecipeArgs) -> Result<ExitCode> {
    let cfg = RecipeConfig::read(&args.config)?;
    let stop = stop_on_signals()?;
    let opts = RecipeOptions {
        variant: args.variant,
    };
    let mut train: Option<TrainProgress> = None;
    let mut bar: Option<ProgressBar> = None;
    let clear = |bar: &mut Option<ProgressBar>| {
        if let Some(b) = bar.take() {
            b.finish_and_clear();
        }
    };
    let report = recipe::run(
        &cfg,
        &args.config,
        &opts,
        &args.out,
        &stop,
        &mut |e| match e {
            RecipeEvent::Data { dataset } => println!("data: {dataset}"),
            RecipeEvent::Phase {
                index,
                total,
                phase,
                left_s,
            } => {
                let kind = phase.kind.as_str();
                let mut what = if phase.name == kind {
                    phase.name.clone()
                } else {
                    format!("{} ({kind})", phase.name)
                };
                if phase.steps > 0 {
                    what.push_str(&format!(", {} steps", phase.steps));
                }
                if !phase.beta.is_empty() {
                    what.push_str(&format!(" x {} rounds", phase.beta.len()));
                }
                println!(
                    "phase {index}/{total}: {what} (about {} left for the recipe)",
                    duration(left_s)
                );
            }
            RecipeEvent::Run(dir) => {
                if let Some(t) = train.as_mut() {
                    t.finish();
                }
                train = Some(TrainProgress::new(dir));
            }
            RecipeEvent::Dagger(DaggerEvent::Train(e)) => {
                if let Some(t) = train.as_mut() {
                    t.on_event(e);
                }
            }
            RecipeEvent::Dagger(DaggerEvent::Rollouts {
                dataset, episodes, ..
            }) => {
                clear(&mut bar);
                bar = Some(progress_bar(episodes, &format!("roll-outs ({dataset})")));
            }
            RecipeEvent::Dagger(DaggerEvent::RolloutProgress(n)) => {
                if let Some(b) = &bar {
                    b.inc(n);
                }
            }
            RecipeEvent::Dagger(DaggerEvent::RolloutsDone(r)) => {
                clear(&mut bar);
                println!("{}", shards_made("data", r));
            }
            RecipeEvent::Dagger(_) => {}
            RecipeEvent::Features(f) => {
                if f.done == 1 {
                    clear(&mut bar);
                    bar = Some(progress_bar(f.total as u64, "phi features"));
                }
                if let Some(b) = &bar {
                    b.set_position(f.done as u64);
                }
                if f.done == f.total {
                    clear(&mut bar);
                }
            }
            RecipeEvent::Select { model, episodes } => {
                if let Some(t) = train.as_mut() {
                    t.finish();
                }
                clear(&mut bar);
                bar = Some(progress_bar(
                    episodes as u64,
                    &format!("validating {}", model.display()),
                ));
            }
            RecipeEvent::SelectProgress => {
                if let Some(b) = &bar {
                    b.inc(1);
                }
            }
            RecipeEvent::Selected(c) => {
                clear(&mut bar);
                println!("  {}: {}", c.model.display(), score(c));
            }
            RecipeEvent::PhaseDone { record, left_s } => {
                if let Some(t) = train.as_mut() {
                    t.finish();
                }
                clear(&mut bar);
                let chosen = record.chosen.as_ref().map_or("-".to_string(), |c| {
                    format!("{}: {}", c.model.display(), score(c))
                });
                let cache = record.cache.as_ref().map_or(String::new(), |c| {
                    format!(
                        "; features of {} shards ({} computed)",
                        c.shards, c.computed
                    )
                });
                let took = if record.found {
                    format!("found finished in {}", duration(record.wall_s))
                } else {
                    format!("done in {}", duration(record.wall_s))
                };
                println!(
                    "phase {} {} {took} ({} new episodes, {} in all{cache}); model {chosen}; about {} left",
                    record.index,
                    record.name,
                    record.new_episodes,
                    record.data_episodes,
                    duration(left_s)
                );
            }
        },
    );
    if let Some(t) = train.as_mut() {
        t.finish();
    }
    clear(&mut bar);
    let report = report.with_context(|| format!("recipe into {}", args.out.display()))?;
    if report.interrupted {
        eprintln!(
            "interrupted after {} of {} phases; continue with the same command",
            report.phases.len(),
            cfg.phase.len()
        );
        return Ok(ExitCode::from(report.signal.map_or(1, signal_status)));
    }
    let model = report
        .model
        .as_ref()
        .context("a finished recipe has a model")?;
    println!(
        "recipe done in {}: {}; model: {}; record: {}",
        duration(report.wall_s),
        score(model),
        model.model.display(),
        args.out.join(recipe::RECIPE_FILE).display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::duration;

    #[test]
    fn durations_read_as_hours_minutes_or_seconds() {
        assert_eq!(duration(40.4), "40 s");
        assert_eq!(duration(750.0), "12 min 30 s");
        assert_eq!(duration(3900.0), "1 h 05 min");
        assert_eq!(duration(-3.0), "0 s");
    }
}
