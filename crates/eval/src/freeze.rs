//! Evaluation suites and freezing them into manifests.
//!
//! Every suite samples its episodes on held-out test houses with the
//! simulator's episode sampler, from seeds derived from the suite name, so
//! `rpf eval freeze` is deterministic; the manifests are then committed and
//! replayed, never re-sampled. [`validation_suite`] samples a small set on
//! validation houses instead, for closed-loop checks during training.

use std::collections::BTreeMap;
use std::path::Path;

use rpf_core::Stream;
use rpf_scenes::house::{self, HouseSize, HouseStyle};
use rpf_scenes::{Camera, Scene, Split, format};
use rpf_sim::episode::{ClearanceBucket, EpisodeConfig, Sampler, Task, default_steps};
use rpf_sim::world::World;

use crate::error::EvalError;
pub use crate::manifest::Axis;
use crate::manifest::{EVAL_FORMAT, EvalEpisode, EvalManifest, SceneEntry, Setting};

/// Base reference length.
pub const BASE_J: u32 = 30;
/// Base actuation noise.
pub const BASE_NOISE: f64 = 0.2;

/// The suites by name, for the command line (`all`: every suite).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "kebab-case")]
pub enum SuiteChoice {
    /// Every suite.
    All,
    /// A dozen episodes for the tests.
    Tiny,
    /// The base table, following.
    BaseFollow,
    /// The base table, homing.
    BaseHome,
    /// Actuation noise sweep, following.
    NoiseFollow,
    /// Actuation noise sweep, homing.
    NoiseHome,
    /// References closer to obstacles.
    ObstacleFollow,
    /// Longer paths on large houses.
    LengthFollow,
    /// The base table in open-plan flats, a style kept out of training,
    /// following.
    OpenFollow,
    /// The same, homing.
    OpenHome,
    /// The base-follow episodes in the test houses with mean colours for
    /// textures.
    FlatFollow,
    /// The same, homing.
    FlatHome,
    /// Execution in changed worlds.
    WorldChange,
}

impl SuiteChoice {
    /// The chosen suites, in [`suites`] order.
    pub fn specs(self) -> Vec<SuiteSpec> {
        let name = match self {
            SuiteChoice::All => return suites(),
            SuiteChoice::Tiny => "tiny",
            SuiteChoice::BaseFollow => "base-follow",
            SuiteChoice::BaseHome => "base-home",
            SuiteChoice::NoiseFollow => "noise-follow",
            SuiteChoice::NoiseHome => "noise-home",
            SuiteChoice::ObstacleFollow => "obstacle-follow",
            SuiteChoice::LengthFollow => "length-follow",
            SuiteChoice::OpenFollow => "open-follow",
            SuiteChoice::OpenHome => "open-home",
            SuiteChoice::FlatFollow => "flat-follow",
            SuiteChoice::FlatHome => "flat-home",
            SuiteChoice::WorldChange => "world-change",
        };
        suites().into_iter().filter(|s| s.name == name).collect()
    }
}

/// A suite: which settings, how many episodes, on which houses.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteSpec {
    /// Name (also the manifest's file stem).
    pub name: &'static str,
    /// What it measures.
    pub description: &'static str,
    /// Settings: (task, axis, value).
    pub settings: Vec<(Task, Axis, f64)>,
    /// Episodes per setting.
    pub episodes: usize,
    /// Split of the houses (test for every evaluation suite).
    pub split: Split,
    /// Houses used (indices 0..houses of the split).
    pub houses: u32,
    /// Size class of the houses.
    pub size: HouseSize,
    /// Style of the houses.
    pub style: HouseStyle,
    /// The suite whose episodes it holds, each moved to the house of the
    /// same index in this suite's style (None: it samples its own). Only
    /// for styles with the same geometry and world variants as the other
    /// suite's houses: the flat houses are the textured ones in mean
    /// colours.
    pub episodes_of: Option<&'static str>,
}

fn sweep(task: Task, axis: Axis, values: &[f64]) -> Vec<(Task, Axis, f64)> {
    values.iter().map(|&v| (task, axis, v)).collect()
}

