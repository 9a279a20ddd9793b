//! The recipe on real tiny data: every phase kind runs and is recorded, a
//! run stopped in every phase and continued ends with the bytes of an
//! uninterrupted one, and a bad recipe is refused before anything is made.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use rpf_dagger::recipe::{
    Choose, MODEL_DIR, PhaseConfig, PhaseKind, RECIPE_FILE, RecipeConfig, RecipeOptions,
    RecipeReport, SelectConfig, run,
};
use rpf_eval::freeze::{SceneSuite, freeze_scenes};
use rpf_eval::manifest::Axis;
use rpf_model::burn::tensor::Device;
use rpf_scenes::Camera;
use rpf_sim::episode::Task;

mod common;
use common::{files, never, stop_after};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Shared inputs: the tiny train and datagen configs pointed at a fixture
/// directory, and a selection suite frozen at the tiny model's resolution.
struct Fixture {
    root: PathBuf,
    train: PathBuf,
    data: PathBuf,
    rollouts: PathBuf,
    suite: PathBuf,
}

fn q(p: &Path) -> String {
    format!("{:?}", p.display().to_string())
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("rpf-recipe-fixture");
        std::fs::create_dir_all(&root).unwrap();
        let scenes = root.join("scenes");
        let train = std::fs::read_to_string(repo().join("configs/train/tiny.toml"))
            .unwrap()
            .replace("\"datasets\"", &q(&root.join("datasets")))
            .replace("\"datasets/scenes\"", &q(&scenes));
        let data = std::fs::read_to_string(repo().join("configs/datagen/tiny.toml"))
            .unwrap()
            .replace("\"datasets/scenes\"", &q(&scenes));
        let rollouts = data
            .replace("name = \"tiny\"", "name = \"tiny-rollouts\"")
            .replace("random_action_rate = 0.2", "random_action_rate = 0.0");
        assert!(rollouts.contains("random_action_rate = 0.0"));
        let f = Fixture {
            train: root.join("train.toml"),
            data: root.join("data.toml"),
            rollouts: root.join("rollouts.toml"),
            suite: root.join("select.json"),
            root,
        };
        std::fs::write(&f.train, train).unwrap();
        std::fs::write(&f.data, data).unwrap();
        std::fs::write(&f.rollouts, rollouts).unwrap();
        // The selection suite: two base episodes per task on a validation house.
        rpf_scenes::house::generate_split(&scenes, rpf_scenes::Split::Val, 0..1, &|| {}).unwrap();
        let house = rpf_scenes::house::house_dir(&scenes, rpf_scenes::Split::Val, 0);
        let suite = SceneSuite {
            name: "select".into(),
            description: "recipe test".into(),
            settings: vec![
                (Task::Follow, Axis::Base, 0.0),
                (Task::Home, Axis::Base, 0.0),
            ],
            episodes_per_scene: 2,
            seed: 5,
        };
        let camera = Camera {
            width: 32,
            height: 32,
            ..Camera::default()
        };
        let m = freeze_scenes(&suite, &[house], &camera).unwrap();
        m.write(&f.suite).unwrap();
        f
    })
}

fn phase(name: &str, kind: PhaseKind, steps: u64, beta: &[f64]) -> PhaseConfig {
    PhaseConfig {
        name: name.into(),
        kind,
        steps,
        beta: beta.to_vec(),
        set: vec!["val.every=2".into(), "checkpoint.every=1".into()],
        fresh_controller: false,
        model: Vec::new(),
        choose: Choose::Best,
        average: false,
    }
}

