//! Behaviour of the RPF network: shapes, pointer, gradients, learning,
//! step-wise = batched, records, determinism.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use rpf_model::synthetic::{SyntheticSpec, synthetic_batch};
use rpf_model::{
    EpisodeBatch, MemoryPoses, ModelConfig, ModelError, PathSpec, RpfModel, Variant, adam, burn,
    read_weights,
};

/// A small network at 16x16 so that the tests run in seconds.
fn tiny(variant: Variant) -> ModelConfig {
    ModelConfig {
        variant,
        conv_widths: vec![4, 8, 8],
        image_height: 16,
        image_width: 16,
        fc_hidden: 32,
        feature_dim: 16,
        memory_dim: 16,
        mlp_hidden: 24,
        gru_hidden: 20,
        seed: 7,
        clamp_pointer: false,
        previous_action: false,
        localize: false,
        memory_poses: MemoryPoses::Start,
    }
}

/// Ragged batch: 5 episodes over 3 shared references, every second one
/// homing, J = 6, T = 8 with padding.
fn ragged_batch() -> EpisodeBatch {
    synthetic_batch(&SyntheticSpec {
        references: 3,
        homing_every: 2,
        ragged: true,
        seed: 3,
        ..SyntheticSpec::new(16, 16, 5, 6, 8)
    })
    .unwrap()
}

/// A tensor of values uniform in [-half, half) from a seeded stream: the
/// same inputs on every run (the backend's own random tensors are not
/// seeded, and a draw that puts an activation at a ReLU's kink makes a
/// fused and a reference computation differ there by more than rounding).
fn uniform<const D: usize>(shape: [usize; D], half: f32, seed: u64, device: &Device) -> Tensor<D> {
    let mut s = rpf_core::Stream::derive("model test inputs", &[seed]);
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| half * (2.0 * s.uniform() as f32 - 1.0))
        .collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().unwrap()
}

fn plain() -> Device {
    Device::flex()
}

fn autodiff() -> Device {
    Device::flex().autodiff()
}

#[test]
fn shapes_for_every_variant() {
    let batch = ragged_batch();
    for v in Variant::ALL {
        let model = RpfModel::new(&tiny(v), &plain()).unwrap();
        let t = model.prepare(&batch).unwrap();
        let out = model.forward(&t);
        assert_eq!(out.logits.dims(), [5, 8, 4], "{v}");
        assert_eq!(out.eta.dims(), [5, 8], "{v}");
        assert_eq!(out.increments.dims(), [5, 8], "{v}");
        let loss = model.loss(&out, &t).unwrap();
        assert_eq!(loss.loss.dims(), [1]);
        let l = host(loss.loss)[0];
        assert!(l.is_finite() && l > 0.0, "{v}: loss {l}");
        assert!((0.0..=1.0).contains(&loss.accuracy));
        assert_eq!(loss.steps, t.counted_steps());
        assert!(host(out.logits).iter().all(|x| x.is_finite()), "{v}");
    }
}

#[test]
fn padding_is_never_encoded_and_references_are_shared() {
    let batch = ragged_batch();
    let model = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let t = model.prepare(&batch).unwrap();
    let m = &batch.memory;
    let ref_images: usize = m.memory_mask.iter().filter(|&&v| v).count();
    let obs: usize = batch.step_mask.iter().filter(|&&v| v).count();
    assert_eq!(t.num_images(), ref_images + obs);
    let blind = RpfModel::new(&tiny(Variant::NoVisualMemory), &plain()).unwrap();
    assert_eq!(blind.prepare(&batch).unwrap().num_images(), obs);
}

#[test]
fn attention_peaks_at_the_pointer() {
    let device = plain();
    let j = 9;
    let mask = Tensor::<2>::ones([1, j], &device);
    for k in 0..j {
        let eta = Tensor::<2>::from_data(TensorData::new(vec![k as f32], [1, 1]), &device);
        let w = host(read_weights(eta, mask.clone()));
        let best = (0..j).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap();
        assert_eq!(best, k);
        assert_eq!(w[k], 1.0);
        if k + 1 < j {
            assert!((w[k + 1] - (-1.0f32).exp()).abs() < 1e-6);
        }
    }
    // Padded memory gets no weight.
    let mask = Tensor::<2>::from_data(TensorData::new(vec![1.0, 1.0, 0.0, 0.0], [1, 4]), &device);
    let eta = Tensor::<2>::from_data(TensorData::new(vec![2.0f32], [1, 1]), &device);
    let w = host(read_weights(eta, mask));
    assert_eq!(&w[2..], &[0.0, 0.0]);
}

#[test]
fn pointer_loss_is_the_huber_distance_to_the_target_over_counted_steps() {
    let batch = ragged_batch();
    let model = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let t = model.prepare(&batch).unwrap();
    let out = model.forward(&t);
    let eta = host(out.eta.clone());
    let counted = t.counted_steps();
    assert!(
        counted > 0 && counted < eta.len(),
        "ragged batch has padding"
    );
    let loss = |shift: f32| {
        let target: Vec<f32> = eta.iter().map(|e| e + shift).collect();
        host(model.pointer_loss(&out, &t, target).unwrap())[0]
    };
    // On target: zero; inside the quadratic zone 0.5 d^2; outside |d| - 0.5.
    assert!(loss(0.0).abs() < 1e-6);
    assert!((loss(0.5) - 0.125).abs() < 1e-5, "{}", loss(0.5));
    assert!((loss(-3.0) - 2.5).abs() < 1e-5, "{}", loss(-3.0));
    // Padding does not count: a wild target there changes nothing.
    let mut target = eta.clone();
    let [b, steps] = out.eta.dims();
    for e in 0..b {
        for s in 0..steps {
            if !batch.counts(e, s) {
                target[e * steps + s] += 100.0;
            }
        }
    }
    assert!(host(model.pointer_loss(&out, &t, target).unwrap())[0].abs() < 1e-6);
    // A target of the wrong size is refused.
    assert!(matches!(
        model.pointer_loss(&out, &t, vec![0.0; 3]),
        Err(ModelError::Data(_))
    ));
}

