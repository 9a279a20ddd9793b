//! Training on a real (tiny) generated dataset: exact resume, learning,
//! corrupt shards, NaN losses, refused inputs, DAgger continuation.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use rpf_datagen::config::DatagenConfig;
use rpf_datagen::policy::Behaviour;
use rpf_datagen::run::{self as datagen, RunOptions};
use rpf_model::RpfModel;
use rpf_shards::{DatasetManifest, shard_path};
use rpf_train::checkpoint;
use rpf_train::data::DataOrder;
use rpf_train::metrics::{StepRecord, ValRecord, read_jsonl};
use rpf_train::run::{Event, Mode, RunRecord};
use rpf_train::{TrainConfig, TrainError, train};

/// The tiny dataset (2 shards of 4 episodes, 32x32, J = 10, T = 14), made
/// once per test binary with the real generator.
struct Fixture {
    root: PathBuf,
    manifest: PathBuf,
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("rpf-train-fixture");
        let mut cfg = DatagenConfig::read(&repo().join("configs/datagen/tiny.toml")).unwrap();
        cfg.scenes = root.join("scenes");
        let opts = RunOptions {
            datasets: root.join("datasets"),
            manifests: root.join("manifests"),
            ..RunOptions::default()
        };
        let behaviour = Behaviour {
            learned: None,
            beta: 1.0,
            random_action_rate: cfg.behaviour.random_action_rate,
        };
        datagen::run(&cfg, &behaviour, &opts, &|_| {}).unwrap();
        Fixture {
            manifest: opts.manifest_path(&cfg),
            root,
        }
    })
}

/// The tiny train config on the fixture, with overrides.
fn config(datasets: &Path, extra: &[&str]) -> TrainConfig {
    let f = fixture();
    let mut o = vec![
        format!("data.manifest=\"{}\"", f.manifest.display()),
        format!("data.datasets=\"{}\"", datasets.display()),
        format!("val.manifest=\"{}\"", f.manifest.display()),
        format!("val.scenes=\"{}\"", f.root.join("scenes").display()),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    TrainConfig::read(&repo().join("configs/train/tiny.toml"), &o).unwrap()
}

fn datasets() -> PathBuf {
    fixture().root.join("datasets")
}

/// A two-step run into `dir`: a saved model for other runs to start from.
fn two_step_run(dir: &Path) {
    let cfg = config(
        &datasets(),
        &["steps=2", "val.every=0", "checkpoint.every=0"],
    );
    run(&cfg, dir, Mode::Fresh).unwrap();
}

fn run(cfg: &TrainConfig, out: &Path, mode: Mode) -> Result<rpf_train::TrainReport, TrainError> {
    train(cfg, out, mode, &AtomicBool::new(false), &mut |_| {})
}

fn losses(out: &Path) -> Vec<f64> {
    read_jsonl::<StepRecord>(&out.join("metrics.jsonl"))
        .unwrap()
        .iter()
        .map(|r| r.loss)
        .collect()
}

fn leftovers(out: &Path) -> Vec<String> {
    std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n.ends_with(".old"))
        .collect()
}

