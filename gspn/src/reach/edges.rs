//! The reachability graph's edges, as exploration writes them and as the
//! graph keeps them.
//!
//! Edges are most of exploration's memory (Kanban has ten per marking), so
//! they take the narrowest form the net allows. An edge is one 32-bit
//! word, target and transition together, on nets of up to 256 transitions
//! while the states number fewer than 2^24; otherwise targets and
//! transition indices are two parallel arrays (one, two or four bytes an
//! index). Each state's first edge is a 32-bit offset until the edges
//! number 2^32. Exploration writes through [`EdgeBuf`], so that the hot
//! loop is compiled once per form and never branches on it.

use super::budget::Growth;
use super::growth::{has_room, make_room, vec_growth};

/// An edge of the reachability graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// Target state.
    pub target: u32,
    /// Transition that fires.
    pub transition: u32,
}

/// The edges of the graph in edge order, each a target state and the
/// transition that fires.
///
/// Edges are most of exploration's memory (Kanban has ten per marking).
/// On a net of at most 256 transitions whose graph has fewer than 2^24
/// states, as every benchmark here, an edge is one word of four bytes,
/// target and transition together. Against two parallel arrays (five
/// bytes an edge) that explores Kanban N=4 and N=5 about 5% faster: a
/// fifth fewer pages to fault in, and one store an edge instead of two.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Edges {
    /// `target << 8 | transition` per edge.
    Packed(Vec<u32>),
    /// Targets, and transitions in the narrowest width the net allows.
    Split {
        /// The target of each edge.
        targets: Vec<u32>,
        /// The transition of each edge.
        labels: EdgeLabels,
    },
}

/// States below which [`Edges::Packed`] holds every target.
pub const PACKED_STATES: u32 = 1 << 24;

impl Edges {
    /// Edge `k`.
    #[inline]
    pub fn get(&self, k: usize) -> Edge {
        match self {
            Self::Packed(words) => Edge {
                target: words[k] >> 8,
                transition: words[k] & 0xFF,
            },
            Self::Split { targets, labels } => Edge {
                target: targets[k],
                transition: labels.get(k),
            },
        }
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        match self {
            Self::Packed(words) => words.len(),
            Self::Split { targets, .. } => targets.len(),
        }
    }

    /// True when there are no edges.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The transition each edge fires, in edge order, when edges are not
/// packed: one byte an edge when the net has at most 256 transitions, two
/// bytes up to 65 536 transitions, and four beyond.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EdgeLabels {
    /// Transition indices of a net with at most 256 transitions.
    Byte(Vec<u8>),
    /// Transition indices of a net with at most 65 536 transitions.
    Narrow(Vec<u16>),
    /// Transition indices of a bigger net.
    Wide(Vec<u32>),
}

impl EdgeLabels {
    /// The transition of edge `k`.
    #[inline]
    pub fn get(&self, k: usize) -> u32 {
        match self {
            Self::Byte(v) => u32::from(v[k]),
            Self::Narrow(v) => u32::from(v[k]),
            Self::Wide(v) => v[k],
        }
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        match self {
            Self::Byte(v) => v.len(),
            Self::Narrow(v) => v.len(),
            Self::Wide(v) => v.len(),
        }
    }

    /// True when there are no edges.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Where each state's edges begin, as indices into the edge arrays, with
/// one more entry at the end: four bytes a state while the edges number
/// fewer than 2³², as in any graph that fits a workstation's memory, and
/// eight beyond, switched to when the count first passes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EdgeOffsets {
    /// Offsets that fit in 32 bits.
    Narrow(Vec<u32>),
    /// Offsets of a graph with 2³² edges or more.
    Wide(Vec<u64>),
}

impl EdgeOffsets {
    /// The offsets `[0]`: no states yet.
    pub(super) fn new() -> Self {
        Self::Narrow(vec![0])
    }

    /// Offset `i`: where state `i`'s edges begin, or for `i` = the number
    /// of states, how many edges there are.
    #[inline]
    pub fn get(&self, i: usize) -> usize {
        match self {
            Self::Narrow(v) => v[i] as usize,
            Self::Wide(v) => v[i] as usize,
        }
    }

