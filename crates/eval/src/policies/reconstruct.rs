//! 3D reconstruction and localisation (paper section 4.2).
//!
//! **Map.** Views of the demonstration world are rendered at the reference
//! poses and at poses interpolated between consecutive ones
//! ([`ReconstructConfig::views_per_action`] per action, 5 by default: 151
//! views for J = 30, as the paper's 145 at 5x the frame rate), at a higher
//! resolution than the observations ([`ReconstructConfig::camera`],
//! 160 x 160). FAST + BRIEF features ([`crate::policies::features`]) are
//! lifted to 3D with the known view pose and the renderer's depth at the
//! keypoint: an idealised, noise-free triangulation, equivalent to the
//! perfect structure-from-motion reconstruction with known poses that the
//! paper ensures by oversampling, and far cheaper per episode than
//! matching and triangulating across 150 views. Keypoints whose 3 x 3 depth
//! neighbourhood is not smooth (silhouettes, where a corner is not a
//! surface point) or has no surface are dropped. A feature that lands
//! within 3 cm of an existing map point with a similar descriptor (Hamming
//! <= 40) is a re-observation and is not added again, which keeps the map
//! compact.
//!
//! **Localisation.** The current view is rendered at the map camera at the
//! robot's pose in the execution world (a higher resolution camera; the
//! pose itself is not read otherwise). Each of its descriptors is matched
//! to its nearest map descriptor (Hamming <= [`ReconstructConfig::max_hamming`]),
//! and the 3-DoF pose (x, y, theta: height and tilt are known) is estimated
//! by RANSAC over two-point samples and Gauss-Newton refinement
//! ([`crate::policies::geometry::estimate_pose`]); it is accepted with at
//! least [`PoseConfig::min_inliers`] inliers within
//! [`PoseConfig::inlier_px`] pixels. RANSAC draws from
//! `Stream::derive("rpf-eval reconstruct ransac v1", [episode seed, t])`.
//! Matching is guided when a prior exists (the last estimate moved by the
//! nominal motion of the actions since): first only against the map points
//! that would be in view from the prior, then, if that fails, against the
//! whole map ([`ReconstructPolicy::localise`]); a speed-up, as in tracking
//! front ends, that rarely changes the answer.
//!
//! **Free space** is the set of cells within
//! [`ReconstructConfig::free_radius`] (0.35 m) of the reference poses and of
//! the segments between consecutive ones, as in the paper, minus the cells
//! that hold map points between the floor and the robot's height and those
//! within the robot radius of them ([`ReconstructConfig::carve_obstacles`]):
//! the reconstruction itself says where the corridor meets furniture or
//! walls. Without carving, a radius small enough never to reach an obstacle
//! (about 0.25 m for the base paths, which keep 0.4 m from obstacles)
//! leaves the robot no room to correct its drift, and a larger one lets it
//! plan into furniture.
//!
//! **Acting.** A lattice cost-to-go over the free space (the expert's
//! breadth-first search over (cell, heading) with the same macro-actions,
//! [`World::from_grid`]) leads to the goal: the reference end for
//! following, the reference start for homing. At each step the robot takes
//! the first action of a shortest plan from the estimated pose (ties:
//! forward, left, right; stay only inside the goal region). From an
//! estimate outside the free space it heads for the nearest reference pose.
//! When localisation fails it rotates left, as in the paper, except during
//! the first [`ReconstructConfig::coast_steps`] (3) steps after an accepted
//! estimate, when it plans from the prediction instead: our houses have
//! plain walls on which no corner is found, and the literal rule then
//! deadlocks (the plan turns right towards a plain wall, the lost robot
//! turns left back, and so on); `coast_steps = 0` is the literal rule.
//!
//! **Cost.** Maps are cached by [`map_key`] (the last [`MAP_CACHE`]), since
//! following and homing episodes of one seed and the sweeps share their
//! reference paths; a map is a pure function of its key, so the cache
//! changes no action.
//!
//! **Privileged information**: none beyond what the paper grants: the
//! demonstration world renders the map views with their poses and depth,
//! and the execution world renders the current view at the map camera.
//! Homing uses the same map (forward-walk views, seen backwards by the
//! homing robot), so it mostly fails, as in the paper.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

