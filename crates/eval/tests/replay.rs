//! Replaying the committed tiny manifest.

use std::path::{Path, PathBuf};

use rpf_eval::manifest::EvalManifest;
use rpf_eval::policies::{ExpertEval, OpenLoop};
use rpf_eval::run::{self, EpisodeResult};
use rpf_eval::{EvalError, freeze, resolve};
use rpf_sim::metrics::{BootstrapConfig, aggregate};
use rpf_sim::policy::Policy;

fn tiny_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../manifests/eval/tiny.json")
}

fn replay(
    m: &EvalManifest,
    root: &Path,
    policy: &dyn Policy,
) -> (run::EvalResults, Vec<EpisodeResult>) {
    let scenes = resolve::resolve_all(m, root, &tiny_path()).unwrap();
    run::evaluate(
        m,
        &scenes,
        policy,
        &BootstrapConfig {
            resamples: 200,
            seed: 0,
        },
        &|| {},
    )
    .unwrap()
}

#[test]
fn the_committed_manifest_is_what_freeze_makes() {
    let t = tempfile::tempdir().unwrap();
    let committed = std::fs::read(tiny_path()).unwrap();
    let spec = freeze::suite("tiny").unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let again = freeze::freeze(&spec, t.path(), &m.camera).unwrap();
    assert!(
        again.to_json() == committed,
        "freezing tiny again must give the committed bytes"
    );
}

#[test]
fn noise_free_open_loop_and_the_expert_always_succeed_and_noise_hurts_open_loop() {
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    // Regenerated from seeds in an empty scenes directory, as in a fresh clone.
    let (expert, expert_episodes) = replay(&m, t.path(), &ExpertEval);
    let (open, episodes) = replay(&m, t.path(), &OpenLoop);
    // Accuracy on its own roll-out: the expert's actions are all good;
    // open loop's stop being good once the noise has pushed it off the path.
    assert!(expert_episodes.iter().all(|e| e.good_actions == 1.0));
    for (si, s) in m.settings.iter().enumerate() {
        let e = expert.settings[si].aggregate.unwrap();
        assert_eq!(e.success.value, 1.0, "expert in {}", s.label);
        if s.value == 0.0 {
            assert_eq!(
                open.settings[si].aggregate.unwrap().success.value,
                1.0,
                "noise-free open loop"
            );
        }
    }
    let noisy: Vec<&EpisodeResult> = episodes
        .iter()
        .filter(|e| m.settings[e.setting].value > 0.0)
        .collect();
    let rate = noisy.iter().filter(|e| e.metrics.success).count() as f64 / noisy.len() as f64;
    assert!(rate < 0.7, "open loop under noise n = 0.2 succeeds {rate}");
    let accuracy = noisy.iter().map(|e| e.good_actions).sum::<f64>() / noisy.len() as f64;
    assert!(
        accuracy < 0.95 && accuracy > 0.2,
        "open loop's own-action accuracy {accuracy}"
    );
}

#[test]
fn results_are_byte_identical_on_one_and_two_threads() {
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let (ra, ea) = one.install(|| replay(&m, t.path(), &OpenLoop));
    let (rb, eb) = two.install(|| replay(&m, t.path(), &OpenLoop));
    let (da, db) = (t.path().join("a"), t.path().join("b"));
    let (ja, la) = run::write_results(&da, &ra, &ea).unwrap();
    let (jb, lb) = run::write_results(&db, &rb, &eb).unwrap();
    assert!(std::fs::read(&ja).unwrap() == std::fs::read(&jb).unwrap());
    assert!(std::fs::read(&la).unwrap() == std::fs::read(&lb).unwrap());
    // The files read back, all but the in-memory accuracy on the policy's
    // own roll-out (not written, so results files keep their bytes).
    assert_eq!(run::read_results(&ja).unwrap(), ra);
    let unwritten: Vec<EpisodeResult> = ea
        .iter()
        .map(|e| EpisodeResult {
            good_actions: 0.0,
            ..e.clone()
        })
        .collect();
    assert_eq!(run::read_episodes(&la).unwrap(), unwritten);
    assert!(ea.iter().any(|e| e.good_actions > 0.0));
}

