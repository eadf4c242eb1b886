//! From the reachability graph to the CTMC over tangible markings.
//!
//! Vanishing markings are eliminated. Each one is replaced by the probability
//! distribution over the tangible markings where the immediate firings that
//! start in it end. The vanishing subgraph is split into strongly connected
//! components, which are handled sinks first:
//!
//! - an acyclic vanishing marking mixes the distributions of its successors;
//! - a vanishing loop that can be left is solved exactly, as (I − C)⁻¹·D, where
//!   C holds the probabilities inside the loop and D those of leaving it,
//!   by sparse LU (and Gauss–Seidel if that answer is not accurate): a loop
//!   of many thousand markings must not need a dense matrix;
//! - a component that cannot be left at all is a *timeless trap*, an error,
//!   found before anything is solved.
//!
//! The probability of each immediate firing is its weight over the sum of
//! the weights enabled with it, computed on weights divided by the largest
//! of them, so that no sum of valid weights overflows.
//!
//! The CTMC is kept by *incoming* transitions, the layout Gauss–Seidel reads;
//! self-loops are kept aside because the generator ignores them while the
//! paper's embedded-chain method counts them in the sojourn time.

use faer::Mat;
use thiserror::Error;

use crate::firing::{firing_value, format_marking};
use crate::graph::tarjan;
use crate::model::{Net, Timing};
use crate::reach::{MarkingStore, ReachabilityGraph};
use crate::sparse::{System, TRUSTED_RESIDUAL};

/// Why the CTMC could not be built.
#[derive(Debug, Error, PartialEq)]
pub enum CtmcError {
    /// Vanishing markings from which no tangible marking can be reached.
    #[error("timeless trap: {count} vanishing marking(s) fire immediate transitions forever without reaching a tangible marking, e.g. {shown}")]
    TimelessTrap {
        /// Markings in the trap.
        count: usize,
        /// Up to five of them.
        shown: String,
    },
    /// The rates out of a tangible marking add up past the largest float.
    #[error("the rates out of marking {marking} add up to more than 1.8e308; scale the net's rates down")]
    RateOverflow {
        /// The marking.
        marking: String,
    },
    /// A vanishing loop whose exit probabilities neither sparse LU nor
    /// Gauss–Seidel could find accurately.
    #[error("a loop of {count} vanishing markings could not be solved accurately, e.g. {shown}")]
    Unsolvable {
        /// Markings in the loop.
        count: usize,
        /// Up to five of them.
        shown: String,
    },
}

/// Columns of a vanishing loop's exit probabilities solved at once: at
/// most this many entries, 128 MB, whatever the loop's size.
const BLOCK_ENTRIES: usize = 1 << 24;

/// Sweeps of the Gauss–Seidel fallback for a vanishing loop.
const LOOP_SWEEPS: usize = 100_000;