use rpf_core::{ContentHash, Pose, Stream, wrap_angle};
use rpf_scenes::{Camera, Frame, NavConfig, NavGrid, Renderer};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, Task};
use rpf_sim::expert::CostField;
use rpf_sim::world::World;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::policies::features::{
    Descriptor, Extractor, FeatureConfig, Features, hamming, nearest, to_gray,
};
use crate::policies::geometry::{Correspondence, Pinhole, PoseConfig, PoseEstimate, estimate_pose};
use rpf_sim::policy::{Actor, EpisodeContext, Observation, Policy, PolicyError};

/// Label of the RANSAC streams.
pub const RANSAC_STREAM: &str = "rpf-eval reconstruct ransac v1";

/// Radius (m) within which a new feature re-observes a map point.
const MERGE_RADIUS: f64 = 0.03;
/// Largest Hamming distance of a re-observation.
const MERGE_HAMMING: u32 = 40;
/// Farthest map point (m, along the optical axis) considered by guided
/// matching.
pub const GUIDED_RANGE: f64 = 10.0;

/// Parameters of the reconstruction baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReconstructConfig {
    /// Camera of the map views and of localisation (observation intrinsics
    /// and mounting, 160 x 160 pixels).
    pub camera: Camera,
    /// Map views per reference action (5: at 0, 1/5, ..., 4/5 of the way).
    pub views_per_action: u32,
    /// Corner detection.
    pub features: FeatureConfig,
    /// Largest Hamming distance (of 256 bits) of a query-to-map match.
    pub max_hamming: u32,
    /// Pose estimation.
    pub pose: PoseConfig,
    /// Free space: radius (m) around the reference poses and segments.
    pub free_radius: f64,
    /// Steps a lost robot keeps acting on its last estimate moved by the
    /// nominal motion of the actions taken since (0: rotate left at the
    /// first failure, the paper's literal rule).
    pub coast_steps: u32,
    /// Remove from the free space the cells holding map points between
    /// the floor and the robot's height (and, by the robot radius, their
    /// surroundings).
    pub carve_obstacles: bool,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        ReconstructConfig {
            camera: Camera {
                width: 160,
                height: 160,
                ..Camera::default()
            },
            views_per_action: 5,
            features: FeatureConfig::default(),
            max_hamming: 50,
            pose: PoseConfig::default(),
            free_radius: 0.35,
            coast_steps: 3,
            carve_obstacles: true,
        }
    }
}

/// Maps kept for reuse (following and homing episodes of one seed, and
/// the noise and world-change sweeps, share their reference paths).
pub const MAP_CACHE: usize = 32;

/// The 3D reconstruction + localisation baseline (module docs).
#[derive(Debug)]
pub struct ReconstructPolicy {
    config: ReconstructConfig,
    extractor: Extractor,
    /// The last [`MAP_CACHE`] maps built, by [`map_key`]. A map is a pure
    /// function of its key and the configuration, so whether a map comes
    /// from the cache never changes an action.
    cache: Mutex<VecDeque<(ContentHash, Arc<PointMap>)>>,
}

