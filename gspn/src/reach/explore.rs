//! Exploration itself: breadth first, from the initial marking, until
//! every marking is expanded or a limit is reached.
//!
//! One-word markings with a compact table go through the hot loop
//! ([`super::hot_loop`]); everything else, and every widening of a field,
//! goes through the general path here, which expands a window of states
//! at a time so that the cache misses of their probes overlap. Both number
//! states and edges exactly as expanding one state at a time would, so
//! the graph does not depend on which path ran or on the encoding.
//!
//! Limits: `--max-states`, checked where a new state would be stored, and
//! the memory budget ([`super::budget`]), checked only where something is
//! about to grow.

use super::budget::{default_budget, Budget, Growth};
use super::compact::CompactTable;
use super::edges::{ByteEdges, EdgeBuf, EdgeOffsets, SplitEdges};
use super::growth::{has_room, make_room, vec_growth};
use super::hot_loop::{expand_one_word, Run};
use super::sizing::{initial_widths, widened, Sizing, SIZING};
use super::store::{Layout, MarkingStore};
use super::table::{grown_capacity, table_growth, Slot, Table};
use super::{ExploreOptions, ReachError, ReachabilityGraph};
use crate::firing::{format_marking, FiringRule};
use crate::model::Net;

/// What stops exploration, and at which state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Stop {
    /// `--max-states` is reached while expanding this state.
    States(usize),
    /// Growing would pass the memory budget while expanding this state.
    Memory(usize),
}

/// The limits exploration keeps to.
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    pub(super) max_states: usize,
    pub(super) budget: Budget,
}

/// What exploration holds, to weigh a growth against the budget.
pub(super) struct Held<'a, E> {
    /// The state table's bytes.
    pub(super) table: usize,
    pub(super) store: &'a MarkingStore,
    pub(super) vanishing: &'a Vec<bool>,
    pub(super) edge_start: &'a EdgeOffsets,
    pub(super) edges: &'a E,
}

