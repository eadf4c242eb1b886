//! The firing rule: which transitions may fire in a marking, and what
//! firing does. This is the net's semantics, shared by exploration
//! ([`crate::reach`]), the CTMC builder ([`crate::ctmc`]), the measures
//! ([`crate::analysis`], [`crate::expr`]) and the token game
//! ([`crate::simulate`]).
//!
//! Every test of the enabling rule, input arcs, inhibitor arcs and place
//! capacities alike, is compiled to one form, `(m[place] >= threshold) ==
//! want` ([`Check`]), so that checking a transition is one flat scan. Only
//! the immediate transitions of the highest enabled priority may fire in a
//! vanishing marking. [`FiringRule`] also carries the packed form of these
//! tests for the current bit layout, which [`crate::reach::enabling`]
//! compiles and uses: one value serves both the explorer and the rest.

use crate::model::{Net, Servers, Timing, MAX_TOKENS};
use crate::reach::enabling::{OneWord, WideTests};

/// A firing would take a place past [`MAX_TOKENS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TokenOverflow {
    /// The place.
    pub place: usize,
}

/// A transition compiled for the exploration loop.
#[derive(Debug, Clone)]
pub(crate) struct Compiled {
    pub(crate) index: u32,
    /// Places whose count rises: `(place, rise)`.
    pub(crate) rises: Vec<(usize, u32)>,
    pub(crate) add: Vec<u64>,
    pub(crate) sub: Vec<u64>,
}

/// One test of the enabling rule: `(m[place] >= threshold) == want`.
///
/// Input arcs, inhibitor arcs and place capacities all reduce to this form,
/// so the hot loop is one flat scan with no per-kind branching.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Check {
    pub(crate) place: u32,
    pub(crate) threshold: u32,
    pub(crate) want: bool,
}

/// The firing rule shared by exploration, the CTMC builder and the token game.
#[derive(Debug, Clone)]
pub struct FiringRule {
    /// Compiled transitions, indexed like [`Net::transitions`].
    pub(crate) compiled: Vec<Compiled>,
    /// The checks of transition `t` are `checks[check_start[t]..check_start[t + 1]]`.
    pub(crate) checks: Vec<Check>,
    pub(crate) check_start: Vec<usize>,
    /// The checks of every transition as whole-word tests for the current
    /// layout: per transition and word (index `t * words + word`),
    /// `[pos, pos_guards, neg, neg_guards]`.
    /// The transition is enabled when, for every word,
    /// `((key | guards) - pos) & pos_guards == pos_guards` (every field at
    /// least its threshold) and `((key | guards) - neg) & neg_guards == 0`
    /// (every field below it).
    pub(crate) swar: Vec<[u64; 4]>,
    /// For one-word layouts: the tests and changes of the immediate
    /// transitions by priority group, highest first, then of the timed
    /// ones, each group in its order in [`Self::immediate_groups`] and
    /// [`Self::timed`].
    pub(crate) one_word: Vec<OneWord>,
    /// Their tests again, for four at a time.
    pub(crate) one_word_wide: WideTests,
    /// Where each immediate group's entries end in `one_word`; the timed
    /// ones follow the last.
    pub(crate) one_word_group_ends: Vec<usize>,
    /// Immediate transitions grouped by priority, highest first.
    pub(crate) immediate_groups: Vec<Vec<u32>>,
    pub(crate) timed: Vec<u32>,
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

    #[inline]
    pub(crate) fn enabled(&self, t: u32, m: &[u32]) -> bool {
        let t = t as usize;
        self.checks[self.check_start[t]..self.check_start[t + 1]]
            .iter()
            .all(|c| (m[c.place as usize] >= c.threshold) == c.want)
    }

    /// The transitions that may fire in `m`, and whether `m` is vanishing.
    /// In a vanishing marking these are the enabled immediates of the highest
    /// enabled priority; otherwise the enabled timed transitions.
    pub fn firable(&self, m: &[u32], out: &mut Vec<u32>) -> bool {
        self.firable_by(|t| self.enabled(t, m), out)
    }

    #[inline]
    pub(crate) fn firable_by(&self, enabled: impl Fn(u32) -> bool, out: &mut Vec<u32>) -> bool {
        out.clear();
        self.append_firable(enabled, out)
    }

    /// Appends the firable transitions to `out`, keeping what is there.
    #[inline(always)]
    pub(crate) fn append_firable(&self, enabled: impl Fn(u32) -> bool, out: &mut Vec<u32>) -> bool {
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

pub(crate) fn net_change(net: &Net, t: usize, places: usize) -> Vec<i64> {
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
