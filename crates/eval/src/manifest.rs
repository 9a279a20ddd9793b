//! Frozen evaluation manifests (`manifests/eval/*.json`).
//!
//! A manifest lists every episode of an evaluation suite with everything
//! needed to replay it bit for bit: the scene (id, split, content hash and,
//! for generated houses, the generator seed so that a fresh clone can
//! rebuild it), start, goal, reference actions and poses, world variants,
//! noise factor and noise seed (the `rpf_sim::Episode` value), grouped into
//! the settings of the suite (e.g. one per noise level of a sweep).

use std::path::Path;

use rpf_core::ContentHash;
use rpf_scenes::format::GeneratorInfo;
use rpf_scenes::{Camera, Split};
use rpf_sim::episode::{Episode, Task};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// Manifest format version.
pub const EVAL_FORMAT: u32 = 1;

/// A scene an evaluation uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEntry {
    /// Scene id.
    pub id: String,
    /// Split.
    pub split: Split,
    /// Content hash the manifest was frozen with.
    pub hash: ContentHash,
    /// For generated houses: how to regenerate it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorInfo>,
    /// For a user's scene (`rpf eval freeze-scenes`): the directory it was
    /// frozen from, as given (a relative path is relative to where `rpf
    /// eval run` runs). Replays look there first, then under the scenes
    /// root as `<split>/<id>`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<std::path::PathBuf>,
}

/// What is varied across the settings of a suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// No sweep (a base setting).
    Base,
    /// Actuation noise factor n.
    Noise,
    /// Minimum clearance bucket of the reference (0 far .. 3 close).
    ObstacleDistance,
    /// Reference length as a multiple of the base J = 30.
    PathLength,
    /// Execution world variant r (demonstrations at 0.5).
    WorldChange,
}

impl Axis {
    /// Axis label for plots.
    pub fn label(&self) -> &'static str {
        match self {
            Axis::Base => "base",
            Axis::Noise => "actuation noise n",
            Axis::ObstacleDistance => "obstacle distance (far .. close)",
            Axis::PathLength => "path length (x base)",
            Axis::WorldChange => "execution world r",
        }
    }
}

/// One setting of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    /// Label, e.g. `n=0.3`.
    pub label: String,
    /// Following or homing.
    pub task: Task,
    /// What the setting varies.
    pub axis: Axis,
    /// Value on that axis.
    pub value: f64,
}

/// One frozen episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalEpisode {
    /// Index into the manifest's settings.
    pub setting: usize,
    /// The episode.
    pub episode: Episode,
}

/// A frozen evaluation manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalManifest {
    /// Format version.
    pub format: u32,
    /// Suite name.
    pub name: String,
    /// What the suite measures.
    pub description: String,
    /// Observation camera of the policies (memory and observations).
    pub camera: Camera,
    /// Scenes.
    pub scenes: Vec<SceneEntry>,
    /// Settings.
    pub settings: Vec<Setting>,
    /// Episodes.
    pub episodes: Vec<EvalEpisode>,
}

impl EvalManifest {
    /// Episode `index`, or an error naming the manifest and its size.
    pub fn episode(&self, index: usize) -> Result<&EvalEpisode, crate::error::EvalError> {
        self.episodes
            .get(index)
            .ok_or_else(|| crate::error::EvalError::NoSuchEpisode {
                index,
                len: self.episodes.len(),
                manifest: self.name.clone(),
            })
    }

    /// Canonical JSON with a trailing newline: the header fields pretty,
    /// then one compact line per episode (small, readable and diffable).
    pub fn to_json(&self) -> Vec<u8> {
        #[derive(Serialize)]
        struct Header<'a> {
            format: u32,
            name: &'a str,
            description: &'a str,
            camera: &'a Camera,
            scenes: &'a [SceneEntry],
            settings: &'a [Setting],
        }
        let header = Header {
            format: self.format,
            name: &self.name,
            description: &self.description,
            camera: &self.camera,
            scenes: &self.scenes,
            settings: &self.settings,
        };
        let mut out =
            serde_json::to_string_pretty(&header).expect("a manifest header serialises to JSON");
        out.truncate(out.trim_end().trim_end_matches('}').trim_end().len());
        out.push_str(",\n  \"episodes\": [");
        for (i, e) in self.episodes.iter().enumerate() {
            out.push_str(if i == 0 { "\n    " } else { ",\n    " });
            out.push_str(&serde_json::to_string(e).expect("an episode serialises to JSON"));
        }
        out.push_str(if self.episodes.is_empty() {
            "]\n}\n"
        } else {
            "\n  ]\n}\n"
        });
        out.into_bytes()
    }

    /// blake3 of the canonical JSON: identifies the manifest in results.
    pub fn hash(&self) -> ContentHash {
        ContentHash::of_bytes(&self.to_json())
    }

    /// Write atomically.
    pub fn write(&self, path: &Path) -> Result<(), EvalError> {
        rpf_core::fsio::atomic_write(path, &self.to_json())?;
        Ok(())
    }

    /// Read and check a manifest: every episode's scene must be listed
    /// with the same hash, and setting indices must be valid.
    pub fn read(path: &Path) -> Result<Self, EvalError> {
        let bytes = rpf_core::fsio::read(path)?;
        let bad = |message: String| EvalError::Invalid {
            what: "eval manifest",
            message,
            path: path.to_path_buf(),
        };
        let m: EvalManifest = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
        if m.format != EVAL_FORMAT {
            return Err(bad(format!(
                "format {} is not supported (expected {EVAL_FORMAT})",
                m.format
            )));
        }
        for (i, e) in m.episodes.iter().enumerate() {
            if e.setting >= m.settings.len() {
                return Err(bad(format!(
                    "episode {i} names setting {} of {}",
                    e.setting,
                    m.settings.len()
                )));
            }
            let Some(s) = m.scenes.iter().find(|s| s.id == e.episode.scene_id) else {
                return Err(bad(format!(
                    "episode {i} uses scene {:?}, which is not listed",
                    e.episode.scene_id
                )));
            };
            if s.hash != e.episode.scene_hash {
                return Err(bad(format!(
                    "episode {i} was frozen with scene {:?} at hash {}, but the scene list says {}",
                    s.id,
                    e.episode.scene_hash.short(16),
                    s.hash.short(16)
                )));
            }
        }
        Ok(m)
    }
}
