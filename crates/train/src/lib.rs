//! Training for rpf: streams datagen's Parquet shards into the RPF network
//! (`rpf-model`), validates on the val split, checkpoints atomically and
//! resumes exactly.
//!
//! - [`TrainConfig`] (`configs/train/*.toml`, with `key=value` overrides)
//!   says what to train on and how; its resolved form and blake3 are
//!   recorded with the run.
//! - [`train`] runs (or, with [`Mode::Resume`], continues) a run in a run
//!   directory and reports [`Event`]s (steps, validations, checkpoints) to
//!   a callback, which the `rpf` binary turns into a progress bar; a
//!   [`Stop`] request (e.g. a [`SignalFlag`] set by SIGINT or SIGTERM)
//!   ends it early with a checkpoint, and its report says so.
//! - [`data`] is the streaming input: a seeded, resumable order of shard
//!   windows, read in a background thread with bounded prefetch.
//!
//! # Run directory
//!
//! ```text
//! RUN_DIR/
//!   config.toml         the resolved config (every field written out)
//!   run.json            config hash, dataset manifest path + hash, val manifest
//!                       hash, closed-loop episode hash, initial model, code
//!                       version, start time
//!   val-episodes.json   frozen closed-loop validation episodes (an eval manifest)
//!   metrics.jsonl       one line per step: step, epoch, loss, accuracy,
//!                       pointer_lag, pointer_error, lr, episodes_per_s, ...
//!   val.jsonl           one line per validation: val_loss, val_accuracy,
//!                       success, spl, per-task results, best
//!   checkpoint/         the newest checkpoint (see [`checkpoint`]):
//!     model/            weights.bpk + model.json
//!     optimizer.bin     Adam's state
//!     state.json        step, data cursor, RNG state, lr position, best
//!   model/              the best-validation model (by validation loss,
//!                       ties by closed-loop success), or the final one without
//!                       validation: what `rpf eval run --policy rpf
//!                       --checkpoint RUN_DIR/model` loads
//! ```
//!
//! # Exact resume
//!
//! Weights are initialised from the root seed through `rpf_core::Stream`,
//! the data order is a pure function of (seed, epoch, window) and the
//! learning rate of the step, and a checkpoint holds the weights and Adam's
//! state bit for bit with the data cursor. Resuming therefore gives the
//! same batches, the same updates and the same losses as a run that was
//! never interrupted; `metrics.jsonl` and `val.jsonl` are cut back to the
//! checkpoint's step so that they read the same too.

pub mod augment;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod error;
pub mod features;
pub mod metrics;
pub mod run;
pub mod stop;
pub mod validate;

pub use config::TrainConfig;
pub use error::TrainError;
pub use run::{Event, Mode, RunRecord, TrainReport, train};
pub use stop::{SignalFlag, Stop};