/// Solves `(I − C) X = B` (or `(I − C)ᵀ X = B` when `transpose`), where
/// `C` holds the probabilities `(row, col, p)` of moving inside a
/// vanishing loop that can be left, so that `I − C` is a nonsingular
/// M-matrix. Sparse LU first; a column whose residual is not small is
/// solved again by Gauss–Seidel, which converges on such a matrix.
/// `None` when neither gets an accurate answer.
fn solve_loop(
    k: usize,
    inside: &[(usize, usize, f64)],
    transpose: bool,
    b: &mut Mat<f64>,
) -> Option<()> {
    let at = |r: usize, c: usize| if transpose { (c, r) } else { (r, c) };
    let mut entries: Vec<(usize, usize, f64)> = (0..k).map(|r| (r, r, 1.0)).collect();
    entries.extend(inside.iter().map(|&(r, c, p)| {
        let (r, c) = at(r, c);
        (r, c, -p)
    }));
    let system = System::new(k, entries);
    let rhs = b.clone();
    let lu_ok = system.solve_in_place(b).is_ok();
    // Rows of I − C as (row, [(col, p)]) for Gauss–Seidel: x_r = b_r + Σ p x_c.
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    for col in 0..b.ncols() {
        if lu_ok && system.residual(b, &rhs, col) <= TRUSTED_RESIDUAL {
            continue;
        }
        if rows.is_empty() {
            rows = vec![Vec::new(); k];
            for &(r, c, p) in inside {
                let (r, c) = at(r, c);
                if r == c {
                    // A self-loop: x_r (1 − p) = b_r + ...
                    rows[r].push((usize::MAX, p));
                } else {
                    rows[r].push((c, p));
                }
            }
        }
        let mut x: Vec<f64> = (0..k).map(|r| rhs[(r, col)]).collect();
        let mut converged = false;
        for _ in 0..LOOP_SWEEPS {
            let mut change: f64 = 0.0;
            let mut size: f64 = 0.0;
            for r in 0..k {
                let mut s = rhs[(r, col)];
                let mut stay = 0.0;
                for &(c, p) in &rows[r] {
                    if c == usize::MAX {
                        stay += p;
                    } else {
                        s += p * x[c];
                    }
                }
                let new = s / (1.0 - stay);
                change = change.max((new - x[r]).abs());
                size = size.max(new.abs());
                x[r] = new;
            }
            if !change.is_finite() {
                break;
            }
            if change <= 1e-15 * size.max(f64::MIN_POSITIVE) {
                converged = true;
                break;
            }
        }
        if !converged {
            return None;
        }
        for r in 0..k {
            b[(r, col)] = x[r];
        }
    }
    Some(())
}

/// A continuous-time Markov chain, stored by incoming transitions.
#[derive(Debug, Clone, Default)]
pub struct Ctmc {
    /// Incoming transitions of state `j` are at `in_ptr[j]..in_ptr[j + 1]`.
    pub in_ptr: Vec<usize>,
    /// Source state of each incoming transition.
    pub in_src: Vec<u32>,
    /// Rate of each incoming transition.
    pub in_rate: Vec<f64>,
    /// Total rate of leaving each state (self-loops excluded).
    pub exit_rate: Vec<f64>,
    /// Rate of self-loops of each state.
    pub self_rate: Vec<f64>,
    /// Initial distribution, sparse.
    pub initial: Vec<(u32, f64)>,
}

impl Ctmc {
    /// Number of states.
    pub fn len(&self) -> usize {
        self.exit_rate.len()
    }

    /// True without states.
    pub fn is_empty(&self) -> bool {
        self.exit_rate.is_empty()
    }

    /// Number of stored transitions (self-loops excluded).
    pub fn transitions(&self) -> usize {
        self.in_src.len()
    }

