//! The whole steady-state pipeline: explore, eliminate vanishing markings,
//! solve, and evaluate the standard and the declared measures.

use std::time::Instant;

use thiserror::Error;

use crate::ctmc::{self, CtmcError, TangibleChain};
use crate::expr::{CompiledMeasures, ExprError};
use crate::firing::{firing_value, format_marking, FiringRule};
use crate::model::Net;
use crate::reach::{self, ExploreOptions, ReachError};
use crate::solve::{self, SolveError, SolveOptions, SteadyState};

/// Anything that can go wrong between a valid net and its measures.
#[derive(Debug, Error)]
pub enum AnalysisError {
    /// Exploration failed.
    #[error(transparent)]
    Reach(#[from] ReachError),
    /// Vanishing elimination failed.
    #[error(transparent)]
    Ctmc(#[from] CtmcError),
    /// A solver failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// A measure does not compile.
    #[error("measure `{name}`: {error}")]
    Measure {
        /// The measure.
        name: String,
        /// Why.
        error: ExprError,
    },
    /// A measure's value is infinite or NaN: it divides by zero (or by a
    /// probability or mean that is 0), or overflows.
    #[error("measure `{name}` evaluates to {value}: it divides by zero or overflows")]
    NotFinite {
        /// The measure.
        name: String,
        /// Its value.
        value: f64,
    },
}

/// Refuses measure values that are not finite, naming the first.
pub fn check_finite(measures: &[(String, f64)]) -> Result<(), AnalysisError> {
    match measures.iter().find(|(_, v)| !v.is_finite()) {
        Some((name, value)) => Err(AnalysisError::NotFinite {
            name: name.clone(),
            value: *value,
        }),
        None => Ok(()),
    }
}

/// Options for [`analyze`].
#[derive(Debug, Clone, Default)]
pub struct AnalysisOptions {
    /// Exploration limits.
    pub explore: ExploreOptions,
    /// Solver choice and tolerances.
    pub solve: SolveOptions,
    /// Measures beyond those declared in the net: `(name, expression)`.
    pub measures: Vec<(String, String)>,
}

/// Results of a steady-state analysis.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// Markings explored.
    pub reachable: usize,
    /// Tangible markings (CTMC states).
    pub tangible: usize,
    /// Vanishing markings eliminated.
    pub vanishing: usize,
    /// Edges of the reachability graph.
    pub graph_edges: usize,
    /// Transitions of the CTMC.
    pub ctmc_transitions: usize,
    /// Dead markings, formatted.
    pub dead: Vec<String>,
    /// Place name and P(m(p) ≥ 1).
    pub place_marked: Vec<(String, f64)>,
    /// Place name and E[m(p)].
    pub mean_tokens: Vec<(String, f64)>,
    /// Transition name and firings per unit time.
    pub throughput: Vec<(String, f64)>,
    /// Declared and requested measures.
    pub measures: Vec<(String, f64)>,
    /// The solver's account of itself.
    pub steady: SteadyState,
    /// Tangible markings, formatted, with their probability.
    pub distribution: Vec<(String, f64)>,
    /// Seconds spent exploring and eliminating.
    pub explore_s: f64,
    /// Of which: seconds spent exploring the reachability graph alone.
    pub reachability_s: f64,
    /// The processor time that exploration took, where the platform
    /// reports it: in user code, and in the kernel, which on a fresh
    /// process is mostly supplying zeroed pages.
    pub reachability_cpu: Option<CpuTime>,
    /// Seconds spent solving and evaluating measures.
    pub solve_s: f64,
    /// Bytes used by the packed tangible markings.
    pub marking_bytes: usize,
    /// Bytes the exploration held at its end: state table, markings, edges.
    pub exploration_bytes: usize,
}

/// Processor time, in seconds: in user code, and in the kernel on the
/// program's behalf.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CpuTime {
    /// In user code.
    pub user_s: f64,
    /// In the kernel.
    pub system_s: f64,
}

