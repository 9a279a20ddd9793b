//! Test support (the `testing` feature, for tests and benchmarks, not part
//! of the default API): one scene with its demonstration and execution
//! worlds and renderers, sampled episodes, and timed runs of any
//! [`Policy`] through the project's one closed loop ([`run_policy`]).

use rpf_scenes::{Camera, Frame, Renderer, Scene};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, EpisodeConfig, Sampler};
use rpf_sim::metrics::EpisodeMetrics;
use rpf_sim::policy::{
    Actor, EpisodeContext, Memory, Observation, Policy, PolicyError, WorldView, run_policy,
};
use rpf_sim::rollout::Rollout;
use rpf_sim::world::World;

use crate::error::EvalError;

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
    pub fn run(&self, policy: &dyn Policy, episode: &Episode) -> Result<Run, EvalError> {
        let mut frame = Frame::for_camera(&self.camera);
        let memory = Memory::render(episode, &self.demo_renderer, &self.camera, &mut frame);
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
        let actor = policy
            .begin(&ctx)
            .map_err(|e| EvalError::run(0, episode, e))?;
        let begin_s = t0.elapsed().as_secs_f64();
        let mut timed = Timed { actor, act_s: 0.0 };
        let rollout =
            run_policy(&ctx, &mut timed, &mut frame).map_err(|e| EvalError::run(0, episode, e))?;
        let geo = self.exec.geodesic_field(goal)?;
        let metrics = EpisodeMetrics::of_rollout(&self.exec, &geo, &episode.start, &rollout)?;
        Ok(Run {
            rollout,
            metrics,
            begin_s,
            act_s: timed.act_s,
        })
    }
}

/// An actor whose `act` calls are timed.
struct Timed<'a> {
    actor: Box<dyn Actor + 'a>,
    act_s: f64,
}

impl Actor for Timed<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        let t = std::time::Instant::now();
        let a = self.actor.act(obs);
        self.act_s += t.elapsed().as_secs_f64();
        a
    }
}
