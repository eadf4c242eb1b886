//! `petrinav run`: the whole stack on a scenario, with a short human
//! summary and `summary.json`, `trajectory.csv` in the output folder.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use petrinav::stack::{self, RunConfig};
use serde_json::json;

/// Arguments of `petrinav run`.
#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// The run's config.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Overrides the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Where the outputs go.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

pub(crate) fn run(a: RunArgs) -> Result<()> {
    let config = RunConfig::load(&a.config)?;
    let out = stack::run(&config, a.seed)?;
    if let Some(e) = &out.error {
        anyhow::bail!(
            "the run stopped at {:.2} s: {e}",
            out.sim_time.as_secs_f64()
        );
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let r = &out.report;
    let summary = json!({
        "goal_reached": r.goal_reached.iter().map(|&(id, ok)| json!({"goal": id, "reached": ok})).collect::<Vec<_>>(),
        "sim_time_s": out.sim_time.as_secs_f64(),
        "collisions": out.collisions.len(),
        "firings": r.firings,
        "behaviors": r.behaviors,
        "rates_before": r.rates_before,
        "rates_after": r.rates_after,
        "indices": r.indices.iter().cloned().collect::<std::collections::BTreeMap<_, _>>(),
        "restarts": out.restarts,
    });
    let text = serde_json::to_string_pretty(&summary)?;
    super::write_atomic(&a.out.join("summary.json"), &text)?;
    let mut csv = String::from("t_s,x,y,theta,est_x,est_y,est_theta\n");
    for row in &out.rows {
        let (ex, ey, et) = row
            .estimate
            .map_or((f64::NAN, f64::NAN, f64::NAN), |e| (e.x, e.y, e.theta));
        csv.push_str(&format!(
            "{:.3},{:.4},{:.4},{:.4},{ex:.4},{ey:.4},{et:.4}\n",
            row.t.as_secs_f64(),
            row.truth.x,
            row.truth.y,
            row.truth.theta
        ));
    }
    super::write_atomic(&a.out.join("trajectory.csv"), &csv)?;
    let reached = r.goal_reached.iter().filter(|g| g.1).count();
    println!(
        "{}: {reached} of {} goals reached in {:.1} s simulated, {} collisions",
        config.scenario.display(),
        r.goal_reached.len().max(reached),
        out.sim_time.as_secs_f64(),
        out.collisions.len()
    );
    println!("  firings:   {}", r.firings.join(" "));
    println!("  behaviors: {}", r.behaviors.join(" -> "));
    println!(
        "  wrote {}/summary.json and trajectory.csv",
        a.out.display()
    );
    Ok(())
}