impl CpuTime {
    /// The processor time of the whole process so far, on Linux; `None`
    /// elsewhere.
    pub fn of_process() -> Option<Self> {
        #[cfg(target_os = "linux")]
        {
            let mut usage = std::mem::MaybeUninit::<libc::rusage>::uninit();
            // SAFETY: getrusage writes the whole struct when it returns 0,
            // and it is read only then.
            let usage = unsafe {
                if libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) != 0 {
                    return None;
                }
                usage.assume_init()
            };
            let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
            Some(Self {
                user_s: secs(usage.ru_utime),
                system_s: secs(usage.ru_stime),
            })
        }
        #[cfg(not(target_os = "linux"))]
        None
    }

    /// The time spent since `earlier`.
    pub fn since(self, earlier: Self) -> Self {
        Self {
            user_s: self.user_s - earlier.user_s,
            system_s: self.system_s - earlier.system_s,
        }
    }
}

/// Compiles the net's declared measures and `extra`.
pub fn compile_measures(
    net: &Net,
    extra: &[(String, String)],
) -> Result<CompiledMeasures, AnalysisError> {
    let mut c = CompiledMeasures::default();
    let place = |n: &str| net.place_index(n);
    let transition = |n: &str| net.transition_index(n);
    let all = net
        .measures
        .iter()
        .map(|m| (m.name.as_str(), m.expr.as_str()))
        .chain(extra.iter().map(|(n, e)| (n.as_str(), e.as_str())));
    for (name, expr) in all {
        c.add(name, expr, &place, &transition)
            .map_err(|error| AnalysisError::Measure {
                name: name.to_string(),
                error,
            })?;
    }
    Ok(c)
}

/// Explores and eliminates: the tangible chain of `net`.
pub fn tangible_chain(net: &Net, opts: ExploreOptions) -> Result<TangibleChain, AnalysisError> {
    let rg = reach::explore(net, opts)?;
    Ok(ctmc::build(net, rg)?)
}

/// Steady-state analysis of `net`.
pub fn analyze(net: &Net, opts: &AnalysisOptions) -> Result<Analysis, AnalysisError> {
    let measures = compile_measures(net, &opts.measures)?;
    let t0 = Instant::now();
    let cpu0 = CpuTime::of_process();
    let rg = reach::explore(net, opts.explore)?;
    let reachability_s = t0.elapsed().as_secs_f64();
    let reachability_cpu = CpuTime::of_process()
        .zip(cpu0)
        .map(|(now, then)| now.since(then));
    let exploration_bytes = rg.peak_bytes;
    let chain = ctmc::build(net, rg)?;
    let explore_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let steady = solve::steady_state(&chain.ctmc, &opts.solve)?;
    let r = evaluate(net, &chain, &steady.pi, &measures);
    check_finite(&r.measures)?;
    let solve_s = t1.elapsed().as_secs_f64();
    let distribution = if chain.ctmc.len() <= 10_000 {
        (0..chain.ctmc.len())
            .map(|i| (format_marking(net, &chain.markings.get(i)), steady.pi[i]))
            .collect()
    } else {
        Vec::new()
    };
    Ok(Analysis {
        reachable: chain.reachable,
        tangible: chain.ctmc.len(),
        vanishing: chain.vanishing,
        graph_edges: chain.graph_edges,
        ctmc_transitions: chain.ctmc.transitions(),
        dead: chain
            .dead
            .iter()
            .map(|&i| format_marking(net, &chain.markings.get(i as usize)))
            .collect(),
        place_marked: r.place_marked,
        mean_tokens: r.mean_tokens,
        throughput: r.throughput,
        measures: r.measures,
        steady,
        distribution,
        explore_s,
        reachability_s,
        reachability_cpu,
        solve_s,
        marking_bytes: chain.markings.bytes(),
        exploration_bytes,
    })
}

