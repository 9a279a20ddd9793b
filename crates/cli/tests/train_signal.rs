//! `rpf train` stopped by SIGTERM: it saves its state, tells how to resume,
//! exits with 143 (so that `make` stops), and `--resume` finishes the run.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Steps of the run: enough that it is still stepping when the signal
/// arrives, few enough that the resumed run takes seconds.
const STEPS: usize = 60;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rpf(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rpf"));
    c.args(args).current_dir(dir).env("RUST_BACKTRACE", "0");
    c
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

#[test]
fn sigterm_saves_the_state_exits_143_and_resume_finishes_the_run() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let datagen_cfg = repo().join("configs/datagen/tiny.toml");
    let out = rpf(d, &["datagen", "--config", datagen_cfg.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));

    let train_cfg = repo().join("configs/train/tiny.toml");
    let steps = format!("steps={STEPS}");
    let args = [
        "train",
        "--config",
        train_cfg.to_str().unwrap(),
        "--out",
        "run",
        "--set",
        &steps,
        "--set",
        "val.every=0",
        "--set",
        "checkpoint.every=0",
    ];
    let mut child = rpf(d, &args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once a step is logged the signal handlers are installed.
    let metrics = d.join("run/metrics.jsonl");
    let t0 = Instant::now();
    while lines(&metrics) == 0 {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("rpf train ended before its first step: {status}");
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "no step logged");
        std::thread::sleep(Duration::from_millis(2));
    }
    let pid = child.id().to_string();
    let kill = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let said = text(&out);
    assert_eq!(out.status.signal(), None, "it handles SIGTERM: {said}");
    assert_eq!(out.status.code(), Some(143), "{said}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("interrupted by signal 15") && stderr.contains("--resume"),
        "{said}"
    );
    let done = lines(&metrics);
    assert!((1..STEPS).contains(&done), "{done} steps before the signal");
    assert!(d.join("run/checkpoint/state.json").is_file());
    assert!(
        !d.join("run/model").exists(),
        "no model of an unfinished run"
    );

    let out = rpf(d, &["train", "--out", "run", "--resume"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", text(&out));
    assert_eq!(lines(&metrics), STEPS);
    assert!(d.join("run/model/model.json").is_file());
}
