//! Reachability graph: breadth-first exploration with packed markings.
//!
//! A marking is stored as a few `u64` words. Each place gets a bit field:
//!
//! - exactly as wide as its bound, when a P-semiflow bounds it
//!   ([`crate::invariants`]); on a conservative net such as Kanban or FMS
//!   every place is bounded and no field ever changes width;
//! - otherwise as wide as the tokens seen so far, starting from what a
//!   short seeded walk of the token game met. When a successor would
//!   overflow such a field, the field is widened and the whole store
//!   re-encoded, with room to grow unless the room would cost a word.
//!
//! Kanban N=5 (16 places, at most 5 tokens each) fits one word per marking.
//!
//! Successors are computed on the packed form: firing a transition adds and
//! subtracts a precomputed per-word delta, so the hot loop never re-encodes a
//! marking. States are numbered in discovery order, which is the BFS queue
//! itself. The set of markings seen is an open-addressing table: when a
//! marking fits one word with a few bits to spare, as on every benchmark
//! here, a slot is eight bytes holding the state number and the part of
//! the marking its position does not already tell (see `compact`);
//! otherwise a slot is sixteen bytes, a tag and the state number. An edge
//! is one 32-bit word, target and transition together, on nets of up to
//! 256 transitions while the states number fewer than 2^24; otherwise
//! targets and transition indices are two parallel arrays (two bytes an
//! index up to 65 536 transitions). Each state's first edge is a 32-bit
//! offset.

use thiserror::Error;

use crate::model::{Net, Servers, Timing, MAX_TOKENS};

mod budget;
mod compact;

pub use budget::{default_budget, MemoryLimits, BUDGET_FRACTION};
use budget::{Budget, Growth};
use compact::{CompactTable, Probe};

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

/// A firing would take a place past [`MAX_TOKENS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TokenOverflow {
    /// The place.
    pub place: usize,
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

/// Where each place's bit field lives.
///
/// Every field has a guard bit just above it, always zero in a stored
/// marking. Guards make whole-word arithmetic safe: setting every guard and
/// subtracting packed thresholds leaves a field's guard set exactly when
/// the field is at least its threshold, with no borrow into the next field;
/// and a successor whose field outgrew its width shows as a set guard.
#[derive(Debug, Clone)]
pub struct Layout {
    word: Vec<u32>,
    shift: Vec<u32>,
    width: Vec<u32>,
    words: usize,
    /// The guard bits of each word.
    guards: Vec<u64>,
}

impl Layout {
    fn new(widths: Vec<u32>) -> Self {
        let mut word = Vec::with_capacity(widths.len());
        let mut shift = Vec::with_capacity(widths.len());
        let mut guards = vec![0u64];
        let (mut w, mut s) = (0u32, 0u32);
        for &b in &widths {
            // The field and its guard.
            if s + b + 1 > 64 {
                w += 1;
                s = 0;
                guards.push(0);
            }
            word.push(w);
            shift.push(s);
            guards[w as usize] |= 1u64 << (s + b);
            s += b + 1;
        }
        let words = if widths.is_empty() { 1 } else { w as usize + 1 };
        guards.truncate(words);
        Self {
            word,
            shift,
            width: widths,
            words,
            guards,
        }
    }

    /// Words per marking.
    pub fn words(&self) -> usize {
        self.words
    }

    fn max(&self, p: usize) -> u32 {
        if self.width[p] >= 32 {
            u32::MAX
        } else {
            (1u32 << self.width[p]) - 1
        }
    }

    fn encode(&self, m: &[u32], out: &mut [u64]) {
        out.iter_mut().for_each(|w| *w = 0);
        for (p, &v) in m.iter().enumerate() {
            out[self.word[p] as usize] |= u64::from(v) << self.shift[p];
        }
    }

    /// How each place's field moves from this layout to `to`, for
    /// re-encoding markings without unpacking them.
    fn moves_to(&self, to: &Layout) -> Vec<FieldMove> {
        (0..self.width.len())
            .map(|p| FieldMove {
                from_word: self.word[p] as usize,
                from_shift: self.shift[p],
                mask: (1u64 << self.width[p]) - 1,
                to_word: to.word[p] as usize,
                to_shift: to.shift[p],
            })
            .collect()
    }

    fn decode(&self, key: &[u64], m: &mut [u32]) {
        for (p, v) in m.iter_mut().enumerate() {
            let mask = (1u64 << self.width[p]) - 1;
            *v = ((key[self.word[p] as usize] >> self.shift[p]) & mask) as u32;
        }
    }
}

/// Where one place's field goes when the layout widens: its bits
/// `(old[from_word] >> from_shift) & mask` land at `to_shift` of `to_word`.
#[derive(Debug, Clone, Copy)]
struct FieldMove {
    from_word: usize,
    from_shift: u32,
    mask: u64,
    to_word: usize,
    to_shift: u32,
}

/// Packed markings, one after another.
#[derive(Debug, Clone)]
pub struct MarkingStore {
    layout: Layout,
    places: usize,
    words: Vec<u64>,
}

impl MarkingStore {
    fn new(layout: Layout, places: usize) -> Self {
        Self {
            layout,
            places,
            words: Vec::new(),
        }
    }

    /// Number of markings stored.
    pub fn len(&self) -> usize {
        self.words.len() / self.layout.words
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// Number of places per marking.
    pub fn places(&self) -> usize {
        self.places
    }

    fn key(&self, i: usize) -> &[u64] {
        let w = self.layout.words;
        &self.words[i * w..(i + 1) * w]
    }

    /// Writes marking `i` into `m` (one entry per place).
    pub fn decode_into(&self, i: usize, m: &mut [u32]) {
        self.layout.decode(self.key(i), m);
    }

    /// Marking `i` as a token vector.
    pub fn get(&self, i: usize) -> Vec<u32> {
        let mut m = vec![0; self.places];
        self.decode_into(i, &mut m);
        m
    }

    /// Bytes used by the packed markings.
    pub fn bytes(&self) -> usize {
        self.words.len() * 8
    }

    /// A store holding only the markings `keep`, in that order.
    pub fn select(&self, keep: impl Iterator<Item = usize>) -> Self {
        let mut out = Self::new(self.layout.clone(), self.places);
        for i in keep {
            out.words.extend_from_slice(self.key(i));
        }
        out.words.shrink_to_fit();
        out
    }
}

/// Hashes a packed marking. Table slots come from the low bits, so every
/// bit of every word must reach them: each word goes through MurmurHash3's
/// 64-bit finalizer, which mixes every input bit into every output bit.
/// (A weaker mix once left the top ten bits of a word out of the slot
/// index, and probes on Kanban ran five to seven slots long.)
#[inline]
fn hash_key(key: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &w in key {
        h = fmix64(h ^ w);
    }
    h
}

#[inline(always)]
fn fmix64(mut h: u64) -> u64 {
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^ (h >> 33)
}

/// Open-addressing set of state numbers, keyed by the packed marking, for
/// markings [`CompactTable`] cannot hold.
///
/// A slot holds the state number and a 64-bit tag. When a marking fits one
/// word the tag is the marking itself, so a probe is decided by the slot
/// alone: one cache miss per successor, never a second one into the
/// marking store. Wider markings keep the full hash as the tag and compare
/// with the store only when the tags agree.
struct StateTable {
    slots: Vec<Slot>,
    mask: usize,
    /// True when markings are one word and tags are the markings.
    exact: bool,
}

#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Slot {
    tag: u64,
    id: u32,
}

const EMPTY: Slot = Slot {
    tag: 0,
    id: u32::MAX,
};

impl StateTable {
    fn with_capacity(n: usize, words: usize) -> Self {
        let cap = (n * 2).next_power_of_two().max(1024);
        Self {
            slots: empty_slots(cap, EMPTY),
            mask: cap - 1,
            exact: words == 1,
        }
    }

    #[inline]
    fn tag(&self, key: &[u64], hash: u64) -> u64 {
        if self.exact {
            key[0]
        } else {
            hash
        }
    }

    /// Finds `key`: `Ok(id)` if present, `Err(slot index)` where it would go.
    #[inline(always)]
    fn find(&self, store: &MarkingStore, key: &[u64], hash: u64) -> Result<u32, usize> {
        let w = store.layout.words;
        let tag = self.tag(key, hash);
        let mut i = hash as usize & self.mask;
        loop {
            let s = self.slots[i];
            if s.id == u32::MAX {
                return Err(i);
            }
            if s.tag == tag {
                let off = s.id as usize * w;
                if self.exact || &store.words[off..off + w] == key {
                    return Ok(s.id);
                }
            }
            i = (i + 1) & self.mask;
        }
    }

    /// Stores `key` as a new state in the empty slot `i` that [`Self::find`] returned.
    #[inline]
    fn insert_at(&mut self, store: &mut MarkingStore, key: &[u64], hash: u64, i: usize) -> u32 {
        let id = store.len() as u32;
        self.slots[i] = Slot {
            tag: self.tag(key, hash),
            id,
        };
        store.words.extend_from_slice(key);
        id
    }

    /// Grows the table so that it holds `extra` more states.
    fn reserve(&mut self, store: &MarkingStore, extra: usize) {
        let cap = grown_capacity(self.slots.len(), store.len() + extra);
        if cap != self.slots.len() {
            self.rebuild(store, cap, false);
        }
    }

    /// Asks the CPU to start loading the slot where a probe for `hash` begins.
    #[inline]
    fn prefetch(&self, hash: u64) {
        prefetch(self.slots.as_ptr().wrapping_add(hash as usize & self.mask));
    }

    /// Re-inserts every stored marking into `cap` slots. `re_encoded`
    /// says the layout widened, so the old tags are stale and whether tags
    /// are exact may have changed.
    fn rebuild(&mut self, store: &MarkingStore, cap: usize, re_encoded: bool) {
        let old = std::mem::replace(&mut self.slots, empty_slots(cap, EMPTY));
        self.mask = cap - 1;
        self.exact = store.layout.words == 1;
        if self.exact && !re_encoded {
            // The tags are the markings, so the old table can be read in slot
            // order, which is nearly hash order: the writes then sweep the
            // new table instead of landing at random, one cache miss each.
            for s in old.iter().filter(|s| s.id != u32::MAX) {
                let mut i = hash_key(std::slice::from_ref(&s.tag)) as usize & self.mask;
                while self.slots[i].id != u32::MAX {
                    i = (i + 1) & self.mask;
                }
                self.slots[i] = *s;
            }
            return;
        }
        drop(old);
        for id in 0..store.len() {
            let key = store.key(id);
            let hash = hash_key(key);
            let mut i = hash as usize & self.mask;
            while self.slots[i].id != u32::MAX {
                i = (i + 1) & self.mask;
            }
            self.slots[i] = Slot {
                tag: self.tag(key, hash),
                id: id as u32,
            };
        }
    }
}

/// The set of markings seen: eight-byte slots when markings fit one word
/// with room to spare ([`compact`]), sixteen-byte tagged slots otherwise.
enum Table {
    Tagged(StateTable),
    Compact(CompactTable),
}