impl<E: EdgeBuf> Held<'_, E> {
    /// Bytes asked for: the capacities of the state table, the markings,
    /// the vanishing flags, the edges and their offsets.
    pub(super) fn bytes(&self) -> usize {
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
    pub(super) fn admits_room(
        &self,
        budget: Budget,
        (states, edges, words): (usize, usize, usize),
    ) -> bool {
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
pub(super) fn admits_table<E: EdgeBuf>(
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
pub(super) struct GraphOut<'a, E> {
    pub(super) vanishing: &'a mut Vec<bool>,
    pub(super) edge_start: &'a mut EdgeOffsets,
    pub(super) edges: &'a mut E,
}

/// States expanded together on the general path, so that their memory
/// accesses overlap.
pub(super) const WINDOW: usize = 16;

/// Explores every reachable marking breadth first.
pub fn explore(net: &Net, opts: ExploreOptions) -> Result<ReachabilityGraph, ReachError> {
    explore_sized(net, opts, SIZING)
}

/// [`explore`], with bit fields sized as `sizing` says; with neither a walk
/// nor semiflows, every field starts narrow and widens as tokens grow.
pub(super) fn explore_sized(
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

/// The error that `stop` means: the limit passed, and the marking being
/// expanded.
pub(super) fn stopped(net: &Net, store: &MarkingStore, stop: Stop, limits: Limits) -> ReachError {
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
///
/// One window at a time: the hot loop while the table is compact and the
/// markings fit one word ([`Exploration::hot_loop`]); otherwise, or when
/// it stops at a successor that outgrows a field, the general path, which
/// computes the window's successors ([`Exploration::window_successors`]),
/// widens the layout if the first state overflows ([`Exploration::widen`]),
/// and else makes room for the window ([`Exploration::make_window_room`])
/// and stores it ([`Exploration::store_window`]).
pub(super) fn explore_into<E: EdgeBuf>(
    net: &Net,
    opts: ExploreOptions,
    sizing: Sizing,
) -> Result<ReachabilityGraph, ReachError> {
    let limits = Limits {
        max_states: opts.max_states,
        budget: Budget {
            limit: opts.max_bytes.or_else(default_budget).unwrap_or(usize::MAX),
        },
    };
    let (mut x, rise_bits) = Exploration::<E>::start(net, sizing);
    let mut win = Window::default();
    let mut s = 0usize;
    while s < x.store.len() {
        if let Some(outcome) = x.hot_loop(s, limits) {
            match outcome {
                Ok(Run::Done) => break,
                Ok(Run::Overflow(state) | Run::Rehashed(state)) if state > s => {
                    s = state;
                    continue;
                }
                Ok(Run::Rehashed(_)) => continue,
                Ok(Run::Overflow(_)) => {
                    // Fall through: the general path below finds the field
                    // and widens the layout.
                }
                Err(stop) => return Err(stopped(net, &x.store, stop, limits)),
            }
        }
        let end = x.store.len().min(s + WINDOW);
        if x.window_successors(s, end, &mut win) {
            x.widen(net, s, &rise_bits, limits)?;
            continue;
        }
        x.make_window_room(&mut win, s, limits.budget)
            .map_err(|stop| stopped(net, &x.store, stop, limits))?;
        s += x
            .store_window(&win, s, limits.max_states)
            .map_err(|stop| stopped(net, &x.store, stop, limits))?;
    }
    Ok(x.finish())
}

/// What exploration builds: the firing rule packed for the current
/// layout, the markings and their table, and the graph written so far.
struct Exploration<E> {
    rule: FiringRule,
    layout: Layout,
    store: MarkingStore,
    table: Table,
    vanishing: Vec<bool>,
    edge_start: EdgeOffsets,
    edges: E,
    /// Times the layout widened.
    widenings: usize,
}

/// The general path's window: its states' firable transitions (those of
/// state `s + k` at `firable[firable_start[k]..firable_start[k + 1]]`),
/// whether each state is vanishing, and each firing's successor (`words`
/// words each) and hash, in firing order.
///
/// States are expanded a window at a time. The successors of the whole
/// window are computed first and their table slots prefetched; only then
/// are the probes made, in order. On big nets nearly every probe misses
/// the cache, and this way the misses of a window overlap instead of being
/// paid one after another. The numbering of states is the same as
/// expanding them one at a time.
#[derive(Default)]
struct Window {
    firable: Vec<u32>,
    firable_start: Vec<usize>,
    vanishing: Vec<bool>,
    succs: Vec<u64>,
    hashes: Vec<u64>,
}

impl<E: EdgeBuf> Exploration<E> {
    /// The initial marking, stored as state 0 in a layout sized as
    /// `sizing` says; and the bits each field may rise by, for widening.
    fn start(net: &Net, sizing: Sizing) -> (Self, Vec<u32>) {
        let places = net.places.len();
        let init = net.initial_marking();
        let mut rule = FiringRule::new(net);
        let (widths, rise_bits) = initial_widths(net, &rule, sizing);
        let layout = Layout::new(widths);
        rule.pack_deltas(net, &layout);
        let mut store = MarkingStore::new(layout.clone(), places);
        let mut table = Table::for_store(&store, 1 << 13);
        let mut key = vec![0u64; layout.words];
        layout.encode(&init, &mut key);
        let hash = table.hash(&key);
        table.get_or_insert(&mut store, &key, hash, usize::MAX);
        drop(key);
        let exploration = Self {
            rule,
            layout,
            store,
            table,
            vanishing: Vec::new(),
            edge_start: EdgeOffsets::new(),
            edges: E::default(),
            widenings: 0,
        };
        (exploration, rise_bits)
    }

    /// What exploration holds, to weigh a growth against the budget.
    fn held(&self) -> Held<'_, E> {
        Held {
            table: self.table.bytes(),
            store: &self.store,
            vanishing: &self.vanishing,
            edge_start: &self.edge_start,
            edges: &self.edges,
        }
    }

    /// Runs the hot loop from state `s`, compiled once for each hash, if
    /// the table is compact; `None` if it is not.
    fn hot_loop(&mut self, s: usize, limits: Limits) -> Option<Result<Run, Stop>> {
        let Table::Compact(compact) = &mut self.table else {
            return None;
        };
        let guards = self.layout.guards[0];
        let graph = GraphOut {
            vanishing: &mut self.vanishing,
            edge_start: &mut self.edge_start,
            edges: &mut self.edges,
        };
        Some(if compact.coding().is_strong() {
            expand_one_word::<E, true>(
                &self.rule,
                guards,
                &mut self.store,
                compact,
                s,
                graph,
                limits,
            )
        } else {
            expand_one_word::<E, false>(
                &self.rule,
                guards,
                &mut self.store,
                compact,
                s,
                graph,
                limits,
            )
        })
    }

    /// Fills `win` with the successors of states `s..end`, hashed and
    /// their slots prefetched, up to the first state with a successor
    /// whose field outgrows its width. True when that state is `s`: the
    /// layout must widen before any state is expanded.
    fn window_successors(&self, s: usize, end: usize, win: &mut Window) -> bool {
        win.firable.clear();
        win.firable_start.clear();
        win.firable_start.push(0);
        win.vanishing.clear();
        win.succs.clear();
        win.hashes.clear();
        for state in s..end {
            let Some(is_vanishing) = self.successors(state, win) else {
                // Expand the states before it first.
                return state == s;
            };
            win.firable_start.push(win.firable.len());
            win.vanishing.push(is_vanishing);
        }
        false
    }

    /// Appends the firable transitions of `state` to `win`, and each
    /// firing's successor and hash, prefetching its slot; says whether
    /// the state is vanishing. `None`, with `win` as it was, when a
    /// successor's field outgrows its width: it shows a guard bit.
    #[inline]
    fn successors(&self, state: usize, win: &mut Window) -> Option<bool> {
        let (rule, layout, table) = (&self.rule, &self.layout, &self.table);
        let w = layout.words;
        let cur = self.store.key(state);
        let fire_mark = win.firable.len();
        let is_vanishing = rule.firable_packed(cur, &layout.guards, &mut win.firable);
        let (succ_mark, hash_mark) = (win.succs.len(), win.hashes.len());
        let mut overflow = false;
        for &t in &win.firable[fire_mark..] {
            let c = &rule.compiled[t as usize];
            let h = if w == 1 {
                // One-word markings (most nets): no slice iteration.
                let k = cur[0].wrapping_sub(c.sub[0]).wrapping_add(c.add[0]);
                if k & layout.guards[0] != 0 {
                    overflow = true;
                    break;
                }
                win.succs.push(k);
                table.hash(std::slice::from_ref(&k))
            } else {
                let at = win.succs.len();
                win.succs
                    .extend((0..w).map(|i| cur[i].wrapping_sub(c.sub[i]).wrapping_add(c.add[i])));
                if win.succs[at..]
                    .iter()
                    .zip(&layout.guards)
                    .any(|(k, g)| k & g != 0)
                {
                    overflow = true;
                    break;
                }
                table.hash(&win.succs[at..])
            };
            table.prefetch(h);
            win.hashes.push(h);
        }
        if overflow {
            win.succs.truncate(succ_mark);
            win.hashes.truncate(hash_mark);
            win.firable.truncate(fire_mark);
            return None;
        }
        Some(is_vanishing)
    }

    /// Widens the field that a successor of state `s` outgrew: every
    /// stored marking moves to the new layout, and the table is built
    /// again for it.
    fn widen(
        &mut self,
        net: &Net,
        s: usize,
        rise_bits: &[u32],
        limits: Limits,
    ) -> Result<(), ReachError> {
        let new_layout = widened(net, &self.rule, &self.layout, &self.store, s, rise_bits)?;
        // The new markings and table are filled while the old live.
        let fresh = Growth {
            old: 0,
            new: self.store.len() * new_layout.words * 8
                + self.table.capacity() * std::mem::size_of::<Slot>(),
            copied: true,
        };
        if !limits.budget.admits(self.held().bytes(), &[fresh]) {
            return Err(stopped(net, &self.store, Stop::Memory(s), limits));
        }
        self.store = reencoded(&self.store, &self.layout, &new_layout, net.places.len());
        self.layout = new_layout;
        self.rule.pack_deltas(net, &self.layout);
        self.table = Table::for_store(&self.store, self.table.capacity());
        self.widenings += 1;
        Ok(())
    }

    /// Grows what the window's states, successors and edges need before
    /// any is stored, so that the prefetched slots stay valid for the
    /// whole window; `Stop::Memory(s)` if that passes the budget. Hashes
    /// are computed again if the table changed its hash.
    fn make_window_room(&mut self, win: &mut Window, s: usize, budget: Budget) -> Result<(), Stop> {
        let w = self.layout.words;
        let states = win.vanishing.len();
        let (successors, words) = (win.hashes.len(), win.succs.len());
        let cap = grown_capacity(self.table.capacity(), self.store.len() + successors);
        if cap != self.table.capacity()
            || !(self.edges.has_room(successors)
                && has_room(&self.store.words, words)
                && has_room(&self.vanishing, states)
                && self.edge_start.has_room(states))
        {
            let held = self.held();
            let room = (states, successors, words);
            if !(budget.admits(held.bytes(), &[self.table.growth(cap)])
                && held.admits_room(budget, room))
            {
                return Err(Stop::Memory(s));
            }
        }
        if self.table.reserve(&self.store, successors) {
            for (j, h) in win.hashes.iter_mut().enumerate() {
                *h = self.table.hash(&win.succs[j * w..(j + 1) * w]);
            }
        }
        self.edges.make_room(successors);
        make_room(&mut self.store.words, words);
        make_room(&mut self.vanishing, states);
        self.edge_start.make_room(states);
        Ok(())
    }

    /// Probes the window's successors in order, storing the new ones, and
    /// writes its states' edges, vanishing flags and edge offsets. Returns
    /// how many states it expanded, or `Stop::States` at the state whose
    /// successor would pass `max_states`.
    fn store_window(&mut self, win: &Window, s: usize, max_states: usize) -> Result<usize, Stop> {
        let w = self.layout.words;
        for (k, &is_vanishing) in win.vanishing.iter().enumerate() {
            let range = win.firable_start[k]..win.firable_start[k + 1];
            for j in range {
                let succ = &win.succs[j * w..(j + 1) * w];
                let hash = win.hashes[j];
                let Some(id) = self
                    .table
                    .get_or_insert(&mut self.store, succ, hash, max_states)
                else {
                    return Err(Stop::States(s + k));
                };
                self.edges.push(id, win.firable[j]);
            }
            self.vanishing.push(is_vanishing);
            self.edge_start.push(self.edges.len());
        }
        Ok(win.vanishing.len())
    }

    /// The graph, once every state is expanded.
    fn finish(self) -> ReachabilityGraph {
        // What exploration held at its end, when it held the most. Vectors
        // count by length: their spare capacity is address space that was
        // never touched, so never backed by memory.
        let peak_bytes = self.table.bytes()
            + self.store.bytes()
            + self.edges.bytes()
            + self.edge_start.bytes()
            + self.vanishing.len();
        ReachabilityGraph {
            store: self.store,
            vanishing: self.vanishing,
            edge_start: self.edge_start,
            edges: self.edges.finish(),
            peak_bytes,
            widenings: self.widenings,
        }
    }
}

/// The markings of `store`, each field moved from where `from` puts it
/// to where `to` does.
fn reencoded(store: &MarkingStore, from: &Layout, to: &Layout, places: usize) -> MarkingStore {
    let mut new_store = MarkingStore::new(to.clone(), places);
    new_store.words.reserve(store.len() * to.words);
    let moves = from.moves_to(to);
    let mut k = vec![0u64; to.words];
    for i in 0..store.len() {
        let old = store.key(i);
        k.iter_mut().for_each(|w| *w = 0);
        for m in &moves {
            k[m.to_word] |= ((old[m.from_word] >> m.from_shift) & m.mask) << m.to_shift;
        }
        new_store.words.extend_from_slice(&k);
    }
    new_store
}
