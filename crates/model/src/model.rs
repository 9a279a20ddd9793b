//! The RPF network: phi, psi, homing synthesis, the pointer read-out and the
//! controller, with the paper's comparison variants.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::{log_softmax, relu, sigmoid, softmax, tanh};
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Device, Tensor, TensorData};

use crate::batch::{BatchTensors, FEEDBACK_DIM, MemoryTensors, NUM_ACTIONS};
use crate::init::{Gain, Init};
use crate::kernels;
use crate::{EpisodeBatch, ModelConfig, ModelError, Variant};

/// Large negative logit used to mask entries out of a softmax.
const MASKED: f32 = 1.0e4;

/// On backends without phi's fused kernels (GPUs), phi runs burn's
/// convolutions over chunks of images whose first-layer output is at most
/// this many bytes, keeping every temporary of the conv kernels small. The
/// fully connected layers then run once over the whole stack.
pub const PHI_CHUNK_BYTES: usize = 4 << 20;

/// phi: 3x3 conv + 2x2 max-pool + ReLU per layer, then two fully
/// connected layers. `[N, H, W, 3]` (channels last, as images are stored)
/// `-> [N, feature_dim]`.
///
/// On burn's CPU backend each conv layer is one fused kernel
/// ([`crate::kernels`]) that keeps the images channels-last throughout;
/// elsewhere burn's own operations run in NCHW. Both flatten the last map
/// in NCHW order, so a model's weights mean the same on either path.
#[derive(Module, Debug)]
pub struct Phi {
    convs: Vec<Conv2d>,
    fc1: Linear,
    fc2: Linear,
}

impl Phi {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let mut convs = Vec::with_capacity(config.conv_widths.len());
        let mut c_in = 3;
        for (i, &c_out) in config.conv_widths.iter().enumerate() {
            convs.push(init.conv3x3(&format!("phi.convs.{i}"), c_in, c_out, Gain::Relu));
            c_in = c_out;
        }
        let (h, w) = config.final_map_size();
        Self {
            convs,
            fc1: init.linear("phi.fc1", c_in * h * w, config.fc_hidden, Gain::Relu, true),
            fc2: init.linear(
                "phi.fc2",
                config.fc_hidden,
                config.feature_dim,
                Gain::Linear,
                true,
            ),
        }
    }

    /// The convolutions, first layer first.
    pub fn convs(&self) -> &[Conv2d] {
        &self.convs
    }

    /// Encode a stack of channels-last images `[N, H, W, 3]`.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        if kernels::fused_on(&images.device()) {
            let x = self.convolve_fused(images);
            self.fc2.forward(relu(self.fc1.forward(x)))
        } else {
            self.forward_reference(images)
        }
    }

    /// phi with burn's own operations (`conv2d`, `max_pool2d`, `relu` in
    /// NCHW) on any backend: what GPUs run, and the definition the fused
    /// CPU kernels are tested against.
    pub fn forward_reference(&self, images: Tensor<4>) -> Tensor<2> {
        let x = self.convolve_chunked(images.permute([0, 3, 1, 2]));
        self.fc2.forward(relu(self.fc1.forward(x)))
    }

    /// The conv stack with the fused kernels, `[n, H, W, 3] -> [n, C h w]`.
    fn convolve_fused(&self, images: Tensor<4>) -> Tensor<2> {
        let mut x = images;
        for conv in &self.convs {
            let bias = conv.bias.as_ref().expect("phi's convolutions have a bias");
            x = kernels::conv_block(x, conv.weight.val(), bias.val());
        }
        let [n, h, w, c] = x.dims();
        x.permute([0, 3, 1, 2]).reshape([n, c * h * w])
    }

    /// burn's conv stack over chunks of NCHW images.
    fn convolve_chunked(&self, images: Tensor<4>) -> Tensor<2> {
        let [n, _, h, w] = images.dims();
        let first = self.convs.first().map_or(1, |c| c.weight.dims()[0]);
        let chunk = (PHI_CHUNK_BYTES / (first * h * w * 4)).max(1);
        if n <= chunk {
            self.convolve(images)
        } else {
            let parts = (0..n)
                .step_by(chunk)
                .map(|s| self.convolve(images.clone().narrow(0, s, chunk.min(n - s))))
                .collect();
            Tensor::cat(parts, 0)
        }
    }

    /// The convolutional stack, flattened: `[n, 3, H, W] -> [n, C h w]`.
    fn convolve(&self, images: Tensor<4>) -> Tensor<2> {
        let pool = MaxPoolOptions::new([2, 2]);
        let mut x = images;
        for conv in &self.convs {
            // max-pool and ReLU commute; pooling first applies the ReLU to a
            // quarter of the values.
            x = relu(max_pool2d(conv.forward(x), pool.clone()));
        }
        let [n, c, h, w] = x.dims();
        x.reshape([n, c * h * w])
    }
}

