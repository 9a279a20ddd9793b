//! `rpf._core`: the Rust side of the Python package. Everything here is
//! glue over the project's crates: episodes come from `rpf_sim`'s sampler
//! or a frozen `rpf_eval` manifest, the robot moves by `rpf_sim`'s
//! simulator (noise model, collisions), views are `rpf_scenes`' renderer,
//! labels and metrics are `rpf_sim`'s expert and metrics, and evaluation is
//! `rpf_eval::run::evaluate` with a Python callable as the policy. Nothing
//! of the simulation, rendering or metrics is written again.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rpf_core::Stream;
use rpf_eval::manifest::EvalManifest;
use rpf_eval::{resolve, run};
use rpf_scenes::{Camera, Frame, Renderer, Scene, load_scene};
use rpf_sim::action::Action;
use rpf_sim::episode::{
    ClearanceBucket, Episode, EpisodeConfig, Sampler, SamplerParts, Task, default_steps,
};
use rpf_sim::metrics::{BootstrapConfig, EpisodeMetrics};
use rpf_sim::policy::{Actor, EpisodeContext, Memory, Observation, Policy, PolicyError};
use rpf_sim::rollout::{Detached, ExpertPolicy, Simulator};
use rpf_sim::world::World;
use rpf_sim::{CostField, GeodesicField};

fn runtime<E: std::fmt::Display>(e: E) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

fn value<E: std::fmt::Display>(e: E) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// World variant key (r in thousandths), as the evaluation harness keys
/// its worlds.
fn rkey(r: f64) -> u32 {
    (r * 1000.0).round() as u32
}

/// Where episodes come from.
enum Source {
    /// Sampled on one scene with an episode configuration.
    Scene {
        scene: Box<Scene>,
        config: EpisodeConfig,
    },
    /// The episodes of a frozen manifest.
    Manifest {
        manifest: EvalManifest,
        scenes: BTreeMap<String, Scene>,
    },
}

/// Where an environment puts the episode's memory (the reference images,
/// actions and poses, which never change within an episode).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum MemoryMode {
    /// In every observation (`memory_images`, `memory_actions`,
    /// `memory_poses`), as a plain Gymnasium observation.
    Observation,
    /// Once per episode, in the info of the reset (or auto-reset) that
    /// starts it; observations hold the current view only.
    Reset,
}

fn parse_memory(memory: &str) -> PyResult<MemoryMode> {
    match memory {
        "observation" => Ok(MemoryMode::Observation),
        "reset" => Ok(MemoryMode::Reset),
        m => Err(value(format!(
            "memory={m:?}: expected \"observation\" (every observation holds the memory) \
             or \"reset\" (the memory once per episode, in the reset's info)"
        ))),
    }
}

/// The episode being run.
struct Current {
    episode: Episode,
    exec_key: (String, u32),
    /// The execution world's cost field of the goal, lazy: extended at
    /// each pose before the expert is asked there.
    field: CostField,
    memory: Memory,
    /// The run so far, apart from its world (stepped on, never replayed).
    run: Detached,
    /// The evaluation expert's tie stream after the poses visited so far.
    ties: Stream,
    /// The evaluation expert's action at the current pose.
    expert_action: u8,
}

/// The outcome of a step, in Rust values.
struct Snapshot {
    state: rpf_sim::SimState,
    good: [bool; 4],
    expert_action: u8,
    metrics: Option<EpisodeMetrics>,
    /// JSON of the episode when it started at this call, and of the
    /// metrics when it ended: made where the step ran, not under the GIL.
    episode_json: Option<String>,
    metrics_json: Option<String>,
    image: Vec<u8>,
    done: bool,
    /// The episode started at this call (a reset or an auto-reset).
    fresh: bool,
}

/// The memory as the dict entries `memory_images` (J x H x W x 3),
/// `memory_actions` (J), `memory_poses` (J x 3) and `homing`.
fn memory_dict<'py>(
    py: Python<'py>,
    m: &Memory,
    h: usize,
    w: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let j = m.len();
    let d = PyDict::new(py);
    d.set_item(
        "memory_images",
        PyArray1::from_slice(py, &m.ref_images).reshape([j, h, w, 3])?,
    )?;
    d.set_item("memory_actions", PyArray1::from_slice(py, &m.path_actions))?;
    let poses: Vec<f32> = m.path_poses.iter().flatten().copied().collect();
    d.set_item(
        "memory_poses",
        PyArray1::from_vec(py, poses).reshape([j, 3])?,
    )?;
    d.set_item("homing", m.homing)?;
    Ok(d)
}

/// One environment: a source of episodes, its worlds (built once per scene
/// and variant) and the running episode.
#[pyclass(module = "rpf._core")]
struct Env {
    source: Source,
    camera: Camera,
    worlds: BTreeMap<(String, u32), (World, Renderer)>,
    current: Option<Current>,
    frame: Frame,
    memory_mode: MemoryMode,
    /// The sampler of a scene source, between episodes.
    sampler: Option<SamplerParts>,
    /// The geodesic search's buffer, for the metrics at an episode's end.
    geodesic: GeodesicField,
    /// The last episode's cost field, whose buffers the next search reuses.
    spare_field: CostField,
}

impl Env {
    fn scene(&self, id: &str) -> PyResult<&Scene> {
        match &self.source {
            Source::Scene { scene, .. } => Ok(scene.as_ref()),
            Source::Manifest { scenes, .. } => scenes
                .get(id)
                .ok_or_else(|| value(format!("scene {id:?} is not in the manifest"))),
        }
    }

    fn ensure_world(&mut self, id: &str, r: f64) -> PyResult<(String, u32)> {
        let key = (id.to_string(), rkey(r));
        if !self.worlds.contains_key(&key) {
            let scene = self.scene(id)?;
            let built = (
                World::build(scene, r),
                Renderer::new(scene, &scene.variant(r)),
            );
            self.worlds.insert(key.clone(), built);
        }
        Ok(key)
    }

