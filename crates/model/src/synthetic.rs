//! Synthetic batches of the real shapes, for tests and benchmarks.
//!
//! References are random images along a noise-free path of random turns and
//! forward moves; each episode replays its reference (observation t is
//! reference image t, the good action is the path's action t, "stay" once
//! the path is over), so a model can learn them. Homing episodes walk the
//! reversed path with the forward-walk images as memory.

use rpf_core::{Pose, Stream, wrap_angle};

use crate::{EpisodeBatch, ModelError, PathSpec};

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticSpec {
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// Episodes B.
    pub episodes: usize,
    /// Distinct references (episodes use them round-robin).
    pub references: usize,
    /// Padded memory length J.
    pub memory_len: usize,
    /// Padded roll-out length T.
    pub steps: usize,
    /// Every `homing_every`-th episode is homing (0: none).
    pub homing_every: usize,
    /// Give references and episodes random lengths (padding in the batch).
    pub ragged: bool,
    /// Seed of the content.
    pub seed: u64,
}

impl SyntheticSpec {
    /// B episodes of J memory steps and T steps at `height` x `width`, one
    /// reference per episode, following only, no padding.
    pub fn new(
        height: usize,
        width: usize,
        episodes: usize,
        memory_len: usize,
        steps: usize,
    ) -> Self {
        Self {
            height,
            width,
            episodes,
            references: episodes,
            memory_len,
            steps,
            homing_every: 0,
            ragged: false,
            seed: 0,
        }
    }
}

const TURN: f64 = std::f64::consts::PI / 6.0;
const STEP_M: f64 = 0.4;

/// Noise-free outcome of an action.
fn apply(p: Pose, action: u8) -> Pose {
    match action {
        1 => Pose::new(p.x, p.y, wrap_angle(p.theta + TURN)),
        2 => Pose::new(p.x, p.y, wrap_angle(p.theta - TURN)),
        3 => Pose::new(
            p.x + STEP_M * p.theta.cos(),
            p.y + STEP_M * p.theta.sin(),
            p.theta,
        ),
        _ => p,
    }
}

fn f32x3(p: Pose) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.theta as f32]
}

/// A synthetic batch following `spec`.
pub fn synthetic_batch(spec: &SyntheticSpec) -> Result<EpisodeBatch, ModelError> {
    let il = spec.height * spec.width * 3;
    let mut batch = EpisodeBatch::new(spec.height, spec.width, spec.memory_len, spec.steps);
    let mut rng = Stream::derive("rpf model synthetic batch", &[spec.seed]);
    let refs = spec.references.max(1);
    let mut references = Vec::with_capacity(refs);
    for _ in 0..refs {
        let len = if spec.ragged {
            spec.memory_len / 2 + rng.index(spec.memory_len - spec.memory_len / 2) + 1
        } else {
            spec.memory_len
        };
        let mut images = vec![0u8; len * il];
        for chunk in images.chunks_mut(8) {
            let bytes = rng.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
        // Path: pose p_j before action a_j.
        let actions: Vec<u8> = (0..len)
            .map(|_| {
                if rng.bernoulli(0.6) {
                    3
                } else {
                    1 + rng.index(2) as u8
                }
            })
            .collect();
        let mut poses = Vec::with_capacity(len);
        let mut p = Pose::default();
        for &a in &actions {
            poses.push(p);
            p = apply(p, a);
        }
        let pose_rows: Vec<[f32; 3]> = poses.iter().copied().map(f32x3).collect();
        let index = batch.push_reference(&images, &pose_rows)?;
        references.push((index, images, actions, poses, p));
    }
    for e in 0..spec.episodes {
        let (index, images, actions, poses, end) = &references[e % refs];
        let len = actions.len();
        let homing = spec.homing_every > 0 && e % spec.homing_every == spec.homing_every - 1;
        let (path_actions, path_poses, start) = if homing {
            // Reverse walk from the end, turned around; left and right swap.
            let start = Pose::new(end.x, end.y, wrap_angle(end.theta + std::f64::consts::PI));
            let acts: Vec<u8> = actions
                .iter()
                .rev()
                .map(|&a| match a {
                    1 => 2,
                    2 => 1,
                    a => a,
                })
                .collect();
            let mut p = Pose::default();
            let mut ps = Vec::with_capacity(len);
            for &a in &acts {
                ps.push(f32x3(p));
                p = apply(p, a);
            }
            (acts, ps, Some(f32x3(start)))
        } else {
            (
                actions.clone(),
                poses.iter().copied().map(f32x3).collect(),
                None,
            )
        };
        let steps = if spec.ragged {
            spec.steps / 2 + rng.index(spec.steps - spec.steps / 2) + 1
        } else {
            spec.steps
        };
        let mut observations = vec![0u8; steps * il];
        let mut good = vec![0u8; steps];
        // The walk's own actions, then stays (what an expert would do).
        let mut executed = vec![0u8; steps];
        for t in 0..steps {
            executed[t] = if t < len { path_actions[t] } else { 0 };
            let k = if homing {
                len - 1 - t.min(len - 1)
            } else {
                t.min(len - 1)
            };
            observations[t * il..(t + 1) * il].copy_from_slice(&images[k * il..(k + 1) * il]);
            good[t] = if t < len { 1 << path_actions[t] } else { 1 };
        }
        batch.push_episode(
            PathSpec {
                reference: *index,
                actions: &path_actions,
                poses: &path_poses,
                homing_start: start,
            },
            &observations,
            &good,
            &executed,
        )?;
    }
    Ok(batch)
}