/// A two-layer perceptron with a ReLU in between.
#[derive(Module, Debug)]
pub struct Mlp {
    l1: Linear,
    l2: Linear,
}

impl Mlp {
    fn new(name: &str, d_in: usize, hidden: usize, d_out: usize, init: &Init<'_>) -> Self {
        Self {
            l1: init.linear(&format!("{name}.l1"), d_in, hidden, Gain::Relu, true),
            l2: init.linear(&format!("{name}.l2"), hidden, d_out, Gain::Linear, true),
        }
    }

    fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.l2.forward(relu(self.l1.forward(x)))
    }
}

/// Homing feature synthesis (paper section 3.2):
/// omega_ij = Omega(phi(I_i), delta(p_i, p~_j)), a two-layer MLP whose
/// output is a feature contribution and a score; phi^(p~_j) = sum_i
/// softmax_i(score_ij) omega_ij over the valid memory steps i (the learned
/// weighted sum Sigma_g).
#[derive(Module, Debug)]
pub struct Synthesis {
    /// First layer, image-feature part (applied once per source image).
    feature: Linear,
    /// First layer, relative-pose part (applied per pair).
    pose: Linear,
    /// Second layer: feature contribution and score.
    out: Linear,
}

impl Synthesis {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let (f, h) = (config.feature_dim, config.mlp_hidden);
        Self {
            feature: init.linear("synthesis.feature", f, h, Gain::Relu, true),
            pose: init.linear("synthesis.pose", 4, h, Gain::Relu, false),
            out: init.linear("synthesis.out", h, f + 1, Gain::Linear, true),
        }
    }

    /// `sources [B, J, F]`, `delta [B, J (target), J (source), 4]`,
    /// `mask [B, J]` -> synthesised features `[B, J (target), F]`.
    fn forward(&self, sources: Tensor<3>, delta: Tensor<4>, mask: Tensor<2>) -> Tensor<3> {
        let [b, j, f] = sources.dims();
        let a = self.feature.forward(sources).unsqueeze_dim::<4>(1);
        let hidden = relu(a + self.pose.forward(delta));
        let o = self.out.forward(hidden);
        let omega = o.clone().narrow(3, 0, f);
        let score = o.narrow(3, f, 1).reshape([b, j, j]);
        let score = score + (mask.unsqueeze_dim::<3>(1) - 1.0) * MASKED;
        let w = softmax(score, 2);
        w.reshape([b * j, 1, j])
            .matmul(omega.reshape([b * j, j, f]))
            .reshape([b, j, f])
    }
}

/// One GRU update with PyTorch's gate equations (r, z, n order):
/// `pre` holds the input pre-activations `[B, 3H]` (bias included),
/// `hidden` maps h to its `[B, 3H]` pre-activations.
fn gru_update(pre: Tensor<2>, h: Tensor<2>, hidden: &Linear) -> Tensor<2> {
    let [_, h3] = pre.dims();
    let hs = h3 / 3;
    let gh = hidden.forward(h.clone());
    let rz = sigmoid(pre.clone().narrow(1, 0, 2 * hs) + gh.clone().narrow(1, 0, 2 * hs));
    let r = rz.clone().narrow(1, 0, hs);
    let z = rz.narrow(1, hs, hs);
    let n = tanh(pre.narrow(1, 2 * hs, hs) + r * gh.narrow(1, 2 * hs, hs));
    // (1 - z) * n + z * h
    n.clone() + z * (h - n)
}

/// The controller pi. Its input projection is split into a memory part
/// (mu_t, or the plain GRU's context) and an observation part phi(O_t), so
/// that the observation part of every step is one matrix product over the
/// whole episode.
#[derive(Module, Debug)]
pub struct Policy {
    memory_in: Linear,
    obs_in: Linear,
    /// The feedback input (previous action, view unchanged) when the model
    /// has `previous_action`.
    feedback: Option<Linear>,
    /// h -> gate pre-activations; `None` for the feed-forward variant.
    hidden: Option<Linear>,
    /// -> 4 action logits (+ the increment b when it is learned).
    head: Linear,
}

