//! Progress bars for long runs: shown on a terminal, silent otherwise
//! (indicatif draws to stderr only when it is one).

use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over simulated time up to `limit`, in milliseconds.
pub(crate) fn sim_bar(limit: Duration, name: &str) -> ProgressBar {
    let bar = ProgressBar::new(limit.as_millis() as u64);
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:40}] {pos:>7}/{len} ms simulated, {elapsed} wall")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(name.to_string());
    bar
}

/// A bar over a count of runs.
pub(crate) fn count_bar(total: u64, name: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg} [{bar:40}] {pos}/{len} runs, {elapsed} wall, {eta} left",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(name.to_string());
    bar
}
