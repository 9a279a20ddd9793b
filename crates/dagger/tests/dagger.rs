//! DAgger on a real tiny dataset: rounds train on the aggregate of all
//! rounds so far, and an interrupted run continued equals an uninterrupted
//! one.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use rpf_dagger::{DAGGER_FILE, DaggerConfig, DaggerReport, round_dir, run};
use rpf_datagen::config::DatagenConfig;
use rpf_datagen::policy::Behaviour;
use rpf_datagen::run::{self as datagen, RunOptions};
use rpf_shards::DatasetManifest;
use rpf_train::RunRecord;

mod common;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The tiny expert dataset (round 0's data) and its scenes, made once.
struct Fixture {
    root: PathBuf,
    manifest: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("rpf-dagger-fixture");
        let mut cfg = DatagenConfig::read(&repo().join("configs/datagen/tiny.toml")).unwrap();
        cfg.scenes = root.join("scenes");
        let opts = RunOptions {
            datasets: root.join("datasets"),
            manifests: root.join("manifests"),
            ..RunOptions::default()
        };
        let behaviour = Behaviour::expert(cfg.behaviour.random_action_rate);
        datagen::run(&cfg, &behaviour, &opts, &|_| {}).unwrap();
        Fixture {
            manifest: opts.manifest_path(&cfg),
            root,
        }
    })
}

/// Configs in `dir`: the tiny train config on the fixture, roll-outs of
/// the tiny datagen config without random actions, two rounds.
fn config(dir: &Path) -> DaggerConfig {
    let f = fixture();
    let q = |p: &Path| format!("{:?}", p.display().to_string());
    let train = std::fs::read_to_string(repo().join("configs/train/tiny.toml"))
        .unwrap()
        .replace("\"manifests/datasets/tiny.json\"", &q(&f.manifest))
        .replace("\"datasets\"", &q(&f.root.join("datasets")))
        .replace("\"datasets/scenes\"", &q(&f.root.join("scenes")));
    let rollouts = std::fs::read_to_string(repo().join("configs/datagen/tiny.toml"))
        .unwrap()
        .replace("\"datasets/scenes\"", &q(&f.root.join("scenes")))
        .replace("name = \"tiny\"", "name = \"tiny-dagger\"")
        .replace("random_action_rate = 0.2", "random_action_rate = 0.0");
    assert!(rollouts.contains("random_action_rate = 0.0"));
    std::fs::create_dir_all(dir).unwrap();
    let (t, r) = (dir.join("train.toml"), dir.join("rollouts.toml"));
    std::fs::write(&t, train).unwrap();
    std::fs::write(&r, rollouts).unwrap();
    DaggerConfig {
        train: t,
        rollouts: r,
        beta: vec![0.5, 0.0],
        steps: 4,
        round_overrides: vec!["optim.lr=1e-3".into()],
        round0: None,
    }
}

fn weights(dir: &Path) -> Vec<(String, Vec<u8>)> {
    common::files(&dir.join("model"))
}

#[test]
fn each_round_trains_on_the_aggregate_of_all_rounds_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let out = dir.path().join("dagger");
    let report = run(&cfg, &out, &common::never(), &mut |_| {}).unwrap();
    assert!(!report.interrupted);
    assert_eq!(report.rounds.len(), 3);
    let recorded: DaggerReport =
        serde_json::from_slice(&std::fs::read(out.join(DAGGER_FILE)).unwrap()).unwrap();
    assert_eq!(recorded, report);

    let expert = DatasetManifest::read(&fixture().manifest).unwrap();
    let mut total = 0;
    for (k, r) in report.rounds.iter().enumerate() {
        total += r.episodes;
        assert_eq!(
            r.trained_on_episodes, total,
            "round {k} trains on rounds 0..={k}"
        );
        let trained_on = DatasetManifest::read(&r.trained_on).unwrap();
        let names: BTreeSet<String> = trained_on
            .shards
            .iter()
            .map(|s| s.dataset_name(&trained_on.name).to_string())
            .collect();
        let want: BTreeSet<String> = std::iter::once("tiny".to_string())
            .chain((1..=k).map(|i| format!("tiny-dagger-r{i}")))
            .collect();
        assert_eq!(names, want, "round {k}");
        // The round's run recorded exactly that manifest.
        let record: RunRecord =
            serde_json::from_slice(&std::fs::read(r.run.join("run.json")).unwrap()).unwrap();
        assert_eq!(record.dataset.hash, trained_on.hash(), "round {k}");
        assert_eq!(
            r.beta,
            cfg.beta.get(k.wrapping_sub(1)).copied().filter(|_| k > 0)
        );
    }
    assert_eq!(report.rounds[0].episodes, expert.rows());
    assert_eq!(report.rounds[0].rollouts, None);
    for r in &report.rounds[1..] {
        let s = r
            .rollouts
            .as_ref()
            .expect("later rounds record their roll-outs");
        assert_eq!(s.episodes, r.episodes);
        assert!((0.0..=1.0).contains(&s.good_executed));
    }
    // Each round rolled out another model: the shard keys differ.
    let keys = |k: usize| -> BTreeSet<_> {
        DatasetManifest::read(&report.rounds[k].data)
            .unwrap()
            .shards
            .iter()
            .map(|s| s.key)
            .collect()
    };
    assert!(keys(1).is_disjoint(&keys(2)));
    // Later rounds continue the previous model.
    assert_ne!(
        weights(&round_dir(&cfg, &out, 1)),
        weights(&round_dir(&cfg, &out, 2))
    );
}

