//! Steady state, three ways, and mean time to absorption.
//!
//! - [`Method::Emc`] is the paper's method (eqs. 4–6): solve the reduced
//!   embedded Markov chain `Y = Y·U′`, then weight by the mean sojourn times,
//!   `π_i = y_i·m_i / Σ_j y_j·m_j`.
//! - [`Method::Direct`] solves `πQ = 0, Σπ = 1` with faer's sparse LU.
//! - [`Method::Iterative`] is Gauss–Seidel (SOR when `omega != 1`) on the
//!   incoming-transition layout, stopped when the scaled residual
//!   `‖πQ‖∞ / max_i q_i` falls below the tolerance.
//!
//! A reducible chain is split into its recurrent (bottom) classes. Each class
//! is solved on its own, and the answer is the mixture weighted by the
//! probability of ending in each class, which is exactly the long-run
//! distribution from the initial marking. When every class is a single
//! absorbing state, the mean time to absorption is reported as well.

use faer::Mat;
use thiserror::Error;

use crate::ctmc::Ctmc;
use crate::graph::tarjan;
use crate::sparse::{System, TRUSTED_RESIDUAL};

/// Which steady-state solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Direct for small chains, iterative for large ones.
    Auto,
    /// The paper's embedded-Markov-chain method.
    Emc,
    /// Sparse LU on the generator.
    Direct,
    /// Gauss–Seidel / SOR.
    Iterative,
    /// Dense Grassmann–Taksar–Heyman elimination, which subtracts nothing
    /// and so loses no accuracy on chains whose probabilities span many
    /// orders of magnitude; what `direct` falls back to on small chains
    /// its sparse LU cannot solve accurately.
    Gth,
}

impl Method {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Auto => "auto",
            Method::Emc => "emc",
            Method::Direct => "direct",
            Method::Iterative => "iterative",
            Method::Gth => "gth",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "auto" => Method::Auto,
            "emc" => Method::Emc,
            "direct" => Method::Direct,
            "iterative" | "gauss-seidel" | "sor" => Method::Iterative,
            "gth" => Method::Gth,
            _ => {
                return Err(format!(
                    "unknown method `{s}`; expected auto, emc, direct, iterative or gth"
                ))
            }
        })
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// Which solver.
    pub method: Method,
    /// Residual at which the iterative solver stops.
    pub tolerance: f64,
    /// Sweeps before the iterative solver gives up.
    pub max_iterations: usize,
    /// Relaxation factor; 1 is Gauss–Seidel. `None` adapts: Gauss–Seidel
    /// for a few sweeps, then over-relaxation, falling back to Gauss–Seidel
    /// if the iteration stops contracting.
    pub omega: Option<f64>,
    /// Largest chain `auto` solves directly.
    pub direct_limit: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            method: Method::Auto,
            tolerance: 1e-12,
            max_iterations: 100_000,
            omega: None,
            direct_limit: 2_000,
        }
    }
}

/// Why a solve failed.
#[derive(Debug, Error, PartialEq)]
pub enum SolveError {
    /// The iterative solver did not reach the tolerance.
    #[error("Gauss–Seidel did not converge: residual {residual:e} after {iterations} sweeps (tolerance {tolerance:e}); try --method direct or a larger --tolerance")]
    NotConverged {
        /// Last residual.
        residual: f64,
        /// Sweeps done.
        iterations: usize,
        /// Requested tolerance.
        tolerance: f64,
    },
    /// The sparse factorization failed.
    #[error("sparse LU failed: {0}")]
    Factorization(String),
    /// The result is not a probability distribution (singular system).
    #[error(
        "the linear system is singular or ill-conditioned: the solution is not a distribution"
    )]
    Singular,
    /// Settings no solver can honour.
    #[error("{0}")]
    BadOptions(String),
}

