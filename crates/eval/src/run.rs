//! Replaying a manifest with a policy: closed-loop episodes in parallel,
//! per-episode records and per-setting aggregates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use rpf_core::{ContentHash, Pose};
use rpf_scenes::{Camera, Frame, Renderer, Scene};
use rpf_sim::episode::Episode;
use rpf_sim::geodesic::GeodesicField;
use rpf_sim::metrics::{Aggregate, BootstrapConfig, EpisodeMetrics, aggregate};
use rpf_sim::policy::{EpisodeContext, Memory, Policy, WorldView, run_policy};
use rpf_sim::world::World;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::manifest::{EvalManifest, Setting};

/// Results file format version.
pub const RESULTS_FORMAT: u32 = 1;

/// The record of one episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Index of the episode in the manifest.
    pub index: usize,
    /// Index of its setting.
    pub setting: usize,
    /// Scene id.
    pub scene: String,
    /// Metrics.
    pub metrics: EpisodeMetrics,
    /// Executed actions.
    pub actions: Vec<u8>,
    /// Poses visited: the start, then one per step.
    pub poses: Vec<[f64; 3]>,
    /// Fraction of the steps whose executed action the expert calls good
    /// at the true pose it was taken from: the policy's accuracy on its own
    /// roll-out (what training's closed-loop validation reports). Not
    /// written to results files, so their bytes are what they were.
    #[serde(skip)]
    pub good_actions: f64,
}

/// Aggregate of one setting (None where the policy does not support the
/// setting's task, e.g. visual servoing for homing).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettingResult {
    /// The setting.
    pub setting: Setting,
    /// Aggregate over its episodes.
    pub aggregate: Option<Aggregate>,
}

/// Identity of a policy in results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyId {
    /// Name.
    pub name: String,
    /// Parameters and checkpoint hash.
    pub key: serde_json::Value,
}

/// What a manifest replay produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalResults {
    /// Format version.
    pub format: u32,
    /// Manifest name.
    pub manifest: String,
    /// Manifest hash.
    pub manifest_hash: ContentHash,
    /// The policy.
    pub policy: PolicyId,
    /// Key of these results: blake3 of (manifest hash, policy name, policy key).
    pub key: ContentHash,
    /// Bootstrap settings of the intervals.
    pub bootstrap: BootstrapConfig,
    /// Per setting.
    pub settings: Vec<SettingResult>,
}

/// Key of the results of a policy on a manifest.
pub fn results_key(
    manifest_hash: &ContentHash,
    policy: &dyn Policy,
) -> Result<ContentHash, EvalError> {
    Ok(rpf_core::canonical_hash(
        "rpf eval results v1",
        &(manifest_hash, policy.name(), policy.key()),
    )?)
}

fn rkey(r: f64) -> u32 {
    (r * 1000.0).round() as u32
}

/// Worlds and renderers of the variants a manifest uses.
#[derive(Debug)]
struct Worlds<'s> {
    scenes: &'s BTreeMap<String, Scene>,
    worlds: BTreeMap<(String, u32), (World, Renderer)>,
}

impl<'s> Worlds<'s> {
    fn build(m: &EvalManifest, scenes: &'s BTreeMap<String, Scene>) -> Result<Self, EvalError> {
        let mut need: Vec<(String, u32, f64)> = Vec::new();
        for e in &m.episodes {
            for r in [e.episode.demo_r, e.episode.exec_r] {
                let k = (e.episode.scene_id.clone(), rkey(r), r);
                if !need.iter().any(|n| n.0 == k.0 && n.1 == k.1) {
                    need.push(k);
                }
            }
        }
        need.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        let built: Vec<((String, u32), (World, Renderer))> = need
            .par_iter()
            .map(|(id, k, r)| {
                let s = scenes.get(id).ok_or_else(|| EvalError::MissingWorld {
                    scene: id.clone(),
                    r: *r,
                })?;
                Ok((
                    (id.clone(), *k),
                    (World::build(s, *r), Renderer::new(s, &s.variant(*r))),
                ))
            })
            .collect::<Result<_, EvalError>>()?;
        Ok(Self {
            scenes,
            worlds: built.into_iter().collect(),
        })
    }

    fn get(&self, scene: &str, r: f64) -> Result<&(World, Renderer), EvalError> {
        self.worlds
            .get(&(scene.to_string(), rkey(r)))
            .ok_or_else(|| EvalError::MissingWorld {
                scene: scene.to_string(),
                r,
            })
    }
}

