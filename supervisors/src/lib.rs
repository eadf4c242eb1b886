//! The control components of Fig. 3 and the assembly of the whole tree.
//!
//! # Where this sits
//!
//! Above `components`: it builds the supervisor hierarchy (root,
//! LocalizationSupervisor, VisionSupervisor, MobileSupervisor and the
//! ErrorRecoverySupervisor) from config ([`tree`]), and holds the
//! ErrorRecoverer, the paper's GSPN as live control logic
//! ([`error_recoverer`], and its actor in [`recoverer`]). It depends on
//! `runtime`, `components`, `interfaces` and `gspn`; nothing but the
//! launcher depends on it.
//!
//! Each supervisor's router is its part of the traffic: it gathers its
//! children's events for the ERS and delivers the ERS's commands to its own
//! children, in the sender's task, so that a lockstep run is deterministic.

pub mod behavior_tree;
pub mod error_recoverer;
pub mod nav_leaves;
pub mod recoverer;
pub mod report;
pub mod supervised;
pub mod tree;
