//! The crate layers of ARCHITECTURE.md, checked against every crate's
//! manifest: a crate may depend (outside tests) only on the crates below
//! it in its layer table, and datagen and train never depend on each other.

use std::collections::BTreeMap;
use std::path::Path;

/// Each library crate and the internal crates it may depend on.
const LAYERS: &[(&str, &[&str])] = &[
    ("rpf-core", &[]),
    ("rpf-scenes", &["rpf-core"]),
    ("rpf-sim", &["rpf-core", "rpf-scenes"]),
    ("rpf-shards", &["rpf-core"]),
    ("rpf-model", &["rpf-core"]),
    (
        "rpf-datagen",
        &["rpf-core", "rpf-scenes", "rpf-sim", "rpf-shards"],
    ),
    (
        "rpf-eval",
        &["rpf-core", "rpf-scenes", "rpf-sim", "rpf-model"],
    ),
    (
        "rpf-train",
        &[
            "rpf-core",
            "rpf-scenes",
            "rpf-sim",
            "rpf-shards",
            "rpf-model",
            "rpf-eval",
        ],
    ),
    (
        "rpf-dagger",
        &[
            "rpf-core",
            "rpf-scenes",
            "rpf-sim",
            "rpf-shards",
            "rpf-model",
            "rpf-datagen",
            "rpf-eval",
            "rpf-train",
        ],
    ),
    (
        "rpf",
        &[
            "rpf-dagger",
            "rpf-core",
            "rpf-scenes",
            "rpf-sim",
            "rpf-shards",
            "rpf-model",
            "rpf-datagen",
            "rpf-eval",
            "rpf-train",
        ],
    ),
];

fn internal_dependencies(manifest: &Path) -> (String, Vec<String>) {
    let text = std::fs::read_to_string(manifest).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let name = v["package"]["name"].as_str().unwrap().to_string();
    let deps = v
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|t| t.keys().filter(|k| k.starts_with("rpf")).cloned().collect())
        .unwrap_or_default();
    (name, deps)
}

#[test]
fn every_crate_depends_only_on_the_layers_below_it() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let allowed: BTreeMap<&str, &[&str]> = LAYERS.iter().copied().collect();
    let mut seen = Vec::new();
    for entry in std::fs::read_dir(&crates).unwrap() {
        let manifest = entry.unwrap().path().join("Cargo.toml");
        if !manifest.exists() {
            continue;
        }
        let (name, deps) = internal_dependencies(&manifest);
        let ok = allowed
            .get(name.as_str())
            .unwrap_or_else(|| panic!("{name} is not in the layer table of this test"));
        for d in &deps {
            assert!(
                ok.contains(&d.as_str()),
                "{name} depends on {d}, which is not below it (ARCHITECTURE.md): {}",
                manifest.display()
            );
        }
        seen.push(name);
    }
    seen.sort();
    let mut expected: Vec<String> = LAYERS.iter().map(|(n, _)| n.to_string()).collect();
    expected.sort();
    assert_eq!(seen, expected, "every crate is checked");
}

#[test]
fn the_table_itself_keeps_datagen_and_train_apart() {
    let allowed: BTreeMap<&str, &[&str]> = LAYERS.iter().copied().collect();
    assert!(!allowed["rpf-datagen"].contains(&"rpf-train"));
    assert!(!allowed["rpf-train"].contains(&"rpf-datagen"));
    assert!(!allowed["rpf-datagen"].contains(&"rpf-model"));
    assert!(!allowed["rpf-datagen"].contains(&"rpf-eval"));
}