impl Table {
    /// A table of `cap` slots (a power of two) holding every marking in
    /// `store`, of the kind its layout allows.
    fn for_store(store: &MarkingStore, mut cap: usize) -> Self {
        let layout = &store.layout;
        while store.len() > table_holds(cap) {
            cap *= 2;
        }
        if let Some(coding) = compact::Coding::new(layout) {
            'size: while let Some(mut t) = CompactTable::new(coding.clone(), cap) {
                for id in 0..store.len() {
                    match t.probe(coding.hash(coding.code(store.key(id)[0]))) {
                        Probe::Vacant(at) => t.insert(at, id as u32),
                        Probe::Full => {
                            cap *= 2;
                            continue 'size;
                        }
                        Probe::Found(_) => unreachable!("stored markings are distinct"),
                    }
                }
                return Self::Compact(t);
            }
        }
        let mut t = StateTable::with_capacity(cap / 2, layout.words);
        if !store.is_empty() {
            t.rebuild(store, t.slots.len(), true);
        }
        Self::Tagged(t)
    }

    /// The hash a probe for `key` starts from.
    #[inline]
    fn hash(&self, key: &[u64]) -> u64 {
        match self {
            Self::Tagged(_) => hash_key(key),
            Self::Compact(t) => t.coding().hash(t.coding().code(key[0])),
        }
    }

    #[inline]
    fn prefetch(&self, hash: u64) {
        match self {
            Self::Tagged(t) => t.prefetch(hash),
            Self::Compact(t) => t.prefetch(hash),
        }
    }

    /// Grows the table so that it holds `extra` more states; true when
    /// that changed the hash of a marking ([`CompactTable::grown`]), so
    /// that hashes computed before must be computed again.
    #[must_use]
    fn reserve(&mut self, store: &MarkingStore, extra: usize) -> bool {
        match self {
            Self::Tagged(t) => {
                t.reserve(store, extra);
                false
            }
            Self::Compact(t) => {
                let cap = grown_capacity(t.capacity(), store.len() + extra);
                if cap == t.capacity() {
                    return false;
                }
                let strong = t.coding().is_strong();
                *t = t.grown(cap);
                t.coding().is_strong() != strong
            }
        }
    }

    /// The state of `key`, whose hash is `hash`: an old one, or a new one
    /// stored now unless the store already holds `limit` states, when
    /// there is no room (`None`).
    fn get_or_insert(
        &mut self,
        store: &mut MarkingStore,
        key: &[u64],
        hash: u64,
        limit: usize,
    ) -> Option<u32> {
        match self {
            Self::Tagged(t) => match t.find(store, key, hash) {
                Ok(id) => Some(id),
                Err(_) if store.len() >= limit => None,
                Err(slot) => Some(t.insert_at(store, key, hash, slot)),
            },
            Self::Compact(t) => loop {
                // Growing may change the hash ([`CompactTable::grown`]).
                let hash = t.coding().hash(t.coding().code(key[0]));
                match t.probe(hash) {
                    Probe::Found(id) => return Some(id),
                    Probe::Vacant(_) if store.len() >= limit => return None,
                    Probe::Vacant(at) => {
                        let id = store.len() as u32;
                        t.insert(at, id);
                        store.words.extend_from_slice(key);
                        return Some(id);
                    }
                    Probe::Full => *t = t.grown(t.capacity() * 2),
                }
            },
        }
    }

    fn capacity(&self) -> usize {
        match self {
            Self::Tagged(t) => t.slots.len(),
            Self::Compact(t) => t.capacity(),
        }
    }

    fn bytes(&self) -> usize {
        match self {
            Self::Tagged(t) => t.slots.len() * std::mem::size_of::<Slot>(),
            Self::Compact(t) => t.bytes(),
        }
    }

    /// How growing to `cap` slots would change the bytes held: the old
    /// table lives on while the new one is filled.
    fn growth(&self, cap: usize) -> Growth {
        table_growth(self.bytes(), self.capacity(), cap)
    }
}

/// How a table of `bytes` in `slots` slots changes when it grows to `cap`.
fn table_growth(bytes: usize, slots: usize, cap: usize) -> Growth {
    Growth {
        old: bytes,
        new: bytes / slots.max(1) * cap,
        copied: cap != slots,
    }
}

/// How many times over a state table grows when it is full
/// ([`table_holds`]). Fourfold rather than twofold halves the number of
/// rebuilds and re-inserts a third of the states instead of all of them;
/// and it keeps a big table's load between an eighth and a half instead of
/// between a quarter and a half, so that fewer probes run past their first
/// slot, each of which costs a mispredicted branch. Kanban N=3 to 5
/// explores 14 to 25% faster for it (best of repeated runs). The price is
/// a table up to twice as big as twofold growth would leave, at worst 64
/// bytes a marking in compact slots (Kanban N=4 takes 37, N=5 26).
const TABLE_GROWTH: usize = 4;

/// The most slots a state table has while it is kept at most a quarter
/// full, not half: 16 MiB of compact slots. Up to there memory is cheap
/// beside the edges, and the sparser table makes probes shorter still.
/// Kanban N=3 to 5 explore 15 to 20% faster for it; the price is a 64 MiB
/// table from 2^19 states on instead of from 2^20, at worst 128 bytes a
/// marking in compact slots, where the edges alone take about 40.
const SPARSE_SLOTS: usize = 1 << 21;

/// The most states a table of `cap` slots holds before it grows.
fn table_holds(cap: usize) -> usize {
    if cap <= SPARSE_SLOTS {
        cap / 4
    } else {
        cap / 2
    }
}

/// The capacity a state table of `cap` slots grows to so that it holds
/// `states` states: `cap` itself if they fit.
fn grown_capacity(mut cap: usize, states: usize) -> usize {
    while states > table_holds(cap) {
        cap *= TABLE_GROWTH;
    }
    cap
}

/// `n` empty slots. A big table is asked to live on huge pages: its probes
/// land at random, and with 4 KiB pages nearly each one would also miss the
/// TLB.
fn empty_slots<T: Copy>(n: usize, empty: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge_pages(v.as_mut_ptr(), n * std::mem::size_of::<T>());
    v.resize(n, empty);
    v
}

/// Advises the kernel to back `len` bytes at `p` with transparent huge
/// pages, where the system leaves that to the program (`madvise` mode).
fn advise_huge_pages<T>(p: *mut T, len: usize) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = (p as usize).next_multiple_of(HUGE);
        let end = (p as usize + len) / HUGE * HUGE;
        if end > start {
            // SAFETY: the range lies inside one live allocation of ours, and
            // MADV_HUGEPAGE changes only how it is backed, never its contents;
            // a failure (no THP support) leaves ordinary pages.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, len);
}

