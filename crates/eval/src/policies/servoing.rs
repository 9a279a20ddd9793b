//! Visual servoing (paper section 4.2).
//!
//! The policy keeps a target reference image, initially the first. At every
//! step it executes each moving action (left, right, forward) *virtually*:
//! noise-free from the robot's true pose in the execution world
//! ([`World::step_nominal`]; a blocked forward stays in place), renders the
//! view that would result, and compares it with the target by local
//! feature matches ([`view_distance`]). It executes the action whose
//! predicted view is closest to the target. The target advances when the
//! true pose is near the target's reference pose, or nearer to the next
//! reference pose than to the target's ([`ServoingConfig::advance_distance`],
//! [`ServoingConfig::advance_angle_deg`]); once the last target is reached
//! the robot stays.
//!
//! **Targets.** The reference views at the reference poses p_0..p_J,
//! rendered in the demonstration world at the servoing camera
//! ([`ServoingConfig::camera`], 128 x 128 by default: 64 x 64 images hold
//! too few corners to match). p_J, the end of the path, is a demonstration
//! view like the others (the memory's J images stop at p_{J-1}); including
//! it lets the servo finish at the goal rather than one action short.
//! Target features are computed once per target and episode.
//!
//! **Stay** is not a candidate: its predicted view is the current one, so a
//! servo that chose it would stay forever (the world does not change while
//! it waits); the robot stays only after the last target is reached. For
//! the same reason a forward move that the virtual execution finds blocked
//! is not a candidate (unless all are: then forward is taken).
//!
//! **Ties** of the feature distance (a target without corners, e.g. a
//! plain wall, or no match at all) are broken by the photometric distance,
//! the mean absolute grey-level difference between the predicted view and
//! the target, then by the order forward, left, right.
//!
//! **Privileged information**: the true pose (virtual execution and target
//! advancement) and the execution world (collision checks and rendering of
//! the predicted views), as in the paper. The observation image and the
//! memory's images are not used. Servoing cannot home: there are no images
//! to servo to ([`ServoingPolicy`]'s `supports` is false for homing).

use image::GrayImage;
use rpf_core::{Pose, wrap_angle};
use rpf_scenes::{Camera, Frame, Renderer};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, Task};
use rpf_sim::world::World;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::policies::features::{Extractor, FeatureConfig, Features, match_mutual, to_gray};
use rpf_sim::policy::{Actor, EpisodeContext, Observation, Policy, PolicyError};

/// Parameters of visual servoing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServoingConfig {
    /// Camera of the target and predicted views (observation intrinsics and
    /// mounting, 128 x 128 pixels).
    pub camera: Camera,
    /// Corner detection.
    pub features: FeatureConfig,
    /// Largest Hamming distance (of 256 bits) of a feature match.
    pub max_hamming: u32,
    /// Cost of an unmatched target feature, and cap of a matched one's
    /// displacement, as a fraction of the image width.
    pub cap_fraction: f64,
    /// A target is reached within this distance (m) of its pose...
    pub advance_distance: f64,
    /// ...and this heading difference (degrees). The target also advances
    /// when the true pose is nearer the next reference pose than the
    /// target's (distance in metres plus heading difference counted as
    /// 0.40 m per 30 deg).
    pub advance_angle_deg: f64,
}

impl Default for ServoingConfig {
    fn default() -> Self {
        ServoingConfig {
            camera: Camera {
                width: 128,
                height: 128,
                ..Camera::default()
            },
            features: FeatureConfig {
                fast_threshold: 20,
                ..FeatureConfig::default()
            },
            max_hamming: 64,
            cap_fraction: 0.25,
            advance_distance: 0.25,
            advance_angle_deg: 20.0,
        }
    }
}

/// The visual servoing baseline (module docs).
#[derive(Debug)]
pub struct ServoingPolicy {
    config: ServoingConfig,
    extractor: Extractor,
}

