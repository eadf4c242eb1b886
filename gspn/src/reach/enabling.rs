//! Enabling tests on packed markings: whole-word tests, the one-word
//! table of the fast path, and AVX2 four tests at a time.
//!
//! Input arcs, inhibitor arcs and capacities all reduce to "this field at
//! least k" or "this field below k" ([`crate::firing`]). With a guard bit
//! set above every field, subtracting packed thresholds from the whole
//! word leaves a field's guard set exactly when the field is at least its
//! threshold, with no borrow into the next field: a transition's tests are
//! two subtractions and two masks per word, whatever its arcs. On
//! one-word layouts each transition's tests, delta and hash delta sit in
//! one cache line ([`OneWord`]), and where the processor has AVX2 the
//! tests are made four at a time; the enabled set is computed as a bit set
//! first, because which transitions are enabled changes from one marking
//! to the next and branches on it would be mispredicted.

use super::compact;
use super::store::Layout;
use crate::firing::{net_change, FiringRule};
use crate::model::Net;

/// Everything the one-word fast path needs about a transition, in one
/// cache line: the whole-word enabling tests, the packed change, and the
/// change to the compact table's hash.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct OneWord {
    pub(crate) pos: u64,
    pub(crate) pos_guards: u64,
    pub(crate) neg: u64,
    pub(crate) neg_guards: u64,
    /// The packed change, wrapping: adding it subtracts the falls and adds
    /// the rises, and no field borrows from its neighbour, since an enabled
    /// transition never takes a field below zero.
    pub(crate) delta: u64,
    /// The change to the linear part of the marking's hash in the compact
    /// table ([`compact::Coding::delta`]); 0 when the layout has no coding.
    pub(crate) hash_delta: u64,
    pub(crate) transition: u32,
}

impl OneWord {
    /// Enabled in a marking whose guards are set (`x = key | guards`).
    /// Both tests are always made, so that this compiles without branches.
    #[inline(always)]
    pub(crate) fn enabled(&self, x: u64) -> bool {
        ((x.wrapping_sub(self.pos) & self.pos_guards) == self.pos_guards)
            & ((x.wrapping_sub(self.neg) & self.neg_guards) == 0)
    }
}

/// The enabling tests of [`OneWord`]s again, one array per operand, for
/// processors with AVX2, which make four tests at a time of them
/// ([`enabled_avx2`]); empty elsewhere.
#[derive(Debug, Clone, Default)]
pub(crate) struct WideTests {
    pub(crate) pos: Vec<u64>,
    pub(crate) pos_guards: Vec<u64>,
    pub(crate) neg: Vec<u64>,
    pub(crate) neg_guards: Vec<u64>,
}

impl WideTests {
    /// The tests of `one`, where the processor has AVX2.
    pub(crate) fn of(one: &[OneWord]) -> Self {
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
pub(crate) const WIDE_RUN: usize = 8;

/// Whether the processor has AVX2.
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// The tests `from..to` (at most 64) of `wide` that pass in `x`, as a bit
/// set, when the processor makes four at a time and the run is long
/// enough to be worth it.
#[inline(always)]
pub(crate) fn enabled_wide(wide: &WideTests, from: usize, to: usize, x: u64) -> Option<u64> {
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
pub(crate) unsafe fn enabled_avx2(wide: &WideTests, from: usize, to: usize, x: u64) -> u64 {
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
pub(crate) fn for_each_enabled(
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

/// The packed form of the firing rule, for the layout exploration uses.
impl FiringRule {
    /// Compiles the rule's changes and tests for `layout`: per-word deltas,
    /// whole-word tests, and on one-word layouts the [`OneWord`] table and
    /// its AVX2 copy. Called again whenever a field widens.
    pub(crate) fn pack_deltas(&mut self, net: &Net, layout: &Layout) {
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

    /// True when transition `t` is enabled in the packed marking `key`.
    ///
    /// (`pack_deltas` also fills the one-word table when markings fit a word.)
    #[inline(always)]
    pub(crate) fn enabled_packed(&self, t: u32, key: &[u64], guards: &[u64]) -> bool {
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
    pub(crate) fn firable_packed(&self, key: &[u64], guards: &[u64], out: &mut Vec<u32>) -> bool {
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
}
