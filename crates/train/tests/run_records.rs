//! The committed run records (`results/runs/*/`) still resolve: each run's
//! `config.toml` reads back to the hash its `run.json` recorded and writes
//! out to the same bytes, so that `--resume` and the records stay valid.

use std::path::Path;

use rpf_train::run::{self, RunRecord};

#[test]
fn every_committed_run_config_resolves_to_its_recorded_hash_and_bytes() {
    let runs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs");
    let mut n = 0;
    // Runs, and the rounds of DAgger runs (`<run>/round-<k>/`).
    let mut dirs = Vec::new();
    for e in std::fs::read_dir(&runs).unwrap() {
        let dir = e.unwrap().path();
        for r in std::fs::read_dir(&dir).into_iter().flatten() {
            let r = r.unwrap().path();
            if r.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("round-"))
            {
                dirs.push(r);
            }
        }
        dirs.push(dir);
    }
    for dir in dirs {
        let record_path = dir.join(run::RUN_FILE);
        if !record_path.is_file() {
            continue;
        }
        let record: RunRecord =
            serde_json::from_slice(&std::fs::read(&record_path).unwrap()).unwrap();
        let cfg = run::run_config(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        assert_eq!(cfg.hash(), record.config_hash, "{}", dir.display());
        let text = std::fs::read_to_string(dir.join(run::CONFIG_FILE)).unwrap();
        assert_eq!(cfg.to_toml(), text, "{}", dir.display());
        n += 1;
    }
    assert!(n >= 8 + 9 + 4, "{n} run records");
}
