//! DAgger (Ross et al., 2011) for rpf as one resumable stage, and the
//! training recipe built on it ([`recipe`]).
//!
//! Round 0 trains a train config on its own (expert) data. Each later
//! round `k`:
//!
//! 1. rolls out round `k - 1`'s model (`RUN_DIR/model`) mixed with the
//!    expert: at each step the expert acts with probability `beta[k - 1]`
//!    (a schedule that should reach 0), the learner otherwise, and the
//!    expert labels every visited pose; the learner sees every
//!    observation, so its recurrent state follows the robot;
//! 2. aggregates the data of rounds `0..=k` into one dataset manifest
//!    ([`rpf_shards::DatasetManifest::aggregate`]), the shards staying
//!    where their datasets made them;
//! 3. continues round `k - 1`'s model on the aggregate for `steps` steps.
//!
//! Everything a round makes is content-addressed (shards are keyed by the
//! rolled-out model's weights hash and beta, training runs resume from
//! their checkpoints), so an interrupted DAgger run started again with the
//! same config continues where it stopped and ends where an uninterrupted
//! one would.

mod config;
mod error;
pub mod recipe;
mod run;

pub use config::DaggerConfig;
pub use error::DaggerError;
pub use run::{DAGGER_FILE, DaggerEvent, DaggerReport, RoundRecord, round_dir, run};