    /// Builds a chain from `(source, target, rate)` triples; self-loops go aside.
    pub fn from_triples(n: usize, triples: &[(u32, u32, f64)], initial: Vec<(u32, f64)>) -> Self {
        let mut count = vec![0usize; n + 1];
        let mut exit_rate = vec![0.0; n];
        let mut self_rate = vec![0.0; n];
        for &(i, j, r) in triples {
            if i == j {
                self_rate[i as usize] += r;
            } else {
                count[j as usize + 1] += 1;
                exit_rate[i as usize] += r;
            }
        }
        for k in 0..n {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut in_src = vec![0u32; count[n]];
        let mut in_rate = vec![0.0; count[n]];
        for &(i, j, r) in triples {
            if i != j {
                let k = fill[j as usize];
                in_src[k] = i;
                in_rate[k] = r;
                fill[j as usize] += 1;
            }
        }
        Self {
            in_ptr: count,
            in_src,
            in_rate,
            exit_rate,
            self_rate,
            initial,
        }
    }

    /// The sub-chain on `states`, renumbered in that order. Transitions that
    /// leave the subset are dropped, so use it on closed classes.
    pub fn restrict(&self, states: &[u32]) -> Self {
        let mut local = vec![u32::MAX; self.len()];
        for (k, &s) in states.iter().enumerate() {
            local[s as usize] = k as u32;
        }
        let mut triples = Vec::new();
        for (k, &j) in states.iter().enumerate() {
            let j = j as usize;
            for e in self.in_ptr[j]..self.in_ptr[j + 1] {
                let i = local[self.in_src[e] as usize];
                if i != u32::MAX {
                    triples.push((i, k as u32, self.in_rate[e]));
                }
            }
            if self.self_rate[j] > 0.0 {
                triples.push((k as u32, k as u32, self.self_rate[j]));
            }
        }
        let n = states.len();
        Self::from_triples(n, &triples, vec![(0, 1.0)])
    }
}

/// How immediate firings flow through the vanishing markings, kept in compact
/// form so that throughputs of immediate transitions can be computed once the
/// steady state is known.
#[derive(Debug, Clone, Default)]
pub struct VanishingFlow {
    /// Tangible → vanishing transitions: `(tangible, vanishing, rate)`.
    entries: Vec<(u32, u32, f64)>,
    /// Outgoing edges of vanishing `v`: `out[out_ptr[v]..out_ptr[v + 1]]`.
    out_ptr: Vec<usize>,
    /// `(target, transition, probability)`; targets with [`TANGIBLE_BIT`] set
    /// are tangible.
    out: Vec<(u32, u32, f64)>,
    /// Vanishing components, sources first.
    order: Vec<Vec<u32>>,
}

const TANGIBLE_BIT: u32 = 1 << 31;

impl VanishingFlow {
    /// Firings per unit time of each immediate transition, given the steady
    /// state `pi` over tangible markings (indexed by transition).
    pub fn immediate_throughput(&self, pi: &[f64], transitions: usize) -> Vec<f64> {
        let mut x = vec![0.0; transitions];
        let nv = self.out_ptr.len().saturating_sub(1);
        if nv == 0 {
            return x;
        }
        let mut visits = vec![0.0; nv];
        let mut local = vec![u32::MAX; nv];
        for &(i, v, r) in &self.entries {
            visits[v as usize] += pi[i as usize] * r;
        }
        for comp in &self.order {
            if comp.len() > 1 || self.has_self_loop(comp[0]) {
                let k = comp.len();
                for (r, &v) in comp.iter().enumerate() {
                    local[v as usize] = r as u32;
                }
                let inside_of = |t: u32| {
                    (t & TANGIBLE_BIT == 0 && local[t as usize] != u32::MAX)
                        .then(|| local[t as usize] as usize)
                };
                // visits_C · (I − C) = inflow_C, solved as (I − C)ᵀ x = inflow.
                let mut inside = Vec::new();
                let mut b = Mat::<f64>::zeros(k, 1);
                for (r, &v) in comp.iter().enumerate() {
                    b[(r, 0)] = visits[v as usize];
                    for &(t, _, p) in self.edges(v) {
                        if let Some(c) = inside_of(t) {
                            inside.push((r, c, p));
                        }
                    }
                }
                if solve_loop(k, &inside, true, &mut b).is_none() {
                    // Left as NaN, which the measures report, rather than a
                    // wrong number; build() solved this loop once already.
                    b.fill(f64::NAN);
                }
                for (r, &v) in comp.iter().enumerate() {
                    visits[v as usize] = b[(r, 0)];
                }
                for &v in comp {
                    for &(t, tr, p) in self.edges(v) {
                        x[tr as usize] += visits[v as usize] * p;
                        if t & TANGIBLE_BIT == 0 && inside_of(t).is_none() {
                            visits[t as usize] += visits[v as usize] * p;
                        }
                    }
                }
                for &v in comp {
                    local[v as usize] = u32::MAX;
                }
            } else {
                let v = comp[0];
                for &(t, tr, p) in self.edges(v) {
                    x[tr as usize] += visits[v as usize] * p;
                    if t & TANGIBLE_BIT == 0 {
                        visits[t as usize] += visits[v as usize] * p;
                    }
                }
            }
        }
        x
    }

    fn edges(&self, v: u32) -> &[(u32, u32, f64)] {
        &self.out[self.out_ptr[v as usize]..self.out_ptr[v as usize + 1]]
    }