    /// The largest value of an episode field: the sampling config's, or
    /// the maximum over a manifest's episodes.
    fn largest(&self, config: fn(&EpisodeConfig) -> u32, episode: fn(&Episode) -> u32) -> usize {
        match &self.source {
            Source::Scene { config: c, .. } => config(c) as usize,
            Source::Manifest { manifest, .. } => manifest
                .episodes
                .iter()
                .map(|e| episode(&e.episode) as usize)
                .max()
                .unwrap_or(0),
        }
    }

    fn current(&self) -> PyResult<&Current> {
        self.current
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("call reset() before step()"))
    }

    /// The current state, rendered and labelled, without the GIL: what a
    /// step returns (`fresh`: the episode started at this call).
    /// The lazy field already holds the current pose's labels: `start`
    /// and `advance` extend it there.
    fn snapshot(&mut self, fresh: bool) -> Result<Snapshot, String> {
        let cur = self.current.as_ref().ok_or("call reset() before step()")?;
        let (world, renderer) = &self.worlds[&cur.exec_key];
        let expert = world.expert(&cur.field).map_err(|e| e.to_string())?;
        let state = *cur.run.state();
        let good = expert.good_actions(&state.pose);
        let done = state.t >= cur.episode.t as usize;
        let metrics = if done {
            Some(
                EpisodeMetrics::of_rollout_to(
                    world,
                    (cur.episode.goal.x, cur.episode.goal.y),
                    &cur.episode.start,
                    cur.run.rollout(),
                    &mut self.geodesic,
                )
                .map_err(|e| e.to_string())?,
            )
        } else {
            None
        };
        renderer.render(&state.pose, &self.camera, &mut self.frame);
        let json = |e: serde_json::Error| e.to_string();
        let episode_json = fresh
            .then(|| serde_json::to_string(&cur.episode))
            .transpose()
            .map_err(json)?;
        let metrics_json = metrics
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(json)?;
        Ok(Snapshot {
            state,
            good: [0u8, 1, 2, 3].map(|c| Action::from_code(c).is_ok_and(|a| good.contains(a))),
            expert_action: cur.expert_action,
            metrics,
            episode_json,
            metrics_json,
            image: self.frame.rgb.clone(),
            done,
            fresh,
        })
    }

    /// Observation (current view and the memory) and info of a snapshot.
    fn to_py<'py>(
        &self,
        py: Python<'py>,
        snap: Snapshot,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>, bool)> {
        let cur = self.current()?;
        let (h, w) = (self.camera.height as usize, self.camera.width as usize);
        let info = self.info_py(py, &snap)?;
        let obs = match self.memory_mode {
            MemoryMode::Observation => {
                let obs = memory_dict(py, &cur.memory, h, w)?;
                obs.del_item("homing")?;
                obs
            }
            MemoryMode::Reset => {
                if snap.fresh {
                    info.update(memory_dict(py, &cur.memory, h, w)?.as_mapping())?;
                }
                PyDict::new(py)
            }
        };
        obs.set_item(
            "image",
            PyArray1::from_vec(py, snap.image).reshape([h, w, 3])?,
        )?;
        Ok((obs, info, snap.done))
    }

    /// The info dict of a snapshot.
    fn info_py<'py>(&self, py: Python<'py>, snap: &Snapshot) -> PyResult<Bound<'py, PyDict>> {
        let cur = self.current()?;
        let info = PyDict::new(py);
        let state = snap.state;
        info.set_item("t", state.t)?;
        info.set_item("pose", (state.pose.x, state.pose.y, state.pose.theta))?;
        info.set_item("collided", state.collided)?;
        info.set_item("collisions", state.collisions)?;
        info.set_item("good_actions", snap.good.to_vec())?;
        info.set_item("expert_action", snap.expert_action)?;
        info.set_item("homing", cur.memory.homing)?;
        info.set_item("scene", cur.episode.scene_id.clone())?;
        match &snap.episode_json {
            Some(e) => info.set_item("episode_spec", e)?,
            None if self.memory_mode == MemoryMode::Observation => info.set_item(
                "episode_spec",
                serde_json::to_string(&cur.episode).map_err(runtime)?,
            )?,
            None => {}
        }
        if let Some(m) = &snap.metrics_json {
            info.set_item("metrics", m)?;
        }
        Ok(info)
    }

    fn observe<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>, bool)> {
        let snap = self.snapshot(true).map_err(runtime)?;
        self.to_py(py, snap)
    }

    /// Sample or pick the episode of `seed` / `index` (no GIL needed).
    /// With a sampled episode, the execution world's cost field of its goal
    /// (the sampler's, which `start` then need not search again).
    fn next_episode(
        &mut self,
        seed: u64,
        index: Option<usize>,
    ) -> Result<(Episode, Option<CostField>), String> {
        match &self.source {
            Source::Scene { scene, config } => {
                let id = scene.meta.id.clone();
                let config = *config;
                let dk = self
                    .ensure_world(&id, config.demo_r)
                    .map_err(|e| e.to_string())?;
                let ek = self
                    .ensure_world(&id, config.exec_r)
                    .map_err(|e| e.to_string())?;
                let (demo, exec) = (&self.worlds[&dk].0, &self.worlds[&ek].0);
                // The sampler (its planning world and fields) is kept
                // from one episode to the next.
                let mut sampler = match self.sampler.take() {
                    Some(parts) => parts.attach(demo, exec),
                    None => Sampler::new(demo, exec, config).map(|s| s.with_lazy_exec_field(true)),
                }
                .map_err(|e| e.to_string())?;
                let sampled = sampler.sample(seed);
                let field = sampled.is_ok().then(|| {
                    let mut field = std::mem::take(&mut self.spare_field);
                    sampler.swap_exec_field(&mut field);
                    field
                });
                self.sampler = Some(sampler.detach());
                Ok((sampled.map_err(|e| e.to_string())?.0, field))
            }
            Source::Manifest { manifest, .. } => {
                let n = manifest.episodes.len();
                if n == 0 {
                    return Err("the manifest has no episodes".into());
                }
                let i = index.unwrap_or((seed % n as u64) as usize);
                let e = manifest
                    .episodes
                    .get(i)
                    .ok_or_else(|| format!("episode {i} of {n}"))?;
                Ok((e.episode.clone(), None))
            }
        }
    }

    /// Execute one action (no GIL needed).
    fn advance(&mut self, action: u8) -> Result<Snapshot, String> {
        let a = Action::from_code(action).map_err(|e| e.to_string())?;
        let Current {
            episode,
            exec_key,
            field,
            run,
            ties,
            expert_action,
            ..
        } = self.current.as_mut().ok_or("call reset() before step()")?;
        if run.state().t >= episode.t as usize {
            return Err("the episode is over; call reset() first".into());
        }
        let (world, _) = &self.worlds[exec_key];
        run.step(world, a);
        world
            .ensure_expert_at(field, &run.state().pose)
            .map_err(|e| e.to_string())?;
        let mut expert = ExpertPolicy::resume(
            world.expert(field).map_err(|e| e.to_string())?,
            ties.clone(),
        );
        *expert_action = expert.act(&run.state().pose).code();
        *ties = expert.into_ties();
        self.snapshot(false)
    }

    fn start(&mut self, (episode, field): (Episode, Option<CostField>)) -> PyResult<()> {
        let demo_key = self.ensure_world(&episode.scene_id, episode.demo_r)?;
        let exec_key = self.ensure_world(&episode.scene_id, episode.exec_r)?;
        let goal = (episode.goal.x, episode.goal.y);
        let (exec, _) = &self.worlds[&exec_key];
        let mut field = match field {
            Some(f) => f,
            None => {
                let mut f = std::mem::take(&mut self.spare_field);
                exec.cost_field_lazy_into(goal, &mut f).map_err(runtime)?;
                f
            }
        };
        let run = Simulator::for_episode(exec, &episode)
            .map_err(runtime)?
            .detach();
        exec.ensure_expert_at(&mut field, &run.state().pose)
            .map_err(runtime)?;
        // The evaluation expert's tie stream, as `rpf eval run`'s expert
        // draws it: one action per pose visited.
        let mut expert =
            ExpertPolicy::new(exec.expert(&field).map_err(runtime)?, episode.noise_seed);
        let expert_action = expert.act(&run.state().pose).code();
        let ties = expert.into_ties();
        let (_, demo_renderer) = &self.worlds[&demo_key];
        let memory = Memory::render(&episode, demo_renderer, &self.camera, &mut self.frame);
        let old = self.current.replace(Current {
            episode,
            exec_key,
            field,
            memory,
            run,
            ties,
            expert_action,
        });
        if let Some(old) = old {
            self.spare_field = old.field;
        }
        Ok(())
    }
}

