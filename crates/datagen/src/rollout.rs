//! One episode: sample it, render its reference, roll the behaviour policy
//! out in the execution world and label every visited pose with the expert.

use std::collections::BTreeMap;

use rpf_core::Stream;
use rpf_scenes::{Frame, Renderer, Scene};
use rpf_shards::EpisodeRecord;
use rpf_sim::SimError;
use rpf_sim::episode::{ClearanceBucket, Episode, EpisodeConfig, Sampler, Task};
use rpf_sim::policy::{EpisodeContext, Memory, WorldView, pose_f32, run_policy};
use rpf_sim::world::World;

use crate::config::DatagenConfig;
use crate::error::DatagenError;
use crate::policy::{Behaviour, BehaviourActor};

/// Label of the stream from which an episode's choices derive.
pub const EPISODE_STREAM: &str = "rpf-datagen episode v1";
/// Label of the per-episode behaviour stream (random actions, mixing).
pub const BEHAVIOUR_STREAM: &str = "rpf-datagen behaviour v1";

/// Key of a world variant in maps (r in thousandths).
fn r_key(r: f64) -> u32 {
    (r * 1000.0).round() as u32
}

/// The worlds and renderers of one house, for every variant a config uses.
#[derive(Debug)]
pub struct HouseWorlds {
    /// The scene.
    pub scene: Scene,
    worlds: BTreeMap<u32, World>,
    renderers: BTreeMap<u32, Renderer>,
}

impl HouseWorlds {
    /// Build the worlds of variants `rs` (the demonstration variant is
    /// always included).
    pub fn new(scene: Scene, rs: &[f64]) -> Self {
        let mut all: Vec<f64> = rs.to_vec();
        all.push(rpf_sim::episode::DEMO_R);
        let mut worlds = BTreeMap::new();
        let mut renderers = BTreeMap::new();
        for r in all {
            let k = r_key(r);
            if worlds.contains_key(&k) {
                continue;
            }
            worlds.insert(k, World::build(&scene, r));
            renderers.insert(k, Renderer::new(&scene, &scene.variant(r)));
        }
        Self {
            scene,
            worlds,
            renderers,
        }
    }

    /// The world of variant r.
    pub fn world(&self, r: f64) -> Option<&World> {
        self.worlds.get(&r_key(r))
    }

    /// The renderer of variant r.
    pub fn renderer(&self, r: f64) -> Option<&Renderer> {
        self.renderers.get(&r_key(r))
    }
}

/// What an episode will be, drawn from its stream before sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodePlan {
    /// Following or homing.
    pub task: Task,
    /// Clearance bucket.
    pub bucket: ClearanceBucket,
    /// Execution world variant.
    pub exec_r: f64,
    /// Seed for the episode sampler (and its noise).
    pub seed: u64,
    /// Reference length J.
    pub j: u32,
    /// Actuation noise factor.
    pub noise: f64,
}

/// Draw the plan of episode `episode` of shard `shard`.
pub fn plan_episode(cfg: &DatagenConfig, shard: u32, episode: u32) -> EpisodePlan {
    let mut rng = Stream::derive(
        EPISODE_STREAM,
        &[cfg.seed, u64::from(shard), u64::from(episode)],
    );
    let e = &cfg.episodes;
    let task = if rng.bernoulli(e.homing) {
        Task::Home
    } else {
        Task::Follow
    };
    let bucket = e.buckets[rng.index(e.buckets.len())];
    let exec_r = if rng.bernoulli(e.world_change) {
        e.exec_rs[rng.index(e.exec_rs.len())]
    } else {
        rpf_sim::episode::DEMO_R
    };
    let seed = rng.next_u64();
    // Drawn last (J, then the noise) and only from a list, so that the
    // plans of a single-value config are those of every dataset made
    // before lists.
    let j = e.j.draw(&mut rng);
    let noise = e.noise.draw(&mut rng);
    EpisodePlan {
        task,
        bucket,
        exec_r,
        seed,
        j,
        noise,
    }
}

/// Samplers of one house keyed by (task, bucket, exec r, J, noise bits);
/// each holds its own search buffers, so one cache per worker thread.
#[derive(Debug, Default)]
pub struct SamplerCache<'a> {
    samplers: BTreeMap<(u8, u8, u32, u32, u64), Sampler<'a>>,
}

/// The record of one episode's memory (reference and path fields) and
/// identity; roll-out fields are left empty.
fn memory_record(ep: &Episode, memory: Memory) -> EpisodeRecord {
    EpisodeRecord {
        episode: 0,
        scene_id: ep.scene_id.clone(),
        scene_hash: ep.scene_hash.to_hex(),
        task: ep.task.as_str().to_string(),
        seed: ep.seed,
        noise: ep.noise as f32,
        demo_r: ep.demo_r as f32,
        exec_r: ep.exec_r as f32,
        bucket: ep.bucket as u8,
        height: memory.size.height as u16,
        width: memory.size.width as u16,
        ref_actions: memory.ref_actions,
        ref_poses: memory.ref_poses,
        ref_images: memory.ref_images,
        path_actions: memory.path_actions,
        path_poses: memory.path_poses,
        homing: memory.homing,
        walk_start: memory.walk_start,
        start_world: [ep.start.x, ep.start.y, ep.start.theta],
        goal_world: [ep.goal.x, ep.goal.y, ep.goal.theta],
        obs_images: Vec::new(),
        actions: Vec::new(),
        good: Vec::new(),
        poses: Vec::new(),
        collisions: Vec::new(),
    }
}