    fn has_self_loop(&self, v: u32) -> bool {
        self.edges(v).iter().any(|&(t, _, _)| t == v)
    }
}

/// The tangible chain and what is left of the reachability graph.
#[derive(Debug, Clone)]
pub struct TangibleChain {
    /// The CTMC over tangible markings.
    pub ctmc: Ctmc,
    /// The tangible markings, indexed like the CTMC's states.
    pub markings: MarkingStore,
    /// Markings explored, tangible and vanishing.
    pub reachable: usize,
    /// Vanishing markings eliminated.
    pub vanishing: usize,
    /// Edges of the reachability graph.
    pub graph_edges: usize,
    /// Tangible states with no enabled transition.
    pub dead: Vec<u32>,
    /// For throughputs of immediate transitions.
    pub flow: VanishingFlow,
}

/// Eliminates the vanishing markings. The reachability graph is consumed so
/// that the memory of the vanishing markings is freed.
pub fn build(net: &Net, rg: ReachabilityGraph) -> Result<TangibleChain, CtmcError> {
    let n = rg.len();
    let ids = StateIds::new(&rg);
    let mut flow = immediate_flow(net, &rg, &ids);
    let dist = eliminate_vanishing(net, &rg, &ids, &mut flow)?;
    let (ctmc, dead) = tangible_ctmc(net, &rg, &ids, &dist, &mut flow)?;
    let reachable = n;
    let graph_edges = rg.edge_count();
    let vanishing = ids.vstates.len();
    let markings = rg.store.select((0..n).filter(|&s| !rg.vanishing[s]));
    drop(rg);
    drop(dist);
    Ok(TangibleChain {
        ctmc,
        markings,
        reachable,
        vanishing,
        graph_edges,
        dead,
        flow,
    })
}

/// The reachability graph's states numbered apart: tangible ones as the
/// CTMC's states, vanishing ones as the flow's, each in graph order.
struct StateIds {
    /// The tangible number of each state, `u32::MAX` for a vanishing one.
    tid: Vec<u32>,
    /// The vanishing number of each state, `u32::MAX` for a tangible one.
    vid: Vec<u32>,
    /// Tangible states.
    tangible: usize,
    /// The graph state of each vanishing number.
    vstates: Vec<u32>,
}

impl StateIds {
    fn new(rg: &ReachabilityGraph) -> Self {
        let n = rg.len();
        let mut tid = vec![u32::MAX; n];
        let mut vid = vec![u32::MAX; n];
        let (mut nt, mut nv) = (0u32, 0u32);
        for s in 0..n {
            if rg.vanishing[s] {
                vid[s] = nv;
                nv += 1;
            } else {
                tid[s] = nt;
                nt += 1;
            }
        }
        let vstates: Vec<u32> = (0..n as u32)
            .filter(|&s| rg.vanishing[s as usize])
            .collect();
        Self {
            tid,
            vid,
            tangible: nt as usize,
            vstates,
        }
    }
}

/// The probabilities of the immediate firings out of each vanishing
/// marking, as weights over the sum of those enabled with them; the flow's
/// entries and order are filled later.
fn immediate_flow(net: &Net, rg: &ReachabilityGraph, ids: &StateIds) -> VanishingFlow {
    let mut m = vec![0u32; net.places.len()];
    let mut flow = VanishingFlow {
        out_ptr: vec![0],
        ..VanishingFlow::default()
    };
    for &s in &ids.vstates {
        rg.store.decode_into(s as usize, &mut m);
        let edges = rg.out(s as usize);
        // Weights over the largest, so that their sum cannot overflow.
        let largest = edges
            .clone()
            .map(|e| firing_value(net, e.transition as usize, &m))
            .fold(0.0, f64::max);
        let total: f64 = edges
            .clone()
            .map(|e| firing_value(net, e.transition as usize, &m) / largest)
            .sum();
        for e in edges {
            let p = firing_value(net, e.transition as usize, &m) / largest / total;
            let t = e.target as usize;
            let target = if rg.vanishing[t] {
                ids.vid[t]
            } else {
                ids.tid[t] | TANGIBLE_BIT
            };
            flow.out.push((target, e.transition, p));
        }
        flow.out_ptr.push(flow.out.len());
    }
    flow
}

/// The distribution over tangible markings where the immediate firings
/// from each vanishing marking end, by vanishing number: its components,
/// sinks first, mix their successors' distributions, or are solved as a
/// loop. Sets the flow's order, sources first.
fn eliminate_vanishing(
    net: &Net,
    rg: &ReachabilityGraph,
    ids: &StateIds,
    flow: &mut VanishingFlow,
) -> Result<Vec<Vec<(u32, f64)>>, CtmcError> {
    let nv = ids.vstates.len();
    let sccs = tarjan(nv, |v, out| {
        out.extend(
            flow.edges(v)
                .iter()
                .filter(|(t, _, _)| t & TANGIBLE_BIT == 0)
                .map(|(t, _, _)| *t),
        )
    });
    let mut dist: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nv];
    // Each vanishing marking's index in the loop being solved.
    let mut local = vec![u32::MAX; nv];
    for comp in &sccs.members {
        let cyclic = comp.len() > 1 || flow.has_self_loop(comp[0]);
        if !cyclic {
            let v = comp[0];
            dist[v as usize] = acyclic_distribution(flow, v, &dist);
            continue;
        }
        let shown = || -> String {
            let shown: Vec<String> = comp
                .iter()
                .take(5)
                .map(|&v| format_marking(net, &rg.store.get(ids.vstates[v as usize] as usize)))
                .collect();
            shown.join(" ")
        };
        for (r, &v) in comp.iter().enumerate() {
            local[v as usize] = r as u32;
        }
        let solved = solve_vanishing_loop(flow, comp, &local, &dist, shown)?;
        for (&v, d) in comp.iter().zip(solved) {
            dist[v as usize] = d;
            local[v as usize] = u32::MAX;
        }
    }
    flow.order = sccs.members.into_iter().rev().collect();
    Ok(dist)
}