impl SolveOptions {
    /// Checks the settings: a tolerance that is a positive finite number,
    /// at least one sweep, and a relaxation factor in (0, 2).
    pub fn validate(&self) -> Result<(), SolveError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(SolveError::BadOptions(format!(
                "the tolerance must be a finite number > 0, got {}",
                self.tolerance
            )));
        }
        if self.max_iterations == 0 {
            return Err(SolveError::BadOptions(
                "the iterative solver needs at least one sweep".into(),
            ));
        }
        if let Some(w) = self.omega {
            if !(w > 0.0 && w < 2.0) {
                return Err(SolveError::BadOptions(format!(
                    "the relaxation factor omega must lie in (0, 2), got {w}"
                )));
            }
        }
        Ok(())
    }
}

/// One recurrent class of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct RecurrentClass {
    /// States of the class.
    pub states: Vec<u32>,
    /// Probability of ending up in it from the initial marking.
    pub probability: f64,
}

/// The long-run distribution and how it was obtained.
#[derive(Debug, Clone)]
pub struct SteadyState {
    /// Probability of each tangible state.
    pub pi: Vec<f64>,
    /// The solver that ran.
    pub method: Method,
    /// Scaled residual `‖πQ‖∞ / max q` of the answer.
    pub residual: f64,
    /// Gauss–Seidel sweeps, summed over classes (0 for direct solvers).
    pub iterations: usize,
    /// Recurrent classes; one entry for an irreducible chain.
    pub classes: Vec<RecurrentClass>,
    /// Expected time until absorption, when every class is one absorbing state.
    pub mean_time_to_absorption: Option<f64>,
}

/// Solves the long-run distribution of `ctmc` from its initial distribution.
pub fn steady_state(ctmc: &Ctmc, opts: &SolveOptions) -> Result<SteadyState, SolveError> {
    opts.validate()?;
    let n = ctmc.len();
    let method = match opts.method {
        Method::Auto if n <= opts.direct_limit => Method::Direct,
        Method::Auto => Method::Iterative,
        m => m,
    };
    let (bottoms, in_bottom) = bottom_classes(ctmc);
    if bottoms.len() == 1 {
        let (pi, iterations, method) = solve_class(ctmc, bottoms[0][0] as usize, method, opts)?;
        let residual = residual(ctmc, &pi);
        let absorbing = bottoms[0].len() == 1 && n > 1;
        let mtta = if absorbing {
            Some(transient_times(ctmc, &in_bottom, opts)?.iter().sum())
        } else {
            None
        };
        return Ok(SteadyState {
            pi,
            method,
            residual,
            iterations,
            classes: vec![RecurrentClass {
                states: bottoms.into_iter().next().unwrap_or_default(),
                probability: 1.0,
            }],
            mean_time_to_absorption: mtta,
        });
    }
    // Reducible: where does the initial distribution end up?
    let tau = transient_times(ctmc, &in_bottom, opts)?;
    let reach = class_probabilities(ctmc, &bottoms, &in_bottom, &tau);
    let mut pi = vec![0.0; n];
    let mut iterations = 0;
    let mut used = method;
    for (c, states) in bottoms.iter().enumerate() {
        if reach[c] == 0.0 {
            continue;
        }
        let (local, its) = if states.len() == 1 {
            (vec![1.0], 0)
        } else {
            let (local, its, m) = solve_class(&ctmc.restrict(states), 0, method, opts)?;
            if m != method {
                used = m;
            }
            (local, its)
        };
        iterations += its;
        for (k, &s) in states.iter().enumerate() {
            pi[s as usize] = reach[c] * local[k];
        }
    }
    let all_absorbing = bottoms.iter().all(|b| b.len() == 1);
    let residual = residual(ctmc, &pi);
    Ok(SteadyState {
        pi,
        method: used,
        residual,
        iterations,
        classes: bottoms
            .into_iter()
            .zip(reach)
            .map(|(states, probability)| RecurrentClass {
                states,
                probability,
            })
            .collect(),
        mean_time_to_absorption: all_absorbing.then(|| tau.iter().sum()),
    })
}

