//! Step-wise inference for closed-loop control.

use std::borrow::Cow;

use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

use crate::batch::{
    FEEDBACK_DIM, ImagePacker, Packer, feedback, memory_tensors, observation_tensor, resolve_rows,
};
use crate::model::{EncodedMemory, PolicyState, argmax};
use crate::{MemoryBatch, ModelError, NUM_ACTIONS, RpfModel};

/// The outputs of one control step for each of the B episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOutput {
    /// `[B, 4]` action logits, row-major.
    pub logits: Vec<f32>,
    /// `[B, 4]` action probabilities (softmax of the logits).
    pub probabilities: Vec<f32>,
    /// `[B]` pointer eta_t this step read the memory at (0-based).
    pub eta: Vec<f32>,
    /// `[B]` pointer increment applied after this step.
    pub increment: Vec<f32>,
}

impl StepOutput {
    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.eta.len()
    }

    /// Whether there are no episodes.
    pub fn is_empty(&self) -> bool {
        self.eta.is_empty()
    }

    /// The most likely action of episode `b`.
    pub fn greedy_action(&self, b: usize) -> u8 {
        argmax(&self.logits[b * NUM_ACTIONS..(b + 1) * NUM_ACTIONS]) as u8
    }
}

/// A closed-loop controller over B episodes: the memory is encoded once,
/// then each [`Controller::step`] takes one observation per episode and
/// carries the GRU state h and the pointer eta to the next call.
///
/// Build it from a model on a device without autodiff (for a training model,
/// `model.valid()`), or every step records a graph for nothing.
#[derive(Debug)]
pub struct Controller<'m> {
    /// Borrowed, or for [`RpfModel::into_controller`] a clone that shares
    /// the weights.
    model: Cow<'m, RpfModel>,
    device: Device,
    memory: EncodedMemory,
    state: PolicyState,
    batch: usize,
    steps: usize,
    /// The last step's observations (models with `previous_action`: the
    /// view-unchanged flag compares against them).
    last: Vec<u8>,
}

fn host(t: Tensor<2>) -> Result<Vec<f32>, ModelError> {
    t.into_data()
        .try_into_vec()
        .map_err(|e| ModelError::Data(format!("{e:?}")))
}

impl RpfModel {
    /// A controller for the episodes of `memory` (references, the paths to
    /// walk, homing flags), starting at h_1 = 0 and eta_1 = 0.
    pub fn controller(&self, memory: &MemoryBatch) -> Result<Controller<'_>, ModelError> {
        Controller::new(Cow::Borrowed(self), memory)
    }

    /// [`RpfModel::controller`] that owns the model (its parameters are
    /// shared, not copied): for a caller that keeps the controller beyond
    /// any borrow of the model, such as a Python object.
    pub fn into_controller(self, memory: &MemoryBatch) -> Result<Controller<'static>, ModelError> {
        Controller::new(Cow::Owned(self), memory)
    }
}

impl<'m> Controller<'m> {
    fn new(model: Cow<'m, RpfModel>, memory: &MemoryBatch) -> Result<Self, ModelError> {
        let this: &RpfModel = &model;
        memory.validate()?;
        if memory.num_episodes == 0 {
            return Err(ModelError::Batch("no episodes".into()));
        }
        if memory.keyed {
            return Err(ModelError::Batch(
                "the controller encodes its memory's pixels: a batch of image keys has none".into(),
            ));
        }
        let (h, w) = (memory.height, memory.width);
        let c = this.config();
        if (h, w) != (c.image_height, c.image_width) {
            return Err(ModelError::Resolution {
                got_h: h,
                got_w: w,
                want_h: c.image_height,
                want_w: c.image_width,
            });
        }
        let device = this.device();
        let mut packer = Packer::Images(Box::new(ImagePacker::new(
            h,
            w,
            memory.num_references * memory.memory_len,
        )));
        let inputs = crate::batch::Inputs::of(this.config());
        let (mut tensors, rows) = memory_tensors(memory, inputs, &mut packer, &device);
        let n = packer.len();
        let Packer::Images(packer) = packer else {
            unreachable!("an image packer")
        };
        let images = (*packer).finish(h, w, &device);
        tensors.image_rows = rows.map(|r| resolve_rows(r, n, &device));
        let table = this.feature_table(images, &device);
        let encoded = this.encode_memory(&tensors, &table);
        let state = this.initial_state(memory.num_episodes, &device);
        Ok(Controller {
            model,
            state,
            device,
            memory: encoded,
            batch: memory.num_episodes,
            steps: 0,
            last: Vec::new(),
        })
    }
}

