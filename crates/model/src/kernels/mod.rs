//! phi's own CPU kernels, reached through a burn backend extension.
//!
//! One operation, [`conv_block`]: 3x3 convolution + bias + 2x2 max-pool +
//! ReLU on channels-last images, implemented for burn's `Flex` CPU backend
//! (forward: [`block::forward`]) and for `Autodiff<Flex>` with its own
//! backward ([`block::backward`]). Other backends (GPUs) keep burn's own
//! `conv2d` / `max_pool2d` / `relu`: [`fused_on`] says which path a device
//! takes.

pub mod block;

use std::borrow::Cow;
use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Autodiff, Backend, Dispatch, DispatchDevice, Flex, TensorMetadata, backend_extension,
};
use burn::tensor::{DType, Device, Tensor, TensorData};

use block::BlockShape;

/// The fused layer as a backend operation.
#[backend_extension(Flex, Autodiff)]
pub trait PhiOps: Backend {
    /// `x [N, H, W, C_in]` (NHWC), `weight [C_out, C_in, 3, 3]`, `bias
    /// [C_out]` -> `relu(max_pool_2x2(conv3x3(x) + bias))`, `[N, H/2, W/2,
    /// C_out]`.
    fn conv_block(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

/// Whether tensors on `device` take the fused kernels (burn's CPU backend
/// `Flex`, with or without autodiff).
pub fn fused_on(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    )
}

/// [`PhiOps::conv_block`] on tensors; only for devices where [`fused_on`]
/// holds.
pub fn conv_block(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    Tensor::from_dispatch(Dispatch::conv_block(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// The f32 values of a Flex tensor in row-major order (borrowed when it is
/// contiguous).
fn values(t: &FlexTensor) -> Cow<'_, [f32]> {
    assert_eq!(t.dtype(), DType::F32, "phi's kernels run in f32");
    match t.as_slice::<f32>() {
        Some(v) => Cow::Borrowed(v),
        None => Cow::Owned(
            t.to_contiguous()
                .as_slice::<f32>()
                .expect("contiguous")
                .to_vec(),
        ),
    }
}

fn tensor(values: Vec<f32>, dims: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, dims.to_vec()))
}

fn shape_of(x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor) -> BlockShape {
    let (xs, ws, bs) = (x.shape(), weight.shape(), bias.shape());
    assert!(
        xs.num_dims() == 4 && ws.num_dims() == 4 && bs.num_dims() == 1,
        "conv block: input {xs:?}, weight {ws:?}, bias {bs:?}"
    );
    assert!(
        ws[1] == xs[3] && ws[2] == 3 && ws[3] == 3 && bs[0] == ws[0],
        "conv block: input {xs:?} (NHWC), weight {ws:?}, bias {bs:?}"
    );
    BlockShape {
        n: xs[0],
        h: xs[1],
        w: xs[2],
        c_in: xs[3],
        c_out: ws[0],
    }
}

impl PhiOps for Flex {
    fn conv_block(x: FlexTensor, weight: FlexTensor, bias: FlexTensor) -> FlexTensor {
        let s = shape_of(&x, &weight, &bias);
        let (out, _) = block::forward(s, &values(&x), &values(&weight), &values(&bias));
        tensor(out, &s.output_dims())
    }
}

/// The backward step of one fused layer: the layer's input and weight and
/// the forward pass's pooling codes.
#[derive(Debug)]
struct ConvBlockBackward;

impl Backward<Flex, 3> for ConvBlockBackward {
    type State = (BlockShape, FlexTensor, FlexTensor, Arc<[u8]>);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let (s, x, weight, codes) = ops.state;
        let g = block::backward(
            s,
            &values(&x),
            &values(&weight),
            &codes,
            &values(&grad),
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, g.x) {
            grads.register::<Flex>(node.id, tensor(dx, &[s.n, s.h, s.w, s.c_in]));
        }
        if let Some(node) = node_weight {
            grads.register::<Flex>(node.id, tensor(g.weight, &[s.c_out, s.c_in, 3, 3]));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, tensor(g.bias, &[s.c_out]));
        }
    }
}

impl<C: CheckpointStrategy> PhiOps for Autodiff<Flex, C> {
    fn conv_block(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let s = shape_of(x.primitive(), weight.primitive(), bias.primitive());
        let nodes = [x.node(), weight.node(), bias.node()];
        match ConvBlockBackward
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (x, weight, bias) = (
                    x.into_primitive(),
                    weight.into_primitive(),
                    bias.into_primitive(),
                );
                let (out, codes) = block::forward(s, &values(&x), &values(&weight), &values(&bias));
                prep.finish((s, x, weight, codes.into()), tensor(out, &s.output_dims()))
            }
            OpsKind::UnTracked(prep) => prep.finish(<Flex as PhiOps>::conv_block(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
            )),
        }
    }
}