fn parse_task(task: &str) -> PyResult<Task> {
    task.parse::<Task>().map_err(value)
}

#[pymethods]
impl Env {
    /// An environment that samples episodes on the scene in `scene_dir`.
    #[new]
    #[pyo3(signature = (scene_dir, task = "follow", j = 30, t = None, noise = 0.2, bucket = "far", demo_r = 0.5, exec_r = 0.5, size = 64, memory = "observation"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scene_dir: PathBuf,
        task: &str,
        j: u32,
        t: Option<u32>,
        noise: f64,
        bucket: &str,
        demo_r: f64,
        exec_r: f64,
        size: u32,
        memory: &str,
    ) -> PyResult<Self> {
        let memory_mode = parse_memory(memory)?;
        let scene = load_scene(&scene_dir).map_err(value)?;
        let config = EpisodeConfig {
            task: parse_task(task)?,
            j,
            t: t.unwrap_or_else(|| default_steps(j)),
            bucket: bucket.parse::<ClearanceBucket>().map_err(value)?,
            demo_r,
            exec_r,
            noise,
        };
        let camera = Camera {
            width: size,
            height: size,
            ..Camera::default()
        };
        Ok(Env {
            frame: Frame::for_camera(&camera),
            source: Source::Scene {
                scene: Box::new(scene),
                config,
            },
            camera,
            worlds: BTreeMap::new(),
            current: None,
            memory_mode,
            sampler: None,
            geodesic: GeodesicField::default(),
            spare_field: CostField::new(),
        })
    }

    /// An environment over the episodes of a frozen eval manifest (scenes
    /// found or regenerated under `scenes_root`, checked by hash).
    #[staticmethod]
    #[pyo3(signature = (manifest, scenes_root = PathBuf::from("datasets/scenes"), memory = "observation"))]
    fn from_manifest(manifest: PathBuf, scenes_root: PathBuf, memory: &str) -> PyResult<Self> {
        let memory_mode = parse_memory(memory)?;
        let m = EvalManifest::read(&manifest).map_err(value)?;
        let scenes = resolve::resolve_all(&m, &scenes_root, &manifest).map_err(value)?;
        let camera = m.camera.clone();
        Ok(Env {
            frame: Frame::for_camera(&camera),
            source: Source::Manifest {
                manifest: m,
                scenes,
            },
            camera,
            worlds: BTreeMap::new(),
            current: None,
            memory_mode,
            sampler: None,
            geodesic: GeodesicField::default(),
            spare_field: CostField::new(),
        })
    }

    /// Number of frozen episodes (0 for a sampling environment).
    #[getter]
    fn num_episodes(&self) -> usize {
        match &self.source {
            Source::Scene { .. } => 0,
            Source::Manifest { manifest, .. } => manifest.episodes.len(),
        }
    }

    /// The largest memory length J of the episodes this environment gives.
    #[getter]
    fn max_memory_len(&self) -> usize {
        self.largest(|c| c.j, |e| e.j)
    }

    /// The largest number of steps T of the episodes.
    #[getter]
    fn max_steps(&self) -> usize {
        self.largest(|c| c.t, |e| e.t)
    }

    /// Image side in pixels.
    #[getter]
    fn image_size(&self) -> (u32, u32) {
        (self.camera.height, self.camera.width)
    }

    /// Start an episode: sampled from `seed` on a scene, or the manifest's
    /// episode `index` (default: `seed` modulo the number of episodes).
    /// Returns (observation, info).
    #[pyo3(signature = (seed, index = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        index: Option<usize>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let episode = self.next_episode(seed, index).map_err(runtime)?;
        self.start(episode)?;
        let (obs, info, _) = self.observe(py)?;
        Ok((obs, info))
    }

    /// Execute `action` (0 stay, 1 left, 2 right, 3 forward) with the
    /// episode's actuation noise. Returns (observation, info, done); the
    /// info of the last step holds the episode's metrics as JSON.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: u8,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>, bool)> {
        if action > 3 {
            return Err(value(format!(
                "invalid action code {action}: expected 0 stay, 1 left, 2 right or 3 forward"
            )));
        }
        let snap = self.advance(action).map_err(runtime)?;
        self.to_py(py, snap)
    }
}

