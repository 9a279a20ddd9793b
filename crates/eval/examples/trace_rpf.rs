//! Trace a saved RPF model closed loop: per episode, the actions it took,
//! its memory pointer eta at each step and the robot's true progress along
//! the path (the reference step nearest its pose), for the first episodes of
//! an eval manifest.
//!
//! ```sh
//! cargo run --release -p rpf-eval --example trace_rpf -- MANIFEST MODEL_DIR [EPISODES]
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;

use rpf_eval::manifest::EvalManifest;
use rpf_eval::policies::rpf::memory_batch;
use rpf_eval::{resolve, run};
use rpf_model::burn::tensor::Device;
use rpf_model::{Controller, RpfModel};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, Task};
use rpf_sim::metrics::BootstrapConfig;
use rpf_sim::policy::{Actor, EpisodeContext, Observation, Policy, PolicyError};

/// Per episode seed: (eta, true progress) per step.
type Traces = Mutex<BTreeMap<u64, Vec<(f32, usize)>>>;

struct Tracing {
    model: RpfModel,
    traces: Traces,
}

struct TracingActor<'a> {
    controller: Controller<'a>,
    traces: &'a Traces,
    seed: u64,
    /// The path's poses in the world frame, for the true progress.
    path: Vec<(f64, f64)>,
}

impl Actor for TracingActor<'_> {
    fn act(&mut self, obs: &Observation<'_>) -> Result<Action, PolicyError> {
        let previous = obs.previous.map(|a| [a.code()]);
        let out = self
            .controller
            .step(&obs.image.rgb, previous.as_ref().map(|p| &p[..]))
            .map_err(|e| PolicyError::new("trace", e))?;
        let p = obs.true_pose();
        let progress = self
            .path
            .iter()
            .enumerate()
            .min_by(|(_, a), (_, b)| {
                let d = |q: &(f64, f64)| (q.0 - p.x).hypot(q.1 - p.y);
                d(a).total_cmp(&d(b))
            })
            .map_or(0, |(i, _)| i);
        if let Ok(mut t) = self.traces.lock() {
            t.entry(self.seed).or_default().push((out.eta[0], progress));
        }
        Action::from_code(out.greedy_action(0)).map_err(|e| PolicyError::new("trace", e))
    }
}

impl Policy for Tracing {
    fn name(&self) -> String {
        "rpf-trace".into()
    }

    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "rpf-trace" })
    }

    fn begin<'a>(&'a self, ctx: &EpisodeContext<'a>) -> Result<Box<dyn Actor + 'a>, PolicyError> {
        let memory = memory_batch(ctx.memory).map_err(|e| PolicyError::new("trace", e))?;
        let controller = self
            .model
            .controller(&memory)
            .map_err(|e| PolicyError::new("trace", e))?;
        Ok(Box::new(TracingActor {
            controller,
            traces: &self.traces,
            seed: ctx.episode.seed,
            path: path_in_world(ctx.episode),
        }))
    }
}

/// The memory's path poses in the world frame: the reference's for
/// following, the reference walked back for homing.
fn path_in_world(ep: &Episode) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = ep.reference.poses.iter().map(|p| (p.x, p.y)).collect();
    if ep.task == Task::Home {
        v.reverse();
    }
    v
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [manifest, model, rest @ ..] = &args[..] else {
        return Err("usage: trace_rpf MANIFEST MODEL_DIR [EPISODES]".into());
    };
    let n: usize = rest.first().map_or(Ok(8), |s| s.parse())?;
    let path = PathBuf::from(manifest);
    let mut m = EvalManifest::read(&path)?;
    m.episodes.truncate(n);
    let scenes = resolve::resolve_all(&m, &PathBuf::from("datasets/scenes"), &path)?;
    let policy = Tracing {
        model: RpfModel::load(&PathBuf::from(model), &Device::flex())?,
        traces: Mutex::new(BTreeMap::new()),
    };
    let bootstrap = BootstrapConfig {
        resamples: 1,
        seed: 0,
    };
    let (_, episodes) = run::evaluate(&m, &scenes, &policy, &bootstrap, &|| {})?;
    let traces = policy
        .traces
        .into_inner()
        .map_err(|_| "a tracing actor panicked")?;
    for (e, r) in m.episodes.iter().zip(&episodes) {
        let t = &traces[&e.episode.seed];
        let fmt =
            |f: &dyn Fn(&(f32, usize)) -> String| t.iter().map(f).collect::<Vec<_>>().join(" ");
        #[allow(clippy::print_stdout)]
        {
            println!(
                "episode {} ({}, J = {}): success {}, final distance {:.2} m",
                r.index,
                e.episode.task.as_str(),
                e.episode.j,
                r.metrics.success,
                r.metrics.final_distance
            );
            println!(
                "  action   {}",
                r.actions
                    .iter()
                    .map(|a| format!("{a:>2}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
            println!("  eta      {}", fmt(&|(eta, _)| format!("{:>2.0}", eta)));
            println!("  progress {}", fmt(&|(_, p)| format!("{p:>2}")));
        }
    }
    Ok(())
}
