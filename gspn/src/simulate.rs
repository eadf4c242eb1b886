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
use crate::firing::{firing_value, format_marking, FiringRule, TokenOverflow};
use crate::model::Net;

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
    /// A firing would take a place past 2^31 − 1 tokens, the limit
    /// exploration holds to as well.
    #[error("place `{place}` would exceed 2^31 - 1 tokens at time {time}: the net is unbounded or its counts are too large")]
    Unbounded {
        /// The place.
        place: String,
        /// When.
        time: f64,
    },
    /// More firings than [`SimulateOptions::max_firings`] before the horizon.
    #[error("the run needs more than {0} firings to reach the horizon; ask for a shorter --horizon or raise --max-firings")]
    TooManyFirings(u64),
    /// A measure's estimate is infinite or NaN.
    #[error("measure `{0}` evaluates to {1}: it divides by zero or overflows")]
    NotFinite(String, f64),
    /// The rates enabled in a marking add up past the largest float.
    #[error(
        "the rates out of marking {0} add up to more than 1.8e308; scale the net's rates down"
    )]
    RateOverflow(String),
}

/// The most batches a run may have: each holds a sum per atom and a count
/// per transition, and the confidence intervals gain nothing from more.
pub const MAX_BATCHES: usize = 10_000;

/// Simulation settings.
#[derive(Debug, Clone, Copy)]
pub struct SimulateOptions {
    /// Simulated time to run.
    pub horizon: f64,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
    /// Fraction of the horizon discarded before measuring.
    pub warmup_fraction: f64,
    /// Number of batches for the confidence intervals (2 to [`MAX_BATCHES`]).
    pub batches: usize,
    /// Firings after which the run stops with an error rather than go on
    /// towards a horizon it would take hours to reach.
    pub max_firings: u64,
}

