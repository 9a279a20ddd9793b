//! Episode sampling, homing reversal, closed-loop runs and metrics on a
//! generated house.

use rpf_core::{Pose, wrap_angle};
use rpf_sim::{
    Action, BootstrapConfig, ClearanceBucket, Episode, EpisodeConfig, EpisodeMetrics, ExpertPolicy,
    Sampler, SimError, Simulator, Task, aggregate, default_steps, homing_actions, homing_poses,
    run_episode,
};

use crate::common::{house_world, room};

const PI: f64 = std::f64::consts::PI;

fn sample(task: Task, bucket: ClearanceBucket, exec_r: f64, seed: u64) -> Episode {
    let mut cfg = EpisodeConfig::base(task);
    cfg.bucket = bucket;
    cfg.exec_r = exec_r;
    let mut s = Sampler::new(house_world(0.5), house_world(exec_r), cfg).unwrap();
    s.sample(seed).unwrap().0
}

#[test]
fn homing_reverses_actions_and_poses() {
    use Action::*;
    let actions = [Forward, Left, Forward, Right, Right, Stay];
    assert_eq!(
        homing_actions(&actions),
        vec![Stay, Left, Left, Forward, Right, Forward]
    );
    // Noise-free walk in an empty room, then back.
    let world = room(8.0, 8.0, &[]);
    let mut pose = Pose::new(2.0, 2.0, 0.3);
    let mut poses = vec![pose];
    let walk = [
        Forward, Left, Forward, Forward, Right, Right, Forward, Left, Forward,
    ];
    for a in walk {
        pose = world.step_nominal(&pose, a).pose;
        poses.push(pose);
    }
    let back = homing_poses(&poses);
    assert_eq!(back.len(), poses.len());
    for (b, p) in back.iter().zip(poses.iter().rev()) {
        assert_eq!((b.x, b.y), (p.x, p.y));
        assert!(wrap_angle(b.theta - p.theta - PI).abs() < 1e-12);
    }
    let mut home = back[0];
    for (i, a) in homing_actions(&walk).into_iter().enumerate() {
        home = world.step_nominal(&home, a).pose;
        let want = back[i + 1];
        assert!(
            home.distance(&want) < 1e-9,
            "step {i}: {home:?} vs {want:?}"
        );
        assert!(wrap_angle(home.theta - want.theta).abs() < 1e-9);
    }
}

#[test]
fn default_steps_scale_with_length() {
    assert_eq!(default_steps(30), 40);
    assert_eq!(default_steps(60), 80);
    assert_eq!(default_steps(90), 120);
    let c = EpisodeConfig::base(Task::Follow).with_length(60);
    assert_eq!((c.j, c.t), (60, 80));
}

#[test]
fn reference_paths_are_j_noise_free_optimal_actions() {
    let world = house_world(0.5);
    for seed in 0..6 {
        let ep = sample(Task::Follow, ClearanceBucket::Far, 0.5, seed);
        assert_eq!(ep.reference.actions.len(), 30);
        assert_eq!(ep.reference.poses.len(), 31);
        assert_eq!((ep.j, ep.t), (30, 40));
        assert_eq!(ep.start, ep.reference.poses[0]);
        assert_eq!(ep.goal, ep.reference.poses[30]);
        assert!(!ep.reference.actions.contains(&Action::Stay));
        // The poses are the noise-free outcomes of the actions.
        for (j, a) in ep.reference.actions.iter().enumerate() {
            let s = world.step_nominal(&ep.reference.poses[j], *a);
            assert!(!s.collided);
            assert_eq!(s.pose, ep.reference.poses[j + 1]);
        }
        // Start heading on the lattice.
        let k = ep.start.theta / (PI / 6.0);
        assert!((k - k.round()).abs() < 1e-9);
        assert!(ep.min_clearance >= 0.40 && ClearanceBucket::Far.contains(ep.min_clearance));
        // In the execution world (same variant) the expert needs at most
        // about J actions from the start to the end.
        let f = world.cost_field((ep.goal.x, ep.goal.y)).unwrap();
        let v = world.expert(&f).unwrap().value(&ep.start).unwrap();
        assert!(v <= 34, "V = {v}");
    }
}

