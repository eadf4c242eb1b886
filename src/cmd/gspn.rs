//! `petrinav gspn ...`: the GSPN analyser's command line. Its outputs are
//! read by other tools; the JSON keys are a stable interface.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use gspn::format::{self, Constants};
use gspn::reach::ExploreOptions;
use gspn::solve::{Method, SolveOptions};
use gspn::{Analysis, AnalysisOptions, Net};
use serde_json::{json, Map, Value};

#[derive(Debug, Subcommand)]
pub(crate) enum GspnCommand {
    /// Steady-state analysis: state space, measures, mean time to absorption.
    Analyze(AnalyzeArgs),
    /// Converts a net between formats (toml, pnpro, pnml) or draws it (dot).
    Convert(ConvertArgs),
    /// Writes the reachability graph as Graphviz DOT.
    Graph(GraphArgs),
    /// The marking distribution and the measures at time T (uniformization).
    Transient(TransientArgs),
    /// The token game: a seeded simulation with 95% confidence intervals.
    Simulate(SimulateArgs),
}

#[derive(Debug, Args)]
pub(crate) struct TransientArgs {
    #[command(flatten)]
    net: NetArgs,
    /// The time at which to evaluate.
    #[arg(long)]
    time: f64,
    /// Truncation error of the Poisson sum.
    #[arg(long, default_value_t = 1e-12)]
    epsilon: f64,
}

#[derive(Debug, Args)]
pub(crate) struct SimulateArgs {
    #[command(flatten)]
    net: NetArgs,
    /// Simulated time to run.
    #[arg(long)]
    horizon: f64,
    /// Seed; the same seed gives the same run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Batches for the confidence intervals.
    #[arg(long, default_value_t = 20)]
    batches: usize,
    /// Fraction of the horizon discarded as warm-up.
    #[arg(long, default_value_t = 0.05)]
    warmup: f64,
    /// Stop with an error after this many firings short of the horizon.
    #[arg(long, default_value_t = 100_000_000)]
    max_firings: u64,
}

#[derive(Debug, Args)]
pub(crate) struct ConvertArgs {
    /// The input net: .toml, .pnpro/.PNPRO or .pnml.
    input: PathBuf,
    /// The output format (`pnml` is PIPE's dialect, `pnml-storm` Storm's).
    #[arg(long, value_parser = ["toml", "pnpro", "pnml", "pnml-storm", "dot"])]
    to: String,
    /// Output file (default: standard output).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// A template parameter or constant, `NAME=VALUE` (repeatable).
    #[arg(long = "const", value_name = "NAME=VALUE")]
    consts: Vec<String>,
}

#[derive(Debug, Args)]
pub(crate) struct GraphArgs {
    /// The net.
    net: PathBuf,
    /// The DOT file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// A template parameter or constant, `NAME=VALUE` (repeatable).
    #[arg(long = "const", value_name = "NAME=VALUE")]
    consts: Vec<String>,
    /// Refuse graphs with more markings than this (DOT is for looking at).
    #[arg(long, default_value_t = 10_000)]
    max_states: usize,
    /// Stop exploring before it holds more than this, in bytes or with a
    /// suffix K, M, G or T (powers of 1024); default: half the least of
    /// available memory, `ulimit -v` and the cgroup's limit.
    #[arg(long, value_name = "BYTES", value_parser = parse_bytes)]
    max_memory: Option<usize>,
}