/// Identity of a map: the scene, the demonstration world and the
/// reference poses.
pub fn map_key(scene_hash: &ContentHash, demo_r: f64, reference: &[Pose]) -> ContentHash {
    let mut bytes = Vec::with_capacity(40 + 24 * reference.len());
    bytes.extend_from_slice(&scene_hash.0);
    bytes.extend_from_slice(&demo_r.to_le_bytes());
    for p in reference {
        for v in [p.x, p.y, p.theta] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    ContentHash::of_bytes(&bytes)
}

impl Default for ReconstructPolicy {
    fn default() -> Self {
        ReconstructPolicy::new(ReconstructConfig::default())
    }
}

/// A sparse map: 3D points with one descriptor each.
#[derive(Clone, Debug, Default)]
pub struct PointMap {
    /// World points (m).
    pub points: Vec<[f64; 3]>,
    /// Their descriptors.
    pub descriptors: Vec<Descriptor>,
    /// Number of views the map was built from.
    pub views: usize,
}

/// Poses of the map views: `per_action` views per reference action,
/// interpolated between consecutive reference poses (positions linearly,
/// headings along the shorter arc), then the last reference pose.
pub fn map_view_poses(poses: &[Pose], per_action: u32) -> Vec<Pose> {
    let per = per_action.max(1);
    let mut out = Vec::with_capacity(poses.len() * per as usize);
    for w in poses.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dtheta = wrap_angle(b.theta - a.theta);
        for i in 0..per {
            let s = f64::from(i) / f64::from(per);
            out.push(Pose::new(
                a.x + s * (b.x - a.x),
                a.y + s * (b.y - a.y),
                wrap_angle(a.theta + s * dtheta),
            ));
        }
    }
    if let Some(last) = poses.last() {
        out.push(*last);
    }
    out
}

impl ReconstructPolicy {
    /// A reconstruction policy.
    pub fn new(config: ReconstructConfig) -> ReconstructPolicy {
        let extractor = Extractor::new(config.features);
        ReconstructPolicy {
            config,
            extractor,
            cache: Mutex::new(VecDeque::new()),
        }
    }

    /// The map of a reference path, from the cache or built (and cached).
    pub fn map_for(
        &self,
        key: ContentHash,
        demo: &Renderer,
        reference: &[Pose],
    ) -> Result<Arc<PointMap>, EvalError> {
        let cached = self.cache.lock().ok().and_then(|c| {
            c.iter()
                .find(|(k, _)| *k == key)
                .map(|(_, m)| Arc::clone(m))
        });
        if let Some(map) = cached {
            return Ok(map);
        }
        let map = Arc::new(self.build_map(demo, reference)?);
        if let Ok(mut c) = self.cache.lock()
            && !c.iter().any(|(k, _)| *k == key)
        {
            if c.len() >= MAP_CACHE {
                c.pop_front();
            }
            c.push_back((key, Arc::clone(&map)));
        }
        Ok(map)
    }

    /// The parameters.
    pub fn config(&self) -> &ReconstructConfig {
        &self.config
    }

    /// The camera model of the map and of localisation.
    pub fn pinhole(&self) -> Pinhole {
        Pinhole::new(&self.config.camera)
    }