/// Measures evaluated on a distribution over tangible markings.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// Place name and P(m(p) ≥ 1).
    pub place_marked: Vec<(String, f64)>,
    /// Place name and E[m(p)].
    pub mean_tokens: Vec<(String, f64)>,
    /// Transition name and firings per unit time.
    pub throughput: Vec<(String, f64)>,
    /// Named measures.
    pub measures: Vec<(String, f64)>,
}

/// Evaluates every standard measure and `measures` on the distribution `pi`.
pub fn evaluate(
    net: &Net,
    chain: &TangibleChain,
    pi: &[f64],
    measures: &CompiledMeasures,
) -> Evaluated {
    let np = net.places.len();
    let nt = net.transitions.len();
    let rule = FiringRule::new(net);
    let mut marked = vec![0.0; np];
    let mut mean = vec![0.0; np];
    let mut x = vec![0.0; nt];
    let mut atoms = vec![0.0; measures.atoms.len()];
    let mut m = vec![0u32; np];
    let mut firable = Vec::new();
    for (i, &p) in pi.iter().enumerate() {
        if p == 0.0 {
            continue;
        }
        chain.markings.decode_into(i, &mut m);
        for (k, &v) in m.iter().enumerate() {
            if v > 0 {
                marked[k] += p;
                mean[k] += p * f64::from(v);
            }
        }
        rule.firable(&m, &mut firable);
        for &t in &firable {
            x[t as usize] += p * firing_value(net, t as usize, &m);
        }
        for (a, atom) in atoms.iter_mut().zip(&measures.atoms) {
            *a += p * atom.eval(&m);
        }
    }
    let imm = chain.flow.immediate_throughput(pi, nt);
    for (t, tr) in net.transitions.iter().enumerate() {
        if tr.is_immediate() {
            x[t] = imm[t];
        }
    }
    let names = |v: Vec<f64>, f: &dyn Fn(usize) -> String| -> Vec<(String, f64)> {
        v.into_iter().enumerate().map(|(i, y)| (f(i), y)).collect()
    };
    let place_name = |i: usize| net.places[i].name.clone();
    let tr_name = |i: usize| net.transitions[i].name.clone();
    let values: Vec<(String, f64)> = (0..measures.measures.len())
        .map(|i| {
            (
                measures.measures[i].0.clone(),
                measures.eval(i, &atoms, &|t| x[t]),
            )
        })
        .collect();
    Evaluated {
        place_marked: names(marked, &place_name),
        mean_tokens: names(mean, &place_name),
        throughput: names(x, &tr_name),
        measures: values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{NetBuilder, Timing};
    use crate::solve::Method;

    fn immediate(weight: f64) -> Timing {
        Timing::Immediate {
            weight,
            priority: 1,
        }
    }

    /// P0 (n tokens) → P1 by `fast` (3) and `slow` (1), P1 → P2 by the
    /// immediate `hop`, P2 → P0 by `back` (2): a birth–death chain on the
    /// tokens j in P2 with π_j ∝ 2^j, so its probabilities span 2^n.
    fn zero_pivot_net(n: u32) -> Net {
        let mut b = NetBuilder::new("zero_pivot");
        let p0 = b.place("P0", n);
        let p1 = b.place("P1", 0);
        let p2 = b.place("P2", 0);
        let fast = b.timed("fast", 3.0);
        b.input(fast, p0, 1).output(fast, p1, 1);
        let slow = b.timed("slow", 1.0);
        b.input(slow, p0, 1).output(slow, p1, 1);
        let hop = b.transition("hop", immediate(1.0));
        b.input(hop, p1, 1).output(hop, p2, 1);
        let back = b.timed("back", 2.0);
        b.input(back, p2, 1).output(back, p0, 1);
        b.build().unwrap()
    }

    fn with(method: Method, measures: &[(&str, &str)]) -> AnalysisOptions {
        AnalysisOptions {
            solve: SolveOptions {
                method,
                ..SolveOptions::default()
            },
            measures: measures
                .iter()
                .map(|(n, e)| (n.to_string(), e.to_string()))
                .collect(),
            ..AnalysisOptions::default()
        }
    }

    fn measure(r: &Analysis, name: &str) -> f64 {
        r.measures.iter().find(|(n, _)| n == name).unwrap().1
    }

    #[test]
    fn a_measure_that_divides_by_zero_is_a_clear_error() {
        let net = zero_pivot_net(3);
        for expr in [
            "1/0",
            "P(P0 > 0) / P(P1 > 0)",
            "E(P0 / P1)",
            "0/0",
            "1e308 * 1e308",
        ] {
            let err = analyze(&net, &with(Method::Auto, &[("ratio", expr)])).unwrap_err();
            assert!(
                matches!(err, AnalysisError::NotFinite { ref name, .. } if name == "ratio"),
                "{expr}: {err}"
            );
        }
        assert!(analyze(&net, &with(Method::Auto, &[("ok", "P(P0 > 0) / 2")])).is_ok());
    }

    #[test]
    fn direct_solver_pivots_past_an_exact_zero() {
        for n in [40u32, 55, 60, 63, 64, 65, 100, 200] {
            let net = zero_pivot_net(n);
            // π_j = 2^j / (2^(n+1) − 1): all tokens in P0 is the rarest marking.
            let all_in_p0 = 1.0 / (2f64.powi(n as i32 + 1) - 1.0);
            let mean_p2 = (0..=n)
                .map(|j| f64::from(j) * 2f64.powi(j as i32))
                .sum::<f64>()
                * all_in_p0;
            for method in [Method::Auto, Method::Direct, Method::Emc, Method::Iterative] {
                let r = analyze(
                    &net,
                    &with(
                        method,
                        &[
                            ("rare", "P(P0 = N)".replace('N', &n.to_string()).as_str()),
                            ("p2", "E(P2)"),
                        ],
                    ),
                )
                .unwrap_or_else(|e| panic!("{n} tokens, {method:?}: {e}"));
                assert_eq!(r.tangible, n as usize + 1);
                let p2 = measure(&r, "p2");
                assert!(
                    (p2 - mean_p2).abs() < 1e-9 * mean_p2,
                    "{n}, {method:?}: {p2} vs {mean_p2}"
                );
                // The rarest probability, to within rounding of the largest.
                let rare = measure(&r, "rare");
                assert!(
                    (rare - all_in_p0).abs() < 1e-14,
                    "{n}, {method:?}: {rare:e} vs {all_in_p0:e}"
                );
            }
        }
    }

    #[test]
    fn immediate_weights_whose_sum_overflows_still_split_evenly() {
        // t moves the token to a vanishing marking where `a` and `b`, of
        // weight 1e308 or f64::MAX each, share it; `ra`, `rb` bring it back.
        for w in [1e308, f64::MAX, 1e-308, 5e-324] {
            let mut bld = NetBuilder::new("heavy");
            let p = bld.place("p", 1);
            let q = bld.place("q", 0);
            let x = bld.place("x", 0);
            let y = bld.place("y", 0);
            let t = bld.timed("t", 1.0);
            bld.input(t, p, 1).output(t, q, 1);
            let a = bld.transition("a", immediate(w));
            bld.input(a, q, 1).output(a, x, 1);
            let b = bld.transition("b", immediate(w));
            bld.input(b, q, 1).output(b, y, 1);
            let ra = bld.timed("ra", 1.0);
            bld.input(ra, x, 1).output(ra, p, 1);
            let rb = bld.timed("rb", 1.0);
            bld.input(rb, y, 1).output(rb, p, 1);
            let net = bld.build().unwrap();
            let r = analyze(&net, &with(Method::Auto, &[("x", "E(x)"), ("y", "E(y)")]))
                .unwrap_or_else(|e| panic!("{w:e}: {e}"));
            let (ex, ey) = (measure(&r, "x"), measure(&r, "y"));
            assert!(
                (ex - 0.25).abs() < 1e-12 && (ey - 0.25).abs() < 1e-12,
                "{w:e}: {ex} {ey}"
            );
            let xa = r.throughput.iter().find(|(n, _)| n == "a").unwrap().1;
            assert!((xa - 0.25).abs() < 1e-12, "{w:e}: X(a) = {xa}");
        }
    }

    #[test]
    fn rates_whose_sum_overflows_are_a_clear_error() {
        let mut b = NetBuilder::new("fast");
        let p = b.place("p", 1);
        let q = b.place("q", 0);
        for name in ["t1", "t2"] {
            let t = b.timed(name, f64::MAX);
            b.input(t, p, 1).output(t, q, 1);
        }
        let back = b.timed("back", 1.0);
        b.input(back, q, 1).output(back, p, 1);
        let err = analyze(&b.build().unwrap(), &AnalysisOptions::default()).unwrap_err();
        assert!(err.to_string().contains("add up to more than"), "{err}");
    }

    /// R0 (n tokens) → R1 → R2 → R0, all immediate, with an optional timed
    /// way out of R0 at a lower... no: an immediate `out` of priority
    /// `exit_priority`, when given, moves a token from R0 to a tangible sink.
    fn ring(n: u32, exit: bool) -> Net {
        let mut b = NetBuilder::new("ring");
        let r: Vec<usize> = (0..3)
            .map(|i| b.place(format!("R{i}"), if i == 0 { n } else { 0 }))
            .collect();
        for i in 0..3 {
            let t = b.transition(format!("t{i}"), immediate(1.0));
            b.input(t, r[i], 1).output(t, r[(i + 1) % 3], 1);
        }
        if exit {
            let out = b.place("out", 0);
            let t = b.transition("leave", immediate(0.5));
            b.input(t, r[0], 1).output(t, out, 1);
            let back = b.timed("back", 1.0);
            b.input(back, out, n).output(back, r[0], n);
        }
        b.build().unwrap()
    }

    #[test]
    fn a_large_timeless_trap_is_found_before_anything_dense_is_allocated() {
        let started = Instant::now();
        let err = analyze(&ring(300, false), &AnalysisOptions::default()).unwrap_err();
        assert!(
            matches!(
                err,
                AnalysisError::Ctmc(CtmcError::TimelessTrap { count: 45_451, .. })
            ),
            "{err}"
        );
        assert!(started.elapsed().as_secs() < 30);
    }

    #[test]
    fn a_large_vanishing_loop_that_can_be_left_is_eliminated_sparsely() {
        // Every marking with tokens in the ring is vanishing; each count of
        // ring tokens is a loop of (k+1)(k+2)/2 markings that `leave`
        // drains into the next, until all n are in `out`, the one
        // tangible marking. 120 tokens: a loop of 7 381 markings, which a
        // dense solve would give 436 MB.
        let n = 120;
        let r = analyze(&ring(n, true), &with(Method::Auto, &[("out", "E(out)")])).unwrap();
        assert_eq!(r.tangible, 1);
        assert_eq!(
            r.vanishing,
            (0..=n as usize)
                .map(|k| (k + 1) * (k + 2) / 2)
                .sum::<usize>()
                - 1
        );
        assert!((measure(&r, "out") - f64::from(n)).abs() < 1e-9);
        // Every firing of `back` is followed by n of `leave`.
        let x = |t: &str| r.throughput.iter().find(|(n, _)| n == t).unwrap().1;
        assert!(
            (x("leave") - f64::from(n) * x("back")).abs() < 1e-6 * x("leave"),
            "{} {}",
            x("leave"),
            x("back")
        );
    }
}
