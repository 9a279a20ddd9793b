//! Metrics of a run: one JSON object per line in `RUN_DIR/metrics.jsonl`
//! (every training step) and `RUN_DIR/val.jsonl` (every validation).
//!
//! On resume both files are cut back to the checkpoint's step, so that
//! they read as if the run had never been interrupted.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{TrainError, io_err, serialise_err};

/// Name of the per-step metrics file.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// Name of the validation metrics file.
pub const VAL_FILE: &str = "val.jsonl";

/// One training step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Optimizer step (1-based).
    pub step: u64,
    /// Epoch of the batch's last episode.
    pub epoch: u64,
    /// Imitation loss of the batch before the update.
    pub loss: f64,
    /// Good-action accuracy of the batch (argmax in the good set).
    pub accuracy: f64,
    /// Mean over the batch's valid steps of (true progress - eta): how far
    /// the memory pointer trails the robot's progress along the path, in
    /// memory steps (negative: ahead). None for variants without a pointer.
    pub pointer_lag: Option<f64>,
    /// Mean absolute pointer error, in memory steps.
    pub pointer_error: Option<f64>,
    /// The auxiliary pointer loss of the batch (unweighted), when the
    /// config trains with one (`optim.pointer_loss > 0`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pointer_loss: Option<f64>,
    /// The auxiliary localisation loss of the batch (unweighted), when the
    /// config trains with one (`optim.localize_loss > 0`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub localize_loss: Option<f64>,
    /// Learning rate of the update.
    pub lr: f64,
    /// Episodes in the batch.
    pub episodes: usize,
    /// Steps counted in the loss.
    pub counted_steps: usize,
    /// Training throughput of this step (episodes / wall seconds, waiting
    /// for data included).
    pub episodes_per_s: f64,
    /// Wall seconds of the step.
    pub seconds: f64,
}

/// Closed-loop results of one task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// Setting label and task (e.g. `follow`).
    pub task: String,
    /// Episodes run.
    pub episodes: usize,
    /// Success rate.
    pub success: f64,
    /// Mean SPL.
    pub spl: f64,
    /// Mean fraction of the model's own actions that were good (expert
    /// labels at the poses it visited): accuracy on its own roll-outs.
    #[serde(default)]
    pub good_actions: f64,
}

/// One validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValRecord {
    /// Step after which it ran.
    pub step: u64,
    /// Loss over the validation episodes (weighted by counted steps).
    pub val_loss: Option<f64>,
    /// Good-action accuracy over them.
    pub val_accuracy: Option<f64>,
    /// Mean pointer lag over them.
    pub val_pointer_lag: Option<f64>,
    /// Validation episodes in the loss.
    pub val_episodes: usize,
    /// Closed-loop success over all closed-loop episodes.
    pub success: Option<f64>,
    /// Closed-loop mean SPL.
    pub spl: Option<f64>,
    /// Per task.
    pub closed_loop: Vec<ClosedLoop>,
    /// Whether this is the best validation so far (then `RUN_DIR/model`
    /// holds these weights).
    pub best: bool,
    /// Wall seconds of the validation.
    pub seconds: f64,
}

/// An append-only JSONL file.
#[derive(Debug)]
pub struct Jsonl {
    path: PathBuf,
    file: File,
}

#[derive(Deserialize)]
struct StepOnly {
    step: u64,
}

impl Jsonl {
    /// Create (or empty) a file.
    pub fn create(path: &Path) -> Result<Self, TrainError> {
        let file = File::create(path).map_err(io_err("creating", path))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Open a file for appending after dropping every line whose `step` is
    /// above `step` (and any incomplete last line).
    pub fn resume(path: &Path, step: u64) -> Result<Self, TrainError> {
        let mut keep = Vec::new();
        if path.is_file() {
            let f = File::open(path).map_err(io_err("reading", path))?;
            for line in BufReader::new(f).split(b'\n') {
                let line = line.map_err(io_err("reading", path))?;
                match serde_json::from_slice::<StepOnly>(&line) {
                    Ok(s) if s.step <= step => {
                        keep.extend_from_slice(&line);
                        keep.push(b'\n');
                    }
                    _ => {}
                }
            }
        }
        rpf_core::fsio::atomic_write(path, &keep)?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io_err("opening", path))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Append one record and flush it to the operating system.
    pub fn append<T: Serialize>(&mut self, record: &T) -> Result<(), TrainError> {
        let mut line =
            serde_json::to_vec(record).map_err(serialise_err("a metrics record", &self.path))?;
        line.push(b'\n');
        self.file
            .write_all(&line)
            .and_then(|_| self.file.flush())
            .map_err(io_err("appending to", &self.path))
    }
}

/// Read every record of a JSONL file (e.g. `metrics.jsonl`).
pub fn read_jsonl<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(io_err("reading", path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| TrainError::Invalid {
                what: "metrics file",
                message: format!("line {}: {e}", i + 1),
                path: path.to_path_buf(),
            })
        })
        .collect()
}
