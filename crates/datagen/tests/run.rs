//! Making datasets: determinism, incrementality, verification, scale-out.

use std::fs;
use std::path::{Path, PathBuf};

use rpf_datagen::config::{DatagenConfig, Houses, Lengths, Noises};
use rpf_datagen::policy::Behaviour;
use rpf_datagen::run::{self, RunOptions};
use rpf_shards::manifest::{DatasetManifest, ShardStatus, shard_path};
use rpf_shards::shard;

fn tiny(root: &Path) -> DatagenConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml");
    let mut cfg = DatagenConfig::read(&path).unwrap();
    cfg.scenes = root.join("scenes");
    cfg
}

fn opts(root: &Path) -> RunOptions {
    RunOptions {
        datasets: root.join("datasets"),
        manifests: root.join("manifests"),
        ..RunOptions::default()
    }
}

fn expert(cfg: &DatagenConfig) -> Behaviour<'static> {
    Behaviour {
        learned: None,
        beta: 1.0,
        random_action_rate: cfg.behaviour.random_action_rate,
    }
}

fn make(cfg: &DatagenConfig, o: &RunOptions) -> run::RunReport {
    run::run(cfg, &expert(cfg), o, &|_| {}).unwrap()
}

fn shard_files(o: &RunOptions, cfg: &DatagenConfig) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = o.dataset_dir(cfg).join("shards");
    let mut v: Vec<_> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let b = fs::read(&p).unwrap();
            (PathBuf::from(p.file_name().unwrap()), b)
        })
        .collect();
    v.sort();
    v
}

fn manifest(o: &RunOptions, cfg: &DatagenConfig) -> String {
    fs::read_to_string(o.manifest_path(cfg)).unwrap()
}

#[test]
fn runs_are_deterministic_across_repeats_and_thread_counts() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let (ca, cb) = (tiny(a.path()), tiny(b.path()));
    let (oa, ob) = (opts(a.path()), opts(b.path()));
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let ra = one.install(|| make(&ca, &oa));
    let rb = two.install(|| make(&cb, &ob));
    assert_eq!(ra.built.len(), 2);
    assert_eq!(rb.built.len(), 2);
    assert!(
        shard_files(&oa, &ca) == shard_files(&ob, &cb),
        "1 and 2 threads give the same bytes"
    );
    assert_eq!(manifest(&oa, &ca), manifest(&ob, &cb));
    // A second run in the same place skips everything and rewrites the same manifest.
    let before = manifest(&oa, &ca);
    let again = make(&ca, &oa);
    assert!(again.built.is_empty());
    assert_eq!(again.skipped, vec![0, 1]);
    assert_eq!(manifest(&oa, &ca), before);
}