/// Make one episode record: sample, render the reference, roll the
/// behaviour policy out through the policy layer's closed loop, labelling
/// every visited pose.
pub fn make_episode<'a>(
    house: &'a HouseWorlds,
    cache: &mut SamplerCache<'a>,
    cfg: &DatagenConfig,
    behaviour: &Behaviour<'_>,
    shard: u32,
    index: u32,
    frame: &mut Frame,
) -> Result<EpisodeRecord, DatagenError> {
    let plan = plan_episode(cfg, shard, index);
    let scene_err = |message: String| DatagenError::Episode {
        scene: house.scene.meta.id.clone(),
        shard,
        index,
        message,
    };
    let demo_r = rpf_sim::episode::DEMO_R;
    let view = |r: f64| -> Result<WorldView<'a>, DatagenError> {
        match (house.world(r), house.renderer(r)) {
            (Some(world), Some(renderer)) => Ok(WorldView { world, renderer }),
            _ => Err(scene_err(format!("no world for r = {r}"))),
        }
    };
    let (demo, exec) = (view(demo_r)?, view(plan.exec_r)?);
    let key = (
        plan.task as u8,
        plan.bucket as u8,
        r_key(plan.exec_r),
        plan.j,
        plan.noise.to_bits(),
    );
    let sampler = match cache.samplers.entry(key) {
        std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
        std::collections::btree_map::Entry::Vacant(v) => {
            let ec = EpisodeConfig {
                task: plan.task,
                j: plan.j,
                t: cfg.steps(plan.j),
                bucket: plan.bucket,
                demo_r,
                exec_r: plan.exec_r,
                noise: plan.noise,
            };
            v.insert(
                Sampler::new(demo.world, exec.world, ec).map_err(|e| scene_err(e.to_string()))?,
            )
        }
    };
    let ep = sample_episode(sampler, plan.seed).map_err(|e| scene_err(e.to_string()))?;
    let exec_field = sampler.exec_field();
    let memory = Memory::render(&ep, demo.renderer, &cfg.camera, frame);
    let (rollout, obs_images, good) = {
        let ctx = EpisodeContext {
            episode: &ep,
            scene: &house.scene,
            demo,
            exec,
            exec_field,
            camera: &cfg.camera,
            memory: &memory,
        };
        let learned = behaviour
            .learned
            .map(|l| l.begin(&ctx))
            .transpose()
            .map_err(|e| scene_err(e.to_string()))?;
        let mut actor = BehaviourActor {
            expert: exec
                .world
                .expert(exec_field)
                .map_err(|e| scene_err(e.to_string()))?,
            learned,
            beta: behaviour.beta,
            random_action_rate: behaviour.random_action_rate,
            stay: cfg
                .episodes
                .stay_radius
                .map(|r| ((ep.goal.x, ep.goal.y), r)),
            rng: Stream::derive(BEHAVIOUR_STREAM, &[ep.seed]),
            obs_images: Vec::with_capacity(cfg.camera.size().rgb_len() * ep.t as usize),
            good: Vec::with_capacity(ep.t as usize),
        };
        let rollout = run_policy(&ctx, &mut actor, frame).map_err(|e| scene_err(e.to_string()))?;
        (rollout, actor.obs_images, actor.good)
    };
    let mut rec = memory_record(&ep, memory);
    rec.episode = u64::from(shard) * u64::from(cfg.episodes_per_shard) + u64::from(index);
    rec.obs_images = obs_images;
    rec.good = good;
    rec.actions = rollout.actions.iter().map(|a| a.code()).collect();
    rec.collisions = rollout.collisions;
    rec.poses = rollout.poses.iter().map(pose_f32).collect();
    Ok(rec)
}

/// Fresh seeds an episode is sampled from after its own seed found none.
const RETRIES: u64 = 16;

/// The episode of `seed`; where sampling from it finds none (a small home
/// that holds few paths of J actions with the bucket's clearance), the
/// first that one of [`RETRIES`] seeds derived from it gives (the episode
/// records the seed it came from). An episode found from its own seed is
/// the same as without the retries, so every dataset that sampled without
/// a failure keeps its bytes.
fn sample_episode(sampler: &mut Sampler<'_>, seed: u64) -> Result<Episode, SimError> {
    let mut failure = match sampler.sample(seed) {
        Ok((ep, _)) => return Ok(ep),
        Err(e @ SimError::SamplingFailed { .. }) => e,
        Err(e) => return Err(e),
    };
    for attempt in 0..RETRIES {
        let retry = Stream::derive("rpf-datagen episode retry v1", &[seed, attempt]).next_u64();
        match sampler.sample(retry) {
            Ok((ep, _)) => return Ok(ep),
            Err(e @ SimError::SamplingFailed { .. }) => failure = e,
            Err(e) => return Err(e),
        }
    }
    Err(failure)
}