#[test]
fn interrupted_and_resumed_equals_uninterrupted_loss_for_loss() {
    // Batches of 3 over windows of 4 episodes: batches straddle windows
    // and, at step 3, the epoch boundary; the interruption falls mid-window.
    let cfg = config(
        &datasets(),
        &[
            "steps=6",
            "batch_size=3",
            "checkpoint.every=0",
            "val.every=2",
            "val.closed_loop_episodes=0",
        ],
    );
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    let ra = run(&cfg, &a, Mode::Fresh).unwrap();
    assert_eq!((ra.step, ra.interrupted), (6, false));

    let stop = AtomicBool::new(false);
    let rb = train(&cfg, &b, Mode::Fresh, &stop, &mut |e| {
        if let Event::Step(r) = e
            && r.step == 3
        {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert_eq!((rb.step, rb.interrupted), (3, true));
    let state = checkpoint::read_state(&b.join("checkpoint")).unwrap();
    assert_eq!(state.step, 3);
    assert_eq!(
        (
            state.cursor.epoch,
            state.cursor.window,
            state.cursor.position
        ),
        (1, 0, 1),
        "9 episodes of 8 per epoch consumed"
    );
    assert_eq!(losses(&b).len(), 3);
    let rb = run(&cfg, &b, Mode::Resume).unwrap();
    assert_eq!((rb.step, rb.interrupted), (6, false));

    let (la, lb) = (losses(&a), losses(&b));
    assert_eq!(la.len(), 6);
    assert_eq!(la, lb, "loss sequences must be identical");
    let card = |d: &Path| RpfModel::read_card(&d.join("checkpoint/model")).unwrap();
    assert_eq!(card(&a).weights_blake3, card(&b).weights_blake3);
    let va: Vec<_> = read_jsonl::<ValRecord>(&a.join("val.jsonl")).unwrap();
    let vb: Vec<_> = read_jsonl::<ValRecord>(&b.join("val.jsonl")).unwrap();
    assert_eq!(va.len(), 3);
    let key = |v: &[ValRecord]| v.iter().map(|r| (r.step, r.val_loss)).collect::<Vec<_>>();
    assert_eq!(key(&va), key(&vb));
    assert!(leftovers(&b).is_empty(), "{:?}", leftovers(&b));
    // The same seed makes the same run; another seed another one.
    let c = t.path().join("c");
    let mut other = cfg.clone();
    other.seed = 1;
    run(&other, &c, Mode::Fresh).unwrap();
    assert_ne!(losses(&c), la);
}

#[test]
fn a_short_training_lowers_the_loss_and_validates_in_closed_loop() {
    let cfg = config(
        &datasets(),
        &[
            "steps=40",
            "batch_size=4",
            "optim.warmup_steps=0",
            "optim.schedule=\"constant\"",
            "checkpoint.every=20",
            "val.every=20",
        ],
    );
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let r = run(&cfg, &out, Mode::Fresh).unwrap();
    assert_eq!(r.step, 40);
    let l = losses(&out);
    let first: f64 = l[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = l[l.len() - 5..].iter().sum::<f64>() / 5.0;
    assert!(last < 0.7 * first, "loss {first} -> {last}");
    let steps: Vec<StepRecord> = read_jsonl(&out.join("metrics.jsonl")).unwrap();
    assert!(
        steps
            .iter()
            .all(|s| s.pointer_lag.is_some() && s.episodes_per_s > 0.0)
    );
    assert!(steps.iter().all(|s| (0.0..=1.0).contains(&s.accuracy)));

    let val: Vec<ValRecord> = read_jsonl(&out.join("val.jsonl")).unwrap();
    assert_eq!(val.iter().map(|v| v.step).collect::<Vec<_>>(), vec![20, 40]);
    for v in &val {
        assert!(v.val_loss.unwrap().is_finite());
        let s = v.success.unwrap();
        assert!((0.0..=1.0).contains(&s));
        let tasks: Vec<_> = v
            .closed_loop
            .iter()
            .map(|c| (c.task.as_str(), c.episodes))
            .collect();
        assert_eq!(tasks, vec![("follow", 2), ("home", 2)]);
    }
    assert!(val.iter().any(|v| v.best));
    // The run records what it was made from; its model loads for evaluation.
    let record: RunRecord =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(record.config_hash, cfg.hash());
    let m = DatasetManifest::read(&fixture().manifest).unwrap();
    assert_eq!(record.dataset.hash, m.hash());
    assert!(record.val_episodes_hash.is_some());
    assert!(record.code_version.starts_with("rpf-train "));
    let again = rpf_train::run::run_config(&out).unwrap();
    assert_eq!(again.hash(), cfg.hash());
    let policy = rpf_eval::RpfPolicy::load(&out.join("model")).unwrap();
    let best = val
        .iter()
        .find(|v| v.best && val.iter().filter(|w| w.best).all(|w| w.step <= v.step));
    assert!(best.is_some());

    // DAgger-ready: a new run (e.g. on the next round's manifest) starts
    // from the trained weights.
    let next = t.path().join("next");
    let init = out.join("model");
    let cfg2 = config(
        &datasets(),
        &[
            "steps=2",
            "val.every=0",
            &format!("model.init=\"{}\"", init.display()),
        ],
    );
    run(&cfg2, &next, Mode::Fresh).unwrap();
    let record: RunRecord =
        serde_json::from_slice(&std::fs::read(next.join("run.json")).unwrap()).unwrap();
    assert_eq!(record.init.unwrap().weights_blake3, policy.weights_hash());
    let l2 = losses(&next);
    assert!(
        l2[0] < first,
        "starts from the trained weights: {} vs {first}",
        l2[0]
    );
}

#[test]
fn the_pointer_loss_keeps_the_pointer_on_the_path() {
    let extra = [
        "steps=30",
        "batch_size=4",
        "optim.warmup_steps=0",
        "optim.schedule=\"constant\"",
        "checkpoint.every=0",
        "val.every=0",
    ];
    let errors = |weight: &str| {
        let mut o = extra.to_vec();
        let w = format!("optim.pointer_loss={weight}");
        o.push(&w);
        let cfg = config(&datasets(), &o);
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("run");
        run(&cfg, &out, Mode::Fresh).unwrap();
        let steps: Vec<StepRecord> = read_jsonl(&out.join("metrics.jsonl")).unwrap();
        (cfg, steps)
    };
    let (plain_cfg, plain) = errors("0.0");
    let (cfg, supervised) = errors("1.0");
    // Off by default and then absent from the resolved config, so the runs
    // made before the option existed keep their config hashes.
    assert!(plain.iter().all(|s| s.pointer_loss.is_none()));
    assert!(!plain_cfg.to_toml().contains("pointer_loss"));
    assert!(cfg.to_toml().contains("pointer_loss = 1.0"));
    assert_ne!(plain_cfg.hash(), cfg.hash());
    assert!(supervised.iter().all(|s| s.pointer_loss.is_some()));
    let mean =
        |s: &[StepRecord]| s.iter().map(|r| r.pointer_error.unwrap()).sum::<f64>() / s.len() as f64;
    let tail = |s: &[StepRecord]| mean(&s[s.len() - 10..]);
    assert!(
        tail(&supervised) < 0.5 * tail(&plain),
        "pointer error: {} supervised vs {} plain",
        tail(&supervised),
        tail(&plain)
    );
    assert!(tail(&supervised) < mean(&supervised[..5]));
    // A negative weight is refused.
    let mut o = extra.to_vec();
    o.push("optim.pointer_loss=-1.0");
    let f = fixture();
    let over: Vec<String> = [
        format!("data.manifest=\"{}\"", f.manifest.display()),
        format!("val.manifest=\"{}\"", f.manifest.display()),
    ]
    .into_iter()
    .chain(o.iter().map(|s| s.to_string()))
    .collect();
    let err = TrainConfig::read(&repo().join("configs/train/tiny.toml"), &over).unwrap_err();
    assert!(err.to_string().contains("pointer_loss"), "{err}");
}

#[test]
fn keep_last_keeps_the_final_weights_and_best_the_lowest_validation_loss() {
    let t = tempfile::tempdir().unwrap();
    let weights = |dir: &Path| rpf_eval::RpfPolicy::load(dir).unwrap().weights_hash();
    let mut kept = Vec::new();
    for keep in ["best", "last"] {
        let cfg = config(
            &datasets(),
            &[
                "steps=6",
                "batch_size=2",
                "checkpoint.every=0",
                "val.every=2",
                "val.closed_loop_episodes=0",
                &format!("val.keep=\"{keep}\""),
            ],
        );
        assert_eq!(cfg.to_toml().contains("keep"), keep == "last");
        let out = t.path().join(keep);
        run(&cfg, &out, Mode::Fresh).unwrap();
        let val: Vec<ValRecord> = read_jsonl(&out.join("val.jsonl")).unwrap();
        let final_weights = weights(&out.join("checkpoint/model"));
        let kept_step = val.iter().rev().find(|v| v.best).unwrap().step;
        if keep == "last" {
            assert!(val.iter().all(|v| v.best));
            assert_eq!(weights(&out.join("model")), final_weights);
        } else {
            let lowest = val
                .iter()
                .min_by(|a, b| a.val_loss.unwrap().total_cmp(&b.val_loss.unwrap()))
                .unwrap();
            assert_eq!(kept_step, lowest.step);
            assert_eq!(weights(&out.join("model")) == final_weights, kept_step == 6);
        }
        kept.push(kept_step);
    }
    assert_eq!(kept[1], 6);
}

#[test]
fn every_committed_config_parses_and_validates() {
    let mut n = 0;
    for (dir, train_configs) in [("configs/train", true), ("configs/datagen", false)] {
        for e in std::fs::read_dir(repo().join(dir)).unwrap() {
            let path = e.unwrap().path();
            if path.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            if train_configs {
                TrainConfig::read(&path, &[]).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            } else {
                DatagenConfig::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
            n += 1;
        }
    }
    assert!(n >= 10, "{n} configs");
}

#[test]
fn a_corrupt_shard_stops_training_naming_it_and_keeps_the_checkpoint() {
    // A copy of the dataset whose second shard in the epoch-0 order is damaged.
    let t = tempfile::tempdir().unwrap();
    let copy = t.path().join("datasets");
    let m = DatasetManifest::read(&fixture().manifest).unwrap();
    let src = datasets().join(&m.name);
    let dst = copy.join(&m.name);
    std::fs::create_dir_all(dst.join("shards")).unwrap();
    for e in &m.shards {
        std::fs::copy(shard_path(&src, &e.key), shard_path(&dst, &e.key)).unwrap();
    }
    let cfg = config(&copy, &["steps=10", "checkpoint.every=1", "val.every=0"]);
    let order = DataOrder::new(cfg.seed, m.shards.clone(), 1);
    let bad = order.window_entries(0, 1)[0].clone();
    let bad_path = shard_path(&dst, &bad.key);
    let mut bytes = std::fs::read(&bad_path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&bad_path, bytes).unwrap();

    let out = t.path().join("run");
    let err = run(&cfg, &out, Mode::Fresh).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains(&bad_path.display().to_string()) && msg.contains("hash mismatch"),
        "{msg}"
    );
    // The first window (4 episodes, 2 steps) trained and was checkpointed.
    let dir = checkpoint::find(&out).unwrap();
    let state = checkpoint::read_state(&dir).unwrap();
    assert_eq!(state.step, 2);
    let device = rpf_model::burn::tensor::Device::flex().autodiff();
    let opt = rpf_model::adam();
    checkpoint::read(&dir, &device, opt).unwrap();
    assert_eq!(losses(&out).len(), 2);
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
}

#[test]
fn a_nan_loss_stops_with_a_clear_message_before_any_poisoned_checkpoint() {
    // An absurd learning rate: the first update blows the weights up, the
    // second step's loss is not finite.
    let cfg = config(
        &datasets(),
        &[
            "steps=5",
            "optim.lr=1e20",
            "optim.min_lr=0",
            "optim.warmup_steps=0",
            "optim.schedule=\"constant\"",
            "optim.grad_clip_norm=0",
            "checkpoint.every=1",
            "val.every=0",
        ],
    );
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let err = run(&cfg, &out, Mode::Fresh).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, TrainError::NonFinite { step: 2, .. }),
        "{msg}"
    );
    assert!(
        msg.contains("step 2") && msg.contains("not finite") && msg.contains("last finite loss"),
        "{msg}"
    );
    assert!(msg.contains("checkpoint (step 1) is intact"), "{msg}");
    let state = checkpoint::read_state(&checkpoint::find(&out).unwrap()).unwrap();
    assert_eq!(state.step, 1);
    assert!(state.last_loss.is_finite());
    assert_eq!(losses(&out).len(), 1);
}

#[test]
fn mismatched_inputs_are_refused_with_the_file_named() {
    let t = tempfile::tempdir().unwrap();
    // The model's resolution must be the dataset camera's.
    let cfg = config(
        &datasets(),
        &["model.image_height=64", "model.image_width=64"],
    );
    let out = t.path().join("res");
    let msg = run(&cfg, &out, Mode::Fresh).unwrap_err().to_string();
    assert!(msg.contains("32x32") && msg.contains("64x64"), "{msg}");
    assert!(
        msg.contains(&fixture().manifest.display().to_string()),
        "{msg}"
    );
    assert!(!out.join("run.json").exists());

    // A run directory is not overwritten, and resumes only with its config.
    let cfg = config(&datasets(), &["steps=1", "val.every=0"]);
    let out = t.path().join("run");
    run(&cfg, &out, Mode::Fresh).unwrap();
    let msg = run(&cfg, &out, Mode::Fresh).unwrap_err().to_string();
    assert!(msg.contains("--resume"), "{msg}");
    let changed = config(&datasets(), &["steps=2", "val.every=0"]);
    let msg = run(&changed, &out, Mode::Resume).unwrap_err().to_string();
    assert!(msg.contains("config.toml") && msg.contains("hash"), "{msg}");
    let nothing = t.path().join("nothing");
    let msg = run(&cfg, &nothing, Mode::Resume).unwrap_err().to_string();
    assert!(msg.contains("no run to resume"), "{msg}");
    // A finished run resumes to a no-op.
    let r = run(&cfg, &out, Mode::Resume).unwrap();
    assert_eq!(r.step, 1);
}

#[test]
fn augmentation_is_seeded_the_same_on_one_and_two_threads_and_changes_what_is_learned() {
    let t = tempfile::tempdir().unwrap();
    let aug = [
        "steps=3",
        "val.every=0",
        "checkpoint.every=0",
        "augment.brightness=0.4",
        "augment.contrast=0.3",
        "augment.saturation=0.5",
        "augment.hue=0.1",
        "augment.noise=6.0",
        "augment.blur=0.5",
    ];
    let cfg = config(&datasets(), &aug);
    assert_eq!(cfg.augment.as_ref().unwrap().hue, 0.1);
    let on = |threads: usize, name: &str, cfg: &TrainConfig| {
        let out = t.path().join(name);
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(cfg, &out, Mode::Fresh).unwrap());
        (losses(&out), common_weights(&out.join("model")))
    };
    let one = on(1, "one", &cfg);
    let two = on(2, "two", &cfg);
    assert_eq!(
        one, two,
        "same seed, same augmented steps on 1 and 2 threads"
    );
    // The resolved config records the augmentation.
    let text = std::fs::read_to_string(t.path().join("one/config.toml")).unwrap();
    assert!(
        text.contains("[augment]") && text.contains("blur = 0.5"),
        "{text}"
    );
    // Without it the same steps see other images, so the losses differ.
    let plain = config(&datasets(), &aug[..3]);
    assert!(plain.augment.is_none());
    let none = on(2, "none", &plain);
    assert_ne!(none.0, one.0);
    assert_eq!(none.0.len(), one.0.len());
    // Bad ranges, and augmentation of a frozen phi's cached features, are
    // refused with the setting named.
    let bad = |extra: &[&str]| {
        let mut o = vec![
            format!("data.manifest=\"{}\"", fixture().manifest.display()),
            "augment.hue=0.9".to_string(),
        ];
        o.extend(extra.iter().map(|s| s.to_string()));
        TrainConfig::read(&repo().join("configs/train/tiny.toml"), &o)
            .unwrap_err()
            .to_string()
    };
    let e = bad(&[]);
    assert!(e.contains("augment.hue") && e.contains("tiny.toml"), "{e}");
    let e = bad(&[
        "augment.hue=0.1",
        "model.init=\"x\"",
        "features.cache=\"f\"",
    ]);
    assert!(e.contains("[augment]") && e.contains("[features]"), "{e}");
}

/// Every file of a saved model, by name.
fn common_weights(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn a_frozen_phi_run_trains_all_but_phi_on_cached_features_and_reuses_them() {
    use rpf_train::run::Event as E;
    let t = tempfile::tempdir().unwrap();
    let init = t.path().join("init");
    two_step_run(&init);
    let cache = t.path().join("features");
    let frozen = |steps: &str| {
        config(
            &datasets(),
            &[
                steps,
                "batch_size=3",
                "val.every=0",
                "checkpoint.every=0",
                &format!("model.init=\"{}\"", init.join("model").display()),
                &format!("features.cache=\"{}\"", cache.display()),
            ],
        )
    };
    let cfg = frozen("steps=6");
    let shards = DatasetManifest::read(&fixture().manifest)
        .unwrap()
        .shards
        .len();
    let train_with_events = |out: &Path| {
        let mut seen = Vec::new();
        train(&cfg, out, Mode::Fresh, &AtomicBool::new(false), &mut |e| {
            if let E::Features(f) = e {
                seen.push(f);
            }
        })
        .map(|_| seen)
    };
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    let first = train_with_events(&a).unwrap();
    assert_eq!(first.len(), shards);
    assert!(first.iter().all(|f| f.computed && f.total == shards));

    let start = RpfModel::load(
        &init.join("model"),
        &rpf_model::burn::tensor::Device::flex(),
    )
    .unwrap();
    let end = RpfModel::load(&a.join("model"), &rpf_model::burn::tensor::Device::flex()).unwrap();
    let phi = start.phi_hash().unwrap();
    assert_eq!(end.phi_hash().unwrap(), phi, "phi is frozen");
    assert_ne!(
        end.weights_hash().unwrap(),
        start.weights_hash().unwrap(),
        "the rest trained"
    );
    let files: Vec<PathBuf> = std::fs::read_dir(cache.join(phi.to_hex()))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), shards, "{files:?}");

    // A second run reads every shard's features from the cache and makes
    // the same losses and weights.
    let second = train_with_events(&b).unwrap();
    assert!(second.iter().all(|f| !f.computed), "{second:?}");
    assert_eq!(losses(&a), losses(&b));
    let again = RpfModel::load(&b.join("model"), &rpf_model::burn::tensor::Device::flex()).unwrap();
    assert_eq!(again.weights_hash().unwrap(), end.weights_hash().unwrap());

    // The cached features are phi's: a run of the full network's step on
    // the same batches differs (phi trains there).
    let full = config(
        &datasets(),
        &[
            "steps=6",
            "batch_size=3",
            "val.every=0",
            "checkpoint.every=0",
            &format!("model.init=\"{}\"", init.join("model").display()),
        ],
    );
    let c = t.path().join("c");
    run(&full, &c, Mode::Fresh).unwrap();
    let l = losses(&c);
    assert!(
        (l[0] - losses(&a)[0]).abs() < 1e-4,
        "same first step: {l:?} vs {:?}",
        losses(&a)
    );
    let trained =
        RpfModel::load(&c.join("model"), &rpf_model::burn::tensor::Device::flex()).unwrap();
    assert_ne!(trained.phi_hash().unwrap(), phi);

    // A corrupted feature file stops the run, naming it.
    let mut bytes = std::fs::read(&files[0]).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&files[0], &bytes).unwrap();
    let e = run(&cfg, &t.path().join("d"), Mode::Fresh).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("checksum") && text.contains(&*files[0].to_string_lossy()),
        "{text}"
    );

    // Frozen phi needs the weights to freeze.
    let e = TrainConfig::read(
        &repo().join("configs/train/tiny.toml"),
        &[format!("features.cache=\"{}\"", cache.display())],
    )
    .unwrap_err();
    assert!(e.to_string().contains("model.init"), "{e}");
}

