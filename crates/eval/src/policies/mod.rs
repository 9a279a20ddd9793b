//! Every evaluated policy, one file each, all implementing
//! [`rpf_sim::policy::Policy`]:
//!
//! - [`ExpertEval`] ([`expert`]): the upper bound; reads the true pose and
//!   the execution world's cost-to-go;
//! - [`OpenLoop`] ([`open_loop`]): replays the memory's actions;
//! - [`ServoingPolicy`] ([`servoing`]): the paper's visual servoing
//!   (section 4.2): virtually execute each action, take the one whose
//!   predicted view best matches the current target reference image by
//!   local features; advance the target by ground-truth proximity;
//! - [`ReconstructPolicy`] ([`reconstruct`]): 3D reconstruction and
//!   localisation: a sparse map from dense, high-resolution demonstration
//!   views with known poses; localise each view by feature matching and a
//!   3-DoF RANSAC pose solver; plan over free space around the reference
//!   path; rotate left when lost;
//! - [`RpfPolicy`] ([`rpf`]): the RPF network and its variants from a saved
//!   model; reads only images.
//!
//! The classical baselines share FAST-9 corners with BRIEF descriptors from
//! `imageproc` ([`features`]) and a planar pose solver ([`geometry`]). All
//! are deterministic: randomness comes from fixed [`rpf_core::Stream`]s,
//! matching is exhaustive with index tie-breaks, and nothing iterates a
//! hash map into a result.
//!
//! [`PolicyName`] names them on the command line and [`load`] makes one.

use std::path::Path;

use rpf_model::Variant;
use rpf_sim::policy::Policy;

use crate::error::EvalError;

pub mod expert;
pub mod features;
pub mod geometry;
pub mod open_loop;
pub mod reconstruct;
pub mod rpf;
pub mod servoing;

pub use expert::ExpertEval;
pub use open_loop::OpenLoop;
pub use reconstruct::{ReconstructConfig, ReconstructPolicy};
pub use rpf::{RpfActor, RpfPolicy, StopRule};
pub use servoing::{ServoingConfig, ServoingPolicy};

/// The policies that can be evaluated, by the name results carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "kebab-case")]
pub enum PolicyName {
    /// The expert (upper bound; reads the true pose).
    Expert,
    /// Open-loop replay of the memory's actions.
    OpenLoop,
    /// Visual servoing (cannot home).
    Servoing,
    /// 3D reconstruction and localisation.
    Reconstruct,
    /// A saved RPF model of any variant (needs a checkpoint).
    Rpf,
    /// A saved model that must be the no-visual-memory variant.
    RpfNoVisualMemory,
    /// A saved model that must be the no-recurrence variant.
    RpfNoRecurrence,
    /// A saved model that must be the constant-increment variant.
    RpfConstantIncrement,
    /// A saved model that must be the plain-GRU variant.
    RpfPlainGru,
    /// A saved model that must be the trained-nearest-neighbour variant.
    RpfNearestNeighbour,
}

impl PolicyName {
    /// The model variant a learned policy name requires (`Some(None)`: any
    /// variant, `None`: not a learned policy).
    pub fn learned_variant(self) -> Option<Option<Variant>> {
        Some(match self {
            PolicyName::Expert
            | PolicyName::OpenLoop
            | PolicyName::Servoing
            | PolicyName::Reconstruct => return None,
            PolicyName::Rpf => None,
            PolicyName::RpfNoVisualMemory => Some(Variant::NoVisualMemory),
            PolicyName::RpfNoRecurrence => Some(Variant::NoRecurrence),
            PolicyName::RpfConstantIncrement => Some(Variant::ConstantIncrement),
            PolicyName::RpfPlainGru => Some(Variant::PlainGru),
            PolicyName::RpfNearestNeighbour => Some(Variant::NearestNeighbour),
        })
    }

    /// The name as written on the command line and in results.
    pub fn as_str(self) -> &'static str {
        match self {
            PolicyName::Expert => "expert",
            PolicyName::OpenLoop => "open-loop",
            PolicyName::Servoing => "servoing",
            PolicyName::Reconstruct => "reconstruct",
            PolicyName::Rpf => "rpf",
            PolicyName::RpfNoVisualMemory => "rpf-no-visual-memory",
            PolicyName::RpfNoRecurrence => "rpf-no-recurrence",
            PolicyName::RpfConstantIncrement => "rpf-constant-increment",
            PolicyName::RpfPlainGru => "rpf-plain-gru",
            PolicyName::RpfNearestNeighbour => "rpf-nearest-neighbour",
        }
    }
}

impl std::fmt::Display for PolicyName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Make the policy `name`; learned policies load the saved model directory
/// `checkpoint` (and refuse a model of another variant than the name
/// requires).
pub fn load(name: PolicyName, checkpoint: Option<&Path>) -> Result<Box<dyn Policy>, EvalError> {
    load_with(name, checkpoint, StopRule::default())
}

/// [`load`] with a stop rule for a learned policy (a classical policy
/// refuses any but the default).
pub fn load_with(
    name: PolicyName,
    checkpoint: Option<&Path>,
    stop: StopRule,
) -> Result<Box<dyn Policy>, EvalError> {
    let Some(variant) = name.learned_variant() else {
        if stop != StopRule::default() {
            return Err(EvalError::Options {
                policy: name.as_str(),
                message: "a stop rule applies only to learned (rpf) policies".into(),
            });
        }
        return Ok(match name {
            PolicyName::Expert => Box::new(ExpertEval),
            PolicyName::OpenLoop => Box::new(OpenLoop),
            PolicyName::Servoing => Box::new(ServoingPolicy::default()),
            _ => Box::new(ReconstructPolicy::default()),
        });
    };
    let dir = checkpoint.ok_or(EvalError::NeedsCheckpoint {
        policy: name.as_str(),
    })?;
    let p = RpfPolicy::load(dir)?.with_stop_rule(stop)?;
    if let Some(v) = variant
        && p.card().variant != v
    {
        return Err(EvalError::WrongVariant {
            policy: name.as_str(),
            found: p.card().variant.name(),
            path: dir.to_path_buf(),
        });
    }
    Ok(Box::new(p))
}
