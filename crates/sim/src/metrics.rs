//! Per-episode metrics and their aggregation with bootstrap intervals.
//!
//! Per episode (docs/DESIGN.md section 4), with geodesic distances in the execution
//! world ([`crate::geodesic`]):
//!
//! - l = geodesic distance from the start to the goal (also the initial
//!   distance), p = distance actually travelled;
//! - success: final geodesic distance <= max(0.8 m, 0.1 l) (two forward
//!   steps, or a tenth of the initial distance if that is larger);
//! - SPL = success * l / max(p, l);
//! - normalised distance = final distance / l;
//! - path length p and the number of collisions.
//!
//! Over a set: mean success, mean SPL and median normalised distance, each
//! with a 95 % percentile-bootstrap interval: [`BootstrapConfig::resamples`]
//! (default 1000) resamples of the episodes with replacement drawn from
//! `Stream::derive("rpf-sim bootstrap v1", [seed])` (default seed 0); the
//! statistic of each resample is sorted and the interval is its 2.5 % and
//! 97.5 % quantiles (linear interpolation between order statistics). The
//! same records, resamples and seed always give the same interval.

use rpf_core::{Pose, Stream};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::geodesic::GeodesicField;
use crate::rollout::Rollout;
use crate::world::World;

/// Success radius floor: two forward steps (m).
pub const SUCCESS_RADIUS: f64 = 0.8;

/// Success radius as a fraction of the initial distance.
pub const SUCCESS_FRACTION: f64 = 0.1;

/// Label of the bootstrap streams.
pub const BOOTSTRAP_STREAM: &str = "rpf-sim bootstrap v1";

/// The metrics of one episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Reached within the success radius.
    pub success: bool,
    /// Success weighted by (normalised inverse) path length.
    pub spl: f64,
    /// Geodesic distance start -> goal (m), l.
    pub initial_distance: f64,
    /// Geodesic distance final pose -> goal (m).
    pub final_distance: f64,
    /// final / initial.
    pub normalised_distance: f64,
    /// Distance travelled (m), p.
    pub path_length: f64,
    /// Blocked forward moves.
    pub collisions: u32,
}

impl EpisodeMetrics {
    /// Metrics from distances. Fails unless the distances are finite, the
    /// initial one positive and the path length non-negative.
    pub fn from_distances(
        initial_distance: f64,
        final_distance: f64,
        path_length: f64,
        collisions: u32,
    ) -> Result<EpisodeMetrics, SimError> {
        let bad = |message: String| SimError::Metric {
            message,
            scene: String::new(),
        };
        if !(initial_distance.is_finite() && initial_distance > 0.0) {
            return Err(bad(format!(
                "initial distance {initial_distance} must be finite and positive"
            )));
        }
        if !(final_distance.is_finite() && final_distance >= 0.0) {
            return Err(bad(format!(
                "final distance {final_distance} must be finite"
            )));
        }
        if !(path_length.is_finite() && path_length >= 0.0) {
            return Err(bad(format!("path length {path_length} must be finite")));
        }
        let radius = SUCCESS_RADIUS.max(SUCCESS_FRACTION * initial_distance);
        let success = final_distance <= radius;
        let spl = if success {
            initial_distance / path_length.max(initial_distance)
        } else {
            0.0
        };
        Ok(EpisodeMetrics {
            success,
            spl,
            initial_distance,
            final_distance,
            normalised_distance: final_distance / initial_distance,
            path_length,
            collisions,
        })
    }

    /// Metrics of a rollout from `start`, with the execution world's
    /// geodesic field of the episode's goal. Fails (naming the scene) if a
    /// distance is undefined: a pose that is not navigable or cannot reach
    /// the goal.
    pub fn of_rollout(
        world: &World,
        geodesic: &GeodesicField,
        start: &Pose,
        rollout: &Rollout,
    ) -> Result<EpisodeMetrics, SimError> {
        let end = rollout.final_pose();
        let l = geodesic.distance(world, start.x, start.y);
        let d = geodesic.distance(world, end.x, end.y);
        Self::of_distances(world, geodesic.goal(), [(start, l), (&end, d)], rollout)
    }

    /// [`EpisodeMetrics::of_rollout`] without a full geodesic field: the two
    /// distances from [`World::geodesic_distances`] (the same values, the
    /// search stopped once they are known). `scratch` is its buffer.
    pub fn of_rollout_to(
        world: &World,
        goal: (f64, f64),
        start: &Pose,
        rollout: &Rollout,
        scratch: &mut GeodesicField,
    ) -> Result<EpisodeMetrics, SimError> {
        let end = rollout.final_pose();
        let ds = world.geodesic_distances(goal, &[(start.x, start.y), (end.x, end.y)], scratch)?;
        Self::of_distances(world, goal, [(start, ds[0]), (&end, ds[1])], rollout)
    }

