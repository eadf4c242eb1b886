//! Sparse LU solves that never panic, and say how good their answer is.
//!
//! faer's simplicial sparse LU pivots by rows but panics on a column that
//! cancels to an exact zero: a well-posed generator whose probabilities
//! span twenty orders of magnitude does that (issue 15, a 65-state
//! birth–death net). The supernodal factorization pivots within dense
//! panels and lets an exact zero through as an infinity instead, which the
//! residual check below catches. So every solve here is supernodal, and
//! every caller checks the residual of what it got and falls back to
//! another method rather than trust it or call the system singular.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat};

/// A square sparse system `A x = B`, kept as merged triplets so that the
/// residual of an answer can be computed.
#[derive(Debug, Clone)]
pub(crate) struct System {
    n: usize,
    /// `(row, col, value)`, sorted by column then row, merged.
    entries: Vec<(usize, usize, f64)>,
}

impl System {
    /// The `n × n` system with `entries` (duplicates are summed).
    pub(crate) fn new(n: usize, mut entries: Vec<(usize, usize, f64)>) -> Self {
        entries.sort_unstable_by_key(|&(r, c, _)| (c, r));
        let mut merged: Vec<(usize, usize, f64)> = Vec::with_capacity(entries.len());
        for (r, c, v) in entries {
            match merged.last_mut() {
                Some(last) if last.0 == r && last.1 == c => last.2 += v,
                _ => merged.push((r, c, v)),
            }
        }
        Self { n, entries: merged }
    }

    /// Solves `A X = B` for the columns of `b` in place, by supernodal LU.
    /// `Err` says why faer refused; a numerically singular system comes
    /// back as non-finite entries, for [`Self::residual`] to catch.
    pub(crate) fn solve_in_place(&self, b: &mut Mat<f64>) -> Result<(), String> {
        let n = self.n;
        let triplets: Vec<Triplet<usize, usize, f64>> = self
            .entries
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| format!("{e:?}"))?;
        let symbolic = factorize_symbolic_lu(
            a.symbolic(),
            LuSymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..LuSymbolicParams::default()
            },
        )
        .map_err(|e| format!("{e:?}"))?;
        let par = faer::get_global_parallelism();
        let mut numeric = NumericLu::<usize, f64>::new();
        let mut scratch = MemBuffer::try_new(
            symbolic.factorize_numeric_lu_scratch::<f64>(par, Default::default()),
        )
        .map_err(|e| format!("{e:?}"))?;
        let lu = symbolic
            .factorize_numeric_lu(
                &mut numeric,
                a.as_ref(),
                par,
                MemStack::new(&mut scratch),
                Default::default(),
            )
            .map_err(|e| format!("{e:?}"))?;
        let mut scratch =
            MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(b.ncols(), par))
                .map_err(|e| format!("{e:?}"))?;
        lu.solve_in_place_with_conj(Conj::No, b.as_mut(), par, MemStack::new(&mut scratch));
        Ok(())
    }

    /// `max |A x − b|` over column `col` of `x` and `b`, relative to the
    /// largest `|A_ij|·|x_j|` and `|b_i|`: about 1e-16 for a backward
    /// stable answer, infinite when the solve broke down.
    pub(crate) fn residual(&self, x: &Mat<f64>, b: &Mat<f64>, col: usize) -> f64 {
        let mut r: Vec<f64> = (0..self.n).map(|i| -b[(i, col)]).collect();
        let mut scale = (0..self.n).map(|i| b[(i, col)].abs()).fold(0.0, f64::max);
        for &(i, j, v) in &self.entries {
            let t = v * x[(j, col)];
            r[i] += t;
            scale = scale.max(t.abs());
        }
        let worst =
            r.iter().map(|v| v.abs()).fold(
                0.0,
                |a: f64, b| {
                    if b.is_nan() {
                        f64::NAN
                    } else {
                        a.max(b)
                    }
                },
            );
        if (0..self.n).any(|i| !x[(i, col)].is_finite()) {
            return f64::INFINITY;
        }
        let r = if scale > 0.0 { worst / scale } else { worst };
        if r.is_nan() {
            f64::INFINITY
        } else {
            r
        }
    }
}

/// The largest relative residual a direct solve may leave and still be
/// trusted; a backward-stable one leaves about 1e-16.
pub(crate) const TRUSTED_RESIDUAL: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_system_solves_with_a_tiny_residual() {
        // [[2, 1], [1, 3]] x = [3, 5]: x = [0.8, 1.4].
        let s = System::new(2, vec![(0, 0, 2.0), (0, 1, 1.0), (1, 0, 1.0), (1, 1, 3.0)]);
        let mut b = Mat::<f64>::zeros(2, 1);
        b[(0, 0)] = 3.0;
        b[(1, 0)] = 5.0;
        let rhs = b.clone();
        s.solve_in_place(&mut b).unwrap();
        assert!((b[(0, 0)] - 0.8).abs() < 1e-14 && (b[(1, 0)] - 1.4).abs() < 1e-14);
        assert!(s.residual(&b, &rhs, 0) < 1e-15);
    }

    #[test]
    fn an_exactly_singular_system_is_reported_not_a_panic() {
        // Two equal columns: a structural pivot exists, its value cancels to 0.
        let s = System::new(
            3,
            vec![
                (0, 0, 1.0),
                (1, 0, 1.0),
                (0, 1, 1.0),
                (1, 1, 1.0),
                (2, 2, 1.0),
                (2, 0, 1.0),
                (2, 1, 1.0),
            ],
        );
        let mut b = Mat::<f64>::zeros(3, 1);
        b[(0, 0)] = 1.0;
        let rhs = b.clone();
        if s.solve_in_place(&mut b).is_ok() {
            assert!(s.residual(&b, &rhs, 0) > TRUSTED_RESIDUAL);
        }
    }
}