/// Asks the CPU to start loading the cache line at `p`.
#[inline]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of the x86_64 baseline, and a prefetch is only a
    // hint: it never faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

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
    fn new() -> Self {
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
    fn push(&mut self, offset: usize) {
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
    fn make_room(&mut self, extra: usize) {
        match self {
            Self::Narrow(v) => make_room(v, extra),
            Self::Wide(v) => make_room(v, extra),
        }
    }

    /// The state whose edges include edge `edge`.
    fn state_of_edge(&self, edge: usize) -> usize {
        match self {
            Self::Narrow(v) => v.partition_point(|&e| e as usize <= edge) - 1,
            Self::Wide(v) => v.partition_point(|&e| e as usize <= edge) - 1,
        }
    }

    /// Bytes held.
    fn bytes(&self) -> usize {
        match self {
            Self::Narrow(v) => v.len() * 4,
            Self::Wide(v) => v.len() * 8,
        }
    }

    /// Bytes asked for: the capacity.
    fn capacity_bytes(&self) -> usize {
        match self {
            Self::Narrow(v) => v.capacity() * 4,
            Self::Wide(v) => v.capacity() * 8,
        }
    }

    /// True when there is room for `extra` more offsets without growing.
    #[inline(always)]
    fn has_room(&self, extra: usize) -> bool {
        match self {
            Self::Narrow(v) => has_room(v, extra),
            Self::Wide(v) => has_room(v, extra),
        }
    }

    /// How [`Self::make_room`] for `extra` more offsets would change the
    /// bytes held.
    fn growth(&self, extra: usize) -> Growth {
        match self {
            Self::Narrow(v) => vec_growth(v, extra),
            Self::Wide(v) => vec_growth(v, extra),
        }
    }
}

/// How exploration writes a transition index when edges are split: `u16`
/// or `u32` (the one-byte labels of [`ByteEdges`] need no trait).
trait Label: Copy {
    fn of(t: u32) -> Self;
    fn into_labels(v: Vec<Self>) -> EdgeLabels;
}

/// How exploration writes edges.
trait EdgeBuf: Default {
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
struct ByteEdges {
    /// Packed edges, or targets once `labels` holds the transitions.
    words: Vec<u32>,
    labels: Option<Vec<u8>>,
}

impl ByteEdges {
    /// Splits the packed edges into targets and transitions, in place but
    /// for the new array of transitions.
    #[cold]
    fn unpack(&mut self) {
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
struct SplitEdges<L> {
    targets: Vec<u32>,
    labels: Vec<L>,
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

/// A transition compiled for the exploration loop.
#[derive(Debug, Clone)]
struct Compiled {
    index: u32,
    /// Places whose count rises: `(place, rise)`.
    rises: Vec<(usize, u32)>,
    add: Vec<u64>,
    sub: Vec<u64>,
}

/// Everything the one-word fast path needs about a transition, in one
/// cache line: the whole-word enabling tests, the packed change, and the
/// change to the compact table's hash.
#[derive(Debug, Clone, Copy, Default)]
struct OneWord {
    pos: u64,
    pos_guards: u64,
    neg: u64,
    neg_guards: u64,
    /// The packed change, wrapping: adding it subtracts the falls and adds
    /// the rises, and no field borrows from its neighbour, since an enabled
    /// transition never takes a field below zero.
    delta: u64,
    /// The change to the linear part of the marking's hash in the compact
    /// table ([`compact::Coding::delta`]); 0 when the layout has no coding.
    hash_delta: u64,
    transition: u32,
}

impl OneWord {
    /// Enabled in a marking whose guards are set (`x = key | guards`).
    /// Both tests are always made, so that this compiles without branches.
    #[inline(always)]
    fn enabled(&self, x: u64) -> bool {
        ((x.wrapping_sub(self.pos) & self.pos_guards) == self.pos_guards)
            & ((x.wrapping_sub(self.neg) & self.neg_guards) == 0)
    }
}

/// The enabling tests of [`OneWord`]s again, one array per operand, for
/// processors with AVX2, which make four tests at a time of them
/// ([`enabled_avx2`]); empty elsewhere.
#[derive(Debug, Clone, Default)]
struct WideTests {
    pos: Vec<u64>,
    pos_guards: Vec<u64>,
    neg: Vec<u64>,
    neg_guards: Vec<u64>,
}

impl WideTests {
    /// The tests of `one`, where the processor has AVX2.
    fn of(one: &[OneWord]) -> Self {
        if !has_avx2() {
            return Self::default();
        }
        let operand = |f: fn(&OneWord) -> u64| one.iter().map(f).collect();
        Self {
            pos: operand(|o| o.pos),
            pos_guards: operand(|o| o.pos_guards),
            neg: operand(|o| o.neg),
            neg_guards: operand(|o| o.neg_guards),
        }
    }
}

/// The fewest tests worth a call to [`enabled_avx2`]: a short run, such
/// as an immediate group of a few transitions, costs less inline. FMS-9,
/// whose immediate groups are short, would take 10% more instructions
/// with every run through the call.
const WIDE_RUN: usize = 8;

/// Whether the processor has AVX2.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// The tests `from..to` (at most 64) of `wide` that pass in `x`, as a bit
/// set, when the processor makes four at a time and the run is long
/// enough to be worth it.
#[inline(always)]
fn enabled_wide(wide: &WideTests, from: usize, to: usize, x: u64) -> Option<u64> {
    #[cfg(target_arch = "x86_64")]
    if to - from >= WIDE_RUN && !wide.pos.is_empty() {
        // SAFETY: `wide` holds tests only where the processor has AVX2.
        return Some(unsafe { enabled_avx2(wide, from, to, x) });
    }
    let _ = (wide, from, to, x, WIDE_RUN);
    None
}

/// The tests `from..to` of `wide`, at most 64 and all present, that pass
/// in `x`, as a bit set, four at a time. Kanban's 16 tests per state take
/// about 117 instructions this way against about 250 one at a time, and
/// exploration 3% less time (cachegrind, and best of 8 alternating runs of
/// Kanban N=4).
///
/// # Safety
///
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn enabled_avx2(wide: &WideTests, from: usize, to: usize, x: u64) -> u64 {
    // Slices of one length, so that the loop needs no bounds checks and
    // the compiler vectorizes it.
    let n = to - from;
    let pos = &wide.pos[from..to];
    let (pos_guards, neg, neg_guards) = (
        &wide.pos_guards[from..from + n],
        &wide.neg[from..from + n],
        &wide.neg_guards[from..from + n],
    );
    let mut set = 0u64;
    for k in 0..n.min(64) {
        let at_least = (x.wrapping_sub(pos[k]) & pos_guards[k]) == pos_guards[k];
        let below = (x.wrapping_sub(neg[k]) & neg_guards[k]) == 0;
        set |= u64::from(at_least & below) << k;
    }
    set
}

/// The entries `from..to` of `one` enabled in `x`, found as a bit set per
/// 64 entries, passed to `each` in order; how many there were, or `None`
/// when `each` stopped early. Computing the set first keeps the enabling
/// tests free of branches, which the processor could not predict: which
/// transitions are enabled changes from one marking to the next.
#[inline(always)]
fn for_each_enabled(
    one: &[OneWord],
    wide: &WideTests,
    (from, to): (usize, usize),
    x: u64,
    mut each: impl FnMut(&OneWord) -> bool,
) -> Option<usize> {
    let mut count = 0;
    // Not `step_by`, which costs more than the tests it steps over.
    let mut start = from;
    while start < to {
        let end = to.min(start + 64);
        let chunk = &one[start..end];
        let mut set = enabled_wide(wide, start, end, x).unwrap_or_else(|| {
            chunk
                .iter()
                .enumerate()
                .fold(0, |set, (k, o)| set | u64::from(o.enabled(x)) << k)
        });
        count += set.count_ones() as usize;
        while set != 0 {
            let k = set.trailing_zeros() as usize;
            set &= set - 1;
            if !each(&chunk[k]) {
                return None;
            }
        }
        start = end;
    }
    Some(count)
}

/// Successors the one-word fast path computes before it probes them: the
/// states expanded in one batch are those whose successors reach this
/// many. Each successor's slot is prefetched when it is computed, so the
/// first probe of a batch waits on the oldest prefetch and the rest follow
/// it in the shadow of the others. 64 explores Kanban N=4 and N=5 4 to 8%
/// faster than a ring of 32 that probes one successor per successor
/// computed (medians of 6 alternating runs); 128 is no faster again.
const BATCH: usize = 64;

/// How a run of the one-word fast path ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Run {
    /// Every state was expanded: exploration is complete.
    Done,
    /// A successor of this state overflows a field; every state before it
    /// is expanded.
    Overflow(usize),
    /// The table switched to its strong hash; every state before this one
    /// is expanded, and expansion goes on from it with the hot loop
    /// compiled for that hash.
    Rehashed(usize),
}

/// One test of the enabling rule: `(m[place] >= threshold) == want`.
///
/// Input arcs, inhibitor arcs and place capacities all reduce to this form,
/// so the hot loop is one flat scan with no per-kind branching.
#[derive(Debug, Clone, Copy)]
struct Check {
    place: u32,
    threshold: u32,
    want: bool,
}

/// The firing rule shared by exploration, the CTMC builder and the token game.
#[derive(Debug, Clone)]
pub struct FiringRule {
    /// Compiled transitions, indexed like [`Net::transitions`].
    compiled: Vec<Compiled>,
    /// The checks of transition `t` are `checks[check_start[t]..check_start[t + 1]]`.
    checks: Vec<Check>,
    check_start: Vec<usize>,
    /// The checks of every transition as whole-word tests for the current
    /// layout: per transition and word (index `t * words + word`),
    /// `[pos, pos_guards, neg, neg_guards]`.
    /// The transition is enabled when, for every word,
    /// `((key | guards) - pos) & pos_guards == pos_guards` (every field at
    /// least its threshold) and `((key | guards) - neg) & neg_guards == 0`
    /// (every field below it).
    swar: Vec<[u64; 4]>,
    /// For one-word layouts: the tests and changes of the immediate
    /// transitions by priority group, highest first, then of the timed
    /// ones, each group in its order in [`Self::immediate_groups`] and
    /// [`Self::timed`].
    one_word: Vec<OneWord>,
    /// Their tests again, for four at a time.
    one_word_wide: WideTests,
    /// Where each immediate group's entries end in `one_word`; the timed
    /// ones follow the last.
    one_word_group_ends: Vec<usize>,
    /// Immediate transitions grouped by priority, highest first.
    immediate_groups: Vec<Vec<u32>>,
    timed: Vec<u32>,
}

impl FiringRule {
    /// Compiles the net's transitions.
    pub fn new(net: &Net) -> Self {
        let places = net.places.len();
        let mut groups: Vec<(u32, Vec<u32>)> = Vec::new();
        let mut timed = Vec::new();
        let mut compiled = Vec::new();
        let mut checks = Vec::new();
        let mut check_start = vec![0];
        for (i, t) in net.transitions.iter().enumerate() {
            let change = net_change(net, i, places);
            let mut inputs: Vec<(usize, u32)> = Vec::new();
            for a in &t.inputs {
                match inputs.iter_mut().find(|(p, _)| *p == a.place) {
                    Some(e) => e.1 += a.multiplicity,
                    None => inputs.push((a.place, a.multiplicity)),
                }
            }
            let rises: Vec<(usize, u32)> = change
                .iter()
                .enumerate()
                .filter(|(_, d)| **d > 0)
                .map(|(p, d)| (p, *d as u32))
                .collect();
            for &(p, k) in &inputs {
                checks.push(Check {
                    place: p as u32,
                    threshold: k,
                    want: true,
                });
            }
            for a in &t.inhibitors {
                checks.push(Check {
                    place: a.place as u32,
                    threshold: a.multiplicity,
                    want: false,
                });
            }
            for &(p, d) in &rises {
                // m[p] + d <= cap, i.e. not m[p] >= cap - d + 1; a rise larger
                // than the capacity can never fire.
                if let Some(cap) = net.places[p].capacity {
                    checks.push(Check {
                        place: p as u32,
                        threshold: cap.saturating_add(1).saturating_sub(d),
                        want: false,
                    });
                }
            }
            check_start.push(checks.len());
            compiled.push(Compiled {
                index: i as u32,
                rises,
                add: Vec::new(),
                sub: Vec::new(),
            });
            match t.timing {
                Timing::Immediate { priority, .. } => {
                    match groups.iter_mut().find(|(p, _)| *p == priority) {
                        Some(g) => g.1.push(i as u32),
                        None => groups.push((priority, vec![i as u32])),
                    }
                }
                Timing::Timed { .. } => timed.push(i as u32),
            }
        }
        groups.sort_by_key(|g| std::cmp::Reverse(g.0));
        Self {
            compiled,
            checks,
            check_start,
            swar: Vec::new(),
            one_word: Vec::new(),
            one_word_wide: WideTests::default(),
            one_word_group_ends: Vec::new(),
            immediate_groups: groups.into_iter().map(|(_, g)| g).collect(),
            timed,
        }
    }

    fn pack_deltas(&mut self, net: &Net, layout: &Layout) {
        for c in &mut self.compiled {
            let change = net_change(net, c.index as usize, net.places.len());
            c.add = vec![0; layout.words];
            c.sub = vec![0; layout.words];
            for (p, d) in change.iter().enumerate() {
                let w = layout.word[p] as usize;
                if *d > 0 {
                    c.add[w] += (*d as u64) << layout.shift[p];
                } else if *d < 0 {
                    c.sub[w] += ((-*d) as u64) << layout.shift[p];
                }
            }
        }
        let w = layout.words;
        self.swar = vec![[0u64; 4]; self.compiled.len() * w];
        for t in 0..self.compiled.len() {
            // The tightest threshold per place and polarity.
            let mut pos: Vec<(usize, u32)> = Vec::new();
            let mut neg: Vec<(usize, u32)> = Vec::new();
            for c in &self.checks[self.check_start[t]..self.check_start[t + 1]] {
                let list = if c.want { &mut pos } else { &mut neg };
                match list.iter_mut().find(|(p, _)| *p == c.place as usize) {
                    // "At least" keeps the largest threshold, "below" the smallest.
                    Some(e) if c.want => e.1 = e.1.max(c.threshold),
                    Some(e) => e.1 = e.1.min(c.threshold),
                    None => list.push((c.place as usize, c.threshold)),
                }
            }
            for (list, off) in [(&pos, 0), (&neg, 2)] {
                for &(p, k) in list.iter() {
                    let (wd, sh) = (layout.word[p] as usize, layout.shift[p]);
                    // Thresholds above the field's range are clamped to one
                    // past its maximum: "at least 2^w" is as false as "at
                    // least k" for a field that holds at most 2^w − 1.
                    let k = u64::from(k).min(1u64 << layout.width[p]);
                    let test = &mut self.swar[t * w + wd];
                    test[off] |= k << sh;
                    test[off + 1] |= 1u64 << (sh + layout.width[p]);
                }
            }
        }
        self.one_word.clear();
        self.one_word_group_ends.clear();
        if w == 1 {
            let coding = compact::Coding::new(layout);
            let places = net.places.len();
            let entry = |t: u32| {
                let (c, test) = (&self.compiled[t as usize], &self.swar[t as usize]);
                OneWord {
                    pos: test[0],
                    pos_guards: test[1],
                    neg: test[2],
                    neg_guards: test[3],
                    delta: c.add[0].wrapping_sub(c.sub[0]),
                    hash_delta: coding
                        .as_ref()
                        .map_or(0, |k| k.delta(&net_change(net, t as usize, places))),
                    transition: t,
                }
            };
            for g in &self.immediate_groups {
                self.one_word.extend(g.iter().map(|&t| entry(t)));
                self.one_word_group_ends.push(self.one_word.len());
            }
            self.one_word.extend(self.timed.iter().map(|&t| entry(t)));
        }
        self.one_word_wide = WideTests::of(&self.one_word);
    }

    #[inline]
    fn enabled(&self, t: u32, m: &[u32]) -> bool {
        let t = t as usize;
        self.checks[self.check_start[t]..self.check_start[t + 1]]
            .iter()
            .all(|c| (m[c.place as usize] >= c.threshold) == c.want)
    }

    /// True when transition `t` is enabled in the packed marking `key`.
    ///
    /// (`pack_deltas` also fills the one-word table when markings fit a word.)
    #[inline(always)]
    fn enabled_packed(&self, t: u32, key: &[u64], guards: &[u64]) -> bool {
        let w = key.len();
        let tests = &self.swar[t as usize * w..(t as usize + 1) * w];
        tests.iter().enumerate().all(|(i, c)| {
            let x = key[i] | guards[i];
            (x.wrapping_sub(c[0]) & c[1]) == c[1] && (x.wrapping_sub(c[2]) & c[3]) == 0
        })
    }

    /// [`Self::firable`] on a packed marking of the layout given to
    /// `pack_deltas`, appending to `out`.
    #[inline(always)]
    fn firable_packed(&self, key: &[u64], guards: &[u64], out: &mut Vec<u32>) -> bool {
        if key.len() == 1 {
            // One-word markings (most nets): the tests are four words each.
            let x = key[0] | guards[0];
            return self.append_firable(
                |t| {
                    let c = &self.swar[t as usize];
                    (x.wrapping_sub(c[0]) & c[1]) == c[1] && (x.wrapping_sub(c[2]) & c[3]) == 0
                },
                out,
            );
        }
        self.append_firable(|t| self.enabled_packed(t, key, guards), out)
    }

    /// The transitions that may fire in `m`, and whether `m` is vanishing.
    /// In a vanishing marking these are the enabled immediates of the highest
    /// enabled priority; otherwise the enabled timed transitions.
    pub fn firable(&self, m: &[u32], out: &mut Vec<u32>) -> bool {
        self.firable_by(|t| self.enabled(t, m), out)
    }

    #[inline]
    fn firable_by(&self, enabled: impl Fn(u32) -> bool, out: &mut Vec<u32>) -> bool {
        out.clear();
        self.append_firable(enabled, out)
    }

    /// Appends the firable transitions to `out`, keeping what is there.
    #[inline(always)]
    fn append_firable(&self, enabled: impl Fn(u32) -> bool, out: &mut Vec<u32>) -> bool {
        let start = out.len();
        for g in &self.immediate_groups {
            out.extend(g.iter().copied().filter(|&t| enabled(t)));
            if out.len() > start {
                return true;
            }
        }
        out.extend(self.timed.iter().copied().filter(|&t| enabled(t)));
        false
    }

    /// Fires `t`, which must be enabled, in the unpacked marking `m`; or
    /// leaves `m` as it was and names the place that would hold more than
    /// [`MAX_TOKENS`].
    pub fn fire(&self, net: &Net, t: u32, m: &mut [u32]) -> Result<(), TokenOverflow> {
        let tr = &net.transitions[t as usize];
        let change = &self.compiled[t as usize].rises;
        if let Some(&(place, _)) = change
            .iter()
            .find(|&&(p, d)| u64::from(m[p]) + u64::from(d) > u64::from(MAX_TOKENS))
        {
            return Err(TokenOverflow { place });
        }
        for a in &tr.inputs {
            m[a.place] -= a.multiplicity;
        }
        for a in &tr.outputs {
            m[a.place] += a.multiplicity;
        }
        Ok(())
    }
}

fn net_change(net: &Net, t: usize, places: usize) -> Vec<i64> {
    let tr = &net.transitions[t];
    let mut change = vec![0i64; places];
    for a in &tr.inputs {
        change[a.place] -= i64::from(a.multiplicity);
    }
    for a in &tr.outputs {
        change[a.place] += i64::from(a.multiplicity);
    }
    change
}

/// Enabling degree of transition `t` in `m`: how many times it could fire at once.
pub fn enabling_degree(net: &Net, t: usize, m: &[u32]) -> u32 {
    let tr = &net.transitions[t];
    let mut need: Vec<(usize, u32)> = Vec::new();
    for a in &tr.inputs {
        match need.iter_mut().find(|(p, _)| *p == a.place) {
            Some(e) => e.1 += a.multiplicity,
            None => need.push((a.place, a.multiplicity)),
        }
    }
    need.iter().map(|&(p, k)| m[p] / k).min().unwrap_or(1)
}

/// Rate of timed transition `t` in marking `m` (where it is enabled), or the
/// weight of an immediate one.
pub fn firing_value(net: &Net, t: usize, m: &[u32]) -> f64 {
    match net.transitions[t].timing {
        Timing::Timed { rate, servers } => match servers {
            Servers::Single => rate,
            Servers::K(k) => rate * f64::from(enabling_degree(net, t, m).min(k)),
            Servers::Infinite => rate * f64::from(enabling_degree(net, t, m)),
        },
        Timing::Immediate { weight, .. } => weight,
    }
}

/// Formats a marking as `{p: n, ...}` listing the marked places.
pub fn format_marking(net: &Net, m: &[u32]) -> String {
    let parts: Vec<String> = m
        .iter()
        .enumerate()
        .filter(|(_, v)| **v > 0)
        .map(|(p, v)| {
            if *v == 1 {
                net.places[p].name.clone()
            } else {
                format!("{}={v}", net.places[p].name)
            }
        })
        .collect();
    format!("{{{}}}", parts.join(", "))
}

/// Expands the states of a one-word store from `s` on, breadth first.
///
/// Work goes in batches of about [`BATCH`] successors, in two tight
/// loops: the first expands states and prefetches the table slot of each
/// successor, the second probes the slots in the order the successors were
/// computed and writes the edges. So the cache misses of a batch overlap,
/// and each loop keeps its few live values in registers, where one loop
/// doing both spilled them. States and edges are numbered exactly as
/// expanding one state at a time would: a batch's new states are stored
/// before the next batch expands any of them. Separate from [`explore`]
/// for the same reason: few live values.
fn expand_one_word<E: EdgeBuf, const STRONG: bool>(
    rule: &FiringRule,
    guards: u64,
    store: &mut MarkingStore,
    table: &mut CompactTable,
    s: usize,
    graph: GraphOut<'_, E>,
    limits: Limits,
) -> Result<Run, Stop> {
    let Limits { max_states, budget } = limits;
    let GraphOut {
        vanishing,
        edge_start,
        edges,
    } = graph;
    let (one, wide) = (&rule.one_word, &rule.one_word_wide);
    let coding = table.coding().clone();
    // (marking, hash, transition) of each successor in the batch; a batch
    // stops at the first state that takes it to `BATCH` or past.
    let mut batch = vec![(0u64, 0u64, 0u32); BATCH + one.len()];
    // Edges written so far by this call.
    let mut done = 0usize;
    let first_edge = edges.len();
    let mut next = s;
    loop {
        let mut len = 0usize;
        let mut overflow = None;
        while len < BATCH && next < store.words.len() {
            let cur = store.words[next];
            let linear = coding.linear(coding.code(cur));
            let x = cur | guards;
            let mark = len;
            let mut is_vanishing = false;
            let mut over = false;
            let mut push = |o: &OneWord| -> bool {
                let key = cur.wrapping_add(o.delta);
                if key & guards != 0 {
                    over = true;
                    return false;
                }
                let hash = coding.hash_as::<STRONG>(linear.wrapping_add(o.hash_delta));
                table.prefetch(hash);
                batch[len] = (key, hash, o.transition);
                len += 1;
                true
            };
            let mut from = 0;
            'rule: {
                for &end in &rule.one_word_group_ends {
                    match for_each_enabled(one, wide, (from, end), x, &mut push) {
                        None => break 'rule,
                        Some(0) => from = end,
                        Some(_) => {
                            is_vanishing = true;
                            break 'rule;
                        }
                    }
                }
                for_each_enabled(one, wide, (from, one.len()), x, &mut push);
            }
            if over {
                // Leave this state to the general path, which widens the
                // layout; probe the successors of the states before it.
                len = mark;
                overflow = Some(next);
                break;
            }
            vanishing.push(is_vanishing);
            edge_start.push(first_edge + done + len);
            next += 1;
            if !(has_room(vanishing, 1) && edge_start.has_room(1)) {
                let held = Held {
                    table: table.bytes(),
                    store,
                    vanishing,
                    edge_start,
                    edges,
                };
                if !held.admits_room(budget, (1, 0, 0)) {
                    return Err(Stop::Memory(next - 1));
                }
                make_room(vanishing, 1);
                edge_start.make_room(1);
            }
        }
        if !(edges.has_room(len) && has_room(&store.words, len)) {
            let held = Held {
                table: table.bytes(),
                store,
                vanishing,
                edge_start,
                edges,
            };
            if !held.admits_room(budget, (0, len, len)) {
                return Err(Stop::Memory(next - 1));
            }
        }
        edges.make_room(len);
        make_room(&mut store.words, len);
        // Set when the table switched to its strong hash: the hashes of the
        // rest of the batch are then computed again.
        let mut rehashed = false;
        for (k, &(key, hash, transition)) in batch[..len].iter().enumerate() {
            let mut hash = if rehashed {
                let c = table.coding();
                c.hash(c.code(key))
            } else {
                hash
            };
            let id = loop {
                match table.probe(hash) {
                    Probe::Found(id) => break id,
                    // One word per marking: the store's length needs no division.
                    Probe::Vacant(_) if store.words.len() >= max_states => {
                        // The state whose edge this is.
                        return Err(Stop::States(
                            edge_start.state_of_edge(first_edge + done + k),
                        ));
                    }
                    Probe::Vacant(_) if table.needs_room(store.words.len() + 1) => {
                        // Growing moves every slot, so the probe starts
                        // over; the rest of the batch only loses its
                        // prefetches, or its hashes too when the table
                        // switched to the strong one ([`CompactTable::grown`]).
                        let cap = grown_capacity(table.capacity(), store.words.len() + 1);
                        if !admits_table(budget, table, cap, store, vanishing, edge_start, edges) {
                            return Err(Stop::Memory(
                                edge_start.state_of_edge(first_edge + done + k),
                            ));
                        }
                        *table = table.grown(cap);
                    }
                    Probe::Vacant(at) => {
                        let id = store.words.len() as u32;
                        table.insert(at, id);
                        store.words.push(key);
                        break id;
                    }
                    Probe::Full => {
                        let cap = table.capacity() * 2;
                        if !admits_table(budget, table, cap, store, vanishing, edge_start, edges) {
                            return Err(Stop::Memory(
                                edge_start.state_of_edge(first_edge + done + k),
                            ));
                        }
                        *table = table.grown(cap);
                    }
                }
                if table.coding().is_strong() != STRONG {
                    let c = table.coding();
                    hash = c.hash(c.code(key));
                    rehashed = true;
                }
            };
            edges.push(id, transition);
        }
        if rehashed && next < store.words.len() && overflow.is_none() {
            return Ok(Run::Rehashed(next));
        }
        done += len;
        if overflow.is_some() || next >= store.words.len() {
            return Ok(overflow.map_or(Run::Done, Run::Overflow));
        }
    }
}

/// Bytes past which a growing array jumps to [`MAPPED_BYTES`].
const SMALL_BYTES: usize = 1 << 20;

/// A capacity the allocator serves with its own memory mapping, and then
/// grows by moving page tables (glibc's `realloc` uses `mremap` for
/// mappings, and maps every request of 32 MiB or more), never by copying.
/// Below it, glibc raises its threshold for mapping to the size of the
/// biggest block freed, the old state tables among them, and a growing
/// edge array is then copied at every doubling. The capacity is address
/// space until written: no page of it is backed before then.
const MAPPED_BYTES: usize = 32 << 20;

/// Makes room for `extra` more items in `v`.
#[inline(always)]
fn make_room<T>(v: &mut Vec<T>, extra: usize) {
    if v.capacity() - v.len() < extra {
        grow(v, extra);
    }
}

#[cold]
fn grow<T>(v: &mut Vec<T>, extra: usize) {
    let want = grown_len(v.len(), v.capacity(), extra, std::mem::size_of::<T>());
    v.reserve_exact(want - v.len());
}

/// The capacity [`make_room`] gives an array of `len` items of `size`
/// bytes and capacity `cap` that needs room for `extra` more.
fn grown_len(len: usize, cap: usize, extra: usize, size: usize) -> usize {
    let size = size.max(1);
    let mut want = (len + extra).max(cap * 2);
    if want * size > SMALL_BYTES {
        want = want.max(MAPPED_BYTES / size);
    }
    want
}

/// How [`make_room`] for `extra` more items would change the bytes `v`
/// holds. An array smaller than [`MAPPED_BYTES`] is copied as it grows.
fn vec_growth<T>(v: &Vec<T>, extra: usize) -> Growth {
    let size = std::mem::size_of::<T>();
    let old = v.capacity() * size;
    let new = if v.capacity() - v.len() >= extra {
        old
    } else {
        grown_len(v.len(), v.capacity(), extra, size) * size
    };
    Growth {
        old,
        new,
        copied: new != old && old < MAPPED_BYTES,
    }
}

/// True when `v` has room for `extra` more items without growing.
#[inline(always)]
fn has_room<T>(v: &Vec<T>, extra: usize) -> bool {
    v.capacity() - v.len() >= extra
}

/// What stops exploration, and at which state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// `--max-states` is reached while expanding this state.
    States(usize),
    /// Growing would pass the memory budget while expanding this state.
    Memory(usize),
}

/// The limits exploration keeps to.
#[derive(Debug, Clone, Copy)]
struct Limits {
    max_states: usize,
    budget: Budget,
}

/// What exploration holds, to weigh a growth against the budget.
struct Held<'a, E> {
    /// The state table's bytes.
    table: usize,
    store: &'a MarkingStore,
    vanishing: &'a Vec<bool>,
    edge_start: &'a EdgeOffsets,
    edges: &'a E,
}

impl<E: EdgeBuf> Held<'_, E> {
    /// Bytes asked for: the capacities of the state table, the markings,
    /// the vanishing flags, the edges and their offsets.
    fn bytes(&self) -> usize {
        self.table
            + self.store.words.capacity() * 8
            + self.vanishing.capacity()
            + self.edge_start.capacity_bytes()
            + self.edges.capacity_bytes()
    }

    /// Whether making room for `states` more states, `edges` more edges
    /// and `words` more words of markings keeps within `budget`.
    #[cold]
    #[inline(never)]
    fn admits_room(&self, budget: Budget, (states, edges, words): (usize, usize, usize)) -> bool {
        budget.admits(
            self.bytes(),
            &[
                vec_growth(&self.store.words, words),
                vec_growth(self.vanishing, states),
                self.edge_start.growth(states),
                self.edges.growth(edges),
            ],
        )
    }
}