    /// Build the map of an episode's reference path in the demonstration
    /// world (module docs).
    pub fn build_map(&self, demo: &Renderer, reference: &[Pose]) -> Result<PointMap, EvalError> {
        let cam = &self.config.camera;
        let model = self.pinhole();
        let mut frame = Frame::for_camera(cam);
        let mut map = PointMap::default();
        let mut voxels: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let voxel = |p: &[f64; 3]| {
            [
                (p[0] / MERGE_RADIUS).floor() as i64,
                (p[1] / MERGE_RADIUS).floor() as i64,
                (p[2] / MERGE_RADIUS).floor() as i64,
            ]
        };
        let views = map_view_poses(reference, self.config.views_per_action);
        let (w, h) = (cam.width, cam.height);
        for pose in &views {
            demo.render(pose, cam, &mut frame);
            let feats = self.extractor.extract(&to_gray(&frame))?;
            for i in 0..feats.len() {
                let [px, py] = feats.pixels[i];
                let Some(depth) = smooth_depth(&frame, px, py, w, h) else {
                    continue;
                };
                let p = model.back_project(pose, feats.point(i), f64::from(depth));
                let d = &feats.descriptors[i];
                let key = voxel(&p);
                let mut seen = false;
                'search: for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            let k = [key[0] + dx, key[1] + dy, key[2] + dz];
                            let Some(ids) = voxels.get(&k) else { continue };
                            for &id in ids {
                                let q = &map.points[id as usize];
                                let d2 = (q[0] - p[0]).powi(2)
                                    + (q[1] - p[1]).powi(2)
                                    + (q[2] - p[2]).powi(2);
                                if d2 <= MERGE_RADIUS * MERGE_RADIUS
                                    && hamming(&map.descriptors[id as usize], d) <= MERGE_HAMMING
                                {
                                    seen = true;
                                    break 'search;
                                }
                            }
                        }
                    }
                }
                if !seen {
                    voxels.entry(key).or_default().push(map.points.len() as u32);
                    map.points.push(p);
                    map.descriptors.push(*d);
                }
            }
        }
        map.views = views.len();
        Ok(map)
    }

    /// Features of a view rendered at the map camera.
    pub fn view_features(
        &self,
        renderer: &Renderer,
        pose: &Pose,
        frame: &mut Frame,
    ) -> Result<Features, EvalError> {
        renderer.render(pose, &self.config.camera, frame);
        self.extractor.extract(&to_gray(frame))
    }

    /// Localise a view's features against a map; None if no pose gathers
    /// enough inliers. With a `prior` (the last estimate moved by the
    /// nominal motion of the actions since), matching first considers only
    /// the map points that project into the prior's view widened by half
    /// its size on each side and lie within [`GUIDED_RANGE`]; if that
    /// fails, all map points.
    pub fn localise(
        &self,
        map: &PointMap,
        feats: &Features,
        prior: Option<&Pose>,
        rng: &mut Stream,
    ) -> Option<PoseEstimate> {
        let model = self.pinhole();
        if let Some(prior) = prior {
            let (mw, mh) = (0.5 * model.width, 0.5 * model.height);
            let (s, c) = libm::sincos(prior.theta);
            let mut ids = Vec::new();
            let mut descriptors = Vec::new();
            for (i, p) in map.points.iter().enumerate() {
                let [x, y, z] = model.to_camera_sc(prior, (s, c), p);
                if z <= 0.05 || z > GUIDED_RANGE {
                    continue;
                }
                let u = 0.5 * model.width + model.focal * x / z;
                let v = 0.5 * model.height - model.focal * y / z;
                if u >= -mw && u <= model.width + mw && v >= -mh && v <= model.height + mh {
                    ids.push(i);
                    descriptors.push(map.descriptors[i]);
                }
            }
            let est = self.register(&model, feats, &descriptors, |j| map.points[ids[j]], rng);
            if est.is_some() {
                return est;
            }
        }
        self.register(&model, feats, &map.descriptors, |j| map.points[j], rng)
    }

    /// Match features to descriptors and estimate the pose.
    fn register(
        &self,
        model: &Pinhole,
        feats: &Features,
        descriptors: &[Descriptor],
        point: impl Fn(usize) -> [f64; 3],
        rng: &mut Stream,
    ) -> Option<PoseEstimate> {
        let corr: Vec<Correspondence> = (0..feats.len())
            .filter_map(|i| {
                let (j, _) = nearest(&feats.descriptors[i], descriptors, self.config.max_hamming)?;
                Some(Correspondence {
                    uv: feats.point(i),
                    point: point(j),
                })
            })
            .collect();
        estimate_pose(model, &corr, &self.config.pose, rng)
    }
}

