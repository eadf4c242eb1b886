//! Transient analysis by uniformization.
//!
//! With `q ≥ max_i q_i`, `P = I + Q/q` is a DTMC and
//! `π(t) = Σ_k Poisson(k; q·t) · π(0)·P^k`. The Poisson weights are built
//! outwards from the mode, where they are largest, so that `e^{−qt}` never
//! underflows however long the horizon; both tails are cut where their mass
//! falls below the requested accuracy.

use thiserror::Error;

use crate::ctmc::Ctmc;

/// Why a transient solve was refused.
#[derive(Debug, Error, PartialEq)]
pub enum TransientError {
    /// A negative or non-finite time.
    #[error("time must be finite and >= 0, got {0}")]
    BadTime(f64),
    /// A truncation error that is not a number in (0, 1).
    #[error("the truncation error --epsilon must lie in (0, 1), got {0}")]
    BadEpsilon(f64),
    /// The truncation point is too far out to be computed.
    #[error("q·t = {0:e} needs more than 10^9 matrix-vector products; ask for a shorter time or use steady state")]
    TooLong(f64),
}

/// The distribution at time `t` and how it was computed.
#[derive(Debug, Clone)]
pub struct Transient {
    /// Probability of each tangible state at time `t`.
    pub pi: Vec<f64>,
    /// Uniformization rate.
    pub rate: f64,
    /// First and last Poisson terms used.
    pub terms: (usize, usize),
}

/// Poisson(k; λ) for k in `left..=right`, with the tails beyond them below
/// `epsilon`. An `epsilon` that is 0, negative or NaN is taken as the
/// smallest cut a float can make, 1e-300, so that the tails always end.
pub fn poisson_weights(lambda: f64, epsilon: f64) -> (usize, Vec<f64>) {
    if lambda == 0.0 {
        return (0, vec![1.0]);
    }
    let mode = lambda.floor() as usize;
    // Unnormalized: w(mode) = 1; ratios w(k+1)/w(k) = λ/(k+1).
    let cut = (epsilon * 1e-3).max(1e-300);
    let mut right = vec![1.0];
    let mut k = mode;
    loop {
        let next = right[right.len() - 1] * lambda / (k + 1) as f64;
        k += 1;
        right.push(next);
        if next < cut && (k as f64) > lambda {
            break;
        }
    }
    let mut left = Vec::new();
    let mut w = 1.0;
    let mut k = mode;
    while k > 0 {
        w *= k as f64 / lambda;
        k -= 1;
        left.push(w);
        if w < cut {
            break;
        }
    }
    let start = mode - left.len();
    left.reverse();
    left.extend(right);
    let total: f64 = left.iter().sum();
    left.iter_mut().for_each(|v| *v /= total);
    (start, left)
}

/// The distribution over tangible states at time `t`, from the chain's
/// initial distribution, with truncation error below `epsilon`.
pub fn transient(ctmc: &Ctmc, t: f64, epsilon: f64) -> Result<Transient, TransientError> {
    if !(t.is_finite() && t >= 0.0) {
        return Err(TransientError::BadTime(t));
    }
    if !(epsilon > 0.0 && epsilon < 1.0) {
        return Err(TransientError::BadEpsilon(epsilon));
    }
    let n = ctmc.len();
    let mut v = vec![0.0; n];
    for &(s, p) in &ctmc.initial {
        v[s as usize] += p;
    }
    let qmax = ctmc.exit_rate.iter().copied().fold(0.0, f64::max);
    if qmax == 0.0 || t == 0.0 {
        return Ok(Transient {
            pi: v,
            rate: qmax,
            terms: (0, 0),
        });
    }
    let q = qmax * 1.02;
    let lambda = q * t;
    if lambda > 1e9 {
        return Err(TransientError::TooLong(lambda));
    }
    let (left, weights) = poisson_weights(lambda, epsilon);
    let right = left + weights.len() - 1;
    let mut out = vec![0.0; n];
    let mut next = vec![0.0; n];
    for k in 0..=right {
        if k >= left {
            let w = weights[k - left];
            for (o, x) in out.iter_mut().zip(&v) {
                *o += w * x;
            }
        }
        if k == right {
            break;
        }
        // next = v·P, by incoming transitions.
        for j in 0..n {
            let mut s = v[j] * (1.0 - ctmc.exit_rate[j] / q);
            for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
                s += v[ctmc.in_src[e] as usize] * ctmc.in_rate[e] / q;
            }
            next[j] = s;
        }
        std::mem::swap(&mut v, &mut next);
    }
    Ok(Transient {
        pi: out,
        rate: q,
        terms: (left, right),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_weights_sum_to_one_even_for_huge_means() {
        for lambda in [0.5, 10.0, 1e4, 1e6] {
            let (left, w) = poisson_weights(lambda, 1e-12);
            let sum: f64 = w.iter().sum();
            assert!((sum - 1.0).abs() < 1e-12);
            let mean: f64 = w
                .iter()
                .enumerate()
                .map(|(i, p)| (left + i) as f64 * p)
                .sum();
            assert!((mean - lambda).abs() / lambda < 1e-9, "{lambda}: {mean}");
        }
    }

    #[test]
    fn two_state_chain_matches_the_closed_form() {
        let (l, m) = (2.0, 3.0);
        let c = Ctmc::from_triples(2, &[(0, 1, l), (1, 0, m)], vec![(0, 1.0)]);
        for t in [0.0, 0.1, 0.7, 3.0, 50.0] {
            let r = transient(&c, t, 1e-12).unwrap();
            let exact = m / (l + m) + l / (l + m) * (-(l + m) * t).exp();
            assert!(
                (r.pi[0] - exact).abs() < 1e-11,
                "t={t}: {} vs {exact}",
                r.pi[0]
            );
        }
    }

    #[test]
    fn a_zero_negative_or_nan_epsilon_is_refused_and_the_poisson_tails_still_end() {
        let c = Ctmc::from_triples(2, &[(0, 1, 1.0), (1, 0, 1.0)], vec![(0, 1.0)]);
        for eps in [0.0, -1.0, f64::NAN, 1.0, f64::INFINITY] {
            assert!(matches!(
                transient(&c, 1.0, eps),
                Err(TransientError::BadEpsilon(_))
            ));
            let (_, w) = poisson_weights(50.0, eps);
            assert!(w.len() < 10_000 && (w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn negative_time_is_rejected() {
        let c = Ctmc::from_triples(2, &[(0, 1, 1.0), (1, 0, 1.0)], vec![(0, 1.0)]);
        assert_eq!(
            transient(&c, -1.0, 1e-9).unwrap_err(),
            TransientError::BadTime(-1.0)
        );
    }
}