impl Policy {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let v = config.variant;
        let (width, gain) = if v.is_recurrent() {
            (3 * config.gru_hidden, Gain::Linear)
        } else {
            (config.mlp_hidden, Gain::Relu)
        };
        let head_in = if v.is_recurrent() {
            config.gru_hidden
        } else {
            config.mlp_hidden
        };
        let head_out = NUM_ACTIONS + usize::from(v.learns_increment());
        Self {
            memory_in: init.linear("policy.memory_in", config.memory_dim, width, gain, false),
            obs_in: init.linear("policy.obs_in", config.feature_dim, width, gain, true),
            feedback: config
                .previous_action
                .then(|| init.linear("policy.feedback", FEEDBACK_DIM, width, gain, false)),
            hidden: v.is_recurrent().then(|| {
                init.linear(
                    "policy.hidden",
                    config.gru_hidden,
                    width,
                    Gain::Linear,
                    true,
                )
            }),
            head: init.linear("policy.head", head_in, head_out, Gain::Linear, true),
        }
    }
}

/// The plain-GRU variant's memory reader: a GRU over psi(M_j), j = 1..J,
/// holding its state on padded steps.
#[derive(Module, Debug)]
pub struct Encoder {
    input: Linear,
    hidden: Linear,
}

impl Encoder {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let d = config.memory_dim;
        Self {
            input: init.linear("encoder.input", d, 3 * d, Gain::Linear, true),
            hidden: init.linear("encoder.hidden", d, 3 * d, Gain::Linear, true),
        }
    }

    /// `memory [B, J, D]`, `mask [B, J]` -> final state `[B, D]`.
    fn forward(&self, memory: Tensor<3>, mask: Tensor<2>) -> Tensor<2> {
        let [b, j, d] = memory.dims();
        let pre = self.input.forward(memory);
        let mut h = Tensor::zeros([b, d], &pre.device());
        for k in 0..j {
            let step = pre.clone().narrow(1, k, 1).reshape([b, 3 * d]);
            let new = gru_update(step, h.clone(), &self.hidden);
            let m = mask.clone().narrow(1, k, 1);
            h = h.clone() + m * (new - h);
        }
        h
    }
}

/// The trained-nearest-neighbour variant: a learned similarity between
/// phi(O_t) and the memory features votes for the memory steps' actions.
#[derive(Module, Debug)]
pub struct NearestNeighbour {
    query: Linear,
    key: Linear,
    /// Log of the similarity's inverse temperature.
    log_scale: Param<Tensor<1>>,
    /// Per-action logit offset (lets the policy say "stay", which
    /// demonstrations rarely contain).
    action_bias: Param<Tensor<1>>,
}

impl NearestNeighbour {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let f = config.feature_dim;
        Self {
            query: init.linear("nn.query", f, f, Gain::Linear, true),
            key: init.linear("nn.key", f, f, Gain::Linear, true),
            log_scale: init.constant("nn.log_scale", 0.0, 1),
            action_bias: init.constant("nn.action_bias", 0.0, NUM_ACTIONS),
        }
    }

    /// `obs [B, T, F]` against the memory -> logits `[B, T, 4]`.
    fn forward(&self, memory: &EncodedMemory, obs: Tensor<3>) -> Tensor<3> {
        let keys = memory
            .keys
            .clone()
            .expect("nearest-neighbour memory has keys");
        let votes = memory
            .votes
            .clone()
            .expect("nearest-neighbour memory has votes");
        let [_, _, f] = obs.dims();
        let q = self.query.forward(obs);
        let scale = self.log_scale.val().exp().reshape([1, 1, 1]) / (f as f32).sqrt();
        let s = q.matmul(keys.swap_dims(1, 2)) * scale;
        let s = s + (memory.mask.clone().unsqueeze_dim::<3>(1) - 1.0) * MASKED;
        let p = softmax(s, 2).matmul(votes);
        (p + 1.0e-4).log() + self.action_bias.val().reshape([1, 1, NUM_ACTIONS])
    }
}

/// The pointer's visual localisation (model option `localize`): a learned
/// match between the observation and every memory entry, and the slope of
/// the prior that keeps the pointer near where the controller expects the
/// robot to be.
#[derive(Module, Debug)]
pub struct Localizer {
    query: Linear,
    key: Linear,
    /// Log of the match's inverse temperature.
    log_scale: Param<Tensor<1>>,
    /// Log of the prior's slope lambda (logit per memory step of distance).
    log_slope: Param<Tensor<1>>,
}