/// The depth at a keypoint if its 3 x 3 neighbourhood is a smooth surface:
/// every pixel hit, spread at most 10 % of the centre's depth.
fn smooth_depth(frame: &Frame, x: u32, y: u32, w: u32, h: u32) -> Option<f32> {
    if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
        return None;
    }
    let c = frame.depth_at(x, y);
    if c <= 0.0 {
        return None;
    }
    let (mut lo, mut hi) = (c, c);
    for j in y - 1..=y + 1 {
        for i in x - 1..=x + 1 {
            let d = frame.depth_at(i, j);
            if d <= 0.0 {
                return None;
            }
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    (hi - lo <= 0.1 * c).then_some(c)
}

/// Inferred free space around the reference path and the cost-to-go to the
/// goal over it.
#[derive(Debug)]
pub struct FreeSpace {
    /// A world whose navigable cells are the inferred free space.
    pub world: World,
    /// Cost-to-go to the goal.
    pub field: CostField,
    /// Reference poses (for recovery from off-map estimates).
    poses: Vec<Pose>,
}

impl FreeSpace {
    /// Free space within `radius` of the poses and the segments between
    /// consecutive ones, and its cost field to `goal`.
    pub fn build(
        scene_id: &str,
        scene_hash: ContentHash,
        r: f64,
        poses: &[Pose],
        radius: f64,
        obstacles: &[[f64; 3]],
        goal: (f64, f64),
    ) -> Result<FreeSpace, EvalError> {
        let config = NavConfig::default();
        let cell = config.cell;
        // Cells this close to the path are kept open; NavGrid then blocks
        // those within the robot radius of the rest, leaving `radius`.
        let open = radius + config.robot_radius;
        let margin = open + 1.0;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in poses {
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
        }
        if poses.is_empty() {
            return Err(EvalError::Policy {
                policy: "reconstruct".into(),
                message: "no reference poses".into(),
            });
        }
        let origin = [
            ((x0 - margin) / cell).floor() * cell,
            ((y0 - margin) / cell).floor() * cell,
        ];
        let w = ((x1 + margin - origin[0]) / cell).ceil() as usize + 1;
        let h = ((y1 + margin - origin[1]) / cell).ceil() as usize + 1;
        let mut obstacle = vec![true; w * h];
        let segments: Vec<(Pose, Pose)> = if poses.len() == 1 {
            vec![(poses[0], poses[0])]
        } else {
            poses.windows(2).map(|s| (s[0], s[1])).collect()
        };
        for (a, b) in segments {
            let cx0 = (((a.x.min(b.x) - open - origin[0]) / cell).floor().max(0.0)) as usize;
            let cy0 = (((a.y.min(b.y) - open - origin[1]) / cell).floor().max(0.0)) as usize;
            let cx1 = (((a.x.max(b.x) + open - origin[0]) / cell).ceil() as usize).min(w - 1);
            let cy1 = (((a.y.max(b.y) + open - origin[1]) / cell).ceil() as usize).min(h - 1);
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    let px = origin[0] + (cx as f64 + 0.5) * cell;
                    let py = origin[1] + (cy as f64 + 0.5) * cell;
                    if segment_distance((px, py), (a.x, a.y), (b.x, b.y)) <= open {
                        obstacle[cy * w + cx] = false;
                    }
                }
            }
        }
        for p in obstacles {
            if p[2] < config.z_min || p[2] > config.z_max {
                continue;
            }
            let cx = ((p[0] - origin[0]) / cell).floor();
            let cy = ((p[1] - origin[1]) / cell).floor();
            if cx >= 0.0 && cy >= 0.0 && (cx as usize) < w && (cy as usize) < h {
                obstacle[cy as usize * w + cx as usize] = true;
            }
        }
        let grid = NavGrid::from_occupancy(obstacle, w, h, origin, &config);
        let world = World::from_grid(scene_id, scene_hash, r, grid);
        let field = world.cost_field(goal)?;
        Ok(FreeSpace {
            world,
            field,
            poses: poses.to_vec(),
        })
    }

    /// The action towards the goal from an estimated pose (module docs).
    pub fn action(&self, pose: &Pose) -> Result<Action, rpf_sim::SimError> {
        let good = self.world.expert(&self.field)?.good_actions(pose);
        if good.contains(Action::Stay) {
            return Ok(Action::Stay);
        }
        for a in [Action::Forward, Action::Left, Action::Right] {
            if good.contains(a) {
                return Ok(a);
            }
        }
        // Off the free space: head for the nearest reference pose.
        let Some(target) = self
            .poses
            .iter()
            .min_by(|a, b| a.distance(pose).total_cmp(&b.distance(pose)))
        else {
            return Ok(Action::Left);
        };
        let bearing = wrap_angle(libm::atan2(target.y - pose.y, target.x - pose.x) - pose.theta);
        Ok(
            if target.distance(pose) < 1e-6 || bearing > 0.5 * rpf_sim::action::TURN {
                Action::Left
            } else if bearing < -0.5 * rpf_sim::action::TURN {
                Action::Right
            } else {
                Action::Forward
            },
        )
    }
}