#[test]
fn episodes_hold_what_the_schema_promises() {
    let t = tempfile::tempdir().unwrap();
    let cfg = tiny(t.path());
    let o = opts(t.path());
    make(&cfg, &o);
    let m = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    assert_eq!(m.rows(), 8);
    let mut tasks = std::collections::BTreeSet::new();
    for e in &m.shards {
        let rows = shard::read_all(&shard_path(&o.dataset_dir(&cfg), &e.key)).unwrap();
        assert_eq!(rows.len() as u64, e.rows);
        for r in rows {
            let j = cfg.episodes.j.max();
            let steps = cfg.steps(j) as usize;
            let j = j as usize;
            assert_eq!(r.ref_len(), j);
            assert_eq!(r.steps(), steps);
            assert_eq!((r.width, r.height), (32, 32));
            assert_eq!(r.scene_id, e.scenes[0].id);
            assert_eq!(r.scene_hash, e.scenes[0].hash.to_hex());
            // The roll-out starts at the episode's start.
            let s = r.start_world;
            assert!(
                (f64::from(r.poses[0][0]) - s[0]).abs() < 1e-4
                    && (f64::from(r.poses[0][1]) - s[1]).abs() < 1e-4
            );
            // Images are real renders, not blank.
            let distinct: std::collections::BTreeSet<u8> = r.obs_images.iter().copied().collect();
            assert!(distinct.len() > 20);
            assert!(r.ref_poses[0] == [0.0, 0.0, 0.0]);
            // Labels: the expert always has a good action on a reachable path.
            assert!(r.good.iter().all(|&g| g != 0 && g < 16), "{:?}", r.good);
            match r.task.as_str() {
                "follow" => {
                    assert!(!r.homing);
                    assert_eq!(r.path_actions, r.ref_actions);
                }
                "home" => {
                    assert!(r.homing);
                    let mirror = |a: u8| match a {
                        1 => 2,
                        2 => 1,
                        x => x,
                    };
                    let expect: Vec<u8> = r.ref_actions.iter().rev().map(|&a| mirror(a)).collect();
                    assert_eq!(r.path_actions, expect);
                    assert_eq!(r.path_poses[0], [0.0, 0.0, 0.0]);
                }
                other => panic!("task {other}"),
            }
            tasks.insert(r.task.clone());
        }
    }
    assert_eq!(tasks.len(), 2, "the tiny config mixes following and homing");
    // Random actions (20 % of the steps) are often not good ones.
    let st = rpf_datagen::stats::dataset_stats(&m, &o.datasets).unwrap();
    assert_eq!((st.episodes, st.steps), (8, 8 * cfg.steps(10) as u64));
    assert!(st.good_executed < 1.0 && st.good_executed > 0.5, "{st:?}");
}

#[test]
fn a_list_of_lengths_gives_episodes_of_each_with_their_own_t() {
    let t = tempfile::tempdir().unwrap();
    let mut cfg = tiny(t.path());
    cfg.name = "tiny-lengths".into();
    cfg.episodes.j = Lengths::Mix(vec![6, 12]);
    cfg.episodes.t = None;
    cfg.shards_per_house = 2;
    let o = opts(t.path());
    make(&cfg, &o);
    let m = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    let mut lengths = std::collections::BTreeSet::new();
    for e in &m.shards {
        for r in shard::read_all(&shard_path(&o.dataset_dir(&cfg), &e.key)).unwrap() {
            let j = r.ref_len();
            assert!(j == 6 || j == 12, "J = {j}");
            assert_eq!(r.path_actions.len(), j);
            assert_eq!(
                r.steps(),
                rpf_sim::episode::default_steps(j as u32) as usize
            );
            lengths.insert(j);
        }
    }
    assert_eq!(lengths.len(), 2, "16 episodes draw both lengths");
    // A single length is still written as a plain number, so the content
    // of every config made before lists (and its shard keys) is unchanged.
    let one = tiny(t.path());
    assert_eq!(one.episodes.j, Lengths::One(10));
    let text = toml::to_string(&one.episodes).unwrap();
    assert!(text.starts_with("j = 10\n"), "{text}");
}

