//! `rpf train`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rpf_train::run::{self, Event, Mode};
use rpf_train::{SignalFlag, TrainConfig, train};

/// Train the RPF network on a dataset's shards, with validation and
/// checkpoints; Ctrl-C or SIGTERM stops after the current step with a
/// checkpoint and exits with status 130 or 143 (128 + the signal), and
/// `--resume` continues exactly.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Train config (configs/train/*.toml); with --resume the run's own
    /// config.toml is used when this is left out.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run directory (config, metrics, checkpoints, the trained model).
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out from its newest checkpoint (a finished run
    /// is left as it is); with --config, start it if --out holds no run yet.
    #[arg(long)]
    resume: bool,
    /// Override a config value, e.g. --set optim.lr=3e-4 --set steps=200 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Model variant: rpf, no-visual-memory, no-recurrence,
    /// constant-increment, plain-gru, nearest-neighbour (sets model.variant).
    #[arg(long, value_parser = parse_variant)]
    variant: Option<rpf_model::Variant>,
    /// Start from the weights of a saved model directory, e.g. a previous
    /// run's RUN_DIR/model for the next DAgger round (sets model.init).
    #[arg(long, value_name = "MODEL_DIR")]
    init: Option<PathBuf>,
}

fn bar_for(step: u64, total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} step {pos}/{len} [{bar:30}] {msg} (elapsed {elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(step);
    bar.reset_eta();
    bar
}

/// The exit status of a command stopped by signal `signal`: 128 + its
/// number, as a shell reports it (130 for SIGINT, 143 for SIGTERM).
pub(crate) fn signal_status(signal: i32) -> u8 {
    u8::try_from(128 + signal).unwrap_or(u8::MAX)
}

/// Stop after the current step on SIGINT or SIGTERM; a second one while
/// the first is being handled terminates at once (with the same status).
pub(crate) fn stop_on_signals() -> Result<SignalFlag> {
    let stop = SignalFlag::new();
    let stopping = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let handler = "installing the signal handler";
        signal_hook::flag::register_conditional_shutdown(
            sig,
            i32::from(signal_status(sig)),
            stopping.clone(),
        )
        .context(handler)?;
        signal_hook::flag::register(sig, stopping.clone()).context(handler)?;
        let number = usize::try_from(sig).context(handler)?;
        signal_hook::flag::register_usize(sig, stop.handle(), number).context(handler)?;
    }
    Ok(stop)
}

/// `rpf train`: exits 0 when the run is finished, 128 + the signal when a
/// signal stopped it (its state saved for `--resume`).
/// Progress bar and validation lines of a training run.
pub(crate) struct TrainProgress {
    out: PathBuf,
    bar: Option<ProgressBar>,
    /// The feature cache's bar (frozen-phi runs) and its computed shards.
    features: Option<(ProgressBar, usize)>,
    smoothed: Option<f64>,
    trained: u64,
}

impl TrainProgress {
    pub(crate) fn new(out: &std::path::Path) -> Self {
        Self {
            out: out.to_path_buf(),
            bar: None,
            features: None,
            smoothed: None,
            trained: 0,
        }
    }