/// Run one episode closed-loop.
fn run_one(
    index: usize,
    setting: usize,
    ep: &Episode,
    worlds: &Worlds<'_>,
    camera: &Camera,
    policy: &dyn Policy,
) -> Result<EpisodeResult, EvalError> {
    let scene = worlds
        .scenes
        .get(&ep.scene_id)
        .ok_or_else(|| EvalError::MissingWorld {
            scene: ep.scene_id.clone(),
            r: ep.exec_r,
        })?;
    let (demo_world, demo_renderer) = worlds.get(&ep.scene_id, ep.demo_r)?;
    let (exec_world, exec_renderer) = worlds.get(&ep.scene_id, ep.exec_r)?;
    let goal = (ep.goal.x, ep.goal.y);
    let exec_field = exec_world.cost_field(goal)?;
    let mut frame = Frame::for_camera(camera);
    let memory = Memory::render(ep, demo_renderer, camera, &mut frame);
    let ctx = EpisodeContext {
        episode: ep,
        scene,
        demo: WorldView {
            world: demo_world,
            renderer: demo_renderer,
        },
        exec: WorldView {
            world: exec_world,
            renderer: exec_renderer,
        },
        exec_field: &exec_field,
        camera,
        memory: &memory,
    };
    let mut actor = policy
        .begin(&ctx)
        .map_err(|e| EvalError::run(index, ep, e))?;
    let rollout =
        run_policy(&ctx, actor.as_mut(), &mut frame).map_err(|e| EvalError::run(index, ep, e))?;
    let metrics = EpisodeMetrics::of_rollout_to(
        exec_world,
        goal,
        &ep.start,
        &rollout,
        &mut GeodesicField::default(),
    )?;
    let expert = exec_world.expert(&exec_field)?;
    let good = rollout
        .actions
        .iter()
        .zip(&rollout.poses)
        .filter(|(a, p)| expert.good_actions(p).contains(**a))
        .count();
    Ok(EpisodeResult {
        index,
        setting,
        scene: ep.scene_id.clone(),
        metrics,
        actions: rollout.actions.iter().map(|a| a.code()).collect(),
        poses: rollout.poses.iter().map(|p| [p.x, p.y, p.theta]).collect(),
        good_actions: good as f64 / rollout.actions.len().max(1) as f64,
    })
}

