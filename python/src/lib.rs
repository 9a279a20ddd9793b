//! `rpf._core`: the Rust side of the Python package. Everything here is
//! glue over the project's crates: episodes come from `rpf_sim`'s sampler
//! or a frozen `rpf_eval` manifest, the robot moves by `rpf_sim`'s
//! simulator (noise model, collisions), views are `rpf_scenes`' renderer,
//! labels and metrics are `rpf_sim`'s expert and metrics, and evaluation is
//! `rpf_eval::run::evaluate` with a Python callable as the policy. Nothing
//! of the simulation, rendering or metrics is written again.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rpf_eval::manifest::EvalManifest;
use rpf_eval::{resolve, run};
use rpf_scenes::{Camera, Frame, Renderer, Scene, load_scene};
use rpf_sim::action::Action;
use rpf_sim::episode::{ClearanceBucket, Episode, EpisodeConfig, Sampler, Task, default_steps};
use rpf_sim::metrics::{BootstrapConfig, EpisodeMetrics};
use rpf_sim::policy::{Actor, EpisodeContext, Memory, Observation, Policy, PolicyError};
use rpf_sim::rollout::{ExpertPolicy, Simulator};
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

/// The episode being run.
struct Current {
    episode: Episode,
    exec_key: (String, u32),
    field: CostField,
    geodesic: GeodesicField,
    memory: Memory,
    actions: Vec<Action>,
}

/// The outcome of a step, in Rust values.
struct Snapshot {
    state: rpf_sim::SimState,
    good: Vec<bool>,
    expert_action: u8,
    metrics: Option<EpisodeMetrics>,
    image: Vec<u8>,
    done: bool,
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

    /// Replay the episode's actions so far (the simulator is a pure
    /// function of the episode and the actions): the state after them, the
    /// roll-out, and the expert's action at every pose visited (the tie
    /// stream the evaluation's expert uses).
    fn replay(&self) -> PyResult<(rpf_sim::SimState, rpf_sim::Rollout, Vec<Action>)> {
        let cur = self.current()?;
        let (world, _) = &self.worlds[&cur.exec_key];
        let mut sim = Simulator::for_episode(world, &cur.episode).map_err(runtime)?;
        for &a in &cur.actions {
            sim.step(a);
        }
        let rollout = sim.rollout().clone();
        let expert = world.expert(&cur.field).map_err(runtime)?;
        let mut policy = ExpertPolicy::new(expert, cur.episode.noise_seed);
        let experts = rollout.poses.iter().map(|p| policy.act(p)).collect();
        Ok((*sim.state(), rollout, experts))
    }