/// The distribution of a vanishing marking `v` outside any loop: its
/// firings' probabilities, each times its target's distribution.
fn acyclic_distribution(flow: &VanishingFlow, v: u32, dist: &[Vec<(u32, f64)>]) -> Vec<(u32, f64)> {
    let mut d = Vec::new();
    for &(t, _, p) in flow.edges(v) {
        if t & TANGIBLE_BIT != 0 {
            d.push((t & !TANGIBLE_BIT, p));
        } else {
            d.extend(dist[t as usize].iter().map(|&(j, q)| (j, p * q)));
        }
    }
    merge(d)
}

/// The distributions of the markings of a vanishing loop `comp`, in its
/// order, where `local` gives each member's index in it and `dist` those
/// of the markings it leaves to. A loop that cannot be left is a timeless
/// trap; `shown` names some of its markings for an error.
fn solve_vanishing_loop(
    flow: &VanishingFlow,
    comp: &[u32],
    local: &[u32],
    dist: &[Vec<(u32, f64)>],
    shown: impl Fn() -> String,
) -> Result<Vec<Vec<(u32, f64)>>, CtmcError> {
    let k = comp.len();
    let inside_of = |t: u32| {
        (t & TANGIBLE_BIT == 0 && local[t as usize] != u32::MAX).then(|| local[t as usize] as usize)
    };
    // A loop that cannot be left is a trap, whatever its size: found
    // before anything is allocated for solving it.
    let leaves = comp.iter().any(|&v| {
        flow.edges(v)
            .iter()
            .any(|&(t, _, _)| inside_of(t).is_none())
    });
    if !leaves {
        return Err(CtmcError::TimelessTrap {
            count: comp.len(),
            shown: shown(),
        });
    }
    let mut exits: Vec<Vec<(u32, f64)>> = Vec::with_capacity(k);
    let mut cols: Vec<u32> = Vec::new();
    let mut inside = Vec::new();
    for (r, &v) in comp.iter().enumerate() {
        let mut d = Vec::new();
        for &(t, _, p) in flow.edges(v) {
            if t & TANGIBLE_BIT != 0 {
                d.push((t & !TANGIBLE_BIT, p));
            } else if let Some(c) = inside_of(t) {
                inside.push((r, c, p));
            } else {
                d.extend(dist[t as usize].iter().map(|&(j, q)| (j, p * q)));
            }
        }
        let d = merge(d);
        cols.extend(d.iter().map(|x| x.0));
        exits.push(d);
    }
    cols.sort_unstable();
    cols.dedup();
    solve_exits(k, &inside, &exits, &cols).ok_or_else(|| CtmcError::Unsolvable {
        count: k,
        shown: shown(),
    })
}