/// Distance from point `p` to segment `ab`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

impl Policy for ReconstructPolicy {
    fn name(&self) -> String {
        "reconstruct".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "reconstruct", "version": 1, "config": self.config })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        let err = |e: EvalError| PolicyError::new(self.name(), e);
        let ep = ctx.episode;
        let poses = &ep.reference.poses;
        let (Some(first), Some(last)) = (poses.first(), poses.last()) else {
            return Err(PolicyError::new(
                self.name(),
                "episode has no reference poses",
            ));
        };
        let goal = match ep.task {
            Task::Follow => last,
            Task::Home => first,
        };
        let key = map_key(&ctx.scene.content_hash, ep.demo_r, poses);
        let map = self.map_for(key, ctx.demo.renderer, poses).map_err(err)?;
        let free = FreeSpace::build(
            &ctx.scene.meta.id,
            ctx.scene.content_hash,
            ep.demo_r,
            poses,
            self.config.free_radius,
            if self.config.carve_obstacles {
                &map.points
            } else {
                &[]
            },
            (goal.x, goal.y),
        )
        .map_err(err)?;
        Ok(Box::new(ReconstructActor {
            policy: self,
            episode: ep,
            exec_renderer: ctx.exec.renderer,
            map,
            free,
            frame: Frame::for_camera(&self.config.camera),
            predicted: None,
        }))
    }
}

/// One episode of the reconstruction baseline.
struct ReconstructActor<'a> {
    policy: &'a ReconstructPolicy,
    episode: &'a Episode,
    exec_renderer: &'a Renderer,
    map: Arc<PointMap>,
    free: FreeSpace,
    frame: Frame,
    /// The last estimate moved by the actions taken since, and how many
    /// steps ago the estimate was made.
    predicted: Option<(Pose, u32)>,
}

impl ReconstructActor<'_> {
    /// Act from an estimate made `age` steps ago and remember where the
    /// action should lead.
    fn act_from(&mut self, pose: Pose, age: u32) -> Result<Action, PolicyError> {
        let a = self
            .free
            .action(&pose)
            .map_err(|e| PolicyError::new(self.policy.name(), e))?;
        let next = self.free.world.step_nominal(&pose, a).pose;
        self.predicted = Some((next, age + 1));
        Ok(a)
    }
}