#[derive(Debug, Args)]
pub(crate) struct NetArgs {
    /// The net: .toml, .pnpro/.PNPRO or .pnml.
    pub(crate) net: PathBuf,
    /// A template parameter or constant, `NAME=VALUE` (repeatable).
    #[arg(long = "const", value_name = "NAME=VALUE")]
    pub(crate) consts: Vec<String>,
    /// Stop with an error beyond this many markings.
    #[arg(long, default_value_t = 50_000_000)]
    pub(crate) max_states: usize,
    /// Stop exploring before it holds more than this, in bytes or with a
    /// suffix K, M, G or T (powers of 1024); default: half the least of
    /// available memory, `ulimit -v` and the cgroup's limit.
    #[arg(long, value_name = "BYTES", value_parser = parse_bytes)]
    pub(crate) max_memory: Option<usize>,
    /// An extra measure, `NAME=EXPR` (repeatable), e.g. `busy=P(M3on > 0)`.
    #[arg(long = "measure", value_name = "NAME=EXPR")]
    pub(crate) measures: Vec<String>,
    /// Print one JSON object instead of the report.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, Args)]
pub(crate) struct AnalyzeArgs {
    #[command(flatten)]
    pub(crate) net: NetArgs,
    /// Steady-state solver.
    #[arg(long, default_value = "auto", value_parser = ["auto", "emc", "direct", "iterative"])]
    pub(crate) method: String,
    /// Residual at which the iterative solver stops.
    #[arg(long, default_value_t = 1e-12)]
    pub(crate) tolerance: f64,
    /// SOR relaxation factor (1 is Gauss–Seidel); default: adaptive.
    #[arg(long)]
    pub(crate) omega: Option<f64>,
}

pub(crate) fn run(cmd: GspnCommand) -> Result<()> {
    match cmd {
        GspnCommand::Analyze(a) => analyze(&a),
        GspnCommand::Convert(c) => convert(&c),
        GspnCommand::Graph(g) => graph(&g),
        GspnCommand::Transient(t) => transient(&t),
        GspnCommand::Simulate(s) => simulate(&s),
    }
}

fn transient(a: &TransientArgs) -> Result<()> {
    let net = load(&a.net.net, &a.net.consts)?;
    let measures = gspn::analysis::compile_measures(&net, &parse_measures(&a.net.measures))?;
    let t0 = std::time::Instant::now();
    let chain = gspn::analysis::tangible_chain(
        &net,
        ExploreOptions {
            max_states: a.net.max_states,
            max_bytes: a.net.max_memory,
        },
    )
    .with_context(|| format!("exploring {}", a.net.net.display()))?;
    let r = gspn::transient::transient(&chain.ctmc, a.time, a.epsilon)?;
    let e = gspn::analysis::evaluate(&net, &chain, &r.pi, &measures);
    gspn::analysis::check_finite(&e.measures)?;
    let secs = t0.elapsed().as_secs_f64();
    if a.net.json {
        let v = json!({
            "time": a.time,
            "tangible": chain.ctmc.len(),
            "uniformization_rate": r.rate,
            "poisson_terms": [r.terms.0, r.terms.1],
            "place_marked": object(&e.place_marked),
            "mean_tokens": object(&e.mean_tokens),
            "throughput": object(&e.throughput),
            "measures": object(&e.measures),
            "timing_s": secs,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "net {} at time {} ({} tangible markings, Poisson terms {}..{}):",
            net.name,
            a.time,
            chain.ctmc.len(),
            r.terms.0,
            r.terms.1
        );
        for (n, v) in &e.measures {
            println!("  {n:<24} {v:.10}");
        }
        for ((n, p), (_, m)) in e.place_marked.iter().zip(&e.mean_tokens) {
            println!("  P({n} >= 1) = {p:.10}   E[{n}] = {m:.10}");
        }
    }
    Ok(())
}

fn simulate(a: &SimulateArgs) -> Result<()> {
    let net = load(&a.net.net, &a.net.consts)?;
    let measures = gspn::analysis::compile_measures(&net, &parse_measures(&a.net.measures))?;
    let opts = gspn::simulate::SimulateOptions {
        horizon: a.horizon,
        seed: a.seed,
        warmup_fraction: a.warmup,
        batches: a.batches,
        max_firings: a.max_firings,
    };
    let s = gspn::simulate::simulate(&net, &measures, &opts)?;
    let est = |pairs: &[(String, gspn::simulate::Estimate)]| {
        let mut m = Map::new();
        for (k, e) in pairs {
            m.insert(
                k.clone(),
                json!({"mean": e.mean, "half_width_95": e.half_width}),
            );
        }
        Value::Object(m)
    };
    if a.net.json {
        let v = json!({
            "horizon": a.horizon,
            "seed": a.seed,
            "firings": s.firings,
            "dead_at": s.dead_at,
            "measures": est(&s.measures),
            "throughput": est(&s.throughput),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "net {}: {} firings to time {} (seed {}), 95% intervals by {} batch means",
            net.name, s.firings, a.horizon, a.seed, a.batches
        );
        if let Some(t) = s.dead_at {
            println!("  reached a dead marking at time {t}");
        }
        for (n, e) in &s.measures {
            println!("  {n:<24} {:.6} ± {:.6}", e.mean, e.half_width);
        }
        for (n, e) in &s.throughput {
            let label = format!("X({n})");
            println!("  {label:<24} {:.6} ± {:.6}", e.mean, e.half_width);
        }
    }
    Ok(())
}

fn emit(text: &str, output: Option<&Path>) -> Result<()> {
    match output {
        Some(path) => super::write_atomic(path, text),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

fn convert(c: &ConvertArgs) -> Result<()> {
    let net = load(&c.input, &c.consts)?;
    let to = format::Format::from_name(&c.to).context("unknown output format")?;
    emit(&format::write(&net, to), c.output.as_deref())
}

fn graph(g: &GraphArgs) -> Result<()> {
    let net = load(&g.net, &g.consts)?;
    let rg = gspn::reach::explore(
        &net,
        ExploreOptions {
            max_states: g.max_states,
            max_bytes: g.max_memory,
        },
    )
    .with_context(|| format!("exploring {}", g.net.display()))?;
    emit(&format::dot::reachability_graph(&net, &rg), Some(&g.output))
}

/// Parses a byte count: digits, optionally followed by K, M, G or T
/// (powers of 1024, with or without `iB`/`B`).
fn parse_bytes(text: &str) -> std::result::Result<usize, String> {
    let t = text.trim();
    let digits = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (number, unit) = t.split_at(digits);
    let shift = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 0,
        "K" | "KB" | "KIB" => 10,
        "M" | "MB" | "MIB" => 20,
        "G" | "GB" | "GIB" => 30,
        "T" | "TB" | "TIB" => 40,
        _ => return Err(format!("`{text}`: expected bytes, e.g. 67108864 or 64M")),
    };
    let n: usize = number
        .parse()
        .map_err(|_| format!("`{text}`: expected bytes, e.g. 67108864 or 64M"))?;
    n.checked_mul(1usize << shift)
        .filter(|&b| b > 0)
        .ok_or_else(|| {
            format!(
                "`{text}`: must be more than 0 and fit in {} bits",
                usize::BITS
            )
        })
}

/// Parses `NAME=VALUE` pairs given with `--const`.
pub(crate) fn parse_consts(raw: &[String]) -> Result<Constants> {
    raw.iter()
        .map(|s| {
            let (k, v) = s
                .split_once('=')
                .with_context(|| format!("--const `{s}`: expected NAME=VALUE"))?;
            let v: f64 = v
                .trim()
                .parse()
                .with_context(|| format!("--const `{s}`: `{v}` is not a number"))?;
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

/// Parses `NAME=EXPR` pairs given with `--measure`; a bare expression is
/// named by itself.
pub(crate) fn parse_measures(raw: &[String]) -> Vec<(String, String)> {
    raw.iter()
        .map(|s| match s.split_once('=') {
            Some((k, v))
                if !k.is_empty()
                    && k.chars().all(|c| c.is_alphanumeric() || c == '_')
                    && !v.starts_with('=') =>
            {
                (k.to_string(), v.to_string())
            }
            _ => (s.clone(), s.clone()),
        })
        .collect()
}

pub(crate) fn load(path: &Path, consts: &[String]) -> Result<Net> {
    let consts = parse_consts(consts)?;
    Ok(format::read_file(path, &consts)?)
}

fn analyze(a: &AnalyzeArgs) -> Result<()> {
    let net = load(&a.net.net, &a.net.consts)?;
    if !(a.tolerance.is_finite() && a.tolerance > 0.0) {
        bail!(
            "--tolerance must be a finite number > 0, got {}",
            a.tolerance
        );
    }
    if a.omega.is_some_and(|w| !(w > 0.0 && w < 2.0)) {
        bail!("--omega must lie in (0, 2)");
    }
    let opts = AnalysisOptions {
        explore: ExploreOptions {
            max_states: a.net.max_states,
            max_bytes: a.net.max_memory,
        },
        solve: SolveOptions {
            method: a.method.parse::<Method>().map_err(anyhow::Error::msg)?,
            tolerance: a.tolerance,
            omega: a.omega,
            ..SolveOptions::default()
        },
        measures: parse_measures(&a.net.measures),
    };
    let r =
        gspn::analyze(&net, &opts).with_context(|| format!("analysing {}", a.net.net.display()))?;
    if a.net.json {
        println!("{}", serde_json::to_string_pretty(&analysis_json(&r))?);
    } else {
        print!("{}", report(&net, &r));
    }
    Ok(())
}

fn object(pairs: &[(String, f64)]) -> Value {
    let mut m = Map::new();
    for (k, v) in pairs {
        m.insert(k.clone(), json!(v));
    }
    Value::Object(m)
}

/// Peak resident memory of this process in MB, from /proc (Linux only).
pub(crate) fn peak_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn analysis_json(r: &Analysis) -> Value {
    let mut v = json!({
        "reachable": r.reachable,
        "tangible": r.tangible,
        "vanishing": r.vanishing,
        "dead": r.dead.len(),
        "dead_markings": r.dead.iter().take(100).collect::<Vec<_>>(),
        "graph_edges": r.graph_edges,
        "ctmc_transitions": r.ctmc_transitions,
        "place_marked": object(&r.place_marked),
        "mean_tokens": object(&r.mean_tokens),
        "throughput": object(&r.throughput),
        "measures": object(&r.measures),
        "method": r.steady.method.name(),
        "residual": r.steady.residual,
        "iterations": r.steady.iterations,
        "recurrent_classes": r.steady.classes.iter().map(|c| json!({
            "states": c.states.len(), "probability": c.probability
        })).collect::<Vec<_>>(),
        "timing_s": { "explore": r.explore_s, "reachability": r.reachability_s, "solve": r.solve_s },
        "markings_per_s": r.reachable as f64 / r.reachability_s.max(1e-9),
        "reachability_cpu_s": r.reachability_cpu.map(|c| json!({ "user": c.user_s, "system": c.system_s })),
        "bytes_per_marking": if r.tangible > 0 { r.marking_bytes as f64 / r.tangible as f64 } else { 0.0 },
        "exploration_bytes_per_marking": r.exploration_bytes as f64 / (r.reachable.max(1)) as f64,
        "peak_mb": peak_mb(),
    });
    if let Some(t) = r.steady.mean_time_to_absorption {
        v["mean_time_to_absorption"] = json!(t);
    }
    if !r.distribution.is_empty() {
        v["steady_state"] = Value::Array(
            r.distribution
                .iter()
                .map(|(m, p)| json!({"marking": m, "probability": p}))
                .collect(),
        );
    }
    v
}

fn report(net: &Net, r: &Analysis) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "net {}: {} places, {} transitions",
        net.name,
        net.places.len(),
        net.transitions.len()
    );
    let _ = writeln!(
        s,
        "state space: {} reachable markings, {} tangible, {} vanishing, {} dead; {} CTMC transitions",
        r.reachable, r.tangible, r.vanishing, r.dead.len(), r.ctmc_transitions
    );
    for d in r.dead.iter().take(10) {
        let _ = writeln!(s, "  dead marking {d}");
    }
    let _ = writeln!(
        s,
        "solver: {} (residual {:.2e}, {} sweeps); explore {:.3}s, solve {:.3}s",
        r.steady.method.name(),
        r.steady.residual,
        r.steady.iterations,
        r.explore_s,
        r.solve_s
    );
    if r.steady.classes.len() > 1 {
        let _ = writeln!(
            s,
            "reducible chain: {} recurrent classes",
            r.steady.classes.len()
        );
        for c in r.steady.classes.iter().take(10) {
            let _ = writeln!(
                s,
                "  class of {} states reached with probability {:.10}",
                c.states.len(),
                c.probability
            );
        }
    }
    if let Some(t) = r.steady.mean_time_to_absorption {
        let _ = writeln!(s, "mean time to absorption: {t:.10}");
    }
    if !r.measures.is_empty() {
        let _ = writeln!(s, "measures:");
        for (n, v) in &r.measures {
            let _ = writeln!(s, "  {n:<24} {v:.10}");
        }
    }
    let _ = writeln!(s, "places:                  P(m>=1)        E[m]");
    for ((n, p), (_, e)) in r.place_marked.iter().zip(&r.mean_tokens) {
        let _ = writeln!(s, "  {n:<20} {p:>12.8} {e:>12.8}");
    }
    let _ = writeln!(s, "throughput:");
    for (n, x) in &r.throughput {
        let _ = writeln!(s, "  {n:<20} {x:>12.8}");
    }
    if !r.distribution.is_empty() && r.distribution.len() <= 50 {
        let _ = writeln!(s, "steady state:");
        for (m, p) in &r.distribution {
            let _ = writeln!(s, "  {p:.10}  {m}");
        }
    }
    s
}