#[test]
fn increments_lie_in_open_interval_and_are_one_when_constant() {
    let batch = ragged_batch();
    for v in [Variant::Rpf, Variant::NoVisualMemory, Variant::NoRecurrence] {
        let model = RpfModel::new(&tiny(v), &plain()).unwrap();
        let out = model.forward(&model.prepare(&batch).unwrap());
        let inc = host(out.increments);
        assert!(inc.iter().all(|&x| x > 0.0 && x < 2.0), "{v}: {inc:?}");
        let eta = host(out.eta);
        for e in 0..5 {
            assert_eq!(eta[e * 8], 0.0, "eta_1 is the first index");
            for s in 1..8 {
                let want = eta[e * 8 + s - 1] + inc[e * 8 + s - 1];
                assert!((eta[e * 8 + s] - want).abs() < 1e-5);
            }
        }
    }
    let model = RpfModel::new(&tiny(Variant::ConstantIncrement), &plain()).unwrap();
    let out = model.forward(&model.prepare(&batch).unwrap());
    assert!(host(out.increments).iter().all(|&x| x == 1.0));
    let eta = host(out.eta);
    for e in 0..5 {
        for s in 0..8 {
            assert_eq!(eta[e * 8 + s], s as f32);
        }
    }
}

/// Collects, for every parameter, whether its gradient is present and
/// non-zero.
struct GradCheck<'a> {
    grads: &'a burn::tensor::Gradients,
    path: Vec<String>,
    missing: Vec<String>,
    seen: Vec<String>,
}

impl<'a> GradCheck<'a> {
    /// Visit `model`'s parameters against `grads`.
    fn of(model: &RpfModel, grads: &'a burn::tensor::Gradients) -> Self {
        let mut check = GradCheck {
            grads,
            path: Vec::new(),
            missing: Vec::new(),
            seen: Vec::new(),
        };
        model.visit(&mut check);
        check
    }
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let path = self.path.join(".");
        self.seen.push(path.clone());
        let ok = param
            .val()
            .grad(self.grads)
            .map(|g| host(g.abs().sum())[0] > 0.0)
            .unwrap_or(false);
        if !ok {
            self.missing.push(path);
        }
    }
}

#[test]
fn every_parameter_receives_a_gradient() {
    let batch = ragged_batch();
    for v in Variant::ALL {
        let model = RpfModel::new(&tiny(v), &autodiff()).unwrap();
        let t = model.prepare(&batch).unwrap();
        let loss = model.loss(&model.forward(&t), &t).unwrap();
        let grads = loss.loss.backward();
        let check = GradCheck::of(&model, &grads);
        assert!(check.seen.len() > 8, "{v}: only {:?}", check.seen);
        assert!(
            check.seen.contains(&"phi.convs.0.weight".to_string()),
            "{:?}",
            check.seen
        );
        assert!(
            check.missing.is_empty(),
            "{v}: no gradient for {:?}",
            check.missing
        );
    }
}

#[test]
fn overfits_a_handful_of_episodes() {
    let batch = synthetic_batch(&SyntheticSpec {
        homing_every: 2,
        seed: 11,
        ..SyntheticSpec::new(16, 16, 4, 6, 8)
    })
    .unwrap();
    let mut model = RpfModel::new(&tiny(Variant::Rpf), &autodiff()).unwrap();
    let mut optimizer = adam();
    let mut first = None;
    let mut last = f64::INFINITY;
    // The trainer's step: forward, loss, backward, one optimizer update.
    for _ in 0..200 {
        let tensors = model.prepare(&batch).unwrap();
        let output = model.forward(&tensors);
        let loss = model.loss(&output, &tensors).unwrap();
        let value: Vec<f32> = loss.loss.clone().into_data().try_into_vec().unwrap();
        let grads = GradientsParams::from_grads(loss.loss.backward(), &model);
        model = optimizer.step(3e-3, model, grads);
        first.get_or_insert(f64::from(value[0]));
        last = f64::from(value[0]);
    }
    let first = first.unwrap();
    assert!(last < 0.1 * first, "loss {first} -> {last}");
}

/// The `b` episodes' observations at step `s` of `t`, as one controller
/// input.
fn observations_at(batch: &EpisodeBatch, b: usize, t: usize, s: usize) -> Vec<u8> {
    let il = batch.memory.height * batch.memory.width * 3;
    let mut obs = Vec::with_capacity(b * il);
    for e in 0..b {
        let o = (e * t + s) * il;
        obs.extend_from_slice(&batch.observations[o..o + il]);
    }
    obs
}