/// A recipe with every phase kind, a few steps each.
fn recipe() -> RecipeConfig {
    let f = fixture();
    let mut cache = phase("cache", PhaseKind::Cache, 0, &[]);
    cache.set.clear();
    let mut wide = phase("wide", PhaseKind::Frozen, 3, &[]);
    wide.fresh_controller = true;
    wide.model = vec!["model.gru_hidden=48".into()];
    wide.set.push("batch_size=4".into());
    // The last phase takes its own model, whatever the suite says.
    let mut refresh = phase("refresh", PhaseKind::Refresh, 2, &[]);
    refresh.choose = Choose::Last;
    // The DAgger phase also weighs the mean of its start and its round.
    let mut dagger = phase("dagger", PhaseKind::Dagger, 2, &[0.5]);
    dagger.average = true;
    RecipeConfig {
        train: f.train.clone(),
        data: f.data.clone(),
        more_data: Vec::new(),
        // The tiny data has no validation split; its own episodes stand in.
        val_data: Some(f.data.clone()),
        rollouts: Some(f.rollouts.clone()),
        more_rollouts: Vec::new(),
        start_phi: None,
        start_model: None,
        features: f.root.join("features"),
        select: SelectConfig {
            suites: vec![f.suite.clone()],
            scenes: f.root.join("scenes"),
        },
        phase: vec![
            phase("full", PhaseKind::Train, 3, &[]),
            dagger,
            cache,
            wide,
            phase("rounds", PhaseKind::FrozenDagger, 2, &[0.0]),
            refresh,
        ],
    }
}

/// The record without what depends on when and in how many sessions it ran.
fn timeless(mut r: RecipeReport) -> RecipeReport {
    r.wall_s = 0.0;
    r.partial = None;
    if let Some(d) = r.data.as_mut() {
        d.wall_s = 0.0;
    }
    for p in &mut r.phases {
        p.wall_s = 0.0;
        // What the cache already held depends on the sessions, too (and so
        // whether a cache phase found everything made).
        if let Some(c) = p.cache.as_mut() {
            c.computed = 0;
        }
        p.found = false;
    }
    r
}

fn config_path(dir: &Path) -> PathBuf {
    dir.join("recipe.toml")
}

/// Run `cfg` (its config file said to be in `dir`) into `out` without a
/// stop request, as the default variant.
fn run_whole(
    cfg: &RecipeConfig,
    dir: &Path,
    out: &Path,
) -> Result<RecipeReport, rpf_dagger::DaggerError> {
    run(
        cfg,
        &config_path(dir),
        &RecipeOptions::default(),
        out,
        &never(),
        &mut |_| {},
    )
}

