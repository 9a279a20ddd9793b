//! Errors of the datagen crate; each names the file concerned, last.

use std::path::PathBuf;

/// Errors from making, reading or checking datasets.
#[derive(Debug, thiserror::Error)]
pub enum DatagenError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// A file could not be read or written, or does not have its
    /// recorded content hash.
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
    /// A config or manifest is invalid.
    #[error("invalid {what}: {message}: {}", path.display())]
    Invalid {
        /// What kind of file.
        what: &'static str,
        /// What is wrong.
        message: String,
        /// The file concerned.
        path: PathBuf,
    },
    /// An episode could not be made.
    #[error("episode {index} of shard {shard} in scene {scene:?}: {message}")]
    Episode {
        /// Scene id.
        scene: String,
        /// Shard index.
        shard: u32,
        /// Episode index in the shard.
        index: u32,
        /// What failed.
        message: String,
    },
    /// Houses whose episodes could not be made (each with its first
    /// failure); the other houses' shards were made and kept.
    #[error(
        "{} house(s) could not make their episodes (the other houses' shards were made and kept; the manifest was not written): {}. Leave them out of the config's `houses` list: {}",
        failures.len(),
        list_failures(failures),
        path.display()
    )]
    Houses {
        /// Every failing house, in the config's order.
        failures: Vec<HouseFailure>,
        /// The manifest that was not written.
        path: PathBuf,
    },
    /// A house changed on disk while its shards were being made.
    #[error(
        "scene {id} changed on disk while the dataset was being made (content hash {found}, planned with {expected}): {}",
        path.display()
    )]
    SceneChanged {
        /// Scene id.
        id: String,
        /// The content hash the shards were planned with.
        expected: rpf_core::ContentHash,
        /// The content hash of the scene loaded to make them.
        found: rpf_core::ContentHash,
        /// The scene directory.
        path: PathBuf,
    },
    /// A shard or manifest could not be read or written.
    #[error(transparent)]
    Shard(#[from] rpf_shards::ShardError),
    /// A scene could not be loaded.
    #[error(transparent)]
    Scene(#[from] rpf_scenes::SceneError),
}

/// The first [`LISTED_FAILURES`] failures, and how many more there are
/// (a model that fails every episode fails every house).
fn list_failures(failures: &[HouseFailure]) -> String {
    let mut text = failures
        .iter()
        .take(LISTED_FAILURES)
        .map(HouseFailure::to_string)
        .collect::<Vec<_>>()
        .join("; ");
    if failures.len() > LISTED_FAILURES {
        text += &format!("; and {} more", failures.len() - LISTED_FAILURES);
    }
    text
}

/// How many failing houses [`DatagenError::Houses`] names in its message
/// (all of them are in its `failures`).
pub const LISTED_FAILURES: usize = 12;

/// One house of a dataset whose episodes could not be made.
#[derive(Debug, Clone, PartialEq)]
pub struct HouseFailure {
    /// The house's index in its split (what a config's `houses` lists).
    pub index: u32,
    /// The house's style.
    pub style: String,
    /// The house's scene directory.
    pub scene_dir: PathBuf,
    /// Its first failure.
    pub error: String,
}

impl std::fmt::Display for HouseFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "house {} ({}, {}): {}",
            self.index,
            self.style,
            self.scene_dir.display(),
            self.error
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failure(index: u32) -> HouseFailure {
        HouseFailure {
            index,
            style: "painted".into(),
            scene_dir: PathBuf::from(format!("scenes/train/train-{index:04}-painted")),
            error: "no start 30 actions from the goal".into(),
        }
    }

    #[test]
    fn the_message_names_the_first_houses_and_counts_the_rest() {
        let few = DatagenError::Houses {
            failures: (0..3).map(failure).collect(),
            path: PathBuf::from("manifests/datasets/d.json"),
        }
        .to_string();
        assert!(few.starts_with("3 house(s)"), "{few}");
        assert!(few.contains("house 2 (painted, scenes/train/train-0002-painted): no start"));
        assert!(!few.contains("more") && few.ends_with("manifests/datasets/d.json"));
        let many = DatagenError::Houses {
            failures: (0..20).map(failure).collect(),
            path: PathBuf::from("d.json"),
        }
        .to_string();
        assert!(many.starts_with("20 house(s)"), "{many}");
        assert!(many.contains("house 11 (") && !many.contains("house 12 ("));
        assert!(many.contains("; and 8 more."), "{many}");
    }
}