/// The probability that the chain ends in each bottom class: the initial
/// probability already in it, plus the flow into it from the transient
/// states, whose expected sojourn times are `tau`.
fn class_probabilities(
    ctmc: &Ctmc,
    bottoms: &[Vec<u32>],
    in_bottom: &[bool],
    tau: &[f64],
) -> Vec<f64> {
    let n = ctmc.len();
    let mut reach = vec![0.0; bottoms.len()];
    let mut class_of = vec![u32::MAX; n];
    for (c, states) in bottoms.iter().enumerate() {
        for &s in states {
            class_of[s as usize] = c as u32;
        }
    }
    for &(s, p) in &ctmc.initial {
        if class_of[s as usize] != u32::MAX {
            reach[class_of[s as usize] as usize] += p;
        }
    }
    for j in 0..n {
        let c = class_of[j];
        if c == u32::MAX {
            continue;
        }
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            let i = ctmc.in_src[e] as usize;
            if !in_bottom[i] {
                reach[c as usize] += tau[i] * ctmc.in_rate[e];
            }
        }
    }
    reach
}

/// The bottom strongly connected components, and a flag per state.
fn bottom_classes(ctmc: &Ctmc) -> (Vec<Vec<u32>>, Vec<bool>) {
    let n = ctmc.len();
    // SCCs of the reversed graph are those of the chain.
    let sccs = tarjan(n, |j, out| {
        let j = j as usize;
        out.extend_from_slice(&ctmc.in_src[ctmc.in_ptr[j]..ctmc.in_ptr[j + 1]]);
    });
    let mut leaves = vec![false; sccs.members.len()];
    for j in 0..n {
        let cj = sccs.component[j];
        for &i in &ctmc.in_src[ctmc.in_ptr[j]..ctmc.in_ptr[j + 1]] {
            if sccs.component[i as usize] != cj {
                leaves[sccs.component[i as usize] as usize] = true;
            }
        }
    }
    let mut in_bottom = vec![false; n];
    let mut bottoms = Vec::new();
    for (c, mut states) in sccs.members.into_iter().enumerate() {
        if !leaves[c] {
            states.sort_unstable();
            for &s in &states {
                in_bottom[s as usize] = true;
            }
            bottoms.push(states);
        }
    }
    bottoms.sort();
    (bottoms, in_bottom)
}

/// The most states [`gth`] solves: its dense matrix takes 8·n² bytes
/// (32 MB here) and n³/3 multiply-adds (about a second).
pub const GTH_LIMIT: usize = 2_000;

/// Solves a chain with one recurrent class, which contains state `pin`,
/// and says which method's answer it is.
///
/// A direct method's answer is checked: a distribution whose residual is
/// within [`TRUSTED_RESIDUAL`] (or the tolerance, if looser). One that is
/// not, or a factorization that breaks down, hands over to the next
/// method in turn, GTH on small chains and then Gauss–Seidel, so that a
/// solvable chain is never reported singular because one algorithm lost
/// its accuracy on it.
fn solve_class(
    ctmc: &Ctmc,
    pin: usize,
    method: Method,
    opts: &SolveOptions,
) -> Result<(Vec<f64>, usize, Method), SolveError> {
    if ctmc.len() == 1 {
        return Ok((vec![1.0], 0, method));
    }
    let trusted = TRUSTED_RESIDUAL.max(opts.tolerance);
    let attempt = |m: Method| -> Result<(Vec<f64>, usize), SolveError> {
        let (pi, its) = match m {
            Method::Emc => (emc(ctmc, pin)?, 0),
            Method::Direct | Method::Auto => (direct(ctmc, pin)?, 0),
            Method::Gth => (gth(ctmc)?, 0),
            Method::Iterative => return gauss_seidel(ctmc, opts),
        };
        if residual(ctmc, &pi) <= trusted {
            Ok((pi, its))
        } else {
            Err(SolveError::Singular)
        }
    };
    let first = match attempt(method) {
        Ok((pi, its)) => return Ok((pi, its, method)),
        // The iterative solver's verdict stands: it says how far it got.
        Err(e @ SolveError::NotConverged { .. }) if method == Method::Iterative => return Err(e),
        Err(e) => e,
    };
    let mut fallbacks = Vec::new();
    if ctmc.len() <= GTH_LIMIT {
        fallbacks.push(Method::Gth);
    }
    fallbacks.extend([Method::Iterative, Method::Direct, Method::Emc]);
    for m in fallbacks {
        if m == method || (m == Method::Direct && method == Method::Auto) {
            continue;
        }
        if let Ok((pi, its)) = attempt(m) {
            return Ok((pi, its, m));
        }
    }
    Err(first)
}