impl Localizer {
    fn new(config: &ModelConfig, init: &Init<'_>) -> Self {
        let f = config.feature_dim;
        Self {
            query: init.linear("localize.query", f, f, Gain::Linear, true),
            key: init.linear("localize.key", f, f, Gain::Linear, true),
            log_scale: init.constant("localize.log_scale", 0.0, 1),
            log_slope: init.constant("localize.log_slope", 0.0, 1),
        }
    }

    /// Match scores of `obs [B, T, F]` against the memory keys `[B, J, F]`:
    /// `[B, T, J]`.
    fn scores(&self, keys: &Tensor<3>, obs: Tensor<3>) -> Tensor<3> {
        let [_, _, f] = obs.dims();
        let q = self.query.forward(obs);
        let scale = self.log_scale.val().exp().reshape([1, 1, 1]) / (f as f32).sqrt();
        q.matmul(keys.clone().swap_dims(1, 2)) * scale
    }

    /// Read-out weights `[B, J]` of one step: softmax over the valid memory
    /// steps of the match `scores [B, J]` minus lambda |j - centre|.
    fn weights(
        &self,
        scores: Tensor<2>,
        centre: Tensor<2>,
        index: &Tensor<2>,
        mask: Tensor<2>,
    ) -> Tensor<2> {
        let slope = self.log_slope.val().exp().reshape([1, 1]);
        let prior = (index.clone() - centre).abs() * slope;
        softmax(scores - prior + (mask - 1.0) * MASKED, 1)
    }
}

/// The RPF network and its comparison variants (one struct; the modules a
/// variant does not use are absent).
#[derive(Module, Debug)]
pub struct RpfModel {
    pub(crate) phi: Phi,
    psi: Option<Mlp>,
    synthesis: Option<Synthesis>,
    encoder: Option<Encoder>,
    policy: Option<Policy>,
    nn: Option<NearestNeighbour>,
    localizer: Option<Localizer>,
    #[module(skip)]
    config: ModelConfig,
}

/// The memory of a batch after encoding: what the step loop reads.
#[derive(Clone, Debug)]
pub(crate) struct EncodedMemory {
    /// `[B, J, D]` psi(M_j), for the pointer variants.
    psi: Option<Tensor<3>>,
    /// `[B, J]` 0/1 validity.
    mask: Tensor<2>,
    /// `[1, J]` memory indices 0..J-1.
    index: Tensor<2>,
    /// Plain GRU: the context's input pre-activations `[B, 3H]`.
    context: Option<Tensor<2>>,
    /// Nearest neighbour: `[B, J, F]` keys and `[B, J, 4]` action votes.
    keys: Option<Tensor<3>>,
    votes: Option<Tensor<3>>,
    /// Localising models: `[B, J, F]` the memory's match keys.
    match_keys: Option<Tensor<3>>,
}

/// The recurrent state carried from one observation to the next.
#[derive(Clone, Debug)]
pub(crate) struct PolicyState {
    /// `[B, H]` GRU state (None for the stateless variants).
    h: Option<Tensor<2>>,
    /// `[B, 1]` memory pointer.
    eta: Tensor<2>,
}

/// Output of the batched training forward.
#[derive(Clone, Debug)]
pub struct ForwardOutput {
    /// `[B, T, 4]` action logits.
    pub logits: Tensor<3>,
    /// `[B, T]` pointer eta_t used at each step (0-based; eta_1 = 0).
    /// Zero for the variants without a pointer.
    pub eta: Tensor<2>,
    /// `[B, T]` pointer increments sigma(b_t) = 1 + tanh(b_t) (exactly 1 for
    /// the constant-increment variant, 0 without a pointer).
    pub increments: Tensor<2>,
    /// `[B, T, J]` the localisation weights of each step (models with
    /// `localize`; None otherwise).
    pub localization: Option<Tensor<3>>,
}

/// The training loss of a batch.
#[derive(Clone, Debug)]
pub struct LossOutput {
    /// Scalar `[1]`: mean over counted steps of -log(sum of the good
    /// actions' probabilities).
    pub loss: Tensor<1>,
    /// Fraction of counted steps whose most likely action is good.
    pub accuracy: f64,
    /// Number of counted steps.
    pub steps: usize,
}

/// Attention weights of the read-out: `exp(-|eta - j|)` for each memory
/// step j, zero where `mask` is 0. `eta [B, 1]`, `mask [B, J]` -> `[B, J]`.
pub fn read_weights(eta: Tensor<2>, mask: Tensor<2>) -> Tensor<2> {
    let [_, j] = mask.dims();
    let index = memory_index(j, &mask.device());
    read_weights_with(eta, &index, mask)
}

