//! `petrinav run`: the whole stack on a scenario, with a short human
//! summary and, in the output folder, `summary.json`, `trajectory.csv`,
//! `trajectory.svg` and (set up by `main`) `log.jsonl` and `trace.json`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use petrinav::plot::{self, TrajectoryPlot};
use petrinav::stack::{self, Outcome, RunConfig, RunOptions};
use serde_json::{json, Value};

/// Arguments of `petrinav run`.
#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// The run's config.
    #[arg(long, default_value = "config/default.toml")]
    pub(crate) config: PathBuf,
    /// Overrides the scenario's seed.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Where the outputs go.
    #[arg(long, default_value = "out")]
    pub(crate) out: PathBuf,
    /// Paces the simulation to the wall clock (still in lockstep, so the
    /// run is the same), for watching it.
    #[arg(long)]
    pub(crate) realtime: bool,
    /// Also writes a Chrome trace, `DIR/trace.json` (open it in
    /// ui.perfetto.dev).
    #[arg(long)]
    pub(crate) trace: bool,
}

pub(crate) fn run(a: RunArgs) -> Result<()> {
    let config = RunConfig::load(&a.config)?;
    let limit = Duration::from_secs_f64(config.time_limit_s);
    let bar = super::progress::sim_bar(limit, "run");
    let on_tick = |t: Duration| bar.set_position(t.as_millis() as u64);
    let out = stack::run_with(
        &config,
        &RunOptions {
            seed: a.seed,
            realtime: a.realtime.then_some(1.0),
            on_tick: Some(&on_tick),
            scenario: None,
            workers: 0,
        },
    )?;
    bar.finish_and_clear();
    if let Some(e) = &out.error {
        anyhow::bail!(
            "the run stopped at {:.2} s: {e}",
            out.sim_time.as_secs_f64()
        );
    }
    write_outputs(&a.out, &out, &config.scenario.display().to_string())?;
    let r = &out.report;
    let reached = r.goal_reached.iter().filter(|g| g.1).count();
    println!(
        "{}: {reached} of {} goals reached in {:.1} s simulated, {} collisions",
        config.scenario.display(),
        r.goal_reached.len(),
        out.sim_time.as_secs_f64(),
        out.collisions.len()
    );
    println!("  firings:   {}", r.firings.join(" "));
    println!("  behaviors: {}", r.behaviors.join(" -> "));
    println!(
        "  wrote {}: summary.json, trajectory.csv, trajectory.svg, log.jsonl{}",
        a.out.display(),
        if a.trace { ", trace.json" } else { "" }
    );
    Ok(())
}

/// The fields `run` and `experiment path-blocking` share.
pub(crate) fn summary(out: &Outcome) -> Value {
    let r = &out.report;
    json!({
        "goal_reached": r.goal_reached.iter().map(|&(id, ok)| json!({"goal": id, "reached": ok})).collect::<Vec<_>>(),
        "sim_time_s": out.sim_time.as_secs_f64(),
        "collisions": out.collisions.len(),
        "firings": r.firings,
        "behaviors": r.behaviors,
        "rates_before": r.rates_before,
        "rates_after": r.rates_after,
        "indices": r.indices.iter().cloned().collect::<std::collections::BTreeMap<_, _>>(),
        "restarts": out.restarts,
    })
}

/// Writes `summary.json`, `trajectory.csv` and `trajectory.svg` into `dir`.
pub(crate) fn write_outputs(dir: &Path, out: &Outcome, title: &str) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let text = serde_json::to_string_pretty(&summary(out))?;
    super::write_atomic(&dir.join("summary.json"), &text)?;
    super::write_atomic(&dir.join("trajectory.csv"), &trajectory_csv(out))?;
    let svg = plot::trajectory_svg(&TrajectoryPlot {
        map: &out.map,
        rows: &out.rows,
        switches: &out.report.behavior_switches,
        goals: &out.goals,
        title,
    })?;
    super::write_atomic(&dir.join("trajectory.svg"), &svg)?;
    Ok(())
}

/// One row per control tick: time, true pose, estimated pose and its
/// standard deviations, and the active behaviour.
fn trajectory_csv(out: &Outcome) -> String {
    let mut csv =
        String::from("t_s,x,y,theta,est_x,est_y,est_theta,std_xy_m,std_theta_rad,behavior\n");
    let stds = &out.report.pose_std;
    let mut k = 0;
    for row in &out.rows {
        let t = row.t.as_secs_f64();
        // The latest estimate's deviations at or before this tick.
        while k + 1 < stds.len() && stds[k + 1].0 <= t + 1e-9 {
            k += 1;
        }
        let (sxy, sth) = stds
            .get(k)
            .filter(|s| s.0 <= t + 1e-9)
            .map_or((f64::NAN, f64::NAN), |s| (s.1, s.2));
        let (ex, ey, et) = row
            .estimate
            .map_or((f64::NAN, f64::NAN, f64::NAN), |e| (e.x, e.y, e.theta));
        let b = plot::behaviour_at(&out.report.behavior_switches, t);
        csv.push_str(&format!(
            "{t:.3},{:.4},{:.4},{:.4},{ex:.4},{ey:.4},{et:.4},{sxy:.4},{sth:.4},{b}\n",
            row.truth.x, row.truth.y, row.truth.theta
        ));
    }
    csv
}
