//! `petrinav bench ...`: benchmarks that run petrinav and its named peer on
//! the same inputs in one run, and report both times and their ratio.
//!
//! `bench gspn` runs each case as a fresh `petrinav gspn analyze` process, so
//! every time is end to end (parse, explore, solve, measures) and every peak
//! memory figure belongs to one case. Storm runs through
//! `shared/peers/storm_gspn.py` on the very same file. Times are medians over
//! `--repeat` runs, and so are the exploration times and rates.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use serde_json::{json, Value};

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCommand {
    /// petrinav against Storm on Kanban and FMS.
    Gspn(GspnBench),
    /// A ping-pong routed through a supervisor against bare tokio mpsc.
    Runtime(super::bench_runtime::RuntimeBench),
    /// The simulator alone, in lockstep: times faster than real time.
    Sim(super::bench_sim::SimBench),
    /// The whole stack on path_blocking: times faster than real time, and
    /// the recoverer's decision latency.
    Stack(super::bench_stack::StackBench),
}

#[derive(Debug, Args)]
pub(crate) struct GspnBench {
    /// Add Kanban N=5 (2.5 M states; Storm needs minutes and GBs).
    #[arg(long)]
    large: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// petrinav runs per case; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Storm runs per case; the median is reported.
    #[arg(long, default_value_t = 1)]
    storm_repeat: usize,
    /// Skip Storm even if it is installed.
    #[arg(long)]
    no_storm: bool,
    /// The shared folder with benchmarks/ and peers/ (default: ../shared or $PETRINAV_SHARED).
    #[arg(long)]
    shared: Option<PathBuf>,
}

pub(crate) fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Gspn(b) => gspn(&b),
        BenchCommand::Runtime(b) => super::bench_runtime::run(&b),
        BenchCommand::Sim(b) => super::bench_sim::run(&b),
        BenchCommand::Stack(b) => super::bench_stack::run(b),
    }
}

struct Case {
    name: String,
    file: PathBuf,
    consts: Vec<String>,
    /// The measure, in Storm's syntax (a marking predicate).
    predicate: String,
    /// Reported value = `scale * P(predicate)`.
    scale: f64,
    /// What the value is, for the report.
    quantity: &'static str,
    /// The exact value published in shared/benchmarks/gspn/README.md.
    exact: f64,
    /// Why the published value is in doubt, when it is.
    disputed: Option<&'static str>,
}