fn memory_index(j: usize, device: &Device) -> Tensor<2> {
    let v: Vec<f32> = (0..j).map(|k| k as f32).collect();
    Tensor::from_data(TensorData::new(v, [1, j]), device)
}

fn read_weights_with(eta: Tensor<2>, index: &Tensor<2>, mask: Tensor<2>) -> Tensor<2> {
    (eta - index.clone()).abs().neg().exp() * mask
}

impl RpfModel {
    /// A freshly initialised model on `device`. The weights are a pure
    /// function of the config (seeded by `config.seed` through the project's
    /// own random stream, not burn's device RNG), so the same config gives
    /// bit-identical weights in every run and thread. Use an autodiff device
    /// (`Device::flex().autodiff()`) to train, a plain one to run.
    pub fn new(config: &ModelConfig, device: &Device) -> Result<Self, ModelError> {
        config.validate()?;
        let init = Init::new(config.seed, device);
        let v = config.variant;
        let tuple = NUM_ACTIONS
            + 4
            + if v.uses_visual_memory() {
                config.feature_dim
            } else {
                0
            };
        let nn = matches!(v, Variant::NearestNeighbour);
        Ok(Self {
            phi: Phi::new(config, &init),
            psi: (!nn).then(|| Mlp::new("psi", tuple, config.mlp_hidden, config.memory_dim, &init)),
            synthesis: v
                .uses_visual_memory()
                .then(|| Synthesis::new(config, &init)),
            encoder: matches!(v, Variant::PlainGru).then(|| Encoder::new(config, &init)),
            policy: (!nn).then(|| Policy::new(config, &init)),
            nn: nn.then(|| NearestNeighbour::new(config, &init)),
            localizer: config.localize.then(|| Localizer::new(config, &init)),
            config: config.clone(),
        })
    }