/// The step-wise controller over the `t` observations of a batch of `b`
/// full-length episodes, given the recorded executed actions as feedback.
fn step_with_feedback(
    model: &RpfModel,
    batch: &EpisodeBatch,
    b: usize,
    t: usize,
) -> Vec<rpf_model::StepOutput> {
    let mut ctl = model.controller(&batch.memory).unwrap();
    (0..t)
        .map(|s| {
            let obs = observations_at(batch, b, t, s);
            let previous: Vec<u8> = (0..b)
                .map(|e| batch.actions[e * t + s.max(1) - 1])
                .collect();
            ctl.step(&obs, (s > 0).then_some(&previous[..])).unwrap()
        })
        .collect()
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + x.abs()),
            "{what}[{i}]: {x} vs {y}"
        );
    }
}

#[test]
fn step_wise_equals_batched() {
    // Full-length episodes so that every step is a real observation.
    let batch = synthetic_batch(&SyntheticSpec {
        references: 2,
        homing_every: 3,
        seed: 5,
        ..SyntheticSpec::new(16, 16, 4, 6, 7)
    })
    .unwrap();
    let (b, t) = (4, 7);
    for v in Variant::ALL {
        let model = RpfModel::new(&tiny(v), &plain()).unwrap();
        let out = model.forward(&model.prepare(&batch).unwrap());
        let logits = host(out.logits);
        let eta = host(out.eta);
        let inc = host(out.increments);
        let mut ctl = model.controller(&batch.memory).unwrap();
        for s in 0..t {
            let obs = observations_at(&batch, b, t, s);
            let step = ctl.step(&obs, None).unwrap();
            assert_eq!(step.len(), b);
            for e in 0..b {
                let k = e * t + s;
                assert_close(
                    &step.logits[e * 4..e * 4 + 4],
                    &logits[k * 4..k * 4 + 4],
                    1e-4,
                    v.name(),
                );
                assert_close(&step.eta[e..=e], &eta[k..=k], 1e-4, v.name());
                assert_close(&step.increment[e..=e], &inc[k..=k], 1e-4, v.name());
                let p: f32 = step.probabilities[e * 4..e * 4 + 4].iter().sum();
                assert!((p - 1.0).abs() < 1e-5);
            }
        }
        assert_eq!(ctl.steps_taken(), t);
        ctl.reset();
        assert_eq!(ctl.steps_taken(), 0);
    }
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let batch = ragged_batch();
    for v in [Variant::Rpf, Variant::PlainGru, Variant::NearestNeighbour] {
        let model = RpfModel::new(&tiny(v).with_seed(21), &plain()).unwrap();
        let path = dir.path().join(v.name());
        let card = model.save(&path).unwrap();
        assert_eq!(card.variant, v);
        assert_eq!(card.widths, "4-8-8");
        assert_eq!(card.resolution, [16, 16]);
        assert_eq!(card.parameters, model.parameter_count());
        let loaded = RpfModel::load(&path, &plain()).unwrap();
        assert_eq!(loaded.config(), model.config());
        assert_eq!(loaded.weights_hash().unwrap(), card.weights_blake3);
        let a = model.forward(&model.prepare(&batch).unwrap());
        let b = loaded.forward(&loaded.prepare(&batch).unwrap());
        assert_eq!(host(a.logits), host(b.logits), "{v}");
        assert_eq!(host(a.eta), host(b.eta), "{v}");
    }
    // A damaged weights file is refused.
    let path = dir.path().join("rpf");
    let weights = path.join(rpf_model::WEIGHTS_FILE);
    let mut bytes = std::fs::read(&weights).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&weights, bytes).unwrap();
    let err = RpfModel::load(&path, &plain()).unwrap_err().to_string();
    assert!(err.contains("mismatch"), "{err}");
}

#[test]
fn same_seed_same_weights_and_outputs() {
    let batch = ragged_batch();
    let a = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let b = RpfModel::new(&tiny(Variant::Rpf), &autodiff()).unwrap();
    let c = RpfModel::new(&tiny(Variant::Rpf).with_seed(8), &plain()).unwrap();
    assert_eq!(a.weights_hash().unwrap(), b.weights_hash().unwrap());
    assert_ne!(a.weights_hash().unwrap(), c.weights_hash().unwrap());
    let x = host(a.forward(&a.prepare(&batch).unwrap()).logits);
    let y = host(a.forward(&a.prepare(&batch).unwrap()).logits);
    let a2 = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let z = host(a2.forward(&a2.prepare(&batch).unwrap()).logits);
    assert_eq!(x, y);
    assert_eq!(x, z);
    // Equal weights give byte-identical records, whichever device made them.
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    assert_eq!(
        a.save(d1.path()).unwrap(),
        b.valid().save(d2.path()).unwrap()
    );
    let w = rpf_model::WEIGHTS_FILE;
    assert_eq!(
        std::fs::read(d1.path().join(w)).unwrap(),
        std::fs::read(d2.path().join(w)).unwrap()
    );
}