/// N environments stepped together in Rust threads (the GIL released
/// while they step), with next-step auto-reset: an environment whose episode
/// ended at one call starts its next episode at the following call (that
/// call's action for it is ignored).
#[pyclass(module = "rpf._core")]
struct VecEnv {
    envs: Vec<Env>,
    /// Per environment: (base seed, episodes started).
    seeds: Vec<(u64, u64)>,
    done: Vec<bool>,
    pool: rayon::ThreadPool,
    memory_mode: MemoryMode,
    /// The largest memory length J of the environments' episodes (the
    /// padded memory's length).
    jmax: usize,
}

fn episode_seed(base: u64, env: usize, count: u64) -> u64 {
    rpf_core::Stream::derive("rpf-py vector env seeds v1", &[base, env as u64, count]).next_u64()
}

/// What one call of the vector environment gives back to Python: batched
/// observations, infos of arrays (Gymnasium's layout, masks added on the
/// Python side), rewards, terminations, and for the few environments that
/// started or ended an episode at this call, (index, episode JSON or None,
/// metrics JSON or None).
type Batch<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Vec<(usize, Option<String>, Option<String>)>,
);

impl VecEnv {
    fn with(envs: Vec<Env>, threads: Option<usize>, memory_mode: MemoryMode) -> PyResult<Self> {
        if envs.is_empty() {
            return Err(value("a vector environment needs at least one environment"));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.unwrap_or(0))
            .build()
            .map_err(runtime)?;
        let n = envs.len();
        let jmax = envs.iter().map(|e| e.max_memory_len()).max().unwrap_or(0);
        Ok(VecEnv {
            envs,
            seeds: vec![(0, 0); n],
            done: vec![false; n],
            pool,
            memory_mode,
            jmax,
        })
    }

    /// The memories of the environments in `which` stacked as
    /// `memory_images` (n x J x H x W x 3), `memory_actions` (n x J) and
    /// `memory_poses` (n x J x 3), padded with zeros to the largest J, into
    /// `d`; zeros for the others.
    fn stack_memories(
        &self,
        py: Python<'_>,
        d: &Bound<'_, PyDict>,
        which: &[bool],
    ) -> PyResult<()> {
        let (h, w) = (
            self.envs[0].camera.height as usize,
            self.envs[0].camera.width as usize,
        );
        let (n, jmax, il) = (self.envs.len(), self.jmax, h * w * 3);
        // Each byte written once: an environment's memory, then zeros to
        // the padded length (all zeros for the environments not in `which`).
        let mut mem_images = Vec::with_capacity(n * jmax * il);
        let mut mem_actions = Vec::with_capacity(n * jmax);
        let mut mem_poses = Vec::with_capacity(n * jmax * 3);
        for (i, env) in self.envs.iter().enumerate() {
            if which[i] {
                let m = &env.current()?.memory;
                let j = m.len().min(jmax);
                mem_images.extend_from_slice(&m.ref_images[..j * il]);
                mem_actions.extend_from_slice(&m.path_actions[..j]);
                mem_poses.extend(m.path_poses.iter().take(j).flatten());
            }
            mem_images.resize((i + 1) * jmax * il, 0);
            mem_actions.resize((i + 1) * jmax, 0);
            mem_poses.resize((i + 1) * jmax * 3, 0.0);
        }
        d.set_item(
            "memory_images",
            PyArray1::from_vec(py, mem_images).reshape([n, jmax, h, w, 3])?,
        )?;
        d.set_item(
            "memory_actions",
            PyArray1::from_vec(py, mem_actions).reshape([n, jmax])?,
        )?;
        d.set_item(
            "memory_poses",
            PyArray1::from_vec(py, mem_poses).reshape([n, jmax, 3])?,
        )?;
        Ok(())
    }

