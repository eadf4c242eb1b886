//! `petrinav bench ...`: benchmarks against named peers, in one run.

use anyhow::Result;
use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCommand {}

pub(crate) fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {}
}