#[test]
fn bad_batches_are_refused() {
    let model = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let wrong = synthetic_batch(&SyntheticSpec::new(32, 32, 1, 3, 3)).unwrap();
    assert!(matches!(
        model.prepare(&wrong),
        Err(ModelError::Resolution { .. })
    ));

    let mut batch = EpisodeBatch::new(16, 16, 3, 4);
    let il = 16 * 16 * 3;
    assert!(
        batch
            .push_reference(&vec![0; 4 * il], &[[0.0; 3]; 4])
            .is_err(),
        "too long"
    );
    let r = batch
        .push_reference(&vec![0; 2 * il], &[[0.0; 3]; 2])
        .unwrap();
    let path = PathSpec {
        reference: r,
        actions: &[3, 4],
        poses: &[[0.0; 3]; 2],
        homing_start: None,
    };
    assert!(
        batch.push_episode(path, &vec![0; il], &[8], &[0]).is_err(),
        "action 4"
    );
    let path = PathSpec {
        actions: &[3, 1],
        ..path
    };
    assert!(
        batch.push_episode(path, &vec![0; il], &[16], &[0]).is_err(),
        "mask bit 4"
    );
    assert!(
        batch.push_episode(path, &vec![0; il], &[8], &[4]).is_err(),
        "executed action 4"
    );
    assert!(
        batch.push_episode(path, &vec![0; il], &[8], &[]).is_err(),
        "no executed action"
    );
    batch.push_episode(path, &vec![0; il], &[8], &[3]).unwrap();
    batch.memory.reference_index[0] = 5;
    assert!(model.prepare(&batch).is_err());
}

#[test]
fn variant_configs_differ_in_parameters() {
    let counts: Vec<usize> = Variant::ALL
        .iter()
        .map(|&v| RpfModel::new(&tiny(v), &plain()).unwrap().parameter_count())
        .collect();
    assert!(counts.iter().all(|&c| c > 1000), "{counts:?}");
    assert!(
        RpfModel::new(&ModelConfig::paper(), &plain())
            .unwrap()
            .parameter_count()
            > 1_000_000
    );
}

#[test]
fn phi_of_a_chunked_stack_equals_phi_of_each_image() {
    // burn's operations (GPUs' path): a first layer of 256 channels at 64x64
    // is 4 MiB per image, so phi convolves one image at a time.
    let config = ModelConfig {
        conv_widths: vec![256, 8, 8, 8, 8],
        image_height: 64,
        image_width: 64,
        ..tiny(Variant::Rpf)
    };
    const { assert!(256 * 64 * 64 * 4 >= rpf_model::PHI_CHUNK_BYTES) };
    let device = plain();
    let model = RpfModel::new(&config, &device).unwrap();
    let x = uniform([3, 64, 64, 3], 0.5, 1, &device);
    let all = host(model.phi().forward_reference(x.clone()));
    for i in 0..3 {
        let one = host(model.phi().forward_reference(x.clone().narrow(0, i, 1)));
        assert_close(&all[i * 16..(i + 1) * 16], &one, 1e-5, "phi");
        let fused = host(model.phi().forward(x.clone().narrow(0, i, 1)));
        assert_close(&all[i * 16..(i + 1) * 16], &fused, 1e-4, "fused phi");
    }
}

#[test]
fn phis_fused_kernels_equal_burns_operations_forward_and_backward() {
    let config = ModelConfig {
        image_height: 32,
        image_width: 32,
        conv_widths: vec![8, 16, 16, 8],
        ..tiny(Variant::Rpf)
    };
    let device = autodiff();
    let model = RpfModel::new(&config, &device).unwrap();
    let images = uniform([5, 32, 32, 3], 1.0, 2, &device);
    let target = uniform([5, config.feature_dim], 1.0, 3, &device);
    let run = |fused: bool| {
        let x = images.clone().require_grad();
        let y = if fused {
            model.phi().forward(x.clone())
        } else {
            model.phi().forward_reference(x.clone())
        };
        let out = host(y.clone());
        let grads = (y * target.clone()).sum().backward();
        let dx = host(x.grad(&grads).expect("input gradient"));
        let params = GradientsParams::from_grads(grads, model.phi());
        let mut dw = Vec::new();
        for conv in model.phi().convs() {
            dw.extend(host(
                params.get::<4>(conv.weight.id).expect("weight gradient"),
            ));
            let bias = conv.bias.as_ref().unwrap();
            dw.extend(host(params.get::<1>(bias.id).expect("bias gradient")));
        }
        (out, dx, dw)
    };
    let (fused, reference) = (run(true), run(false));
    assert_close(&fused.0, &reference.0, 1e-4, "phi forward");
    assert_close(&fused.1, &reference.1, 1e-4, "gradient of the images");
    assert_close(
        &fused.2,
        &reference.2,
        1e-4,
        "gradients of the convolutions",
    );
    assert!(fused.2.iter().any(|g| g.abs() > 1e-3), "gradients flow");
    // Same inputs, same bytes.
    assert_eq!(run(true), fused);
}

#[test]
fn a_clamped_pointer_stays_within_the_memory_step_wise_and_batched() {
    // Full memories of J = 6 and T = 8 steps: an unclamped pointer of
    // constant increment reaches 7, past the last memory index 5.
    let batch = synthetic_batch(&SyntheticSpec {
        references: 2,
        seed: 9,
        ..SyntheticSpec::new(16, 16, 3, 6, 8)
    })
    .unwrap();
    let (b, t) = (3, 8);
    let free = RpfModel::new(&tiny(Variant::ConstantIncrement), &plain()).unwrap();
    let eta = host(free.forward(&free.prepare(&batch).unwrap()).eta);
    assert_eq!(
        eta[t - 1],
        7.0,
        "without the clamp the pointer leaves the memory"
    );
    for v in [Variant::ConstantIncrement, Variant::Rpf] {
        let config = ModelConfig {
            clamp_pointer: true,
            ..tiny(v)
        };
        let model = RpfModel::new(&config, &plain()).unwrap();
        let eta = host(model.forward(&model.prepare(&batch).unwrap()).eta);
        assert!(eta.iter().all(|&e| e <= 5.0), "{v}: {eta:?}");
        if v == Variant::ConstantIncrement {
            for e in 0..b {
                for s in 0..t {
                    assert_eq!(eta[e * t + s], (s as f32).min(5.0));
                }
            }
        }
        // The step-wise controller reads the same pointer.
        let mut ctl = model.controller(&batch.memory).unwrap();
        for s in 0..t {
            let obs = observations_at(&batch, b, t, s);
            let step = ctl.step(&obs, None).unwrap();
            for e in 0..b {
                assert_close(
                    &step.eta[e..=e],
                    &eta[e * t + s..=e * t + s],
                    1e-4,
                    v.name(),
                );
            }
        }
    }
}