#[test]
fn a_round_zero_with_phi_from_another_model_starts_later_rounds_from_its_own_model() {
    let dir = tempfile::tempdir().unwrap();
    let record = |run: &Path| -> RunRecord {
        serde_json::from_slice(&std::fs::read(run.join("run.json")).unwrap()).unwrap()
    };
    // phi's source: round 0 of a plain run.
    let mut source = config(&dir.path().join("source"));
    source.beta = vec![0.0];
    source.steps = 2;
    let source_out = dir.path().join("source-dagger");
    run(&source, &source_out, &common::never(), &mut |_| {}).unwrap();
    let phi = round_dir(&source, &source_out, 0).join("model");

    let mut cfg = config(&dir.path().join("phi"));
    let text = std::fs::read_to_string(&cfg.train).unwrap();
    let with_phi = text.replacen(
        "[model]\n",
        &format!("[model]\ninit_phi = {:?}\n", phi.display().to_string()),
        1,
    );
    assert_ne!(with_phi, text);
    std::fs::write(&cfg.train, with_phi).unwrap();
    cfg.beta = vec![0.0];
    cfg.steps = 2;
    let out = dir.path().join("dagger");
    let report = run(&cfg, &out, &common::never(), &mut |_| {}).unwrap();
    assert_eq!(report.rounds.len(), 2);
    let r0 = record(&round_dir(&cfg, &out, 0));
    assert_eq!(r0.init_phi.map(|i| i.dir), Some(phi));
    assert!(r0.init.is_none());
    let r1 = record(&round_dir(&cfg, &out, 1));
    assert_eq!(
        r1.init.map(|i| i.dir),
        Some(round_dir(&cfg, &out, 0).join("model"))
    );
    assert!(r1.init_phi.is_none());
}

#[test]
fn an_interrupted_dagger_run_continued_equals_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let whole = dir.path().join("whole");
    let uninterrupted = run(&cfg, &whole, &common::never(), &mut |_| {}).unwrap();

    let parts = dir.path().join("parts");
    // Round 0 trains 8 steps (one poll each); the stop comes two steps
    // into round 1's training.
    let stop = common::stop_after(10);
    let first = run(&cfg, &parts, &stop, &mut |_| {}).unwrap();
    assert!(first.interrupted);
    assert_eq!(first.rounds.len(), 1, "only round 0 finished");
    let continued = run(&cfg, &parts, &common::never(), &mut |_| {}).unwrap();
    assert!(!continued.interrupted);
    assert_eq!(continued.rounds.len(), uninterrupted.rounds.len());
    for (a, b) in continued.rounds.iter().zip(&uninterrupted.rounds) {
        assert_eq!((a.round, a.beta, a.episodes), (b.round, b.beta, b.episodes));
        assert_eq!(a.trained_on_episodes, b.trained_on_episodes);
        assert_eq!(a.best, b.best, "round {}", a.round);
        assert_eq!(
            weights(&a.run),
            weights(&b.run),
            "round {} weights",
            a.round
        );
    }
}

#[test]
fn every_committed_dagger_config_parses_with_its_train_and_rollout_configs() {
    let dir = repo().join("configs/experiments/dagger");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let cfg = DaggerConfig::read(&path).unwrap();
        // Paths in committed configs are relative to the repository root.
        rpf_train::TrainConfig::read(&repo().join(&cfg.train), &cfg.round_overrides)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let rollouts = DatagenConfig::read(&repo().join(&cfg.rollouts)).unwrap();
        assert_eq!(
            rollouts.behaviour.random_action_rate,
            0.0,
            "{}: DAgger roll-outs take no random actions",
            path.display()
        );
        assert_eq!(
            cfg.beta.last(),
            Some(&0.0),
            "{}: beta reaches 0",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 1);
}

#[test]
fn a_bad_rollout_config_or_round_override_is_refused_before_round_zero_trains() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.round_overrides = vec!["optim.no_such_key=1".into()];
    let out = dir.path().join("dagger");
    let e = run(&cfg, &out, &common::never(), &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("train.toml"), "{e}");
    assert!(!round_dir(&cfg, &out, 0).exists(), "round 0 did not start");
    let mut cfg = config(dir.path());
    cfg.rollouts = dir.path().join("missing.toml");
    let e = run(&cfg, &out, &common::never(), &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.toml"), "{e}");
    assert!(!round_dir(&cfg, &out, 0).exists(), "round 0 did not start");
}
