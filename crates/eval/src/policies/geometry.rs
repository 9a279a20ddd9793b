//! Camera geometry of the robot and 3-DoF camera pose estimation.
//!
//! **Camera.** The renderer's pinhole ([`rpf_scenes::Camera`]): eye at
//! `(x, y, eye_height)`, heading `theta`, pitched down by `tilt`, principal
//! point at the image centre, square pixels of focal length `f`. A world
//! point `P` with `d = P - eye` has camera coordinates `X = d . right`,
//! `Y = d . up`, `Z = d . forward` (the renderer's depth) and projects to
//! `(w / 2 + f X / Z, h / 2 - f Y / Z)`; the keypoint at integer pixel
//! `(i, j)` is the ray through `(i + 0.5, j + 0.5)`.
//!
//! **Pose.** Height and tilt are known, so a camera pose is the robot pose
//! `(x, y, theta)`. [`estimate_pose`] registers 2D-3D correspondences:
//!
//! 1. RANSAC over minimal two-point samples. In the robot's level frame a
//!    pixel's ray has a known elevation, so the point's known height gives
//!    its horizontal offset from the robot (range point, the one of the two
//!    whose ray is steeper); the other point's azimuth then fixes the
//!    heading (two solutions of `sin psi = k`) and with it the position.
//!    Each hypothesis is scored by its count of reprojection inliers;
//!    sampling is adaptive (stops once a better hypothesis is unlikely at
//!    99.9 % confidence) and draws from a caller's [`Stream`].
//! 2. Gauss-Newton (analytic Jacobian, small Levenberg damping, `nalgebra`)
//!    on the squared reprojection error of the inliers, then inliers are
//!    recomputed and the refinement repeated.
//!
//! A pose is accepted only with at least `min_inliers` inliers.

use nalgebra::{Matrix3, Vector3};
use rpf_core::{Pose, Stream, wrap_angle};
use rpf_scenes::Camera;
use serde::{Deserialize, Serialize};

/// The projection model of a [`Camera`] in `f64`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Image width (pixels).
    pub width: f64,
    /// Image height (pixels).
    pub height: f64,
    /// Focal length (pixels).
    pub focal: f64,
    /// Eye height (m).
    pub eye_height: f64,
    sin_tilt: f64,
    cos_tilt: f64,
    near: f64,
}

impl Pinhole {
    /// The model of a camera.
    pub fn new(camera: &Camera) -> Pinhole {
        let tilt = f64::from(camera.tilt_deg).to_radians();
        Pinhole {
            width: f64::from(camera.width),
            height: f64::from(camera.height),
            focal: f64::from(camera.focal_px()),
            eye_height: f64::from(camera.eye_height),
            sin_tilt: libm::sin(tilt),
            cos_tilt: libm::cos(tilt),
            near: f64::from(camera.near).max(1e-3),
        }
    }

    /// Camera coordinates `(X, Y, Z)` of world point `p` seen from `pose`.
    #[inline]
    pub fn to_camera(&self, pose: &Pose, p: &[f64; 3]) -> [f64; 3] {
        self.to_camera_sc(pose, libm::sincos(pose.theta), p)
    }

    /// [`Pinhole::to_camera`] with the pose heading's sine and cosine
    /// given.
    #[inline]
    pub fn to_camera_sc(&self, pose: &Pose, (s, c): (f64, f64), p: &[f64; 3]) -> [f64; 3] {
        let (st, ct) = (self.sin_tilt, self.cos_tilt);
        let dx = p[0] - pose.x;
        let dy = p[1] - pose.y;
        let dz = p[2] - self.eye_height;
        let along = dx * c + dy * s;
        [dx * s - dy * c, st * along + ct * dz, ct * along - st * dz]
    }

    /// Image coordinates of world point `p` seen from `pose`; None behind
    /// the near plane.
    #[inline]
    pub fn project(&self, pose: &Pose, p: &[f64; 3]) -> Option<[f64; 2]> {
        self.project_sc(pose, libm::sincos(pose.theta), p)
    }