#[test]
fn sampling_is_deterministic_and_seeds_differ() {
    let a = sample(Task::Follow, ClearanceBucket::Far, 0.5, 11);
    let b = sample(Task::Follow, ClearanceBucket::Far, 0.5, 11);
    let c = sample(Task::Follow, ClearanceBucket::Far, 0.5, 12);
    assert_eq!(a, b);
    assert_ne!(a.reference, c.reference);
    // Serde round trip, with the documented field layout.
    let json = serde_json::to_value(&a).unwrap();
    assert_eq!(json["task"], "follow");
    assert_eq!(json["bucket"], "far");
    assert!(
        json["reference"]["actions"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v.as_u64().unwrap() < 4)
    );
    assert_eq!(json["reference"]["poses"].as_array().unwrap().len(), 31);
    assert_eq!(json["start"].as_array().unwrap().len(), 3);
    assert_eq!(json["scene_hash"].as_str().unwrap().len(), 64);
    let back: Episode = serde_json::from_value(json).unwrap();
    assert_eq!(back, a);
}

#[test]
fn homing_episodes_start_at_the_end_turned_around() {
    let world = house_world(0.5);
    let f = sample(Task::Follow, ClearanceBucket::Far, 0.5, 3);
    let h = sample(Task::Home, ClearanceBucket::Far, 0.5, 3);
    // Same seed, same reference: the task only changes start and goal.
    assert_eq!(f.reference, h.reference);
    let end = h.reference.poses[30];
    assert_eq!((h.start.x, h.start.y), (end.x, end.y));
    assert!(wrap_angle(h.start.theta - end.theta - PI).abs() < 1e-12);
    assert_eq!(h.goal, h.reference.poses[0]);
    // Open-loop replay of the memory without noise walks the path back.
    let memory = h.memory_actions();
    let path = h.memory_path_poses();
    let mut p = h.start;
    for (i, a) in memory.iter().enumerate() {
        let s = world.step_nominal(&p, *a);
        assert!(!s.collided);
        p = s.pose;
        assert!(p.distance(&path[i + 1]) < 1e-9);
    }
    assert!(p.distance(&h.goal) < 1e-9);
    // Memory images stay the forward-walk views p_0..p_{J-1}, in walk
    // order, for both tasks.
    let views = h.memory_spec().view_poses;
    assert_eq!(views, f.memory_spec().view_poses);
    assert_eq!(views.len(), 30);
    assert_eq!(views[0], h.reference.poses[0]);
    assert_eq!(views[29], h.reference.poses[29]);
}

#[test]
fn buckets_hold_their_clearance() {
    for bucket in ClearanceBucket::ALL {
        for seed in 0..3 {
            let ep = sample(Task::Follow, bucket, 0.5, seed);
            assert!(
                bucket.contains(ep.min_clearance),
                "{bucket}: {}",
                ep.min_clearance
            );
            assert_eq!(ep.bucket, bucket);
        }
    }
}

#[test]
fn world_change_episodes_are_reachable_in_the_execution_world() {
    for exec_r in [0.1, 0.3, 0.7, 0.9] {
        let world = house_world(exec_r);
        for task in [Task::Follow, Task::Home] {
            let ep = sample(task, ClearanceBucket::Far, exec_r, 5);
            assert_eq!((ep.demo_r, ep.exec_r), (0.5, exec_r));
            let f = world.cost_field((ep.goal.x, ep.goal.y)).unwrap();
            assert!(world.expert(&f).unwrap().value(&ep.start).is_some());
            let g = world.geodesic_field((ep.goal.x, ep.goal.y)).unwrap();
            assert!(g.distance(world, ep.start.x, ep.start.y).is_some());
        }
    }
}