/// Replay every episode of a manifest that the policy supports, in
/// parallel; results are in manifest order and do not depend on the
/// number of threads. `progress` is called once per finished episode.
pub fn evaluate(
    m: &EvalManifest,
    scenes: &BTreeMap<String, Scene>,
    policy: &dyn Policy,
    bootstrap: &BootstrapConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<(EvalResults, Vec<EpisodeResult>), EvalError> {
    let worlds = Worlds::build(m, scenes)?;
    let todo: Vec<usize> = (0..m.episodes.len())
        .filter(|&i| policy.supports(&m.episodes[i].episode))
        .collect();
    let episodes: Vec<EpisodeResult> = todo
        .par_iter()
        .map(|&i| {
            let e = &m.episodes[i];
            let r = run_one(i, e.setting, &e.episode, &worlds, &m.camera, policy);
            progress();
            r
        })
        .collect::<Result<_, _>>()?;
    let manifest_hash = m.hash();
    let mut settings = Vec::new();
    for (si, s) in m.settings.iter().enumerate() {
        let recs: Vec<EpisodeMetrics> = episodes
            .iter()
            .filter(|e| e.setting == si)
            .map(|e| e.metrics)
            .collect();
        let aggregate = if recs.is_empty() {
            None
        } else {
            Some(aggregate(&recs, bootstrap)?)
        };
        settings.push(SettingResult {
            setting: s.clone(),
            aggregate,
        });
    }
    let results = EvalResults {
        format: RESULTS_FORMAT,
        manifest: m.name.clone(),
        manifest_hash,
        policy: PolicyId {
            name: policy.name(),
            key: policy.key(),
        },
        key: results_key(&manifest_hash, policy)?,
        bootstrap: *bootstrap,
        settings,
    };
    Ok((results, episodes))
}

/// Paths of a results file and its per-episode JSONL under `dir`:
/// `<dir>/<manifest>/<policy>-<key prefix>.json` and `.episodes.jsonl`.
pub fn results_paths(dir: &Path, r: &EvalResults) -> (PathBuf, PathBuf) {
    paths(dir, &r.manifest, &r.policy.name, &r.key)
}

fn paths(dir: &Path, manifest: &str, policy: &str, key: &ContentHash) -> (PathBuf, PathBuf) {
    let stem = format!("{policy}-{}", key.short(12));
    let d = dir.join(manifest);
    (
        d.join(format!("{stem}.json")),
        d.join(format!("{stem}.episodes.jsonl")),
    )
}

/// The results of `policy` on `m` with these bootstrap settings if they
/// exist under `dir` complete (same key, same intervals, one record per
/// supported episode): what `rpf eval run` skips.
pub fn existing_results(
    dir: &Path,
    m: &EvalManifest,
    policy: &dyn Policy,
    bootstrap: &BootstrapConfig,
) -> Result<Option<PathBuf>, EvalError> {
    let key = results_key(&m.hash(), policy)?;
    let (json, jsonl) = paths(dir, &m.name, &policy.name(), &key);
    let (Ok(r), Ok(e)) = (read_results(&json), read_episodes(&jsonl)) else {
        return Ok(None);
    };
    let complete = r.key == key && r.bootstrap == *bootstrap && e.len() == supported(m, policy);
    Ok(complete.then_some(json))
}

/// Episodes of `m` that `policy` supports.
pub fn supported(m: &EvalManifest, policy: &dyn Policy) -> usize {
    m.episodes
        .iter()
        .filter(|e| policy.supports(&e.episode))
        .count()
}

/// Write results (pretty JSON) and episodes (one JSON object per line),
/// atomically. Returns the two paths.
pub fn write_results(
    dir: &Path,
    r: &EvalResults,
    episodes: &[EpisodeResult],
) -> Result<(PathBuf, PathBuf), EvalError> {
    let (json, jsonl) = results_paths(dir, r);
    // Plain data with string keys: serialising cannot fail.
    let mut body = serde_json::to_vec_pretty(r).expect("results serialise to JSON");
    body.push(b'\n');
    rpf_core::fsio::atomic_write(&json, &body)?;
    let mut lines = Vec::new();
    for e in episodes {
        lines.extend(serde_json::to_vec(e).expect("episode results serialise to JSON"));
        lines.push(b'\n');
    }
    rpf_core::fsio::atomic_write(&jsonl, &lines)?;
    Ok((json, jsonl))
}

/// Read a results file.
pub fn read_results(path: &Path) -> Result<EvalResults, EvalError> {
    let bytes = rpf_core::fsio::read(path)?;
    serde_json::from_slice(&bytes).map_err(|e| EvalError::Invalid {
        what: "results file",
        message: e.to_string(),
        path: path.to_path_buf(),
    })
}

/// Read a per-episode JSONL file.
pub fn read_episodes(path: &Path) -> Result<Vec<EpisodeResult>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(rpf_core::fsio::io_error("reading", path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| EvalError::Invalid {
                what: "episode results",
                message: format!("line {}: {e}", i + 1),
                path: path.to_path_buf(),
            })
        })
        .collect()
}

/// Several noisy roll-outs of one manifest episode by a policy (noise
/// seeds derived from the episode's, `k = 0..n`), for trajectory pictures.
/// Returns the world poses of each roll-out.
pub fn noisy_rollouts(
    m: &EvalManifest,
    scenes: &BTreeMap<String, Scene>,
    index: usize,
    policy: &dyn Policy,
    n: usize,
) -> Result<Vec<Vec<Pose>>, EvalError> {
    let e = m.episode(index)?;
    let one = EvalManifest {
        episodes: vec![e.clone()],
        ..m.clone()
    };
    let worlds = Worlds::build(&one, scenes)?;
    (0..n)
        .into_par_iter()
        .map(|k| {
            let mut ep = e.episode.clone();
            ep.noise_seed =
                rpf_core::Stream::derive("rpf-eval rollouts v1", &[e.episode.noise_seed, k as u64])
                    .next_u64();
            let r = run_one(index, e.setting, &ep, &worlds, &m.camera, policy)?;
            Ok(r.poses
                .iter()
                .map(|p| Pose::new(p[0], p[1], p[2]))
                .collect())
        })
        .collect()
}
