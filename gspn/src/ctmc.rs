//! From the reachability graph to the CTMC over tangible markings.
//!
//! Vanishing markings are eliminated. Each one is replaced by the probability
//! distribution over the tangible markings where the immediate firings that
//! start in it end. The vanishing subgraph is split into strongly connected
//! components, which are handled sinks first:
//!
//! - an acyclic vanishing marking mixes the distributions of its successors;
//! - a vanishing loop that can be left is solved exactly, as (I − C)⁻¹·D, where
//!   C holds the probabilities inside the loop and D those of leaving it;
//! - a component that cannot be left at all is a *timeless trap*, an error.
//!
//! The CTMC is kept by *incoming* transitions, the layout Gauss–Seidel reads;
//! self-loops are kept aside because the generator ignores them while the
//! paper's embedded-chain method counts them in the sojourn time.

use faer::linalg::solvers::Solve;
use faer::Mat;
use thiserror::Error;

use crate::graph::tarjan;
use crate::model::{Net, Timing};
use crate::reach::{firing_value, format_marking, MarkingStore, ReachabilityGraph};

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
        for &(i, v, r) in &self.entries {
            visits[v as usize] += pi[i as usize] * r;
        }
        for comp in &self.order {
            if comp.len() > 1 || self.has_self_loop(comp[0]) {
                let k = comp.len();
                let local = |v: u32| comp.iter().position(|&c| c == v);
                // visits_C · (I − C) = inflow_C, solved as (I − C)ᵀ x = inflow.
                let mut a = Mat::<f64>::zeros(k, k);
                let mut b = Mat::<f64>::zeros(k, 1);
                for (r, &v) in comp.iter().enumerate() {
                    a[(r, r)] += 1.0;
                    b[(r, 0)] = visits[v as usize];
                    for &(t, _, p) in self.edges(v) {
                        if t & TANGIBLE_BIT == 0 {
                            if let Some(c) = local(t) {
                                a[(c, r)] -= p;
                            }
                        }
                    }
                }
                let lu = a.partial_piv_lu();
                lu.solve_in_place(b.as_mut());
                for (r, &v) in comp.iter().enumerate() {
                    visits[v as usize] = b[(r, 0)];
                }
                for &v in comp {
                    for &(t, tr, p) in self.edges(v) {
                        x[tr as usize] += visits[v as usize] * p;
                        if t & TANGIBLE_BIT == 0 && local(t).is_none() {
                            visits[t as usize] += visits[v as usize] * p;
                        }
                    }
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
    let places = net.places.len();
    let mut m = vec![0u32; places];

    // Probabilities of the immediate firings out of each vanishing marking.
    let mut flow = VanishingFlow {
        out_ptr: vec![0],
        ..VanishingFlow::default()
    };
    for &s in &vstates {
        rg.store.decode_into(s as usize, &mut m);
        let edges = rg.out(s as usize);
        let total: f64 = edges
            .clone()
            .map(|e| firing_value(net, e.transition as usize, &m))
            .sum();
        for e in edges {
            let p = firing_value(net, e.transition as usize, &m) / total;
            let t = e.target as usize;
            let target = if rg.vanishing[t] {
                vid[t]
            } else {
                tid[t] | TANGIBLE_BIT
            };
            flow.out.push((target, e.transition, p));
        }
        flow.out_ptr.push(flow.out.len());
    }

    let sccs = tarjan(nv as usize, |v, out| {
        out.extend(
            flow.edges(v)
                .iter()
                .filter(|(t, _, _)| t & TANGIBLE_BIT == 0)
                .map(|(t, _, _)| *t),
        )
    });
    let mut dist: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nv as usize];
    for comp in &sccs.members {
        let cyclic = comp.len() > 1 || flow.has_self_loop(comp[0]);
        if !cyclic {
            let v = comp[0];
            let mut d = Vec::new();
            for &(t, _, p) in flow.edges(v) {
                if t & TANGIBLE_BIT != 0 {
                    d.push((t & !TANGIBLE_BIT, p));
                } else {
                    d.extend(dist[t as usize].iter().map(|&(j, q)| (j, p * q)));
                }
            }
            dist[v as usize] = merge(d);
            continue;
        }
        let local = |v: u32| comp.iter().position(|&c| c == v);
        let k = comp.len();
        let mut exits: Vec<Vec<(u32, f64)>> = Vec::with_capacity(k);
        let mut cols: Vec<u32> = Vec::new();
        let mut a = Mat::<f64>::zeros(k, k);
        for (r, &v) in comp.iter().enumerate() {
            a[(r, r)] += 1.0;
            let mut d = Vec::new();
            for &(t, _, p) in flow.edges(v) {
                if t & TANGIBLE_BIT != 0 {
                    d.push((t & !TANGIBLE_BIT, p));
                } else if let Some(c) = local(t) {
                    a[(r, c)] -= p;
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
        if cols.is_empty() {
            let shown: Vec<String> = comp
                .iter()
                .take(5)
                .map(|&v| format_marking(net, &rg.store.get(vstates[v as usize] as usize)))
                .collect();
            return Err(CtmcError::TimelessTrap {
                count: comp.len(),
                shown: shown.join(" "),
            });
        }
        let mut b = Mat::<f64>::zeros(k, cols.len());
        for (r, d) in exits.iter().enumerate() {
            for &(j, p) in d {
                let c = cols.binary_search(&j).unwrap_or(0);
                b[(r, c)] += p;
            }
        }
        let lu = a.partial_piv_lu();
        lu.solve_in_place(b.as_mut());
        for (r, &v) in comp.iter().enumerate() {
            dist[v as usize] = cols
                .iter()
                .enumerate()
                .map(|(c, &j)| (j, b[(r, c)]))
                .filter(|&(_, p)| p > 0.0)
                .collect();
        }
    }
    flow.order = sccs.members.into_iter().rev().collect();

    // The CTMC, by incoming transitions.
    let timed_rate: Vec<Option<f64>> = net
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
    let rate_of = |t: u32, m: &mut Vec<u32>, s: usize, decoded: &mut bool| -> f64 {
        if let Some(r) = timed_rate[t as usize] {
            return r;
        }
        if !*decoded {
            rg.store.decode_into(s, m);
            *decoded = true;
        }
        firing_value(net, t as usize, m)
    };
    let ntu = nt as usize;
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
            let r = rate_of(e.transition, &mut m, s, &mut decoded);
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
    let total = in_ptr[ntu];
    let mut fill = in_ptr.clone();
    let mut in_src = vec![0u32; total];
    let mut in_rate = vec![0.0f64; total];
    let mut put = |j: u32, i: u32, r: f64| {
        let k = fill[j as usize];
        in_src[k] = i;
        in_rate[k] = r;
        fill[j as usize] += 1;
    };
    for s in 0..n {
        if rg.vanishing[s] {
            continue;
        }
        let i = tid[s];
        let mut decoded = false;
        for e in rg.out(s) {
            let r = rate_of(e.transition, &mut m, s, &mut decoded);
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
    let initial = if rg.vanishing[0] {
        dist[0].clone()
    } else {
        vec![(0, 1.0)]
    };
    let reachable = n;
    let graph_edges = rg.edge_count();
    let vanishing = nv as usize;
    let markings = rg.store.select((0..n).filter(|&s| !rg.vanishing[s]));
    drop(rg);
    drop(dist);
    Ok(TangibleChain {
        ctmc: Ctmc {
            in_ptr,
            in_src,
            in_rate,
            exit_rate,
            self_rate,
            initial,
        },
        markings,
        reachable,
        vanishing,
        graph_edges,
        dead,
        flow,
    })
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