#[test]
fn a_list_of_noise_factors_gives_episodes_of_each_and_one_factor_keeps_its_shards() {
    let t = tempfile::tempdir().unwrap();
    let one = tiny(t.path());
    let o = opts(t.path());
    // One factor is written as a plain number: the config's content, and so
    // its shard keys, are those of every config made before lists.
    assert_eq!(one.episodes.noise, Noises::One(0.2));
    let text = toml::to_string(&one.episodes).unwrap();
    assert!(text.contains("\nnoise = 0.2\n"), "{text}");
    let mut listed = one.clone();
    listed.episodes.noise = Noises::Mix(vec![0.2]);
    make(&one, &o);
    let before = DatasetManifest::read(&o.manifest_path(&one)).unwrap();
    // A list of one factor gives the same plans: the factor is drawn after
    // everything else, so the draw changes nothing that comes before it.
    let mut plans = 0;
    for shard in 0..2 {
        for e in 0..8 {
            let (a, b) = (
                rpf_datagen::rollout::plan_episode(&one, shard, e),
                rpf_datagen::rollout::plan_episode(&listed, shard, e),
            );
            assert_eq!(
                (a.task, a.seed, a.j, a.noise),
                (b.task, b.seed, b.j, b.noise)
            );
            plans += 1;
        }
    }
    assert_eq!(plans, 16);
    let mut mixed = one.clone();
    mixed.name = "tiny-noises".into();
    mixed.episodes.noise = Noises::Mix(vec![0.1, 0.4]);
    make(&mixed, &o);
    let m = DatasetManifest::read(&o.manifest_path(&mixed)).unwrap();
    let mut seen = std::collections::BTreeMap::new();
    for e in &m.shards {
        for r in shard::read_all(&shard_path(&o.dataset_dir(&mixed), &e.key)).unwrap() {
            assert!(r.noise == 0.1 || r.noise == 0.4, "noise {}", r.noise);
            *seen.entry(r.noise.to_bits()).or_insert(0) += 1;
        }
    }
    assert_eq!(seen.len(), 2, "both factors drawn: {seen:?}");
    // The same episode seeds under another noise: other roll-outs, so
    // other shards than the single-factor config's.
    assert_ne!(m.shards[0].key, before.shards[0].key);
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml"),
    )
    .unwrap();
    for (bad, why) in [
        ("noise = []", "at least one"),
        ("noise = [0.1, 1.5]", "noise = 1.5"),
    ] {
        let err = DatagenConfig::parse(&text.replace("noise = 0.2", bad), Path::new("n.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("n.toml") && err.contains(why), "{bad}: {err}");
    }
}

#[test]
fn a_t_beside_several_lengths_is_refused() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml"),
    )
    .unwrap()
    .replace("j = 10", "j = [10, 20]");
    let err = DatagenConfig::parse(&text, Path::new("lengths.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("lengths.toml") && msg.contains("episodes.t must be left out"),
        "{msg}"
    );
    let ok = text.replace("t = 14\n", "");
    let cfg = DatagenConfig::parse(&ok, Path::new("lengths.toml")).unwrap();
    assert_eq!(cfg.episodes.j, Lengths::Mix(vec![10, 20]));
    let zero = ok.replace("j = [10, 20]", "j = [10, 0]");
    assert!(DatagenConfig::parse(&zero, Path::new("z.toml")).is_err());
    let empty = ok.replace("j = [10, 20]", "j = []");
    assert!(DatagenConfig::parse(&empty, Path::new("e.toml")).is_err());
}

#[test]
fn editing_one_scene_rebuilds_only_its_shards() {
    let t = tempfile::tempdir().unwrap();
    let cfg = tiny(t.path());
    let o = opts(t.path());
    make(&cfg, &o);
    let before = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    // Change one texture byte of house 1.
    let tex = cfg.scenes.join("train/train-0001/textures/wall_0.png");
    let mut b = fs::read(&tex).unwrap();
    let n = b.len();
    b[n - 5] ^= 0x40;
    fs::write(&tex, b).unwrap();
    let untouched = shard_path(&o.dataset_dir(&cfg), &before.shards[0].key);
    let mtime = fs::metadata(&untouched).unwrap().modified().unwrap();
    let r = make(&cfg, &o);
    assert_eq!(r.built, vec![1], "only house 1's shard is rebuilt");
    assert_eq!(r.skipped, vec![0]);
    assert_eq!(
        r.stale.len(),
        1,
        "the old shard of house 1 is reported stale"
    );
    assert_eq!(fs::metadata(&untouched).unwrap().modified().unwrap(), mtime);
    let after = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    assert_eq!(after.shards[0], before.shards[0]);
    assert_ne!(after.shards[1].key, before.shards[1].key);
    // Pruning removes only the stale file.
    let r = run::run(
        &cfg,
        &expert(&cfg),
        &RunOptions {
            prune: true,
            ..o.clone()
        },
        &|_| {},
    )
    .unwrap();
    assert_eq!(r.pruned.len(), 1);
    assert!(!r.pruned[0].exists());
    assert_eq!(shard_files(&o, &cfg).len(), 2);
}