    /// The configuration the model was built from.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.config.variant
    }

    /// The device the weights live on.
    pub fn device(&self) -> Device {
        self.phi.fc2.weight.val().device()
    }

    /// The image encoder phi.
    pub fn phi(&self) -> &Phi {
        &self.phi
    }

    pub(crate) fn check_resolution(&self, height: usize, width: usize) -> Result<(), ModelError> {
        let c = &self.config;
        if (height, width) != (c.image_height, c.image_width) {
            return Err(ModelError::Resolution {
                got_h: height,
                got_w: width,
                want_h: c.image_height,
                want_w: c.image_width,
            });
        }
        Ok(())
    }

    /// Convert a host batch to tensors on the model's device: one pass over
    /// the images (u8 HWC -> f32 NHWC, padding and unused reference images
    /// skipped), plus the small index, mask and pose tensors.
    pub fn prepare(&self, batch: &EpisodeBatch) -> Result<BatchTensors, ModelError> {
        self.check_resolution(batch.memory.height, batch.memory.width)?;
        crate::batch::batch_tensors(
            batch,
            crate::batch::Inputs::of(&self.config),
            &self.device(),
        )
    }

    /// phi over a stack of images, with a zero row appended (the row that
    /// padded entries point at): `[N + 1, F]`.
    pub(crate) fn feature_table(&self, images: Option<Tensor<4>>, device: &Device) -> Tensor<2> {
        let zero = Tensor::zeros([1, self.config.feature_dim], device);
        match images {
            Some(x) => Tensor::cat(vec![self.phi.forward(x), zero], 0),
            None => zero,
        }
    }

    /// Build the memory tuples and everything the step loop reads.
    pub(crate) fn encode_memory(&self, m: &MemoryTensors, table: &Tensor<2>) -> EncodedMemory {
        let (b, j, f) = (m.batch, m.memory_len, self.config.feature_dim);
        let device = m.mask.device();
        let features = m.image_rows.as_ref().map(|rows| {
            let src = table.clone().select(0, rows.clone()).reshape([b, j, f]);
            match (&m.homing, &self.synthesis) {
                (Some(h), Some(synthesis)) => {
                    let [bh] = h.rows.dims();
                    let synth = synthesis.forward(
                        src.clone().select(0, h.rows.clone()),
                        h.delta.clone(),
                        m.mask.clone().select(0, h.rows.clone()),
                    );
                    Tensor::cat(vec![src.reshape([b * j, f]), synth.reshape([bh * j, f])], 0)
                        .select(0, h.assemble.clone())
                        .reshape([b, j, f])
                }
                _ => src,
            }
        });
        let mut memory = EncodedMemory {
            psi: None,
            mask: m.mask.clone(),
            index: memory_index(j, &device),
            context: None,
            keys: None,
            votes: None,
            match_keys: None,
        };
        if let (Some(localizer), Some(f)) = (&self.localizer, &features) {
            memory.match_keys = Some(localizer.key.forward(f.clone()));
        }
        if let Some(nn) = &self.nn {
            let features = features.expect("nearest neighbour has visual memory");
            memory.keys = Some(nn.key.forward(features));
            memory.votes = Some(m.actions.clone() * m.mask.clone().unsqueeze_dim::<3>(2));
            return memory;
        }
        let mut parts = vec![m.actions.clone(), m.poses.clone()];
        parts.extend(features);
        let psi = self
            .psi
            .as_ref()
            .expect("psi present")
            .forward(Tensor::cat(parts, 2));
        if let Some(encoder) = &self.encoder {
            let context = encoder.forward(psi, m.mask.clone());
            let policy = self.policy.as_ref().expect("policy present");
            memory.context = Some(policy.memory_in.forward(context));
        } else {
            memory.psi = Some(psi);
        }
        memory
    }

    /// The state at t = 1: h_1 = 0, eta_1 = 0 (the first memory index).
    pub(crate) fn initial_state(&self, batch: usize, device: &Device) -> PolicyState {
        PolicyState {
            h: self
                .variant()
                .is_recurrent()
                .then(|| Tensor::zeros([batch, self.config.gru_hidden], device)),
            eta: Tensor::zeros([batch, 1], device),
        }
    }

    /// The observation part of the controller's input pre-activations for
    /// `[.., F]` features, with the `[.., FEEDBACK_DIM]` feedback input of
    /// the same steps when the model takes it.
    pub(crate) fn observation_input<const D: usize>(
        &self,
        features: Tensor<D>,
        feedback: Option<Tensor<D>>,
    ) -> Option<Tensor<D>> {
        self.policy.as_ref().map(|p| {
            let pre = p.obs_in.forward(features);
            match (&p.feedback, feedback) {
                (Some(layer), Some(f)) => pre + layer.forward(f),
                _ => pre,
            }
        })
    }

    /// The localising models' match scores of observation features
    /// `[B, T, F]` against the memory: `[B, T, J]` (None for other models).
    pub(crate) fn match_scores(&self, memory: &EncodedMemory, obs: Tensor<3>) -> Option<Tensor<3>> {
        match (&self.localizer, &memory.match_keys) {
            (Some(localizer), Some(keys)) => Some(localizer.scores(keys, obs)),
            _ => None,
        }
    }

    /// One controller step. `obs_pre [B, P]` is [`Self::observation_input`]
    /// of phi(O_t), `scores [B, J]` its [`Self::match_scores`] for a
    /// localising model. Returns logits `[B, 4]`, the pointer eta_t `[B, 1]`
    /// and the increment `[B, 1]` (and a localising model's weights
    /// `[B, J]`); advances `state`.
    pub(crate) fn policy_step(
        &self,
        memory: &EncodedMemory,
        state: &mut PolicyState,
        obs_pre: Tensor<2>,
        scores: Option<Tensor<2>>,
    ) -> (Tensor<2>, Tensor<2>, Tensor<2>, Option<Tensor<2>>) {
        let policy = self.policy.as_ref().expect("policy present");
        let v = self.variant();
        let [b, _] = obs_pre.dims();
        let mut located = None;
        let pre = match (&memory.psi, &memory.context) {
            (Some(psi), _) => {
                let w = match (&self.localizer, scores) {
                    (Some(localizer), Some(scores)) => {
                        // The predicted position is the prior's centre; the
                        // pointer of this step is where the view puts it.
                        let w = localizer.weights(
                            scores,
                            state.eta.clone(),
                            &memory.index,
                            memory.mask.clone(),
                        );
                        state.eta = (w.clone() * memory.index.clone()).sum_dim(1);
                        located = Some(w.clone());
                        w
                    }
                    _ => read_weights_with(state.eta.clone(), &memory.index, memory.mask.clone()),
                };
                let [_, j] = w.dims();
                let [_, _, d] = psi.dims();
                let mu = w.reshape([b, 1, j]).matmul(psi.clone()).reshape([b, d]);
                policy.memory_in.forward(mu) + obs_pre
            }
            (None, Some(context)) => context.clone() + obs_pre,
            (None, None) => obs_pre,
        };
        let out = match (&policy.hidden, state.h.take()) {
            (Some(hidden), Some(h)) => {
                let h = gru_update(pre, h, hidden);
                state.h = Some(h.clone());
                policy.head.forward(h)
            }
            _ => policy.head.forward(relu(pre)),
        };
        let logits = out.clone().narrow(1, 0, NUM_ACTIONS);
        let eta = state.eta.clone();
        let increment = if v.learns_increment() {
            tanh(out.narrow(1, NUM_ACTIONS, 1)) + 1.0
        } else if v.uses_pointer() {
            Tensor::ones([b, 1], &eta.device())
        } else {
            Tensor::zeros([b, 1], &eta.device())
        };
        if v.uses_pointer() {
            let next = eta.clone() + increment.clone();
            state.eta = if self.config.clamp_pointer {
                // The last valid memory index of each episode.
                let last = memory.mask.clone().sum_dim(1) - 1.0;
                next.min_pair(last)
            } else {
                next
            };
        }
        (logits, eta, increment, located)
    }

    /// Nearest-neighbour logits for `[B, T, F]` observation features.
    pub(crate) fn nn_logits(&self, memory: &EncodedMemory, obs: Tensor<3>) -> Option<Tensor<3>> {
        self.nn.as_ref().map(|nn| nn.forward(memory, obs))
    }

    /// Teacher-forced forward over whole episodes: phi over every valid
    /// reference image and observation in one call, the memory encoded
    /// once, then the controller stepped over the T recorded observations.
    pub fn forward(&self, batch: &BatchTensors) -> ForwardOutput {
        let device = batch.counts.device();
        let (b, t, f) = (batch.memory.batch, batch.steps, self.config.feature_dim);
        let table = match &batch.features {
            Some(f) => Tensor::cat(
                vec![
                    f.clone(),
                    Tensor::zeros([1, self.config.feature_dim], &device),
                ],
                0,
            ),
            None => self.feature_table(batch.images.clone(), &device),
        };
        let memory = self.encode_memory(&batch.memory, &table);
        let obs = table.select(0, batch.obs_rows.clone()).reshape([b, t, f]);
        if let Some(logits) = self.nn_logits(&memory, obs.clone()) {
            return ForwardOutput {
                logits,
                eta: Tensor::zeros([b, t], &device),
                increments: Tensor::zeros([b, t], &device),
                localization: None,
            };
        }
        let pre = self
            .observation_input(obs.clone(), batch.feedback.clone())
            .expect("policy present");
        let [_, _, p] = pre.dims();
        let scores = self.match_scores(&memory, obs);
        let j = batch.memory.memory_len;
        let mut state = self.initial_state(b, &device);
        let mut logits = Vec::with_capacity(t);
        let mut etas = Vec::with_capacity(t);
        let mut increments = Vec::with_capacity(t);
        let mut located = Vec::new();
        for s in 0..t {
            let obs_pre = pre.clone().narrow(1, s, 1).reshape([b, p]);
            let step_scores = scores
                .as_ref()
                .map(|x| x.clone().narrow(1, s, 1).reshape([b, j]));
            let (l, e, i, w) = self.policy_step(&memory, &mut state, obs_pre, step_scores);
            logits.push(l);
            etas.push(e);
            increments.push(i);
            located.extend(w);
        }
        ForwardOutput {
            logits: Tensor::stack(logits, 1),
            eta: Tensor::cat(etas, 1),
            increments: Tensor::cat(increments, 1),
            localization: (!located.is_empty()).then(|| Tensor::stack(located, 1)),
        }
    }

    /// The imitation loss -log(sum over the good set of the action
    /// probabilities), averaged over the counted steps, and the good-action
    /// accuracy of the argmax action.
    pub fn loss(
        &self,
        output: &ForwardOutput,
        batch: &BatchTensors,
    ) -> Result<LossOutput, ModelError> {
        let logp = log_softmax(output.logits.clone(), 2);
        // log sum_{a good} p(a), by a stabilised log-sum-exp over the good set.
        let masked = logp + (batch.good.clone() - 1.0) * MASKED;
        let m = masked.clone().max_dim(2).detach();
        let lse = (masked - m.clone()).exp().sum_dim(2).log() + m;
        let [b, t, _] = lse.dims();
        let steps = batch.counted_steps();
        let per_step = lse.reshape([b, t]).neg() * batch.counts.clone();
        let loss = per_step.sum() / (steps.max(1) as f32);
        let accuracy = accuracy(&output.logits, &batch.good_host, &batch.counts_host)?;
        Ok(LossOutput {
            loss,
            accuracy,
            steps,
        })
    }

    /// Auxiliary pointer supervision (not in the paper; off unless a train
    /// config sets a weight): the Huber loss (delta = 1 memory step) between
    /// the pointer eta_t of each counted step and `target`, the robot's true
    /// progress along the path in memory steps (`[B * T]`, row-major like
    /// the batch), averaged over the counted steps. Without it nothing ties
    /// eta to progress but the action loss, and the learned increment can
    /// push the pointer past the end of the memory, where the read-out
    /// weights exp(-|eta - j|) vanish and the memory is switched off.
    pub fn pointer_loss(
        &self,
        output: &ForwardOutput,
        batch: &BatchTensors,
        target: Vec<f32>,
    ) -> Result<Tensor<1>, ModelError> {
        let [b, t] = output.eta.dims();
        if target.len() != b * t {
            return Err(ModelError::Data(format!(
                "pointer targets: {} values for a {b} x {t} batch",
                target.len()
            )));
        }
        let target = Tensor::<2>::from_data(TensorData::new(target, [b, t]), &output.eta.device());
        let a = (output.eta.clone() - target).abs();
        let q = a.clone().clamp_max(1.0);
        let huber = q.clone() * q.clone() * 0.5 + (a - q);
        let steps = batch.counted_steps().max(1) as f32;
        Ok((huber * batch.counts.clone()).sum() / steps)
    }
}

