//! # gspn — the Petri-net engine of petrinav
//!
//! In Fig. 3 of the paper this crate is the inside of the ErrorRecoverer: the
//! generalized stochastic Petri net (GSPN) that decides how the robot
//! recovers, and the analysis that scores how well it is doing. It depends on
//! nothing else of petrinav, so it also stands alone beside GreatSPN and
//! Storm as a GSPN analyser.
//!
//! The pipeline:
//!
//! 1. [`format`] reads a net (native TOML, GreatSPN PNPRO, PIPE PNML) into a
//!    [`model::Net`] and validates it.
//! 2. [`reach`] explores the reachability graph breadth first, with packed
//!    markings whose bit fields [`invariants`] sizes from the P-semiflows.
//! 3. [`ctmc`] eliminates the vanishing markings, leaving the CTMC over the
//!    tangible ones.
//! 4. [`solve`] finds the long-run distribution three ways (the paper's
//!    embedded-chain method, a sparse direct solve, Gauss–Seidel/SOR), splits
//!    reducible chains into recurrent classes, and computes the mean time to
//!    absorption of nets that deadlock.
//! 5. [`analysis`] evaluates measures written in [`expr`]'s syntax.
//!
//! ## Firing semantics
//!
//! - A transition is enabled when every input place holds at least the arc's
//!   multiplicity, every inhibitor place holds fewer tokens than its arc's
//!   multiplicity, and firing would not exceed any place capacity.
//! - A marking in which an immediate transition is enabled is *vanishing*.
//!   Only the enabled immediates of the highest priority may fire, each with
//!   probability weight / (sum of their weights). Timed transitions never fire
//!   in a vanishing marking.
//! - In a *tangible* marking every enabled timed transition races. Its rate is
//!   `rate` (single server), `rate·min(k, d)` (k servers) or `rate·d`
//!   (infinite server), where `d` is the enabling degree.
//!
//! The native TOML format is documented in [`format::toml_net`].

pub mod analysis;
pub mod ctmc;
pub mod expr;
pub mod firing;
pub mod format;
pub mod graph;
pub mod invariants;
pub mod learning;
pub mod model;
pub mod models;
pub mod reach;
pub mod simulate;
pub mod solve;
mod sparse;
pub mod transient;

pub use analysis::{analyze, Analysis, AnalysisError, AnalysisOptions};
pub use model::{Net, NetBuilder};
