//! Checkpoints: everything needed to continue a run exactly.
//!
//! `RUN_DIR/checkpoint/` holds
//!
//! - `model/`: the weights and card ([`RpfModel::save`]);
//! - `optimizer.bin`: Adam's state (burn's optimizer record, burnpack);
//! - `state.json`: [`TrainState`]: step, data cursor, the data RNG state,
//!   the learning-rate schedule position and the best validation so far.
//!
//! A checkpoint is written whole into a hidden temporary directory beside
//! it (`state.json` last), which then replaces the previous checkpoint by
//! two renames: `checkpoint/` -> `checkpoint.old/`, temporary ->
//! `checkpoint/`; `checkpoint.old/` is removed last. A crash at any point
//! leaves a complete checkpoint: `checkpoint/`, or `checkpoint.old/` if it
//! came between the renames.

use std::fs;
use std::path::{Path, PathBuf};

use rpf_core::{ContentHash, fsio};
use rpf_model::RpfModel;
use rpf_model::burn::module::{Module, ModuleVisitor, Param};
use rpf_model::burn::optim::ModuleOptimizer;
use rpf_model::burn::tensor::{Bytes, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::data::Cursor;
use crate::error::{TrainError, io_err};

/// Name of the checkpoint directory in a run directory.
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// Name of the previous checkpoint while a new one is swapped in.
pub const PREVIOUS_DIR: &str = "checkpoint.old";
/// Model directory inside a checkpoint.
pub const MODEL_DIR: &str = "model";
/// Optimizer state file inside a checkpoint.
pub const OPTIMIZER_FILE: &str = "optimizer.bin";
/// Training state file inside a checkpoint.
pub const STATE_FILE: &str = "state.json";
/// Checkpoint format version.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// The best validation so far.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// Step of the validation.
    pub step: u64,
    /// Closed-loop success (None without closed-loop validation).
    pub success: Option<f64>,
    /// Validation loss (None without a validation manifest).
    pub val_loss: Option<f64>,
}

impl Best {
    /// Whether `self` is better than `other`: lower validation loss where
    /// both have one (a small closed-loop set is too noisy to choose
    /// weights by: 16 episodes move the success rate in steps of 1/16),
    /// ties and runs without a validation manifest by higher closed-loop
    /// success; earlier wins full ties.
    pub fn beats(&self, other: &Best) -> bool {
        let s = |b: &Best| b.success.unwrap_or(0.0);
        let l = |b: &Best| {
            b.val_loss
                .filter(|v| v.is_finite())
                .unwrap_or(f64::INFINITY)
        };
        if l(self) != l(other) {
            return l(self) < l(other);
        }
        s(self) > s(other)
    }

    /// Whether `self` is better than `other` by closed-loop success
    /// (`val.keep = "success"`): higher success, then lower validation
    /// loss; earlier wins full ties.
    pub fn beats_by_success(&self, other: &Best) -> bool {
        let s = |b: &Best| b.success.filter(|v| v.is_finite()).unwrap_or(0.0);
        if s(self) != s(other) {
            return s(self) > s(other);
        }
        let l = |b: &Best| {
            b.val_loss
                .filter(|v| v.is_finite())
                .unwrap_or(f64::INFINITY)
        };
        l(self) < l(other)
    }
}

/// What a checkpoint records besides the model and the optimizer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Always [`CHECKPOINT_FORMAT`].
    pub format: u32,
    /// Optimizer steps done.
    pub step: u64,
    /// Position of the next training episode.
    pub cursor: Cursor,
    /// State of the data RNG: the shuffle stream of the cursor's window
    /// (a pure function of the seed, epoch and window; checked on resume).
    pub rng: [u64; 4],
    /// Learning-rate schedule position (the next update is at step + 1)
    /// and the learning rate of the last update.
    pub lr_step: u64,
    /// Learning rate of the last update.
    pub lr: f64,
    /// Loss of the last step.
    pub last_loss: f64,
    /// Best validation so far.
    pub best: Option<Best>,
    /// blake3 of the resolved config of the run.
    pub config_hash: ContentHash,
    /// blake3 of the training dataset manifest.
    pub dataset_hash: ContentHash,
    /// blake3 of the weights (as in the model card). [`write`] fills it
    /// in (`None` before); [`read_state`] refuses a state without it.
    pub weights_blake3: Option<ContentHash>,
    /// blake3 of `optimizer.bin`, likewise.
    pub optimizer_blake3: Option<ContentHash>,
}