    /// Batch the snapshots: observations stacked, infos as arrays with the
    /// environments along the first axis.
    fn batch<'py>(&mut self, py: Python<'py>, snaps: Vec<Snapshot>) -> PyResult<Batch<'py>> {
        let (h, w) = (
            self.envs[0].camera.height as usize,
            self.envs[0].camera.width as usize,
        );
        let n = snaps.len();
        let mut images = Vec::with_capacity(n * h * w * 3);
        let mut t = Vec::with_capacity(n);
        let mut pose = Vec::with_capacity(n * 3);
        let mut collided = Vec::with_capacity(n);
        let mut collisions = Vec::with_capacity(n);
        let mut good = Vec::with_capacity(n * 4);
        let mut expert_action = Vec::with_capacity(n);
        let mut homing = Vec::with_capacity(n);
        let mut memory_len = Vec::with_capacity(n);
        let mut scene = Vec::with_capacity(n);
        let mut rewards = Vec::with_capacity(n);
        let mut dones = Vec::with_capacity(n);
        let mut fresh = Vec::with_capacity(n);
        let mut events = Vec::new();
        let jmax = self.jmax;
        for (i, (env, snap)) in self.envs.iter().zip(&snaps).enumerate() {
            let cur = env.current()?;
            images.extend_from_slice(&snap.image);
            t.push(snap.state.t as i64);
            pose.extend([snap.state.pose.x, snap.state.pose.y, snap.state.pose.theta]);
            collided.push(snap.state.collided);
            collisions.push(snap.state.collisions);
            good.extend(snap.good);
            expert_action.push(snap.expert_action);
            homing.push(cur.memory.homing);
            memory_len.push(cur.memory.len().min(jmax) as i64);
            scene.push(cur.episode.scene_id.clone());
            rewards.push(f32::from(u8::from(
                snap.metrics.as_ref().is_some_and(|m| m.success),
            )));
            dones.push(snap.done);
            fresh.push(snap.fresh);
            if snap.episode_json.is_some() || snap.metrics_json.is_some() {
                events.push((i, snap.episode_json.clone(), snap.metrics_json.clone()));
            }
        }
        let obs = PyDict::new(py);
        obs.set_item(
            "image",
            PyArray1::from_vec(py, images).reshape([n, h, w, 3])?,
        )?;
        let info = PyDict::new(py);
        info.set_item("t", PyArray1::from_vec(py, t))?;
        info.set_item("pose", PyArray1::from_vec(py, pose).reshape([n, 3])?)?;
        info.set_item("collided", PyArray1::from_vec(py, collided))?;
        info.set_item("collisions", PyArray1::from_vec(py, collisions))?;
        info.set_item(
            "good_actions",
            PyArray1::from_vec(py, good).reshape([n, 4])?,
        )?;
        info.set_item("expert_action", PyArray1::from_vec(py, expert_action))?;
        info.set_item("homing", PyArray1::from_vec(py, homing))?;
        info.set_item("memory_len", PyArray1::from_vec(py, memory_len))?;
        info.set_item("scene", scene)?;
        match self.memory_mode {
            MemoryMode::Observation => self.stack_memories(py, &obs, &vec![true; n])?,
            MemoryMode::Reset => {
                if fresh.iter().any(|&f| f) {
                    self.stack_memories(py, &info, &fresh)?;
                    info.set_item("_memory", PyArray1::from_vec(py, fresh))?;
                }
            }
        }
        self.done = dones.clone();
        Ok((
            obs,
            info,
            PyArray1::from_vec(py, rewards),
            PyArray1::from_vec(py, dones),
            events,
        ))
    }
}

#[pymethods]
impl VecEnv {
    /// `n` environments sampling on the scene in `scene_dir` (the
    /// arguments of `Env`), stepped on `threads` threads (default: all
    /// cores).
    #[new]
    #[pyo3(signature = (n, scene_dir, task = "follow", j = 30, t = None, noise = 0.2, bucket = "far", demo_r = 0.5, exec_r = 0.5, size = 64, threads = None, memory = "observation"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n: usize,
        scene_dir: PathBuf,
        task: &str,
        j: u32,
        t: Option<u32>,
        noise: f64,
        bucket: &str,
        demo_r: f64,
        exec_r: f64,
        size: u32,
        threads: Option<usize>,
        memory: &str,
    ) -> PyResult<Self> {
        let mode = parse_memory(memory)?;
        let envs = (0..n)
            .map(|_| {
                Env::new(
                    scene_dir.clone(),
                    task,
                    j,
                    t,
                    noise,
                    bucket,
                    demo_r,
                    exec_r,
                    size,
                    memory,
                )
            })
            .collect::<PyResult<Vec<_>>>()?;
        VecEnv::with(envs, threads, mode)
    }

    /// `n` environments over the episodes of a frozen manifest.
    #[staticmethod]
    #[pyo3(signature = (n, manifest, scenes_root = PathBuf::from("datasets/scenes"), threads = None, memory = "observation"))]
    fn from_manifest(
        n: usize,
        manifest: PathBuf,
        scenes_root: PathBuf,
        threads: Option<usize>,
        memory: &str,
    ) -> PyResult<Self> {
        let mode = parse_memory(memory)?;
        let envs = (0..n)
            .map(|_| Env::from_manifest(manifest.clone(), scenes_root.clone(), memory))
            .collect::<PyResult<Vec<_>>>()?;
        VecEnv::with(envs, threads, mode)
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Threads the environments step on.
    #[getter]
    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// The largest memory length J of the episodes.
    #[getter]
    fn max_memory_len(&self) -> usize {
        self.jmax
    }

    /// Image side in pixels.
    #[getter]
    fn image_size(&self) -> (u32, u32) {
        self.envs[0].image_size()
    }

    /// Start every environment: environment i's episodes come from seeds
    /// derived from (`seed`, i, episode count), or for a manifest from
    /// episode index i, i + n, ... Returns what `step` returns.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Batch<'py>> {
        let n = self.envs.len();
        self.seeds.iter_mut().for_each(|s| *s = (seed, 0));
        let seeds = self.seeds.clone();
        let pool = &self.pool;
        let envs = &mut self.envs;
        let snaps = py.allow_threads(|| {
            pool.install(|| {
                use rayon::prelude::*;
                envs.par_iter_mut()
                    .zip(seeds)
                    .enumerate()
                    .map(|(i, (env, (base, count)))| {
                        let index = (env.num_episodes() > 0)
                            .then(|| (i + n * count as usize) % env.num_episodes());
                        let ep = env.next_episode(episode_seed(base, i, count), index)?;
                        env.start(ep).map_err(|e| e.to_string())?;
                        env.snapshot(true)
                    })
                    .collect::<Result<Vec<_>, String>>()
            })
        });
        let snaps = snaps.map_err(runtime)?;
        self.seeds.iter_mut().for_each(|s| s.1 += 1);
        self.batch(py, snaps)
    }

    /// Step every environment with its action (an environment whose
    /// episode ended at the last call starts its next one instead).
    /// Returns (observations, infos, rewards, terminated, events).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Batch<'py>> {
        let n = self.envs.len();
        let actions = actions.as_slice().map_err(value)?;
        if actions.len() != n {
            return Err(value(format!(
                "{} actions for {n} environments",
                actions.len()
            )));
        }
        if let Some(a) = actions.iter().find(|&&a| !(0..=3).contains(&a)) {
            return Err(value(format!(
                "invalid action code {a}: expected 0 stay, 1 left, 2 right or 3 forward"
            )));
        }
        let actions: Vec<u8> = actions.iter().map(|&a| a as u8).collect();
        let seeds = self.seeds.clone();
        let done = self.done.clone();
        let pool = &self.pool;
        let envs = &mut self.envs;
        let snaps = py.allow_threads(|| {
            pool.install(|| {
                use rayon::prelude::*;
                envs.par_iter_mut()
                    .zip(actions)
                    .enumerate()
                    .map(|(i, (env, a))| {
                        if done[i] {
                            let (base, count) = seeds[i];
                            let index = (env.num_episodes() > 0)
                                .then(|| (i + n * count as usize) % env.num_episodes());
                            let ep = env.next_episode(episode_seed(base, i, count), index)?;
                            env.start(ep).map_err(|e| e.to_string())?;
                            env.snapshot(true)
                        } else {
                            env.advance(a)
                        }
                    })
                    .collect::<Result<Vec<_>, String>>()
            })
        });
        let snaps = snaps.map_err(runtime)?;
        for (i, s) in self.seeds.iter_mut().enumerate() {
            if self.done[i] {
                s.1 += 1;
            }
        }
        self.batch(py, snaps)
    }
}