/// The steady state of an irreducible chain by the Grassmann–Taksar–Heyman
/// algorithm: states are eliminated from the last, each one's rates
/// redistributed over the rest by the probability of where it goes next.
/// Only additions, multiplications and divisions of non-negative numbers
/// occur, so no accuracy is lost to cancellation. Dense: at most
/// [`GTH_LIMIT`] states.
pub fn gth(ctmc: &Ctmc) -> Result<Vec<f64>, SolveError> {
    let n = ctmc.len();
    if n > GTH_LIMIT {
        return Err(SolveError::BadOptions(format!(
            "GTH is dense and solves at most {GTH_LIMIT} states; this class has {n}"
        )));
    }
    // a[i * n + j]: the rate from i to j, i ≠ j.
    let mut a = vec![0.0f64; n * n];
    for j in 0..n {
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            let i = ctmc.in_src[e] as usize;
            if i != j {
                a[i * n + j] += ctmc.in_rate[e];
            }
        }
    }
    for k in (1..n).rev() {
        let s: f64 = a[k * n..k * n + k].iter().sum();
        if !(s > 0.0 && s.is_finite()) {
            return Err(SolveError::Singular);
        }
        for i in 0..k {
            let f = a[i * n + k] / s;
            if f == 0.0 {
                continue;
            }
            let (head, tail) = a.split_at_mut(k * n);
            let row_k = &tail[..k];
            let row_i = &mut head[i * n..i * n + k];
            for (x, &y) in row_i.iter_mut().zip(row_k) {
                *x += f * y;
            }
        }
        for i in 0..k {
            a[i * n + k] /= s;
        }
    }
    let mut pi = vec![0.0; n];
    pi[0] = 1.0;
    for j in 1..n {
        pi[j] = (0..j).map(|i| pi[i] * a[i * n + j]).sum();
    }
    clean_distribution(pi)
}

/// `‖πQ‖∞ / max_i q_i`.
pub fn residual(ctmc: &Ctmc, pi: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    let mut qmax: f64 = 0.0;
    for j in 0..ctmc.len() {
        let mut s = -pi[j] * ctmc.exit_rate[j];
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            s += pi[ctmc.in_src[e] as usize] * ctmc.in_rate[e];
        }
        worst = worst.max(s.abs());
        qmax = qmax.max(ctmc.exit_rate[j]);
    }
    if qmax > 0.0 {
        worst / qmax
    } else {
        worst
    }
}