/// A checkpoint read back.
pub struct Loaded {
    /// The model, on the requested device.
    pub model: RpfModel,
    /// The optimizer with its state.
    pub optimizer: ModuleOptimizer,
    /// The training state.
    pub state: TrainState,
    /// The directory it was read from.
    pub dir: PathBuf,
}

impl std::fmt::Debug for Loaded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loaded")
            .field("state", &self.state)
            .field("dir", &self.dir)
            .finish_non_exhaustive()
    }
}

/// Whether every parameter is finite.
pub fn weights_finite(model: &RpfModel) -> bool {
    struct Finite(bool);
    impl ModuleVisitor for Finite {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if !self.0 {
                return;
            }
            match param.val().into_data().try_into_vec::<f32>() {
                Ok(v) => self.0 = v.iter().all(|x| x.is_finite()),
                Err(_) => self.0 = false,
            }
        }
    }
    let mut v = Finite(true);
    model.visit(&mut v);
    v.0
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        // Durability of the renames; failure is not data loss.
        let _ = d.sync_all();
    }
}

fn rename(from: &Path, to: &Path) -> Result<(), TrainError> {
    fs::rename(from, to).map_err(io_err("renaming checkpoint into place", to))
}

fn remove_dir(dir: &Path) -> Result<(), TrainError> {
    if dir.exists() {
        fs::remove_dir_all(dir).map_err(io_err("removing directory", dir))?;
    }
    Ok(())
}

/// Fill a fresh hidden temporary directory with `fill`, then swap it in as
/// `parent/name` (the previous one, if complete, is kept as
/// `parent/name.old` until the new one is in place).
pub fn replace_dir(
    parent: &Path,
    name: &str,
    complete: &str,
    fill: impl FnOnce(&Path) -> Result<(), TrainError>,
) -> Result<(), TrainError> {
    let tmp = rpf_core::fsio::temp_path(&parent.join(name), name.as_ref());
    remove_dir(&tmp)?;
    fs::create_dir_all(&tmp).map_err(io_err("creating directory", &tmp))?;
    fill(&tmp)?;
    sync_dir(&tmp);
    let current = parent.join(name);
    let previous = parent.join(format!("{name}.old"));
    if current.join(complete).exists() {
        remove_dir(&previous)?;
        rename(&current, &previous)?;
    } else {
        remove_dir(&current)?;
    }
    rename(&tmp, &current)?;
    sync_dir(parent);
    remove_dir(&previous)?;
    Ok(())
}

/// Write a checkpoint of `model`, `optimizer` and `state` into
/// `run_dir/checkpoint/`, atomically (see the module docs). Fills in the
/// state's hashes of the weights and the optimizer state.
pub fn write(
    run_dir: &Path,
    model: &RpfModel,
    optimizer: &ModuleOptimizer,
    state: &TrainState,
) -> Result<(), TrainError> {
    replace_dir(run_dir, CHECKPOINT_DIR, STATE_FILE, |tmp| {
        let model_dir = tmp.join(MODEL_DIR);
        let card = model
            .valid()
            .save(&model_dir)
            .map_err(|source| TrainError::SavedModel {
                source,
                path: model_dir.clone(),
            })?;
        let opt_path = tmp.join(OPTIMIZER_FILE);
        let bytes = optimizer.into_bytes().map_err(|e| TrainError::Invalid {
            what: "optimizer state",
            message: e.to_string(),
            path: opt_path.clone(),
        })?;
        let bytes: &[u8] = &bytes;
        fsio::atomic_write(&opt_path, bytes)?;
        let state = TrainState {
            weights_blake3: Some(card.weights_blake3),
            optimizer_blake3: Some(ContentHash::of_bytes(bytes)),
            ..state.clone()
        };
        let mut json = serde_json::to_vec_pretty(&state)
            .expect("a training state serialises to JSON: numbers, hashes and no maps or paths");
        json.push(b'\n');
        fsio::atomic_write(&tmp.join(STATE_FILE), &json)?;
        Ok(())
    })
}

/// The directory of the newest complete checkpoint of a run, if any.
pub fn find(run_dir: &Path) -> Option<PathBuf> {
    [CHECKPOINT_DIR, PREVIOUS_DIR]
        .iter()
        .map(|d| run_dir.join(d))
        .find(|d| d.join(STATE_FILE).is_file())
}