    fn of_distances(
        world: &World,
        goal: (f64, f64),
        [(start, l), (end, d)]: [(&Pose, Option<f64>); 2],
        rollout: &Rollout,
    ) -> Result<EpisodeMetrics, SimError> {
        let known = |p: &Pose, v: Option<f64>| {
            v.ok_or_else(|| SimError::Unreachable {
                x: p.x,
                y: p.y,
                gx: goal.0,
                gy: goal.1,
                scene: world.scene_id.clone(),
                r: world.r,
            })
        };
        let l = known(start, l)?;
        let d = known(end, d)?;
        EpisodeMetrics::from_distances(l, d, rollout.path_length, rollout.collision_count())
            .map_err(|e| match e {
                SimError::Metric { message, .. } => SimError::Metric {
                    message,
                    scene: world.scene_id.clone(),
                },
                e => e,
            })
    }
}

/// Bootstrap settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BootstrapConfig {
    /// Number of resamples.
    pub resamples: u32,
    /// Seed of the resampling stream.
    pub seed: u64,
}

impl Default for BootstrapConfig {
    fn default() -> Self {
        BootstrapConfig {
            resamples: 1000,
            seed: 0,
        }
    }
}

/// A statistic with its 95 % bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The statistic on the full set.
    pub value: f64,
    /// 2.5 % bootstrap quantile.
    pub lo: f64,
    /// 97.5 % bootstrap quantile.
    pub hi: f64,
}

/// Metrics over a set of episodes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Number of episodes.
    pub episodes: usize,
    /// Success rate.
    pub success: Estimate,
    /// Mean SPL.
    pub spl: Estimate,
    /// Median normalised final distance.
    pub median_normalised_distance: Estimate,
    /// Mean path length (m).
    pub mean_path_length: f64,
    /// Mean number of collisions.
    pub mean_collisions: f64,
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Median (mean of the two middle values for an even count); `xs` is
/// sorted in place.
pub fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Quantile q of sorted values, linear interpolation between order
/// statistics (position q (n - 1)).
pub fn quantile_sorted(xs: &[f64], q: f64) -> f64 {
    let pos = q * (xs.len() - 1) as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    if i + 1 < xs.len() {
        xs[i] + f * (xs[i + 1] - xs[i])
    } else {
        xs[i]
    }
}

fn bootstrap(
    values: &[f64],
    statistic: impl Fn(&mut [f64]) -> f64,
    config: &BootstrapConfig,
    label: u64,
) -> Estimate {
    let mut full = values.to_vec();
    let value = statistic(&mut full);
    let mut rng = Stream::derive(BOOTSTRAP_STREAM, &[config.seed, label]);
    let n = values.len();
    let mut sample = vec![0.0; n];
    let mut stats = Vec::with_capacity(config.resamples as usize);
    for _ in 0..config.resamples {
        for s in sample.iter_mut() {
            *s = values[rng.index(n)];
        }
        stats.push(statistic(&mut sample));
    }
    if stats.is_empty() {
        return Estimate {
            value,
            lo: value,
            hi: value,
        };
    }
    stats.sort_by(f64::total_cmp);
    Estimate {
        value,
        lo: quantile_sorted(&stats, 0.025),
        hi: quantile_sorted(&stats, 0.975),
    }
}

/// Aggregate per-episode metrics. Each statistic has its own resampling
/// stream (`[seed, 0]` success, `[seed, 1]` SPL, `[seed, 2]` median
/// normalised distance). Fails on an empty set.
pub fn aggregate(
    records: &[EpisodeMetrics],
    config: &BootstrapConfig,
) -> Result<Aggregate, SimError> {
    if records.is_empty() {
        return Err(SimError::Metric {
            message: "no episodes to aggregate".into(),
            scene: String::new(),
        });
    }
    let success: Vec<f64> = records
        .iter()
        .map(|m| f64::from(u8::from(m.success)))
        .collect();
    let spl: Vec<f64> = records.iter().map(|m| m.spl).collect();
    let nd: Vec<f64> = records.iter().map(|m| m.normalised_distance).collect();
    let path: Vec<f64> = records.iter().map(|m| m.path_length).collect();
    let coll: Vec<f64> = records.iter().map(|m| f64::from(m.collisions)).collect();
    Ok(Aggregate {
        episodes: records.len(),
        success: bootstrap(&success, |x| mean(x), config, 0),
        spl: bootstrap(&spl, |x| mean(x), config, 1),
        median_normalised_distance: bootstrap(&nd, median, config, 2),
        mean_path_length: mean(&path),
        mean_collisions: mean(&coll),
    })
}
