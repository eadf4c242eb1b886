//! The whole steady-state pipeline: explore, eliminate vanishing markings,
//! solve, and evaluate the standard and the declared measures.

use std::time::Instant;

use thiserror::Error;

use crate::ctmc::{self, CtmcError, TangibleChain};
use crate::expr::{CompiledMeasures, ExprError};
use crate::model::Net;
use crate::reach::{self, firing_value, format_marking, ExploreOptions, FiringRule, ReachError};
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