/// Solves a vanishing loop of `k` markings, with `inside` the
/// probabilities of moving within it, for the distributions over the
/// tangible markings `cols` that `exits` leaves it to directly: a block of
/// columns at a time, so that no block passes [`BLOCK_ENTRIES`]. `None`
/// when a block cannot be solved accurately.
fn solve_exits(
    k: usize,
    inside: &[(usize, usize, f64)],
    exits: &[Vec<(u32, f64)>],
    cols: &[u32],
) -> Option<Vec<Vec<(u32, f64)>>> {
    let block = (BLOCK_ENTRIES / k).clamp(1, cols.len().max(1));
    let mut solved: Vec<Vec<(u32, f64)>> = vec![Vec::new(); k];
    for first in (0..cols.len()).step_by(block) {
        let width = block.min(cols.len() - first);
        let mut b = Mat::<f64>::zeros(k, width);
        for (r, d) in exits.iter().enumerate() {
            for &(j, p) in d {
                if let Ok(c) = cols[first..first + width].binary_search(&j) {
                    b[(r, c)] += p;
                }
            }
        }
        solve_loop(k, inside, false, &mut b)?;
        for (r, out) in solved.iter_mut().enumerate() {
            out.extend(
                (0..width)
                    .map(|c| (cols[first + c], b[(r, c)]))
                    .filter(|&(_, p)| p > 0.0),
            );
        }
    }
    Some(solved)
}

/// The rates of the timed transitions out of tangible markings.
struct Rates<'a> {
    net: &'a Net,
    store: &'a MarkingStore,
    /// The constant rate of each single-server timed transition.
    timed: Vec<Option<f64>>,
}

impl<'a> Rates<'a> {
    fn new(net: &'a Net, store: &'a MarkingStore) -> Self {
        let timed = net
            .transitions
            .iter()
            .map(|t| match t.timing {
                Timing::Timed {
                    rate,
                    servers: crate::model::Servers::Single,
                } => Some(rate),
                _ => None,
            })
            .collect();
        Self { net, store, timed }
    }

    /// The rate of `t` in state `s`: constant, or from its marking `m`,
    /// which is decoded once per state (`decoded` says whether it was).
    #[inline]
    fn of(&self, t: u32, s: usize, m: &mut [u32], decoded: &mut bool) -> f64 {
        if let Some(r) = self.timed[t as usize] {
            return r;
        }
        if !*decoded {
            self.store.decode_into(s, m);
            *decoded = true;
        }
        firing_value(self.net, t as usize, m)
    }
}

