//! Place invariants and the token bounds they prove.
//!
//! A P-semiflow is a non-negative integer weighting `y` of the places that
//! no firing changes: `y · C = 0` for the incidence matrix `C`. Then
//! `y · m = y · m0` in every reachable marking `m`, so a place `p` with
//! `y[p] > 0` never holds more than `⌊y · m0 / y[p]⌋` tokens. Inhibitor
//! arcs, capacities and priorities only forbid firings, so the bounds hold
//! for every GSPN with the net's arcs.
//!
//! [`reach`](crate::reach) uses the bounds to give each place a bit field
//! that is wide enough from the start: on a conservative net such as
//! Kanban or the flexible manufacturing system exploration then never has
//! to widen a field and re-encode the markings it stored.
//!
//! The semiflows are found by the Farkas algorithm (as in GreatSPN and
//! Colom & Silva), keeping only minimal supports. It can need exponentially
//! many intermediate rows, so it gives up past a row limit; callers then
//! fall back to bounds found another way.

use crate::model::Net;

/// The minimal-support P-semiflows of `net`, or `None` when the Farkas
/// algorithm would need more than `max_rows` rows at some step (or its
/// integers would overflow).
pub fn p_semiflows(net: &Net, max_rows: usize) -> Option<Vec<Vec<u64>>> {
    let places = net.places.len();
    let transitions = net.transitions.len();
    // Row p starts as (C[p, ·] | e_p): the incidence row of p and its weight.
    let mut rows: Vec<(Vec<i64>, Vec<i64>)> = (0..places)
        .map(|p| {
            let mut e = vec![0i64; places];
            e[p] = 1;
            (vec![0i64; transitions], e)
        })
        .collect();
    for (t, tr) in net.transitions.iter().enumerate() {
        for a in &tr.inputs {
            rows[a.place].0[t] -= i64::from(a.multiplicity);
        }
        for a in &tr.outputs {
            rows[a.place].0[t] += i64::from(a.multiplicity);
        }
    }
    for t in 0..transitions {
        let (zero, rest): (Vec<_>, Vec<_>) = rows.into_iter().partition(|r| r.0[t] == 0);
        let (pos, neg): (Vec<_>, Vec<_>) = rest.into_iter().partition(|r| r.0[t] > 0);
        let mut next = zero;
        for a in &pos {
            for b in &neg {
                // |b_t|·a + a_t·b cancels column t.
                let (ka, kb) = (-b.0[t], a.0[t]);
                let combine = |x: &[i64], y: &[i64]| -> Option<Vec<i64>> {
                    x.iter()
                        .zip(y)
                        .map(|(&u, &v)| u.checked_mul(ka)?.checked_add(v.checked_mul(kb)?))
                        .collect()
                };
                let row = (combine(&a.0, &b.0)?, combine(&a.1, &b.1)?);
                next.push(normalized(row));
                if next.len() > max_rows {
                    return None;
                }
            }
        }
        rows = minimal_supports(next);
    }
    Some(
        rows.into_iter()
            .map(|(_, y)| y.into_iter().map(|v| v as u64).collect())
            .collect(),
    )
}