    /// Number of offsets: one more than the states.
    pub fn len(&self) -> usize {
        match self {
            Self::Narrow(v) => v.len(),
            Self::Wide(v) => v.len(),
        }
    }

    /// Never true: there is always the final offset.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends the offset where the next state's edges begin.
    #[inline(always)]
    pub(super) fn push(&mut self, offset: usize) {
        match self {
            Self::Narrow(v) => match u32::try_from(offset) {
                Ok(o) => v.push(o),
                Err(_) => {
                    let mut wide: Vec<u64> = v.iter().map(|&o| u64::from(o)).collect();
                    wide.push(offset as u64);
                    *self = Self::Wide(wide);
                }
            },
            Self::Wide(v) => v.push(offset as u64),
        }
    }

    /// Makes room for `extra` more offsets.
    #[inline(always)]
    pub(super) fn make_room(&mut self, extra: usize) {
        match self {
            Self::Narrow(v) => make_room(v, extra),
            Self::Wide(v) => make_room(v, extra),
        }
    }

    /// The state whose edges include edge `edge`.
    pub(super) fn state_of_edge(&self, edge: usize) -> usize {
        match self {
            Self::Narrow(v) => v.partition_point(|&e| e as usize <= edge) - 1,
            Self::Wide(v) => v.partition_point(|&e| e as usize <= edge) - 1,
        }
    }

    /// Bytes held.
    pub(super) fn bytes(&self) -> usize {
        match self {
            Self::Narrow(v) => v.len() * 4,
            Self::Wide(v) => v.len() * 8,
        }
    }

    /// Bytes asked for: the capacity.
    pub(super) fn capacity_bytes(&self) -> usize {
        match self {
            Self::Narrow(v) => v.capacity() * 4,
            Self::Wide(v) => v.capacity() * 8,
        }
    }

    /// True when there is room for `extra` more offsets without growing.
    #[inline(always)]
    pub(super) fn has_room(&self, extra: usize) -> bool {
        match self {
            Self::Narrow(v) => has_room(v, extra),
            Self::Wide(v) => has_room(v, extra),
        }
    }

    /// How [`Self::make_room`] for `extra` more offsets would change the
    /// bytes held.
    pub(super) fn growth(&self, extra: usize) -> Growth {
        match self {
            Self::Narrow(v) => vec_growth(v, extra),
            Self::Wide(v) => vec_growth(v, extra),
        }
    }
}

/// How exploration writes a transition index when edges are split: `u16`
/// or `u32` (the one-byte labels of [`ByteEdges`] need no trait).
pub(super) trait Label: Copy {
    fn of(t: u32) -> Self;
    fn into_labels(v: Vec<Self>) -> EdgeLabels;
}

/// How exploration writes edges.
pub(super) trait EdgeBuf: Default {
    fn len(&self) -> usize;
    /// Makes room for `extra` more edges.
    fn make_room(&mut self, extra: usize);
    fn push(&mut self, target: u32, transition: u32);
    /// Bytes the edges take.
    fn bytes(&self) -> usize;
    /// Bytes asked for: the capacity.
    fn capacity_bytes(&self) -> usize;
    /// True when there is room for `extra` more edges without growing.
    fn has_room(&self, extra: usize) -> bool;
    /// How [`Self::make_room`] for `extra` more edges would change the
    /// bytes held (their capacity).
    fn growth(&self, extra: usize) -> Growth;
    fn finish(self) -> Edges;
}

/// The edges of a net with at most 256 transitions: packed words until a
/// target reaches [`PACKED_STATES`], then two arrays.
#[derive(Debug, Default)]
pub(super) struct ByteEdges {
    /// Packed edges, or targets once `labels` holds the transitions.
    pub(super) words: Vec<u32>,
    pub(super) labels: Option<Vec<u8>>,
}

impl ByteEdges {
    /// Splits the packed edges into targets and transitions, in place but
    /// for the new array of transitions.
    #[cold]
    pub(super) fn unpack(&mut self) {
        let mut labels = Vec::with_capacity(self.words.capacity());
        for w in &mut self.words {
            labels.push((*w & 0xFF) as u8);
            *w >>= 8;
        }
        self.labels = Some(labels);
    }
}