impl Default for SimulateOptions {
    fn default() -> Self {
        Self {
            horizon: 10_000.0,
            seed: 1,
            warmup_fraction: 0.05,
            batches: 20,
            max_firings: 100_000_000,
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

/// How the window `[start, horizon]` is cut into batches.
struct Batches {
    /// Where batch `k` begins, for `k` in `0..=count`; the last entry is
    /// the horizon, so the last batch ends exactly there.
    bounds: Vec<f64>,
    len: f64,
}

impl Batches {
    fn new(opts: &SimulateOptions) -> Self {
        let start = opts.horizon * opts.warmup_fraction;
        let len = (opts.horizon - start) / opts.batches as f64;
        let mut bounds: Vec<f64> = (0..opts.batches).map(|k| start + k as f64 * len).collect();
        bounds.push(opts.horizon);
        Self { bounds, len }
    }

    fn count(&self) -> usize {
        self.bounds.len() - 1
    }

    /// The batch that time `t` falls in, or `None` during the warm-up:
    /// the last `k` with `bounds[k] <= t`, found from the division's
    /// guess and corrected against the bounds themselves, which rounding
    /// in the division can put on either side of `t`.
    fn of(&self, t: f64) -> Option<usize> {
        if t.is_nan() || t < self.bounds[0] {
            return None;
        }
        let last = self.count() - 1;
        let guess = ((t - self.bounds[0]) / self.len) as usize;
        let mut k = guess.min(last);
        while k < last && self.bounds[k + 1] <= t {
            k += 1;
        }
        while k > 0 && self.bounds[k] > t {
            k -= 1;
        }
        Some(k)
    }

    /// Adds atom values held over `[a, b)` to the batches the interval
    /// spans. Each step moves on to the next batch, so the loop ends
    /// however the bounds round.
    fn accrue(&self, atom_int: &mut [Vec<f64>], a: f64, b: f64, vals: &[f64]) {
        let mut a = a.max(self.bounds[0]);
        let Some(mut k) = self.of(a) else {
            return;
        };
        while a < b {
            let end = if k + 1 >= self.count() {
                b
            } else {
                self.bounds[k + 1].min(b)
            };
            for (x, v) in atom_int[k].iter_mut().zip(vals) {
                *x += v * (end - a);
            }
            a = end;
            k += 1;
        }
    }
}

/// Runs the token game on `net` and estimates `measures` and every throughput.
pub fn simulate(
    net: &Net,
    measures: &CompiledMeasures,
    opts: &SimulateOptions,
) -> Result<Simulation, SimulateError> {
    check_options(opts)?;
    let run = play(net, measures, opts)?;
    let (measures_out, throughput) = estimates(net, measures, opts, &run)?;
    Ok(Simulation {
        measures: measures_out,
        throughput,
        firings: run.firings,
        dead_at: run.dead_at,
    })
}

/// A finite positive horizon, 2 to [`MAX_BATCHES`] batches and a warm-up
/// fraction in `[0, 1)`.
fn check_options(opts: &SimulateOptions) -> Result<(), SimulateError> {
    if !(opts.horizon.is_finite() && opts.horizon > 0.0) {
        return Err(SimulateError::BadOptions(format!(
            "--horizon must be > 0, got {}",
            opts.horizon
        )));
    }
    if !(2..=MAX_BATCHES).contains(&opts.batches) || !(0.0..1.0).contains(&opts.warmup_fraction) {
        return Err(SimulateError::BadOptions(format!(
            "need 2 to {MAX_BATCHES} batches and a warm-up fraction in [0, 1), got {} and {}",
            opts.batches, opts.warmup_fraction
        )));
    }
    Ok(())
}

/// What a run of the token game recorded.
struct Played {
    /// Per batch: the time integral of each atom.
    atom_int: Vec<Vec<f64>>,
    /// Per batch: the firings of each transition.
    fired: Vec<Vec<u64>>,
    batch_len: f64,
    firings: u64,
    dead_at: Option<f64>,
}

/// Plays the token game up to the horizon, or to a dead marking.
fn play(
    net: &Net,
    measures: &CompiledMeasures,
    opts: &SimulateOptions,
) -> Result<Played, SimulateError> {
    let rule = FiringRule::new(net);
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let nt = net.transitions.len();
    let na = measures.atoms.len();
    let batches = Batches::new(opts);
    let mut atom_int = vec![vec![0.0; na]; opts.batches];
    let mut fired = vec![vec![0u64; nt]; opts.batches];
    let mut m = net.initial_marking();
    let mut now = 0.0;
    let mut firable = Vec::new();
    let mut weights = Vec::new();
    let mut values = Vec::new();
    let mut firings = 0u64;
    let mut dead_at = None;
    let mut in_a_row = 0usize;
    while now < opts.horizon {
        let vanishing = rule.firable(&m, &mut firable);
        let (largest, total) = scaled_values(net, &firable, &m, &mut weights);
        if !vanishing {
            in_a_row = 0;
            values.clear();
            values.extend(measures.atoms.iter().map(|a| a.eval(&m)));
            if firable.is_empty() {
                batches.accrue(&mut atom_int, now, opts.horizon, &values);
                dead_at = Some(now);
                break;
            }
            let rate = total * largest;
            if !rate.is_finite() {
                return Err(SimulateError::RateOverflow(format_marking(net, &m)));
            }
            let dt = -(1.0 - rng.gen::<f64>()).ln() / rate;
            let until = (now + dt).min(opts.horizon);
            batches.accrue(&mut atom_int, now, until, &values);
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
        if firings >= opts.max_firings {
            return Err(SimulateError::TooManyFirings(opts.max_firings));
        }
        let chosen = choose(&firable, &weights, rng.gen::<f64>() * total);
        rule.fire(net, chosen, &mut m)
            .map_err(|TokenOverflow { place }| SimulateError::Unbounded {
                place: net.places[place].name.clone(),
                time: now,
            })?;
        firings += 1;
        if let Some(k) = batches.of(now) {
            fired[k][chosen as usize] += 1;
        }
    }
    Ok(Played {
        atom_int,
        fired,
        batch_len: batches.len,
        firings,
        dead_at,
    })
}

/// Fills `weights` with the weights or rates of `firable` in `m`, each
/// over the largest, so that their sum cannot overflow; returns the
/// largest and the sum, for the total rate to be scaled back for the
/// sojourn time.
fn scaled_values(net: &Net, firable: &[u32], m: &[u32], weights: &mut Vec<f64>) -> (f64, f64) {
    weights.clear();
    weights.extend(firable.iter().map(|&t| firing_value(net, t as usize, m)));
    let largest = weights.iter().copied().fold(0.0, f64::max);
    weights.iter_mut().for_each(|w| *w /= largest);
    let total: f64 = weights.iter().sum();
    (largest, total)
}

/// The transition that `pick`, drawn uniformly below the sum of
/// `weights`, falls on.
fn choose(firable: &[u32], weights: &[f64], mut pick: f64) -> u32 {
    let mut chosen = firable[firable.len() - 1];
    for (&t, &w) in firable.iter().zip(weights) {
        if pick < w {
            chosen = t;
            break;
        }
        pick -= w;
    }
    chosen
}

/// Estimates by name.
type Named = Vec<(String, Estimate)>;

/// Each measure's estimate and each transition's throughput, from the
/// batch means of `run`; an error if a measure's is not finite.
fn estimates(
    net: &Net,
    measures: &CompiledMeasures,
    opts: &SimulateOptions,
    run: &Played,
) -> Result<(Named, Named), SimulateError> {
    let batch_len = run.batch_len;
    let per_batch_atoms: Vec<Vec<f64>> = run
        .atom_int
        .iter()
        .map(|b| b.iter().map(|x| x / batch_len).collect())
        .collect();
    let per_batch_x: Vec<Vec<f64>> = run
        .fired
        .iter()
        .map(|b| b.iter().map(|&c| c as f64 / batch_len).collect())
        .collect();
    let measures_out: Vec<(String, Estimate)> = (0..measures.measures.len())
        .map(|i| {
            let samples: Vec<f64> = (0..opts.batches)
                .map(|k| measures.eval(i, &per_batch_atoms[k], &|t| per_batch_x[k][t]))
                .collect();
            (measures.measures[i].0.clone(), estimate(&samples))
        })
        .collect();
    if let Some((name, e)) = measures_out
        .iter()
        .find(|(_, e): &&(String, Estimate)| !e.mean.is_finite())
    {
        return Err(SimulateError::NotFinite(name.clone(), e.mean));
    }
    let throughput = (0..net.transitions.len())
        .map(|t| {
            let samples: Vec<f64> = per_batch_x.iter().map(|b| b[t]).collect();
            (net.transitions[t].name.clone(), estimate(&samples))
        })
        .collect();
    Ok((measures_out, throughput))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{NetBuilder, MAX_TOKENS};

    /// One token that moves p → q at rate 1 and back at rate 3.
    fn flip_flop() -> Net {
        let mut b = NetBuilder::new("flip_flop");
        let p = b.place("p", 1);
        let q = b.place("q", 0);
        let t = b.timed("t", 1.0);
        b.input(t, p, 1).output(t, q, 1);
        let u = b.timed("u", 3.0);
        b.input(u, q, 1).output(u, p, 1);
        b.build().unwrap()
    }

    fn measures(net: &Net) -> CompiledMeasures {
        let mut c = CompiledMeasures::default();
        c.add("q", "E(q)", &|n| net.place_index(n), &|n| {
            net.transition_index(n)
        })
        .unwrap();
        c
    }

    #[test]
    fn a_time_that_rounds_onto_a_batch_bound_moves_on_to_the_next_batch() {
        // Horizon 10, warm-up 5%, 20 batches: (a - 0.5) / 0.475 rounds to
        // 2.9999999999999996 at a = 1.9249999999999998, where batch 2's
        // computed end is a itself.
        let opts = SimulateOptions {
            horizon: 10.0,
            ..SimulateOptions::default()
        };
        let b = Batches::new(&opts);
        let a = 1.924_999_999_999_999_8;
        let mut sums = vec![vec![0.0]; 20];
        b.accrue(&mut sums, a, 2.5, &[1.0]);
        let total: f64 = sums.iter().map(|s| s[0]).sum();
        assert!((total - (2.5 - a)).abs() < 1e-15, "{total}");
        assert_eq!(b.of(b.bounds[3]), Some(3));
        assert_eq!(b.of(0.1), None);
        assert_eq!(b.of(10.0), Some(19));
    }

    #[test]
    fn simulate_horizon_ten_terminates() {
        let net = flip_flop();
        let m = measures(&net);
        // The README's own call, and a sweep of horizons and batch counts
        // whose bounds round every which way.
        for horizon in [5.0, 10.0, 20.0, 0.3, 1e-3, 7.7, 123.456] {
            for batches in [2, 3, 7, 20, 100] {
                let opts = SimulateOptions {
                    horizon,
                    batches,
                    seed: 7,
                    ..SimulateOptions::default()
                };
                let s = simulate(&net, &m, &opts).unwrap();
                assert!(s.measures[0].1.mean.is_finite(), "{horizon} {batches}");
            }
        }
        // And the long-run answer: E(q) = 1/4.
        let opts = SimulateOptions {
            horizon: 20_000.0,
            ..SimulateOptions::default()
        };
        let e = simulate(&net, &m, &opts).unwrap().measures[0].1;
        assert!(
            (e.mean - 0.25).abs() < 3.0 * e.half_width.max(1e-3),
            "{e:?}"
        );
    }

    #[test]
    fn the_token_game_refuses_to_wrap_a_count_past_2_to_the_31() {
        let mut b = NetBuilder::new("wrap");
        let a = b.place("A", MAX_TOKENS);
        let t = b.timed("src", 1.0);
        b.output(t, a, 1);
        let net = b.build().unwrap();
        let err = simulate(&net, &measures_none(), &SimulateOptions::default()).unwrap_err();
        assert!(
            matches!(err, SimulateError::Unbounded { ref place, .. } if place == "A"),
            "{err}"
        );
    }

    fn measures_none() -> CompiledMeasures {
        CompiledMeasures::default()
    }

    #[test]
    fn endless_runs_stop_at_the_firing_limit_and_huge_batch_counts_are_refused() {
        let net = flip_flop();
        let opts = SimulateOptions {
            horizon: 1e300,
            max_firings: 10_000,
            ..SimulateOptions::default()
        };
        let err = simulate(&net, &measures_none(), &opts).unwrap_err();
        assert_eq!(err, SimulateError::TooManyFirings(10_000));
        for batches in [0, 1, MAX_BATCHES + 1, 100_000_000] {
            let opts = SimulateOptions {
                batches,
                ..SimulateOptions::default()
            };
            let err = simulate(&net, &measures_none(), &opts).unwrap_err();
            assert!(matches!(err, SimulateError::BadOptions(_)), "{batches}");
        }
        for warmup_fraction in [f64::NAN, -0.1, 1.0] {
            let opts = SimulateOptions {
                warmup_fraction,
                ..SimulateOptions::default()
            };
            assert!(simulate(&net, &measures_none(), &opts).is_err());
        }
    }

    #[test]
    fn immediate_weights_whose_sum_overflows_still_split_evenly_in_the_token_game() {
        let mut b = NetBuilder::new("heavy");
        let p = b.place("p", 1);
        let x = b.place("x", 0);
        let y = b.place("y", 0);
        for (name, to) in [("a", x), ("b", y)] {
            let t = b.transition(
                name,
                crate::model::Timing::Immediate {
                    weight: f64::MAX,
                    priority: 1,
                },
            );
            b.input(t, p, 1).output(t, to, 1);
        }
        for (name, from) in [("ra", x), ("rb", y)] {
            let t = b.timed(name, 1.0);
            b.input(t, from, 1).output(t, p, 1);
        }
        let net = b.build().unwrap();
        let opts = SimulateOptions {
            horizon: 20_000.0,
            ..SimulateOptions::default()
        };
        let s = simulate(&net, &measures_none(), &opts).unwrap();
        let x = |n: &str| s.throughput.iter().find(|(t, _)| t == n).unwrap().1.mean;
        assert!(
            (x("a") - 0.5).abs() < 0.05 && (x("b") - 0.5).abs() < 0.05,
            "{} {}",
            x("a"),
            x("b")
        );
    }
}