impl RpfModel {
    /// Auxiliary localisation loss of a localising model (not in the paper;
    /// off unless a train config sets `optim.localize_loss`): the
    /// cross-entropy of each counted step's localisation weights against
    /// the memory step nearest the robot's true progress (`target`, `[B *
    /// T]` in memory steps like [`Self::pointer_loss`], rounded and kept
    /// within each episode's memory), averaged over the counted steps. It
    /// trains the match between the view and the memory directly, where
    /// the pointer loss only moves the weights' mean.
    pub fn localization_loss(
        &self,
        output: &ForwardOutput,
        batch: &BatchTensors,
        target: Vec<f32>,
    ) -> Result<Tensor<1>, ModelError> {
        let Some(w) = &output.localization else {
            return Err(ModelError::Config(
                "the localisation loss needs a model with localize".into(),
            ));
        };
        let [b, t, j] = w.dims();
        if target.len() != b * t {
            return Err(ModelError::Data(format!(
                "localisation targets: {} values for a {b} x {t} batch",
                target.len()
            )));
        }
        let valid: Vec<f32> = batch
            .memory
            .mask
            .clone()
            .sum_dim(1)
            .into_data()
            .try_into_vec()
            .map_err(|e| ModelError::Data(format!("{e:?}")))?;
        let mut onehot = vec![0.0f32; b * t * j];
        for e in 0..b {
            let last = (valid[e] as usize).max(1) - 1;
            for s in 0..t {
                let k = e * t + s;
                if batch.counts_host[k] {
                    let idx = (target[k].round().max(0.0) as usize).min(last);
                    onehot[k * j + idx] = 1.0;
                }
            }
        }
        let onehot = Tensor::<3>::from_data(TensorData::new(onehot, [b, t, j]), &w.device());
        let steps = batch.counted_steps().max(1) as f32;
        Ok(((w.clone() + 1.0e-6).log() * onehot).sum().neg() / steps)
    }
}

/// Fraction of counted steps whose argmax action is in the good set.
fn accuracy(logits: &Tensor<3>, good: &[u8], counts: &[bool]) -> Result<f64, ModelError> {
    let values: Vec<f32> = logits
        .clone()
        .into_data()
        .try_into_vec()
        .map_err(|e| ModelError::Data(format!("{e:?}")))?;
    let mut hits = 0usize;
    let mut total = 0usize;
    for (i, row) in values.chunks_exact(NUM_ACTIONS).enumerate() {
        if !counts[i] {
            continue;
        }
        total += 1;
        let best = argmax(row);
        if (good[i] >> best) & 1 == 1 {
            hits += 1;
        }
    }
    Ok(if total == 0 {
        0.0
    } else {
        hits as f64 / total as f64
    })
}

/// Index of the largest value (the first of ties).
pub(crate) fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (k, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = k;
        }
    }
    best
}
