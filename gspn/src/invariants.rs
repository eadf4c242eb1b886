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
//! The semiflows are found by the Farkas algorithm (Martínez and Silva,
//! 1982), keeping only minimal supports. It can need exponentially many
//! intermediate rows, so it gives up past a row limit, a memory limit or a
//! work budget; callers then fall back to bounds found another way.

use crate::model::Net;

/// Word operations the Farkas algorithm may spend before giving up: about
/// a tenth of a second. Nets with hundreds of places and transitions can
/// need far more, and exploration then sizes fields without the bounds.
const WORK_BUDGET: usize = 1 << 27;

/// The minimal-support P-semiflows of `net`, or `None` when the Farkas
/// algorithm would need more than `max_rows` rows at some step, more work
/// than a fraction of a second or more than 16 MB of rows (nets of well
/// over a thousand places and transitions), or integers that overflow.
pub fn p_semiflows(net: &Net, max_rows: usize) -> Option<Vec<Vec<u64>>> {
    let places = net.places.len();
    let transitions = net.transitions.len();
    // The rows are dense: past about 16 MB for the first ones, give up.
    if places.saturating_mul(places + transitions) > 1 << 21 {
        return None;
    }
    let words = places.div_ceil(64);
    let mut work = 0usize;
    // Row p starts as (C[p, ·] | e_p): the incidence row of p and its weight.
    let mut rows: Vec<Row> = (0..places)
        .map(|p| {
            let mut y = vec![0i64; places];
            y[p] = 1;
            Row::new(vec![0i64; transitions], y)
        })
        .collect();
    for (t, tr) in net.transitions.iter().enumerate() {
        for a in &tr.inputs {
            rows[a.place].c[t] -= i64::from(a.multiplicity);
        }
        for a in &tr.outputs {
            rows[a.place].c[t] += i64::from(a.multiplicity);
        }
    }
    for t in 0..transitions {
        let (zero, rest): (Vec<_>, Vec<_>) = rows.into_iter().partition(|r| r.c[t] == 0);
        let (pos, neg): (Vec<_>, Vec<_>) = rest.into_iter().partition(|r| r.c[t] > 0);
        work += zero.len() + pos.len() + neg.len();
        if pos.is_empty() || neg.is_empty() {
            // Nothing to combine: the rows with a zero in column t were
            // minimal before and stay so.
            rows = zero;
            continue;
        }
        let mut new = Vec::new();
        for a in &pos {
            for b in &neg {
                // |b_t|·a + a_t·b cancels column t.
                let (ka, kb) = (-b.c[t], a.c[t]);
                let combine = |x: &[i64], y: &[i64]| -> Option<Vec<i64>> {
                    x.iter()
                        .zip(y)
                        .map(|(&u, &v)| u.checked_mul(ka)?.checked_add(v.checked_mul(kb)?))
                        .collect()
                };
                new.push(Row::new(combine(&a.c, &b.c)?, combine(&a.y, &b.y)?));
                work += places + transitions;
                if zero.len() + new.len() > max_rows || work > WORK_BUDGET {
                    return None;
                }
            }
        }
        work += new.len() * (zero.len() + new.len()) * words;
        if work > WORK_BUDGET {
            return None;
        }
        rows = zero;
        keep_minimal(&mut rows, new);
    }
    Some(
        rows.into_iter()
            .map(|r| r.y.into_iter().map(|v| v as u64).collect())
            .collect(),
    )
}

/// A row of the Farkas algorithm: what the weighting `y` does to each
/// transition (`c = y · C`), and the support of `y` as a bit set, so that
/// a containment test is a few word operations however many places there
/// are.
struct Row {
    c: Vec<i64>,
    y: Vec<i64>,
    support: Vec<u64>,
}

impl Row {
    /// The row, divided by the gcd of its entries.
    fn new(c: Vec<i64>, y: Vec<i64>) -> Self {
        let g = c
            .iter()
            .chain(&y)
            .fold(0u64, |g, &v| gcd(g, v.unsigned_abs()));
        let (c, y) = if g > 1 {
            let g = g as i64;
            (
                c.into_iter().map(|v| v / g).collect(),
                y.into_iter().map(|v| v / g).collect::<Vec<_>>(),
            )
        } else {
            (c, y)
        };
        let mut support = vec![0u64; y.len().div_ceil(64)];
        for (p, _) in y.iter().enumerate().filter(|(_, &v)| v != 0) {
            support[p / 64] |= 1 << (p % 64);
        }
        Self { c, y, support }
    }

    fn support_within(&self, other: &Row) -> bool {
        self.support
            .iter()
            .zip(&other.support)
            .all(|(s, o)| s & !o == 0)
    }
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Adds to `rows` the `new` rows whose support contains no other row's,
/// one row per support: a row with a larger support is a combination of
/// smaller ones and proves nothing they do not.
///
/// `rows` are minimal among themselves already, and no new row can
/// dominate one of them: a new row's support is the union of the supports
/// of two rows that were minimal beside them. So only the new rows are
/// tested.
fn keep_minimal(rows: &mut Vec<Row>, new: Vec<Row>) {
    let old = rows.len();
    let dominated: Vec<bool> = new
        .iter()
        .enumerate()
        .map(|(i, r)| {
            rows[..old].iter().any(|o| o.support_within(r))
                || new.iter().enumerate().any(|(j, o)| {
                    j != i && o.support_within(r) && (o.support != r.support || j < i)
                })
        })
        .collect();
    rows.extend(
        new.into_iter()
            .zip(dominated)
            .filter(|(_, d)| !d)
            .map(|(r, _)| r),
    );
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

    /// A ring of `n` places where t_i moves the tokens of p_i to p_{i+1},
    /// with one token in each of the first `tokens` places.
    fn ring(n: usize, tokens: usize) -> crate::model::Net {
        let mut b = NetBuilder::new("ring");
        let places: Vec<usize> = (0..n)
            .map(|i| b.place(format!("p{i}"), u32::from(i < tokens)))
            .collect();
        for i in 0..n {
            let t = b.timed(format!("t{i}"), 1.0);
            b.input(t, places[i], 1).output(t, places[(i + 1) % n], 1);
        }
        b.build().unwrap()
    }

    #[test]
    fn a_ring_of_a_thousand_places_is_one_semiflow() {
        // The sum of all places is the only semiflow, found in a thousand
        // cheap steps.
        let net = ring(1000, 3);
        assert_eq!(p_semiflows(&net, 1024).unwrap(), vec![vec![1; 1000]]);
        assert!(place_bounds(&net, 1024).iter().all(|b| *b == Some(3)));
        // Three times bigger, the dense rows alone would take 144 MB.
        assert!(p_semiflows(&ring(3000, 3), 1024).is_none());
    }

    #[test]
    fn too_many_rows_gives_no_semiflows_and_no_bounds() {
        let net = crate::models::kanban(2).unwrap();
        assert!(p_semiflows(&net, 0).is_none());
        assert!(place_bounds(&net, 0).iter().all(Option::is_none));
    }
}