/// Frames per second of the bare renderer on the calling thread: square
/// views of `size` pixels at random free poses of the scene in `scene_dir`
/// (world variant r = 0.5), for at least `seconds` (the GIL released).
#[pyfunction]
#[pyo3(signature = (scene_dir, size = 64, seconds = 2.0))]
fn render_rate(py: Python<'_>, scene_dir: PathBuf, size: u32, seconds: f64) -> PyResult<f64> {
    use rpf_scenes::{NavConfig, NavGrid, bench_render};
    let scene = load_scene(&scene_dir).map_err(value)?;
    Ok(py.allow_threads(|| {
        let camera = Camera {
            width: size,
            height: size,
            ..Camera::default()
        };
        let mask = scene.variant(0.5);
        let renderer = Renderer::new(&scene, &mask);
        let grid = NavGrid::build(&scene, &mask, &NavConfig::default());
        let mut rng = Stream::derive("rpf bench render", &[]);
        let poses: Vec<_> = (0..256)
            .filter_map(|_| grid.sample_pose(&mut rng, 0.2))
            .collect();
        bench_render(&renderer, &poses, &camera, seconds).frames_per_second
    }))
}

/// A trained RPF (any variant) from a saved model directory, as a policy:
/// episodes of it act step by step on an environment's observations, and
/// `evaluate_rpf` runs it on a frozen manifest exactly as `rpf eval run
/// --policy rpf --checkpoint DIR` does.
#[pyclass(module = "rpf._core", name = "RpfPolicy")]
struct PyRpfPolicy {
    policy: rpf_eval::RpfPolicy,
}

/// One episode of an RPF policy: the memory encoded once, the GRU state and
/// pointer carried from step to step.
#[pyclass(module = "rpf._core", name = "RpfEpisode", unsendable)]
struct PyRpfEpisode {
    actor: rpf_eval::RpfActor<'static>,
    rgb_len: usize,
}

#[pymethods]
impl PyRpfPolicy {
    /// Load `model_dir` (`weights.bpk` + `model.json`, hashes checked).
    #[new]
    fn new(py: Python<'_>, model_dir: PathBuf) -> PyResult<Self> {
        let policy = py
            .allow_threads(|| rpf_eval::RpfPolicy::load(&model_dir))
            .map_err(value)?;
        Ok(PyRpfPolicy { policy })
    }

    /// The policy's name in results (`rpf`, `rpf-no-visual-memory`, ...).
    #[getter]
    fn name(&self) -> String {
        self.policy.name()
    }

    /// The policy's result key (JSON): variant and weights hash.
    #[getter]
    fn key(&self) -> PyResult<String> {
        serde_json::to_string(&self.policy.key()).map_err(runtime)
    }

    /// (height, width) of the images the network takes.
    #[getter]
    fn image_size(&self) -> (u32, u32) {
        let s = self.policy.image_size();
        (s.h() as u32, s.w() as u32)
    }

