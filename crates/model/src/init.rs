//! Deterministic weight initialisation.
//!
//! Initial weights do not come from burn's device RNG (a process-wide state
//! that concurrent threads would share) but from the project's own
//! [`Stream`]: each parameter draws from a child stream keyed by the model
//! seed and the parameter's name. The same seed therefore gives bit-identical
//! initial weights on every backend, thread count and run, and a parameter's
//! values do not depend on which other parameters exist. Parameter ids are
//! derived from the names too, so records of equal weights are equal bytes.

use burn::module::{Param, ParamId};
use burn::nn::conv::Conv2d;
use burn::nn::{Linear, PaddingConfig2d};
use burn::tensor::{Device, Tensor, TensorData};
use rpf_core::Stream;

/// How a weight's bound is chosen from its fan-in.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Gain {
    /// Followed by a ReLU: He uniform, bound sqrt(6 / fan_in).
    Relu,
    /// Anything else (gates, heads, projections): bound 1 / sqrt(fan_in),
    /// PyTorch's default for linear and recurrent layers.
    Linear,
}

impl Gain {
    fn bound(self, fan_in: usize) -> f64 {
        let f = fan_in.max(1) as f64;
        match self {
            Gain::Relu => (6.0 / f).sqrt(),
            Gain::Linear => 1.0 / f.sqrt(),
        }
    }
}

/// Builds named parameters from one seed.
#[derive(Debug)]
pub(crate) struct Init<'a> {
    root: Stream,
    device: &'a Device,
}

impl<'a> Init<'a> {
    pub(crate) fn new(seed: u64, device: &'a Device) -> Self {
        Self {
            root: Stream::derive("rpf model init v1", &[seed]),
            device,
        }
    }

    fn id(name: &str) -> ParamId {
        let h = blake3::Hasher::new_derive_key("rpf model param id v1")
            .update(name.as_bytes())
            .finalize();
        let mut b = [0u8; 8];
        b.copy_from_slice(&h.as_bytes()[..8]);
        ParamId::from(u64::from_le_bytes(b))
    }

    fn param<const D: usize>(
        &self,
        name: &str,
        values: Vec<f32>,
        shape: [usize; D],
    ) -> Param<Tensor<D>> {
        let tensor = Tensor::from_data(TensorData::new(values, shape), self.device);
        let (_, value, mapper) = Param::from_tensor(tensor).consume();
        Param::from_mapped_value(Self::id(name), value, mapper)
    }

    /// Uniform in (-bound, bound) from the parameter's own stream.
    fn uniform(&self, name: &str, n: usize, bound: f64) -> Vec<f32> {
        let mut s = self.root.child(name, &[]);
        (0..n).map(|_| s.range(-bound, bound) as f32).collect()
    }

    /// A fully connected layer `[d_in] -> [d_out]`; biases start at zero.
    pub(crate) fn linear(
        &self,
        name: &str,
        d_in: usize,
        d_out: usize,
        gain: Gain,
        bias: bool,
    ) -> Linear {
        let w = self.uniform(&format!("{name}.weight"), d_in * d_out, gain.bound(d_in));
        Linear {
            weight: self.param(&format!("{name}.weight"), w, [d_in, d_out]),
            bias: bias.then(|| self.param(&format!("{name}.bias"), vec![0.0; d_out], [d_out])),
        }
    }

    /// A 3x3 convolution with padding 1 (same size), zero bias.
    pub(crate) fn conv3x3(&self, name: &str, c_in: usize, c_out: usize, gain: Gain) -> Conv2d {
        let fan_in = c_in * 9;
        let w = self.uniform(
            &format!("{name}.weight"),
            c_out * fan_in,
            gain.bound(fan_in),
        );
        Conv2d {
            weight: self.param(&format!("{name}.weight"), w, [c_out, c_in, 3, 3]),
            bias: Some(self.param(&format!("{name}.bias"), vec![0.0; c_out], [c_out])),
            stride: [1, 1],
            kernel_size: [3, 3],
            dilation: [1, 1],
            groups: 1,
            padding: PaddingConfig2d::Explicit(1, 1, 1, 1),
        }
    }

    /// A free vector parameter with constant initial value.
    pub(crate) fn constant(&self, name: &str, value: f32, n: usize) -> Param<Tensor<1>> {
        self.param(name, vec![value; n], [n])
    }
}
