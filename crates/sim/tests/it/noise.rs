//! Statistical tests of the actuation noise model (docs/DESIGN.md section 3).

use rpf_core::{Pose, wrap_angle};
use rpf_sim::noise::{STEP_SIGMA, TURN_SIGMA, trunc_normal_std};
use rpf_sim::{Action, NoiseModel, World, actuation_stream};

use crate::common::room;

const N: usize = 10_000;

fn deg(x: f64) -> f64 {
    x.to_degrees()
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// Translations and heading changes of N actions from the middle of an
/// empty 6 m room, each step with its own stream.
fn sample(world: &World, action: Action, n: f64) -> (Vec<f64>, Vec<f64>) {
    let noise = NoiseModel::new(n).unwrap();
    let start = Pose::new(3.0, 3.0, 0.3);
    let mut dist = Vec::with_capacity(N);
    let mut turn = Vec::with_capacity(N);
    for t in 0..N {
        let mut rng = actuation_stream(42, t as u64);
        let s = world.step(&start, action, &noise, &mut rng);
        assert!(!s.collided);
        dist.push(s.pose.distance(&start));
        turn.push(wrap_angle(s.pose.theta - start.theta));
        // The translation follows the new heading.
        if action == Action::Forward {
            let dir = (s.pose.y - start.y).atan2(s.pose.x - start.x);
            assert!(wrap_angle(dir - s.pose.theta).abs() < 1e-9);
            assert!((s.translation - dist[t]).abs() < 1e-12);
        }
    }
    (dist, turn)
}

#[test]
fn forward_noise_matches_the_truncated_normals() {
    let world = room(6.0, 6.0, &[]);
    let (dist, turn) = sample(&world, Action::Forward, 0.2);
    assert!(
        dist.iter().all(|&d| d > 0.32 && d < 0.48),
        "translation outside (0.32, 0.48)"
    );
    assert!(
        turn.iter().all(|&a| deg(a).abs() < 6.0),
        "heading change outside +-6 deg"
    );
    let (m, s) = mean_std(&dist);
    let s_expected = trunc_normal_std(STEP_SIGMA, 0.08);
    // Standard error of the mean: s / sqrt(N) ~ 0.0004 m.
    assert!((m - 0.40).abs() < 0.0016, "mean translation {m}");
    assert!(
        (s / s_expected - 1.0).abs() < 0.03,
        "std {s} vs {s_expected}"
    );
    let (mt, st) = mean_std(&turn);
    let st_expected = trunc_normal_std(TURN_SIGMA, 0.2 * 30f64.to_radians());
    assert!(deg(mt).abs() < 0.08, "mean turn {} deg", deg(mt));
    assert!(
        (st / st_expected - 1.0).abs() < 0.03,
        "turn std {st} vs {st_expected}"
    );
    // At n = 0.2 the 57.3 deg normal is nearly flat over +-6 deg: close to
    // the uniform's 6 / sqrt(3) = 3.46 deg.
    assert!((deg(st_expected) - 3.46).abs() < 0.02);
}

#[test]
fn rotation_noise_matches_the_truncated_normal() {
    let world = room(6.0, 6.0, &[]);
    for (action, sign) in [(Action::Left, 1.0), (Action::Right, -1.0)] {
        let (dist, turn) = sample(&world, action, 0.2);
        assert!(dist.iter().all(|&d| d == 0.0), "{action} moved the robot");
        assert!(
            turn.iter()
                .all(|&a| (deg(a) * sign) > 24.0 && (deg(a) * sign) < 36.0),
            "{action}: turn outside (24, 36) deg"
        );
        let (m, s) = mean_std(&turn);
        let expected = trunc_normal_std(TURN_SIGMA, 0.2 * 30f64.to_radians());
        assert!(
            (deg(m) - 30.0 * sign).abs() < 0.08,
            "{action}: mean {}",
            deg(m)
        );
        assert!(
            (s / expected - 1.0).abs() < 0.03,
            "{action}: std {s} vs {expected}"
        );
    }
}

#[test]
fn larger_factors_widen_the_noise() {
    let world = room(6.0, 6.0, &[]);
    let (dist, turn) = sample(&world, Action::Forward, 0.5);
    assert!(dist.iter().all(|&d| d > 0.20 && d < 0.60));
    assert!(turn.iter().all(|&a| deg(a).abs() < 15.0));
    let (_, s) = mean_std(&dist);
    let expected = trunc_normal_std(STEP_SIGMA, 0.2);
    assert!((s / expected - 1.0).abs() < 0.03);
}

#[test]
fn zero_noise_is_exact_and_draws_nothing() {
    let world = room(6.0, 6.0, &[]);
    let noise = NoiseModel::new(0.0).unwrap();
    let start = Pose::new(3.0, 3.0, 0.0);
    for action in rpf_sim::Action::ALL {
        let mut rng = actuation_stream(1, 0);
        let before = rng.clone();
        let s = world.step(&start, action, &noise, &mut rng);
        assert_eq!(rng, before, "{action} drew at n = 0");
        assert_eq!(s, world.step_nominal(&start, action));
    }
    let f = world.step_nominal(&start, Action::Forward);
    assert_eq!(f.pose, Pose::new(3.4, 3.0, 0.0));
    let l = world.step_nominal(&start, Action::Left);
    assert_eq!(l.pose.theta, std::f64::consts::PI / 6.0);
    let r = world.step_nominal(&start, Action::Right);
    assert_eq!(r.pose.theta, -std::f64::consts::PI / 6.0);
    let s = world.step_nominal(&start, Action::Stay);
    assert_eq!(s.pose, start);
    assert!(!s.collided && s.translation == 0.0);
}

#[test]
fn stay_draws_nothing_even_with_noise() {
    let world = room(6.0, 6.0, &[]);
    let noise = NoiseModel::new(0.3).unwrap();
    let mut rng = actuation_stream(3, 9);
    let before = rng.clone();
    let start = Pose::new(3.0, 3.0, 1.0);
    assert_eq!(
        world.step(&start, Action::Stay, &noise, &mut rng).pose,
        start
    );
    assert_eq!(rng, before);
}

#[test]
fn blocked_forward_leaves_the_robot_in_place() {
    // Wall at x >= 3.5: the robot's centre may not come within 0.15 m.
    let world = room(6.0, 4.0, &[[3.5, 0.0, 6.0, 4.0]]);
    let start = Pose::new(3.1, 2.0, 0.0);
    let s = world.step_nominal(&start, Action::Forward);
    assert!(s.collided);
    assert_eq!(s.pose, start);
    assert_eq!(s.translation, 0.0);
    // Facing away, the same move succeeds.
    let back = Pose::new(3.1, 2.0, std::f64::consts::PI);
    let s = world.step_nominal(&back, Action::Forward);
    assert!(!s.collided);
    assert!((s.pose.x - 2.7).abs() < 1e-12);
    // A noisy blocked move keeps the heading too (no partial turn).
    let noise = NoiseModel::new(0.2).unwrap();
    let mut rng = actuation_stream(0, 0);
    let s = world.step(&start, Action::Forward, &noise, &mut rng);
    assert!(s.collided && s.pose == start);
}

#[test]
fn steps_replay_from_their_seed() {
    let world = room(6.0, 6.0, &[]);
    let noise = NoiseModel::new(0.2).unwrap();
    let start = Pose::new(3.0, 3.0, 0.0);
    let a = world.step(&start, Action::Forward, &noise, &mut actuation_stream(9, 4));
    let b = world.step(&start, Action::Forward, &noise, &mut actuation_stream(9, 4));
    let c = world.step(&start, Action::Forward, &noise, &mut actuation_stream(9, 5));
    assert_eq!(a, b);
    assert_ne!(a, c);
}
