//! What the DAgger and recipe tests share: a stop request after a number
//! of polls, and a directory's files for byte comparisons.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use rpf_train::Stop;

/// A stop request after `after` polls.
pub struct StopAfter {
    after: usize,
    polls: AtomicUsize,
}

impl Stop for StopAfter {
    fn requested(&self) -> bool {
        self.polls.fetch_add(1, Ordering::Relaxed) >= self.after
    }
}

/// Stop at the poll after `after` polls (0: at the first).
pub fn stop_after(after: usize) -> StopAfter {
    StopAfter {
        after,
        polls: AtomicUsize::new(0),
    }
}

/// Never stop.
pub fn never() -> StopAfter {
    stop_after(usize::MAX)
}

/// The files of a directory (names and bytes), sorted by name.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}