    /// An episode of the policy: `episode` is the episode's JSON (an
    /// environment's `info["episode_spec"]`), `memory_images` its J
    /// reference views (J x H x W x 3, uint8; padding rows beyond J are
    /// ignored).
    fn begin(
        &self,
        episode: &str,
        memory_images: numpy::PyReadonlyArrayDyn<'_, u8>,
    ) -> PyResult<PyRpfEpisode> {
        let episode: Episode =
            serde_json::from_str(episode).map_err(|e| value(format!("not an episode: {e}")))?;
        let size = self.policy.image_size();
        let spec = episode.memory_spec();
        let j = spec.view_poses.len();
        let shape = memory_images.shape().to_vec();
        if shape.len() != 4 || shape[0] < j || shape[1..] != [size.h(), size.w(), 3] {
            return Err(value(format!(
                "memory_images of shape {shape:?}: expected at least {j} views of {} x {} x 3",
                size.h(),
                size.w()
            )));
        }
        let images = memory_images.as_slice().map_err(value)?;
        let memory = Memory::of_views(&spec, size, images[..j * size.rgb_len()].to_vec());
        let actor = self.policy.episode(&memory).map_err(value)?;
        Ok(PyRpfEpisode {
            actor,
            rgb_len: size.rgb_len(),
        })
    }
}

#[pymethods]
impl PyRpfEpisode {
    /// The action code at the current view (`image`, H x W x 3 uint8),
    /// given `previous`, the action executed before it (None at the first
    /// step).
    #[pyo3(signature = (image, previous = None))]
    fn act(
        &mut self,
        image: numpy::PyReadonlyArrayDyn<'_, u8>,
        previous: Option<u8>,
    ) -> PyResult<u8> {
        let rgb = image.as_slice().map_err(value)?;
        if rgb.len() != self.rgb_len {
            return Err(value(format!(
                "an image of {} bytes: expected {} (H x W x 3)",
                rgb.len(),
                self.rgb_len
            )));
        }
        let previous = previous.map(Action::from_code).transpose().map_err(value)?;
        let a = self.actor.act_on(rgb, previous).map_err(runtime)?;
        Ok(a.code())
    }
}

/// Run an RPF policy on every episode of a frozen manifest and write its
/// results as `rpf eval run --policy rpf --checkpoint DIR` does (the same
/// bytes). Returns the summary's path.
#[pyfunction]
#[pyo3(signature = (manifest, policy, out = PathBuf::from("results"), scenes_root = PathBuf::from("datasets/scenes"), resamples = 1000))]
fn evaluate_rpf(
    py: Python<'_>,
    manifest: PathBuf,
    policy: PyRef<'_, PyRpfPolicy>,
    out: PathBuf,
    scenes_root: PathBuf,
    resamples: u32,
) -> PyResult<PathBuf> {
    evaluate_and_write(py, &manifest, &policy.policy, &out, &scenes_root, resamples)
}

/// Run `policy` on every episode of the frozen manifest at `manifest` (its
/// scenes resolved under `scenes_root`, the GIL released) and write the
/// results under `out` in `rpf eval run`'s format; the summary's path.
fn evaluate_and_write(
    py: Python<'_>,
    manifest: &std::path::Path,
    policy: &(dyn Policy + Sync),
    out: &std::path::Path,
    scenes_root: &std::path::Path,
    resamples: u32,
) -> PyResult<PathBuf> {
    let m = EvalManifest::read(manifest).map_err(value)?;
    let bootstrap = BootstrapConfig {
        resamples,
        ..BootstrapConfig::default()
    };
    let paths = py.allow_threads(|| -> Result<(PathBuf, PathBuf), String> {
        let scenes = resolve::resolve_all(&m, scenes_root, manifest).map_err(|e| e.to_string())?;
        let (results, episodes) =
            run::evaluate(&m, &scenes, policy, &bootstrap, &|| {}).map_err(|e| e.to_string())?;
        run::write_results(out, &results, &episodes).map_err(|e| e.to_string())
    });
    paths.map(|(json, _)| json).map_err(runtime)
}

/// A Python callable as an evaluation policy.
struct PyPolicy {
    name: String,
    callable: Py<PyAny>,
}

struct PyActor {
    name: String,
    callable: Py<PyAny>,
    memory: Py<PyDict>,
    size: (usize, usize),
}

impl Actor for PyActor {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        Python::with_gil(|py| {
            let fail = |e: PyErr| PolicyError::new(self.name.clone(), e.to_string());
            let (h, w) = self.size;
            let image = PyArray1::from_slice(py, &obs.image.rgb)
                .reshape([h, w, 3])
                .map_err(fail)?;
            let d = self.memory.bind(py).copy().map_err(fail)?;
            d.set_item("image", image).map_err(fail)?;
            d.set_item("t", obs.t).map_err(fail)?;
            d.set_item("previous", obs.previous.map(|a| a.code()))
                .map_err(fail)?;
            let out = self.callable.bind(py).call1((d,)).map_err(fail)?;
            let code: u8 = out.extract().map_err(fail)?;
            Action::from_code(code).map_err(|e| PolicyError::new(self.name.clone(), e))
        })
    }
}

impl Policy for PyPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "python", "name": self.name })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        let (h, w) = (ctx.camera.height as usize, ctx.camera.width as usize);
        let m = ctx.memory;
        Python::with_gil(|py| {
            let fail = |e: PyErr| PolicyError::new(self.name.clone(), e.to_string());
            let d = memory_dict(py, m, h, w).map_err(fail)?;
            Ok(Box::new(PyActor {
                name: self.name.clone(),
                callable: self.callable.clone_ref(py),
                memory: d.unbind(),
                size: (h, w),
            }) as Box<dyn Actor + 'a>)
        })
    }
}

/// Run `policy` (a callable: observation dict -> action code) closed loop
/// on every episode of a frozen manifest, and write the result summary and
/// per-episode file under `out` in `rpf eval run`'s format and key scheme
/// (policy `name`, key `{"policy": "python", "name": name}`). Returns the
/// summary's path.
#[pyfunction]
#[pyo3(signature = (manifest, policy, name, out = PathBuf::from("results"), scenes_root = PathBuf::from("datasets/scenes"), resamples = 1000))]
fn evaluate(
    py: Python<'_>,
    manifest: PathBuf,
    policy: Py<PyAny>,
    name: String,
    out: PathBuf,
    scenes_root: PathBuf,
    resamples: u32,
) -> PyResult<PathBuf> {
    if name.is_empty() || name.contains(['/', '\\']) {
        return Err(value(format!(
            "policy name {name:?} must be non-empty, without slashes"
        )));
    }
    let policy = PyPolicy {
        name,
        callable: policy,
    };
    evaluate_and_write(py, &manifest, &policy, &out, &scenes_root, resamples)
}

