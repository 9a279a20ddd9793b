//! One validation: the loss over the validation episodes and closed-loop
//! success on the frozen episodes; `RUN_DIR/model` keeps the best weights
//! (or the last, with `val.keep = "last"`).

use std::path::Path;
use std::time::Instant;

use rpf_model::RpfModel;

use super::open::Validation;
use super::{Progress, write_model_dir};
use crate::checkpoint::{self, Best};
use crate::config::{Keep, TrainConfig};
use crate::error::TrainError;
use crate::metrics::ValRecord;
use crate::validate::{closed_loop, loss_over};

/// Validate `model` after `progress.step` steps, updating the best
/// validation; returns the record of `val.jsonl`.
pub(super) fn validate(
    cfg: &TrainConfig,
    out: &Path,
    model: &RpfModel,
    val: &Validation,
    progress: &mut Progress,
) -> Result<ValRecord, TrainError> {
    let t0 = Instant::now();
    let step = progress.step;
    let loss = if val.episodes.is_empty() {
        None
    } else {
        Some(loss_over(model, &val.episodes, cfg.batch_size)?)
    };
    let closed = match &val.closed_loop {
        Some(m) => Some(closed_loop(model, m, &val.scenes)?),
        None => None,
    };
    let this = Best {
        step,
        success: closed.as_ref().map(|c| c.1),
        val_loss: loss.map(|l| l.loss),
    };
    let is_best = match cfg.val.keep {
        Keep::Last => true,
        Keep::Best => progress.best.is_none_or(|b| this.beats(&b)),
        Keep::Success => progress.best.is_none_or(|b| this.beats_by_success(&b)),
    };
    if is_best && checkpoint::weights_finite(model) {
        write_model_dir(out, model)?;
        progress.wrote_model = true;
        progress.best = Some(this);
    }
    let (closed_loop, success, spl) = match closed {
        Some((per, s, p)) => (per, Some(s), Some(p)),
        None => (Vec::new(), None, None),
    };
    Ok(ValRecord {
        step,
        val_loss: loss.map(|l| l.loss),
        val_accuracy: loss.map(|l| l.accuracy),
        val_pointer_lag: loss.and_then(|l| l.pointer_lag),
        val_episodes: loss.map_or(0, |l| l.episodes),
        success,
        spl,
        closed_loop,
        best: progress.best.is_some_and(|b| b.step == step),
        seconds: t0.elapsed().as_secs_f64(),
    })
}
