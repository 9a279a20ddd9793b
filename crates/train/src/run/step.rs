//! One optimisation step: the next batch, forward, the imitation loss (and
//! the pointer loss when configured), backward, one Adam update.

use std::time::Instant;

use rpf_model::burn::optim::{GradientsParams, ModuleOptimizer};
use rpf_model::{FeatureCache, RpfModel};

use super::Progress;
use crate::config::TrainConfig;
use crate::data::{EpisodeStream, Episodes, make_batch_with, progress_targets};
use crate::error::TrainError;
use crate::metrics::StepRecord;
use crate::validate::{host, pointer_lag, scalar};

/// Step `model` once after `progress.step` steps: returns the updated model
/// and the step's record. With `features` (a frozen-phi run) the batch's
/// feature table comes from them, so phi gets no gradient and stays as it
/// is. A non-finite loss stops the run before the update.
pub(super) fn step(
    cfg: &TrainConfig,
    model: RpfModel,
    optim: &mut ModuleOptimizer,
    stream: &mut EpisodeStream,
    progress: &Progress,
    features: Option<&FeatureCache>,
) -> Result<(RpfModel, StepRecord), TrainError> {
    let t0 = Instant::now();
    let Episodes { mut records, keys } = stream.next_episodes(cfg.batch_size)?;
    let step = progress.step + 1;
    if let Some(a) = &cfg.augment {
        crate::augment::augment(a, cfg.seed, step, &mut records);
    }
    let lr = cfg.optim.lr_at(step, cfg.steps);
    let batch = make_batch_with(&records, keys.as_deref())?;
    let tensors = match features {
        Some(f) => model.prepare_cached(&batch, f)?,
        None => model.prepare(&batch)?,
    };
    let output = model.forward(&tensors);
    let loss = model.loss(&output, &tensors)?;
    let value = scalar(loss.loss.clone())?;
    if !value.is_finite() {
        return Err(TrainError::NonFinite {
            step,
            value,
            last_finite: progress.last_finite,
            checkpoint: progress.last_checkpoint,
        });
    }
    let mut objective = loss.loss.clone();
    let (mut lag, mut err, mut pointer_loss, mut localize_loss) = (None, None, None, None);
    if cfg.model.config.variant.uses_pointer() {
        let eta = host(output.eta.clone())?;
        let progress = progress_targets(&records, batch.steps);
        let (l, e) = pointer_lag(&records, &progress, &eta, batch.steps);
        (lag, err) = (Some(l), Some(e));
        if cfg.optim.pointer_loss > 0.0 {
            let p = model.pointer_loss(&output, &tensors, progress.clone())?;
            pointer_loss = Some(scalar(p.clone())?);
            objective = objective + p * (cfg.optim.pointer_loss as f32);
        }
        if cfg.optim.localize_loss > 0.0 {
            let p = model.localization_loss(&output, &tensors, progress)?;
            localize_loss = Some(scalar(p.clone())?);
            objective = objective + p * (cfg.optim.localize_loss as f32);
        }
    }
    let grads = GradientsParams::from_grads(objective.backward(), &model);
    let model = optim.step(lr, model, grads);
    let seconds = t0.elapsed().as_secs_f64();
    let record = StepRecord {
        step,
        epoch: stream.cursor().epoch,
        loss: value,
        accuracy: loss.accuracy,
        pointer_lag: lag,
        pointer_error: err,
        pointer_loss,
        localize_loss,
        lr,
        episodes: records.len(),
        counted_steps: loss.steps,
        episodes_per_s: records.len() as f64 / seconds.max(1e-9),
        seconds,
    };
    Ok((model, record))
}