#[test]
fn a_flipped_byte_is_named_by_verify_and_repaired_by_a_rerun() {
    let t = tempfile::tempdir().unwrap();
    let cfg = tiny(t.path());
    let o = opts(t.path());
    make(&cfg, &o);
    let m = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    let dir = o.dataset_dir(&cfg);
    assert!(run::verify(&m, &dir).is_empty());
    let victim = shard_path(&dir, &m.shards[1].key);
    let good = fs::read(&victim).unwrap();
    let mut bad = good.clone();
    bad[good.len() / 2] ^= 1;
    fs::write(&victim, &bad).unwrap();
    let failures = run::verify(&m, &dir);
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].0.index, 1);
    assert!(matches!(failures[0].1, ShardStatus::HashMismatch { .. }));
    let r = make(&cfg, &o);
    assert_eq!(r.built, vec![1]);
    assert!(
        fs::read(&victim).unwrap() == good,
        "the rerun restores the exact bytes"
    );
    fs::remove_file(&victim).unwrap();
    assert!(matches!(run::verify(&m, &dir)[0].1, ShardStatus::Missing));
}

#[test]
fn an_interrupted_run_completes_to_the_same_manifest() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let (ca, cb) = (tiny(a.path()), tiny(b.path()));
    let (oa, ob) = (opts(a.path()), opts(b.path()));
    make(&ca, &oa);
    // A run killed after its first shard: shard 0 complete, a partial
    // temporary file of shard 1, no manifest.
    run::run(
        &cb,
        &expert(&cb),
        &RunOptions {
            shards: Some(0..1),
            ..ob.clone()
        },
        &|_| {},
    )
    .unwrap();
    assert!(!ob.manifest_path(&cb).exists());
    let shards = ob.dataset_dir(&cb).join("shards");
    fs::write(
        shards.join(".partial.parquet.tmp-123-0"),
        b"PAR1 half a shard",
    )
    .unwrap();
    let r = make(&cb, &ob);
    assert_eq!(r.skipped, vec![0]);
    assert_eq!(r.built, vec![1]);
    assert_eq!(manifest(&oa, &ca), manifest(&ob, &cb));
}

#[test]
fn shards_made_by_separate_jobs_gather_into_the_full_manifest() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let (ca, cb) = (tiny(a.path()), tiny(b.path()));
    let (oa, ob) = (opts(a.path()), opts(b.path()));
    make(&ca, &oa);
    for range in [0..1, 1..2] {
        run::run(
            &cb,
            &expert(&cb),
            &RunOptions {
                shards: Some(range),
                ..ob.clone()
            },
            &|_| {},
        )
        .unwrap();
    }
    let m = run::gather(&cb, &expert(&cb), &ob).unwrap();
    assert_eq!(m.shards.len(), 2);
    assert_eq!(manifest(&oa, &ca), manifest(&ob, &cb));
    // Gathering with a shard missing names it.
    fs::remove_file(shard_path(&ob.dataset_dir(&cb), &m.shards[0].key)).unwrap();
    let e = run::gather(&cb, &expert(&cb), &ob).unwrap_err().to_string();
    assert!(
        e.contains("1 shard(s) missing") && e.contains(&m.shards[0].key.to_hex()),
        "{e}"
    );
}

