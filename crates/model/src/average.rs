//! Weight averaging of models of one architecture ("model soups",
//! stochastic weight averaging over saved rounds).
//!
//! Models that were fine-tuned from one another (the rounds of a DAgger
//! phase, the phases of a recipe) usually lie in one basin of the loss, and
//! the mean of their weights is a model of its own that is often steadier
//! than any of them. [`RpfModel::average`] takes the weighted mean of every
//! float parameter, in f64 and in a fixed order, so the same inputs give
//! the same bytes.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Tensor, TensorData};

use crate::store::float_params;
use crate::{ModelConfig, ModelError, RpfModel};

/// Replaces the float parameters, in visiting order, by given values.
struct Replace {
    values: std::vec::IntoIter<(Vec<usize>, Vec<f32>)>,
}

impl ModuleMapper for Replace {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (dims, values) = self
            .values
            .next()
            .expect("one value per parameter (checked before mapping)");
        param.map(|t| {
            let device = t.device();
            Tensor::from_data(TensorData::new(values, dims), &device)
        })
    }
}

/// The config with the seed of the initial weights cleared: models trained
/// from one another share everything else.
fn architecture(c: &ModelConfig) -> ModelConfig {
    c.clone().with_seed(0)
}

impl RpfModel {
    /// The weighted mean of the models' weights, `sum_k w_k theta_k /
    /// sum_k w_k`, as a model with the first model's config and device.
    ///
    /// The models must share their config (the seed of the initial weights
    /// aside); weights must be finite and non-negative with a positive sum.
    /// Sums run in f64 over the models in the given order, so the result is
    /// deterministic.
    pub fn average(models: &[(&RpfModel, f64)]) -> Result<RpfModel, ModelError> {
        let bad = |m: String| Err(ModelError::Config(m));
        let Some(((first, _), rest)) = models.split_first() else {
            return bad("averaging needs at least one model".into());
        };
        for (k, (m, _)) in rest.iter().enumerate() {
            if architecture(m.config()) != architecture(first.config()) {
                return bad(format!(
                    "model {} has another config than model 1 (variant {} widths {} against {} {}, or another option)",
                    k + 2,
                    m.config().variant,
                    m.config().widths_label(),
                    first.config().variant,
                    first.config().widths_label(),
                ));
            }
        }
        if let Some((k, (_, w))) = models
            .iter()
            .enumerate()
            .find(|(_, (_, w))| !w.is_finite() || *w < 0.0)
        {
            return bad(format!(
                "model {} has weight {w}: weights must be >= 0",
                k + 1
            ));
        }
        let total: f64 = models.iter().map(|(_, w)| w).sum();
        if total <= 0.0 {
            return bad("the averaging weights sum to 0".into());
        }

        let params: Vec<_> = models
            .iter()
            .map(|(m, _)| float_params(*m))
            .collect::<Result<_, _>>()?;
        if let Some(k) = params.iter().position(|p| p.len() != params[0].len()) {
            return bad(format!(
                "model {} has {} parameter tensors, model 1 has {}",
                k + 1,
                params[k].len(),
                params[0].len()
            ));
        }
        let mut averaged = Vec::with_capacity(params[0].len());
        for (i, first) in params[0].iter().enumerate() {
            let (name, dims) = (&first.name, &first.dims);
            let mut sum = vec![0.0f64; first.values.len()];
            for (k, p) in params.iter().enumerate() {
                let (other, other_dims, v) = (&p[i].name, &p[i].dims, &p[i].values);
                if other != name || other_dims != dims {
                    return bad(format!(
                        "model {} parameter {other} {other_dims:?} does not match model 1's {name} {dims:?}",
                        k + 1
                    ));
                }
                let w = models[k].1 / total;
                for (s, x) in sum.iter_mut().zip(v) {
                    *s += w * f64::from(*x);
                }
            }
            averaged.push((dims.clone(), sum.into_iter().map(|s| s as f32).collect()));
        }
        let mut replace = Replace {
            values: averaged.into_iter(),
        };
        Ok((*first).clone().map(&mut replace))
    }
}
