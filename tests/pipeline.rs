//! The whole pipeline at a tiny size, through the `rpf` binary as a user
//! runs it: datagen (with the houses it needs), verification, training,
//! freezing an evaluation, replaying it with the trained model and a
//! baseline, and the report. Every stage's outputs must exist, verify, and
//! replay identically.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Run `rpf args...` in `dir`; panics with its output unless it succeeds.
fn rpf(dir: &Path, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_rpf"))
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("the rpf binary runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "rpf {} failed:\n{text}",
        args.join(" ")
    );
    text
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn the_whole_pipeline_runs_verifies_and_replays_identically() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let datagen_cfg = repo().join("configs/datagen/tiny.toml");
    let train_cfg = repo().join("configs/train/tiny.toml");
    let (datagen_cfg, train_cfg) = (datagen_cfg.to_str().unwrap(), train_cfg.to_str().unwrap());

    // Data: houses are generated on demand, shards and manifest written.
    let out = rpf(d, &["datagen", "--config", datagen_cfg]);
    assert!(out.contains("2 shards built"), "{out}");
    let manifest = d.join("manifests/datasets/tiny.json");
    assert!(manifest.is_file());
    assert!(
        d.join("datasets/scenes/train/train-0000/scene.toml")
            .is_file()
    );
    let out = rpf(
        d,
        &[
            "datagen",
            "verify",
            "--manifest",
            "manifests/datasets/tiny.json",
        ],
    );
    assert!(out.contains("all verify"), "{out}");
    let before = read(&manifest);
    let out = rpf(d, &["datagen", "--config", datagen_cfg]);
    assert!(out.contains("0 shards built, 2 skipped"), "{out}");
    assert_eq!(
        read(&manifest),
        before,
        "a rerun rewrites the same manifest"
    );

    // Training.
    rpf(d, &["train", "--config", train_cfg, "--out", "runs/tiny"]);
    let model = d.join("runs/tiny/model");
    assert!(model.join("model.json").is_file() && model.join("weights.bpk").is_file());
    let metrics = String::from_utf8(read(&d.join("runs/tiny/metrics.jsonl"))).unwrap();
    assert!(metrics.lines().count() >= 8, "{metrics}");
    assert!(metrics.lines().all(|l| l.contains("\"loss\"")));

    let out = rpf(
        d,
        &[
            "train",
            "--config",
            train_cfg,
            "--out",
            "runs/tiny",
            "--resume",
        ],
    );
    assert!(out.contains("finished run (8 steps): skipped"), "{out}");
    assert_eq!(
        read(&d.join("runs/tiny/metrics.jsonl")),
        metrics.as_bytes(),
        "a finished run is left as it is"
    );

    // A DAgger round: the trained model drives the roll-outs (mixed with the
    // expert), into its own dataset whose shard keys name the checkpoint;
    // training continues from the model on the new data.
    let out = rpf(
        d,
        &[
            "datagen",
            "--config",
            datagen_cfg,
            "--policy-checkpoint",
            "runs/tiny/model",
            "--beta",
            "0.5",
            "--name",
            "tiny-dagger1",
        ],
    );
    assert!(out.contains("2 shards built"), "{out}");
    let shard_names = |name: &str| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d.join("datasets").join(name).join("shards"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let (expert_shards, dagger_shards) = (shard_names("tiny"), shard_names("tiny-dagger1"));
    assert_eq!(dagger_shards.len(), 2, "{dagger_shards:?}");
    assert!(
        dagger_shards.iter().all(|s| !expert_shards.contains(s)),
        "the checkpoint enters the shard keys: {expert_shards:?} {dagger_shards:?}"
    );
    let out = rpf(
        d,
        &[
            "datagen",
            "verify",
            "--manifest",
            "manifests/datasets/tiny-dagger1.json",
        ],
    );
    assert!(out.contains("all verify"), "{out}");
    rpf(
        d,
        &[
            "train",
            "--config",
            train_cfg,
            "--set",
            "data.manifest=\"manifests/datasets/tiny-dagger1.json\"",
            "--set",
            "steps=4",
            "--init",
            "runs/tiny/model",
            "--out",
            "runs/tiny-dagger1",
        ],
    );
    assert!(d.join("runs/tiny-dagger1/model/model.json").is_file());
    let record = String::from_utf8(read(&d.join("runs/tiny-dagger1/run.json"))).unwrap();
    assert!(record.contains("tiny-dagger1"), "{record}");

    // The mean of the two models' weights is a model of its own; an
    // existing model is never overwritten.
    let mean_args = [
        "model",
        "average",
        "--model",
        "runs/tiny/model",
        "--model",
        "runs/tiny-dagger1/model",
        "--out",
        "runs/tiny-mean",
    ];
    let out = rpf(d, &mean_args);
    assert!(out.contains("averaged model in runs/tiny-mean"), "{out}");
    let info = rpf(d, &["model", "info", "runs/tiny-mean"]);
    let card: serde_json::Value = serde_json::from_str(&info).unwrap();
    let weights = |dir: &str| {
        let text = String::from_utf8(read(&d.join(dir).join("model.json"))).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()["weights_blake3"].clone()
    };
    assert_eq!(card["weights_blake3"], weights("runs/tiny-mean"));
    assert_ne!(card["weights_blake3"], weights("runs/tiny/model"));
    let before = read(&d.join("runs/tiny-mean/weights.bpk"));
    let again = Command::new(env!("CARGO_BIN_EXE_rpf"))
        .args(mean_args)
        .current_dir(d)
        .output()
        .unwrap();
    assert!(!again.status.success());
    let text = String::from_utf8_lossy(&again.stderr);
    assert!(text.contains("already holds a model"), "{text}");
    assert_eq!(read(&d.join("runs/tiny-mean/weights.bpk")), before);

    // Evaluation: freeze a suite at the model's resolution, replay it twice.
    let out = rpf(
        d,
        &[
            "eval",
            "freeze",
            "--suite",
            "tiny",
            "--resolution",
            "32",
            "--out",
            "manifests/eval",
        ],
    );
    assert!(out.contains("12 episodes"), "{out}");
    let m = "manifests/eval/tiny.json";
    for dir in ["results-a", "results-b"] {
        rpf(
            d,
            &[
                "eval",
                "run",
                "--manifest",
                m,
                "--policy",
                "rpf",
                "--checkpoint",
                "runs/tiny/model",
                "--out",
                dir,
            ],
        );
    }
    rpf(
        d,
        &[
            "eval",
            "run",
            "--manifest",
            m,
            "--policy",
            "open-loop",
            "--out",
            "results-a",
        ],
    );
    let files = |dir: &str| {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d.join(dir).join("tiny"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        v.sort();
        v
    };
    let rpf_files: Vec<PathBuf> = files("results-b");
    assert_eq!(rpf_files.len(), 2, "{rpf_files:?}");
    for f in &rpf_files {
        let twin = d.join("results-a/tiny").join(f.file_name().unwrap());
        assert!(
            read(f) == read(&twin),
            "{} replays identically",
            f.display()
        );
    }
    assert_eq!(files("results-a").len(), 4);
    let out = rpf(
        d,
        &[
            "eval",
            "run",
            "--manifest",
            m,
            "--policy",
            "open-loop",
            "--out",
            "results-a",
        ],
    );
    assert!(out.contains("skipped"), "{out}");

    // Report.
    rpf(
        d,
        &[
            "eval",
            "report",
            "--results",
            "results-a",
            "--out",
            "results-a/report",
        ],
    );
    let report = String::from_utf8(read(&d.join("results-a/report/report.md"))).unwrap();
    assert!(
        report.contains("### tiny") && report.contains("RPF") && report.contains("Open Loop"),
        "{report}"
    );
}