impl Actor for ReconstructActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        // Feature extraction only fails on a broken invariant: an error.
        let feats = self
            .policy
            .view_features(self.exec_renderer, &obs.true_pose(), &mut self.frame)
            .map_err(|e| PolicyError::new(self.policy.name(), e))?;
        let mut rng = Stream::derive(RANSAC_STREAM, &[self.episode.seed, obs.t as u64]);
        let prior = self.predicted.map(|(p, _)| p);
        match (
            self.policy
                .localise(&self.map, &feats, prior.as_ref(), &mut rng),
            self.predicted,
        ) {
            (Some(est), _) => self.act_from(est.pose, 0),
            (None, Some((pose, age))) if age <= self.policy.config.coast_steps => {
                self.act_from(pose, age)
            }
            (None, _) => {
                self.predicted = None;
                Ok(Action::Left)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_views_interpolate_between_reference_poses() {
        let poses = [
            Pose::new(0.0, 0.0, 0.0),
            Pose::new(0.4, 0.0, 0.0),
            Pose::new(0.4, 0.0, -std::f64::consts::FRAC_PI_6),
        ];
        let views = map_view_poses(&poses, 5);
        assert_eq!(views.len(), 11);
        assert!((views[1].x - 0.08).abs() < 1e-12 && views[1].theta == 0.0);
        assert!((views[6].theta + std::f64::consts::FRAC_PI_6 / 5.0).abs() < 1e-12);
        assert_eq!(views[5], poses[1]);
        assert_eq!(views[10], poses[2]);
    }

    /// An L-shaped path: 2 m east, turn left, 2 m north.
    fn l_path() -> Vec<Pose> {
        let mut poses: Vec<Pose> = (0..=5)
            .map(|i| Pose::new(0.4 * i as f64, 0.0, 0.0))
            .collect();
        let turn = std::f64::consts::FRAC_PI_6;
        for k in 1..=3 {
            poses.push(Pose::new(2.0, 0.0, k as f64 * turn));
        }
        for i in 1..=5 {
            poses.push(Pose::new(2.0, 0.4 * i as f64, 3.0 * turn));
        }
        poses
    }

    #[test]
    fn free_space_surrounds_the_path_and_leads_to_the_goal() {
        let poses = l_path();
        let goal = poses[poses.len() - 1];
        let free = FreeSpace::build(
            "test",
            ContentHash([0; 32]),
            0.5,
            &poses,
            0.35,
            &[],
            (goal.x, goal.y),
        )
        .unwrap();
        let g = &free.world.grid;
        for p in &poses {
            assert!(g.is_free(p.x, p.y), "{p:?}");
        }
        assert!(g.is_free(1.0, 0.3));
        assert!(!g.is_free(1.0, 0.5));
        assert!(!g.is_free(1.0, 1.0), "the inside of the corner is not free");
        // From the start the plan walks the path: forward, then at the
        // corner a left turn, and it stays in the goal region.
        assert_eq!(free.action(&poses[0]).unwrap(), Action::Forward);
        assert_eq!(free.action(&poses[5]).unwrap(), Action::Left);
        assert_eq!(free.action(&goal).unwrap(), Action::Stay);
        // A pose off the free space heads back to the path.
        assert_eq!(
            free.action(&Pose::new(1.0, -1.0, 0.0)).unwrap(),
            Action::Left
        );
        assert_eq!(
            free.action(&Pose::new(1.0, -1.0, std::f64::consts::FRAC_PI_2))
                .unwrap(),
            Action::Forward
        );
    }

    #[test]
    fn reconstructed_obstacles_are_carved_out() {
        let poses = l_path();
        let goal = poses[poses.len() - 1];
        // A post beside the first leg, 0.2 m north of it, at table height.
        let post: Vec<[f64; 3]> = (0..5).map(|k| [1.0, 0.2, 0.2 * k as f64 + 0.1]).collect();
        let free = FreeSpace::build(
            "test",
            ContentHash([0; 32]),
            0.5,
            &poses,
            0.35,
            &post,
            (goal.x, goal.y),
        )
        .unwrap();
        let g = &free.world.grid;
        assert!(!g.is_free(1.0, 0.2));
        assert!(!g.is_free(1.0, 0.1), "within the robot radius of the post");
        assert!(g.is_free(1.0, -0.2));
        // Points on the floor or above the robot are not obstacles.
        let floor = [[1.0, 0.2, 0.01], [1.0, 0.2, 2.0]];
        let free = FreeSpace::build(
            "test",
            ContentHash([0; 32]),
            0.5,
            &poses,
            0.35,
            &floor,
            (goal.x, goal.y),
        )
        .unwrap();
        assert!(free.world.grid.is_free(1.0, 0.2));
    }
}
