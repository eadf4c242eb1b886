//! How wide each place's bit field is, and how it widens.
//!
//! A field is exactly as wide as its bound when a P-semiflow bounds the
//! place ([`crate::invariants`]); on a conservative net such as Kanban or
//! FMS every place is bounded and no field ever changes width. Otherwise
//! it is as wide as the tokens seen so far, starting from what a short
//! seeded walk of the token game met. When a successor would overflow such
//! a field, the field is widened and the whole store re-encoded, with
//! room to grow unless the room would cost a word ([`widened`]).

use super::store::{Layout, MarkingStore};
use super::ReachError;
use crate::firing::{format_marking, net_change, FiringRule};
use crate::model::{Net, MAX_TOKENS};

pub(super) fn bits_for(v: u32) -> u32 {
    32 - v.leading_zeros()
}

/// Firings of the walk that sizes the bit fields before exploring.
pub(super) const WALK_STEPS: usize = 1024;

/// The most tokens each place held on a seeded random walk of `steps`
/// firings from the initial marking, restarting from it at dead markings.
///
/// Exploration widens a field, re-encoding every marking stored so far,
/// whenever a place outgrows it; on the flexible manufacturing system a
/// quarter of the time went to that. A walk reaches the counts that BFS
/// reaches late in a fraction of a millisecond. It only sizes fields: a
/// count it missed is widened as before, and the numbering of states does
/// not depend on the encoding.
pub(super) fn tokens_seen_on_a_walk(net: &Net, rule: &FiringRule, steps: usize) -> Vec<u32> {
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
pub(super) const WALK_CEILING: u32 = 1 << 20;

/// How exploration sizes the bit fields before it starts.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sizing {
    /// Firings of the walk that sizes fields no semiflow bounds.
    pub(super) walk_steps: usize,
    /// Whether fields take the widths the P-semiflows prove enough.
    pub(super) semiflows: bool,
}

/// What [`explore`] uses. Tests turn both off to make fields widen.
pub(super) const SIZING: Sizing = Sizing {
    walk_steps: WALK_STEPS,
    semiflows: true,
};

/// The most rows the Farkas algorithm may hold while exploration looks
/// for semiflows; past it, fields are sized by the walk alone. Every
/// benchmark net needs fewer than 20.
pub(super) const SEMIFLOW_ROWS: usize = 1024;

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
pub(super) fn widened(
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

/// The width each place's field starts with, as `sizing` says, and the
/// fewest bits each field needs for the largest rise of a firing.
pub(super) fn initial_widths(net: &Net, rule: &FiringRule, sizing: Sizing) -> (Vec<u32>, Vec<u32>) {
    let places = net.places.len();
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
    let seen = tokens_seen_on_a_walk(net, rule, walk_steps);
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
    (widths, rise_bits)
}
