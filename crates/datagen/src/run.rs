//! Making a dataset: plan the shards, skip the ones that exist and verify,
//! build the rest in parallel, write the manifest; verify, gather and prune.

use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use rpf_core::ContentHash;
use rpf_scenes::{Frame, house};
use serde::Serialize;

use crate::config::{ContentConfig, DatagenConfig};
use crate::error::{DatagenError, HouseFailure};
use crate::policy::Behaviour;
use crate::rollout::{HouseWorlds, SamplerCache, make_episode};
use rpf_shards::manifest::{
    self, DatasetManifest, MANIFEST_FORMAT, SceneRef, ShardEntry, ShardStatus, shard_path,
};
use rpf_shards::shard::{self, SCHEMA_VERSION, ShardReader, WriteOptions, meta_keys};

/// Version of the roll-out procedure; part of every shard key. Bump it
/// whenever the same inputs would give different episodes.
pub const GENERATOR_VERSION: u32 = 1;

/// Why serialising a [`DatagenConfig`] cannot fail: plain fields, no maps,
/// and its one path (`scenes`) is not written.
const CONFIG_SERIALISES: &str =
    "a datagen config serialises to JSON: plain fields, no maps, its one path not written";

/// Where a run reads and writes.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Root of datasets: shards go to `<datasets>/<name>/shards/`.
    pub datasets: PathBuf,
    /// Directory of dataset manifests: `<manifests>/<name>.json`.
    pub manifests: PathBuf,
    /// Only make these shard indices (a slice of a larger job); the
    /// manifest is then left to `gather`.
    pub shards: Option<Range<u32>>,
    /// Delete stale shard files (not part of the current plan).
    pub prune: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            datasets: PathBuf::from("datasets"),
            manifests: PathBuf::from("manifests/datasets"),
            shards: None,
            prune: false,
        }
    }
}

impl RunOptions {
    /// Dataset directory of a config.
    pub fn dataset_dir(&self, cfg: &DatagenConfig) -> PathBuf {
        self.datasets.join(&cfg.name)
    }

    /// Manifest path of a config.
    pub fn manifest_path(&self, cfg: &DatagenConfig) -> PathBuf {
        self.manifests.join(format!("{}.json", cfg.name))
    }
}

/// One planned shard.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShardPlan {
    /// Shard index.
    pub index: u32,
    /// House index in the config ([`DatagenConfig::house`]).
    pub house: u32,
    /// The house.
    pub scene: SceneRef,
    /// Content key.
    pub key: ContentHash,
}

#[derive(Serialize)]
struct KeyMaterial<'a> {
    schema_version: u32,
    generator_version: u32,
    content: ContentConfig<'a>,
    scene: &'a SceneRef,
    shard: u32,
    behaviour: serde_json::Value,
}

/// The content key of a shard: blake3 (derived key "rpf shard key v1") of
/// the canonical JSON of the schema and generator versions, the content
/// part of the config, the scene's id and content hash, the shard index and
/// the behaviour policy's identity.
pub fn shard_key(
    cfg: &DatagenConfig,
    scene: &SceneRef,
    shard: u32,
    behaviour: &Behaviour<'_>,
) -> ContentHash {
    let m = KeyMaterial {
        schema_version: SCHEMA_VERSION,
        generator_version: GENERATOR_VERSION,
        content: cfg.content(),
        scene,
        shard,
        behaviour: behaviour.key(),
    };
    rpf_core::canonical_hash("rpf shard key v1", &m)
        .expect("a shard's key material serialises to JSON: no maps but a JSON value, no paths")
}

/// Directory of house `i`, generating the house there if it is missing.
/// A house that exists is used as it is (its content hash then decides).
fn ensure_house(cfg: &DatagenConfig, i: u32) -> Result<PathBuf, DatagenError> {
    let dir = cfg.house_dir(i);
    if !dir.is_dir() {
        let (style, k) = cfg.house(i);
        house::generate_split_styled(&cfg.scenes, cfg.split, cfg.size, style, k..k + 1, &|| {})?;
    }
    Ok(dir)
}