/// The directory of generated house `id` (`train-0003`, `test-large-0002`,
/// `val-painted-0001`) under `scenes_root`, generating it there when it is
/// absent (a directory the generator did not make is never overwritten).
#[pyfunction]
fn generated_house(py: Python<'_>, id: &str, scenes_root: PathBuf) -> PyResult<PathBuf> {
    use rpf_scenes::house;
    let (split, index, size, style) = house::parse_house_id(id).ok_or_else(|| {
        value(format!(
            "{id:?} is not a generated house id (like train-0003, test-large-0002 or val-painted-0001)"
        ))
    })?;
    py.allow_threads(|| {
        house::generate_split_styled(&scenes_root, split, size, style, index..index + 1, &|| {})
    })
    .map_err(value)?;
    Ok(house::house_dir_styled(
        &scenes_root,
        split,
        index,
        size,
        style,
    ))
}

/// The episodes of a dataset manifest, shard by shard (each checked
/// against its content hash before it is decoded), as dicts of numpy
/// arrays.
#[pyclass(module = "rpf._core")]
struct DatasetReader {
    manifest: rpf_shards::manifest::DatasetManifest,
    datasets: PathBuf,
    next_shard: usize,
    buffer: std::collections::VecDeque<rpf_shards::shard::EpisodeRecord>,
}

#[pymethods]
impl DatasetReader {
    /// Open `manifest`; shards are found under `datasets/<dataset name>/`.
    #[new]
    #[pyo3(signature = (manifest, datasets = PathBuf::from("datasets")))]
    fn new(manifest: PathBuf, datasets: PathBuf) -> PyResult<Self> {
        let manifest = rpf_shards::manifest::DatasetManifest::read(&manifest).map_err(value)?;
        Ok(DatasetReader {
            manifest,
            datasets,
            next_shard: 0,
            buffer: Default::default(),
        })
    }

    /// Episodes in the dataset.
    fn __len__(&self) -> usize {
        self.manifest.rows() as usize
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        while self.buffer.is_empty() {
            let Some(entry) = self.manifest.shards.get(self.next_shard) else {
                return Ok(None);
            };
            self.next_shard += 1;
            let dir = self.datasets.join(entry.dataset_name(&self.manifest.name));
            let path = rpf_shards::manifest::shard_path(&dir, &entry.key);
            let hash = entry.file_hash;
            let records = py.allow_threads(|| -> Result<_, String> {
                rpf_core::fsio::read_verified(&path, &hash).map_err(|e| e.to_string())?;
                rpf_shards::shard::read_all(&path).map_err(|e| e.to_string())
            });
            self.buffer.extend(records.map_err(value)?);
        }
        let Some(r) = self.buffer.pop_front() else {
            return Ok(None);
        };
        record_dict(py, r).map(Some)
    }
}

/// One shard row as a dict (docs/FORMAT.md names the columns).
fn record_dict(py: Python<'_>, r: rpf_shards::shard::EpisodeRecord) -> PyResult<Bound<'_, PyDict>> {
    let (h, w) = (usize::from(r.height), usize::from(r.width));
    let (j, t) = (r.ref_actions.len(), r.actions.len());
    let poses = |v: &[[f32; 3]], n: usize| -> PyResult<_> {
        PyArray1::from_vec(py, v.iter().flatten().copied().collect::<Vec<f32>>()).reshape([n, 3])
    };
    let d = PyDict::new(py);
    d.set_item("episode", r.episode)?;
    d.set_item("scene_id", &r.scene_id)?;
    d.set_item("scene_hash", &r.scene_hash)?;
    d.set_item("task", &r.task)?;
    d.set_item("seed", r.seed)?;
    d.set_item("noise", r.noise)?;
    d.set_item("demo_r", r.demo_r)?;
    d.set_item("exec_r", r.exec_r)?;
    d.set_item("bucket", r.bucket)?;
    d.set_item("homing", r.homing)?;
    d.set_item("ref_actions", PyArray1::from_slice(py, &r.ref_actions))?;
    d.set_item("ref_poses", poses(&r.ref_poses, j)?)?;
    d.set_item(
        "ref_images",
        PyArray1::from_vec(py, r.ref_images).reshape([j, h, w, 3])?,
    )?;
    d.set_item("path_actions", PyArray1::from_slice(py, &r.path_actions))?;
    d.set_item("path_poses", poses(&r.path_poses, r.path_poses.len())?)?;
    d.set_item("walk_start", PyArray1::from_slice(py, &r.walk_start))?;
    d.set_item("start_world", PyArray1::from_slice(py, &r.start_world))?;
    d.set_item("goal_world", PyArray1::from_slice(py, &r.goal_world))?;
    d.set_item(
        "obs_images",
        PyArray1::from_vec(py, r.obs_images).reshape([t, h, w, 3])?,
    )?;
    d.set_item("actions", PyArray1::from_slice(py, &r.actions))?;
    d.set_item("good", PyArray1::from_slice(py, &r.good))?;
    d.set_item("poses", poses(&r.poses, r.poses.len())?)?;
    d.set_item("collisions", PyArray1::from_slice(py, &r.collisions))?;
    Ok(d)
}

/// The Rust side of the `rpf` Python package.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<DatasetReader>()?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(generated_house, m)?)?;
    m.add_function(wrap_pyfunction!(render_rate, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_rpf, m)?)?;
    m.add_class::<PyRpfPolicy>()?;
    m.add_class::<PyRpfEpisode>()?;
    Ok(())
}