/// Gauss–Seidel / SOR for `πQ = 0`.
///
/// Stops when the scaled residual is within the tolerance *and* so is the
/// error estimated from the contraction rate ρ of successive sweeps,
/// `δ·ρ/(1 − ρ)`: on stiff chains a small residual alone can hide an error a
/// thousand times larger.
pub fn gauss_seidel(ctmc: &Ctmc, opts: &SolveOptions) -> Result<(Vec<f64>, usize), SolveError> {
    /// Sweeps of plain Gauss–Seidel before adaptive over-relaxation starts.
    const WARMUP: usize = 10;
    /// The over-relaxation tried; measured on Kanban N=4 to cut sweeps 4×.
    const TRIAL_OMEGA: f64 = 1.2;
    let n = ctmc.len();
    let mut pi = vec![1.0 / n as f64; n];
    let adaptive = opts.omega.is_none();
    let mut omega = opts.omega.unwrap_or(1.0);
    let mut snapshot: Option<Vec<f64>> = None;
    let mut switch_delta = f64::INFINITY;
    let mut prev_delta = f64::INFINITY;
    for it in 1..=opts.max_iterations {
        let mut delta: f64 = 0.0;
        for j in 0..n {
            let q = ctmc.exit_rate[j];
            if q == 0.0 {
                continue;
            }
            let (a, b) = (ctmc.in_ptr[j], ctmc.in_ptr[j + 1]);
            let mut s = 0.0;
            for (&i, &r) in ctmc.in_src[a..b].iter().zip(&ctmc.in_rate[a..b]) {
                s += pi[i as usize] * r;
            }
            let new = if omega == 1.0 {
                s / q
            } else {
                ((1.0 - omega) * pi[j] + omega * s / q).max(0.0)
            };
            delta = delta.max((new - pi[j]).abs());
            pi[j] = new;
        }
        let sum: f64 = pi.iter().sum();
        if !(sum.is_finite() && sum > 0.0) {
            return Err(SolveError::Singular);
        }
        pi.iter_mut().for_each(|x| *x /= sum);
        let delta = delta / sum;
        if adaptive && it == WARMUP {
            snapshot = Some(pi.clone());
            omega = TRIAL_OMEGA;
            switch_delta = delta;
            prev_delta = f64::INFINITY;
            continue;
        }
        if snapshot.is_some() && omega != 1.0 {
            // Over-relaxed sweeps oscillate before they settle; divergence
            // shows as changes growing well past those at the switch.
            if delta > 10.0 * switch_delta {
                // Over-relaxation is not contracting here: back to Gauss–Seidel
                // from the last iterate known to be sound.
                if let Some(s) = snapshot.take() {
                    pi = s;
                }
                omega = 1.0;
                prev_delta = f64::INFINITY;
                continue;
            }
        }
        let rho = (delta / prev_delta).min(0.999_999);
        prev_delta = delta;
        let error_estimate = delta * rho / (1.0 - rho);
        if error_estimate <= opts.tolerance
            && (it % 5 == 0 || it == opts.max_iterations)
            && residual(ctmc, &pi) <= opts.tolerance
        {
            return Ok((pi, it));
        }
    }
    Err(SolveError::NotConverged {
        residual: residual(ctmc, &pi),
        iterations: opts.max_iterations,
        tolerance: opts.tolerance,
    })
}

/// Solves `A x = e_pin` where `A` is given by `(row, col, value)` triplets
/// whose row `pin` has already been replaced by `x_pin = 1`.
///
/// Pinning one recurrent state keeps the system as sparse as the chain; the
/// textbook `Σπ = 1` row is dense and makes sparse LU fill in completely.
fn sparse_solve(n: usize, pin: usize, t: Vec<(usize, usize, f64)>) -> Result<Vec<f64>, SolveError> {
    let system = System::new(n, t);
    let mut b = Mat::<f64>::zeros(n, 1);
    b[(pin, 0)] = 1.0;
    let rhs = b.clone();
    system
        .solve_in_place(&mut b)
        .map_err(SolveError::Factorization)?;
    if system.residual(&b, &rhs, 0) > TRUSTED_RESIDUAL {
        return Err(SolveError::Singular);
    }
    Ok((0..n).map(|i| b[(i, 0)]).collect())
}

fn clean_distribution(mut x: Vec<f64>) -> Result<Vec<f64>, SolveError> {
    let sum: f64 = x.iter().sum();
    if !(sum.is_finite() && sum > 0.0) || x.iter().any(|&v| v < -1e-9 * sum.abs()) {
        return Err(SolveError::Singular);
    }
    x.iter_mut().for_each(|v| *v = v.max(0.0) / sum);
    Ok(x)
}

/// Sparse LU on `Qᵀ π = 0` with the equation of the recurrent state `pin`
/// replaced by `π_pin = 1`, then normalized.
pub fn direct(ctmc: &Ctmc, pin: usize) -> Result<Vec<f64>, SolveError> {
    let n = ctmc.len();
    let mut t = Vec::with_capacity(ctmc.transitions() + n);
    for j in 0..n {
        if j == pin {
            t.push((j, j, 1.0));
            continue;
        }
        t.push((j, j, -ctmc.exit_rate[j]));
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            t.push((j, ctmc.in_src[e] as usize, ctmc.in_rate[e]));
        }
    }
    clean_distribution(sparse_solve(n, pin, t)?)
}

