//! Datagen configs (`configs/datagen/*.toml`).

use std::path::{Path, PathBuf};

use rpf_core::{ContentHash, Stream};
use rpf_scenes::Split;
use rpf_scenes::house::{self, HouseSize, HouseStyle};
use rpf_scenes::render::Camera;
use rpf_sim::episode::ClearanceBucket;
use serde::{Deserialize, Serialize};

use crate::error::DatagenError;

/// Which episodes a dataset holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeMix {
    /// Reference length J (actions): one length, or a list each episode
    /// draws its length from uniformly (`j = [15, 30, 60]`), so that no
    /// length is the only one a policy sees.
    pub j: Lengths,
    /// Execution steps T; default ceil(4 J / 3) of the episode's J. Only
    /// with a single J.
    #[serde(default)]
    pub t: Option<u32>,
    /// Actuation noise factor n: one factor, or a list each episode draws
    /// its factor from uniformly (`noise = [0.1, 0.2, 0.3, 0.4]`), to train
    /// on a range of noise.
    pub noise: Noises,
    /// Clearance buckets of the reference paths, drawn uniformly.
    pub buckets: Vec<ClearanceBucket>,
    /// Probability that an episode is homing rather than following.
    pub homing: f64,
    /// Probability that the execution world differs from the
    /// demonstration world (r = 0.5); its r is then drawn uniformly from
    /// `exec_rs`.
    pub world_change: f64,
    /// Execution world variants used for world changes.
    pub exec_rs: Vec<f64>,
    /// Labels: within this distance (m) of the goal position stay is the
    /// only good action, and the expert stops there. Absent: the expert's
    /// own goal region (`rpf_sim::GOAL_RADIUS`, 0.2 m), as in every dataset
    /// made before this option (left out of the config, so their hashes and
    /// shard keys are unchanged). Success counts 0.8 m; 0.4 m makes a
    /// learned policy's "stop near the goal" a label it sees often enough.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stay_radius: Option<f64>,
}

/// One value for every episode, or a list each episode draws its value
/// from uniformly: the reference lengths ([`Lengths`]) and noise factors
/// ([`Noises`]) of a dataset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OneOrMix<T> {
    /// Every episode has this value (written as a plain number, as in
    /// every config made before lists, so their hashes are unchanged).
    One(T),
    /// Each episode draws its value uniformly from these.
    Mix(Vec<T>),
}

/// Reference lengths J of a dataset's episodes.
pub type Lengths = OneOrMix<u32>;

/// Actuation noise factors of a dataset's episodes.
pub type Noises = OneOrMix<f64>;

impl<T: Copy> OneOrMix<T> {
    /// The values an episode may have.
    pub fn values(&self) -> &[T] {
        match self {
            OneOrMix::One(v) => std::slice::from_ref(v),
            OneOrMix::Mix(vs) => vs,
        }
    }

    /// An episode's value: the one value without touching `rng` (so the
    /// plans of a single-value config are those made before lists), else
    /// one of the list drawn from `rng`.
    pub fn draw(&self, rng: &mut Stream) -> T {
        match self {
            OneOrMix::One(v) => *v,
            OneOrMix::Mix(vs) => vs[rng.index(vs.len())],
        }
    }
}

impl Lengths {
    /// The longest of them.
    pub fn max(&self) -> u32 {
        self.values().iter().copied().max().unwrap_or(0)
    }
}

impl<T: std::fmt::Display> std::fmt::Display for OneOrMix<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OneOrMix::One(v) => write!(f, "{v}"),
            OneOrMix::Mix(vs) => {
                let vs: Vec<String> = vs.iter().map(T::to_string).collect();
                write!(f, "one of {}", vs.join(", "))
            }
        }
    }
}

/// Which houses of the split (per style) a dataset uses.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Houses {
    /// Houses `0..n` (written as a plain number, as in every config made
    /// before lists, so their hashes are unchanged).
    Count(u32),
    /// These house indices, in this order (e.g. the large houses that hold
    /// references of 90 actions: `houses = [0, 1, 2, 3, 4, 7]`).
    List(Vec<u32>),
}

