//! Training-throughput benchmark (`rpf bench model`).

use std::fmt;
use std::time::{Duration, Instant};

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};

use crate::synthetic::{SyntheticSpec, synthetic_batch};
use crate::{ModelConfig, ModelError, RpfModel};

/// The network widths `rpf bench model` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "kebab-case")]
pub enum BenchPreset {
    /// [`ModelConfig::default`] (16-32-64-128-128).
    Default,
    /// [`ModelConfig::paper`] (32-64-128-256-512).
    Paper,
    /// Both.
    All,
}

impl BenchPreset {
    /// The configs of the preset.
    pub fn configs(self) -> Vec<ModelConfig> {
        match self {
            BenchPreset::Default => vec![ModelConfig::default()],
            BenchPreset::Paper => vec![ModelConfig::paper()],
            BenchPreset::All => vec![ModelConfig::default(), ModelConfig::paper()],
        }
    }
}

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchOptions {
    /// Episodes per training batch.
    pub episodes: usize,
    /// Memory length J.
    pub memory_len: usize,
    /// Roll-out length T.
    pub steps: usize,
    /// Untimed steps first.
    pub warmup: usize,
    /// Timed steps.
    pub iterations: usize,
    /// Adam learning rate.
    pub lr: f64,
}

impl Default for BenchOptions {
    /// 8 episodes of J = 30, T = 40 (the paper's base setting), 1 warm-up
    /// step and 3 timed steps.
    fn default() -> Self {
        Self {
            episodes: 8,
            memory_len: 30,
            steps: 40,
            warmup: 1,
            iterations: 3,
            lr: 1.0e-4,
        }
    }
}

/// Mean seconds per training step, by phase.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Host batch -> device tensors.
    pub prepare: f64,
    /// The whole forward (phi, memory, step loop) and the loss.
    pub forward: f64,
    /// Backward pass.
    pub backward: f64,
    /// Adam update.
    pub optimizer: f64,
    /// Of forward + backward: phi alone over the same images (measured
    /// separately), to split the CNN from the rest.
    pub phi_forward_backward: f64,
}

/// Result of [`bench_training`].
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    /// Conv widths, e.g. `32-64-128-256-512`.
    pub widths: String,
    /// Training throughput.
    pub episodes_per_s: f64,
    /// Images through phi per second (reference images + observations).
    pub images_per_s: f64,
    /// Mean seconds per training step.
    pub seconds_per_step: f64,
    /// Seconds of the fastest timed step (the least disturbed by other
    /// load on a shared machine).
    pub best_seconds_per_step: f64,
    /// Where the time goes.
    pub phases: PhaseTimes,
    /// The options measured.
    pub options: BenchOptions,
}

impl fmt::Display for BenchReport {
    /// `model <widths>: N episodes/s (best step M episodes/s)`
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "model {}: {:.2} episodes/s (best step {:.2} episodes/s)",
            self.widths,
            self.episodes_per_s,
            self.options.episodes as f64 / self.best_seconds_per_step
        )
    }
}

impl BenchReport {
    /// A multi-line breakdown of the step time.
    pub fn breakdown(&self) -> String {
        let p = &self.phases;
        let total = self.seconds_per_step;
        let pct = |x: f64| 100.0 * x / total;
        let rest = p.forward + p.backward - p.phi_forward_backward;
        format!(
            "  {:.3} s/step ({} episodes, {:.1} images/s)\n  \
             prepare   {:.3} s ({:.1}%)\n  \
             forward   {:.3} s ({:.1}%)\n  \
             backward  {:.3} s ({:.1}%)\n  \
             adam      {:.3} s ({:.1}%)\n  \
             of forward+backward: phi {:.3} s ({:.1}%), memory + controller {:.3} s ({:.1}%)",
            total,
            self.options.episodes,
            self.images_per_s,
            p.prepare,
            pct(p.prepare),
            p.forward,
            pct(p.forward),
            p.backward,
            pct(p.backward),
            p.optimizer,
            pct(p.optimizer),
            p.phi_forward_backward,
            pct(p.phi_forward_backward),
            rest,
            pct(rest),
        )
    }
}

fn sync(device: &Device) -> Result<(), ModelError> {
    device
        .sync()
        .map_err(|e| ModelError::Data(format!("{e:?}")))
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// Measure training steps (forward + backward + Adam) of `config` on
/// `device` (an autodiff device, e.g. `Device::flex().autodiff()`) on
/// synthetic episodes of the real shapes.
pub fn bench_training(
    config: &ModelConfig,
    options: &BenchOptions,
    device: &Device,
) -> Result<BenchReport, ModelError> {
    let spec = SyntheticSpec {
        seed: 1,
        ..SyntheticSpec::new(
            config.image_height,
            config.image_width,
            options.episodes,
            options.memory_len,
            options.steps,
        )
    };
    let batch = synthetic_batch(&spec)?;
    let mut model = RpfModel::new(config, device)?;
    let mut optimizer = crate::adam();
    let mut times = PhaseTimes::default();
    let mut images = 0usize;
    let mut best = f64::INFINITY;
    let iterations = options.iterations.max(1);
    // phi alone on the same images, forward + backward, interleaved with
    // the training steps so that both see the same machine load.
    let phi_images = model.prepare(&batch)?.images.clone();
    for i in 0..options.warmup + iterations {
        let timed = i >= options.warmup;
        if let Some(x) = phi_images.clone() {
            let t0 = Instant::now();
            let y: Tensor<2> = model.phi().forward(x);
            let _grads = y.sum().backward();
            sync(device)?;
            if timed {
                times.phi_forward_backward += secs(t0.elapsed());
            }
        }
        let t0 = Instant::now();
        let tensors = model.prepare(&batch)?;
        sync(device)?;
        let t1 = Instant::now();
        let output = model.forward(&tensors);
        let loss = model.loss(&output, &tensors)?;
        sync(device)?;
        let t2 = Instant::now();
        let grads = loss.loss.backward();
        sync(device)?;
        let t3 = Instant::now();
        let grads = GradientsParams::from_grads(grads, &model);
        model = optimizer.step(options.lr, model, grads);
        sync(device)?;
        let t4 = Instant::now();
        if timed {
            times.prepare += secs(t1 - t0);
            times.forward += secs(t2 - t1);
            times.backward += secs(t3 - t2);
            times.optimizer += secs(t4 - t3);
            best = best.min(secs(t4 - t0));
            images = tensors.num_images();
        }
    }
    let n = iterations as f64;
    times.prepare /= n;
    times.forward /= n;
    times.backward /= n;
    times.optimizer /= n;
    times.phi_forward_backward /= n;
    let step = times.prepare + times.forward + times.backward + times.optimizer;
    Ok(BenchReport {
        widths: config.widths_label(),
        episodes_per_s: options.episodes as f64 / step,
        images_per_s: images as f64 / step,
        seconds_per_step: step,
        best_seconds_per_step: best,
        phases: times,
        options: options.clone(),
    })
}
