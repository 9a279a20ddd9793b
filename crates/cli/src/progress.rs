//! The progress bar every long command shows.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` items labelled `what`, with rate and time left.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} [{{bar:40}}] {{pos}}/{{len}} ({{per_sec}}, eta {{eta}})"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// What a datagen run made: `  <what>: N shards made, M already made; ...`.
pub fn shards_made(what: &str, r: &rpf_datagen::run::RunReport) -> String {
    format!(
        "  {what}: {} shards made, {} already made; {} episodes in {:.1} s",
        r.built.len(),
        r.skipped.len(),
        r.episodes,
        r.seconds
    )
}
