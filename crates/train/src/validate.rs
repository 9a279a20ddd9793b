//! Validation: the loss on episodes of the val split, and closed-loop
//! success of the current model on a small frozen set of val episodes run
//! in the simulator.

use std::collections::BTreeMap;
use std::path::Path;

use rpf_eval::manifest::EvalManifest;
use rpf_eval::{RpfPolicy, freeze, run as eval_run};
use rpf_model::RpfModel;
use rpf_model::burn::module::Module;
use rpf_scenes::{Camera, Scene};
use rpf_shards::EpisodeRecord;
use rpf_sim::metrics::BootstrapConfig;

use crate::data::{make_batch, progress_targets};
use crate::error::TrainError;
use crate::metrics::ClosedLoop;

/// Loss, accuracy and pointer lag of a model over some episodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossSummary {
    /// Mean loss over counted steps.
    pub loss: f64,
    /// Good-action accuracy over counted steps.
    pub accuracy: f64,
    /// Mean pointer lag over valid steps (None without a pointer).
    pub pointer_lag: Option<f64>,
    /// Episodes.
    pub episodes: usize,
}

/// Mean (true progress - eta) and mean |true progress - eta| over the
/// valid steps of a batch, from the forward's `[B, T]` pointer values and
/// the batch's [`progress_targets`].
pub fn pointer_lag(
    records: &[EpisodeRecord],
    progress: &[f32],
    eta: &[f32],
    steps: usize,
) -> (f64, f64) {
    let (mut sum, mut abs, mut n) = (0.0f64, 0.0f64, 0usize);
    for (b, r) in records.iter().enumerate() {
        for i in b * steps..b * steps + r.steps().min(steps) {
            let d = f64::from(progress[i]) - f64::from(eta[i]);
            sum += d;
            abs += d.abs();
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    (sum / n, abs / n)
}

pub(crate) fn host(t: rpf_model::burn::tensor::Tensor<2>) -> Result<Vec<f32>, TrainError> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| TrainError::Model(rpf_model::ModelError::Data(format!("{e:?}"))))
}

pub(crate) fn scalar(t: rpf_model::burn::tensor::Tensor<1>) -> Result<f64, TrainError> {
    let v: Vec<f32> = t
        .into_data()
        .try_into_vec()
        .map_err(|e| TrainError::Model(rpf_model::ModelError::Data(format!("{e:?}"))))?;
    v.first()
        .map(|&x| f64::from(x))
        .ok_or_else(|| TrainError::Model(rpf_model::ModelError::Data("empty loss".into())))
}

/// The loss of `model` (any device; run without autodiff) over `episodes`
/// in batches of `batch_size`, weighted by counted steps.
pub fn loss_over(
    model: &RpfModel,
    episodes: &[EpisodeRecord],
    batch_size: usize,
) -> Result<LossSummary, TrainError> {
    let model = model.valid();
    let (mut loss, mut acc, mut counted) = (0.0f64, 0.0f64, 0usize);
    let (mut lag, mut lag_n) = (0.0f64, 0usize);
    for chunk in episodes.chunks(batch_size.max(1)) {
        let batch = make_batch(chunk)?;
        let tensors = model.prepare(&batch)?;
        let out = model.forward(&tensors);
        let l = model.loss(&out, &tensors)?;
        let value = scalar(l.loss)?;
        loss += value * l.steps as f64;
        acc += l.accuracy * l.steps as f64;
        counted += l.steps;
        if model.variant().uses_pointer() {
            let eta = host(out.eta)?;
            let progress = progress_targets(chunk, batch.steps);
            let (m, _) = pointer_lag(chunk, &progress, &eta, batch.steps);
            let n: usize = chunk.iter().map(|r| r.steps()).sum();
            lag += m * n as f64;
            lag_n += n;
        }
    }
    let c = counted.max(1) as f64;
    Ok(LossSummary {
        loss: loss / c,
        accuracy: acc / c,
        pointer_lag: (lag_n > 0).then(|| lag / lag_n as f64),
        episodes: episodes.len(),
    })
}

/// Freeze the closed-loop validation episodes: `episodes` following and
/// `episodes` homing episodes on val houses `0..houses` (generated under
/// `scenes_root` if missing), at `camera`. Deterministic.
pub fn freeze_closed_loop(
    episodes: usize,
    houses: u32,
    scenes_root: &Path,
    camera: &Camera,
) -> Result<EvalManifest, TrainError> {
    let spec = freeze::validation_suite(episodes, houses);
    Ok(freeze::freeze(&spec, scenes_root, camera)?)
}

/// Closed-loop results of `model` on a frozen manifest: per setting and
/// over all episodes (success, SPL).
pub fn closed_loop(
    model: &RpfModel,
    manifest: &EvalManifest,
    scenes: &BTreeMap<String, Scene>,
) -> Result<(Vec<ClosedLoop>, f64, f64), TrainError> {
    let policy = RpfPolicy::from_model(model.clone())?;
    let bootstrap = BootstrapConfig {
        resamples: 1,
        seed: 0,
    };
    let (_, episodes) = eval_run::evaluate(manifest, scenes, &policy, &bootstrap, &|| {})?;
    let mut per = Vec::new();
    for (si, s) in manifest.settings.iter().enumerate() {
        let e: Vec<_> = episodes.iter().filter(|e| e.setting == si).collect();
        if e.is_empty() {
            continue;
        }
        let n = e.len() as f64;
        per.push(ClosedLoop {
            task: s.task.as_str().to_string(),
            episodes: e.len(),
            success: e.iter().filter(|e| e.metrics.success).count() as f64 / n,
            spl: e.iter().map(|e| e.metrics.spl).sum::<f64>() / n,
            good_actions: e.iter().map(|e| e.good_actions).sum::<f64>() / n,
        });
    }
    let n = episodes.len().max(1) as f64;
    let success = episodes.iter().filter(|e| e.metrics.success).count() as f64 / n;
    let spl = episodes.iter().map(|e| e.metrics.spl).sum::<f64>() / n;
    Ok((per, success, spl))
}