fn shared_dir(arg: &Option<PathBuf>) -> Result<PathBuf> {
    let candidates: Vec<PathBuf> = match arg {
        Some(p) => vec![p.clone()],
        None => std::env::var_os("PETRINAV_SHARED")
            .map(PathBuf::from)
            .into_iter()
            .chain([PathBuf::from("../shared")])
            .collect(),
    };
    candidates
        .into_iter()
        .find(|p| p.join("benchmarks/gspn").is_dir())
        .context("cannot find the shared folder (benchmarks/gspn); pass --shared DIR")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn storm_available() -> bool {
    Command::new("python3")
        .args(["-c", "import stormpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn run_json(cmd: &mut Command, what: &str) -> Result<(Value, f64)> {
    let t = Instant::now();
    let out = cmd.output().with_context(|| format!("starting {what}"))?;
    let secs = t.elapsed().as_secs_f64();
    if !out.status.success() {
        bail!(
            "{what} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let v: Value =
        serde_json::from_slice(&out.stdout).with_context(|| format!("reading {what}'s JSON"))?;
    Ok((v, secs))
}

fn gspn(b: &GspnBench) -> Result<()> {
    let shared = shared_dir(&b.shared)?;
    let tmp = std::env::temp_dir().join(format!("petrinav-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let kanban = |n: u32, exact: f64, disputed: Option<&'static str>| -> Result<Case> {
        let net = gspn::models::kanban(n)?;
        let file = tmp.join(format!("kanban{n}.pnpro"));
        super::write_atomic(
            &file,
            &gspn::format::write(&net, gspn::format::Format::Pnpro),
        )?;
        // `in` is single-server at rate 1: X(in) = P(free1 > 0).
        Ok(Case {
            name: format!("kanban-{n}"),
            file,
            consts: vec![],
            predicate: "free1 > 0".into(),
            scale: 1.0,
            quantity: "throughput of in",
            exact,
            disputed,
        })
    };
    let mut cases = vec![
        kanban(
            3,
            0.2330632923,
            Some("petrinav, Storm and an independent scipy solve agree on 0.23307117; see gspn/tests/published.rs"),
        )?,
        kanban(
            4,
            0.2762966549,
            Some("petrinav and Storm agree on 0.27588975, and a 473 M-firing simulation gives 0.275907 +- 0.000070; see gspn/tests/published.rs"),
        )?,
        Case {
            name: "fms-9".into(),
            file: shared.join("benchmarks/gspn/flexible-manufacturing.PNPRO"),
            consts: vec!["N=9".into()],
            predicate: "M3on > 0 & M3go = 0".into(),
            scale: 1.0,
            quantity: "P(M3on > 0 & M3go = 0)",
            exact: 0.228839725,
            disputed: None,
        },
    ];
    if b.large {
        cases.push(kanban(5, 0.30712475930, None)?);
    }
    let storm = !b.no_storm && storm_available();
    if !storm && !b.no_storm {
        eprintln!(
            "note: stormpy is not installed, so only petrinav's figures are shown.\n      install it with: python3 -m pip install stormpy==2.0.0"
        );
    }
    let exe = std::env::current_exe().context("locating the petrinav binary")?;
    let storm_script = shared.join("peers/storm_gspn.py");
    let mut rows = Vec::new();
    for c in &cases {
        let mut times = Vec::new();
        // Per run: exploration and elimination, exploration alone, the
        // exploration rate, the rate per second of user CPU time and the
        // kernel's seconds; each is reported as its own median. The last
        // two tell petrinav's own speed from the kernel's in supplying
        // fresh pages, which on a VM swings from run to run.
        let (mut explore, mut reachability, mut rates) = (Vec::new(), Vec::new(), Vec::new());
        let (mut user_rates, mut system) = (Vec::new(), Vec::new());
        let mut last = Value::Null;
        for _ in 0..b.repeat.max(1) {
            let mut cmd = Command::new(&exe);
            cmd.args(["gspn", "analyze"]).arg(&c.file).arg("--json");
            cmd.arg("--measure").arg(format!("value={}", c.predicate));
            for k in &c.consts {
                cmd.arg("--const").arg(k);
            }
            let (v, secs) = run_json(&mut cmd, "petrinav")?;
            times.push(secs);
            let figure = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
            explore.push(figure(&v["timing_s"]["explore"]));
            reachability.push(figure(&v["timing_s"]["reachability"]));
            rates.push(figure(&v["markings_per_s"]));
            let cpu = &v["reachability_cpu_s"];
            // The kernel may count CPU time in scheduler ticks: below
            // 50 ms the user time, and a rate from it, mean little.
            let user = figure(&cpu["user"]);
            user_rates.push(if user >= 0.05 {
                figure(&v["reachable"]) / user
            } else {
                f64::NAN
            });
            system.push(figure(&cpu["system"]));
            last = v;
        }
        let ours = last["measures"]["value"].as_f64().unwrap_or(f64::NAN) * c.scale;
        let mut row = json!({
            "name": c.name,
            "quantity": c.quantity,
            "states": last["reachable"],
            "tangible": last["tangible"],
            "petrinav_s": median(times),
            "petrinav_explore_s": median(explore),
            "petrinav_reachability_s": median(reachability),
            "petrinav_markings_per_s": median(rates),
            "petrinav_markings_per_user_cpu_s": median(user_rates),
            "petrinav_reachability_system_s": median(system),
            "petrinav_solve_s": last["timing_s"]["solve"],
            "petrinav_peak_mb": last["peak_mb"],
            "petrinav_bytes_per_marking": last["bytes_per_marking"],
            "petrinav_explore_bytes_per_marking": last["exploration_bytes_per_marking"],
            "petrinav_value": ours,
            "petrinav_error": (ours - c.exact).abs(),
            "exact": c.exact,
            "exact_disputed": c.disputed,
            "storm_s": Value::Null,
            "ratio": Value::Null,
            "storm_error": Value::Null,
        });
        if storm {
            let mut times = Vec::new();
            let mut internal = Vec::new();
            let mut sv = Value::Null;
            for _ in 0..b.storm_repeat.max(1) {
                let mut cmd = Command::new("python3");
                cmd.arg(&storm_script)
                    .arg(&c.file)
                    .arg("--measure")
                    .arg(&c.predicate);
                for k in &c.consts {
                    cmd.arg("--const").arg(k);
                }
                let (v, secs) = run_json(&mut cmd, "Storm")?;
                internal.push(
                    v["build_s"].as_f64().unwrap_or(0.0) + v["check_s"].as_f64().unwrap_or(0.0),
                );
                times.push(secs);
                sv = v;
            }
            let theirs = sv["measures"][&c.predicate].as_f64().unwrap_or(f64::NAN) * c.scale;
            let storm_s = median(times);
            row["storm_s"] = json!(storm_s);
            row["storm_internal_s"] = json!(median(internal));
            row["storm_states"] = sv["states"].clone();
            row["storm_value"] = json!(theirs);
            row["storm_error"] = json!((theirs - c.exact).abs());
            row["petrinav_vs_storm"] = json!((ours - theirs).abs());
            row["ratio"] = json!(storm_s / row["petrinav_s"].as_f64().unwrap_or(f64::NAN));
        }
        if !b.json {
            print_row(&row);
        }
        rows.push(row);
    }
    std::fs::remove_dir_all(&tmp).ok();
    if b.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({ "cases": rows }))?
        );
    }
    Ok(())
}

fn print_row(r: &Value) {
    let f = |k: &str| r[k].as_f64().map_or("-".to_string(), |v| format!("{v:.3}"));
    let e = |k: &str| {
        r[k].as_f64()
            .map_or("-".to_string(), |v| format!("{v:.1e}"))
    };
    println!(
        "{:<10} {:>9} states  petrinav {:>8}s ({} MB; explores {:.2} M markings/s, {} M per user CPU s, {:.3} s in the kernel, {:.0} B per marking)  Storm {:>8}s  ratio {:>6}x  error vs README: petrinav {} Storm {}  |petrinav-Storm| {}",
        r["name"].as_str().unwrap_or(""),
        r["states"],
        f("petrinav_s"),
        f("petrinav_peak_mb"),
        r["petrinav_markings_per_s"].as_f64().unwrap_or(f64::NAN) / 1e6,
        r["petrinav_markings_per_user_cpu_s"]
            .as_f64()
            .map_or("-".to_string(), |v| format!("{:.2}", v / 1e6)),
        r["petrinav_reachability_system_s"].as_f64().unwrap_or(f64::NAN),
        r["petrinav_explore_bytes_per_marking"].as_f64().unwrap_or(f64::NAN),
        f("storm_s"),
        f("ratio"),
        e("petrinav_error"),
        e("storm_error"),
        e("petrinav_vs_storm"),
    );
    if let Some(why) = r["exact_disputed"].as_str() {
        println!("{:<10} (the README's value is in doubt: {why})", "");
    }
}