#[test]
fn a_large_house_config_makes_large_houses_with_references_of_60_and_90_actions() {
    use rpf_scenes::house::HouseSize;
    let t = tempfile::tempdir().unwrap();
    let o = opts(t.path());
    let mut large = tiny(t.path());
    large.name = "tiny-large".into();
    large.size = HouseSize::Large;
    large.episodes.j = Lengths::Mix(vec![60, 90]);
    large.episodes.t = None;
    let report = make(&large, &o);
    assert_eq!(report.episodes, 8);
    let m = DatasetManifest::read(&o.manifest_path(&large)).unwrap();
    let ids: Vec<String> = m.shards.iter().map(|s| s.scenes[0].id.clone()).collect();
    assert_eq!(ids, ["train-large-0000", "train-large-0001"]);
    assert!(
        t.path()
            .join("scenes/train/train-large-0001/scene.toml")
            .is_file()
    );
    // Every episode's reference has one of the listed lengths.
    for e in &m.shards {
        for r in shard::read_all(&shard_path(&o.dataset_dir(&large), &e.key)).unwrap() {
            assert!(
                r.ref_len() == 60 || r.ref_len() == 90,
                "J = {}",
                r.ref_len()
            );
        }
    }
    // The size is written only when it is not the default, so every
    // standard config keeps its hash; the two sizes' data differ.
    let plain = tiny(t.path());
    assert!(!toml::to_string(&plain).unwrap().contains("size"));
    assert!(
        toml::to_string(&large)
            .unwrap()
            .contains("size = \"large\"")
    );
    let mut same = tiny(t.path());
    same.size = HouseSize::Large;
    assert_ne!(plain.hash(), same.hash());
}

#[test]
fn styles_add_their_own_houses_and_textured_only_keeps_the_old_shards() {
    use rpf_scenes::house::HouseStyle;
    let t = tempfile::tempdir().unwrap();
    let o = opts(t.path());
    let plain = tiny(t.path());
    make(&plain, &o);
    let before = shard_files(&o, &plain);
    let mut styled = tiny(t.path());
    styled.styles = vec![HouseStyle::Textured, HouseStyle::Painted];
    assert_eq!(styled.total_houses(), 4);
    assert_eq!(styled.shard_count(), 2 * plain.shard_count());
    make(&styled, &o);
    // The textured houses' shards are the same files: same houses, same keys.
    let after = shard_files(&o, &styled);
    assert_eq!(after.len(), 2 * before.len());
    assert!(before.iter().all(|f| after.contains(f)));
    let m = DatasetManifest::read(&o.manifest_path(&styled)).unwrap();
    let ids: Vec<String> = m.shards.iter().map(|s| s.scenes[0].id.clone()).collect();
    assert_eq!(
        ids,
        [
            "train-0000",
            "train-0001",
            "train-painted-0000",
            "train-painted-0001"
        ]
    );
    assert!(
        t.path()
            .join("scenes/train/train-painted-0001/scene.toml")
            .is_file()
    );
    // A config without styles writes none; a style listed twice is refused.
    let text = toml::to_string(&plain).unwrap();
    assert!(!text.contains("styles"), "{text}");
    let src = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml"),
    )
    .unwrap();
    let p = Path::new("configs/datagen/twice.toml");
    let twice = src.replace(
        "houses = 2",
        "houses = 2\nstyles = [\"painted\", \"painted\"]",
    );
    let e = DatagenConfig::parse(&twice, p).unwrap_err().to_string();
    assert!(
        e.contains("painted twice") && e.contains("twice.toml"),
        "{e}"
    );
    let unknown = src.replace("houses = 2", "houses = 2\nstyles = [\"baroque\"]");
    let e = DatagenConfig::parse(&unknown, p).unwrap_err().to_string();
    assert!(e.contains("baroque"), "{e}");
}

