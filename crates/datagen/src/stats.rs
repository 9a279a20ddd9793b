//! What a dataset's roll-outs did: how often the executed action was a
//! good one (for a DAgger round at beta 0, the learner's accuracy on its
//! own roll-outs), collisions, stops and where the roll-outs ended.

use std::path::Path;

use rpf_shards::{DatasetManifest, shard_path};
use rpf_sim::metrics::SUCCESS_RADIUS;
use serde::{Deserialize, Serialize};

use crate::error::DatagenError;

/// Counts over a dataset's episodes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// Episodes.
    pub episodes: u64,
    /// Homing episodes among them.
    pub homing: u64,
    /// Executed steps.
    pub steps: u64,
    /// Fraction of steps with a good-action label whose executed action
    /// was good.
    pub good_executed: f64,
    /// Fraction of steps whose forward move collided.
    pub collisions: f64,
    /// Stays executed per episode.
    pub stays_per_episode: f64,
    /// Fraction of episodes whose final pose is within the success radius
    /// (0.8 m) of the goal.
    pub ended_near_goal: f64,
}

/// Read every shard of `manifest` under `datasets` (each checked against
/// its content hash) and count.
pub fn dataset_stats(
    manifest: &DatasetManifest,
    datasets: &Path,
) -> Result<DatasetStats, DatagenError> {
    let mut s = DatasetStats::default();
    let (mut labelled, mut good, mut collided, mut stays, mut near) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    for entry in &manifest.shards {
        let dir = datasets.join(entry.dataset_name(&manifest.name));
        let path = shard_path(&dir, &entry.key);
        rpf_core::fsio::read_verified(&path, &entry.file_hash)?;
        for r in rpf_shards::shard::read_all(&path)? {
            s.episodes += 1;
            s.homing += u64::from(r.homing);
            s.steps += r.actions.len() as u64;
            for (&a, &g) in r.actions.iter().zip(&r.good) {
                if g != 0 {
                    labelled += 1;
                    good += u64::from((g >> a) & 1);
                }
            }
            collided += r.collisions.iter().filter(|&&c| c).count() as u64;
            stays += r.actions.iter().filter(|&&a| a == 0).count() as u64;
            if let Some(p) = r.poses.last() {
                let d =
                    (f64::from(p[0]) - r.goal_world[0]).hypot(f64::from(p[1]) - r.goal_world[1]);
                near += u64::from(d <= SUCCESS_RADIUS);
            }
        }
    }
    let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    s.good_executed = ratio(good, labelled);
    s.collisions = ratio(collided, s.steps);
    s.stays_per_episode = ratio(stays, s.episodes);
    s.ended_near_goal = ratio(near, s.episodes);
    Ok(s)
}