    /// The state after the actions so far, rendered and labelled, without
    /// the GIL: what a step returns.
    fn snapshot(&mut self) -> Result<Snapshot, String> {
        let (state, rollout, experts) = self.replay().map_err(|e| e.to_string())?;
        let cur = self.current.as_ref().ok_or("call reset() before step()")?;
        let (world, renderer) = &self.worlds[&cur.exec_key];
        let expert = world.expert(&cur.field).map_err(|e| e.to_string())?;
        let good = expert.good_actions(&state.pose);
        let done = cur.actions.len() >= cur.episode.t as usize;
        let metrics = if done {
            Some(
                EpisodeMetrics::of_rollout(world, &cur.geodesic, &cur.episode.start, &rollout)
                    .map_err(|e| e.to_string())?,
            )
        } else {
            None
        };
        renderer.render(&state.pose, &self.camera, &mut self.frame);
        Ok(Snapshot {
            state,
            good: (0..4u8)
                .map(|c| Action::from_code(c).is_ok_and(|a| good.contains(a)))
                .collect(),
            expert_action: experts.last().map_or(0, |a| a.code()),
            metrics,
            image: self.frame.rgb.clone(),
            done,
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
        let obs = memory_dict(py, &cur.memory, h, w)?;
        obs.del_item("homing")?;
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
        info.set_item("good_actions", snap.good.clone())?;
        info.set_item("expert_action", snap.expert_action)?;
        info.set_item("homing", cur.memory.homing)?;
        info.set_item("scene", cur.episode.scene_id.clone())?;
        info.set_item(
            "episode",
            serde_json::to_string(&cur.episode).map_err(runtime)?,
        )?;
        if let Some(m) = &snap.metrics {
            info.set_item("metrics", serde_json::to_string(m).map_err(runtime)?)?;
        }
        Ok(info)
    }

    fn observe<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>, bool)> {
        let snap = self.snapshot().map_err(runtime)?;
        self.to_py(py, snap)
    }

    /// Sample or pick the episode of `seed` / `index` (no GIL needed).
    fn next_episode(&mut self, seed: u64, index: Option<usize>) -> Result<Episode, String> {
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
                let mut sampler = Sampler::new(&self.worlds[&dk].0, &self.worlds[&ek].0, config)
                    .map_err(|e| e.to_string())?;
                Ok(sampler.sample(seed).map_err(|e| e.to_string())?.0)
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
                Ok(e.episode.clone())
            }
        }
    }

    /// Execute one action (no GIL needed).
    fn advance(&mut self, action: u8) -> Result<Snapshot, String> {
        let a = Action::from_code(action).map_err(|e| e.to_string())?;
        let cur = self.current.as_mut().ok_or("call reset() before step()")?;
        if cur.actions.len() >= cur.episode.t as usize {
            return Err("the episode is over; call reset() first".into());
        }
        cur.actions.push(a);
        self.snapshot()
    }

    fn start(&mut self, episode: Episode) -> PyResult<()> {
        let demo_key = self.ensure_world(&episode.scene_id, episode.demo_r)?;
        let exec_key = self.ensure_world(&episode.scene_id, episode.exec_r)?;
        let goal = (episode.goal.x, episode.goal.y);
        let (exec, _) = &self.worlds[&exec_key];
        let field = exec.cost_field(goal).map_err(runtime)?;
        let geodesic = exec.geodesic_field(goal).map_err(runtime)?;
        let (_, demo_renderer) = &self.worlds[&demo_key];
        let memory = Memory::render(&episode, demo_renderer, &self.camera, &mut self.frame);
        self.current = Some(Current {
            episode,
            exec_key,
            field,
            geodesic,
            memory,
            actions: Vec::new(),
        });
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
    #[pyo3(signature = (scene_dir, task = "follow", j = 30, t = None, noise = 0.2, bucket = "far", demo_r = 0.5, exec_r = 0.5, size = 64))]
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
    ) -> PyResult<Self> {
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
        })
    }

    /// An environment over the episodes of a frozen eval manifest (scenes
    /// found or regenerated under `scenes_root`, checked by hash).
    #[staticmethod]
    #[pyo3(signature = (manifest, scenes_root = PathBuf::from("datasets/scenes")))]
    fn from_manifest(manifest: PathBuf, scenes_root: PathBuf) -> PyResult<Self> {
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
}

fn episode_seed(base: u64, env: usize, count: u64) -> u64 {
    rpf_core::Stream::derive("rpf-py vector env seeds v1", &[base, env as u64, count]).next_u64()
}

impl VecEnv {
    fn with(envs: Vec<Env>, threads: Option<usize>) -> PyResult<Self> {
        if envs.is_empty() {
            return Err(value("a vector environment needs at least one environment"));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.unwrap_or(0))
            .build()
            .map_err(runtime)?;
        let n = envs.len();
        Ok(VecEnv {
            envs,
            seeds: vec![(0, 0); n],
            done: vec![false; n],
            pool,
        })
    }

    /// Batch the snapshots: observations stacked (memories padded to the
    /// largest J), infos as a list of dicts.
    #[allow(clippy::type_complexity)]
    fn batch<'py>(
        &self,
        py: Python<'py>,
        snaps: Vec<Snapshot>,
    ) -> PyResult<(Bound<'py, PyDict>, Vec<Bound<'py, PyDict>>, Vec<bool>)> {
        let (h, w) = (
            self.envs[0].camera.height as usize,
            self.envs[0].camera.width as usize,
        );
        let n = snaps.len();
        let jmax = self
            .envs
            .iter()
            .map(|e| e.max_memory_len())
            .max()
            .unwrap_or(0);
        let mut images = Vec::with_capacity(n * h * w * 3);
        let mut mem_images = vec![0u8; n * jmax * h * w * 3];
        let mut mem_actions = vec![0u8; n * jmax];
        let mut mem_poses = vec![0f32; n * jmax * 3];
        let mut lens = Vec::with_capacity(n);
        let mut infos = Vec::with_capacity(n);
        let mut dones = Vec::with_capacity(n);
        for (i, (env, snap)) in self.envs.iter().zip(snaps).enumerate() {
            let m = &env.current()?.memory;
            let j = m.len().min(jmax);
            let il = h * w * 3;
            mem_images[i * jmax * il..(i * jmax + j) * il].copy_from_slice(&m.ref_images[..j * il]);
            mem_actions[i * jmax..i * jmax + j].copy_from_slice(&m.path_actions[..j]);
            for (k, p) in m.path_poses.iter().take(j).enumerate() {
                mem_poses[(i * jmax + k) * 3..(i * jmax + k) * 3 + 3].copy_from_slice(p);
            }
            lens.push(j);
            images.extend_from_slice(&snap.image);
            dones.push(snap.done);
            let info = env.info_py(py, &snap)?;
            info.set_item("memory_len", j)?;
            infos.push(info);
        }
        let obs = PyDict::new(py);
        obs.set_item(
            "image",
            PyArray1::from_vec(py, images).reshape([n, h, w, 3])?,
        )?;
        obs.set_item(
            "memory_images",
            PyArray1::from_vec(py, mem_images).reshape([n, jmax, h, w, 3])?,
        )?;
        obs.set_item(
            "memory_actions",
            PyArray1::from_vec(py, mem_actions).reshape([n, jmax])?,
        )?;
        obs.set_item(
            "memory_poses",
            PyArray1::from_vec(py, mem_poses).reshape([n, jmax, 3])?,
        )?;
        Ok((obs, infos, dones))
    }
}