#[test]
fn expert_and_open_loop_runs() {
    let world = house_world(0.5);
    let cfg = EpisodeConfig::base(Task::Follow);
    let mut sampler = Sampler::new(world, world, cfg).unwrap();
    let mut expert_records = Vec::new();
    let mut open_records = Vec::new();
    for seed in 0..12 {
        let (ep, _) = sampler.sample(seed).unwrap();
        let ex = world.expert(sampler.exec_field()).unwrap();
        let geo = world.geodesic_field((ep.goal.x, ep.goal.y)).unwrap();
        // The expert under noise 0.2.
        let mut policy = ExpertPolicy::new(ex, seed);
        let run = run_episode(world, &ep, |_, s| Ok::<_, SimError>(policy.act(&s.pose))).unwrap();
        assert_eq!(run.actions.len(), 40);
        assert_eq!(run.poses.len(), 41);
        let again = {
            let mut policy = ExpertPolicy::new(ex, seed);
            run_episode(world, &ep, |_, s| Ok::<_, SimError>(policy.act(&s.pose))).unwrap()
        };
        assert_eq!(run, again, "runs must replay exactly");
        expert_records.push(EpisodeMetrics::of_rollout(world, &geo, &ep.start, &run).unwrap());
        // Open loop without noise: the reference, exactly.
        let mut quiet = ep.clone();
        quiet.noise = 0.0;
        let memory = quiet.memory_actions();
        let open = run_episode(world, &quiet, |t, _| {
            Ok::<_, SimError>(memory.get(t).copied().unwrap_or(Action::Stay))
        })
        .unwrap();
        assert_eq!(&open.poses[..31], &ep.reference.poses[..]);
        assert_eq!(open.collision_count(), 0);
        let m = EpisodeMetrics::of_rollout(world, &geo, &ep.start, &open).unwrap();
        assert!(m.success && m.final_distance < 1e-9);
        open_records.push(m);
    }
    let e = aggregate(&expert_records, &BootstrapConfig::default()).unwrap();
    assert!(e.success.value >= 0.9, "expert success {:?}", e.success);
    let o = aggregate(&open_records, &BootstrapConfig::default()).unwrap();
    assert_eq!(o.success.value, 1.0);
    assert!(o.spl.value > 0.5);
}

#[test]
fn a_detached_run_and_a_resumed_expert_step_on_as_if_never_parted() {
    let world = house_world(0.5);
    let cfg = EpisodeConfig::base(Task::Follow);
    let mut sampler = Sampler::new(world, world, cfg).unwrap();
    for seed in 0..4 {
        let (ep, _) = sampler.sample(seed).unwrap();
        let ex = world.expert(sampler.exec_field()).unwrap();
        let mut policy = ExpertPolicy::new(ex, seed);
        let straight =
            run_episode(world, &ep, |_, s| Ok::<_, SimError>(policy.act(&s.pose))).unwrap();
        // The same run, parted from its world and its tie stream after
        // every step.
        let mut run = Simulator::for_episode(world, &ep).unwrap().detach();
        let mut ties = ExpertPolicy::new(ex, seed).into_ties();
        for t in 0..ep.t {
            let mut policy = ExpertPolicy::resume(ex, ties);
            let a = policy.act(&run.state().pose);
            ties = policy.into_ties();
            if t % 2 == 0 {
                run.step(world, a);
            } else {
                let mut sim = run.attach(world);
                sim.step(a);
                run = sim.detach();
            }
        }
        assert_eq!(run.rollout(), &straight, "seed {seed}");
        assert_eq!(run.state().t, ep.t as usize);
    }
}