#[test]
fn the_pointer_clamp_is_left_out_of_configs_that_do_not_use_it() {
    let off = serde_json::to_value(tiny(Variant::Rpf)).unwrap();
    assert!(
        off.get("clamp_pointer").is_none(),
        "older configs keep their bytes"
    );
    let on = ModelConfig {
        clamp_pointer: true,
        ..tiny(Variant::Rpf)
    };
    let v = serde_json::to_value(&on).unwrap();
    assert_eq!(v["clamp_pointer"], serde_json::json!(true));
    let back: ModelConfig = serde_json::from_value(v).unwrap();
    assert_eq!(back, on);
    let old: ModelConfig = serde_json::from_value(off).unwrap();
    assert!(!old.clamp_pointer);
}

#[test]
fn previous_action_feedback_is_the_same_step_wise_and_batched_and_is_used() {
    // Memories of 6 steps and 9 observations: the last observations repeat
    // (view unchanged) after stays, so both parts of the feedback vary.
    let mut batch = synthetic_batch(&SyntheticSpec {
        references: 2,
        homing_every: 3,
        seed: 11,
        ..SyntheticSpec::new(16, 16, 4, 6, 9)
    })
    .unwrap();
    let (b, t) = (4, 9);
    for v in Variant::ALL
        .into_iter()
        .filter(|v| !matches!(v, Variant::NearestNeighbour))
    {
        let config = ModelConfig {
            previous_action: true,
            ..tiny(v)
        };
        let model = RpfModel::new(&config, &plain()).unwrap();
        let logits = host(model.forward(&model.prepare(&batch).unwrap()).logits);
        for (s, step) in step_with_feedback(&model, &batch, b, t).iter().enumerate() {
            for e in 0..b {
                let k = e * t + s;
                assert_close(
                    &step.logits[e * 4..e * 4 + 4],
                    &logits[k * 4..k * 4 + 4],
                    1e-4,
                    v.name(),
                );
            }
        }
        // From the second step on the controller needs what was executed.
        let mut ctl = model.controller(&batch.memory).unwrap();
        ctl.step(&observations_at(&batch, b, t, 0), None).unwrap();
        let e = ctl
            .step(&observations_at(&batch, b, t, 1), None)
            .unwrap_err();
        assert!(e.to_string().contains("previous actions"), "{e}");
        // Other executed actions give other outputs after the first step.
        let saved = batch.actions.clone();
        batch.actions.iter_mut().for_each(|a| *a = (*a + 1) % 4);
        let other = host(model.forward(&model.prepare(&batch).unwrap()).logits);
        batch.actions = saved;
        assert_eq!(
            other[..4],
            logits[..4],
            "{v}: the first step has no feedback"
        );
        assert_ne!(other, logits, "{v}: the feedback reaches the logits");
    }
    assert!(
        RpfModel::new(
            &ModelConfig {
                previous_action: true,
                ..tiny(Variant::NearestNeighbour)
            },
            &plain()
        )
        .is_err()
    );
    let off = serde_json::to_value(tiny(Variant::Rpf)).unwrap();
    assert!(
        off.get("previous_action").is_none(),
        "older configs keep their bytes"
    );
}

/// Adam steps on one batch minimising `loss` alone: (first, last) value.
fn train_on(
    mut model: RpfModel,
    batch: &EpisodeBatch,
    steps: usize,
    loss: impl Fn(&RpfModel, &rpf_model::ForwardOutput, &rpf_model::BatchTensors) -> Tensor<1>,
) -> (f32, f32) {
    let mut optimizer = adam();
    let mut first = None;
    let mut last = f32::INFINITY;
    for _ in 0..steps {
        let tensors = model.prepare(batch).unwrap();
        let output = model.forward(&tensors);
        let l = loss(&model, &output, &tensors);
        last = host(l.clone())[0];
        first.get_or_insert(last);
        let grads = GradientsParams::from_grads(l.backward(), &model);
        model = optimizer.step(3e-3, model, grads);
    }
    (first.unwrap_or(last), last)
}

fn localising(v: Variant, previous_action: bool) -> ModelConfig {
    ModelConfig {
        localize: true,
        clamp_pointer: true,
        previous_action,
        ..tiny(v)
    }
}