    #[allow(clippy::print_stdout)]
    pub(crate) fn on_event(&mut self, e: Event<'_>) {
        match e {
            Event::Start {
                step,
                total,
                episodes_per_epoch,
                resumed,
            } => {
                let b = bar_for(step, total);
                b.println(format!(
                    "{} {} at step {step} of {total} ({episodes_per_epoch} episodes per epoch)",
                    if resumed { "resuming" } else { "training" },
                    self.out.display()
                ));
                self.bar = Some(b);
            }
            Event::Step(r) => {
                self.trained += 1;
                let eps = self
                    .smoothed
                    .map_or(r.episodes_per_s, |s| 0.9 * s + 0.1 * r.episodes_per_s);
                self.smoothed = Some(eps);
                if let Some(b) = &self.bar {
                    b.set_position(r.step);
                    b.set_message(format!(
                        "loss {:.4} acc {:.3} lr {:.2e} {:.2} episodes/s",
                        r.loss, r.accuracy, r.lr, eps
                    ));
                }
            }
            Event::Validation(v) => {
                let mut line = format!("step {}: validation", v.step);
                if let Some(l) = v.val_loss {
                    line.push_str(&format!(
                        " loss {l:.4} acc {:.3}",
                        v.val_accuracy.unwrap_or(0.0)
                    ));
                }
                for c in &v.closed_loop {
                    line.push_str(&format!(
                        ", {} success {:.3} SPL {:.3} own-action accuracy {:.3}",
                        c.task, c.success, c.spl, c.good_actions
                    ));
                }
                if v.best {
                    line.push_str(" (best so far: saved to model/)");
                }
                match &self.bar {
                    Some(b) => b.println(line),
                    None => println!("{line}"),
                }
            }
            Event::Features(f) => {
                let (bar, computed) = self.features.get_or_insert_with(|| {
                    let b = crate::progress::progress_bar(
                        f.total as u64,
                        "phi features of the training shards",
                    );
                    if let Some(t) = &self.bar {
                        t.set_draw_target(indicatif::ProgressDrawTarget::hidden());
                    }
                    (b, 0)
                });
                *computed += usize::from(f.computed);
                bar.set_position(f.done as u64);
                if f.done == f.total {
                    bar.finish_and_clear();
                    let line = format!(
                        "phi frozen: features of {} shards ({} computed, {} read from the cache)",
                        f.total,
                        computed,
                        f.total - *computed
                    );
                    match &self.bar {
                        Some(b) => {
                            b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
                            b.println(line);
                        }
                        None => println!("{line}"),
                    }
                }
            }
            Event::Checkpoint { .. } => {}
        }
    }

    /// Clears the bar; the number of steps trained in this process.
    pub(crate) fn finish(&mut self) -> u64 {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        self.trained
    }
}

#[allow(clippy::print_stdout)]
pub fn run(args: TrainArgs) -> Result<ExitCode> {
    let mut overrides = args.set.clone();
    if let Some(v) = args.variant {
        overrides.push(format!("model.variant=\"{}\"", v.name()));
    }
    if let Some(d) = &args.init {
        overrides.push(format!("model.init=\"{}\"", d.display()));
    }
    let config_path = match (&args.config, args.resume) {
        (Some(p), _) => p.clone(),
        (None, true) => args.out.join(run::CONFIG_FILE),
        (None, false) => bail!("rpf train needs --config FILE (or --resume to continue --out)"),
    };
    let cfg = TrainConfig::read(&config_path, &overrides)
        .with_context(|| format!("reading train config {}", config_path.display()))?;
    let started = args.out.join(run::RUN_FILE).is_file();
    let mode = if args.resume && started {
        Mode::Resume
    } else {
        if args.resume {
            println!("no run in {} yet: starting it", args.out.display());
        }
        Mode::Fresh
    };

    let stop = stop_on_signals()?;

    let mut shown = TrainProgress::new(&args.out);
    let report = train(&cfg, &args.out, mode, &stop, &mut |e| shown.on_event(e));
    let trained = shown.finish();
    let report = report.with_context(|| format!("training into {}", args.out.display()))?;
    if report.interrupted {
        let by = report
            .signal
            .map_or(String::new(), |s| format!(" by signal {s}"));
        eprintln!(
            "interrupted{by} after step {} of {}; checkpoint written. Continue with: rpf train --out {} --resume",
            report.step,
            report.total,
            args.out.display()
        );
        // Not finished: a caller (e.g. make) must not go on to use the model.
        return Ok(ExitCode::from(report.signal.map_or(1, signal_status)));
    } else if trained == 0 && report.step == report.total {
        println!(
            "{}: finished run ({} steps): skipped; model: {}",
            args.out.display(),
            report.total,
            report
                .model_dir
                .map_or("-".to_string(), |d| d.display().to_string())
        );
    } else {
        println!(
            "{} steps done; last loss {}; model: {}",
            report.step,
            report
                .last_loss
                .map_or("-".to_string(), |l| format!("{l:.4}")),
            report
                .model_dir
                .map_or("-".to_string(), |d| d.display().to_string())
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn parse_variant(s: &str) -> Result<rpf_model::Variant, String> {
    s.parse().map_err(|e: rpf_model::ModelError| e.to_string())
}
