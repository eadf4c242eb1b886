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
pub(super) fn explore_into<E: EdgeBuf>(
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
    let (widths, rise_bits) = initial_widths(net, &rule, sizing);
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