impl Controller<'_> {
    /// Number of episodes B.
    pub fn num_episodes(&self) -> usize {
        self.batch
    }

    /// Number of steps taken since the start (or the last reset).
    pub fn steps_taken(&self) -> usize {
        self.steps
    }

    /// Back to h_1 = 0, eta_1 = 0 with the same memory.
    pub fn reset(&mut self) {
        self.state = self.model.initial_state(self.batch, &self.device);
        self.steps = 0;
        self.last.clear();
    }

    /// One step: `observations` holds the current RGB u8 HWC image of each
    /// of the B episodes (`[B, H, W, 3]`), `previous` the action code each
    /// episode executed since the last step (None at the first step). A
    /// model with `previous_action` needs `previous` from the second step
    /// on; other models ignore it.
    pub fn step(
        &mut self,
        observations: &[u8],
        previous: Option<&[u8]>,
    ) -> Result<StepOutput, ModelError> {
        let c = self.model.config();
        let (b, f) = (self.batch, c.feature_dim);
        let images =
            observation_tensor(observations, b, c.image_height, c.image_width, &self.device)?;
        let feedback = if c.previous_action {
            let il = observations.len() / b;
            let mut v = Vec::with_capacity(b * FEEDBACK_DIM);
            match (self.steps, previous) {
                (0, _) => (0..b).for_each(|_| v.extend_from_slice(&feedback(None, false))),
                (_, Some(p)) if p.len() == b => {
                    for (e, &a) in p.iter().enumerate() {
                        if usize::from(a) >= NUM_ACTIONS {
                            return Err(ModelError::Data(format!(
                                "previous action code {a} (expected 0..{NUM_ACTIONS})"
                            )));
                        }
                        let same =
                            observations[e * il..(e + 1) * il] == self.last[e * il..(e + 1) * il];
                        v.extend_from_slice(&feedback(Some(a), same));
                    }
                }
                (_, p) => {
                    return Err(ModelError::Data(format!(
                        "a model with previous_action needs the {b} previous actions at step {}, got {}",
                        self.steps + 1,
                        p.map_or("none".to_string(), |p| p.len().to_string())
                    )));
                }
            }
            self.last.clear();
            self.last.extend_from_slice(observations);
            Some(Tensor::<2>::from_data(
                burn::tensor::TensorData::new(v, [b, FEEDBACK_DIM]),
                &self.device,
            ))
        } else {
            None
        };
        let features = self.model.phi().forward(images);
        let (logits, eta, increment) = if let Some(l) = self
            .model
            .nn_logits(&self.memory, features.clone().reshape([b, 1, f]))
        {
            let zeros = Tensor::<2>::zeros([b, 1], &self.device);
            (l.reshape([b, NUM_ACTIONS]), zeros.clone(), zeros)
        } else {
            let scores = self
                .model
                .match_scores(&self.memory, features.clone().reshape([b, 1, f]))
                .map(|s| {
                    let [_, _, j] = s.dims();
                    s.reshape([b, j])
                });
            let pre = self
                .model
                .observation_input(features, feedback)
                .expect("non-nearest-neighbour variants have a policy");
            let (l, e, i, _) = self
                .model
                .policy_step(&self.memory, &mut self.state, pre, scores);
            (l, e, i)
        };
        self.steps += 1;
        let probabilities = host(softmax(logits.clone(), 1))?;
        Ok(StepOutput {
            logits: host(logits)?,
            probabilities,
            eta: host(eta)?,
            increment: host(increment)?,
        })
    }
}