impl ServoingPolicy {
    /// A servoing policy.
    pub fn new(config: ServoingConfig) -> ServoingPolicy {
        let extractor = Extractor::new(config.features);
        ServoingPolicy { config, extractor }
    }

    /// The parameters.
    pub fn config(&self) -> &ServoingConfig {
        &self.config
    }
}

impl Default for ServoingPolicy {
    fn default() -> Self {
        ServoingPolicy::new(ServoingConfig::default())
    }
}

/// Distance of a predicted view from a target (module docs): the mean over
/// the target's features of the image displacement (pixels) to their
/// mutual nearest-neighbour match in the predicted view, capped at `cap`;
/// an unmatched target feature costs `cap`. 0 when the target has no
/// features (every candidate ties).
pub fn view_distance(target: &Features, view: &Features, max_hamming: u32, cap: f64) -> f64 {
    if target.is_empty() {
        return 0.0;
    }
    let matches = match_mutual(&target.descriptors, &view.descriptors, max_hamming);
    let mut total = cap * (target.len() - matches.len()) as f64;
    for &(i, j, _) in &matches {
        let (a, b) = (target.point(i), view.point(j));
        total += (a[0] - b[0]).hypot(a[1] - b[1]).min(cap);
    }
    total / target.len() as f64
}

/// Pose distance used to compare reference poses: metres plus heading
/// difference in units of one turn (30 deg) times one step (0.40 m).
fn pose_gap(a: &Pose, b: &Pose) -> f64 {
    a.distance(b)
        + wrap_angle(a.theta - b.theta).abs() / rpf_sim::action::TURN * rpf_sim::action::STEP
}

impl Policy for ServoingPolicy {
    fn name(&self) -> String {
        "servoing".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "servoing", "version": 1, "config": self.config })
    }

    fn supports(&self, episode: &Episode) -> bool {
        episode.task == Task::Follow
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        if ctx.episode.task != Task::Follow {
            return Err(PolicyError::new(
                self.name(),
                "visual servoing cannot home: there are no images to servo to",
            ));
        }
        let targets = ctx.episode.reference.poses.clone();
        if targets.is_empty() {
            return Err(PolicyError::new(
                self.name(),
                "episode has no reference poses",
            ));
        }
        let n = targets.len();
        Ok(Box::new(ServoActor {
            policy: self,
            exec_world: ctx.exec.world,
            exec_renderer: ctx.exec.renderer,
            demo_renderer: ctx.demo.renderer,
            targets,
            target_features: vec![None; n],
            k: 0,
            done: false,
            frame: Frame::for_camera(&self.config.camera),
        }))
    }
}

/// One episode of visual servoing.
struct ServoActor<'a> {
    policy: &'a ServoingPolicy,
    exec_world: &'a World,
    exec_renderer: &'a Renderer,
    demo_renderer: &'a Renderer,
    targets: Vec<Pose>,
    target_features: Vec<Option<(Features, GrayImage)>>,
    k: usize,
    done: bool,
    frame: Frame,
}