/// Whether growing the compact `table` to `cap` slots keeps within `budget`.
#[cold]
#[inline(never)]
fn admits_table<E: EdgeBuf>(
    budget: Budget,
    table: &CompactTable,
    cap: usize,
    store: &MarkingStore,
    vanishing: &Vec<bool>,
    edge_start: &EdgeOffsets,
    edges: &E,
) -> bool {
    let held = Held {
        table: table.bytes(),
        store,
        vanishing,
        edge_start,
        edges,
    };
    let growth = table_growth(table.bytes(), table.capacity(), cap);
    budget.admits(held.bytes(), &[growth])
}

/// Where exploration writes the graph.
struct GraphOut<'a, E> {
    vanishing: &'a mut Vec<bool>,
    edge_start: &'a mut EdgeOffsets,
    edges: &'a mut E,
}

/// States expanded together on the general path, so that their memory
/// accesses overlap.
const WINDOW: usize = 16;

fn bits_for(v: u32) -> u32 {
    32 - v.leading_zeros()
}

/// Firings of the walk that sizes the bit fields before exploring.
const WALK_STEPS: usize = 1024;

/// The most tokens each place held on a seeded random walk of `steps`
/// firings from the initial marking, restarting from it at dead markings.
///
/// Exploration widens a field, re-encoding every marking stored so far,
/// whenever a place outgrows it; on the flexible manufacturing system a
/// quarter of the time went to that. A walk reaches the counts that BFS
/// reaches late in a fraction of a millisecond. It only sizes fields: a
/// count it missed is widened as before, and the numbering of states does
/// not depend on the encoding.
fn tokens_seen_on_a_walk(net: &Net, rule: &FiringRule, steps: usize) -> Vec<u32> {
    use rand::{Rng, SeedableRng};
    let init = net.initial_marking();
    let mut seen = init.clone();
    let mut m = init.clone();
    let mut firable = Vec::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5EED);
    for _ in 0..steps {
        rule.firable(&m, &mut firable);
        if firable.is_empty() {
            m.copy_from_slice(&init);
            continue;
        }
        let t = firable[rng.gen_range(0..firable.len())];
        let tr = &net.transitions[t as usize];
        for a in &tr.inputs {
            m[a.place] -= a.multiplicity;
        }
        for a in &tr.outputs {
            // A walk up an unbounded place stops well short of overflow.
            m[a.place] = m[a.place].saturating_add(a.multiplicity);
            if m[a.place] > WALK_CEILING {
                return seen;
            }
            seen[a.place] = seen[a.place].max(m[a.place]);
        }
    }
    seen
}