#[test]
fn every_phase_kind_runs_and_a_run_stopped_in_every_phase_ends_as_an_uninterrupted_one() {
    let mut cfg = recipe();
    let dir = tempfile::tempdir().unwrap();
    cfg.features = dir.path().join("features");
    let opts = RecipeOptions::default();

    // First stopped at the first poll every time: each call makes one step
    // of progress (a training step, a round's roll-outs, a shard's
    // features, a candidate's validation) and stops at the next chance. It
    // runs first, so that it makes the feature files (of this test's own
    // cache) rather than finding them.
    let parts = dir.path().join("parts");
    let mut stopped_in = std::collections::BTreeSet::new();
    let mut calls = 0;
    let last = loop {
        let r = run(
            &cfg,
            &config_path(dir.path()),
            &opts,
            &parts,
            &stop_after(0),
            &mut |_| {},
        )
        .unwrap();
        if !r.interrupted {
            break r;
        }
        stopped_in.insert(r.partial.unwrap().phase);
        calls += 1;
        assert!(
            calls < 200,
            "a run stopped at every chance makes no progress"
        );
    };
    assert_eq!(
        stopped_in.into_iter().collect::<Vec<_>>(),
        [1, 2, 3, 4, 5, 6],
        "stopped in every phase"
    );

    // Then uninterrupted.

    let whole = dir.path().join("whole");
    let uninterrupted = || {
        run(
            &cfg,
            &config_path(dir.path()),
            &opts,
            &whole,
            &never(),
            &mut |_| {},
        )
        .unwrap()
    };
    let report = uninterrupted();
    assert!(!report.interrupted);
    let kinds: Vec<PhaseKind> = report.phases.iter().map(|p| p.kind).collect();
    assert_eq!(kinds, cfg.phase.iter().map(|p| p.kind).collect::<Vec<_>>());
    let data = report.data.as_ref().unwrap();
    assert_eq!(data.episodes, 8);
    // Each DAgger round added the tiny config's 8 episodes.
    let added: Vec<u64> = report.phases.iter().map(|p| p.new_episodes).collect();
    assert_eq!(added, [0, 8, 0, 0, 8, 0]);
    assert_eq!(report.phases[5].data_episodes, 24);
    // The cache phase and the refresh (which keeps its own model) filled
    // the cache, for two phis.
    let cache = report.phases[2].cache.as_ref().unwrap();
    let refresh = report.phases[5].cache.as_ref().unwrap();
    assert_eq!((cache.shards, refresh.shards), (4, 6));
    assert_ne!(cache.phi, refresh.phi);
    // Phases that can go back choose between their start and their runs;
    // a fresh controller and the first phase cannot.
    // The DAgger phase: its start, its round and their mean.
    let dagger = &report.phases[1];
    assert_eq!(dagger.candidates.len(), 3);
    let mean = &dagger.candidates[2];
    assert_eq!(mean.model, whole.join("2-dagger/average/model"));
    let load = |p: &Path| rpf_model::RpfModel::load(p, &Device::flex()).unwrap();
    let (start, round) = (
        load(&dagger.candidates[0].model),
        load(&dagger.candidates[1].model),
    );
    assert_eq!(
        dagger.candidates[0].model,
        report.phases[0].chosen.as_ref().unwrap().model
    );
    let expected = rpf_model::RpfModel::average(&[(&start, 1.0), (&round, 1.0)]).unwrap();
    assert_eq!(mean.weights_blake3, expected.weights_hash().unwrap());
    assert_ne!(mean.weights_blake3, dagger.candidates[1].weights_blake3);
    assert_eq!(report.phases[3].candidates.len(), 1);
    assert_eq!(report.phases[0].candidates.len(), 1);
    for (p, c) in report.phases.iter().zip(&cfg.phase) {
        let chosen = p.chosen.as_ref().unwrap();
        match (c.choose, p.candidates.last()) {
            (Choose::Best, Some(_)) => {
                let best = p
                    .candidates
                    .iter()
                    .map(|c| c.score)
                    .fold(f64::MIN, f64::max);
                assert_eq!(chosen.score, best, "phase {}", p.name);
            }
            (Choose::Last, Some(last)) => assert_eq!(chosen, last, "phase {}", p.name),
            // The cache phase keeps the model it started from.
            (_, None) => assert_eq!(Some(chosen), report.phases[1].chosen.as_ref()),
        }
    }
    // Choosing the last one validates only it.
    assert_eq!(report.phases[5].candidates.len(), 1);
    // The wider controller holds from its phase on.
    let card = rpf_model::RpfModel::read_card(&whole.join(MODEL_DIR)).unwrap();
    assert_eq!(card.config.gru_hidden, 48);
    let chosen = report.phases[5].chosen.as_ref().unwrap();
    assert_eq!(
        report.model.as_ref().unwrap().weights_blake3,
        chosen.weights_blake3
    );
    assert_eq!(files(&whole.join(MODEL_DIR)), files(&chosen.model));
    let recorded: RecipeReport =
        serde_json::from_slice(&std::fs::read(whole.join(RECIPE_FILE)).unwrap()).unwrap();
    assert_eq!(recorded, report);

    assert_eq!(files(&parts.join(MODEL_DIR)), files(&whole.join(MODEL_DIR)));
    // Paths differ by the output directory only.
    let moved = |r: RecipeReport, from: &Path| {
        let text = serde_json::to_string(&timeless(r)).unwrap();
        text.replace(&from.display().to_string(), "OUT")
    };
    assert_eq!(moved(last, &parts), moved(report.clone(), &whole));
    // Only its cache phase found its work made: by the stopped run, whose
    // feature files it shares.
    let found: Vec<&str> = report
        .phases
        .iter()
        .filter(|p| p.found)
        .map(|p| p.name.as_str())
        .collect();
    assert_eq!(found, ["cache"]);

    // Without its record, a finished run is found again: every phase says
    // its time is not a measurement, and chooses what it chose.
    std::fs::rename(whole.join(RECIPE_FILE), dir.path().join("first.json")).unwrap();
    let again = uninterrupted();
    assert!(again.phases.iter().all(|p| p.found), "{:?}", again.phases);
    for (a, b) in again.phases.iter().zip(&report.phases) {
        assert_eq!(a.chosen, b.chosen, "phase {}", a.name);
    }
    assert_eq!(again.model, report.model);

    // A recipe that continues the finished model: its architecture (the
    // wider controller, which the train config does not name) and all its
    // weights, which the phase may go back to.
    let mut more = recipe();
    more.start_model = Some(whole.join(MODEL_DIR));
    more.phase = vec![phase("more", PhaseKind::Train, 2, &[])];
    let continued = dir.path().join("continued");
    let r = run(
        &more,
        &config_path(dir.path()),
        &opts,
        &continued,
        &never(),
        &mut |_| {},
    )
    .unwrap();
    let started = r.start_model.as_ref().unwrap();
    assert_eq!(
        started.weights_blake3,
        report.model.as_ref().unwrap().weights_blake3
    );
    assert_eq!(r.phases[0].candidates.len(), 2, "the start is a candidate");
    let run_card = rpf_model::RpfModel::read_card(&continued.join("1-more/model")).unwrap();
    assert_eq!(run_card.config.gru_hidden, 48);
    assert_ne!(
        run_card.weights_blake3, started.weights_blake3,
        "the phase trained"
    );
}