#[test]
fn a_localised_pointer_is_the_same_step_wise_and_batched_and_follows_the_view() {
    let mut batch = synthetic_batch(&SyntheticSpec {
        references: 2,
        homing_every: 3,
        seed: 5,
        ..SyntheticSpec::new(16, 16, 4, 6, 9)
    })
    .unwrap();
    let (b, t) = (4, 9);
    for v in [
        Variant::Rpf,
        Variant::NoRecurrence,
        Variant::ConstantIncrement,
    ] {
        for previous_action in [false, true] {
            let what = format!("{v} previous_action={previous_action}");
            let model = RpfModel::new(&localising(v, previous_action), &plain()).unwrap();
            let tensors = model.prepare(&batch).unwrap();
            let out = model.forward(&tensors);
            let (logits, eta) = (host(out.logits), host(out.eta));
            // The pointer is a mean of valid memory indices: inside the memory.
            for e in 0..b {
                let (m, j) = (&batch.memory, batch.memory.memory_len);
                let r = m.reference_index[e];
                let valid = m.memory_mask[r * j..(r + 1) * j]
                    .iter()
                    .filter(|&&x| x)
                    .count();
                let last = (valid - 1) as f32;
                for s in 0..t {
                    let x = eta[e * t + s];
                    assert!((0.0..=last + 1e-4).contains(&x), "{what}: eta {x} > {last}");
                }
            }
            for (s, step) in step_with_feedback(&model, &batch, b, t).iter().enumerate() {
                for e in 0..b {
                    let k = e * t + s;
                    assert_close(
                        &step.logits[e * 4..e * 4 + 4],
                        &logits[k * 4..k * 4 + 4],
                        1e-4,
                        &what,
                    );
                    assert_close(&step.eta[e..=e], &eta[k..=k], 1e-4, &what);
                }
            }
            // Other views put the pointer elsewhere, from the first step on.
            let saved = batch.observations.clone();
            batch
                .observations
                .iter_mut()
                .for_each(|p| *p = p.wrapping_mul(7).wrapping_add(31));
            let other = host(model.forward(&model.prepare(&batch).unwrap()).eta);
            batch.observations = saved;
            assert_ne!(
                other[0], eta[0],
                "{what}: the first pointer depends on the view"
            );
        }
    }
    for v in [
        Variant::NoVisualMemory,
        Variant::PlainGru,
        Variant::NearestNeighbour,
    ] {
        let e = RpfModel::new(&localising(v, false), &plain()).unwrap_err();
        assert!(e.to_string().contains("localize"), "{v}: {e}");
    }
    let off = serde_json::to_value(tiny(Variant::Rpf)).unwrap();
    assert!(
        off.get("localize").is_none(),
        "older configs keep their bytes"
    );
}

#[test]
fn a_localised_pointer_gets_gradients_and_learns_to_point() {
    let batch = ragged_batch();
    let model = RpfModel::new(&localising(Variant::Rpf, true), &autodiff()).unwrap();
    let t = model.prepare(&batch).unwrap();
    let loss = model.loss(&model.forward(&t), &t).unwrap();
    let grads = loss.loss.backward();
    let check = GradCheck::of(&model, &grads);
    for p in [
        "localize.query.weight",
        "localize.key.weight",
        "localize.log_scale",
        "localize.log_slope",
    ] {
        let name = p.replace("localize", "localizer");
        assert!(check.seen.contains(&name), "{name} in {:?}", check.seen);
    }
    assert!(
        check.missing.is_empty(),
        "no gradient for {:?}",
        check.missing
    );
    // Pointer supervision alone moves the pointer to its targets: a target
    // that goes back and forth, which dead reckoning cannot follow.
    let [b, steps] = model.forward(&t).eta.dims();
    let target: Vec<f32> = (0..b * steps)
        .map(|k| [0.0, 1.0, 2.0, 1.0, 0.0, 1.0, 2.0, 3.0][(k % steps) % 8])
        .collect();
    let (first, last) = train_on(model, &batch, 150, |m, o, t| {
        m.pointer_loss(o, t, target.clone()).unwrap()
    });
    assert!(last < 0.2 * first, "pointer loss {first} -> {last}");
}

#[test]
fn the_localisation_loss_trains_the_match_and_needs_a_localising_model() {
    let batch = ragged_batch();
    let plain_model = RpfModel::new(&tiny(Variant::Rpf), &autodiff()).unwrap();
    let t = plain_model.prepare(&batch).unwrap();
    let out = plain_model.forward(&t);
    assert!(out.localization.is_none());
    let [b, steps] = out.eta.dims();
    let target: Vec<f32> = (0..b * steps).map(|k| ((k % steps) % 4) as f32).collect();
    assert!(matches!(
        plain_model.localization_loss(&out, &t, target.clone()),
        Err(ModelError::Config(_))
    ));
    let model = RpfModel::new(&localising(Variant::Rpf, false), &autodiff()).unwrap();
    let out = model.forward(&t);
    let w = host(out.localization.clone().unwrap());
    // Rows are distributions over the memory.
    let j = batch.memory.memory_len;
    for row in w.chunks_exact(j) {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }
    assert!(matches!(
        model.localization_loss(&out, &t, vec![0.0; 2]),
        Err(ModelError::Data(_))
    ));
    let (first, last) = train_on(model, &batch, 150, |m, o, t| {
        m.localization_loss(o, t, target.clone()).unwrap()
    });
    assert!(last < 0.35 * first, "localisation loss {first} -> {last}");
}

/// Every image of a batch (references and observations), back to back.
fn all_images(batch: &EpisodeBatch) -> Vec<u8> {
    let mut v = batch.memory.ref_images.clone();
    v.extend_from_slice(&batch.observations);
    v
}