#[test]
fn a_list_of_houses_takes_exactly_those_houses_and_a_count_keeps_its_hash() {
    use rpf_datagen::config::Houses;
    let t = tempfile::tempdir().unwrap();
    let o = opts(t.path());
    let plain = tiny(t.path());
    make(&plain, &o);
    let before = shard_files(&o, &plain);
    // A count is written as a plain number, as before lists existed.
    assert!(toml::to_string(&plain).unwrap().contains("houses = 2\n"));
    // [0, 1] is the same houses in the same order: the same shard files.
    let mut listed = tiny(t.path());
    listed.houses = Houses::List(vec![0, 1]);
    make(&listed, &o);
    assert_eq!(shard_files(&o, &listed), before);
    // [3, 1]: house 3, then house 1 (generated as needed), nothing else.
    let mut picked = tiny(t.path());
    picked.name = "tiny-picked".into();
    picked.houses = Houses::List(vec![3, 1]);
    assert_eq!(picked.total_houses(), 2);
    let report = make(&picked, &o);
    assert_eq!(report.episodes, 8);
    let m = DatasetManifest::read(&o.manifest_path(&picked)).unwrap();
    let ids: Vec<String> = m.shards.iter().map(|s| s.scenes[0].id.clone()).collect();
    assert_eq!(ids, ["train-0003", "train-0001"]);
    for e in &m.shards {
        let id = &e.scenes[0].id;
        for r in shard::read_all(&shard_path(&o.dataset_dir(&picked), &e.key)).unwrap() {
            assert_eq!(&r.scene_id, id);
        }
    }
    // The list is read from TOML; an empty list or a house listed twice
    // is refused, naming the file.
    let src = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml"),
    )
    .unwrap();
    let p = Path::new("configs/datagen/listed.toml");
    let cfg = DatagenConfig::parse(&src.replace("houses = 2", "houses = [3, 1]"), p).unwrap();
    assert_eq!(cfg.houses, Houses::List(vec![3, 1]));
    for bad in ["houses = []", "houses = [1, 4, 1]"] {
        let e = DatagenConfig::parse(&src.replace("houses = 2", bad), p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("houses") && e.contains("listed.toml"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn bad_configs_are_refused_with_the_file_name() {
    let p = Path::new("configs/datagen/broken.toml");
    let text = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/datagen/tiny.toml"),
    )
    .unwrap();
    let e = DatagenConfig::parse(&text.replace("homing = 0.5", "homing = 1.5"), p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("episodes.homing = 1.5") && e.contains("broken.toml"),
        "{e}"
    );
    let e = DatagenConfig::parse(&text.replace("houses = 2", "houses = 2\nhouse = 3"), p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown field") && e.contains("broken.toml"),
        "{e}"
    );
    let e = DatagenConfig::parse(
        &text.replace("buckets = [\"far\"]", "buckets = [\"wide\"]"),
        p,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("wide") && e.contains("broken.toml"), "{e}");
}

#[test]
fn a_stay_radius_makes_stay_the_only_good_action_near_the_goal() {
    let t = tempfile::tempdir().unwrap();
    let o = opts(t.path());
    let mut cfg = tiny(t.path());
    cfg.behaviour.random_action_rate = 0.0;
    let mut wide = cfg.clone();
    wide.name = "tiny-stay".into();
    wide.episodes.stay_radius = Some(0.4);
    make(&cfg, &o);
    make(&wide, &o);
    // Without the option the config (and so every key) is what it was.
    assert!(!manifest(&o, &cfg).contains("stay_radius"));
    assert!(manifest(&o, &wide).contains("\"stay_radius\": 0.4"));
    let m = DatasetManifest::read(&o.manifest_path(&wide)).unwrap();
    let plain = DatasetManifest::read(&o.manifest_path(&cfg)).unwrap();
    assert_ne!(m.shards[0].key, plain.shards[0].key);

    let (mut inside, mut outside) = (0, 0);
    for e in &m.shards {
        for r in shard::read_all(&shard_path(&o.dataset_dir(&wide), &e.key)).unwrap() {
            for (i, p) in r.poses.iter().take(r.good.len()).enumerate() {
                let d =
                    (f64::from(p[0]) - r.goal_world[0]).hypot(f64::from(p[1]) - r.goal_world[1]);
                if d <= 0.4 - 1e-4 {
                    inside += 1;
                    assert_eq!(r.good[i], 1, "only stay is good {d:.3} m from the goal");
                    assert_eq!(r.actions[i], 0, "the expert stays {d:.3} m from the goal");
                } else if d > 0.4 + 1e-4 {
                    outside += 1;
                    assert_eq!(r.good[i] & 1, 0, "stay is not good {d:.3} m from the goal");
                }
            }
        }
    }
    assert!(
        inside > 0 && outside > 0,
        "{inside} steps inside, {outside} outside"
    );
    // The expert alone executes only good actions; it stops near the goal.
    let st = rpf_datagen::stats::dataset_stats(&m, &o.datasets).unwrap();
    assert_eq!(st.episodes, 8);
    assert_eq!(st.good_executed, 1.0);
    assert!(st.stays_per_episode > 0.0);
    let mut bad = cfg.clone();
    bad.episodes.stay_radius = Some(0.9);
    let path = t.path().join("bad.toml");
    fs::write(&path, toml::to_string(&bad).unwrap()).unwrap();
    let e = DatagenConfig::read(&path).unwrap_err().to_string();
    assert!(e.contains("stay_radius") && e.contains("bad.toml"), "{e}");
}

/// A scene whose floor is a corridor too narrow for the `far` bucket's
/// clearance (0.40 m): a ring 0.6 m wide between the walls of a 4 x 4 m
/// room and a solid block in its middle.
fn write_corridor(dir: &Path, id: &str) {
    use rpf_scenes::testing::obj_box;
    fs::create_dir_all(dir).unwrap();
    let mut obj = String::from("mtllib corridor.mtl\n");
    let mut v = 1;
    for (name, mat, a, b) in [
        ("floor", "floor", [0.0, 0.0, -0.05], [4.0, 4.0, 0.0]),
        ("wall_s", "wall", [0.0, 0.0, 0.0], [4.0, 0.1, 2.5]),
        ("wall_n", "wall", [0.0, 3.9, 0.0], [4.0, 4.0, 2.5]),
        ("wall_w", "wall", [0.0, 0.1, 0.0], [0.1, 3.9, 2.5]),
        ("wall_e", "wall", [3.9, 0.1, 0.0], [4.0, 3.9, 2.5]),
        ("core", "wall", [0.7, 0.7, 0.0], [3.3, 3.3, 2.5]),
    ] {
        v = obj_box(&mut obj, v, name, mat, a, b);
    }
    fs::write(dir.join("corridor.obj"), obj).unwrap();
    fs::write(
        dir.join("corridor.mtl"),
        "newmtl floor\nKd 0.6 0.5 0.4\nnewmtl wall\nKd 0.9 0.9 0.85\n",
    )
    .unwrap();
    rpf_scenes::init::init(dir, None, Some(id), false).unwrap();
}

#[test]
fn houses_that_cannot_make_episodes_are_all_named_and_the_others_kept() {
    let t = tempfile::tempdir().unwrap();
    let o = opts(t.path());
    let cfg = tiny(t.path());
    // House 1 is a corridor that holds no position 0.40 m from a wall.
    let bad = cfg.house_dir(1);
    write_corridor(&bad, "train-0001");
    let e = run::run(&cfg, &expert(&cfg), &o, &|_| {}).unwrap_err();
    match &e {
        rpf_datagen::DatagenError::Houses { failures, path } => {
            assert_eq!(failures.len(), 1, "{e}");
            assert_eq!(failures[0].index, 1);
            assert_eq!(failures[0].scene_dir, bad);
            assert_eq!(path, &o.manifest_path(&cfg));
        }
        other => panic!("{other}"),
    }
    let text = e.to_string();
    assert!(
        text.contains("house 1 (textured") && text.contains("clearance") && text.contains("houses"),
        "{text}"
    );
    // No manifest was written, but house 0's shard was made and kept: a
    // config without house 1 finds it made.
    assert!(!o.manifest_path(&cfg).exists());
    let mut good = cfg.clone();
    good.houses = Houses::List(vec![0]);
    let report = make(&good, &o);
    assert_eq!(report.skipped, vec![0]);
    assert!(report.built.is_empty());
    // Two bad houses are both named in one error.
    let mut two = cfg.clone();
    two.name = "tiny-two".into();
    two.houses = Houses::List(vec![1, 2]);
    write_corridor(&two.house_dir(1), "train-0002");
    let e = run::run(&two, &expert(&two), &o, &|_| {}).unwrap_err();
    let text = e.to_string();
    assert!(
        text.starts_with("2 house(s)") && text.contains("house 1 (") && text.contains("house 2 ("),
        "{text}"
    );
}