    /// [`Pinhole::project`] with the heading's sine and cosine given.
    #[inline]
    fn project_sc(&self, pose: &Pose, sc: (f64, f64), p: &[f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = self.to_camera_sc(pose, sc, p);
        (z > self.near).then(|| {
            [
                0.5 * self.width + self.focal * x / z,
                0.5 * self.height - self.focal * y / z,
            ]
        })
    }

    /// The world point at image coordinates `uv` and depth `depth` (along
    /// the optical axis) seen from `pose`.
    pub fn back_project(&self, pose: &Pose, uv: [f64; 2], depth: f64) -> [f64; 3] {
        let a = (uv[0] - 0.5 * self.width) / self.focal;
        let b = -(uv[1] - 0.5 * self.height) / self.focal;
        let [fwd, left, up] = self.ray_robot(a, b);
        let (s, c) = libm::sincos(pose.theta);
        let (fx, ly, uz) = (fwd * depth, left * depth, up * depth);
        [
            pose.x + c * fx - s * ly,
            pose.y + s * fx + c * ly,
            self.eye_height + uz,
        ]
    }

    /// Ray of normalised image coordinates `(a, b)` (`a` right, `b` up) in
    /// the robot's level frame (forward, left, up), scaled so that its
    /// component along the optical axis is 1.
    #[inline]
    fn ray_robot(&self, a: f64, b: f64) -> [f64; 3] {
        let (st, ct) = (self.sin_tilt, self.cos_tilt);
        [b * st + ct, -a, b * ct - st]
    }

    /// Ray of image coordinates `uv` in the robot's level frame.
    pub fn ray(&self, uv: [f64; 2]) -> [f64; 3] {
        let a = (uv[0] - 0.5 * self.width) / self.focal;
        let b = -(uv[1] - 0.5 * self.height) / self.focal;
        self.ray_robot(a, b)
    }

    /// Reprojection residual `(u - u_obs, v - v_obs)` and its Jacobian with
    /// respect to `(x, y, theta)`; None behind the near plane.
    fn residual_jacobian(
        &self,
        pose: &Pose,
        p: &[f64; 3],
        uv: [f64; 2],
    ) -> Option<([f64; 2], [[f64; 3]; 2])> {
        let (s, c) = libm::sincos(pose.theta);
        let (st, ct) = (self.sin_tilt, self.cos_tilt);
        let dx = p[0] - pose.x;
        let dy = p[1] - pose.y;
        let dz = p[2] - self.eye_height;
        let along = dx * c + dy * s;
        let across = -dx * s + dy * c;
        let x = dx * s - dy * c;
        let y = st * along + ct * dz;
        let z = ct * along - st * dz;
        if z <= self.near {
            return None;
        }
        let f = self.focal;
        let u = 0.5 * self.width + f * x / z;
        let v = 0.5 * self.height - f * y / z;
        let dxp = [-s, c, along];
        let dyp = [-st * c, -st * s, st * across];
        let dzp = [-ct * c, -ct * s, ct * across];
        let z2 = z * z;
        let mut j = [[0.0; 3]; 2];
        for k in 0..3 {
            j[0][k] = f * (dxp[k] * z - x * dzp[k]) / z2;
            j[1][k] = -f * (dyp[k] * z - y * dzp[k]) / z2;
        }
        Some(([u - uv[0], v - uv[1]], j))
    }
}

/// A 2D-3D correspondence: image coordinates and a world point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    /// Image coordinates (pixels).
    pub uv: [f64; 2],
    /// World point (m).
    pub point: [f64; 3],
}

/// Parameters of [`estimate_pose`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseConfig {
    /// Most RANSAC samples.
    pub max_iterations: u32,
    /// Reprojection error (pixels) below which a correspondence is an
    /// inlier.
    pub inlier_px: f64,
    /// Fewest inliers of an accepted pose.
    pub min_inliers: usize,
}

impl Default for PoseConfig {
    fn default() -> Self {
        PoseConfig {
            max_iterations: 300,
            inlier_px: 3.0,
            min_inliers: 15,
        }
    }
}

/// An accepted pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEstimate {
    /// Robot pose (x, y, theta).
    pub pose: Pose,
    /// Inlier correspondences.
    pub inliers: usize,
    /// Root mean square reprojection error of the inliers (pixels).
    pub rms_px: f64,
}

