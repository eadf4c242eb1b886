//! `petrinav bench stack`: the whole stack on path_blocking in lockstep:
//! how much faster than real time it runs, and how long the error
//! recoverer takes from a "no path" event to its command.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use petrinav::stack::{self, RunConfig, RunOptions};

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
    /// The actors' worker threads (0: none, the simulator's thread runs
    /// them, as `run` and `eval` do); at most 256.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=petrinav::stack::MAX_WORKERS as i64))]
    workers: u16,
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
    let (mut factors, mut loop_factors, mut setups, mut latencies) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..b.repeat.max(1) {
        let t0 = Instant::now();
        // The wall time of the first and the last tick: the loop alone,
        // without loading the maps and starting and stopping the tree.
        let ticks = std::sync::Mutex::new((None::<Instant>, None::<Instant>, 0.0_f64));
        let on_tick = |t: std::time::Duration| {
            if let Ok(mut k) = ticks.lock() {
                let now = Instant::now();
                k.0.get_or_insert(now);
                k.1 = Some(now);
                k.2 = t.as_secs_f64();
            }
        };
        let out = stack::run_with(
            &config,
            &RunOptions {
                on_tick: Some(&on_tick),
                workers: usize::from(b.workers),
                ..RunOptions::default()
            },
        )?;
        let wall = t0.elapsed().as_secs_f64();
        factors.push(out.sim_time.as_secs_f64() / wall);
        if let Ok((Some(first), Some(last), sim)) = ticks.lock().map(|k| *k) {
            let looped = last.duration_since(first).as_secs_f64();
            loop_factors.push(sim / looped.max(1e-9));
            setups.push(first.duration_since(t0).as_secs_f64());
        }
        latencies.extend(out.report.decision_latency_us.iter().map(|us| us / 1000.0));
    }
    let (rtf, lat) = (median(factors), median(latencies.clone()));
    let (loop_rtf, setup) = (median(loop_factors), median(setups));
    let worst = latencies.iter().copied().fold(f64::NAN, f64::max);
    if b.json {
        println!(
            "{}",
            serde_json::json!({
                "realtime_factor": rtf,
                "loop_realtime_factor": loop_rtf,
                "setup_s": setup,
                "decision_latency_ms": lat,
                "decision_latency_max_ms": worst,
                "runs": b.repeat.max(1),
                "workers": b.workers,
            })
        );
    } else {
        println!(
            "stack on {}: {rtf:.0}x real time end to end; the tick loop alone {loop_rtf:.0}x, after {setup:.2} s of set-up (medians of {} runs)",
            config.scenario.display(),
            b.repeat.max(1)
        );
        println!("decision latency (no path -> command): median {lat:.3} ms, worst {worst:.3} ms");
    }
    Ok(())
}
