//! Stopping a run early: a flag the trainer checks after every step (then
//! it writes a checkpoint and returns, see [`crate::train`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// A request to stop a run after the current step.
pub trait Stop {
    /// Whether the run should stop now.
    fn requested(&self) -> bool;
    /// The signal that asked for it (its number, e.g. 15 for SIGTERM), if
    /// a signal did.
    fn signal(&self) -> Option<i32> {
        None
    }
}

/// Set by the caller (e.g. a test); no signal.
impl Stop for AtomicBool {
    fn requested(&self) -> bool {
        self.load(Ordering::Relaxed)
    }
}

/// A stop request set by signal handlers to the number of the signal
/// (0 until one arrives), e.g. with
/// `signal_hook::flag::register_usize(SIGTERM, flag.handle(), SIGTERM as usize)`.
#[derive(Clone, Debug, Default)]
pub struct SignalFlag(Arc<AtomicUsize>);

impl SignalFlag {
    /// A flag no signal has set.
    pub fn new() -> Self {
        Self::default()
    }

    /// The value a signal handler stores the signal's number into.
    pub fn handle(&self) -> Arc<AtomicUsize> {
        self.0.clone()
    }
}

impl Stop for SignalFlag {
    fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed) != 0
    }

    fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            n => i32::try_from(n).ok(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signal_flag_reports_its_signal() {
        let f = SignalFlag::new();
        assert!(!f.requested() && f.signal().is_none());
        f.handle().store(15, Ordering::Relaxed);
        assert!(f.requested());
        assert_eq!(f.signal(), Some(15));
        let b = AtomicBool::new(true);
        assert!(b.requested() && b.signal().is_none());
    }
}