impl ServoActor<'_> {
    fn reached(&self, pose: &Pose, k: usize) -> bool {
        let c = &self.policy.config;
        let t = &self.targets[k];
        pose.distance(t) <= c.advance_distance
            && wrap_angle(pose.theta - t.theta).abs() <= c.advance_angle_deg.to_radians()
    }

    /// Advance the target by ground-truth proximity.
    fn advance(&mut self, pose: &Pose) {
        let last = self.targets.len() - 1;
        while !self.done {
            if self.k == last {
                self.done = self.reached(pose, last);
                break;
            }
            let ahead =
                pose_gap(pose, &self.targets[self.k + 1]) < pose_gap(pose, &self.targets[self.k]);
            if self.reached(pose, self.k) || ahead {
                self.k += 1;
            } else {
                break;
            }
        }
    }

    fn render_gray(&mut self, renderer: &Renderer, pose: &Pose) -> GrayImage {
        renderer.render(pose, &self.policy.config.camera, &mut self.frame);
        to_gray(&self.frame)
    }

    fn step(&mut self, pose: &Pose) -> Result<Action, EvalError> {
        self.advance(pose);
        if self.done {
            return Ok(Action::Stay);
        }
        let k = self.k;
        if self.target_features[k].is_none() {
            let gray = self.render_gray(self.demo_renderer, &self.targets[k].clone());
            let f = self.policy.extractor.extract(&gray)?;
            self.target_features[k] = Some((f, gray));
        }
        let cfg = &self.policy.config;
        let cap = cfg.cap_fraction * f64::from(cfg.camera.width);
        let max_hamming = cfg.max_hamming;
        // (feature distance, photometric distance, action); candidates in
        // the order forward, left, right, and the first minimum wins.
        let mut best: Option<(f64, f64, Action)> = None;
        for a in [Action::Forward, Action::Left, Action::Right] {
            let step = self.exec_world.step_nominal(pose, a);
            if step.collided {
                continue;
            }
            let gray = self.render_gray(self.exec_renderer, &step.pose);
            let view = self.policy.extractor.extract(&gray)?;
            let (target, target_gray) =
                self.target_features[k]
                    .as_ref()
                    .ok_or_else(|| EvalError::Policy {
                        policy: "servoing".into(),
                        message: "target features missing".into(),
                    })?;
            let d = view_distance(target, &view, max_hamming, cap);
            let better = match best {
                None => true,
                Some((bd, bp, _)) => d < bd || (d == bd && photometric(&gray, target_gray) < bp),
            };
            if better {
                best = Some((d, photometric(&gray, target_gray), a));
            }
        }
        Ok(best.map_or(Action::Forward, |(_, _, a)| a))
    }
}

/// Mean absolute grey-level difference of two images of one size.
pub fn photometric(a: &GrayImage, b: &GrayImage) -> f64 {
    let n = a.as_raw().len().max(1);
    let sum: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| u64::from(x.abs_diff(y)))
        .sum();
    sum as f64 / n as f64
}

impl Actor for ServoActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        // Feature extraction only fails on a broken invariant (corners
        // outside the BRIEF margin): an error, never a silent stay.
        self.step(&obs.true_pose())
            .map_err(|e| PolicyError::new(self.policy.name(), e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn features(points: &[[u32; 2]], descriptors: &[u64]) -> Features {
        Features {
            pixels: points.to_vec(),
            descriptors: descriptors.iter().map(|&d| [d, 0, 0, 0]).collect(),
        }
    }

    #[test]
    fn view_distance_is_capped_mean_displacement() {
        let target = features(&[[20, 20], [40, 40], [60, 60]], &[0, u64::MAX, 0xffff_0000]);
        // Same features, the first moved by 3 px, the second by 40 px, the
        // third missing.
        let view = features(&[[23, 20], [80, 40]], &[0, u64::MAX]);
        let d = view_distance(&target, &view, 10, 32.0);
        assert!((d - (3.0 + 32.0 + 32.0) / 3.0).abs() < 1e-9, "{d}");
        assert_eq!(view_distance(&target, &target, 10, 32.0), 0.0);
        assert_eq!(view_distance(&Features::default(), &view, 10, 32.0), 0.0);
        assert_eq!(view_distance(&target, &Features::default(), 10, 32.0), 32.0);
    }

    #[test]
    fn pose_gap_counts_a_turn_as_a_step() {
        let a = Pose::new(0.0, 0.0, 0.0);
        let b = Pose::new(0.0, 0.0, rpf_sim::action::TURN);
        assert!((pose_gap(&a, &b) - rpf_sim::action::STEP).abs() < 1e-12);
        assert!((pose_gap(&a, &Pose::new(0.4, 0.0, 0.0)) - 0.4).abs() < 1e-12);
    }
}
