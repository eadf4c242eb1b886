//! `petrinav bench stack`: the whole stack on path_blocking in lockstep:
//! how much faster than real time it runs, and how long the error
//! recoverer takes from a "no path" event to its command.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use petrinav::stack::{self, RunConfig};

/// Arguments of `petrinav bench stack`.
#[derive(Debug, Args)]
pub(crate) struct StackBench {
    /// The run's config.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Runs; medians are reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub(crate) fn run(b: StackBench) -> Result<()> {
    let config = RunConfig::load(&b.config)?;
    let (mut factors, mut latencies) = (Vec::new(), Vec::new());
    for _ in 0..b.repeat.max(1) {
        let t0 = Instant::now();
        let out = stack::run(&config, None)?;
        let wall = t0.elapsed().as_secs_f64();
        factors.push(out.sim_time.as_secs_f64() / wall);
        latencies.extend(out.report.decision_latency_us.iter().map(|us| us / 1000.0));
    }
    let (rtf, lat) = (median(factors), median(latencies.clone()));
    let worst = latencies.iter().copied().fold(f64::NAN, f64::max);
    if b.json {
        println!(
            "{}",
            serde_json::json!({
                "realtime_factor": rtf,
                "decision_latency_ms": lat,
                "decision_latency_max_ms": worst,
                "runs": b.repeat.max(1),
            })
        );
    } else {
        println!(
            "stack on {}: {rtf:.0}x real time (median of {} runs)",
            config.scenario.display(),
            b.repeat.max(1)
        );
        println!("decision latency (no path -> command): median {lat:.3} ms, worst {worst:.3} ms");
    }
    Ok(())
}