#[pymethods]
impl VecEnv {
    /// `n` environments sampling on the scene in `scene_dir` (the
    /// arguments of `Env`), stepped on `threads` threads (default: all
    /// cores).
    #[new]
    #[pyo3(signature = (n, scene_dir, task = "follow", j = 30, t = None, noise = 0.2, bucket = "far", demo_r = 0.5, exec_r = 0.5, size = 64, threads = None))]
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
    ) -> PyResult<Self> {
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
                )
            })
            .collect::<PyResult<Vec<_>>>()?;
        VecEnv::with(envs, threads)
    }

    /// `n` environments over the episodes of a frozen manifest.
    #[staticmethod]
    #[pyo3(signature = (n, manifest, scenes_root = PathBuf::from("datasets/scenes"), threads = None))]
    fn from_manifest(
        n: usize,
        manifest: PathBuf,
        scenes_root: PathBuf,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let envs = (0..n)
            .map(|_| Env::from_manifest(manifest.clone(), scenes_root.clone()))
            .collect::<PyResult<Vec<_>>>()?;
        VecEnv::with(envs, threads)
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

    /// Start every environment: environment i's episodes come from seeds
    /// derived from (`seed`, i, episode count), or for a manifest from
    /// episode index i, i + n, ... Returns (observations, infos).
    #[allow(clippy::type_complexity)]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyDict>, Vec<Bound<'py, PyDict>>)> {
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
                        env.snapshot()
                    })
                    .collect::<Result<Vec<_>, String>>()
            })
        });
        let snaps = snaps.map_err(runtime)?;
        self.seeds.iter_mut().for_each(|s| s.1 += 1);
        self.done = vec![false; n];
        let (obs, infos, _) = self.batch(py, snaps)?;
        Ok((obs, infos))
    }

    /// Step every environment with its action (an environment whose
    /// episode ended at the last call starts its next one instead).
    /// Returns (observations, rewards, terminated, infos).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<u8>,
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Vec<f32>,
        Vec<bool>,
        Vec<Bound<'py, PyDict>>,
    )> {
        let n = self.envs.len();
        if actions.len() != n {
            return Err(value(format!(
                "{} actions for {n} environments",
                actions.len()
            )));
        }
        if let Some(a) = actions.iter().find(|&&a| a > 3) {
            return Err(value(format!(
                "invalid action code {a}: expected 0 stay, 1 left, 2 right or 3 forward"
            )));
        }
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
                            env.snapshot()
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
        let rewards: Vec<f32> = snaps
            .iter()
            .map(|s| f32::from(u8::from(s.metrics.is_some_and(|m| m.success))))
            .collect();
        let (obs, infos, dones) = self.batch(py, snaps)?;
        self.done = dones.clone();
        Ok((obs, rewards, dones, infos))
    }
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
    let m = EvalManifest::read(&manifest).map_err(value)?;
    let policy = PyPolicy {
        name,
        callable: policy,
    };
    let bootstrap = BootstrapConfig {
        resamples,
        ..BootstrapConfig::default()
    };
    let paths = py.allow_threads(|| -> Result<(PathBuf, PathBuf), String> {
        let scenes =
            resolve::resolve_all(&m, &scenes_root, &manifest).map_err(|e| e.to_string())?;
        let (results, episodes) =
            run::evaluate(&m, &scenes, &policy, &bootstrap, &|| {}).map_err(|e| e.to_string())?;
        run::write_results(&out, &results, &episodes).map_err(|e| e.to_string())
    });
    paths.map(|(json, _)| json).map_err(runtime)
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
    Ok(())
}