/// Divides a row by the gcd of its entries.
fn normalized((c, y): (Vec<i64>, Vec<i64>)) -> (Vec<i64>, Vec<i64>) {
    let g = c
        .iter()
        .chain(&y)
        .fold(0u64, |g, &v| gcd(g, v.unsigned_abs()));
    if g <= 1 {
        return (c, y);
    }
    let g = g as i64;
    (
        c.into_iter().map(|v| v / g).collect(),
        y.into_iter().map(|v| v / g).collect(),
    )
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Keeps the rows whose weight support contains no other row's support,
/// and one row of each support: a row with a larger support is a
/// combination of smaller ones and proves nothing they do not.
fn minimal_supports(rows: Vec<(Vec<i64>, Vec<i64>)>) -> Vec<(Vec<i64>, Vec<i64>)> {
    // Supports as bit sets, so that a containment test is a few word
    // operations however many places there are.
    let supports: Vec<Vec<u64>> = rows
        .iter()
        .map(|(_, y)| {
            let mut bits = vec![0u64; y.len().div_ceil(64)];
            for (p, _) in y.iter().enumerate().filter(|(_, &v)| v != 0) {
                bits[p / 64] |= 1 << (p % 64);
            }
            bits
        })
        .collect();
    let within = |small: &[u64], big: &[u64]| small.iter().zip(big).all(|(s, b)| s & !b == 0);
    let mut keep = Vec::new();
    for (i, row) in rows.into_iter().enumerate() {
        let mine = &supports[i];
        let dominated = supports
            .iter()
            .enumerate()
            .any(|(j, s)| j != i && within(s, mine) && (s != mine || j < i));
        if !dominated {
            keep.push(row);
        }
    }
    keep
}

/// The most tokens each place can hold by the semiflows: `Some(bound)` for
/// a place that some semiflow covers, `None` for the others. `None` for
/// every place when the semiflows could not be found within `max_rows`.
pub fn place_bounds(net: &Net, max_rows: usize) -> Vec<Option<u64>> {
    let mut bounds = vec![None; net.places.len()];
    let Some(flows) = p_semiflows(net, max_rows) else {
        return bounds;
    };
    let initial = net.initial_marking();
    for y in &flows {
        let Some(total) = y.iter().zip(&initial).try_fold(0u64, |s, (&w, &m)| {
            s.checked_add(w.checked_mul(u64::from(m))?)
        }) else {
            continue;
        };
        for (p, &w) in y.iter().enumerate() {
            // Places outside the support (weight 0) learn nothing.
            if let Some(b) = total.checked_div(w) {
                bounds[p] = Some(bounds[p].map_or(b, |old: u64| old.min(b)));
            }
        }
    }
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NetBuilder;

    #[test]
    fn kanban_semiflows_are_its_cells_and_bound_every_place_by_n() {
        let net = crate::models::kanban(4).unwrap();
        let flows = p_semiflows(&net, 1000).unwrap();
        // One per cell, free_i + m_i + b_i + d_i, and two across cells 2
        // and 3, which s1 fills and s2 empties together: free2 + m3 + b3 +
        // d3 and free3 + m2 + b2 + d2.
        assert_eq!(flows.len(), 6);
        for y in &flows {
            assert_eq!(y.iter().filter(|&&w| w > 0).count(), 4);
            assert!(y.iter().all(|&w| w <= 1));
        }
        assert!(place_bounds(&net, 1000).iter().all(|b| *b == Some(4)));
    }

    #[test]
    fn weighted_semiflow_divides_the_bound_by_the_weight() {
        // t takes 2 from a and gives 1 to b; u gives them back: 1·a + 2·b.
        let mut b = NetBuilder::new("weighted");
        let a = b.place("a", 6);
        let bb = b.place("b", 0);
        let t = b.timed("t", 1.0);
        b.input(t, a, 2).output(t, bb, 1);
        let u = b.timed("u", 1.0);
        b.input(u, bb, 1).output(u, a, 2);
        let net = b.build().unwrap();
        assert_eq!(p_semiflows(&net, 100).unwrap(), vec![vec![1, 2]]);
        assert_eq!(place_bounds(&net, 100), vec![Some(6), Some(3)]);
    }

    #[test]
    fn a_place_a_source_fills_has_no_bound() {
        // A source transition feeds p; q is conserved by a self-loop.
        let mut b = NetBuilder::new("source");
        let p = b.place("p", 0);
        let q = b.place("q", 2);
        let t = b.timed("t", 1.0);
        b.input(t, q, 1).output(t, q, 1).output(t, p, 1);
        let net = b.build().unwrap();
        assert_eq!(place_bounds(&net, 100), vec![None, Some(2)]);
    }

    #[test]
    fn too_many_rows_gives_no_semiflows_and_no_bounds() {
        let net = crate::models::kanban(2).unwrap();
        assert!(p_semiflows(&net, 0).is_none());
        assert!(place_bounds(&net, 0).iter().all(Option::is_none));
    }
}