#[test]
fn init_phi_starts_another_variant_from_a_models_phi_and_trains_it_frozen() {
    let t = tempfile::tempdir().unwrap();
    let source = t.path().join("source");
    two_step_run(&source);
    let device = rpf_model::burn::tensor::Device::flex();
    let phi = RpfModel::load(&source.join("model"), &device)
        .unwrap()
        .phi_hash()
        .unwrap();
    let from_phi = |extra: &[&str]| {
        let mut o = vec![
            "steps=3",
            "val.every=0",
            "checkpoint.every=0",
            "model.variant=\"no-visual-memory\"",
        ];
        o.extend_from_slice(extra);
        config(&datasets(), &o)
    };
    let init_phi = format!("model.init_phi=\"{}\"", source.join("model").display());
    let cache = format!("features.cache=\"{}\"", t.path().join("features").display());
    let cfg = from_phi(&[&init_phi, &cache]);
    let out = t.path().join("nvm");
    run(&cfg, &out, Mode::Fresh).unwrap();
    let trained = RpfModel::load(&out.join("model"), &device).unwrap();
    assert_eq!(trained.config().variant, rpf_model::Variant::NoVisualMemory);
    assert_eq!(
        trained.phi_hash().unwrap(),
        phi,
        "phi from the source, frozen"
    );
    let record: RunRecord =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert!(record.init.is_none());
    assert!(record.init_phi.is_some());
    // Without [features] phi starts from the source and trains.
    let free = t.path().join("free");
    run(&from_phi(&[&init_phi]), &free, Mode::Fresh).unwrap();
    let moved = RpfModel::load(&free.join("model"), &device).unwrap();
    assert_ne!(moved.phi_hash().unwrap(), phi);

    // A phi of another shape, or both init and init_phi, are refused.
    let e = run(
        &from_phi(&[&init_phi, "model.feature_dim=8"]),
        &t.path().join("bad"),
        Mode::Fresh,
    )
    .unwrap_err();
    assert!(e.to_string().contains("does not fit"), "{e}");
    assert!(!t.path().join("bad").exists(), "nothing written");
    let both = TrainConfig::read(
        &repo().join("configs/train/tiny.toml"),
        &[
            init_phi.clone(),
            format!("model.init=\"{}\"", source.join("model").display()),
        ],
    )
    .unwrap_err();
    assert!(both.to_string().contains("exclude"), "{both}");
}