/// Counts above this end the walk: they come from unbounded places, which
/// exploration will report anyway.
const WALK_CEILING: u32 = 1 << 20;

/// How exploration sizes the bit fields before it starts.
#[derive(Debug, Clone, Copy)]
struct Sizing {
    /// Firings of the walk that sizes fields no semiflow bounds.
    walk_steps: usize,
    /// Whether fields take the widths the P-semiflows prove enough.
    semiflows: bool,
}

/// What [`explore`] uses. Tests turn both off to make fields widen.
const SIZING: Sizing = Sizing {
    walk_steps: WALK_STEPS,
    semiflows: true,
};

/// The most rows the Farkas algorithm may hold while exploration looks
/// for semiflows; past it, fields are sized by the walk alone. Every
/// benchmark net needs fewer than 20.
const SEMIFLOW_ROWS: usize = 1024;

/// Explores every reachable marking breadth first.
pub fn explore(net: &Net, opts: ExploreOptions) -> Result<ReachabilityGraph, ReachError> {
    explore_sized(net, opts, SIZING)
}

/// [`explore`], with bit fields sized as `sizing` says; with neither a walk
/// nor semiflows, every field starts narrow and widens as tokens grow.
fn explore_sized(
    net: &Net,
    opts: ExploreOptions,
    sizing: Sizing,
) -> Result<ReachabilityGraph, ReachError> {
    if net.transitions.len() <= 1 << 8 {
        explore_into::<ByteEdges>(net, opts, sizing)
    } else if net.transitions.len() <= 1 << 16 {
        explore_into::<SplitEdges<u16>>(net, opts, sizing)
    } else {
        explore_into::<SplitEdges<u32>>(net, opts, sizing)
    }
}

/// The layout to re-encode into when a successor of state `s` overflows
/// a field: one that every successor of `s` fits, as well as every marking
/// stored so far.
///
/// Each field a successor outgrows is widened with room to grow (twice
/// as wide), so that one place does not widen again and again. When that
/// room would cost a whole extra word, which every later probe pays for,
/// every field is instead fitted as tightly as the stored markings and the
/// successors of `s` allow, if that takes fewer words. Either way all of
/// `s`'s successors fit, so `s` is expanded next: exploration moves on
/// after every widening, and so reaches `--max-states` on an unbounded
/// net. (Fitting only the one place that overflowed once let a tight
/// re-fit shrink the field of another successor of the same state, which
/// then overflowed in turn, for ever.)
fn widened(
    net: &Net,
    rule: &FiringRule,
    layout: &Layout,
    store: &MarkingStore,
    s: usize,
    rise_bits: &[u32],
) -> Result<Layout, ReachError> {
    let places = net.places.len();
    let mut m = vec![0u32; places];
    store.decode_into(s, &mut m);
    let mut firable = Vec::new();
    rule.firable(&m, &mut firable);
    // The most tokens each place holds in `s` or any of its successors.
    let mut need: Vec<u32> = m.clone();
    for &t in &firable {
        for &(p, d) in &rule.compiled[t as usize].rises {
            let v = u64::from(m[p]) + u64::from(d);
            if v > u64::from(MAX_TOKENS) {
                return Err(ReachError::Unbounded(net.places[p].name.clone()));
            }
            need[p] = need[p].max(v as u32);
        }
    }
    let mut widths = layout.width.clone();
    for p in 0..places {
        if need[p] > layout.max(p) {
            widths[p] = (bits_for(need[p]) + 1).max(widths[p] * 2).min(31);
        }
    }
    if widths == layout.width {
        return Err(ReachError::Internal(format!(
            "a successor of {} overflowed no field",
            format_marking(net, &m)
        )));
    }
    let roomy = Layout::new(widths);
    if roomy.words <= layout.words {
        return Ok(roomy);
    }
    let mut most = need;
    for i in 0..store.len() {
        store.decode_into(i, &mut m);
        for (a, &v) in most.iter_mut().zip(&m) {
            *a = (*a).max(v);
        }
    }
    let tight = Layout::new(
        most.iter()
            .zip(rise_bits)
            .map(|(&v, &r)| bits_for(v).max(r).max(1))
            .collect(),
    );
    Ok(if tight.words < roomy.words {
        tight
    } else {
        roomy
    })
}

/// The error that `stop` means: the limit passed, and the marking being
/// expanded.
fn stopped(net: &Net, store: &MarkingStore, stop: Stop, limits: Limits) -> ReachError {
    let (Stop::States(state) | Stop::Memory(state)) = stop;
    let marking = format_marking(net, &store.get(state));
    match stop {
        Stop::States(_) => ReachError::TooManyStates {
            limit: limits.max_states,
            marking,
        },
        Stop::Memory(_) => ReachError::TooMuchMemory {
            limit: limits.budget.limit,
            states: store.len(),
            marking,
        },
    }
}