#[test]
fn cached_features_give_the_forward_of_phi_and_leave_phi_without_gradients() {
    use rpf_model::FeatureCache;
    let batch = ragged_batch();
    for v in [Variant::Rpf, Variant::NoVisualMemory] {
        let config = ModelConfig {
            previous_action: true,
            clamp_pointer: true,
            ..tiny(v)
        };
        let model = RpfModel::new(&config, &autodiff()).unwrap();
        let mut cache = FeatureCache::new(model.phi_hash().unwrap(), config.feature_dim);
        // A batch with an image missing from the cache is refused.
        model
            .fill_cache(&mut cache, &batch.memory.ref_images[..16 * 16 * 3])
            .unwrap();
        let e = model.prepare_cached(&batch, &cache).unwrap_err();
        assert!(e.to_string().contains("not in the feature cache"), "{e}");
        model.fill_cache(&mut cache, &all_images(&batch)).unwrap();
        let n = cache.len();
        model.fill_cache(&mut cache, &all_images(&batch)).unwrap();
        assert_eq!(cache.len(), n, "images already cached are not added again");

        let full = model.prepare(&batch).unwrap();
        let cached = model.prepare_cached(&batch, &cache).unwrap();
        assert_eq!(full.num_images(), cached.num_images());
        let (a, b) = (model.forward(&full), model.forward(&cached));
        assert_close(
            &host(a.logits.clone()),
            &host(b.logits.clone()),
            1e-4,
            "logits",
        );
        assert_close(&host(a.eta.clone()), &host(b.eta.clone()), 1e-4, "eta");
        let la = model.loss(&a, &full).unwrap();
        let lb = model.loss(&b, &cached).unwrap();
        assert_close(&host(la.loss.clone()), &host(lb.loss.clone()), 1e-5, "loss");
        assert_eq!(la.accuracy, lb.accuracy);

        // Gradients reach everything but phi.
        let grads = lb.loss.backward();
        let check = GradCheck::of(&model, &grads);
        assert!(
            check.missing.iter().all(|p| p.starts_with("phi.")),
            "{v}: no gradient for {:?}",
            check.missing
        );
        let phi: Vec<&String> = check
            .seen
            .iter()
            .filter(|p| p.starts_with("phi."))
            .collect();
        assert!(phi.len() >= 4, "{:?}", check.seen);
        assert_eq!(
            check.missing.len(),
            phi.len(),
            "no phi parameter gets a gradient"
        );
        assert!(check.seen.len() > phi.len() + 4, "{v}: {:?}", check.seen);
    }
}

#[test]
fn a_feature_file_round_trips_and_corrupted_or_foreign_files_are_refused() {
    use rpf_model::FeatureCache;
    let t = tempfile::tempdir().unwrap();
    let batch = ragged_batch();
    let config = tiny(Variant::Rpf);
    let model = RpfModel::new(&config, &plain()).unwrap();
    let phi = model.phi_hash().unwrap();
    let mut cache = FeatureCache::new(phi, config.feature_dim);
    model.fill_cache(&mut cache, &all_images(&batch)).unwrap();
    let path = t.path().join("f/shard.features");
    cache.write_file(&path).unwrap();
    let back = FeatureCache::read_file(&path, phi, config.feature_dim).unwrap();
    assert_eq!(back.len(), cache.len());
    assert_eq!(
        back.to_bytes(),
        cache.to_bytes(),
        "same entries, same bytes"
    );
    let key = rpf_model::image_key(&batch.observations[..16 * 16 * 3]);
    assert_eq!(back.get(&key), cache.get(&key));
    assert!(back.get(&key).is_some());

    // Another phi (other seed): another hash, its features refused.
    let other = RpfModel::new(
        &ModelConfig {
            seed: 8,
            ..config.clone()
        },
        &plain(),
    )
    .unwrap();
    assert_ne!(other.phi_hash().unwrap(), phi);
    assert!(other.check_cache(&cache).is_err());
    let e =
        FeatureCache::read_file(&path, other.phi_hash().unwrap(), config.feature_dim).unwrap_err();
    assert!(e.to_string().contains("shard.features"), "{e}");
    // Only phi counts: a model with the same phi and another controller.
    let same_phi = RpfModel::new(
        &ModelConfig {
            gru_hidden: 12,
            ..config.clone()
        },
        &plain(),
    )
    .unwrap();
    assert_eq!(same_phi.phi_hash().unwrap(), phi);

    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&path, &bytes).unwrap();
    let e = FeatureCache::read_file(&path, phi, config.feature_dim).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    std::fs::write(&path, b"not features").unwrap();
    let e = FeatureCache::read_file(&path, phi, config.feature_dim).unwrap_err();
    assert!(e.to_string().contains("header"), "{e}");
}