/// The paper's method: `Y = Y·U′`, then `π_i ∝ y_i·m_i`; `pin` as in [`direct`].
pub fn emc(ctmc: &Ctmc, pin: usize) -> Result<Vec<f64>, SolveError> {
    let n = ctmc.len();
    let total: Vec<f64> = (0..n)
        .map(|i| ctmc.exit_rate[i] + ctmc.self_rate[i])
        .collect();
    if total.iter().any(|&q| q <= 0.0) {
        return Err(SolveError::Singular);
    }
    // Row j of (U′ᵀ − I): Σ_i y_i U′_ij − y_j = 0.
    let mut t = Vec::with_capacity(ctmc.transitions() + n);
    for j in 0..n {
        if j == pin {
            t.push((j, j, 1.0));
            continue;
        }
        t.push((j, j, ctmc.self_rate[j] / total[j] - 1.0));
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            let i = ctmc.in_src[e] as usize;
            t.push((j, i, ctmc.in_rate[e] / total[i]));
        }
    }
    let y = clean_distribution(sparse_solve(n, pin, t)?)?;
    let weighted: Vec<f64> = y.iter().zip(&total).map(|(y, q)| y / q).collect();
    clean_distribution(weighted)
}

/// [`transient_times`] by sparse LU, or `None` when the answer it gets is
/// not accurate.
fn transient_times_direct(ctmc: &Ctmc, transient: &[u32], alpha: &[f64]) -> Option<Vec<f64>> {
    let n = ctmc.len();
    let mut local = vec![usize::MAX; n];
    for (k, &s) in transient.iter().enumerate() {
        local[s as usize] = k;
    }
    let mut t = Vec::new();
    for (k, &j) in transient.iter().enumerate() {
        let j = j as usize;
        t.push((k, k, ctmc.exit_rate[j]));
        for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
            let i = local[ctmc.in_src[e] as usize];
            if i != usize::MAX {
                t.push((k, i, -ctmc.in_rate[e]));
            }
        }
    }
    let m = transient.len();
    let system = System::new(m, t);
    let mut b = Mat::<f64>::zeros(m, 1);
    for (k, &s) in transient.iter().enumerate() {
        b[(k, 0)] = alpha[s as usize];
    }
    let rhs = b.clone();
    system.solve_in_place(&mut b).ok()?;
    if system.residual(&b, &rhs, 0) > TRUSTED_RESIDUAL {
        return None;
    }
    let mut tau = vec![0.0; n];
    for (k, &s) in transient.iter().enumerate() {
        tau[s as usize] = b[(k, 0)].max(0.0);
    }
    Some(tau)
}

