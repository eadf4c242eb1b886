//! The hot loop: the one-word fast path of exploration.
//!
//! Successors are computed on the packed form: firing a transition adds a
//! precomputed per-word delta, so the loop never re-encodes a marking.
//! States are numbered in discovery order, which is the breadth-first
//! queue itself. The loop expands states in batches of 64 successors,
//! prefetching each one's slot, then probes them in order; a successor's
//! hash is its parent's plus a per-transition constant (Fibonacci hashing
//! is linear), finished by a byte swap and an xor-shift; and where the
//! processor has them, BMI2 gathers a marking's fields
//! ([`super::compact`]) and AVX2 makes the enabling tests four at a time
//! ([`super::enabling`]). Kanban N=4 explores in about 85 bytes per
//! marking, N=5 in about 78. On the 2-core VM this was measured on
//! (`bench gspn --large --repeat 5`, in the same run as Storm), Kanban N=3
//! and N=4 explore at 7.0 and 6.0 M markings per second, FMS-9 at 8.1, and
//! N=5 at 7.2 per second of user CPU time.
//!
//! The loop keeps few live values, so that they stay in registers: growth
//! and the memory budget are checked only on the cold paths where an
//! array or the table is about to grow, and growing the table, with the
//! switch to the strong hash it may bring, is a function of its own.

use super::budget::Budget;
use super::compact::{Coding, CompactTable, Probe};
use super::edges::{EdgeBuf, EdgeOffsets};
use super::enabling::{for_each_enabled, OneWord};
use super::explore::{admits_table, GraphOut, Held, Limits, Stop};
use super::growth::{has_room, make_room};
use super::store::MarkingStore;
use super::table::grown_capacity;
use crate::firing::FiringRule;

/// Successors the one-word fast path computes before it probes them: the
/// states expanded in one batch are those whose successors reach this
/// many. Each successor's slot is prefetched when it is computed, so the
/// first probe of a batch waits on the oldest prefetch and the rest follow
/// it in the shadow of the others. 64 explores Kanban N=4 and N=5 4 to 8%
/// faster than a ring of 32 that probes one successor per successor
/// computed (medians of 6 alternating runs); 128 is no faster again.
pub(super) const BATCH: usize = 64;

/// How a run of the one-word fast path ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Run {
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