impl Houses {
    /// Number of houses (of each style).
    pub fn len(&self) -> u32 {
        match self {
            Houses::Count(n) => *n,
            Houses::List(v) => v.len() as u32,
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index in its split of the `i`-th house (`i < len()`).
    pub fn index(&self, i: u32) -> u32 {
        match self {
            Houses::Count(_) => i,
            Houses::List(v) => v[i as usize],
        }
    }
}

impl From<u32> for Houses {
    fn from(n: u32) -> Self {
        Houses::Count(n)
    }
}

/// The behaviour policy that drives the roll-outs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviourConfig {
    /// Probability of replacing the expert's action by a random turn or
    /// forward move at a step (so the data shows recovery from drift).
    pub random_action_rate: f64,
}

/// A datagen config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatagenConfig {
    /// Dataset name: shards go to `<datasets>/<name>/shards/`, the manifest
    /// to `<manifests>/<name>.json`.
    pub name: String,
    /// Root seed.
    pub seed: u64,
    /// Root directory of generated scenes (`<scenes>/<split>/<id>/`);
    /// missing houses are generated there. A local path: it is not written
    /// into shards or manifests and does not enter any hash.
    #[serde(default = "default_scenes", skip_serializing)]
    pub scenes: PathBuf,
    /// Split of the houses.
    pub split: Split,
    /// Houses of the split, of every style in `styles`: a count `n`
    /// (houses `0..n`) or a list of house indices.
    pub houses: Houses,
    /// House styles, `houses` houses of each, in this order (house `h` of
    /// the config is the `h % n`-th house of style `styles[h / n]`, for
    /// `n` houses).
    /// Omitted: textured houses only.
    #[serde(default = "default_styles", skip_serializing_if = "is_textured_only")]
    pub styles: Vec<HouseStyle>,
    /// Size class of the houses (`standard`, the default, or `large`: 8-12
    /// rooms, which hold the reference paths of 60-90 actions that standard
    /// houses do not). Omitted: standard houses.
    #[serde(default, skip_serializing_if = "HouseSize::is_standard")]
    pub size: HouseSize,
    /// Shards per house.
    pub shards_per_house: u32,
    /// Episodes per shard.
    pub episodes_per_shard: u32,
    /// Episodes per Parquet row group (the unit a reader decodes).
    #[serde(default = "default_row_group")]
    pub row_group_episodes: u32,
    /// The camera.
    pub camera: Camera,
    /// The episodes.
    pub episodes: EpisodeMix,
    /// The behaviour policy.
    pub behaviour: BehaviourConfig,
}

fn default_scenes() -> PathBuf {
    PathBuf::from("datasets/scenes")
}

fn default_styles() -> Vec<HouseStyle> {
    vec![HouseStyle::Textured]
}

fn is_textured_only(s: &[HouseStyle]) -> bool {
    s == [HouseStyle::Textured]
}

fn default_row_group() -> u32 {
    16
}

/// What determines the content of a shard besides its scene, index and
/// the behaviour policy: everything in the config except names, paths and
/// the number of houses or shards.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContentConfig<'a> {
    /// Root seed.
    pub seed: u64,
    /// Split.
    pub split: Split,
    /// Episodes per shard.
    pub episodes_per_shard: u32,
    /// Row group size.
    pub row_group_episodes: u32,
    /// Camera.
    pub camera: &'a Camera,
    /// Episodes.
    pub episodes: &'a EpisodeMix,
    /// Behaviour.
    pub behaviour: &'a BehaviourConfig,
}

impl DatagenConfig {
    /// Parse and check a config file.
    pub fn read(path: &Path) -> Result<Self, DatagenError> {
        let text = std::fs::read_to_string(path)
            .map_err(rpf_core::fsio::io_error("reading config", path))?;
        Self::parse(&text, path)
    }

