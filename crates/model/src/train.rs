//! The optimizer of the network.

use burn::optim::{AdamConfig, ModuleOptimizer};

/// The optimizer of docs/DESIGN.md section 6: Adam with PyTorch's default betas and
/// epsilon (use a learning rate of 1e-4 as the authors did). The trainer
/// (`rpf-train`) builds its own from the run's config; this one serves
/// benchmarks, tests and reading checkpoints back.
pub fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1.0e-8).init()
}