/// Up to two poses explaining correspondences `a` and `b` exactly (range
/// from the steeper ray, heading from the other's azimuth).
fn minimal_poses(model: &Pinhole, a: &Correspondence, b: &Correspondence) -> [Option<Pose>; 2] {
    let ra = model.ray(a.uv);
    let rb = model.ray(b.uv);
    let steep = |r: &[f64; 3]| r[2].abs() / (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let (range_c, range_r, az_c, az_r) = if steep(&ra) >= steep(&rb) {
        (a, ra, b, rb)
    } else {
        (b, rb, a, ra)
    };
    let dz = range_c.point[2] - model.eye_height;
    if range_r[2].abs() < 1e-6 {
        return [None, None];
    }
    let lambda = dz / range_r[2];
    if lambda.is_nan() || lambda <= 0.0 {
        return [None, None];
    }
    let q = [lambda * range_r[0], lambda * range_r[1]];
    if q[0] * q[0] + q[1] * q[1] > 30.0 * 30.0 {
        return [None, None];
    }
    let alpha = libm::atan2(az_r[1], az_r[0]);
    let (sa, ca) = libm::sincos(alpha);
    let d = [
        az_c.point[0] - range_c.point[0],
        az_c.point[1] - range_c.point[1],
    ];
    let dn = d[0].hypot(d[1]);
    if dn < 0.05 {
        return [None, None];
    }
    let phi = libm::atan2(d[1], d[0]);
    let cross = q[0] * sa - q[1] * ca;
    let k = -cross / dn;
    if k.abs() > 1.0 {
        return [None, None];
    }
    let psi = libm::asin(k);
    let mut out = [None, None];
    for (slot, psi) in out.iter_mut().zip([psi, std::f64::consts::PI - psi]) {
        let theta = wrap_angle(psi - alpha + phi);
        let (s, c) = libm::sincos(theta);
        // The second point must lie ahead along its ray.
        let rel = [c * d[0] + s * d[1] + q[0], -s * d[0] + c * d[1] + q[1]];
        if rel[0] * ca + rel[1] * sa <= 0.0 {
            continue;
        }
        let x = range_c.point[0] - (c * q[0] - s * q[1]);
        let y = range_c.point[1] - (s * q[0] + c * q[1]);
        *slot = Some(Pose::new(x, y, theta));
    }
    out
}

/// Squared reprojection error of a correspondence from a pose with heading
/// sine and cosine `sc`; infinite behind the camera.
#[inline]
fn error2(model: &Pinhole, pose: &Pose, sc: (f64, f64), c: &Correspondence) -> f64 {
    match model.project_sc(pose, sc, &c.point) {
        Some(p) => {
            let (du, dv) = (p[0] - c.uv[0], p[1] - c.uv[1]);
            du * du + dv * dv
        }
        None => f64::INFINITY,
    }
}

fn inliers(model: &Pinhole, pose: &Pose, corr: &[Correspondence], thr2: f64) -> Vec<usize> {
    let sc = libm::sincos(pose.theta);
    (0..corr.len())
        .filter(|&i| error2(model, pose, sc, &corr[i]) < thr2)
        .collect()
}

/// Gauss-Newton with light damping on the reprojection error of `set`.
fn refine(model: &Pinhole, pose: Pose, corr: &[Correspondence], set: &[usize]) -> Pose {
    let mut pose = pose;
    for _ in 0..10 {
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        for &i in set {
            let c = &corr[i];
            let Some((r, j)) = model.residual_jacobian(&pose, &c.point, c.uv) else {
                continue;
            };
            for row in 0..2 {
                let jr = Vector3::new(j[row][0], j[row][1], j[row][2]);
                h += jr * jr.transpose();
                g += jr * r[row];
            }
        }
        for k in 0..3 {
            h[(k, k)] *= 1.0 + 1e-3;
            h[(k, k)] += 1e-9;
        }
        let Some(delta) = h.lu().solve(&(-g)) else {
            break;
        };
        pose = Pose::new(
            pose.x + delta[0],
            pose.y + delta[1],
            wrap_angle(pose.theta + delta[2]),
        );
        if delta[0].abs() + delta[1].abs() < 1e-6 && delta[2].abs() < 1e-7 {
            break;
        }
    }
    pose
}

/// Estimate the robot pose from 2D-3D correspondences (module docs); None
/// unless at least `config.min_inliers` correspondences agree.
pub fn estimate_pose(
    model: &Pinhole,
    corr: &[Correspondence],
    config: &PoseConfig,
    rng: &mut Stream,
) -> Option<PoseEstimate> {
    let n = corr.len();
    if n < config.min_inliers.max(2) {
        return None;
    }
    let thr2 = config.inlier_px * config.inlier_px;
    let mut best: Option<(usize, Pose)> = None;
    let mut needed = f64::from(config.max_iterations);
    let mut it = 0u32;
    while f64::from(it) < needed && it < config.max_iterations {
        it += 1;
        let i = rng.index(n);
        let mut j = rng.index(n - 1);
        if j >= i {
            j += 1;
        }
        for pose in minimal_poses(model, &corr[i], &corr[j])
            .into_iter()
            .flatten()
        {
            let sc = libm::sincos(pose.theta);
            let count = corr
                .iter()
                .filter(|c| error2(model, &pose, sc, c) < thr2)
                .count();
            if best.is_none_or(|(b, _)| count > b) {
                best = Some((count, pose));
                // Adaptive stop: samples needed for 99.9 % confidence of
                // drawing two inliers at the current inlier ratio.
                let w = count as f64 / n as f64;
                let p2 = (w * w).clamp(1e-9, 1.0 - 1e-12);
                needed = (libm::log(1e-3) / libm::log(1.0 - p2)).ceil().max(20.0);
            }
        }
    }
    let (count, mut pose) = best?;
    if count < 3 {
        return None;
    }
    let mut set = inliers(model, &pose, corr, thr2);
    for _ in 0..3 {
        pose = refine(model, pose, corr, &set);
        let next = inliers(model, &pose, corr, thr2);
        if next == set {
            break;
        }
        set = next;
    }
    if set.len() < config.min_inliers {
        return None;
    }
    let sc = libm::sincos(pose.theta);
    let sum: f64 = set
        .iter()
        .map(|&i| error2(model, &pose, sc, &corr[i]))
        .sum();
    Some(PoseEstimate {
        pose,
        inliers: set.len(),
        rms_px: (sum / set.len() as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera {
            width: 160,
            height: 160,
            ..Camera::default()
        }
    }

    #[test]
    fn projection_matches_the_renderer_axes() {
        let cam = camera();
        let m = Pinhole::new(&cam);
        let pose = Pose::new(1.0, -2.0, 0.7);
        let p = [3.0, -1.0, 0.4];
        let (eye, right, up, fwd) = cam.frame_axes(&pose);
        let d = [
            p[0] - f64::from(eye[0]),
            p[1] - f64::from(eye[1]),
            p[2] - f64::from(eye[2]),
        ];
        let dot =
            |a: [f32; 3]| d[0] * f64::from(a[0]) + d[1] * f64::from(a[1]) + d[2] * f64::from(a[2]);
        let xyz = m.to_camera(&pose, &p);
        assert!((xyz[0] - dot(right)).abs() < 1e-5);
        assert!((xyz[1] - dot(up)).abs() < 1e-5);
        assert!((xyz[2] - dot(fwd)).abs() < 1e-5);
        // Back projection inverts projection.
        let uv = m.project(&pose, &p).unwrap();
        let q = m.back_project(&pose, uv, xyz[2]);
        for k in 0..3 {
            assert!((q[k] - p[k]).abs() < 1e-9, "{q:?} vs {p:?}");
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = Pinhole::new(&camera());
        let pose = Pose::new(0.3, 0.2, -1.1);
        let p = [
            0.3 + 2.0 * libm::cos(-1.0),
            0.2 + 2.0 * libm::sin(-1.0),
            0.5,
        ];
        let uv = [80.0, 80.0];
        let (r0, j) = m.residual_jacobian(&pose, &p, uv).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut q = [pose.x, pose.y, pose.theta];
            q[k] += h;
            let (r1, _) = m
                .residual_jacobian(&Pose::new(q[0], q[1], q[2]), &p, uv)
                .unwrap();
            for row in 0..2 {
                let fd = (r1[row] - r0[row]) / h;
                assert!(
                    (fd - j[row][k]).abs() < 1e-3 * (1.0 + fd.abs()),
                    "{k} {row}: {fd} vs {}",
                    j[row][k]
                );
            }
        }
    }

    #[test]
    fn recovers_a_pose_from_noisy_correspondences_with_outliers() {
        let m = Pinhole::new(&camera());
        let truth = Pose::new(2.0, 1.0, 0.4);
        let mut rng = Stream::derive("pose test", &[0]);
        let mut corr = Vec::new();
        while corr.len() < 120 {
            let uv = [rng.range(16.0, 144.0), rng.range(16.0, 144.0)];
            let depth = rng.range(1.0, 6.0);
            let point = m.back_project(&truth, uv, depth);
            if corr.len() % 2 == 0 {
                // Outlier: a random point.
                let point = [
                    rng.range(-3.0, 6.0),
                    rng.range(-3.0, 6.0),
                    rng.range(0.0, 2.5),
                ];
                corr.push(Correspondence { uv, point });
            } else {
                let noisy = [uv[0] + rng.range(-0.5, 0.5), uv[1] + rng.range(-0.5, 0.5)];
                corr.push(Correspondence { uv: noisy, point });
            }
        }
        let est = estimate_pose(&m, &corr, &PoseConfig::default(), &mut rng).unwrap();
        assert!(est.pose.distance(&truth) < 0.02, "{:?}", est.pose);
        assert!(wrap_angle(est.pose.theta - truth.theta).abs() < 0.01);
        assert!(est.inliers >= 55, "{} inliers", est.inliers);
        assert!(est.rms_px < 1.0);
    }

    #[test]
    fn refuses_pure_outliers() {
        let m = Pinhole::new(&camera());
        let mut rng = Stream::derive("pose test", &[1]);
        let corr: Vec<Correspondence> = (0..80)
            .map(|_| Correspondence {
                uv: [rng.range(16.0, 144.0), rng.range(16.0, 144.0)],
                point: [
                    rng.range(-3.0, 6.0),
                    rng.range(-3.0, 6.0),
                    rng.range(0.0, 2.5),
                ],
            })
            .collect();
        assert!(estimate_pose(&m, &corr, &PoseConfig::default(), &mut rng).is_none());
    }
}