impl EdgeBuf for ByteEdges {
    fn len(&self) -> usize {
        self.words.len()
    }

    #[inline(always)]
    fn make_room(&mut self, extra: usize) {
        make_room(&mut self.words, extra);
        if let Some(labels) = &mut self.labels {
            make_room(labels, extra);
        }
    }

    #[inline(always)]
    fn push(&mut self, target: u32, transition: u32) {
        match &mut self.labels {
            None if target < PACKED_STATES => self.words.push(target << 8 | transition),
            Some(labels) => {
                self.words.push(target);
                labels.push(transition as u8);
            }
            None => {
                self.unpack();
                self.push(target, transition);
            }
        }
    }

    fn bytes(&self) -> usize {
        self.words.len() * 4 + self.labels.as_ref().map_or(0, Vec::len)
    }

    fn capacity_bytes(&self) -> usize {
        // While the edges are packed, the labels that splitting them would
        // make (a byte an edge) count already: see `growth`.
        self.words.capacity() * 4
            + self
                .labels
                .as_ref()
                .map_or(self.words.capacity(), Vec::capacity)
    }

    #[inline(always)]
    fn has_room(&self, extra: usize) -> bool {
        has_room(&self.words, extra) && self.labels.as_ref().is_none_or(|l| has_room(l, extra))
    }

    fn growth(&self, extra: usize) -> Growth {
        // Splitting the edges makes the labels, a byte an edge, as long as
        // the words' capacity: counted from the start, while the edges are
        // packed, so that the split never passes the budget.
        let words = vec_growth(&self.words, extra);
        let labels = match &self.labels {
            Some(l) => vec_growth(l, extra),
            None => Growth {
                old: self.words.capacity(),
                new: words.new / 4,
                copied: false,
            },
        };
        words.and(labels)
    }

    fn finish(self) -> Edges {
        match self.labels {
            None => Edges::Packed(self.words),
            Some(labels) => Edges::Split {
                targets: self.words,
                labels: EdgeLabels::Byte(labels),
            },
        }
    }
}

/// The edges of a net with more than 256 transitions: targets, and
/// transitions as `L`.
#[derive(Debug)]
pub(super) struct SplitEdges<L> {
    pub(super) targets: Vec<u32>,
    pub(super) labels: Vec<L>,
}

impl<L> Default for SplitEdges<L> {
    fn default() -> Self {
        Self {
            targets: Vec::new(),
            labels: Vec::new(),
        }
    }
}

impl<L: Label> EdgeBuf for SplitEdges<L> {
    fn len(&self) -> usize {
        self.targets.len()
    }

    #[inline(always)]
    fn make_room(&mut self, extra: usize) {
        make_room(&mut self.targets, extra);
        make_room(&mut self.labels, extra);
    }

    #[inline(always)]
    fn push(&mut self, target: u32, transition: u32) {
        self.targets.push(target);
        self.labels.push(L::of(transition));
    }

    fn bytes(&self) -> usize {
        self.targets.len() * 4 + self.labels.len() * std::mem::size_of::<L>()
    }

    fn capacity_bytes(&self) -> usize {
        self.targets.capacity() * 4 + self.labels.capacity() * std::mem::size_of::<L>()
    }

    #[inline(always)]
    fn has_room(&self, extra: usize) -> bool {
        has_room(&self.targets, extra) && has_room(&self.labels, extra)
    }

    fn growth(&self, extra: usize) -> Growth {
        vec_growth(&self.targets, extra).and(vec_growth(&self.labels, extra))
    }

    fn finish(self) -> Edges {
        Edges::Split {
            targets: self.targets,
            labels: L::into_labels(self.labels),
        }
    }
}

impl Label for u16 {
    #[inline(always)]
    fn of(t: u32) -> Self {
        // Chosen only for nets whose transition indices fit.
        t as u16
    }

    fn into_labels(v: Vec<Self>) -> EdgeLabels {
        EdgeLabels::Narrow(v)
    }
}

impl Label for u32 {
    #[inline(always)]
    fn of(t: u32) -> Self {
        t
    }

    fn into_labels(v: Vec<Self>) -> EdgeLabels {
        EdgeLabels::Wide(v)
    }
}
