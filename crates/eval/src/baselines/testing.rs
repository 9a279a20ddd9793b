//! A minimal closed-loop driver for tests and benchmarks: one scene, its
//! demonstration and execution worlds with renderers, sampled episodes, and
//! runs of any [`EvalPolicy`] through the [`Simulator`].

use rpf_core::Pose;
use rpf_scenes::{Camera, Frame, Renderer, Scene};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, EpisodeConfig, Sampler, Task, homing_actions, homing_poses};
use rpf_sim::metrics::EpisodeMetrics;
use rpf_sim::rollout::{Rollout, Simulator};
use rpf_sim::world::World;

use crate::error::EvalError;
use crate::policy::{EpisodeContext, EvalPolicy, Memory, StepObs, WorldView};

/// A scene with one demonstration and one execution world.
#[derive(Debug)]
pub struct Bed {
    /// The scene.
    pub scene: Scene,
    /// Demonstration world.
    pub demo: World,
    /// Execution world.
    pub exec: World,
    /// Demonstration renderer.
    pub demo_renderer: Renderer,
    /// Execution renderer.
    pub exec_renderer: Renderer,
    /// Observation camera.
    pub camera: Camera,
}

/// The outcome of one run.
#[derive(Clone, Debug)]
pub struct Run {
    /// What happened.
    pub rollout: Rollout,
    /// Its metrics.
    pub metrics: EpisodeMetrics,
    /// Seconds spent in `begin`.
    pub begin_s: f64,
    /// Seconds spent in `act`, all steps together.
    pub act_s: f64,
}

fn fix(p: Pose) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.theta as f32]
}

/// The memory of an episode at a camera, rendered in the demonstration
/// world: the reference images at p_0..p_{J-1}, poses relative to p_0.
pub fn memory(episode: &Episode, demo: &Renderer, camera: &Camera) -> Memory {
    let j = episode.reference.actions.len();
    let p0 = episode.reference.poses[0];
    let views = &episode.reference.poses[..j];
    let mut frame = Frame::for_camera(camera);
    let mut ref_images =
        Vec::with_capacity(views.len() * 3 * (camera.width * camera.height) as usize);
    for p in views {
        demo.render(p, camera, &mut frame);
        ref_images.extend_from_slice(&frame.rgb);
    }
    let ref_poses: Vec<[f32; 3]> = views.iter().map(|p| fix(p.relative_to(&p0))).collect();
    let ref_actions: Vec<u8> = episode.reference.actions.iter().map(|a| a.code()).collect();
    let (path_actions, path_poses, homing, walk_start) = match episode.task {
        Task::Follow => (ref_actions.clone(), ref_poses.clone(), false, [0.0; 3]),
        Task::Home => {
            let hp = homing_poses(&episode.reference.poses);
            let s = hp[0];
            (
                homing_actions(&episode.reference.actions)
                    .iter()
                    .map(|a| a.code())
                    .collect(),
                hp[..j].iter().map(|p| fix(p.relative_to(&s))).collect(),
                true,
                fix(s.relative_to(&p0)),
            )
        }
    };
    Memory {
        height: camera.height as usize,
        width: camera.width as usize,
        ref_images,
        ref_poses,
        ref_actions,
        path_actions,
        path_poses,
        homing,
        walk_start,
    }
}

impl Bed {
    /// Worlds `demo_r` and `exec_r` of a scene, 64 x 64 observations.
    pub fn new(scene: Scene, demo_r: f64, exec_r: f64) -> Bed {
        let demo = World::build(&scene, demo_r);
        let exec = World::build(&scene, exec_r);
        let demo_renderer = Renderer::new(&scene, &scene.variant(demo_r));
        let exec_renderer = Renderer::new(&scene, &scene.variant(exec_r));
        Bed {
            scene,
            demo,
            exec,
            demo_renderer,
            exec_renderer,
            camera: Camera::default(),
        }
    }

    /// Episodes of seeds `seeds` in a configuration (whose variants must be
    /// the bed's).
    pub fn sample(
        &self,
        config: EpisodeConfig,
        seeds: impl IntoIterator<Item = u64>,
    ) -> Result<Vec<Episode>, EvalError> {
        let mut sampler = Sampler::new(&self.demo, &self.exec, config)?;
        seeds
            .into_iter()
            .map(|s| Ok(sampler.sample(s)?.0))
            .collect()
    }

    /// Run a policy on an episode for its T steps.
    pub fn run(&self, policy: &dyn EvalPolicy, episode: &Episode) -> Result<Run, EvalError> {
        let memory = memory(episode, &self.demo_renderer, &self.camera);
        let goal = (episode.goal.x, episode.goal.y);
        let field = self.exec.cost_field(goal)?;
        let ctx = EpisodeContext {
            episode,
            scene: &self.scene,
            demo: WorldView {
                world: &self.demo,
                renderer: &self.demo_renderer,
            },
            exec: WorldView {
                world: &self.exec,
                renderer: &self.exec_renderer,
            },
            exec_field: &field,
            camera: &self.camera,
            memory: &memory,
        };
        let t0 = std::time::Instant::now();
        let mut actor = policy.begin(&ctx)?;
        let begin_s = t0.elapsed().as_secs_f64();
        let mut sim = Simulator::for_episode(&self.exec, episode)?;
        let mut frame = Frame::for_camera(&self.camera);
        let mut act_s = 0.0;
        for t in 0..episode.t as usize {
            let state = *sim.state();
            self.exec_renderer
                .render(&state.pose, &self.camera, &mut frame);
            let obs = StepObs {
                t,
                image: &frame,
                state: &state,
            };
            let t1 = std::time::Instant::now();
            let a: Action = actor.act(&obs);
            act_s += t1.elapsed().as_secs_f64();
            sim.step(a);
        }
        let rollout = sim.finish();
        let geo = self.exec.geodesic_field(goal)?;
        let metrics = EpisodeMetrics::of_rollout(&self.exec, &geo, &episode.start, &rollout)?;
        Ok(Run {
            rollout,
            metrics,
            begin_s,
            act_s,
        })
    }
}
