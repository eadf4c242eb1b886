//! The set of markings seen: open-addressing tables from packed marking
//! to state number.
//!
//! When a marking fits one word with a few bits to spare, as on every
//! benchmark here, a slot is eight bytes holding the state number and the
//! part of the marking its position does not already tell
//! ([`super::compact`]); otherwise a slot is sixteen bytes, a tag and the
//! state number ([`StateTable`]). Probes land at random, so a table is
//! kept sparse (a quarter full while small, half full when big, growing
//! fourfold), asked to live on huge pages, and prefetched a batch ahead by
//! the explorer.

use super::budget::Growth;
use super::compact::{self, CompactTable, Probe};
use super::store::{hash_key, MarkingStore};

/// Open-addressing set of state numbers, keyed by the packed marking, for
/// markings [`CompactTable`] cannot hold.
///
/// A slot holds the state number and a 64-bit tag. When a marking fits one
/// word the tag is the marking itself, so a probe is decided by the slot
/// alone: one cache miss per successor, never a second one into the
/// marking store. Wider markings keep the full hash as the tag and compare
/// with the store only when the tags agree.
pub(super) struct StateTable {
    pub(super) slots: Vec<Slot>,
    pub(super) mask: usize,
    /// True when markings are one word and tags are the markings.
    pub(super) exact: bool,
}

#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
pub(super) struct Slot {
    pub(super) tag: u64,
    pub(super) id: u32,
}

pub(super) const EMPTY: Slot = Slot {
    tag: 0,
    id: u32::MAX,
};

impl StateTable {
    pub(super) fn with_capacity(n: usize, words: usize) -> Self {
        let cap = (n * 2).next_power_of_two().max(1024);
        Self {
            slots: empty_slots(cap, EMPTY),
            mask: cap - 1,
            exact: words == 1,
        }
    }

    #[inline]
    pub(super) fn tag(&self, key: &[u64], hash: u64) -> u64 {
        if self.exact {
            key[0]
        } else {
            hash
        }
    }

    /// Finds `key`: `Ok(id)` if present, `Err(slot index)` where it would go.
    #[inline(always)]
    pub(super) fn find(&self, store: &MarkingStore, key: &[u64], hash: u64) -> Result<u32, usize> {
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
    pub(super) fn insert_at(
        &mut self,
        store: &mut MarkingStore,
        key: &[u64],
        hash: u64,
        i: usize,
    ) -> u32 {
        let id = store.len() as u32;
        self.slots[i] = Slot {
            tag: self.tag(key, hash),
            id,
        };
        store.words.extend_from_slice(key);
        id
    }

    /// Grows the table so that it holds `extra` more states.
    pub(super) fn reserve(&mut self, store: &MarkingStore, extra: usize) {
        let cap = grown_capacity(self.slots.len(), store.len() + extra);
        if cap != self.slots.len() {
            self.rebuild(store, cap, false);
        }
    }

    /// Asks the CPU to start loading the slot where a probe for `hash` begins.
    #[inline]
    pub(super) fn prefetch(&self, hash: u64) {
        prefetch(self.slots.as_ptr().wrapping_add(hash as usize & self.mask));
    }

    /// Re-inserts every stored marking into `cap` slots. `re_encoded`
    /// says the layout widened, so the old tags are stale and whether tags
    /// are exact may have changed.
    pub(super) fn rebuild(&mut self, store: &MarkingStore, cap: usize, re_encoded: bool) {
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
pub(super) enum Table {
    Tagged(StateTable),
    Compact(CompactTable),
}

impl Table {
    /// A table of `cap` slots (a power of two) holding every marking in
    /// `store`, of the kind its layout allows.
    pub(super) fn for_store(store: &MarkingStore, mut cap: usize) -> Self {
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
    pub(super) fn hash(&self, key: &[u64]) -> u64 {
        match self {
            Self::Tagged(_) => hash_key(key),
            Self::Compact(t) => t.coding().hash(t.coding().code(key[0])),
        }
    }

    #[inline]
    pub(super) fn prefetch(&self, hash: u64) {
        match self {
            Self::Tagged(t) => t.prefetch(hash),
            Self::Compact(t) => t.prefetch(hash),
        }
    }

    /// Grows the table so that it holds `extra` more states; true when
    /// that changed the hash of a marking ([`CompactTable::grown`]), so
    /// that hashes computed before must be computed again.
    #[must_use]
    pub(super) fn reserve(&mut self, store: &MarkingStore, extra: usize) -> bool {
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
    pub(super) fn get_or_insert(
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

    pub(super) fn capacity(&self) -> usize {
        match self {
            Self::Tagged(t) => t.slots.len(),
            Self::Compact(t) => t.capacity(),
        }
    }

    pub(super) fn bytes(&self) -> usize {
        match self {
            Self::Tagged(t) => t.slots.len() * std::mem::size_of::<Slot>(),
            Self::Compact(t) => t.bytes(),
        }
    }

    /// How growing to `cap` slots would change the bytes held: the old
    /// table lives on while the new one is filled.
    pub(super) fn growth(&self, cap: usize) -> Growth {
        table_growth(self.bytes(), self.capacity(), cap)
    }
}

/// How a table of `bytes` in `slots` slots changes when it grows to `cap`.
pub(super) fn table_growth(bytes: usize, slots: usize, cap: usize) -> Growth {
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
pub(super) const TABLE_GROWTH: usize = 4;

/// The most slots a state table has while it is kept at most a quarter
/// full, not half: 16 MiB of compact slots. Up to there memory is cheap
/// beside the edges, and the sparser table makes probes shorter still.
/// Kanban N=3 to 5 explore 15 to 20% faster for it; the price is a 64 MiB
/// table from 2^19 states on instead of from 2^20, at worst 128 bytes a
/// marking in compact slots, where the edges alone take about 40.
pub(super) const SPARSE_SLOTS: usize = 1 << 21;

/// The most states a table of `cap` slots holds before it grows.
pub(super) fn table_holds(cap: usize) -> usize {
    if cap <= SPARSE_SLOTS {
        cap / 4
    } else {
        cap / 2
    }
}

/// The capacity a state table of `cap` slots grows to so that it holds
/// `states` states: `cap` itself if they fit.
pub(super) fn grown_capacity(mut cap: usize, states: usize) -> usize {
    while states > table_holds(cap) {
        cap *= TABLE_GROWTH;
    }
    cap
}

/// `n` empty slots. A big table is asked to live on huge pages: its probes
/// land at random, and with 4 KiB pages nearly each one would also miss the
/// TLB.
pub(super) fn empty_slots<T: Copy>(n: usize, empty: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge_pages(v.as_mut_ptr(), n * std::mem::size_of::<T>());
    v.resize(n, empty);
    v
}

/// Advises the kernel to back `len` bytes at `p` with transparent huge
/// pages, where the system leaves that to the program (`madvise` mode).
pub(super) fn advise_huge_pages<T>(p: *mut T, len: usize) {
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
pub(super) fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of the x86_64 baseline, and a prefetch is only a
    // hint: it never faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}
