//! The DAgger config (`configs/dagger/*.toml`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::DaggerError;

/// What a DAgger run does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaggerConfig {
    /// Round 0: this train config on its own data (expert roll-outs). The
    /// later rounds use it too, with the aggregate data, `steps`, the
    /// previous round's model as `model.init` and `round_overrides`.
    pub train: PathBuf,
    /// The roll-outs of every later round: this datagen config, named
    /// `<name>-r<round>`, its seed plus the round (new references each
    /// round), driven by the previous round's model.
    pub rollouts: PathBuf,
    /// The expert's share of the actions in rounds 1, 2, ...: one entry per
    /// round after round 0, each in [0, 1]. DAgger's schedule decays to 0
    /// (the learner alone); the first entry below 1 makes the learner act.
    pub beta: Vec<f64>,
    /// Training steps of each round after round 0.
    pub steps: u64,
    /// Train-config overrides (`KEY=VALUE`, as `rpf train --set`) of the
    /// rounds after round 0 (a smaller learning rate, say).
    #[serde(default)]
    pub round_overrides: Vec<String>,
    /// An existing run of `train` (e.g. `runs/default` of `make train`) to
    /// use as round 0 instead of training `OUT/round-0`; it is resumed like
    /// any round, so it must have been made from the same config.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub round0: Option<PathBuf>,
}

impl DaggerConfig {
    /// Read and check a config file.
    pub fn read(path: &Path) -> Result<Self, DaggerError> {
        let err = |message: String| DaggerError::Config {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let cfg: DaggerConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        cfg.check().map_err(err)?;
        Ok(cfg)
    }

    /// The checks [`DaggerConfig::read`] makes.
    pub fn check(&self) -> Result<(), String> {
        if self.beta.is_empty() {
            return Err(
                "beta lists no round: give one expert share per round after round 0".into(),
            );
        }
        if let Some(b) = self.beta.iter().find(|b| !(0.0..=1.0).contains(*b)) {
            return Err(format!("beta {b} is not a probability in [0, 1]"));
        }
        if self.steps == 0 {
            return Err("steps must be positive".into());
        }
        Ok(())
    }

    /// Rounds after round 0.
    pub fn rounds(&self) -> u32 {
        u32::try_from(self.beta.len()).expect("fewer than 2^32 rounds")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_schedules_are_refused_with_the_reason() {
        let cfg = |beta: Vec<f64>, steps| DaggerConfig {
            train: "t.toml".into(),
            rollouts: "d.toml".into(),
            beta,
            steps,
            round_overrides: Vec::new(),
            round0: None,
        };
        assert!(cfg(vec![0.5, 0.0], 10).check().is_ok());
        assert!(cfg(vec![], 10).check().unwrap_err().contains("no round"));
        assert!(cfg(vec![1.5], 10).check().unwrap_err().contains("1.5"));
        assert!(cfg(vec![0.5], 0).check().unwrap_err().contains("steps"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("dagger.toml");
        std::fs::write(
            &path,
            "train = \"t.toml\"\nrollouts = \"d.toml\"\nbeta = [0.5]\nsteps = 3\nround = 1\n",
        )
        .unwrap();
        let e = DaggerConfig::read(&path).unwrap_err().to_string();
        assert!(e.contains("dagger.toml") && e.contains("round"), "{e}");
    }
}
