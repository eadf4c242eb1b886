//! The library half of the launcher: the pieces that join crates which must
//! not depend on one another. The binary (`src/main.rs`) is the command line.

pub mod bridge;
pub mod eval;
pub mod plot;
pub mod stack;