/// The CTMC over tangible markings, by incoming transitions, with a
/// firing into a vanishing marking spread over its distribution `dist`;
/// and the tangible states with no enabled transition. Records the flow's
/// entries into vanishing markings.
fn tangible_ctmc(
    net: &Net,
    rg: &ReachabilityGraph,
    ids: &StateIds,
    dist: &[Vec<(u32, f64)>],
    flow: &mut VanishingFlow,
) -> Result<(Ctmc, Vec<u32>), CtmcError> {
    let (n, ntu) = (rg.len(), ids.tangible);
    let (tid, vid) = (&ids.tid, &ids.vid);
    let rates = Rates::new(net, &rg.store);
    let mut m = vec![0u32; net.places.len()];
    // First pass: the exit and self-loop rates, and how many transitions
    // come into each state.
    let mut in_ptr = vec![0usize; ntu + 1];
    let mut exit_rate = vec![0.0; ntu];
    let mut self_rate = vec![0.0; ntu];
    let mut dead = Vec::new();
    for s in 0..n {
        if rg.vanishing[s] {
            continue;
        }
        let i = tid[s];
        let edges = rg.out(s);
        if edges.len() == 0 {
            dead.push(i);
        }
        let mut decoded = false;
        for e in edges {
            let r = rates.of(e.transition, s, &mut m, &mut decoded);
            let t = e.target as usize;
            if rg.vanishing[t] {
                flow.entries.push((i, vid[t], r));
                for &(j, p) in &dist[vid[t] as usize] {
                    if j == i {
                        self_rate[i as usize] += r * p;
                    } else {
                        in_ptr[j as usize + 1] += 1;
                        exit_rate[i as usize] += r * p;
                    }
                }
            } else if tid[t] == i {
                self_rate[i as usize] += r;
            } else {
                in_ptr[tid[t] as usize + 1] += 1;
                exit_rate[i as usize] += r;
            }
        }
    }
    for k in 0..ntu {
        in_ptr[k + 1] += in_ptr[k];
    }
    let (in_src, in_rate) = incoming(rg, ids, dist, &rates, &mut m, &in_ptr);
    if let Some(i) = (0..ntu).position(|i| !(exit_rate[i] + self_rate[i]).is_finite()) {
        let s = (0..n).filter(|&s| !rg.vanishing[s]).nth(i).unwrap_or(0);
        return Err(CtmcError::RateOverflow {
            marking: format_marking(net, &rg.store.get(s)),
        });
    }
    let initial = if rg.vanishing[0] {
        dist[0].clone()
    } else {
        vec![(0, 1.0)]
    };
    let ctmc = Ctmc {
        in_ptr,
        in_src,
        in_rate,
        exit_rate,
        self_rate,
        initial,
    };
    Ok((ctmc, dead))
}

/// Second pass of [`tangible_ctmc`]: the source and rate of each
/// transition into each tangible state, at the offsets `in_ptr`.
fn incoming(
    rg: &ReachabilityGraph,
    ids: &StateIds,
    dist: &[Vec<(u32, f64)>],
    rates: &Rates<'_>,
    m: &mut [u32],
    in_ptr: &[usize],
) -> (Vec<u32>, Vec<f64>) {
    let (tid, vid) = (&ids.tid, &ids.vid);
    let total = in_ptr[ids.tangible];
    let mut fill = in_ptr.to_vec();
    let mut in_src = vec![0u32; total];
    let mut in_rate = vec![0.0f64; total];
    let mut put = |j: u32, i: u32, r: f64| {
        let k = fill[j as usize];
        in_src[k] = i;
        in_rate[k] = r;
        fill[j as usize] += 1;
    };
    for s in 0..rg.len() {
        if rg.vanishing[s] {
            continue;
        }
        let i = tid[s];
        let mut decoded = false;
        for e in rg.out(s) {
            let r = rates.of(e.transition, s, m, &mut decoded);
            let t = e.target as usize;
            if rg.vanishing[t] {
                for &(j, p) in &dist[vid[t] as usize] {
                    if j != i {
                        put(j, i, r * p);
                    }
                }
            } else if tid[t] != i {
                put(tid[t], i, r);
            }
        }
    }
    (in_src, in_rate)
}

fn merge(mut d: Vec<(u32, f64)>) -> Vec<(u32, f64)> {
    d.sort_unstable_by_key(|x| x.0);
    let mut out: Vec<(u32, f64)> = Vec::with_capacity(d.len());
    for (j, p) in d {
        match out.last_mut() {
            Some(last) if last.0 == j => last.1 += p,
            _ => out.push((j, p)),
        }
    }
    out
}