/// Plan every shard of a config (hashing, and if needed generating, its
/// houses).
pub fn plan(
    cfg: &DatagenConfig,
    behaviour: &Behaviour<'_>,
) -> Result<Vec<ShardPlan>, DatagenError> {
    let scenes: Vec<SceneRef> = (0..cfg.total_houses())
        .into_par_iter()
        .map(|i| {
            let dir = ensure_house(cfg, i)?;
            let meta = rpf_scenes::format::read_meta(&rpf_scenes::SceneFiles::read_dir(&dir)?)?;
            Ok(SceneRef {
                id: meta.id,
                hash: rpf_scenes::content_hash(&dir)?,
            })
        })
        .collect::<Result<_, DatagenError>>()?;
    let mut out = Vec::new();
    for (h, scene) in scenes.iter().enumerate() {
        for s in 0..cfg.shards_per_house {
            let index = h as u32 * cfg.shards_per_house + s;
            out.push(ShardPlan {
                index,
                house: h as u32,
                scene: scene.clone(),
                key: shard_key(cfg, scene, index, behaviour),
            });
        }
    }
    Ok(out)
}

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    /// Shards made by this run.
    pub built: Vec<u32>,
    /// Shards that already existed and verified.
    pub skipped: Vec<u32>,
    /// Files in the shard directory that no planned shard owns.
    pub stale: Vec<PathBuf>,
    /// Stale files deleted (with `prune`).
    pub pruned: Vec<PathBuf>,
    /// The manifest written (full runs only).
    pub manifest: Option<PathBuf>,
    /// Episodes made.
    pub episodes: u64,
    /// Bytes of shards written.
    pub bytes: u64,
    /// Wall time.
    pub seconds: f64,
}

/// Check an existing shard file without its manifest entry: the footer
/// must carry the key and the row count must be right. Returns the entry.
fn existing_entry(
    dir: &Path,
    cfg: &DatagenConfig,
    p: &ShardPlan,
    known: Option<&ShardEntry>,
) -> Option<ShardEntry> {
    let path = shard_path(dir, &p.key);
    if !path.is_file() {
        return None;
    }
    if let Some(e) = known
        && e.key == p.key
    {
        return (manifest::check_shard(dir, e) == ShardStatus::Ok).then(|| e.clone());
    }
    let reader = ShardReader::open(&path).ok()?;
    if reader.meta(meta_keys::KEY) != Some(p.key.to_hex().as_str())
        || reader.rows != u64::from(cfg.episodes_per_shard)
    {
        return None;
    }
    let file_hash = rpf_core::fsio::hash_file(&path).ok()?;
    let bytes = std::fs::metadata(&path).ok()?.len();
    Some(ShardEntry {
        index: p.index,
        key: p.key,
        file_hash,
        rows: reader.rows,
        bytes,
        scenes: vec![p.scene.clone()],
        dataset: None,
    })
}

