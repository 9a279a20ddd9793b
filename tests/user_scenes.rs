//! A user's own houses through the `rpf` binary: a bare OBJ + MTL gets a
//! sidecar from `rpf scenes init`, a suite is frozen over three scene
//! directories, replayed with the expert, open loop and RPF (the committed
//! model), and the report shows it; a scene changed after freezing is
//! refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use rpf_scenes::testing::write_open_house;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Run `rpf args...` in `dir`: (success, stdout + stderr).
fn try_rpf(dir: &Path, args: &[&str]) -> (bool, String) {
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
    (out.status.success(), text)
}

fn rpf(dir: &Path, args: &[&str]) -> String {
    let (ok, text) = try_rpf(dir, args);
    assert!(ok, "rpf {} failed:\n{text}", args.join(" "));
    text
}

#[test]
fn a_suite_over_user_scenes_freezes_replays_and_reports() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    // A bare export: OBJ + MTL, no sidecar.
    write_open_house(&d.join("houses/flat-a"), "unused", false).unwrap();
    let out = rpf(d, &["scenes", "init", "--scene", "houses/flat-a"]);
    assert!(
        out.contains("up = \"z\"") && out.contains("units = \"m\""),
        "{out}"
    );
    let sidecar = std::fs::read_to_string(d.join("houses/flat-a/scene.toml")).unwrap();
    assert!(
        sidecar.contains("removable = [\"furniture_*\"]") && sidecar.contains("id = \"flat-a\""),
        "{sidecar}"
    );
    assert!(!sidecar.contains("[spawn]"), "{sidecar}");
    // It loads, and its floor and navigable area are reported.
    let info = rpf(d, &["scenes", "info", "--scene", "houses/flat-a"]);
    assert!(
        info.contains("objects:      20 (6 removable)") && info.contains("% of it navigable"),
        "{info}"
    );
    assert!(!info.contains("warning"), "{info}");
    // init never replaces a sidecar unless told to.
    let (ok, text) = try_rpf(d, &["scenes", "init", "--scene", "houses/flat-a"]);
    assert!(!ok && text.contains("--force"), "{text}");
    assert_eq!(
        std::fs::read_to_string(d.join("houses/flat-a/scene.toml")).unwrap(),
        sidecar
    );
    for id in ["flat-b", "flat-c"] {
        write_open_house(&d.join("houses").join(id), id, true).unwrap();
    }
    let freeze = |name: &str| {
        rpf(
            d,
            &[
                "eval",
                "freeze-scenes",
                "--name",
                name,
                "--scene",
                "houses/flat-a",
                "--scene",
                "houses/flat-b",
                "--scene",
                "houses/flat-c",
                "--episodes-per-scene",
                "2",
                "--out",
                "manifests",
            ],
        )
    };
    let out = freeze("my-flats");
    assert!(
        out.contains("12 episodes in 2 settings on 3 scenes"),
        "{out}"
    );
    let manifest = std::fs::read(d.join("manifests/my-flats.json")).unwrap();
    // Deterministic: freezing again gives the same bytes.
    freeze("again");
    let again = std::fs::read_to_string(d.join("manifests/again.json")).unwrap();
    assert_eq!(
        again.replace("\"again\"", "\"my-flats\""),
        String::from_utf8(manifest).unwrap()
    );
    let model = repo().join("results/runs/feedback/round-12/model");
    let model = model.to_str().unwrap();
    for policy in [
        vec!["--policy", "expert"],
        vec!["--policy", "open-loop"],
        vec!["--policy", "rpf", "--checkpoint", model],
    ] {
        let mut args = vec!["eval", "run", "--manifest", "manifests/my-flats.json"];
        args.extend(policy);
        args.extend(["--out", "results"]);
        rpf(d, &args);
    }
    rpf(
        d,
        &[
            "eval",
            "report",
            "--results",
            "results",
            "--out",
            "results/report",
        ],
    );
    let report = std::fs::read_to_string(d.join("results/report/report.md")).unwrap();
    assert!(
        report.contains("### my-flats")
            && report.contains("Expert")
            && report.contains("Open Loop")
            && report.contains("RPF"),
        "{report}"
    );
    // A scene edited after freezing (a wall colour) no longer matches the
    // manifest.
    let mtl = d.join("houses/flat-b/house.mtl");
    let text = std::fs::read_to_string(&mtl).unwrap();
    std::fs::write(&mtl, text.replace("Kd 0.85 0.84 0.8", "Kd 0.2 0.2 0.2")).unwrap();
    let (ok, text) = try_rpf(
        d,
        &[
            "eval",
            "run",
            "--manifest",
            "manifests/my-flats.json",
            "--policy",
            "expert",
            "--out",
            "results-2",
        ],
    );
    assert!(
        !ok && text.contains("\"flat-b\" has content hash") && text.contains("refusing"),
        "{text}"
    );
}
