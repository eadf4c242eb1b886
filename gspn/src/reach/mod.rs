//! Reachability graph: breadth-first exploration with packed markings.
//!
//! The explorer is one concern a file:
//!
//! - [`store`]: the marking layout (a bit field a place, with guard bits)
//!   and the flat store of packed markings;
//! - [`sizing`]: how wide each field starts (semiflow bounds, a seeded
//!   walk) and how it widens;
//! - `table` and `compact`: the set of markings seen, sixteen-byte tagged
//!   slots or eight-byte compact ones;
//! - [`edges`]: the edge buffers, packed words or split arrays;
//! - `enabling`: whole-word and AVX2 enabling tests on packed markings;
//! - `hot_loop`: the one-word fast path, where nearly all the time goes;
//! - `explore`: exploration itself, its general path and its limits;
//! - `growth` and [`budget`]: how arrays grow, and the memory budget.
//!
//! The firing rule, which is the net's semantics rather than the
//! explorer's, is [`crate::firing`]; it is re-exported here.

use thiserror::Error;

mod budget;
mod compact;
mod edges;
pub(crate) mod enabling;
mod explore;
mod growth;
mod hot_loop;
mod sizing;
mod store;
mod table;

pub use crate::firing::{enabling_degree, firing_value, format_marking, FiringRule, TokenOverflow};
pub use budget::{default_budget, MemoryLimits, BUDGET_FRACTION};
pub use edges::{Edge, EdgeLabels, EdgeOffsets, Edges, PACKED_STATES};
pub use explore::explore;
pub use store::{Layout, MarkingStore};

// The tests see the whole explorer, as they did when it was one file.
#[cfg(test)]
use {
    crate::model::{Net, Timing},
    compact::{CompactTable, Probe},
    edges::*,
    enabling::*,
    explore::*,
    growth::*,
    sizing::*,
    store::*,
    table::*,
};

/// Why exploration stopped.
#[derive(Debug, Error, PartialEq)]
pub enum ReachError {
    /// More markings than `--max-states` allows, for example on an unbounded net.
    #[error("the state space exceeds --max-states {limit} (the net may be unbounded); last marking explored: {marking}")]
    TooManyStates {
        /// The limit.
        limit: usize,
        /// A marking near the frontier, for diagnosis.
        marking: String,
    },
    /// Exploration would hold more bytes than its budget
    /// ([`ExploreOptions::max_bytes`]), for example on an unbounded net.
    #[error("the state space exceeds --max-memory {limit} bytes after {states} markings (the net may be unbounded); last marking explored: {marking}")]
    TooMuchMemory {
        /// The budget, in bytes.
        limit: usize,
        /// Markings stored when exploration stopped.
        states: usize,
        /// A marking near the frontier, for diagnosis.
        marking: String,
    },
    /// A place would hold more tokens than the encoding allows (2^31 − 1).
    #[error("place `{0}` would exceed 2^31 - 1 tokens: the net is unbounded or its counts are too large")]
    Unbounded(String),
    /// A bug: the encoding disagrees with itself.
    #[error("internal error in exploration: {0}")]
    Internal(String),
}

/// Options for [`explore`].
#[derive(Debug, Clone, Copy)]
pub struct ExploreOptions {
    /// Stop with [`ReachError::TooManyStates`] beyond this many markings.
    pub max_states: usize,
    /// Stop with [`ReachError::TooMuchMemory`] before the state table,
    /// the markings and the edges would hold more than this many bytes;
    /// `None` takes [`default_budget`] when exploration starts (half the
    /// tightest of available memory, `ulimit -v` and the cgroup's limit),
    /// or no budget where none of those can be read.
    pub max_bytes: Option<usize>,
}

impl Default for ExploreOptions {
    fn default() -> Self {
        Self {
            max_states: 50_000_000,
            max_bytes: None,
        }
    }
}

/// The explored reachability graph, tangible and vanishing markings together.
#[derive(Debug, Clone)]
pub struct ReachabilityGraph {
    /// Every reachable marking; state 0 is the initial marking.
    pub store: MarkingStore,
    /// `vanishing[i]` is true when an immediate transition is enabled in state `i`.
    pub vanishing: Vec<bool>,
    /// Edges of state `i` are `edge_start.get(i)..edge_start.get(i + 1)`,
    /// indices into `edges`.
    pub edge_start: EdgeOffsets,
    /// Every edge.
    pub edges: Edges,
    /// Bytes exploration held at its end: the state table, the markings,
    /// the edges and their index.
    pub peak_bytes: usize,
    /// How many times a place outgrew its bit field, so that exploration
    /// widened it and re-encoded every marking stored so far.
    pub widenings: usize,
}

impl ReachabilityGraph {
    /// Number of markings.
    pub fn len(&self) -> usize {
        self.vanishing.len()
    }

    /// True when there are no markings (never, after [`explore`]).
    pub fn is_empty(&self) -> bool {
        self.vanishing.is_empty()
    }

    /// Edges leaving state `i`, in firing order.
    pub fn out(&self, i: usize) -> impl ExactSizeIterator<Item = Edge> + Clone + '_ {
        (self.edge_start.get(i)..self.edge_start.get(i + 1)).map(|k| self.edges.get(k))
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// States with no enabled transition.
    pub fn dead(&self) -> Vec<u32> {
        (0..self.len())
            .filter(|&i| self.edge_start.get(i) == self.edge_start.get(i + 1))
            .map(|i| i as u32)
            .collect()
    }

    /// Number of vanishing markings.
    pub fn vanishing_count(&self) -> usize {
        self.vanishing.iter().filter(|v| **v).count()
    }
}

#[cfg(test)]
mod tests;
