//! The subcommands, one module each; `main.rs` only parses and dispatches.
//!
//! - [`gspn`]: analyse, convert, draw, simulate nets;
//! - [`run`]: the whole stack on a scenario;
//! - [`experiment`]: the paper's §5.1–§5.3;
//! - [`eval`]: the dependability evaluation against the Nav2-style baseline;
//! - [`logs`]: filters a run's JSON-lines log, or prints its timeline;
//! - [`progress`]: progress bars for long runs;
//! - [`sim`]: the simulator on its own;
//! - [`bench`]: the benchmarks against the peers (`bench_runtime`,
//!   `bench_sim`, and the GSPN one in `bench` itself).

pub(crate) mod bench;
mod bench_runtime;
mod bench_sim;
mod bench_stack;
pub(crate) mod eval;
pub(crate) mod experiment;
pub(crate) mod gspn;
pub(crate) mod logs;
pub(crate) mod progress;
pub(crate) mod run;
pub(crate) mod sim;

use std::path::Path;

use anyhow::{Context, Result};

/// Writes `text` to `path` through a temporary file and a rename.
pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp~");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}
