//! Metrics against hand-computed values.

use rpf_sim::metrics::{median, quantile_sorted};
use rpf_sim::{BootstrapConfig, EpisodeMetrics, aggregate};

fn m(initial: f64, fin: f64, path: f64) -> EpisodeMetrics {
    EpisodeMetrics::from_distances(initial, fin, path, 0).unwrap()
}

#[test]
fn success_radius_has_two_branches() {
    // Short episode: 0.1 * 5 m = 0.5 m < 0.8 m, so the radius is 0.8 m.
    assert!(m(5.0, 0.79, 6.0).success);
    assert!(m(5.0, 0.80, 6.0).success);
    assert!(!m(5.0, 0.81, 6.0).success);
    // Long episode: 0.1 * 12 m = 1.2 m > 0.8 m.
    assert!(m(12.0, 1.19, 13.0).success);
    assert!(m(12.0, 1.2, 13.0).success);
    assert!(!m(12.0, 1.21, 13.0).success);
    // Exactly at the switch: 8 m -> 0.8 m either way.
    assert!(m(8.0, 0.8, 9.0).success);
    assert!(!m(8.0, 0.8001, 9.0).success);
}

#[test]
fn spl_uses_the_longer_of_path_and_shortest_length() {
    // l = 5, p = 6.25: 5 / 6.25 = 0.8.
    let a = m(5.0, 0.2, 6.25);
    assert!((a.spl - 0.8).abs() < 1e-12);
    // p < l (the robot stopped early but within the radius): max(p, l) = l,
    // so SPL = 1, never above.
    let b = m(5.0, 0.5, 4.0);
    assert_eq!(b.spl, 1.0);
    // Failure: 0 whatever the path.
    let c = m(5.0, 3.0, 2.0);
    assert_eq!(c.spl, 0.0);
    assert!(!c.success);
    // Normalised distance.
    assert!((c.normalised_distance - 0.6).abs() < 1e-12);
    assert_eq!(c.path_length, 2.0);
    assert_eq!(c.initial_distance, 5.0);
    assert_eq!(c.final_distance, 3.0);
}

#[test]
fn undefined_metrics_are_errors() {
    assert!(EpisodeMetrics::from_distances(0.0, 0.0, 0.0, 0).is_err());
    assert!(EpisodeMetrics::from_distances(f64::NAN, 0.0, 0.0, 0).is_err());
    assert!(EpisodeMetrics::from_distances(1.0, f64::INFINITY, 0.0, 0).is_err());
    assert!(EpisodeMetrics::from_distances(1.0, 0.5, -1.0, 0).is_err());
    assert!(aggregate(&[], &BootstrapConfig::default()).is_err());
}

#[test]
fn medians_and_quantiles() {
    assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    let xs = [0.0, 1.0, 2.0, 3.0, 4.0];
    assert_eq!(quantile_sorted(&xs, 0.0), 0.0);
    assert_eq!(quantile_sorted(&xs, 1.0), 4.0);
    assert_eq!(quantile_sorted(&xs, 0.5), 2.0);
    assert!((quantile_sorted(&xs, 0.025) - 0.1).abs() < 1e-12);
}

#[test]
fn aggregates_with_seeded_bootstrap_intervals() {
    // 10 episodes with initial distance 10 m, final distances 1 .. 10 m
    // (normalised 0.1 .. 1.0) and paths of 10 or 12.5 m.
    let mut records = Vec::new();
    for i in 0..10 {
        let initial = 10.0;
        let fin = f64::from(i + 1);
        let path = if i % 2 == 0 { 10.0 } else { 12.5 };
        records.push(m(initial, fin, path));
    }
    // Successes: final <= max(0.8, 1.0) = 1.0 -> only i = 0.
    let a = aggregate(&records, &BootstrapConfig::default()).unwrap();
    assert_eq!(a.episodes, 10);
    assert!((a.success.value - 0.1).abs() < 1e-12);
    assert!((a.spl.value - 0.1).abs() < 1e-12);
    assert!((a.median_normalised_distance.value - 0.55).abs() < 1e-12);
    assert!((a.mean_path_length - 11.25).abs() < 1e-12);
    for e in [a.success, a.spl, a.median_normalised_distance] {
        assert!(e.lo <= e.value && e.value <= e.hi, "{e:?}");
        assert!(e.lo.is_finite() && e.hi.is_finite());
    }
    assert!(a.success.lo >= 0.0 && a.success.hi <= 1.0);
    assert!(a.success.hi > a.success.lo);
    // Same seed, same interval; another seed, (almost surely) another.
    let b = aggregate(&records, &BootstrapConfig::default()).unwrap();
    assert_eq!(a, b);
    let c = aggregate(
        &records,
        &BootstrapConfig {
            resamples: 1000,
            seed: 1,
        },
    )
    .unwrap();
    assert_ne!(a.median_normalised_distance, c.median_normalised_distance);
    // All successes with SPL 1: a degenerate interval [1, 1].
    let all: Vec<_> = (0..20).map(|_| m(5.0, 0.1, 5.0)).collect();
    let d = aggregate(&all, &BootstrapConfig::default()).unwrap();
    assert_eq!(
        (d.success.lo, d.success.value, d.success.hi),
        (1.0, 1.0, 1.0)
    );
    assert_eq!((d.spl.lo, d.spl.hi), (1.0, 1.0));
}

#[test]
fn bootstrap_interval_of_a_mean_has_the_expected_width() {
    // 200 episodes, half successes: the 95 % interval of the rate is about
    // 0.5 +- 1.96 * sqrt(0.25 / 200) = 0.5 +- 0.069.
    let records: Vec<_> = (0..200)
        .map(|i| {
            if i % 2 == 0 {
                m(5.0, 0.1, 5.0)
            } else {
                m(5.0, 3.0, 5.0)
            }
        })
        .collect();
    let a = aggregate(&records, &BootstrapConfig::default()).unwrap();
    let half = 0.5 * (a.success.hi - a.success.lo);
    assert!((half - 0.069).abs() < 0.012, "half-width {half}");
}