/// Every suite of the paper's evaluation, plus `tiny` for tests.
pub fn suites() -> Vec<SuiteSpec> {
    let noise = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5];
    vec![
        SuiteSpec {
            name: "tiny",
            description: "A handful of episodes on two test houses for tests: following without and with noise, and homing.",
            settings: vec![
                (Task::Follow, Axis::Noise, 0.0),
                (Task::Follow, Axis::Noise, 0.2),
                (Task::Home, Axis::Noise, 0.2),
            ],
            episodes: 4,
            split: Split::Test,
            houses: 2,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "base-follow",
            description: "Base setting, following: n = 0.2, J = 30, T = 40, references far from obstacles, unchanged world.",
            settings: vec![(Task::Follow, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "base-home",
            description: "Base setting, homing: n = 0.2, J = 30, T = 40, references far from obstacles, unchanged world.",
            settings: vec![(Task::Home, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "noise-follow",
            description: "Following under actuation noise n = 0 .. 0.5 (policies trained at 0.2).",
            settings: sweep(Task::Follow, Axis::Noise, &noise),
            episodes: 100,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "noise-home",
            description: "Homing under actuation noise n = 0 .. 0.5.",
            settings: sweep(Task::Home, Axis::Noise, &noise),
            episodes: 100,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "obstacle-follow",
            description: "Following references that pass closer to obstacles: minimum clearance far (>= 0.4 m), mid, near, close (0.15 - 0.2 m).",
            settings: sweep(Task::Follow, Axis::ObstacleDistance, &[0.0, 1.0, 2.0, 3.0]),
            episodes: 100,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "length-follow",
            description: "Following longer references: J = 30, 60, 90 (T = 40, 80, 120) on large test houses.",
            settings: sweep(Task::Follow, Axis::PathLength, &[1.0, 2.0, 3.0]),
            episodes: 100,
            split: Split::Test,
            houses: 8,
            size: HouseSize::Large,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
        SuiteSpec {
            name: "open-follow",
            description: "Base setting, following, in open-plan flats (house style `open`: flat cool paint, wide openings, halls), a style kept out of training: n = 0.2, J = 30, T = 40, references far from obstacles, unchanged world.",
            settings: vec![(Task::Follow, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Open,
            episodes_of: None,
        },
        SuiteSpec {
            name: "open-home",
            description: "Base setting, homing, in open-plan flats (house style `open`), a style kept out of training: n = 0.2, J = 30, T = 40, references far from obstacles, unchanged world.",
            settings: vec![(Task::Home, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Open,
            episodes_of: None,
        },
        SuiteSpec {
            name: "flat-follow",
            description: "The base-follow episodes in the same ten test houses with every texture replaced by its mean colour (house style `flat`: same geometry, furniture and light): what a policy does without the texture.",
            settings: vec![(Task::Follow, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Flat,
            episodes_of: Some("base-follow"),
        },
        SuiteSpec {
            name: "flat-home",
            description: "The base-home episodes in the same ten test houses with every texture replaced by its mean colour (house style `flat`).",
            settings: vec![(Task::Home, Axis::Base, 0.0)],
            episodes: 500,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Flat,
            episodes_of: Some("base-home"),
        },
        SuiteSpec {
            name: "world-change",
            description: "Following in a changed world: demonstrations at r = 0.5, execution at r = 0.1 .. 0.9 (furniture removed or added).",
            settings: sweep(Task::Follow, Axis::WorldChange, &[0.1, 0.3, 0.5, 0.7, 0.9]),
            episodes: 100,
            split: Split::Test,
            houses: 10,
            size: HouseSize::Standard,
            style: HouseStyle::Textured,
            episodes_of: None,
        },
    ]
}

/// Name of the [`validation_suite`].
pub const VALIDATION_SUITE: &str = "val-small";

/// A small closed-loop validation set for training: `episodes` following
/// and `episodes` homing episodes in the base setting (n = 0.2, J = 30,
/// T = 40, far from obstacles, unchanged world) on validation houses
/// `0..houses`. Not part of [`suites`]: it is frozen where it is used.
pub fn validation_suite(episodes: usize, houses: u32) -> SuiteSpec {
    SuiteSpec {
        name: VALIDATION_SUITE,
        description: "Closed-loop validation during training: following and homing in the base setting on validation houses.",
        settings: vec![
            (Task::Follow, Axis::Base, 0.0),
            (Task::Home, Axis::Base, 0.0),
        ],
        episodes,
        split: Split::Val,
        houses,
        size: HouseSize::Standard,
        style: HouseStyle::Textured,
        episodes_of: None,
    }
}

/// Find a suite by name.
pub fn suite(name: &str) -> Option<SuiteSpec> {
    suites().into_iter().find(|s| s.name == name)
}

fn setting_label(axis: Axis, v: f64) -> String {
    match axis {
        Axis::Base => "base".into(),
        Axis::Noise => format!("n={v}"),
        Axis::ObstacleDistance => ["far", "mid", "near", "close"][(v as usize).min(3)].into(),
        Axis::PathLength => format!("{v}x"),
        Axis::WorldChange => format!("r={v}"),
    }
}

fn setting(task: Task, axis: Axis, value: f64) -> Setting {
    Setting {
        label: setting_label(axis, value),
        task,
        axis,
        value,
    }
}

fn episode_config(task: Task, axis: Axis, v: f64) -> EpisodeConfig {
    let mut c = EpisodeConfig::base(task);
    c.noise = BASE_NOISE;
    c.j = BASE_J;
    c.t = default_steps(BASE_J);
    match axis {
        Axis::Base => {}
        Axis::Noise => c.noise = v,
        Axis::ObstacleDistance => {
            c.bucket = [
                ClearanceBucket::Far,
                ClearanceBucket::Mid,
                ClearanceBucket::Near,
                ClearanceBucket::Close,
            ][(v as usize).min(3)]
        }
        Axis::PathLength => {
            c.j = (f64::from(BASE_J) * v).round() as u32;
            c.t = default_steps(c.j);
        }
        Axis::WorldChange => c.exec_r = v,
    }
    c
}

/// Round an episode's poses to micrometres and microradians so that
/// manifests stay small; replays use the rounded values.
fn round_episode(ep: &mut rpf_sim::episode::Episode) {
    let r = |v: f64| (v * 1e6).round() / 1e6;
    let rp = |p: &mut rpf_core::Pose| {
        p.x = r(p.x);
        p.y = r(p.y);
        p.theta = r(p.theta);
    };
    rp(&mut ep.start);
    rp(&mut ep.goal);
    ep.reference.poses.iter_mut().for_each(rp);
    ep.min_clearance = r(ep.min_clearance);
}

/// Whether a sampled (rounded) episode replays: the goal point is free in
/// the execution world (the replay measures geodesic distances to it; a
/// changed world may have put furniture on it while the goal region stays
/// reachable) and reachable from the rounded start.
fn replayable(exec: &World, ep: &rpf_sim::episode::Episode) -> bool {
    let goal = (ep.goal.x, ep.goal.y);
    exec.geodesic_field(goal).is_ok()
        && exec
            .cost_field(goal)
            .ok()
            .is_some_and(|f| exec.expert(&f).is_ok_and(|x| x.value(&ep.start).is_some()))
}

/// A suite over a user's own scene directories (`rpf eval freeze-scenes`).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSuite {
    /// Name (also the manifest's file stem).
    pub name: String,
    /// What it measures.
    pub description: String,
    /// Settings: (task, axis, value), as in the built-in suites.
    pub settings: Vec<(Task, Axis, f64)>,
    /// Episodes per scene and setting.
    pub episodes_per_scene: usize,
    /// Seed of the episode sampling.
    pub seed: u64,
}

/// Freeze a suite over scene directories the user made: every scene gets
/// `episodes_per_scene` episodes of every setting, sampled from seeds
/// derived from the suite's seed, setting, scene and attempt (the same
/// inputs give the same manifest). The manifest records each directory as
/// given, so `rpf eval run` finds the scenes there and checks their hashes.
pub fn freeze_scenes(
    suite: &SceneSuite,
    dirs: &[std::path::PathBuf],
    camera: &Camera,
) -> Result<EvalManifest, EvalError> {
    let fail = |message: String| EvalError::Freeze {
        suite: suite.name.clone(),
        message,
    };
    if dirs.is_empty() {
        return Err(fail("no scene directories given".into()));
    }
    if suite.settings.is_empty() || suite.episodes_per_scene == 0 {
        return Err(fail("no settings or no episodes per scene".into()));
    }
    let mut scenes: Vec<Scene> = Vec::with_capacity(dirs.len());
    for d in dirs {
        let s = rpf_scenes::load_scene(d)?;
        if let Some(other) = scenes.iter().find(|o| o.meta.id == s.meta.id) {
            return Err(fail(format!(
                "scene id {:?} of {} is also the id of {}; ids must differ (`id` in scene.toml)",
                s.meta.id,
                d.display(),
                other
                    .dir
                    .as_ref()
                    .map_or("another scene".into(), |p| p.display().to_string())
            )));
        }
        scenes.push(s);
    }
    let mut settings = Vec::new();
    let mut episodes = Vec::new();
    for (si, &(task, axis, v)) in suite.settings.iter().enumerate() {
        settings.push(setting(task, axis, v));
        let cfg = episode_config(task, axis, v);
        for (h, scene) in scenes.iter().enumerate() {
            let demo = World::build(scene, cfg.demo_r);
            let exec = World::build(scene, cfg.exec_r);
            let mut sampler = Sampler::new(&demo, &exec, cfg)?;
            let mut got = 0usize;
            let mut last = String::new();
            let limit = suite.episodes_per_scene * 20 + 100;
            for attempt in 0..limit {
                if got == suite.episodes_per_scene {
                    break;
                }
                let seed = Stream::derive(
                    "rpf-eval freeze scenes v1",
                    &[suite.seed, si as u64, h as u64, attempt as u64],
                )
                .next_u64();
                match sampler.sample(seed) {
                    Ok((mut ep, _)) => {
                        round_episode(&mut ep);
                        if replayable(&exec, &ep) {
                            episodes.push(EvalEpisode {
                                setting: si,
                                episode: ep,
                            });
                            got += 1;
                        }
                    }
                    Err(e @ rpf_sim::error::SimError::SamplingFailed { .. }) => {
                        last = e.to_string();
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            if got < suite.episodes_per_scene {
                return Err(fail(format!(
                    "setting {} gave {got} of {} episodes on scene {} in {limit} attempts (last failure: {last})",
                    setting_label(axis, v),
                    suite.episodes_per_scene,
                    scene.meta.id
                )));
            }
        }
    }
    let scenes = scenes
        .iter()
        .zip(dirs)
        .map(|(s, d)| SceneEntry {
            id: s.meta.id.clone(),
            split: s.meta.split,
            hash: s.content_hash,
            generator: s.meta.generator.clone(),
            dir: Some(d.clone()),
        })
        .collect();
    Ok(EvalManifest {
        format: EVAL_FORMAT,
        name: suite.name.clone(),
        description: suite.description.clone(),
        camera: camera.clone(),
        scenes,
        settings,
        episodes,
    })
}

/// Freeze a suite: generate (or load) its houses of `spec.split` under
/// `scenes_root` and sample its episodes. Deterministic.
pub fn freeze(
    spec: &SuiteSpec,
    scenes_root: &Path,
    camera: &Camera,
) -> Result<EvalManifest, EvalError> {
    if let Some(of) = spec.episodes_of {
        return freeze_moved(spec, of, scenes_root, camera);
    }
    let (split, size, style) = (spec.split, spec.size, spec.style);
    house::generate_split_styled(scenes_root, split, size, style, 0..spec.houses, &|| {})?;
    let mut scenes: Vec<Scene> = Vec::new();
    for i in 0..spec.houses {
        let dir = house::house_dir_styled(scenes_root, split, i, size, style);
        scenes.push(rpf_scenes::load_scene(&dir)?);
    }
    let mut worlds: BTreeMap<(usize, u32), World> = BTreeMap::new();
    let rkey = |r: f64| (r * 1000.0).round() as u32;
    for (h, s) in scenes.iter().enumerate() {
        let mut rs = vec![0.5];
        for &(_, axis, v) in &spec.settings {
            if axis == Axis::WorldChange {
                rs.push(v);
            }
        }
        for r in rs {
            worlds
                .entry((h, rkey(r)))
                .or_insert_with(|| World::build(s, r));
        }
    }
    let name_seed = u64::from_le_bytes(
        rpf_core::ContentHash::of_bytes(spec.name.as_bytes()).0[..8]
            .try_into()
            .unwrap_or([0; 8]),
    );
    let mut settings = Vec::new();
    let mut episodes = Vec::new();
    for (si, &(task, axis, v)) in spec.settings.iter().enumerate() {
        settings.push(setting(task, axis, v));
        let cfg = episode_config(task, axis, v);
        let mut samplers: BTreeMap<usize, Sampler<'_>> = BTreeMap::new();
        let mut attempts = 0usize;
        while episodes
            .iter()
            .filter(|e: &&EvalEpisode| e.setting == si)
            .count()
            < spec.episodes
        {
            attempts += 1;
            if attempts > spec.episodes * 20 + 100 {
                return Err(EvalError::Freeze {
                    suite: spec.name.to_string(),
                    message: format!(
                        "setting {} cannot be sampled on {} {} houses",
                        setting_label(axis, v),
                        spec.houses,
                        spec.split.as_str()
                    ),
                });
            }
            let h = (attempts - 1) % scenes.len();
            let seed = Stream::derive(
                "rpf-eval freeze v1",
                &[name_seed, si as u64, attempts as u64],
            )
            .next_u64();
            let sampler = match samplers.entry(h) {
                std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
                std::collections::btree_map::Entry::Vacant(e) => {
                    let demo = &worlds[&(h, rkey(cfg.demo_r))];
                    let exec = &worlds[&(h, rkey(cfg.exec_r))];
                    e.insert(Sampler::new(demo, exec, cfg)?)
                }
            };
            match sampler.sample(seed) {
                Ok((mut ep, _)) => {
                    round_episode(&mut ep);
                    // The replay measures geodesic distances to the goal
                    // point in the execution world, so the point itself
                    // must be free there (a changed world may have put
                    // furniture on it while the goal region stays
                    // reachable); and it replays the rounded poses, so
                    // check reachability on those.
                    if !replayable(&worlds[&(h, rkey(cfg.exec_r))], &ep) {
                        continue;
                    }
                    episodes.push(EvalEpisode {
                        setting: si,
                        episode: ep,
                    });
                }
                Err(rpf_sim::error::SimError::SamplingFailed { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
    let scenes = scenes
        .iter()
        .map(|s| SceneEntry {
            id: s.meta.id.clone(),
            split: s.meta.split,
            hash: s.content_hash,
            generator: s.meta.generator.clone(),
            dir: None,
        })
        .collect();
    let _ = format::FORMAT_VERSION;
    Ok(EvalManifest {
        format: EVAL_FORMAT,
        name: spec.name.to_string(),
        description: spec.description.to_string(),
        camera: camera.clone(),
        scenes,
        settings,
        episodes,
    })
}

/// Freeze `spec` as the episodes of suite `of` moved to `spec`'s houses
/// (see [`SuiteSpec::episodes_of`]).
fn freeze_moved(
    spec: &SuiteSpec,
    of: &str,
    scenes_root: &Path,
    camera: &Camera,
) -> Result<EvalManifest, EvalError> {
    let fail = |message: String| EvalError::Freeze {
        suite: spec.name.to_string(),
        message,
    };
    let base = suite(of).ok_or_else(|| fail(format!("no suite {of:?} to take episodes of")))?;
    let same = (
        &base.settings,
        base.episodes,
        base.split,
        base.houses,
        base.size,
    ) == (
        &spec.settings,
        spec.episodes,
        spec.split,
        spec.houses,
        spec.size,
    );
    if !same || base.episodes_of.is_some() || spec.style != HouseStyle::Flat {
        return Err(fail(format!(
            "its episodes can only be those of a suite with the same settings and houses, in flat houses ({of} is not)"
        )));
    }
    let mut m = freeze(&base, scenes_root, camera)?;
    let (split, size, style) = (spec.split, spec.size, spec.style);
    house::generate_split_styled(scenes_root, split, size, style, 0..spec.houses, &|| {})?;
    let mut moved: BTreeMap<String, Scene> = BTreeMap::new();
    for (i, entry) in m.scenes.iter().enumerate() {
        let dir = house::house_dir_styled(scenes_root, split, i as u32, size, style);
        let s = rpf_scenes::load_scene(&dir)?;
        if s.meta.variant_key() != entry.id {
            return Err(fail(format!(
                "{} does not have the world variants of {}",
                s.meta.id, entry.id
            )));
        }
        moved.insert(entry.id.clone(), s);
    }
    for e in &mut m.episodes {
        let s = &moved[&e.episode.scene_id];
        e.episode.scene_id = s.meta.id.clone();
        e.episode.scene_hash = s.content_hash;
    }
    m.scenes = m
        .scenes
        .iter()
        .map(|entry| {
            let s = &moved[&entry.id];
            SceneEntry {
                id: s.meta.id.clone(),
                split: s.meta.split,
                hash: s.content_hash,
                generator: s.meta.generator.clone(),
                dir: None,
            }
        })
        .collect();
    m.name = spec.name.to_string();
    m.description = spec.description.to_string();
    Ok(m)
}

#[cfg(test)]
mod tests {
    use clap::ValueEnum;

    use super::*;

    #[test]
    fn every_suite_has_one_name_on_the_command_line() {
        let names: Vec<&str> = suites().iter().map(|s| s.name).collect();
        let mut chosen = Vec::new();
        for c in SuiteChoice::value_variants() {
            let specs = c.specs();
            if *c == SuiteChoice::All {
                assert_eq!(specs.len(), names.len());
                continue;
            }
            assert_eq!(specs.len(), 1, "{c:?}");
            // The command-line name is the suite's (and manifest's) name.
            let v = c.to_possible_value().unwrap();
            assert_eq!(v.get_name(), specs[0].name);
            chosen.push(specs[0].name);
        }
        assert_eq!(chosen, names);
    }
}