#[test]
fn a_keyed_stream_gives_the_same_episodes_and_batches_and_reads_each_shard_once() {
    use rpf_core::ImageSize;
    use rpf_train::data::{
        Cursor, DatasetSource, EpisodeStream, ImageKeys, make_batch, make_batch_with,
    };
    use rpf_train::features::load_features;

    // A copy of the dataset, so that its shards can be taken away.
    let t = tempfile::tempdir().unwrap();
    let copy = t.path().join("datasets");
    let m = DatasetManifest::read(&fixture().manifest).unwrap();
    let (src, dst) = (datasets().join(&m.name), copy.join(&m.name));
    std::fs::create_dir_all(dst.join("shards")).unwrap();
    for e in &m.shards {
        std::fs::copy(shard_path(&src, &e.key), shard_path(&dst, &e.key)).unwrap();
    }
    let image = ImageSize::new(32, 32);
    let source = DatasetSource::new(&m, &copy, image);
    let order = DataOrder::new(7, m.shards.clone(), 1);
    let per_epoch = order.episodes_per_epoch() as usize;
    let mut plain = EpisodeStream::start(order.clone(), source.clone(), Cursor::default()).unwrap();
    let mut keyed = EpisodeStream::keyed(order, source.clone(), Cursor::default()).unwrap();

    let init = t.path().join("init");
    two_step_run(&init);
    let device = rpf_model::burn::tensor::Device::flex();
    let model = RpfModel::load(&init.join("model"), &device).unwrap();
    let cache = load_features(
        &model,
        &m,
        &source,
        &t.path().join("features"),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .unwrap();
    let logits = |batch: &rpf_model::EpisodeBatch| -> Vec<u32> {
        let tensors = model.prepare_cached(batch, &cache).unwrap();
        let v: Vec<f32> = model
            .forward(&tensors)
            .logits
            .into_data()
            .try_into_vec()
            .unwrap();
        v.iter().map(|x| x.to_bits()).collect()
    };

    // The first epoch: the same episodes in the same order, keyed, and
    // batches whose model outputs are the same bits.
    for _ in 0..per_epoch / 3 {
        let p = plain.next_episodes(3).unwrap();
        let k = keyed.next_episodes(3).unwrap();
        assert!(p.keys.is_none());
        let keys = k.keys.clone().expect("a keyed stream gives keys");
        for ((a, b), kb) in p.records.iter().zip(&k.records).zip(&keys) {
            assert_eq!(
                (a.episode, a.seed, &a.actions),
                (b.episode, b.seed, &b.actions)
            );
            assert!(b.ref_images.is_empty() && b.obs_images.is_empty());
            assert_eq!(&ImageKeys::of(a), kb);
            let mut stripped = a.clone();
            stripped.ref_images.clear();
            stripped.obs_images.clear();
            assert_eq!(&stripped, b);
        }
        let pb = make_batch(&p.records).unwrap();
        let kb = make_batch_with(&k.records, Some(&keys)).unwrap();
        assert!(kb.observations.is_empty() && kb.memory.ref_images.is_empty());
        assert_eq!(logits(&pb), logits(&kb));
        // A keyed batch has no pixels for phi.
        let e = model.prepare(&kb).unwrap_err().to_string();
        assert!(e.contains("image keys"), "{e}");
    }
    let rest = per_epoch % 3;
    plain.next_episodes(rest).unwrap();
    keyed.next_episodes(rest).unwrap();

    // With the shards gone, the keyed stream goes on from memory for two
    // more epochs (the next window was already being read, so let both
    // streams take the one after it); the plain one needs the files.
    for e in &m.shards {
        std::fs::remove_file(shard_path(&dst, &e.key)).unwrap();
    }
    let mut ok = 0;
    for _ in 0..2 * per_epoch {
        keyed.next_episode().unwrap();
        ok += 1;
    }
    assert_eq!(ok, 2 * per_epoch);
    let failed = (0..2 * per_epoch).any(|_| plain.next_episode().is_err());
    assert!(failed, "the plain stream reads the shards again");
}