/// Expands the states of a one-word store from `s` on, breadth first.
///
/// Work goes in batches of about [`BATCH`] successors, in two tight
/// loops: the first expands states and prefetches the table slot of each
/// successor, the second probes the slots in the order the successors were
/// computed and writes the edges. So the cache misses of a batch overlap,
/// and each loop keeps its few live values in registers, where one loop
/// doing both spilled them. States and edges are numbered exactly as
/// expanding one state at a time would: a batch's new states are stored
/// before the next batch expands any of them. A successor the table must
/// grow for, or that passes `max_states`, goes to a cold path of its own
/// ([`insert_after_growth`]), so that the probe loop holds only the
/// probe, the insertion and the edge.
///
/// Inlined into the explorer's window loop, once for each hash. Before
/// the explorer was split into steps, the compiler inlined it there of
/// its own accord; called as a function of its own it took 435 M
/// instructions on Kanban N=4 instead of 400 M (cachegrind, the
/// `explore_rate` example), its live values no longer all in registers.
#[inline(always)]
pub(super) fn expand_one_word<E: EdgeBuf, const STRONG: bool>(
    rule: &FiringRule,
    guards: u64,
    store: &mut MarkingStore,
    table: &mut CompactTable,
    s: usize,
    graph: GraphOut<'_, E>,
    limits: Limits,
) -> Result<Run, Stop> {
    let budget = limits.budget;
    let GraphOut {
        vanishing,
        edge_start,
        edges,
    } = graph;
    let coding = table.coding().clone();
    // (marking, hash, transition) of each successor in the batch; a batch
    // stops at the first state that takes it to `BATCH` or past.
    let mut batch = vec![(0u64, 0u64, 0u32); BATCH + rule.one_word.len()];
    // Edges written so far by this call.
    let mut done = 0usize;
    let first_edge = edges.len();
    let mut next = s;
    loop {
        let mut len = 0usize;
        let mut overflow = None;
        while len < BATCH && next < store.words.len() {
            let cur = store.words[next];
            let mark = len;
            let successors =
                successors_of::<STRONG>(rule, guards, &coding, table, cur, &mut batch, &mut len);
            let Some(is_vanishing) = successors else {
                // Leave this state to the general path, which widens the
                // layout; probe the successors of the states before it.
                len = mark;
                overflow = Some(next);
                break;
            };
            vanishing.push(is_vanishing);
            edge_start.push(first_edge + done + len);
            next += 1;
            // Room already, or made within the budget.
            let room = (has_room(vanishing, 1) && edge_start.has_room(1))
                || room_for_state(budget, table, store, vanishing, edge_start, edges);
            if !room {
                return Err(Stop::Memory(next - 1));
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
        let graph = GraphOut {
            vanishing: &mut *vanishing,
            edge_start: &mut *edge_start,
            edges: &mut *edges,
        };
        probe_batch(&mut batch[..len], store, table, graph, limits)?;
        // After a switch to the strong hash, expansion goes on with the
        // loop compiled for it.
        if table.coding().is_strong() != STRONG && next < store.words.len() && overflow.is_none() {
            return Ok(Run::Rehashed(next));
        }
        done += len;
        if overflow.is_some() || next >= store.words.len() {
            return Ok(overflow.map_or(Run::Done, Run::Overflow));
        }
    }
}

/// Makes room for one more state's vanishing flag and edge offset, if the
/// memory budget admits it.
#[cold]
#[inline(never)]
fn room_for_state<E: EdgeBuf>(
    budget: Budget,
    table: &CompactTable,
    store: &MarkingStore,
    vanishing: &mut Vec<bool>,
    edge_start: &mut EdgeOffsets,
    edges: &E,
) -> bool {
    let held = Held {
        table: table.bytes(),
        store,
        vanishing,
        edge_start,
        edges,
    };
    if !held.admits_room(budget, (1, 0, 0)) {
        return false;
    }
    make_room(vanishing, 1);
    edge_start.make_room(1);
    true
}

/// The first loop's step: puts the successors of the one-word marking
/// `cur` in `batch` from `*len` on, each with its hash and its table slot
/// prefetched, and says whether `cur` is vanishing; `None` if a successor
/// outgrows a field (a guard bit is set), leaving `*len` past the
/// successors pushed before it.
#[inline(always)]
fn successors_of<const STRONG: bool>(
    rule: &FiringRule,
    guards: u64,
    coding: &Coding,
    table: &CompactTable,
    cur: u64,
    batch: &mut [(u64, u64, u32)],
    len: &mut usize,
) -> Option<bool> {
    let (one, wide) = (&rule.one_word, &rule.one_word_wide);
    let linear = coding.linear(coding.code(cur));
    let x = cur | guards;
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
        batch[*len] = (key, hash, o.transition);
        *len += 1;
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
    (!over).then_some(is_vanishing)
}

/// The second loop: probes the table for each successor of `probes`, in
/// order, storing the new ones, and writes the edges.
#[inline(always)]
fn probe_batch<E: EdgeBuf>(
    mut probes: &mut [(u64, u64, u32)],
    store: &mut MarkingStore,
    table: &mut CompactTable,
    graph: GraphOut<'_, E>,
    limits: Limits,
) -> Result<(), Stop> {
    let GraphOut {
        vanishing,
        edge_start,
        edges,
    } = graph;
    while let [(key, hash, transition), rest @ ..] = probes {
        let (key, transition) = (*key, *transition);
        let id = match table.probe(*hash) {
            Probe::Found(id) => id,
            // One word per marking: the store's length needs no division.
            Probe::Vacant(at)
                if store.words.len() < limits.max_states
                    && !table.needs_room(store.words.len() + 1) =>
            {
                let id = store.words.len() as u32;
                table.insert(at, id);
                store.words.push(key);
                id
            }
            _ => insert_after_growth(
                key,
                *hash,
                rest,
                Stored {
                    store,
                    table,
                    vanishing,
                    edge_start,
                    edges,
                },
                limits,
            )?,
        };
        edges.push(id, transition);
        probes = rest;
    }
    Ok(())
}

/// What the hot loop stores into, for its cold paths.
struct Stored<'a, E> {
    store: &'a mut MarkingStore,
    table: &'a mut CompactTable,
    vanishing: &'a Vec<bool>,
    edge_start: &'a EdgeOffsets,
    edges: &'a E,
}

/// The hot loop's cold path: the successor `key`, whose hash is `hash`,
/// is new, but `max_states` is reached, or the table must grow before it
/// can be stored (its load, or a run too long for the displacement
/// bits). Probes again after each growth, since growing moves every slot;
/// the `rest` of the batch only loses its prefetches, or its hashes too
/// when the table switched to the strong one ([`CompactTable::grown`]),
/// and those are computed again here.
#[cold]
#[inline(never)]
fn insert_after_growth<E: EdgeBuf>(
    key: u64,
    mut hash: u64,
    rest: &mut [(u64, u64, u32)],
    at: Stored<'_, E>,
    limits: Limits,
) -> Result<u32, Stop> {
    let Stored {
        store,
        table,
        vanishing,
        edge_start,
        edges,
    } = at;
    let Limits { max_states, budget } = limits;
    // The edge being written: edges are written in order.
    let edge = edges.len();
    let was_strong = table.coding().is_strong();
    let id = loop {
        match table.probe(hash) {
            Probe::Found(id) => break id,
            Probe::Vacant(_) if store.words.len() >= max_states => {
                // The state whose edge this is.
                return Err(Stop::States(edge_start.state_of_edge(edge)));
            }
            Probe::Vacant(_) if table.needs_room(store.words.len() + 1) => {
                let cap = grown_capacity(table.capacity(), store.words.len() + 1);
                if !admits_table(budget, table, cap, store, vanishing, edge_start, edges) {
                    return Err(Stop::Memory(edge_start.state_of_edge(edge)));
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
                    return Err(Stop::Memory(edge_start.state_of_edge(edge)));
                }
                *table = table.grown(cap);
            }
        }
        if table.coding().is_strong() != was_strong {
            let c = table.coding();
            hash = c.hash(c.code(key));
        }
    };
    if table.coding().is_strong() != was_strong {
        let c = table.coding();
        for (key, hash, _) in rest {
            *hash = c.hash(c.code(*key));
        }
    }
    Ok(id)
}