#[test]
fn aggregates_match_the_episode_records() {
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let cfg = BootstrapConfig {
        resamples: 200,
        seed: 0,
    };
    let (r, episodes) = replay(&m, t.path(), &OpenLoop);
    for (si, s) in r.settings.iter().enumerate() {
        let recs: Vec<_> = episodes
            .iter()
            .filter(|e| e.setting == si)
            .map(|e| e.metrics)
            .collect();
        let a = s.aggregate.unwrap();
        assert_eq!(a, aggregate(&recs, &cfg).unwrap());
        let mean_success = recs.iter().filter(|m| m.success).count() as f64 / recs.len() as f64;
        assert!((a.success.value - mean_success).abs() < 1e-12);
        let mut nd: Vec<f64> = recs.iter().map(|m| m.normalised_distance).collect();
        nd.sort_by(f64::total_cmp);
        let median = if nd.len() % 2 == 1 {
            nd[nd.len() / 2]
        } else {
            0.5 * (nd[nd.len() / 2 - 1] + nd[nd.len() / 2])
        };
        assert!((a.median_normalised_distance.value - median).abs() < 1e-12);
        assert!(a.success.lo <= a.success.value && a.success.value <= a.success.hi);
    }
}

#[test]
fn threads_regenerating_the_same_scenes_at_once_all_get_them_whole() {
    // Evaluations running side by side (training's validation in parallel
    // test threads, several runs on one scenes directory) may all find a
    // scene missing and regenerate it at the same moment.
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let hashes: Vec<Vec<rpf_core::ContentHash>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..8)
            .map(|_| {
                s.spawn(|| {
                    m.scenes
                        .iter()
                        .map(|e| {
                            resolve::resolve_scene(e, t.path(), &tiny_path())
                                .unwrap()
                                .content_hash
                        })
                        .collect()
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let expected: Vec<_> = m.scenes.iter().map(|e| e.hash).collect();
    assert!(hashes.iter().all(|h| *h == expected));
    // Each scene is on disk once, whole, and nothing temporary is left.
    for e in &m.scenes {
        let dir = t.path().join(e.split.as_str()).join(&e.id);
        assert_eq!(rpf_scenes::load_scene(&dir).unwrap().content_hash, e.hash);
        let left: Vec<_> = std::fs::read_dir(dir.parent().unwrap())
            .unwrap()
            .map(|d| d.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

#[test]
fn tampered_manifests_and_scenes_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let mut m = EvalManifest::read(&tiny_path()).unwrap();
    // A scene whose files changed since freezing.
    let entry = m.scenes[0].clone();
    resolve::resolve_scene(&entry, t.path(), &tiny_path()).unwrap();
    let obj = t.path().join("test").join(&entry.id).join("scene.obj");
    let mut text = std::fs::read_to_string(&obj).unwrap();
    text.push_str("# edited\n");
    std::fs::write(&obj, text).unwrap();
    match resolve::resolve_scene(&entry, t.path(), &tiny_path()) {
        Err(EvalError::SceneMismatch { scene, .. }) => assert_eq!(scene, entry.id),
        other => panic!("expected a scene mismatch, got {other:?}"),
    }
    // A manifest whose recorded hash was altered.
    m.scenes[1].hash = rpf_core::ContentHash::of_bytes(b"tampered");
    let e = resolve::resolve_scene(&m.scenes[1], &t.path().join("fresh"), &tiny_path())
        .unwrap_err()
        .to_string();
    assert!(e.contains(&m.scenes[1].id) && e.contains("refusing"), "{e}");
    // An episode whose scene hash disagrees with the scene list.
    let bad = t.path().join("bad.json");
    m.write(&bad).unwrap();
    let e = EvalManifest::read(&bad).unwrap_err().to_string();
    assert!(
        e.contains("frozen with scene") && e.contains("bad.json"),
        "{e}"
    );
}

#[test]
fn an_rpf_model_replays_deterministically_from_a_saved_directory() {
    use rpf_model::burn::tensor::Device;
    use rpf_model::{ModelConfig, RpfModel};
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    // Also a model that takes the executed action back as an input: the
    // closed loop hands it over (`Observation::previous`).
    for previous_action in [false, true] {
        let config = ModelConfig {
            conv_widths: vec![4, 8, 8, 8, 8],
            image_height: m.camera.height as usize,
            image_width: m.camera.width as usize,
            previous_action,
            ..ModelConfig::default()
        };
        let dir = t.path().join(format!("model-{previous_action}"));
        RpfModel::new(&config, &Device::flex())
            .unwrap()
            .save(&dir)
            .unwrap();
        let p = rpf_eval::RpfPolicy::load(&dir).unwrap();
        assert_eq!(p.name(), "rpf");
        let root = t.path().join("scenes");
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let (ra, ea) = one.install(|| replay(&m, &root, &p));
        let (rb, eb) = replay(&m, &root, &p);
        assert_eq!(ea.len(), m.episodes.len(), "rpf runs following and homing");
        assert_eq!(ea, eb);
        assert_eq!(ra, rb);
        assert!(ea.iter().all(|e| e.actions.len() == 40));
        // The weights' hash is part of the results key.
        assert_eq!(
            ra.policy.key["weights_blake3"],
            serde_json::json!(p.weights_hash())
        );
    }
}

/// The committed world-change suite replays: in every episode's execution
/// world the goal point is free (the geodesic metrics are measured to it)
/// and reachable from the start, although the demonstration was made in
/// another world variant.
#[test]
fn every_committed_world_change_goal_is_free_and_reachable_in_its_execution_world() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../manifests/eval/world-change.json");
    let m = EvalManifest::read(&path).unwrap();
    let t = tempfile::tempdir().unwrap();
    let scenes = resolve::resolve_all(&m, t.path(), &path).unwrap();
    let mut worlds = std::collections::BTreeMap::new();
    let mut changed = 0;
    for (i, e) in m.episodes.iter().enumerate() {
        let ep = &e.episode;
        changed += usize::from(ep.exec_r != ep.demo_r);
        let world = worlds
            .entry((ep.scene_id.clone(), (ep.exec_r * 1000.0).round() as u32))
            .or_insert_with(|| rpf_sim::world::World::build(&scenes[&ep.scene_id], ep.exec_r));
        let goal = (ep.goal.x, ep.goal.y);
        assert!(
            world.geodesic_field(goal).is_ok(),
            "episode {i}: goal {goal:?} is not free in {} at r = {}",
            ep.scene_id,
            ep.exec_r
        );
        let field = world.cost_field(goal).unwrap();
        assert!(
            world.expert(&field).unwrap().value(&ep.start).is_some(),
            "episode {i}: goal unreachable in {} at r = {}",
            ep.scene_id,
            ep.exec_r
        );
    }
    assert_eq!(changed, 400, "four of the five settings change the world");
}

/// A policy whose actor fails at step 3 of every episode.
struct FailsAtStep3;

struct FailingActor;

impl rpf_sim::policy::Actor for FailingActor {
    fn act(
        &mut self,
        obs: &rpf_sim::policy::Observation<'_>,
    ) -> Result<rpf_sim::Action, rpf_sim::policy::PolicyError> {
        if obs.t == 3 {
            return Err(rpf_sim::policy::PolicyError::new(
                "fails-at-3",
                "controller step failed",
            ));
        }
        Ok(rpf_sim::Action::Forward)
    }
}

impl Policy for FailsAtStep3 {
    fn name(&self) -> String {
        "fails-at-3".into()
    }
    fn key(&self) -> serde_json::Value {
        serde_json::json!({ "policy": "fails-at-3" })
    }
    fn begin<'a>(
        &'a self,
        _ctx: &rpf_sim::policy::EpisodeContext<'a>,
    ) -> Result<Box<dyn rpf_sim::policy::Actor + 'a>, rpf_sim::policy::PolicyError> {
        Ok(Box::new(FailingActor))
    }
}

#[test]
fn a_failing_controller_stops_the_run_naming_the_episode() {
    let t = tempfile::tempdir().unwrap();
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let scenes = resolve::resolve_all(&m, t.path(), &tiny_path()).unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let e = one
        .install(|| {
            run::evaluate(
                &m,
                &scenes,
                &FailsAtStep3,
                &BootstrapConfig::default(),
                &|| {},
            )
        })
        .unwrap_err();
    match &e {
        EvalError::Episode { index, scene, .. } => {
            assert_eq!(*index, 0);
            assert_eq!(scene, &m.episodes[0].episode.scene_id);
        }
        other => panic!("expected an episode error, got {other}"),
    }
    let text = e.to_string();
    assert!(
        text.contains("episode 0") && text.contains("controller step failed"),
        "{text}"
    );
}

#[test]
fn the_pointer_clamp_and_step_poses_are_part_of_a_policy_key_only_when_set() {
    use rpf_model::burn::tensor::Device;
    use rpf_model::{ModelConfig, RpfModel};
    let base = ModelConfig {
        conv_widths: vec![4, 8, 8, 8, 8],
        ..ModelConfig::default()
    };
    let clamped = ModelConfig {
        clamp_pointer: true,
        ..base.clone()
    };
    let policy = |c: &ModelConfig| {
        rpf_eval::RpfPolicy::from_model(RpfModel::new(c, &Device::flex()).unwrap()).unwrap()
    };
    let (a, b) = (policy(&base), policy(&clamped));
    // Same seed, same weights: only the option tells the two apart.
    assert_eq!(a.weights_hash(), b.weights_hash());
    assert!(a.key().get("clamp_pointer").is_none());
    assert!(a.shard_key().get("clamp_pointer").is_none());
    assert_eq!(b.key()["clamp_pointer"], serde_json::json!(true));
    assert_eq!(b.shard_key()["clamp_pointer"], serde_json::json!(true));
    assert_ne!(a.key(), b.key());
    // So are step memory poses.
    let step = policy(&ModelConfig {
        memory_poses: rpf_model::MemoryPoses::Step,
        ..base.clone()
    });
    assert_eq!(a.weights_hash(), step.weights_hash());
    assert!(a.key().get("memory_poses").is_none());
    assert_eq!(step.key()["memory_poses"], serde_json::json!("step"));
    assert_eq!(step.shard_key()["memory_poses"], serde_json::json!("step"));
}

#[test]
fn stop_rules_stay_where_stay_is_weighed_latch_the_stay_and_refuse_unsure_stays() {
    use rpf_eval::policies::{self, PolicyName, StopRule};
    use rpf_model::burn::tensor::Device;
    use rpf_model::{ModelConfig, RpfModel};
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("scenes");
    let m = EvalManifest::read(&tiny_path()).unwrap();
    let config = ModelConfig {
        conv_widths: vec![4, 8, 8, 8, 8],
        image_height: m.camera.height as usize,
        image_width: m.camera.width as usize,
        previous_action: true,
        ..ModelConfig::default()
    };
    let policy = |stop: StopRule| {
        rpf_eval::RpfPolicy::from_model(RpfModel::new(&config, &Device::flex()).unwrap())
            .unwrap()
            .with_stop_rule(stop)
            .unwrap()
    };
    let greedy = policy(StopRule::default());
    assert!(greedy.key().get("stop_threshold").is_none());
    assert!(greedy.key().get("stop_latch").is_none());

    // A threshold below every probability: the robot stays throughout.
    let always = policy(StopRule {
        threshold: Some(1e-6),
        ..StopRule::default()
    });
    assert_eq!(always.weights_hash(), greedy.weights_hash());
    assert_eq!(always.key()["stop_threshold"], serde_json::json!(1e-6_f32));
    assert_ne!(always.key(), greedy.key());
    let (rs, stays) = replay(&m, &root, &always);
    // Both results land in one results directory and the report keeps
    // them apart (same weights, another stop rule).
    let results = t.path().join("results");
    let (rg, eg) = replay(&m, &root, &greedy);
    run::write_results(&results, &rg, &eg).unwrap();
    run::write_results(&results, &rs, &stays).unwrap();
    let collected = rpf_eval::report::collect(&results).unwrap();
    let names: Vec<&String> = collected[&m.name].keys().collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names.iter().any(|n| n.ends_with("stay>=0.00")), "{names:?}");
    for e in &stays {
        assert!(e.actions.iter().all(|&a| a == 0), "{:?}", e.actions);
        assert_eq!(e.metrics.path_length, 0.0);
    }

    // An untrained network gives each action about a quarter: thresholds
    // near it make it stay at some steps and move at others. Where the
    // unlatched policy stays and then moves on, the latched one takes the
    // same actions up to that stay and stays from there on.
    let mut checked = 0;
    for threshold in [0.24, 0.25, 0.26, 0.27, 0.28, 0.3] {
        let free = policy(StopRule {
            threshold: Some(threshold),
            ..StopRule::default()
        });
        let latched = policy(StopRule {
            threshold: Some(threshold),
            latch: true,
            ..StopRule::default()
        });
        assert_eq!(latched.key()["stop_latch"], serde_json::json!(true));
        let (_, ef) = replay(&m, &root, &free);
        let (_, el) = replay(&m, &root, &latched);
        for (f, l) in ef.iter().zip(&el) {
            let Some(k) = f.actions.iter().position(|&a| a == 0) else {
                assert_eq!(f.actions, l.actions);
                continue;
            };
            assert_eq!(f.actions[..=k], l.actions[..=k]);
            assert!(l.actions[k..].iter().all(|&a| a == 0), "{:?}", l.actions);
            if f.actions[k..].iter().any(|&a| a != 0) {
                checked += 1;
            }
        }
    }
    assert!(checked > 0, "no episode stayed and moved on");

    // Thresholds outside (0, 1] and stop rules for classical policies are refused.
    for bad in [0.0, -0.1, 1.5, f32::NAN] {
        let e = rpf_eval::RpfPolicy::from_model(RpfModel::new(&config, &Device::flex()).unwrap())
            .unwrap()
            .with_stop_rule(StopRule {
                threshold: Some(bad),
                ..StopRule::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("stop threshold"), "{e}");
    }
    let e = policies::load_with(
        PolicyName::OpenLoop,
        None,
        StopRule {
            latch: true,
            ..StopRule::default()
        },
    )
    .err()
    .expect("open loop refuses a stop rule");
    assert!(e.to_string().contains("only to learned"), "{e}");

    // A confidence no probability reaches: the robot never stays, and it
    // leaves the greedy policy's path only where that one stays.
    let sure = policy(StopRule {
        confidence: Some(1.0),
        ..StopRule::default()
    });
    assert_eq!(sure.key()["stop_confidence"], serde_json::json!(1.0_f32));
    assert!(sure.key().get("stop_threshold").is_none());
    let (rc, ec) = replay(&m, &root, &sure);
    let mut diverged = 0;
    for (g, c) in eg.iter().zip(&ec) {
        assert!(c.actions.iter().all(|&a| a != 0), "{:?}", c.actions);
        if let Some(k) = g.actions.iter().zip(&c.actions).position(|(a, b)| a != b) {
            assert_eq!(g.actions[k], 0, "{:?} / {:?}", g.actions, c.actions);
            diverged += 1;
        } else {
            assert!(g.actions.iter().all(|&a| a != 0), "{:?}", g.actions);
        }
    }
    assert!(diverged > 0, "the greedy policy never stayed");
    run::write_results(&results, &rc, &ec).unwrap();
    let collected = rpf_eval::report::collect(&results).unwrap();
    assert!(
        collected[&m.name].keys().any(|n| n.ends_with("sure>=1.00")),
        "{:?}",
        collected[&m.name].keys()
    );

    // Confidences outside (0, 1], or above the threshold, are refused.
    for (threshold, confidence, says) in [
        (None, 0.0, "stop confidence"),
        (None, 1.5, "stop confidence"),
        (Some(0.3), 0.5, "above the stop threshold"),
    ] {
        let e = rpf_eval::RpfPolicy::from_model(RpfModel::new(&config, &Device::flex()).unwrap())
            .unwrap()
            .with_stop_rule(StopRule {
                threshold,
                confidence: Some(confidence),
                latch: false,
            })
            .unwrap_err();
        assert!(e.to_string().contains(says), "{e}");
    }
}

#[test]
fn the_flat_suites_hold_the_base_suites_episodes_in_the_flat_houses() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../manifests/eval");
    for (flat, base) in [("flat-follow", "base-follow"), ("flat-home", "base-home")] {
        let spec = freeze::suite(flat).unwrap();
        assert_eq!(spec.episodes_of, Some(base));
        let b = freeze::suite(base).unwrap();
        assert_eq!(
            (
                &spec.settings,
                spec.episodes,
                spec.houses,
                spec.split,
                spec.size
            ),
            (&b.settings, b.episodes, b.houses, b.split, b.size)
        );
        // Another suite's episodes only where the settings and houses match.
        let mut bad = spec.clone();
        bad.episodes_of = Some("noise-follow");
        let t = tempfile::tempdir().unwrap();
        let e = freeze::freeze(&bad, t.path(), &Default::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("noise-follow is not"), "{e}");
        let f = EvalManifest::read(&root.join(format!("{flat}.json"))).unwrap();
        let m = EvalManifest::read(&root.join(format!("{base}.json"))).unwrap();
        assert_eq!(f.scenes.len(), m.scenes.len());
        for (a, b) in f.scenes.iter().zip(&m.scenes) {
            assert_eq!(a.id, b.id.replacen("test-", "test-flat-", 1));
            let (ga, gb) = (a.generator.as_ref().unwrap(), b.generator.as_ref().unwrap());
            assert_eq!((ga.seed, ga.size), (gb.seed, gb.size));
            assert_eq!(ga.style, rpf_scenes::house::HouseStyle::Flat);
            assert_ne!(a.hash, b.hash);
        }
        assert_eq!(f.settings, m.settings);
        assert_eq!(f.episodes.len(), m.episodes.len());
        for (a, b) in f.episodes.iter().zip(&m.episodes) {
            assert_eq!(a.setting, b.setting);
            assert_eq!(
                a.episode.scene_id,
                b.episode.scene_id.replacen("test-", "test-flat-", 1)
            );
            let mut ea = a.episode.clone();
            ea.scene_id = b.episode.scene_id.clone();
            ea.scene_hash = b.episode.scene_hash;
            assert_eq!(ea, b.episode, "{flat}: the same episode as {base}");
        }
    }
}