/// Read a checkpoint's training state (with both hashes).
pub fn read_state(dir: &Path) -> Result<TrainState, TrainError> {
    let path = dir.join(STATE_FILE);
    let bytes = fsio::read(&path)?;
    let s: TrainState = serde_json::from_slice(&bytes).map_err(|e| TrainError::Invalid {
        what: "checkpoint state",
        message: e.to_string(),
        path: path.clone(),
    })?;
    if s.format != CHECKPOINT_FORMAT {
        return Err(TrainError::Invalid {
            what: "checkpoint state",
            message: format!("format {} (expected {CHECKPOINT_FORMAT})", s.format),
            path,
        });
    }
    recorded_hashes(&s, &path)?;
    Ok(s)
}

/// The hashes of the weights and the optimizer state a state records.
fn recorded_hashes(s: &TrainState, path: &Path) -> Result<(ContentHash, ContentHash), TrainError> {
    match (s.weights_blake3, s.optimizer_blake3) {
        (Some(w), Some(o)) => Ok((w, o)),
        _ => Err(TrainError::Invalid {
            what: "checkpoint state",
            message: "it records no hash of the weights or of the optimizer state".into(),
            path: path.to_path_buf(),
        }),
    }
}

/// Read the checkpoint in `dir`: the model onto `device`, the optimizer
/// state into `optimizer` (a fresh optimizer of the run's settings).
pub fn read(dir: &Path, device: &Device, optimizer: ModuleOptimizer) -> Result<Loaded, TrainError> {
    let state = read_state(dir)?;
    let (weights_blake3, optimizer_blake3) = recorded_hashes(&state, &dir.join(STATE_FILE))?;
    let model_dir = dir.join(MODEL_DIR);
    let model = RpfModel::load(&model_dir, device).map_err(|source| TrainError::SavedModel {
        source,
        path: model_dir.clone(),
    })?;
    let card = RpfModel::read_card(&model_dir).map_err(|source| TrainError::SavedModel {
        source,
        path: model_dir.clone(),
    })?;
    if card.weights_blake3 != weights_blake3 {
        return Err(TrainError::Invalid {
            what: "checkpoint",
            message: format!(
                "the state was written for weights {}, the model holds {}",
                weights_blake3.short(16),
                card.weights_blake3.short(16)
            ),
            path: dir.to_path_buf(),
        });
    }
    let opt_path = dir.join(OPTIMIZER_FILE);
    let bytes = fsio::read_verified(&opt_path, &optimizer_blake3)?;
    let optimizer = optimizer
        .from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(|e| TrainError::Invalid {
            what: "optimizer state",
            message: e.to_string(),
            path: opt_path.clone(),
        })?;
    Ok(Loaded {
        model,
        optimizer,
        state,
        dir: dir.to_path_buf(),
    })
}

#[cfg(test)]
mod best_tests {
    use super::Best;

    fn b(step: u64, success: Option<f64>, val_loss: Option<f64>) -> Best {
        Best {
            step,
            success,
            val_loss,
        }
    }

    #[test]
    fn validation_loss_decides_and_closed_loop_success_breaks_ties() {
        // A lower loss wins over a luckier closed-loop score.
        assert!(b(300, Some(0.0), Some(0.78)).beats(&b(200, Some(0.125), Some(0.82))));
        assert!(!b(200, Some(0.125), Some(0.82)).beats(&b(300, Some(0.0), Some(0.78))));
        // Equal losses: success; full ties keep the earlier.
        assert!(b(300, Some(0.5), Some(0.8)).beats(&b(200, Some(0.25), Some(0.8))));
        assert!(!b(300, Some(0.5), Some(0.8)).beats(&b(200, Some(0.5), Some(0.8))));
        // Without a validation manifest only success counts; a non-finite
        // loss never wins.
        assert!(b(300, Some(0.5), None).beats(&b(200, Some(0.25), None)));
        assert!(!b(300, Some(0.9), Some(f64::NAN)).beats(&b(200, Some(0.1), Some(2.0))));
        // By success: success first, then the loss; full ties keep the earlier.
        assert!(b(300, Some(0.5), Some(0.9)).beats_by_success(&b(200, Some(0.25), Some(0.1))));
        assert!(!b(300, Some(0.25), Some(0.1)).beats_by_success(&b(200, Some(0.5), Some(0.9))));
        assert!(b(300, Some(0.5), Some(0.1)).beats_by_success(&b(200, Some(0.5), Some(0.2))));
        assert!(!b(300, Some(0.5), Some(0.2)).beats_by_success(&b(200, Some(0.5), Some(0.2))));
    }
}
