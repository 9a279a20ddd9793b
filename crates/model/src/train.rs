//! One training step: forward, loss, backward, Adam.

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};

use crate::{EpisodeBatch, ModelError, RpfModel};

/// Statistics of one training step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainStats {
    /// The loss before the update.
    pub loss: f64,
    /// Good-action accuracy before the update.
    pub accuracy: f64,
    /// Counted steps in the batch.
    pub steps: usize,
}

/// The optimizer of DESIGN section 6: Adam with PyTorch's default betas and
/// epsilon (use a learning rate of 1e-4 as the authors did).
pub fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1.0e-8).init()
}

/// Forward, backward and one optimizer step on `batch` at learning rate `lr`.
/// The model must live on an autodiff device.
pub fn train_step(
    model: RpfModel,
    optimizer: &mut ModuleOptimizer,
    batch: &EpisodeBatch,
    lr: f64,
) -> Result<(RpfModel, TrainStats), ModelError> {
    let tensors = model.prepare(batch)?;
    let output = model.forward(&tensors);
    let loss = model.loss(&output, &tensors)?;
    let value = scalar(&loss.loss)?;
    let grads = GradientsParams::from_grads(loss.loss.backward(), &model);
    let model = optimizer.step(lr, model, grads);
    Ok((
        model,
        TrainStats {
            loss: value,
            accuracy: loss.accuracy,
            steps: loss.steps,
        },
    ))
}

/// The value of a one-element tensor.
pub(crate) fn scalar(t: &burn::tensor::Tensor<1>) -> Result<f64, ModelError> {
    let v: Vec<f32> = t
        .clone()
        .into_data()
        .try_into_vec()
        .map_err(|e| ModelError::Data(format!("{e:?}")))?;
    v.first()
        .map(|&x| f64::from(x))
        .ok_or_else(|| ModelError::Data("empty scalar".into()))
}
