//! The training recipe: one config naming the phases of a schedule, run
//! by one resumable command (`rpf recipe`).
//!
//! The recipe makes its expert data, then runs its phases in order, each
//! starting from the model the phase before it chose:
//!
//! - `train`: the whole network on the data so far (the first phase from
//!   fresh weights, from phi of `start_phi`, or from all of `start_model`,
//!   a saved model the recipe continues);
//! - `dagger`: rounds of roll-outs by the current model mixed with the
//!   expert, each labelled, added to the data and trained on;
//! - `cache`: phi's features of all the data, computed once;
//! - `frozen`: the controller on the cached features, phi frozen (a fresh
//!   controller, e.g. a wider one, with `fresh_controller`);
//! - `frozen-dagger`: DAgger rounds with phi frozen;
//! - `refresh`: the whole network again on all the data, then the cache
//!   for the new phi.
//!
//! Each phase's model is chosen by closed-loop success on validation
//! suites (never a test suite): by default the best of the model it
//! started from and every model it trained. `OUT/recipe.json` records each
//! phase's wall time, data, runs, candidates and choice; `OUT/model` is the
//! last phase's choice.
//!
//! # Output directory
//!
//! ```text
//! OUT/
//!   recipe.json              the record (rewritten after every phase)
//!   manifests/               the expert, validation and roll-out data, and aggregates
//!   <k>-<phase>/             a phase's training run (DAgger phases: round-<r>/)
//!   val/<suite>/rpf-*.json   every candidate's results on the selection suites
//!   model/                   the recipe's model
//! ```

mod config;
mod run;

pub use config::{Choose, PhaseConfig, PhaseKind, RecipeConfig, SelectConfig};
pub use run::{
    CacheRecord, Candidate, DataRecord, MODEL_DIR, Partial, PhaseRecord, RECIPE_FILE,
    RECIPE_FORMAT, RecipeEvent, RecipeOptions, RecipeReport, RolloutRecord, RunPart, check, run,
};