#[test]
fn a_detached_sampler_samples_on_as_a_new_one() {
    let world = house_world(0.5);
    let cfg = EpisodeConfig::base(Task::Follow);
    let mut parts = Sampler::new(world, world, cfg).unwrap().detach();
    for seed in 0..6 {
        let mut fresh = Sampler::new(world, world, cfg).unwrap();
        let (want, _) = fresh.sample(seed).unwrap();
        let mut kept = parts.attach(world, world).unwrap();
        let (got, _) = kept.sample(seed).unwrap();
        assert_eq!(got, want, "seed {seed}");
        assert_eq!(kept.exec_field().max_cost(), fresh.exec_field().max_cost());
        parts = kept.detach();
    }
    // Attached to another variant of the house, it refuses.
    let err = parts.attach(world, house_world(0.7)).unwrap_err();
    assert!(err.to_string().contains("other worlds"), "{err}");
}

#[test]
fn a_lazy_execution_field_gives_the_same_episodes_and_labels_along_a_run() {
    let world = house_world(0.5);
    let changed = house_world(0.3);
    for (task, exec) in [
        (Task::Follow, world),
        (Task::Home, world),
        (Task::Follow, changed),
    ] {
        let mut cfg = EpisodeConfig::base(task);
        cfg.exec_r = exec.r;
        let mut full = Sampler::new(world, exec, cfg).unwrap();
        let mut lazy = Sampler::new(world, exec, cfg)
            .unwrap()
            .with_lazy_exec_field(true)
            .detach()
            .attach(world, exec)
            .unwrap();
        let mut field = rpf_sim::CostField::new();
        for seed in 0..4 {
            let (want, _) = full.sample(seed).unwrap();
            let (got, _) = lazy.sample(seed).unwrap();
            assert_eq!(got, want, "{task:?} seed {seed}");
            lazy.swap_exec_field(&mut field);
            assert!(!field.is_complete(), "the lazy search stopped early");
            assert!(full.exec_field().is_complete());
            // Along a noisy expert run with random actions, the labels at
            // every pose are the complete field's.
            let complete = exec.expert(full.exec_field()).unwrap();
            let mut run = Simulator::for_episode(exec, &got).unwrap();
            let mut rng = rpf_core::Stream::derive("lazy run", &[seed]);
            for _ in 0..got.t {
                let pose = run.state().pose;
                exec.ensure_expert_at(&mut field, &pose).unwrap();
                let here = exec.expert(&field).unwrap().value_and_good(&pose);
                assert_eq!(here, complete.value_and_good(&pose));
                let a = Action::from_code(rng.index(4) as u8).unwrap();
                run.step(a);
            }
        }
    }
}

#[test]
fn episodes_refuse_other_worlds() {
    let ep = sample(Task::Follow, ClearanceBucket::Far, 0.5, 0);
    let other = room(6.0, 6.0, &[]);
    assert!(run_episode(&other, &ep, |_, _| Ok::<_, SimError>(Action::Stay)).is_err());
    assert!(
        run_episode(house_world(0.9), &ep, |_, _| Ok::<_, SimError>(
            Action::Stay
        ))
        .is_err()
    );
    assert!(Sampler::new(house_world(0.5), &other, EpisodeConfig::base(Task::Home)).is_err());
}

#[test]
fn long_references_for_the_length_sweep() {
    // 2x and 3x references need long walks: a 16 x 12 m room split by
    // three walls into a serpentine corridor (about 55 m end to end).
    let walls = [
        [0.0, 2.9, 13.5, 3.1],
        [2.5, 5.9, 16.0, 6.1],
        [0.0, 8.9, 13.5, 9.1],
    ];
    let world = room(16.0, 12.0, &walls);
    for j in [60, 90] {
        let cfg = EpisodeConfig::base(Task::Follow).with_length(j);
        let mut s = Sampler::new(&world, &world, cfg).unwrap();
        let (ep, _) = s.sample(1).unwrap();
        assert_eq!(ep.reference.actions.len(), j as usize);
        assert_eq!(ep.reference.poses.len(), j as usize + 1);
        assert_eq!(ep.t, default_steps(j));
        let f = world.cost_field((ep.goal.x, ep.goal.y)).unwrap();
        assert!(world.expert(&f).unwrap().value(&ep.start).is_some());
    }
}