/// Expected time spent in each transient state (0 for recurrent states)
/// before reaching a recurrent class, from the initial distribution:
/// `τ_j·q_j = α_j + Σ_{i transient} τ_i·q_ij`.
fn transient_times(
    ctmc: &Ctmc,
    recurrent: &[bool],
    opts: &SolveOptions,
) -> Result<Vec<f64>, SolveError> {
    let n = ctmc.len();
    let transient: Vec<u32> = (0..n as u32).filter(|&s| !recurrent[s as usize]).collect();
    let mut tau = vec![0.0; n];
    if transient.is_empty() {
        return Ok(tau);
    }
    let mut alpha = vec![0.0; n];
    for &(s, p) in &ctmc.initial {
        alpha[s as usize] += p;
    }
    let direct = match opts.method {
        Method::Auto => transient.len() <= opts.direct_limit,
        Method::Iterative => false,
        Method::Emc | Method::Direct | Method::Gth => true,
    };
    if direct {
        if let Some(tau) = transient_times_direct(ctmc, &transient, &alpha) {
            return Ok(tau);
        }
        // Not accurate enough: Gauss–Seidel below, which always converges here.
    }
    // Gauss–Seidel on the transient block; it converges because every
    // transient state leaks probability towards the recurrent classes.
    let mut last = f64::INFINITY;
    for it in 1..=opts.max_iterations {
        let mut change: f64 = 0.0;
        let mut size: f64 = 0.0;
        for &j in &transient {
            let j = j as usize;
            let mut s = alpha[j];
            for e in ctmc.in_ptr[j]..ctmc.in_ptr[j + 1] {
                let i = ctmc.in_src[e] as usize;
                if !recurrent[i] {
                    s += tau[i] * ctmc.in_rate[e];
                }
            }
            let new = s / ctmc.exit_rate[j];
            change = change.max((new - tau[j]).abs());
            size = size.max(new.abs());
            tau[j] = new;
        }
        last = change / size.max(f64::MIN_POSITIVE);
        if last <= opts.tolerance && it > 1 {
            return Ok(tau);
        }
    }
    Err(SolveError::NotConverged {
        residual: last,
        iterations: opts.max_iterations,
        tolerance: opts.tolerance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two-state birth–death chain: π = (μ, λ)/(λ+μ).
    fn two_state(l: f64, m: f64) -> Ctmc {
        Ctmc::from_triples(2, &[(0, 1, l), (1, 0, m)], vec![(0, 1.0)])
    }

    #[test]
    fn all_three_methods_solve_a_two_state_chain() {
        let c = two_state(2.0, 3.0);
        for method in [Method::Emc, Method::Direct, Method::Iterative] {
            let opts = SolveOptions {
                method,
                ..SolveOptions::default()
            };
            let s = steady_state(&c, &opts).unwrap();
            assert!((s.pi[0] - 0.6).abs() < 1e-12, "{method:?} {:?}", s.pi);
            assert!(s.residual < 1e-12);
        }
    }

    #[test]
    fn self_loops_change_nothing() {
        let mut c = two_state(2.0, 3.0);
        c.self_rate[0] = 7.0;
        let s = emc(&c, 0).unwrap();
        assert!((s[0] - 0.6).abs() < 1e-12);
    }

    #[test]
    fn two_absorbing_states_split_by_race() {
        // 0 -> 1 at rate 1, 0 -> 2 at rate 3: absorbed in 2 w.p. 3/4; MTTA 1/4.
        let c = Ctmc::from_triples(3, &[(0, 1, 1.0), (0, 2, 3.0)], vec![(0, 1.0)]);
        let s = steady_state(&c, &SolveOptions::default()).unwrap();
        assert_eq!(s.classes.len(), 2);
        assert!((s.pi[2] - 0.75).abs() < 1e-14);
        assert!((s.mean_time_to_absorption.unwrap() - 0.25).abs() < 1e-14);
    }

    #[test]
    fn reducible_chain_mixes_its_recurrent_classes() {
        // 0 -> {1,2} (a cycle, 1<->2) or -> 3 (absorbing), equal rates.
        let c = Ctmc::from_triples(
            4,
            &[(0, 1, 1.0), (0, 3, 1.0), (1, 2, 1.0), (2, 1, 3.0)],
            vec![(0, 1.0)],
        );
        let s = steady_state(&c, &SolveOptions::default()).unwrap();
        assert_eq!(s.classes.len(), 2);
        assert!((s.pi[1] - 0.5 * 0.75).abs() < 1e-12);
        assert!((s.pi[2] - 0.5 * 0.25).abs() < 1e-12);
        assert!((s.pi[3] - 0.5).abs() < 1e-12);
        assert_eq!(s.mean_time_to_absorption, None);
    }

    #[test]
    fn iterative_solver_reports_non_convergence() {
        // A ring against the sweep order, with uneven rates: one sweep is not enough.
        let c = Ctmc::from_triples(
            4,
            &[
                (1, 0, 1.0),
                (2, 1, 100.0),
                (3, 2, 0.01),
                (0, 3, 5.0),
                (0, 2, 1.0),
            ],
            vec![(0, 1.0)],
        );
        let opts = SolveOptions {
            method: Method::Iterative,
            tolerance: 1e-15,
            max_iterations: 1,
            ..SolveOptions::default()
        };
        let r = gauss_seidel(&c, &opts);
        assert!(
            matches!(r, Err(SolveError::NotConverged { iterations: 1, .. })),
            "{r:?}"
        );
        let ok = gauss_seidel(&c, &SolveOptions::default()).unwrap().0;
        let exact = direct(&c, 0).unwrap();
        for (a, b) in ok.iter().zip(&exact) {
            assert!((a - b).abs() < 1e-11, "{a} vs {b}");
        }
    }
}