    /// Parse and check config text (`path` is for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Self, DatagenError> {
        let c: DatagenConfig = toml::from_str(text).map_err(|e| DatagenError::Invalid {
            what: "datagen config",
            message: e.message().to_string(),
            path: path.to_path_buf(),
        })?;
        c.check().map_err(|message| DatagenError::Invalid {
            what: "datagen config",
            message,
            path: path.to_path_buf(),
        })?;
        Ok(c)
    }

    fn check(&self) -> Result<(), String> {
        let e = &self.episodes;
        let prob = |v: f64, what: &str| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{what} = {v} must be a probability in [0, 1]"))
            }
        };
        if self.name.is_empty() || self.name.contains(['/', '\\']) || self.name.starts_with('.') {
            return Err(format!("name {:?} must be a plain file name", self.name));
        }
        if self.houses.is_empty() || self.shards_per_house == 0 || self.episodes_per_shard == 0 {
            return Err("houses, shards_per_house and episodes_per_shard must be positive".into());
        }
        if let Houses::List(v) = &self.houses {
            let mut seen = std::collections::BTreeSet::new();
            if let Some(d) = v.iter().find(|&&i| !seen.insert(i)) {
                return Err(format!("houses lists house {d} twice"));
            }
        }
        if self.styles.is_empty() {
            return Err("styles must name at least one house style".into());
        }
        for (i, s) in self.styles.iter().enumerate() {
            if self.styles[..i].contains(s) {
                return Err(format!("styles lists {s} twice"));
            }
        }
        if self.row_group_episodes == 0 {
            return Err("row_group_episodes must be positive".into());
        }
        if self.camera.width == 0
            || self.camera.height == 0
            || self.camera.width > 1024
            || self.camera.height > 1024
        {
            return Err(format!(
                "camera resolution {}x{} must be within 1..=1024",
                self.camera.width, self.camera.height
            ));
        }
        if e.j.values().is_empty() {
            return Err("episodes.j must name at least one length".into());
        }
        if e.j.values().contains(&0) {
            return Err("episodes.j must be positive".into());
        }
        if e.t == Some(0) {
            return Err("episodes.t must be positive".into());
        }
        if e.t.is_some() && e.j.values().iter().any(|&j| j != e.j.values()[0]) {
            return Err(format!(
                "episodes.t must be left out when episodes.j lists several lengths ({}): \
                 each episode then has T = ceil(4 J / 3) of its own J",
                e.j
            ));
        }
        if e.noise.values().is_empty() {
            return Err("episodes.noise must name at least one factor".into());
        }
        if let Some(n) = e.noise.values().iter().find(|n| !(0.0..1.0).contains(*n)) {
            return Err(format!("episodes.noise = {n} must be in [0, 1)"));
        }
        if e.buckets.is_empty() {
            return Err("episodes.buckets must not be empty".into());
        }
        prob(e.homing, "episodes.homing")?;
        prob(e.world_change, "episodes.world_change")?;
        prob(
            self.behaviour.random_action_rate,
            "behaviour.random_action_rate",
        )?;
        if e.world_change > 0.0 && e.exec_rs.is_empty() {
            return Err("episodes.exec_rs must not be empty when world_change > 0".into());
        }
        if e.exec_rs.iter().any(|r| !(0.0..=1.0).contains(r)) {
            return Err("episodes.exec_rs must lie in [0, 1]".into());
        }
        if let Some(r) = e.stay_radius
            && !(r > 0.0 && r < 0.8)
        {
            return Err(format!(
                "episodes.stay_radius = {r} m must lie in (0, 0.8): inside the success radius"
            ));
        }
        Ok(())
    }

    /// Execution steps T of an episode of reference length `j`.
    pub fn steps(&self, j: u32) -> u32 {
        self.episodes
            .t
            .unwrap_or_else(|| rpf_sim::episode::default_steps(j))
    }

    /// The content-determining part of the config.
    pub fn content(&self) -> ContentConfig<'_> {
        ContentConfig {
            seed: self.seed,
            split: self.split,
            episodes_per_shard: self.episodes_per_shard,
            row_group_episodes: self.row_group_episodes,
            camera: &self.camera,
            episodes: &self.episodes,
            behaviour: &self.behaviour,
        }
    }

    /// blake3 of the whole resolved config (recorded in the manifest).
    pub fn hash(&self) -> ContentHash {
        rpf_core::canonical_hash("rpf datagen config v1", self)
            .expect("a datagen config serialises to JSON: no maps, and its one path is not written")
    }

    /// Number of houses, all styles together.
    pub fn total_houses(&self) -> u32 {
        self.houses.len() * self.styles.len() as u32
    }

    /// Style and index in its split of house `h` of the config.
    pub fn house(&self, h: u32) -> (HouseStyle, u32) {
        let n = self.houses.len();
        (self.styles[(h / n) as usize], self.houses.index(h % n))
    }

    /// Directory of house `h` of the config under `scenes`.
    pub fn house_dir(&self, h: u32) -> PathBuf {
        let (style, i) = self.house(h);
        house::house_dir_styled(&self.scenes, self.split, i, self.size, style)
    }

    /// Number of shards.
    pub fn shard_count(&self) -> u32 {
        self.total_houses() * self.shards_per_house
    }
}
