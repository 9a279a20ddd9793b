//! One episode: sample it, render its reference, roll the behaviour policy
//! out in the execution world and label every visited pose with the expert.

use std::collections::BTreeMap;

use rpf_core::{Pose, Stream};
use rpf_scenes::{Camera, Frame, Renderer, Scene};
use rpf_sim::action::Action;
use rpf_sim::episode::{ClearanceBucket, Episode, EpisodeConfig, Sampler, Task};
use rpf_sim::rollout::Simulator;
use rpf_sim::world::World;

use crate::config::DatagenConfig;
use crate::error::DatagenError;
use crate::policy::{Behaviour, StepInput, pick};
use crate::shard::EpisodeRecord;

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
    EpisodePlan {
        task,
        bucket,
        exec_r,
        seed: rng.next_u64(),
    }
}

/// Samplers of one house keyed by (task, bucket, exec r); each holds its
/// own search buffers, so one cache per worker thread.
#[derive(Debug, Default)]
pub struct SamplerCache<'a> {
    samplers: BTreeMap<(u8, u8, u32), Sampler<'a>>,
}

fn fix_pose(p: Pose) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.theta as f32]
}

/// Render the views at `poses` into one `[N, H, W, 3]` buffer.
pub fn render_views(
    renderer: &Renderer,
    camera: &Camera,
    poses: &[Pose],
    frame: &mut Frame,
) -> Vec<u8> {
    let n = (camera.width * camera.height * 3) as usize;
    let mut out = Vec::with_capacity(n * poses.len());
    for p in poses {
        renderer.render(p, camera, frame);
        out.extend_from_slice(&frame.rgb);
    }
    out
}

/// The memory fields of a record (reference and path) for an episode;
/// roll-out fields are left empty.
pub fn memory_record(
    ep: &Episode,
    renderer: &Renderer,
    camera: &Camera,
    frame: &mut Frame,
) -> EpisodeRecord {
    let m = ep.memory_spec();
    let codes = |a: &[Action]| a.iter().map(|a| a.code()).collect::<Vec<u8>>();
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
        height: camera.height as u16,
        width: camera.width as u16,
        ref_actions: codes(&m.ref_actions),
        ref_poses: m.ref_poses.iter().copied().map(fix_pose).collect(),
        ref_images: render_views(renderer, camera, &m.view_poses, frame),
        path_actions: codes(&m.path_actions),
        path_poses: m.path_poses.iter().copied().map(fix_pose).collect(),
        homing: m.homing,
        walk_start: fix_pose(m.walk_start),
        start_world: [ep.start.x, ep.start.y, ep.start.theta],
        goal_world: [ep.goal.x, ep.goal.y, ep.goal.theta],
        obs_images: Vec::new(),
        actions: Vec::new(),
        good: Vec::new(),
        poses: Vec::new(),
        collisions: Vec::new(),
    }
}

/// Make one episode record: sample, render the reference, roll out.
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
    let demo = house
        .world(demo_r)
        .ok_or_else(|| scene_err("no demonstration world".into()))?;
    let exec = house
        .world(plan.exec_r)
        .ok_or_else(|| scene_err(format!("no world for r = {}", plan.exec_r)))?;
    let key = (plan.task as u8, plan.bucket as u8, r_key(plan.exec_r));
    let sampler = match cache.samplers.entry(key) {
        std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
        std::collections::btree_map::Entry::Vacant(v) => {
            let ec = EpisodeConfig {
                task: plan.task,
                j: cfg.episodes.j,
                t: cfg.steps(),
                bucket: plan.bucket,
                demo_r,
                exec_r: plan.exec_r,
                noise: cfg.episodes.noise,
            };
            v.insert(Sampler::new(demo, exec, ec).map_err(|e| scene_err(e.to_string()))?)
        }
    };
    let (ep, _) = sampler
        .sample(plan.seed)
        .map_err(|e| scene_err(e.to_string()))?;
    let expert = exec
        .expert(sampler.exec_field())
        .map_err(|e| scene_err(e.to_string()))?;

    let demo_renderer = house
        .renderer(demo_r)
        .ok_or_else(|| scene_err("no renderer".into()))?;
    let exec_renderer = house
        .renderer(plan.exec_r)
        .ok_or_else(|| scene_err("no renderer".into()))?;
    let mut rec = memory_record(&ep, demo_renderer, &cfg.camera, frame);
    rec.episode = u64::from(shard) * u64::from(cfg.episodes_per_shard) + u64::from(index);

    let mut actor = behaviour.learned.map(|l| l.begin(&ep, &rec));
    let mut rng = Stream::derive(BEHAVIOUR_STREAM, &[ep.seed]);
    let mut sim = Simulator::for_episode(exec, &ep).map_err(|e| scene_err(e.to_string()))?;
    let t_steps = ep.t as usize;
    let img = (cfg.camera.width * cfg.camera.height * 3) as usize;
    rec.obs_images.reserve(img * t_steps);
    rec.poses.push(fix_pose(sim.state().pose));
    for t in 0..t_steps {
        let pose = sim.state().pose;
        exec_renderer.render(&pose, &cfg.camera, frame);
        rec.obs_images.extend_from_slice(&frame.rgb);
        let good = expert.good_actions(&pose);
        // Fixed draw order per step: mixing, random injection, tie-break.
        let u_mix = rng.uniform();
        let u_random = rng.uniform();
        let u_pick = rng.uniform();
        // A learned policy sees every observation, whoever acts, so that
        // its recurrent state follows the whole roll-out.
        let learned = actor.as_mut().map(|a| {
            a.act(&StepInput {
                t,
                observation: frame,
            })
        });
        let action = if u_random < behaviour.random_action_rate {
            [Action::Left, Action::Right, Action::Forward][((u_pick * 3.0) as usize).min(2)]
        } else {
            match learned {
                Some(a) if u_mix >= behaviour.beta => a,
                _ => pick(good, u_pick).unwrap_or(Action::Stay),
            }
        };
        let step = sim.step(action);
        rec.actions.push(action.code());
        rec.good.push(good.0);
        rec.collisions.push(step.collided);
        rec.poses.push(fix_pose(sim.state().pose));
    }
    Ok(rec)
}