#[test]
fn more_data_and_more_rollouts_join_the_expert_data_and_every_round() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    // Longer references in one house: another expert dataset and another
    // roll-out config of each round.
    let long = |name: &str, from: &Path| {
        let text = std::fs::read_to_string(from)
            .unwrap()
            .replace("houses = 2", "houses = 1")
            .replace("j = 10\nt = 14", "j = [12, 16]")
            .replace("episodes_per_shard = 4", "episodes_per_shard = 2");
        let text = text
            .lines()
            .map(|l| {
                if l.starts_with("name = ") {
                    format!("name = \"{name}\"")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(text.contains("j = [12, 16]") && text.contains("houses = 1"));
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    };
    let mut cfg = recipe();
    cfg.features = dir.path().join("features");
    cfg.more_data = vec![long("tiny-long", &f.data)];
    cfg.more_rollouts = vec![long("tiny-long-rollouts", &f.rollouts)];
    cfg.phase = vec![
        phase("full", PhaseKind::Train, 2, &[]),
        phase("dagger", PhaseKind::Dagger, 1, &[0.5, 0.0]),
    ];
    let report = run_whole(&cfg, dir.path(), &dir.path().join("out")).unwrap();
    let data = report.data.as_ref().unwrap();
    // 8 episodes of the tiny config and 2 long ones.
    assert_eq!(data.episodes, 10);
    assert_eq!(data.more.len(), 1);
    let long_data = rpf_shards::DatasetManifest::read(&data.more[0]).unwrap();
    assert_eq!(long_data.rows(), 2);
    // The first phase trained on all of it.
    let run0 = &report.phases[0].runs[0];
    assert_eq!(run0.trained_on_episodes, 10);
    // Each round rolled out both configs: 8 + 2 new episodes, named by
    // config, phase and round.
    assert_eq!(report.phases[1].new_episodes, 20);
    for (k, part) in report.phases[1].runs.iter().enumerate() {
        let r = k + 1;
        let main = part.rollouts.as_ref().unwrap();
        assert_eq!(main.episodes, 8);
        assert_eq!(part.more_rollouts.len(), 1);
        let more = &part.more_rollouts[0];
        assert_eq!(more.episodes, 2);
        assert!(
            more.data
                .ends_with(format!("tiny-long-rollouts-dagger-r{r}.json")),
            "{}",
            more.data.display()
        );
        assert_eq!(part.trained_on_episodes, 10 + 10 * r as u64);
    }
    // Two configs naming the same dataset are refused before anything is made.
    let mut twice = cfg.clone();
    twice.more_rollouts = vec![f.rollouts.clone()];
    let refused = dir.path().join("refused");
    let e = run_whole(&twice, dir.path(), &refused).unwrap_err();
    assert!(e.to_string().contains("names of their own"), "{e}");
    assert!(!refused.exists());
}

#[test]
fn a_bad_recipe_is_refused_before_anything_is_made() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let refused = |cfg: RecipeConfig, what: &str| {
        let e = run_whole(&cfg, dir.path(), &out).unwrap_err();
        let text = format!("{e:#}");
        let chain = std::iter::successors(Some(&e as &dyn std::error::Error), |e| e.source())
            .map(|e| e.to_string())
            .collect::<Vec<_>>()
            .join(": ");
        assert!(
            text.contains(what) || chain.contains(what),
            "{chain} should say {what:?}"
        );
        assert!(!out.exists(), "nothing is written for a refused recipe");
    };
    // A bad value in the last phase's overrides.
    let mut cfg = recipe();
    cfg.phase[5].set.push("optim.lr=-1".into());
    refused(cfg, "optim.lr");
    // An unknown key.
    let mut cfg = recipe();
    cfg.phase[3].set.push("optim.lrr=1".into());
    refused(cfg, "lrr");
    // A missing selection suite.
    let mut cfg = recipe();
    cfg.select.suites = vec![dir.path().join("nowhere.json")];
    refused(cfg, "nowhere.json");
    // A phase of a kind that needs a model first.
    let mut cfg = recipe();
    cfg.phase.remove(0);
    refused(cfg, "needs a model before it");
    // A model to continue that is not there.
    let mut cfg = recipe();
    cfg.start_model = Some(dir.path().join("no-model"));
    refused(cfg, "start_model");
}

#[test]
fn every_committed_recipe_passes_the_checks_made_before_anything_runs() {
    // The recipes and the tried presets kept with the experiments.
    let mut paths = Vec::new();
    for dir in ["configs/recipe", "configs/experiments/recipe"] {
        for entry in std::fs::read_dir(repo().join(dir)).unwrap() {
            paths.push(entry.unwrap().path());
        }
    }
    let mut n = 0;
    for path in paths {
        let mut cfg = RecipeConfig::read(&path).unwrap();
        // Paths in committed configs are relative to the repository root.
        let root = |p: &mut PathBuf| *p = repo().join(&*p);
        root(&mut cfg.train);
        root(&mut cfg.data);
        cfg.more_data.iter_mut().for_each(root);
        cfg.val_data.iter_mut().for_each(root);
        cfg.rollouts.iter_mut().for_each(root);
        cfg.more_rollouts.iter_mut().for_each(root);
        cfg.start_phi.iter_mut().for_each(root);
        cfg.start_model.iter_mut().for_each(root);
        cfg.select.suites.iter_mut().for_each(root);
        for variant in [None, Some(rpf_model::Variant::NoVisualMemory)] {
            let checked = rpf_dagger::recipe::check(&cfg, &path, &RecipeOptions { variant });
            if let (Some(model), Some(_)) = (&cfg.start_model, variant) {
                // A recipe that continues a model has that model's variant:
                // another is refused, the same one (a twin's recipe) is not.
                let card = std::fs::read_to_string(model.join("model.json")).unwrap();
                let twin = card.contains("\"variant\": \"no-visual-memory\"");
                match checked {
                    Ok(()) => assert!(twin, "{}", path.display()),
                    Err(e) => {
                        let e = e.to_string();
                        assert!(!twin && e.contains("cannot continue start_model"), "{e}");
                    }
                }
                continue;
            }
            checked.unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        }
        n += 1;
    }
    assert!(n >= 2);
}
