//! The token game: a seeded stochastic simulation with the analytic firing
//! semantics (the same [`FiringRule`] the state-space explorer uses).
//!
//! Estimates are long-run time averages over `[warmup, horizon]`, with 95 %
//! confidence intervals by the method of batch means: the window is cut into
//! equal batches, each batch gives one estimate, and the spread of the batch
//! estimates gives the Student-t interval. The same seed gives the same run.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::expr::CompiledMeasures;
use crate::model::Net;
use crate::reach::{firing_value, format_marking, FiringRule};

/// Why a simulation stopped.
#[derive(Debug, Error, PartialEq)]
pub enum SimulateError {
    /// Immediate transitions kept firing without time passing.
    #[error(
        "timeless trap: {0} immediate firings in a row without reaching a tangible marking, at {1}"
    )]
    TimelessTrap(usize, String),
    /// A bad horizon or batch count.
    #[error("{0}")]
    BadOptions(String),
}

/// Simulation settings.
#[derive(Debug, Clone, Copy)]
pub struct SimulateOptions {
    /// Simulated time to run.
    pub horizon: f64,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
    /// Fraction of the horizon discarded before measuring.
    pub warmup_fraction: f64,
    /// Number of batches for the confidence intervals (at least 2).
    pub batches: usize,
}

impl Default for SimulateOptions {
    fn default() -> Self {
        Self {
            horizon: 10_000.0,
            seed: 1,
            warmup_fraction: 0.05,
            batches: 20,
        }
    }
}

/// An estimate with its 95 % confidence half-width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The point estimate (mean of the batch estimates).
    pub mean: f64,
    /// Half-width of the 95 % confidence interval.
    pub half_width: f64,
}

/// What a run estimated.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// Named measures.
    pub measures: Vec<(String, Estimate)>,
    /// Throughput of every transition.
    pub throughput: Vec<(String, Estimate)>,
    /// Firings simulated.
    pub firings: u64,
    /// Whether the run ended in a dead marking, and when.
    pub dead_at: Option<f64>,
}

/// Student-t 0.975 quantile for `dof` degrees of freedom.
fn t975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    TABLE.get(dof.saturating_sub(1)).copied().unwrap_or(1.96)
}

fn estimate(samples: &[f64]) -> Estimate {
    let b = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / b;
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (b - 1.0);
    Estimate {
        mean,
        half_width: t975(samples.len() - 1) * (var / b).sqrt(),
    }
}

/// Runs the token game on `net` and estimates `measures` and every throughput.
pub fn simulate(
    net: &Net,
    measures: &CompiledMeasures,
    opts: &SimulateOptions,
) -> Result<Simulation, SimulateError> {
    if !(opts.horizon.is_finite() && opts.horizon > 0.0) {
        return Err(SimulateError::BadOptions(format!(
            "--horizon must be > 0, got {}",
            opts.horizon
        )));
    }
    if opts.batches < 2 || !(0.0..1.0).contains(&opts.warmup_fraction) {
        return Err(SimulateError::BadOptions(
            "need at least 2 batches and a warm-up fraction in [0, 1)".into(),
        ));
    }
    let rule = FiringRule::new(net);
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let nt = net.transitions.len();
    let na = measures.atoms.len();
    let start = opts.horizon * opts.warmup_fraction;
    let batch_len = (opts.horizon - start) / opts.batches as f64;
    // Per batch: time integral of each atom, and firing counts.
    let mut atom_int = vec![vec![0.0; na]; opts.batches];
    let mut fired = vec![vec![0u64; nt]; opts.batches];
    let mut m = net.initial_marking();
    let mut now = 0.0;
    let mut firable = Vec::new();
    let mut values = Vec::new();
    let mut firings = 0u64;
    let mut dead_at = None;
    let mut in_a_row = 0usize;
    let batch_of = |t: f64| -> Option<usize> {
        (t >= start).then(|| (((t - start) / batch_len) as usize).min(opts.batches - 1))
    };
    // Adds atom values over [a, b) to the batches it spans.
    let accrue = |atom_int: &mut Vec<Vec<f64>>, a: f64, b: f64, vals: &[f64]| {
        let mut a = a.max(start);
        while a < b {
            let k = ((a - start) / batch_len) as usize;
            let k = k.min(opts.batches - 1);
            let end = (start + (k + 1) as f64 * batch_len).min(b);
            let end = if k == opts.batches - 1 { b } else { end };
            for (x, v) in atom_int[k].iter_mut().zip(vals) {
                *x += v * (end - a);
            }
            a = end;
        }
    };
    while now < opts.horizon {
        let vanishing = rule.firable(&m, &mut firable);
        let weights: Vec<f64> = firable
            .iter()
            .map(|&t| firing_value(net, t as usize, &m))
            .collect();
        let total: f64 = weights.iter().sum();
        if !vanishing {
            in_a_row = 0;
            values.clear();
            values.extend(measures.atoms.iter().map(|a| a.eval(&m)));
            if firable.is_empty() {
                accrue(&mut atom_int, now, opts.horizon, &values);
                dead_at = Some(now);
                break;
            }
            let dt = -(1.0 - rng.gen::<f64>()).ln() / total;
            let until = (now + dt).min(opts.horizon);
            accrue(&mut atom_int, now, until, &values);
            now += dt;
            if now >= opts.horizon {
                break;
            }
        } else {
            in_a_row += 1;
            if in_a_row > 1_000_000 {
                return Err(SimulateError::TimelessTrap(
                    in_a_row,
                    format_marking(net, &m),
                ));
            }
        }
        let mut pick = rng.gen::<f64>() * total;
        let mut chosen = firable[firable.len() - 1];
        for (&t, &w) in firable.iter().zip(&weights) {
            if pick < w {
                chosen = t;
                break;
            }
            pick -= w;
        }
        rule.fire(net, chosen, &mut m);
        firings += 1;
        if let Some(k) = batch_of(now) {
            fired[k][chosen as usize] += 1;
        }
    }
    let per_batch_atoms: Vec<Vec<f64>> = atom_int
        .iter()
        .map(|b| b.iter().map(|x| x / batch_len).collect())
        .collect();
    let per_batch_x: Vec<Vec<f64>> = fired
        .iter()
        .map(|b| b.iter().map(|&c| c as f64 / batch_len).collect())
        .collect();
    let measures_out = (0..measures.measures.len())
        .map(|i| {
            let samples: Vec<f64> = (0..opts.batches)
                .map(|k| measures.eval(i, &per_batch_atoms[k], &|t| per_batch_x[k][t]))
                .collect();
            (measures.measures[i].0.clone(), estimate(&samples))
        })
        .collect();
    let throughput = (0..nt)
        .map(|t| {
            let samples: Vec<f64> = per_batch_x.iter().map(|b| b[t]).collect();
            (net.transitions[t].name.clone(), estimate(&samples))
        })
        .collect();
    Ok(Simulation {
        measures: measures_out,
        throughput,
        firings,
        dead_at,
    })
}