/// Make one shard and write it atomically.
fn build_shard(
    house: &HouseWorlds,
    cfg: &DatagenConfig,
    behaviour: &Behaviour<'_>,
    p: &ShardPlan,
    dir: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<ShardEntry, DatagenError> {
    if house.scene.content_hash != p.scene.hash {
        return Err(DatagenError::SceneChanged {
            id: p.scene.id.clone(),
            expected: p.scene.hash,
            found: house.scene.content_hash,
            path: cfg.house_dir(p.house),
        });
    }
    let records: Vec<_> = (0..cfg.episodes_per_shard)
        .into_par_iter()
        .map_init(
            || (SamplerCache::default(), Frame::for_camera(&cfg.camera)),
            |(cache, frame), e| {
                let r = make_episode(house, cache, cfg, behaviour, p.index, e, frame);
                progress(1);
                r
            },
        )
        .collect::<Result<_, _>>()?;
    let path = shard_path(dir, &p.key);
    let opts = WriteOptions {
        row_group_episodes: cfg.row_group_episodes as usize,
        metadata: vec![
            (meta_keys::KEY.into(), p.key.to_hex()),
            (
                meta_keys::CONFIG.into(),
                serde_json::to_string(cfg).expect(CONFIG_SERIALISES),
            ),
            (
                meta_keys::WRITER.into(),
                format!(
                    "rpf-datagen {} generator {GENERATOR_VERSION}",
                    env!("CARGO_PKG_VERSION")
                ),
            ),
        ],
        ..WriteOptions::default()
    };
    let bytes = shard::encode(&records, &opts, &path)?;
    rpf_core::fsio::atomic_write(&path, &bytes)?;
    Ok(ShardEntry {
        index: p.index,
        key: p.key,
        file_hash: ContentHash::of_bytes(&bytes),
        rows: records.len() as u64,
        bytes: bytes.len() as u64,
        scenes: vec![p.scene.clone()],
        dataset: None,
    })
}

/// Files in the shard directory that no plan owns (including leftovers of
/// killed writers).
fn stale_files(dir: &Path, plans: &[ShardPlan]) -> Result<Vec<PathBuf>, DatagenError> {
    let shards = dir.join("shards");
    if !shards.is_dir() {
        return Ok(Vec::new());
    }
    let owned: BTreeSet<String> = plans
        .iter()
        .map(|p| format!("{}.parquet", p.key.to_hex()))
        .collect();
    let mut out = Vec::new();
    let rd = std::fs::read_dir(&shards).map_err(rpf_core::fsio::io_error("listing", &shards))?;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !owned.contains(&name) {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// Make a dataset (or the slice `opts.shards` of it). A house whose
/// episodes cannot be made fails the run with [`DatagenError::Houses`],
/// naming every such house, once the other houses' shards are made (the
/// manifest is then not written).
pub fn run(
    cfg: &DatagenConfig,
    behaviour: &Behaviour<'_>,
    opts: &RunOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RunReport, DatagenError> {
    let t0 = Instant::now();
    let dir = opts.dataset_dir(cfg);
    let plans = plan(cfg, behaviour)?;
    let range = opts.shards.clone().unwrap_or(0..cfg.shard_count());
    if range.end > cfg.shard_count() || range.start >= range.end {
        return Err(DatagenError::Invalid {
            what: "shard range",
            message: format!(
                "{}..{} is not a non-empty part of 0..{}",
                range.start,
                range.end,
                cfg.shard_count()
            ),
            path: opts.manifest_path(cfg),
        });
    }
    // The previous manifest only saves re-reading shard footers: a shard it
    // lists is checked against its entry, any other against its footer, so
    // an absent or unreadable manifest just means more checking.
    let old: BTreeMap<ContentHash, ShardEntry> =
        match DatasetManifest::read(&opts.manifest_path(cfg)) {
            Ok(m) => m.shards.into_iter().map(|s| (s.key, s)).collect(),
            Err(_) => BTreeMap::new(),
        };

    let mine: Vec<&ShardPlan> = plans.iter().filter(|p| range.contains(&p.index)).collect();
    let mut entries: BTreeMap<u32, ShardEntry> = BTreeMap::new();
    let mut report = RunReport::default();
    let checked: Vec<Option<ShardEntry>> = mine
        .par_iter()
        .map(|p| existing_entry(&dir, cfg, p, old.get(&p.key)))
        .collect();
    let mut todo: BTreeMap<u32, Vec<&ShardPlan>> = BTreeMap::new();
    for (p, e) in mine.iter().zip(checked) {
        match e {
            Some(e) => {
                report.skipped.push(p.index);
                entries.insert(p.index, e);
            }
            None => todo.entry(p.house).or_default().push(p),
        }
    }
    // A house that cannot make its episodes (one that holds too few paths
    // of J actions, say) does not stop the others: their shards are made
    // and kept, and every such house is named at the end in one error.
    let mut failed: Vec<HouseFailure> = Vec::new();
    for (h, shards) in todo {
        let scene_dir = cfg.house_dir(h);
        let scene = rpf_scenes::load_scene(&scene_dir)?;
        let rs = cfg.episodes.exec_rs.clone();
        let worlds = HouseWorlds::new(scene, &rs);
        let built: Result<Vec<ShardEntry>, DatagenError> = shards
            .par_iter()
            .map(|p| build_shard(&worlds, cfg, behaviour, p, &dir, progress))
            .collect();
        let built = match built {
            Ok(b) => b,
            Err(e @ DatagenError::Episode { .. }) => {
                let (style, index) = cfg.house(h);
                failed.push(HouseFailure {
                    index,
                    style: style.to_string(),
                    scene_dir,
                    error: e.to_string(),
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        for e in built {
            report.built.push(e.index);
            report.episodes += e.rows;
            report.bytes += e.bytes;
            entries.insert(e.index, e);
        }
    }
    if !failed.is_empty() {
        return Err(DatagenError::Houses {
            failures: failed,
            path: opts.manifest_path(cfg),
        });
    }
    report.built.sort_unstable();
    report.stale = stale_files(&dir, &plans)?;
    if opts.prune {
        for f in &report.stale {
            std::fs::remove_file(f).map_err(rpf_core::fsio::io_error("removing stale shard", f))?;
        }
        report.pruned = std::mem::take(&mut report.stale);
    }
    if opts.shards.is_none() {
        let m = DatasetManifest {
            format: MANIFEST_FORMAT,
            name: cfg.name.clone(),
            config_hash: cfg.hash(),
            config: serde_json::to_value(cfg).expect(CONFIG_SERIALISES),
            shards: entries.into_values().collect(),
        };
        let path = opts.manifest_path(cfg);
        m.write(&path)?;
        report.manifest = Some(path);
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// Build the manifest from shard files made anywhere (e.g. by many jobs
/// each given a shard range), checking every one. Fails naming the shards
/// that are missing or do not check.
pub fn gather(
    cfg: &DatagenConfig,
    behaviour: &Behaviour<'_>,
    opts: &RunOptions,
) -> Result<DatasetManifest, DatagenError> {
    let dir = opts.dataset_dir(cfg);
    let plans = plan(cfg, behaviour)?;
    let found: Vec<Option<ShardEntry>> = plans
        .par_iter()
        .map(|p| existing_entry(&dir, cfg, p, None))
        .collect();
    let missing: Vec<String> = plans
        .iter()
        .zip(&found)
        .filter(|(_, f)| f.is_none())
        .map(|(p, _)| format!("{} ({})", p.index, shard_path(&dir, &p.key).display()))
        .collect();
    if !missing.is_empty() {
        return Err(DatagenError::Invalid {
            what: "dataset",
            message: format!(
                "{} shard(s) missing or not valid: {}",
                missing.len(),
                missing.join(", ")
            ),
            path: dir,
        });
    }
    let m = DatasetManifest {
        format: MANIFEST_FORMAT,
        name: cfg.name.clone(),
        config_hash: cfg.hash(),
        config: serde_json::to_value(cfg).expect(CONFIG_SERIALISES),
        shards: found.into_iter().flatten().collect(),
    };
    m.write(&opts.manifest_path(cfg))?;
    Ok(m)
}

/// Check every shard of a manifest; returns the entries that fail with
/// what is wrong, in index order.
pub fn verify(manifest: &DatasetManifest, dataset_dir: &Path) -> Vec<(ShardEntry, ShardStatus)> {
    let statuses: Vec<ShardStatus> = manifest
        .shards
        .par_iter()
        .map(|e| manifest::check_shard(dataset_dir, e))
        .collect();
    manifest
        .shards
        .iter()
        .cloned()
        .zip(statuses)
        .filter(|(_, s)| *s != ShardStatus::Ok)
        .collect()
}