/// [`explore_sized`], writing edges into an `E`.
fn explore_into<E: EdgeBuf>(
    net: &Net,
    opts: ExploreOptions,
    sizing: Sizing,
) -> Result<ReachabilityGraph, ReachError> {
    let places = net.places.len();
    let init = net.initial_marking();
    let limits = Limits {
        max_states: opts.max_states,
        budget: Budget {
            limit: opts.max_bytes.or_else(default_budget).unwrap_or(usize::MAX),
        },
    };
    let mut rule = FiringRule::new(net);
    // A place a semiflow bounds gets exactly the width of its bound, so
    // that on a conservative net no field ever widens; the walk sizes the
    // others, and is not needed when there are none.
    let bounds: Vec<Option<u32>> = if sizing.semiflows {
        crate::invariants::place_bounds(net, SEMIFLOW_ROWS)
            .into_iter()
            .map(|b| b.filter(|&b| b < 1 << 31).map(|b| b as u32))
            .collect()
    } else {
        vec![None; places]
    };
    let walk_steps = if bounds.iter().all(Option::is_some) {
        0
    } else {
        sizing.walk_steps
    };
    let seen = tokens_seen_on_a_walk(net, &rule, walk_steps);
    let widths: Vec<u32> = net
        .places
        .iter()
        .zip(&seen)
        .zip(&bounds)
        .map(|((p, &seen), &bound)| {
            let hint = match bound {
                Some(b) => p.capacity.map_or(b, |c| c.min(b)),
                // Room for the capacity (within reason), and always for the
                // initial marking, which is encoded before any widening;
                // and for what a short walk met, which saves most
                // widenings.
                None => p
                    .capacity
                    .map_or(1, |c| c.min(1 << 20))
                    .max(p.initial)
                    .max(seen),
            };
            bits_for(hint).max(1)
        })
        .collect();
    // A rise of d must satisfy d ≤ 2^width, so that a field plus its rise
    // never carries past its guard bit into the next field.
    let mut rise_bits = vec![0u32; places];
    for t in 0..net.transitions.len() {
        for (p, d) in net_change(net, t, places).into_iter().enumerate() {
            if d > 0 {
                let need = bits_for((d - 1).min(i64::from(u32::MAX)) as u32);
                rise_bits[p] = rise_bits[p].max(need).min(31);
            }
        }
    }
    let widths: Vec<u32> = widths
        .iter()
        .zip(&rise_bits)
        .map(|(&w, &r)| w.max(r))
        .collect();
    let mut layout = Layout::new(widths);
    rule.pack_deltas(net, &layout);
    let mut store = MarkingStore::new(layout.clone(), places);
    let mut table = Table::for_store(&store, 1 << 13);
    let mut key = vec![0u64; layout.words];
    layout.encode(&init, &mut key);
    let hash = table.hash(&key);
    table.get_or_insert(&mut store, &key, hash, usize::MAX);
    drop(key);

    let mut vanishing = Vec::new();
    let mut edge_start = EdgeOffsets::new();
    let mut widenings = 0;
    let mut edges = E::default();
    // States are expanded a window at a time. The successors of the whole
    // window are computed first and their table slots prefetched; only then
    // are the probes made, in order. On big nets nearly every probe misses
    // the cache, and this way the misses of a window overlap instead of being
    // paid one after another. The numbering of states is the same as
    // expanding them one at a time.
    let mut win_firable: Vec<u32> = Vec::new();
    let mut win_firable_start: Vec<usize> = Vec::new();
    let mut win_vanishing: Vec<bool> = Vec::new();
    let mut succs: Vec<u64> = Vec::new();
    let mut hashes: Vec<u64> = Vec::new();
    let mut s = 0usize;
    'window: while s < store.len() {
        let w = layout.words;
        let end = store.len().min(s + WINDOW);
        if let Table::Compact(compact) = &mut table {
            // The hot loop, compiled once for each hash.
            let outcome = if compact.coding().is_strong() {
                expand_one_word::<E, true>(
                    &rule,
                    layout.guards[0],
                    &mut store,
                    compact,
                    s,
                    GraphOut {
                        vanishing: &mut vanishing,
                        edge_start: &mut edge_start,
                        edges: &mut edges,
                    },
                    limits,
                )
            } else {
                expand_one_word::<E, false>(
                    &rule,
                    layout.guards[0],
                    &mut store,
                    compact,
                    s,
                    GraphOut {
                        vanishing: &mut vanishing,
                        edge_start: &mut edge_start,
                        edges: &mut edges,
                    },
                    limits,
                )
            };
            match outcome {
                Ok(Run::Done) => break 'window,
                Ok(Run::Overflow(state) | Run::Rehashed(state)) if state > s => {
                    s = state;
                    continue 'window;
                }
                Ok(Run::Rehashed(_)) => continue 'window,
                Ok(Run::Overflow(_)) => {
                    // Fall through: the general path below finds the field
                    // and widens the layout.
                }
                Err(stop) => return Err(stopped(net, &store, stop, limits)),
            }
        }
        win_firable.clear();
        win_firable_start.clear();
        win_firable_start.push(0);
        win_vanishing.clear();
        succs.clear();
        hashes.clear();
        for state in s..end {
            let cur = store.key(state);
            let fire_mark = win_firable.len();
            let is_vanishing = rule.firable_packed(cur, &layout.guards, &mut win_firable);
            let (succ_mark, hash_mark) = (succs.len(), hashes.len());
            // A successor whose field outgrew its width shows a guard bit.
            let mut overflow = false;
            for &t in &win_firable[fire_mark..] {
                let c = &rule.compiled[t as usize];
                let h = if w == 1 {
                    // One-word markings (most nets): no slice iteration.
                    let k = cur[0].wrapping_sub(c.sub[0]).wrapping_add(c.add[0]);
                    if k & layout.guards[0] != 0 {
                        overflow = true;
                        break;
                    }
                    succs.push(k);
                    table.hash(std::slice::from_ref(&k))
                } else {
                    let at = succs.len();
                    succs.extend(
                        (0..w).map(|i| cur[i].wrapping_sub(c.sub[i]).wrapping_add(c.add[i])),
                    );
                    if succs[at..]
                        .iter()
                        .zip(&layout.guards)
                        .any(|(k, g)| k & g != 0)
                    {
                        overflow = true;
                        break;
                    }
                    table.hash(&succs[at..])
                };
                table.prefetch(h);
                hashes.push(h);
            }
            if overflow {
                succs.truncate(succ_mark);
                hashes.truncate(hash_mark);
                win_firable.truncate(fire_mark);
                if state > s {
                    // Expand the states before it first.
                    break;
                }
                let new_layout = widened(net, &rule, &layout, &store, s, &rise_bits)?;
                // The new markings and table are filled while the old live.
                let held = Held {
                    table: table.bytes(),
                    store: &store,
                    vanishing: &vanishing,
                    edge_start: &edge_start,
                    edges: &edges,
                };
                let fresh = Growth {
                    old: 0,
                    new: store.len() * new_layout.words * 8
                        + table.capacity() * std::mem::size_of::<Slot>(),
                    copied: true,
                };
                if !limits.budget.admits(held.bytes(), &[fresh]) {
                    return Err(stopped(net, &store, Stop::Memory(s), limits));
                }
                let mut new_store = MarkingStore::new(new_layout.clone(), places);
                new_store.words.reserve(store.len() * new_layout.words);
                let moves = layout.moves_to(&new_layout);
                let mut k = vec![0u64; new_layout.words];
                for i in 0..store.len() {
                    let old = store.key(i);
                    k.iter_mut().for_each(|w| *w = 0);
                    for m in &moves {
                        k[m.to_word] |= ((old[m.from_word] >> m.from_shift) & m.mask) << m.to_shift;
                    }
                    new_store.words.extend_from_slice(&k);
                }
                store = new_store;
                layout = new_layout;
                rule.pack_deltas(net, &layout);
                table = Table::for_store(&store, table.capacity());
                widenings += 1;
                continue 'window;
            }
            win_firable_start.push(win_firable.len());
            win_vanishing.push(is_vanishing);
        }
        // Growing now keeps the prefetched slots valid for the whole window.
        let states = win_vanishing.len();
        let cap = grown_capacity(table.capacity(), store.len() + hashes.len());
        if cap != table.capacity()
            || !(edges.has_room(hashes.len())
                && has_room(&store.words, succs.len())
                && has_room(&vanishing, states)
                && edge_start.has_room(states))
        {
            let held = Held {
                table: table.bytes(),
                store: &store,
                vanishing: &vanishing,
                edge_start: &edge_start,
                edges: &edges,
            };
            let room = (states, hashes.len(), succs.len());
            if !(limits.budget.admits(held.bytes(), &[table.growth(cap)])
                && held.admits_room(limits.budget, room))
            {
                return Err(stopped(net, &store, Stop::Memory(s), limits));
            }
        }
        if table.reserve(&store, hashes.len()) {
            for (j, h) in hashes.iter_mut().enumerate() {
                *h = table.hash(&succs[j * w..(j + 1) * w]);
            }
        }
        edges.make_room(hashes.len());
        make_room(&mut store.words, succs.len());
        make_room(&mut vanishing, states);
        edge_start.make_room(states);
        for (k, &is_vanishing) in win_vanishing.iter().enumerate() {
            let range = win_firable_start[k]..win_firable_start[k + 1];
            for j in range {
                let succ = &succs[j * w..(j + 1) * w];
                let hash = hashes[j];
                let Some(id) = table.get_or_insert(&mut store, succ, hash, opts.max_states) else {
                    return Err(stopped(net, &store, Stop::States(s + k), limits));
                };
                edges.push(id, win_firable[j]);
            }
            vanishing.push(is_vanishing);
            edge_start.push(edges.len());
        }
        s += win_vanishing.len();
    }
    // What exploration held at its end, when it held the most. Vectors
    // count by length: their spare capacity is address space that was
    // never touched, so never backed by memory.
    let peak_bytes =
        table.bytes() + store.bytes() + edges.bytes() + edge_start.bytes() + vanishing.len();
    Ok(ReachabilityGraph {
        store,
        vanishing,
        edge_start,
        edges: edges.finish(),
        peak_bytes,
        widenings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NetBuilder;

    /// Every field starts one bit wide (or as wide as its initial marking or
    /// capacity) and widens as tokens grow.
    const NARROW: Sizing = Sizing {
        walk_steps: 0,
        semiflows: false,
    };

    #[test]
    fn layout_round_trips_markings() {
        let l = Layout::new(vec![3, 40, 30, 1]);
        assert_eq!(l.words(), 2);
        let m = [5, 1 << 30, 12345, 1];
        let mut k = vec![0; 2];
        l.encode(&m, &mut k);
        let mut back = [0; 4];
        l.decode(&k, &mut back);
        assert_eq!(back, m);
    }

    /// One token that any of `n` transitions moves to `done`: two
    /// markings, and `n` edges out of the first, in transition order.
    fn fan(n: usize) -> ReachabilityGraph {
        let mut b = NetBuilder::new("fan");
        let start = b.place("start", 1);
        let done = b.place("done", 0);
        for i in 0..n {
            let t = b.timed(format!("t{i}"), 1.0);
            b.input(t, start, 1).output(t, done, 1);
        }
        let rg = explore(&b.build().unwrap(), ExploreOptions::default()).unwrap();
        assert_eq!(rg.len(), 2);
        let out: Vec<Edge> = rg.out(0).collect();
        assert_eq!(out.len(), n);
        assert!(out
            .iter()
            .enumerate()
            .all(|(i, e)| e.transition == i as u32 && e.target == 1));
        rg
    }

    #[test]
    fn state_tables_grow_fourfold_past_a_quarter_full_while_small_and_half_full_when_big() {
        // Small tables hold a quarter of their slots.
        assert_eq!(grown_capacity(1024, 256), 1024);
        assert_eq!(grown_capacity(1024, 257), 4096);
        assert_eq!(grown_capacity(1024, 1024), 4096);
        // Far past the load: fourfold steps until the states fit.
        assert_eq!(grown_capacity(1024, 1025), 16384);
        assert_eq!(grown_capacity(1 << 13, 58_400), 1 << 19);
        // The biggest sparse table holds a quarter too, the next half.
        assert_eq!(grown_capacity(SPARSE_SLOTS, SPARSE_SLOTS / 4), SPARSE_SLOTS);
        assert_eq!(
            grown_capacity(SPARSE_SLOTS, SPARSE_SLOTS / 4 + 1),
            SPARSE_SLOTS * 4
        );
        assert_eq!(
            grown_capacity(SPARSE_SLOTS / 4, 2 * SPARSE_SLOTS),
            SPARSE_SLOTS * 4
        );
        assert_eq!(
            grown_capacity(SPARSE_SLOTS * 4, 2 * SPARSE_SLOTS + 1),
            SPARSE_SLOTS * 16
        );
    }

    #[test]
    fn growing_arrays_double_until_a_mebibyte_then_jump_to_a_mapped_capacity() {
        let mut v: Vec<u32> = Vec::new();
        make_room(&mut v, 1000);
        assert!(v.capacity() >= 1000 && v.capacity() < 4096);
        v.resize(v.capacity(), 7);
        let before = v.capacity();
        make_room(&mut v, 1);
        assert_eq!(v.capacity(), before * 2);
        v.resize((SMALL_BYTES / 4) - 10, 7);
        make_room(&mut v, 100);
        assert_eq!(v.capacity(), MAPPED_BYTES / 4);
        assert!(v.iter().all(|&x| x == 7));
    }

    #[test]
    fn edge_offsets_past_32_bits_switch_to_64_keeping_the_earlier_ones() {
        let mut o = EdgeOffsets::new();
        o.push(7);
        o.push(u32::MAX as usize);
        assert!(matches!(o, EdgeOffsets::Narrow(_)));
        let big = u32::MAX as usize + 3;
        o.push(big);
        o.push(big + 10);
        assert!(matches!(o, EdgeOffsets::Wide(_)));
        let all: Vec<usize> = (0..o.len()).map(|i| o.get(i)).collect();
        assert_eq!(all, [0, 7, u32::MAX as usize, big, big + 10]);
        assert_eq!(o.state_of_edge(big + 1), 3);
        assert_eq!(o.state_of_edge(6), 0);
        assert_eq!(o.bytes(), 5 * 8);
    }

    #[test]
    fn edges_keep_their_transitions_at_every_label_width() {
        // 256 and 65 536 transitions are the most each narrower form holds.
        for (n, form) in [
            (256, "packed"),
            (257, "two bytes"),
            (65_536, "two bytes"),
            (70_000, "four bytes"),
        ] {
            let got = match fan(n).edges {
                Edges::Packed(_) => "packed",
                Edges::Split {
                    labels: EdgeLabels::Byte(_),
                    ..
                } => "one byte",
                Edges::Split {
                    labels: EdgeLabels::Narrow(_),
                    ..
                } => "two bytes",
                Edges::Split {
                    labels: EdgeLabels::Wide(_),
                    ..
                } => "four bytes",
            };
            assert_eq!(got, form, "{n} transitions");
        }
    }

    #[test]
    fn packed_edges_split_when_a_target_reaches_2_to_the_24_keeping_the_earlier_ones() {
        let mut e = ByteEdges::default();
        e.make_room(4);
        e.push(5, 255);
        e.push(PACKED_STATES - 1, 0);
        assert!(e.labels.is_none());
        assert_eq!(e.bytes(), 8);
        e.push(PACKED_STATES, 7);
        e.make_room(1);
        e.push(3, 2);
        assert_eq!(e.bytes(), 4 * 5);
        let edges = e.finish();
        assert!(matches!(
            edges,
            Edges::Split {
                labels: EdgeLabels::Byte(_),
                ..
            }
        ));
        let all: Vec<(u32, u32)> = (0..edges.len())
            .map(|k| (edges.get(k).target, edges.get(k).transition))
            .collect();
        assert_eq!(
            all,
            [(5, 255), (PACKED_STATES - 1, 0), (PACKED_STATES, 7), (3, 2)]
        );
    }

    #[test]
    fn semiflow_bounds_give_kanban_fields_their_final_width_from_the_start() {
        // Every Kanban place is bounded by N through its cell's semiflow:
        // 3 bits for N = 4 or 5, with nothing left to widen, and no walk.
        for n in [4, 5] {
            let net = crate::models::kanban(n).unwrap();
            let bounds = crate::invariants::place_bounds(&net, SEMIFLOW_ROWS);
            assert!(bounds.iter().all(|b| *b == Some(u64::from(n))));
        }
        let net = crate::models::kanban(4).unwrap();
        let rg = explore_sized(
            &net,
            ExploreOptions::default(),
            Sizing {
                walk_steps: 0,
                semiflows: true,
            },
        )
        .unwrap();
        assert_eq!(rg.store.layout.width, vec![3; 16]);
        assert_eq!(rg.widenings, 0);
        let narrow = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
        assert!(narrow.widenings > 0, "without the bounds the fields widen");
        assert_same_graph(&rg, &narrow);
    }

    #[test]
    fn fields_widen_when_tokens_grow() {
        // A producer bounded at 100 by an inhibitor: the field starts 1 bit wide.
        let mut b = NetBuilder::new("grow");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 1).inhibitor(t, p, 100);
        let net = b.build().unwrap();
        let rg = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
        assert_eq!(rg.len(), 101);
        assert!(rg.widenings > 0);
        assert_eq!(rg.store.get(100), vec![100]);
        assert_eq!(rg.dead(), vec![100]);
    }

    #[test]
    fn widening_never_spends_a_word_on_room_the_markings_do_not_need() {
        // Kanban N=4 needs 3 bits in each of 16 places: exactly one word
        // with the guards. A short walk sees some places at 2 or 3 tokens
        // only, and the room a later widening adds would push the layout
        // to two words; the fields must be re-fitted tightly instead.
        let net = crate::models::kanban(4).unwrap();
        let reference = explore(&net, ExploreOptions::default()).unwrap();
        for walk_steps in [0, 5, 20, 60, 200] {
            let sizing = Sizing {
                walk_steps,
                semiflows: false,
            };
            let rg = explore_sized(&net, ExploreOptions::default(), sizing).unwrap();
            assert_eq!(rg.store.layout.words(), 1, "walk of {walk_steps}");
            assert_eq!(rg.len(), 454_475);
            assert_eq!(rg.edges, reference.edges, "walk of {walk_steps}");
        }
    }

    #[test]
    fn the_sizing_walk_sees_the_counts_breadth_first_search_reaches_last() {
        // Nine tokens move one at a time from p to q: q holds 9 only at
        // the end, where BFS would have widened its field twice.
        let mut b = NetBuilder::new("drain");
        let p = b.place("p", 9);
        let q = b.place("q", 0);
        let t = b.timed("t", 1.0);
        b.input(t, p, 1);
        b.output(t, q, 1);
        let net = b.build().unwrap();
        let rule = FiringRule::new(&net);
        assert_eq!(tokens_seen_on_a_walk(&net, &rule, 100), vec![9, 9]);
    }

    #[test]
    fn the_sizing_walk_stops_short_of_overflow_on_an_unbounded_place() {
        let mut b = NetBuilder::new("pump");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 1 << 19);
        let net = b.build().unwrap();
        let rule = FiringRule::new(&net);
        let seen = tokens_seen_on_a_walk(&net, &rule, 1000);
        assert!(seen[0] <= WALK_CEILING, "{seen:?}");
    }

    #[test]
    fn widening_moves_on_and_an_unbounded_net_reaches_max_states() {
        // One source feeding A, B and C: every successor outgrows all three
        // fields at once. Widening one field with room once cost a word, the
        // tight re-fit then shrank another, and the same state overflowed
        // again for ever, whatever --max-states said.
        let mut b = NetBuilder::new("abc");
        let t = b.timed("src", 1.0);
        for name in ["A", "B", "C"] {
            let p = b.place(name, 0);
            b.output(t, p, 1);
        }
        let net = b.build().unwrap();
        for sizing in [SIZING, NARROW] {
            for limit in [8192, 100_000, 3_000_000] {
                let err = explore_sized(
                    &net,
                    ExploreOptions {
                        max_states: limit,
                        ..ExploreOptions::default()
                    },
                    sizing,
                )
                .unwrap_err();
                assert!(
                    matches!(err, ReachError::TooManyStates { limit: l, .. } if l == limit),
                    "{err}"
                );
            }
        }
    }

    /// Thirty places fed by sources: one transition feeding them all
    /// (`shared`), or one transition each.
    fn thirty_sources(shared: bool) -> Net {
        let mut b = NetBuilder::new("thirty");
        let one = b.timed("src", 1.0);
        for i in 0..30 {
            let p = b.place(format!("p{i}"), 0);
            let t = if shared || i == 0 {
                one
            } else {
                b.timed(format!("src{i}"), 1.0)
            };
            b.output(t, p, 1);
        }
        b.build().unwrap()
    }

    #[test]
    fn thirty_source_fed_places_stop_at_a_small_memory_budget_within_seconds() {
        // With the default --max-states these once grew to 3.6 GB and
        // aborted under a 4 GB cap.
        let budget = 64 << 20;
        for shared in [true, false] {
            let t0 = std::time::Instant::now();
            let opts = ExploreOptions {
                max_bytes: Some(budget),
                ..ExploreOptions::default()
            };
            let err = explore(&thirty_sources(shared), opts).unwrap_err();
            let ReachError::TooMuchMemory { limit, states, .. } = &err else {
                panic!("{err:?}");
            };
            assert_eq!(*limit, budget);
            assert!(*states > 1000, "{err}");
            assert!(err
                .to_string()
                .contains("exceeds --max-memory 67108864 bytes"));
            let secs = t0.elapsed().as_secs_f64();
            assert!(secs < 10.0, "shared {shared}: {secs} s");
        }
    }

    #[test]
    fn a_budget_the_graph_fits_in_changes_nothing() {
        let net = crate::models::kanban(2).unwrap();
        let free = explore(&net, ExploreOptions::default()).unwrap();
        let opts = ExploreOptions {
            max_bytes: Some(free.peak_bytes * 8 + (64 << 20)),
            ..ExploreOptions::default()
        };
        assert_same_graph(&free, &explore(&net, opts).unwrap());
        // And one it does not fit in stops it, on the general path too.
        for sizing in [SIZING, NARROW] {
            let tight = ExploreOptions {
                max_bytes: Some(1 << 16),
                ..ExploreOptions::default()
            };
            let err = explore_sized(&net, tight, sizing).unwrap_err();
            assert!(matches!(err, ReachError::TooMuchMemory { .. }), "{err}");
        }
    }

    #[test]
    fn a_long_chain_of_vanishing_markings_explores_in_linear_time() {
        // buf (2) and idle (1) feed `start` (priority 2) once; then `skip`
        // (priority 1, no inputs) counts `done` up for ever. The markings
        // differ only in their last field, which the fast hash spread over
        // a sixteenth of a big table's homes: 320 000 markings took 15 s.
        let mut b = NetBuilder::new("chain");
        let buf = b.place("buf", 2);
        let busy = b.place("busy", 0);
        let idle = b.place("idle", 1);
        let done = b.place("done", 0);
        let imm = |priority| Timing::Immediate {
            weight: 1.0,
            priority,
        };
        let start = b.transition("start", imm(2));
        b.input(start, buf, 2)
            .input(start, idle, 1)
            .output(start, busy, 1);
        let skip = b.transition("skip", imm(1));
        b.output(skip, done, 1);
        let net = b.build().unwrap();
        let t0 = std::time::Instant::now();
        let limit = 140_000;
        let err = explore(
            &net,
            ExploreOptions {
                max_states: limit,
                ..ExploreOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(err, ReachError::TooManyStates { .. }), "{err}");
        let secs = t0.elapsed().as_secs_f64();
        assert!(secs < 10.0, "{limit} markings took {secs} s");
    }

    #[test]
    fn unbounded_net_hits_max_states_with_clear_error() {
        let mut b = NetBuilder::new("unbounded");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 1);
        let net = b.build().unwrap();
        let err = explore(
            &net,
            ExploreOptions {
                max_states: 1000,
                ..ExploreOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(err, ReachError::TooManyStates { limit: 1000, .. }));
    }

    #[test]
    fn bounded_net_beyond_max_states_names_a_marking_it_reached() {
        // Kanban N=3 fits one word, so this stops inside the fast path.
        let net = crate::models::kanban(3).unwrap();
        let err = explore(
            &net,
            ExploreOptions {
                max_states: 5000,
                ..ExploreOptions::default()
            },
        )
        .unwrap_err();
        let ReachError::TooManyStates { limit, marking } = err else {
            panic!("{err:?}");
        };
        assert_eq!(limit, 5000);
        let full = explore(&net, ExploreOptions::default()).unwrap();
        let reached: Vec<String> = (0..full.len())
            .map(|i| format_marking(&net, &full.store.get(i)))
            .collect();
        assert!(reached.contains(&marking), "{marking}");
    }

    #[test]
    fn every_bit_of_a_marking_reaches_the_slot_index() {
        // Flipping any one bit must move the slot (the low bits of the
        // hash) nearly always; a mix that drops high bits never does.
        let mask = (1u64 << 20) - 1;
        let mut x = 0x1234_5678_9ABC_DEF0u64;
        for bit in 0..64 {
            let mut moved = 0;
            for _ in 0..200 {
                x = x.rotate_left(7).wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x9E37;
                let a = hash_key(&[x]) & mask;
                let b = hash_key(&[x ^ (1 << bit)]) & mask;
                moved += usize::from(a != b);
            }
            assert!(
                moved >= 195,
                "bit {bit} moved the slot {moved} times in 200"
            );
        }
    }

    #[test]
    fn capacity_disables_transitions() {
        let mut b = NetBuilder::new("cap");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 1);
        let mut net = b.build().unwrap();
        net.places[p].capacity = Some(3);
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        assert_eq!(rg.len(), 4);
    }

    #[test]
    fn arc_heavier_than_capacity_never_fires() {
        let mut b = NetBuilder::new("cap2");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 3);
        let mut net = b.build().unwrap();
        net.places[p].capacity = Some(2);
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        assert_eq!(rg.len(), 1);
        assert_eq!(rg.dead(), vec![0]);
    }

    /// The markings of `net` by a plain search on unpacked markings, sorted.
    fn plain_search(net: &Net) -> Vec<Vec<u32>> {
        let rule = FiringRule::new(net);
        let mut seen = vec![net.initial_marking()];
        let mut k = 0;
        let mut firable = Vec::new();
        while k < seen.len() {
            let m = seen[k].clone();
            rule.firable(&m, &mut firable);
            for &t in &firable {
                let mut n = m.clone();
                rule.fire(net, t, &mut n).unwrap();
                if !seen.contains(&n) {
                    seen.push(n);
                }
            }
            k += 1;
        }
        seen.sort();
        seen
    }

    /// The markings exploration finds, sorted. Explored twice, with fields
    /// sized by the walk and with every field starting narrow (so that it
    /// widens as tokens grow), and both must give the same graph.
    fn packed_search(net: &Net) -> Vec<Vec<u32>> {
        let rg = explore(net, ExploreOptions::default()).unwrap();
        let narrow = explore_sized(net, ExploreOptions::default(), NARROW).unwrap();
        assert_same_graph(&rg, &narrow);
        let mut got: Vec<Vec<u32>> = (0..rg.len()).map(|i| rg.store.get(i)).collect();
        got.sort();
        got
    }

    fn assert_same_graph(a: &ReachabilityGraph, b: &ReachabilityGraph) {
        assert_eq!(a.len(), b.len());
        for i in 0..a.len() {
            assert_eq!(a.store.get(i), b.store.get(i), "marking {i}");
            assert!(a.out(i).eq(b.out(i)), "edges of {i}");
        }
        assert_eq!(a.vanishing, b.vanishing);
    }

    #[test]
    fn sizing_the_fields_first_changes_the_encoding_not_the_graph() {
        // Kanban widens every non-initial place, and FMS-like growth is
        // covered by the nets of the other tests through packed_search.
        for n in 1..=2 {
            let net = crate::models::kanban(n).unwrap();
            let sized = explore(&net, ExploreOptions::default()).unwrap();
            let narrow = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
            assert_same_graph(&sized, &narrow);
        }
    }

    #[test]
    fn markings_wider_than_a_word_are_told_apart() {
        // Three places of 2^25 tokens need 78 bits: two words per marking, so
        // the table compares hashed tags and then the stored markings.
        let big = 1 << 25;
        let mut b = NetBuilder::new("wide");
        let x = b.place("x", big);
        let y = b.place("y", big);
        let z = b.place("z", big);
        let t = b.timed("t", 1.0);
        b.input(t, x, 1).output(t, y, 1).inhibitor(t, y, big + 3);
        let u = b.timed("u", 1.0);
        b.input(u, y, 1).output(u, z, 1).inhibitor(u, z, big + 2);
        let net = b.build().unwrap();
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        assert_eq!(rg.store.layout.words(), 2);
        assert_eq!(packed_search(&net), plain_search(&net));
    }

    #[test]
    fn one_word_markings_too_dense_for_eight_byte_slots_keep_tagged_slots() {
        // Two places bounded by 2^29 need 30 bits each: 60 bits of counts
        // leave a compact slot too few bits for its displacement, so these
        // one-word markings go in sixteen-byte slots.
        let big = 1 << 28;
        let mut b = NetBuilder::new("dense");
        let x = b.place("x", big);
        let y = b.place("y", big);
        let t = b.timed("t", 1.0);
        b.input(t, x, 1).output(t, y, 1).inhibitor(t, y, big + 3);
        let net = b.build().unwrap();
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        assert_eq!(rg.store.layout.words(), 1);
        assert!(compact::Coding::new(&rg.store.layout).is_none());
        assert!(matches!(
            Table::for_store(&rg.store, 1024),
            Table::Tagged(_)
        ));
        assert_eq!(rg.len(), 4);
        assert_eq!(packed_search(&net), plain_search(&net));
    }

    #[test]
    fn four_tests_at_a_time_find_the_transitions_one_at_a_time_finds() {
        // Kanban's 16 timed transitions make one run long enough for the
        // AVX2 path; every reachable marking, and each with one token
        // moved, must give the same enabled set both ways.
        let net = crate::models::kanban(2).unwrap();
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        let layout = &rg.store.layout;
        let mut rule = FiringRule::new(&net);
        rule.pack_deltas(&net, layout);
        let (one, wide) = (&rule.one_word, &rule.one_word_wide);
        assert!(one.len() >= WIDE_RUN);
        if !has_avx2() {
            assert!(wide.pos.is_empty());
            return;
        }
        for i in 0..rg.len() {
            let key = rg.store.key(i)[0];
            for x in [key, key ^ 1, key.wrapping_add(1 << layout.shift[3])] {
                let x = x | layout.guards[0];
                let one_at_a_time = one
                    .iter()
                    .enumerate()
                    .fold(0u64, |set, (k, o)| set | u64::from(o.enabled(x)) << k);
                assert_eq!(enabled_wide(wide, 0, one.len(), x), Some(one_at_a_time));
            }
        }
        // A short run stays inline.
        assert_eq!(enabled_wide(wide, 0, WIDE_RUN - 1, 0), None);
    }

    #[test]
    fn compact_slots_keep_kanban_probes_short() {
        // Near the highest load a table allows, ½, linear probing averages
        // well under one slot past home; a mix that left bits of the code
        // out of the slot index (as one once did) makes runs of several
        // slots.
        let rg = explore(
            &crate::models::kanban(3).unwrap(),
            ExploreOptions::default(),
        )
        .unwrap();
        let coding = compact::Coding::new(&rg.store.layout).expect("Kanban fits compact slots");
        // 58 400 markings in 2^17 slots: load 0.45.
        let mut t = CompactTable::new(coding.clone(), 1 << 17).unwrap();
        for id in 0..rg.store.len() {
            match t.probe(coding.hash(coding.code(rg.store.key(id)[0]))) {
                Probe::Vacant(at) => t.insert(at, id as u32),
                other => panic!("marking {id} is new but the probe says {other:?}"),
            }
        }
        let d = t.mean_displacement();
        assert!(d < 0.5, "mean displacement {d}");
    }

    #[test]
    fn big_rises_widen_a_field_without_touching_its_neighbours() {
        // `pump` adds 5 tokens to a 1-bit field at a time, up to 20; `a` and
        // `b` sit on either side of it in the packed word.
        let mut b = NetBuilder::new("rises");
        let a = b.place("a", 1);
        let p = b.place("p", 0);
        let c = b.place("b", 1);
        let pump = b.timed("pump", 1.0);
        b.output(pump, p, 5).inhibitor(pump, p, 20);
        let drain = b.timed("drain", 1.0);
        b.input(drain, p, 3).input(drain, a, 1).output(drain, c, 1);
        let back = b.timed("back", 1.0);
        b.input(back, c, 2).output(back, a, 2);
        let net = b.build().unwrap();
        let got = packed_search(&net);
        assert_eq!(got, plain_search(&net));
        assert!(got.iter().any(|m| m[1] >= 20));
    }

    #[test]
    fn inhibitor_and_capacity_on_one_place_both_hold() {
        // t fills p up to its capacity 6 unless p holds 4 or more (the
        // inhibitor is the tighter bound); u empties it two at a time.
        let mut b = NetBuilder::new("bounds");
        let p = b.place("p", 0);
        let t = b.timed("t", 1.0);
        b.output(t, p, 3).inhibitor(t, p, 4);
        let u = b.timed("u", 1.0);
        b.input(u, p, 2);
        let mut net = b.build().unwrap();
        net.places[p].capacity = Some(6);
        let got = packed_search(&net);
        assert_eq!(got, plain_search(&net));
        let counts: Vec<u32> = got.iter().map(|m| m[0]).collect();
        assert_eq!(counts, vec![0, 1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn only_top_priority_immediates_fire() {
        let mut b = NetBuilder::new("prio");
        let p = b.place("p", 1);
        let a = b.place("a", 0);
        let c = b.place("c", 0);
        let hi = b.transition(
            "hi",
            Timing::Immediate {
                weight: 1.0,
                priority: 2,
            },
        );
        let lo = b.transition(
            "lo",
            Timing::Immediate {
                weight: 1.0,
                priority: 1,
            },
        );
        b.input(hi, p, 1).output(hi, a, 1);
        b.input(lo, p, 1).output(lo, c, 1);
        let net = b.build().unwrap();
        let rg = explore(&net, ExploreOptions::default()).unwrap();
        assert_eq!(rg.len(), 2);
        assert!(rg.vanishing[0]);
        assert_eq!(rg.store.get(1), vec![0, 1, 0]);
    }
}
