//! The classical baselines closed-loop on a generated test house.

use std::sync::OnceLock;

use rayon::prelude::*;
use rpf_core::{Stream, wrap_angle};
use rpf_eval::testing::Bed;
use rpf_eval::{ReconstructPolicy, ServoingPolicy};
use rpf_scenes::{Frame, Split, format, house};
use rpf_sim::action::Action;
use rpf_sim::episode::{Episode, EpisodeConfig, Task};
use rpf_sim::policy::Policy;

/// Test house 0, demonstration and execution in world r = 0.5.
fn bed() -> &'static Bed {
    static BED: OnceLock<Bed> = OnceLock::new();
    BED.get_or_init(|| {
        let files = house::generate_house(Split::Test, 0).expect("house");
        let scene = format::load_from(&files).expect("scene");
        Bed::new(scene, 0.5, 0.5)
    })
}

/// Base-setting episodes (J = 30, T = 40) of seeds 0..n at noise `noise`.
fn episodes(task: Task, noise: f64, n: u64) -> Vec<Episode> {
    let config = EpisodeConfig {
        noise,
        ..EpisodeConfig::base(task)
    };
    bed().sample(config, 0..n).expect("episodes")
}

fn successes(policy: &dyn Policy, eps: &[Episode]) -> (usize, Vec<f64>) {
    let mut ok = 0;
    let mut finals = Vec::new();
    for ep in eps {
        let run = bed().run(policy, ep).expect("run");
        ok += usize::from(run.metrics.success);
        finals.push(run.metrics.final_distance);
    }
    (ok, finals)
}

#[test]
fn servoing_follows_without_noise() {
    let eps = episodes(Task::Follow, 0.0, 10);
    let (ok, finals) = successes(&ServoingPolicy::default(), &eps);
    assert!(ok >= 8, "servoing reached {ok}/10 goals: {finals:?}");
}

#[test]
fn reconstruct_follows_without_noise() {
    let eps = episodes(Task::Follow, 0.0, 10);
    let (ok, finals) = successes(&ReconstructPolicy::default(), &eps);
    assert!(ok >= 6, "reconstruct reached {ok}/10 goals: {finals:?}");
}

#[test]
fn reconstruct_rarely_homes() {
    // The map holds the forward-walk views, which the homing robot sees from
    // the other side: like the paper's 0 %, it should almost never succeed.
    let eps = episodes(Task::Home, 0.0, 6);
    let (ok, finals) = successes(&ReconstructPolicy::default(), &eps);
    assert!(ok <= 2, "reconstruct homed {ok}/6: {finals:?}");
}

#[test]
fn reconstruct_localises_reference_views() {
    let bed = bed();
    let policy = ReconstructPolicy::default();
    let mut frame = Frame::for_camera(&policy.config().camera);
    let (mut good, mut total) = (0, 0);
    let mut errors = Vec::new();
    for ep in episodes(Task::Follow, 0.0, 4) {
        let map = policy
            .build_map(&bed.demo_renderer, &ep.reference.poses)
            .expect("map");
        assert!(map.points.len() > 1000, "{} map points", map.points.len());
        assert_eq!(map.views, 5 * 30 + 1);
        for (i, p) in ep.reference.poses.iter().enumerate() {
            let feats = policy
                .view_features(&bed.demo_renderer, p, &mut frame)
                .expect("features");
            let mut rng = Stream::derive("test localise", &[ep.seed, i as u64]);
            total += 1;
            if let Some(est) = policy.localise(&map, &feats, None, &mut rng) {
                let d = est.pose.distance(p);
                let a = wrap_angle(est.pose.theta - p.theta).abs().to_degrees();
                errors.push(d);
                good += usize::from(d < 0.15 && a < 10.0);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(
        good * 10 >= total * 8,
        "{good}/{total} views localised within 0.15 m and 10 deg"
    );
    assert!(median < 0.03, "median position error {median} m");
}

#[test]
fn servoing_refuses_homing() {
    let policy = ServoingPolicy::default();
    let home = &episodes(Task::Home, 0.2, 1)[0];
    let follow = &episodes(Task::Follow, 0.2, 1)[0];
    assert!(!policy.supports(home));
    assert!(policy.supports(follow));
    assert!(bed().run(&policy, home).is_err());
    assert!(ReconstructPolicy::default().supports(home));
}

fn actions(policy: &dyn Policy, ep: &Episode) -> Vec<Action> {
    bed().run(policy, ep).expect("run").rollout.actions
}

#[test]
fn baselines_are_deterministic_across_runs_and_threads() {
    let eps = episodes(Task::Follow, 0.2, 3);
    let servo = ServoingPolicy::default();
    let recon = ReconstructPolicy::default();
    let policies: [&dyn Policy; 2] = [&servo, &recon];
    let run_all = |threads: usize| -> Vec<Vec<Action>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let jobs: Vec<(usize, usize)> = (0..2)
                .flat_map(|p| (0..eps.len()).map(move |e| (p, e)))
                .collect();
            jobs.par_iter()
                .map(|&(p, e)| actions(policies[p], &eps[e]))
                .collect()
        })
    };
    let one = run_all(1);
    let two = run_all(2);
    assert_eq!(one, two);
    // A fresh policy (empty map cache) acts the same as a warm one.
    let fresh = ReconstructPolicy::default();
    assert_eq!(actions(&fresh, &eps[0]), one[eps.len()]);
    assert_eq!(actions(&fresh, &eps[0]), one[eps.len()]);
    assert_eq!(actions(&ServoingPolicy::default(), &eps[1]), one[1]);
}