#[test]
fn averaging_weights_is_the_weighted_mean_and_deterministic() {
    let batch = ragged_batch();
    let a = RpfModel::new(&tiny(Variant::Rpf).with_seed(1), &plain()).unwrap();
    let b = RpfModel::new(&tiny(Variant::Rpf).with_seed(2), &plain()).unwrap();
    let hash = |m: &RpfModel| m.weights_hash().unwrap();
    // A model with all the weight is itself, bit for bit; so is the mean of
    // a model with itself.
    let only_a = RpfModel::average(&[(&a, 1.0), (&b, 0.0)]).unwrap();
    assert_eq!(hash(&only_a), hash(&a));
    assert_eq!(
        hash(&RpfModel::average(&[(&b, 2.0), (&b, 3.0)]).unwrap()),
        hash(&b)
    );
    // The mean: the same bytes every time and in either order, neither
    // input, and each parameter halfway.
    let mean = RpfModel::average(&[(&a, 1.0), (&b, 1.0)]).unwrap();
    let again = RpfModel::average(&[(&b, 1.0), (&a, 1.0)]).unwrap();
    assert_eq!(hash(&mean), hash(&again));
    assert_ne!(hash(&mean), hash(&a));
    assert_ne!(hash(&mean), hash(&b));
    let first = |m: &RpfModel| {
        let mut values = Vec::new();
        m.visit(&mut FirstFloat(&mut values));
        values
    };
    let (va, vb, vm) = (first(&a), first(&b), first(&mean));
    assert!(!va.is_empty());
    for ((x, y), m) in va.iter().zip(&vb).zip(&vm) {
        assert!(
            (m - (x + y) / 2.0).abs() <= 1e-6 * (1.0 + m.abs()),
            "{m} {x} {y}"
        );
    }
    // A quarter of one and three quarters of the other.
    let mixed = RpfModel::average(&[(&a, 1.0), (&b, 3.0)]).unwrap();
    for ((x, y), m) in va.iter().zip(&vb).zip(&first(&mixed)) {
        assert!((m - (0.25 * x + 0.75 * y)).abs() <= 1e-6 * (1.0 + m.abs()));
    }
    // It runs, and it saves and loads like any model.
    let out = mean.forward(&mean.prepare(&batch).unwrap());
    assert!(host(out.logits).iter().all(|v| v.is_finite()));
    let dir = tempfile::tempdir().unwrap();
    let card = mean.save(dir.path()).unwrap();
    assert_eq!(card.weights_blake3, hash(&mean));

    // Models of other architectures, negative weights and no weight at all
    // are refused.
    let other = RpfModel::new(&tiny(Variant::PlainGru), &plain()).unwrap();
    let err = RpfModel::average(&[(&a, 1.0), (&other, 1.0)]).unwrap_err();
    assert!(err.to_string().contains("another config"), "{err}");
    let err = RpfModel::average(&[(&a, 1.0), (&b, -1.0)]).unwrap_err();
    assert!(err.to_string().contains("weight -1"), "{err}");
    let err = RpfModel::average(&[(&a, 0.0), (&b, 0.0)]).unwrap_err();
    assert!(err.to_string().contains("sum to 0"), "{err}");
    assert!(RpfModel::average(&[]).is_err());
}

/// The values of the first float parameter visited.
struct FirstFloat<'a>(&'a mut Vec<f32>);

impl ModuleVisitor for FirstFloat<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if self.0.is_empty() {
            self.0.extend(host(param.val()));
        }
    }
}

#[test]
fn step_memory_poses_are_the_same_for_a_path_however_it_is_placed() {
    let (b, t) = (3, 7);
    // Following episodes (homing's synthesis reads the path against the
    // reference's own poses, which a moved path no longer matches).
    let batch = synthetic_batch(&SyntheticSpec {
        references: 2,
        seed: 13,
        ..SyntheticSpec::new(16, 16, b, 6, t)
    })
    .unwrap();
    let start = RpfModel::new(&tiny(Variant::Rpf), &plain()).unwrap();
    let step_config = ModelConfig {
        memory_poses: MemoryPoses::Step,
        ..tiny(Variant::Rpf)
    };
    let step = RpfModel::new(&step_config, &plain()).unwrap();
    assert_eq!(
        step.weights_hash().unwrap(),
        start.weights_hash().unwrap(),
        "the option adds no weights"
    );
    let logits = |m: &RpfModel, b: &EpisodeBatch| host(m.forward(&m.prepare(b).unwrap()).logits);
    // Every path pose moved by one rigid transform (turned by 0.7 rad,
    // shifted by (2.5, -1.5) m).
    let mut moved = batch.clone();
    let (s, c) = 0.7f32.sin_cos();
    for p in moved.memory.path_poses.chunks_mut(3) {
        let (x, y) = (p[0], p[1]);
        p[0] = c * x - s * y + 2.5;
        p[1] = s * x + c * y - 1.5;
        p[2] += 0.7;
    }
    assert_close(
        &logits(&step, &batch),
        &logits(&step, &moved),
        1e-4,
        "step poses of a moved path",
    );
    assert_ne!(
        logits(&start, &batch),
        logits(&start, &moved),
        "poses relative to the start see the move"
    );
    assert_ne!(
        logits(&step, &batch),
        logits(&start, &batch),
        "the option is used"
    );

    // Step-wise = batched, homing included.
    let mixed = synthetic_batch(&SyntheticSpec {
        references: 2,
        homing_every: 2,
        seed: 17,
        ..SyntheticSpec::new(16, 16, b, 6, t)
    })
    .unwrap();
    let batched = logits(&step, &mixed);
    let mut ctl = step.controller(&mixed.memory).unwrap();
    for s in 0..t {
        let out = ctl.step(&observations_at(&mixed, b, t, s), None).unwrap();
        for e in 0..b {
            let k = e * t + s;
            assert_close(
                &out.logits[e * 4..e * 4 + 4],
                &batched[k * 4..k * 4 + 4],
                1e-4,
                "step",
            );
        }
    }

    // Older configs keep their bytes; the option round-trips.
    let off = serde_json::to_value(tiny(Variant::Rpf)).unwrap();
    assert!(off.get("memory_poses").is_none());
    let on = serde_json::to_value(&step_config).unwrap();
    assert_eq!(on["memory_poses"], "step");
    let back: ModelConfig = serde_json::from_value(on).unwrap();
    assert_eq!(back, step_config);
}
