//! `petrinav experiment`: the paper's three experiments (§5.1–§5.3), each
//! from the shipped config, with `summary.json` and plots in `--out`.
//!
//! - `pose-uncertainty` (§5.1, Fig. 7c/7d): the same route with the stale
//!   object map and with the coincident one; the Localizer's position and
//!   heading deviations over time, and their means.
//! - `map-update` (§5.2): the two-task run in which the plant has moved,
//!   from the initial rates; the rates before and after, the firings, and
//!   how far the updated object map puts the moved object from its truth.
//! - `path-blocking` (§5.3, Fig. 10): the default run on the paper's net
//!   (no handback: ContourTracking drives to the goal).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use petrinav::plot::{self, Line};
use petrinav::stack::{self, Outcome, RunConfig, RunOptions};
use serde_json::json;

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Which {
    /// §5.1: pose uncertainty with a stale and a coincident object map.
    PoseUncertainty,
    /// §5.2: learning the rates, and the map update.
    MapUpdate,
    /// §5.3: path blocking.
    PathBlocking,
}

/// Arguments of `petrinav experiment`.
#[derive(Debug, Args)]
pub(crate) struct ExperimentArgs {
    /// The experiment.
    which: Which,
    /// The config the experiment starts from (its scenario is replaced by
    /// the experiment's).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Overrides the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Where the outputs go; default `out/<experiment>`.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub(crate) fn run(a: ExperimentArgs) -> Result<()> {
    let base = RunConfig::load(&a.config)?;
    let name = a
        .which
        .to_possible_value()
        .map_or_else(|| "experiment".to_string(), |v| v.get_name().to_string());
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(&name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    match a.which {
        Which::PathBlocking => path_blocking(base, a.seed, &out),
        Which::MapUpdate => map_update(base, a.seed, &out),
        Which::PoseUncertainty => pose_uncertainty(base, a.seed, &out),
    }?;
    println!("  wrote {}", out.display());
    Ok(())
}

/// One run, with a progress bar, failing on a run that stopped early.
fn one_run(config: &RunConfig, seed: Option<u64>, what: &str) -> Result<Outcome> {
    let limit = std::time::Duration::from_secs_f64(config.time_limit_s);
    let bar = super::progress::sim_bar(limit, what);
    let on_tick = |t: std::time::Duration| bar.set_position(t.as_millis() as u64);
    let out = stack::run_with(
        config,
        &RunOptions {
            seed,
            on_tick: Some(&on_tick),
            ..RunOptions::default()
        },
    )?;
    bar.finish_and_clear();
    if let Some(e) = &out.error {
        anyhow::bail!(
            "{what}: the run stopped at {:.2} s: {e}",
            out.sim_time.as_secs_f64()
        );
    }
    Ok(out)
}

fn with_scenario(mut c: RunConfig, scenario: &str) -> RunConfig {
    c.scenario = Path::new("scenarios").join(format!("{scenario}.toml"));
    c
}

fn path_blocking(base: RunConfig, seed: Option<u64>, out: &Path) -> Result<()> {
    let mut config = with_scenario(base, "path_blocking");
    // Fig. 10 is the paper's net and its course: ContourTracking to the
    // goal, with no handback and no escalation.
    config.recovery.net = std::path::PathBuf::from("nets/error_recoverer.toml");
    config.recovery.gspn.events = supervisors::error_recoverer::RecoveryConfig::default().events;
    config.recovery.gspn.handback_period_s = 0.0;
    let run = one_run(&config, seed, "path-blocking")?;
    super::run::write_outputs(out, &run, "§5.3 path blocking")?;
    let r = &run.report;
    println!(
        "path-blocking: goal reached {}, firings {}, behaviours {}, {} collisions",
        r.goal_reached.iter().all(|g| g.1),
        r.firings.join(" "),
        r.behaviors.join(" -> "),
        run.collisions.len()
    );
    Ok(())
}

fn map_update(base: RunConfig, seed: Option<u64>, out: &Path) -> Result<()> {
    let mut config = with_scenario(base, "map_update");
    // From the initial rates every time, so the experiment repeats.
    let state = std::path::absolute(out.join("er_state.json"))
        .with_context(|| format!("resolving {}", out.display()))?;
    match std::fs::remove_file(&state) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("removing {}", state.display()))
        }
        _ => {}
    }
    config.recovery.state_file = Some(state);
    let run = one_run(&config, seed, "map-update")?;
    let r = &run.report;
    let truth = run
        .rows
        .last()
        .map(|row| row.objects.clone())
        .unwrap_or_default();
    // The moved objects: their true pose at the end is not the prior map's.
    let moved: Vec<(u32, f64, f64)> = truth
        .iter()
        .filter_map(|&(id, p)| {
            let prior = run.prior_objects.get(id)?;
            (prior.pose.distance(&p) > 0.05).then_some((id, p.x, p.y))
        })
        .collect();
    let errors: Vec<f64> = moved
        .iter()
        .filter_map(|&(id, x, y)| {
            let e = r.object_map.as_ref()?.get(id)?;
            Some((e.pose.x - x).hypot(e.pose.y - y))
        })
        .collect();
    let moved_object_error_m = errors
        .iter()
        .copied()
        .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.max(e))));
    let summary = json!({
        "rates_before": r.rates_before,
        "rates_after": r.rates_after,
        "rates_after_each_task": r.learned.iter().map(|l| json!({"at_s": l.0, "transition": l.1, "rates": l.2})).collect::<Vec<_>>(),
        "firings": r.firings,
        "moved_object_error_m": moved_object_error_m,
        "moved_objects": moved.iter().map(|m| m.0).collect::<Vec<_>>(),
        "goal_reached": r.goal_reached.iter().map(|&(id, ok)| json!({"goal": id, "reached": ok})).collect::<Vec<_>>(),
        "collisions": run.collisions.len(),
        "sim_time_s": run.sim_time.as_secs_f64(),
    });
    super::write_atomic(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    // §5.2's table: λ1–λ5 before, after each task's learning, and at
    // the end (after t10's reset of the environment statistics).
    let mut head = vec!["before".to_string()];
    head.extend(
        r.learned
            .iter()
            .enumerate()
            .map(|(i, l)| format!("after task {} ({})", i + 1, l.1)),
    );
    head.push("end".into());
    let mut table = format!(
        "| transition | {} |\n|---|{}\n",
        head.join(" | "),
        "---|".repeat(head.len())
    );
    let mut csv = format!("transition,{}\n", head.join(","));
    let rate = |m: &std::collections::BTreeMap<String, f64>, t: &str| {
        m.get(t).copied().unwrap_or(f64::NAN)
    };
    for t in ["t1", "t2", "t3", "t4", "t5"] {
        let mut cols = vec![rate(&r.rates_before, t)];
        cols.extend(r.learned.iter().map(|l| rate(&l.2, t)));
        cols.push(rate(&r.rates_after, t));
        let text: Vec<String> = cols.iter().map(|v| format!("{v:.4}")).collect();
        table.push_str(&format!("| {t} | {} |\n", text.join(" | ")));
        csv.push_str(&format!("{t},{}\n", text.join(",")));
    }
    super::write_atomic(&out.join("rates.md"), &table)?;
    super::write_atomic(&out.join("rates.csv"), &csv)?;
    // The object map before and after, over the grid map.
    let after: Vec<(u32, f64, f64)> = r
        .object_map
        .as_ref()
        .map(|m| {
            m.objects
                .iter()
                .map(|o| (o.id, o.pose.x, o.pose.y))
                .collect()
        })
        .unwrap_or_default();
    let before: Vec<(u32, f64, f64)> = run
        .prior_objects
        .objects
        .iter()
        .map(|o| (o.id, o.pose.x, o.pose.y))
        .collect();
    let svg = plot::object_maps_svg(
        &run.map,
        &before,
        &after,
        &truth,
        "§5.2 object map before and after AutoMapping",
    )?;
    super::write_atomic(&out.join("object_map.svg"), &svg)?;
    super::run::write_outputs(&out.join("run"), &run, "§5.2 map update")?;
    print!("{table}");
    match moved_object_error_m {
        Some(e) => println!("map-update: the moved object is mapped {e:.3} m from its true pose"),
        None => println!("map-update: no moved object was mapped"),
    }
    Ok(())
}

/// Where the objects the scenario moves (its events) stand on the map,
/// and the camera's range: the stretch of route where the two maps of
/// §5.1 can make a difference is within that range of them.
fn moved_objects_on_map(c: &RunConfig) -> Result<(Vec<(f64, f64)>, f64)> {
    let path = c.base_dir.join(&c.scenario);
    let s = sim_backend::Scenario::read(&path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let moved: Vec<(f64, f64)> = s
        .events
        .iter()
        .filter_map(|e| e.move_object.as_ref())
        .filter_map(|m| s.objects.iter().find(|o| o.id == m.id))
        .map(|o| (o.pose[0], o.pose[1]))
        .collect();
    Ok((moved, s.camera.range_max))
}

fn pose_uncertainty(base: RunConfig, seed: Option<u64>, out: &Path) -> Result<()> {
    let mut series = Vec::new();
    let mut means = (serde_json::Map::new(), serde_json::Map::new());
    let mut whole = (serde_json::Map::new(), serde_json::Map::new());
    for (variant, name) in [("matching_map", "coincident"), ("stale_map", "stale")] {
        let mut c = with_scenario(base.clone(), "pose_uncertainty");
        c.variant = Some(variant.into());
        // §5.1 localises on the landmarks of the object map.
        c.localization.localizer.kind = components::config::LocalizerKind::Ekf;
        let run = one_run(&c, seed, name)?;
        // Along the route past object 3, the one object the two maps
        // disagree on: within the camera's range of where the map has it.
        // The rest of the route is the same for both maps, and only
        // dilutes the comparison (the last metres to the first goal, with
        // no landmark in sight, as much as the second leg).
        let (pos, th, n) = run.report.pose_std_sums;
        let n = n.max(1) as f64;
        let (moved, range) = moved_objects_on_map(&c)?;
        let (p1, h1) = run
            .mean_pose_std_near(&moved, range)
            .unwrap_or((f64::NAN, f64::NAN));
        means.0.insert(name.into(), json!(p1));
        means.1.insert(name.into(), json!(h1));
        whole.0.insert(name.into(), json!(pos / n));
        whole.1.insert(name.into(), json!(th / n));
        series.push((name, run.report.pose_std.clone()));
        super::run::write_outputs(&out.join(name), &run, &format!("§5.1 {name} map"))?;
    }
    let summary = json!({
        "mean_position_std_m": means.0,
        "mean_heading_std_rad": means.1,
        "measured_over": "the route past object 3: within the camera's range of where the map has it",
        "whole_run_mean_position_std_m": whole.0,
        "whole_run_mean_heading_std_rad": whole.1,
    });
    super::write_atomic(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    let lines = |k: usize| -> Vec<Line<'_>> {
        series
            .iter()
            .map(|(name, s)| Line {
                name,
                points: s
                    .iter()
                    .map(|p| (p.0, if k == 1 { p.1 } else { p.2 }))
                    .collect(),
            })
            .collect()
    };
    let svg = plot::lines_svg(
        "§5.1 position uncertainty (Fig. 7c)",
        "t (s)",
        "position std (m)",
        &lines(1),
    )?;
    super::write_atomic(&out.join("position_std.svg"), &svg)?;
    let svg = plot::lines_svg(
        "§5.1 heading uncertainty (Fig. 7d)",
        "t (s)",
        "heading std (rad)",
        &lines(2),
    )?;
    super::write_atomic(&out.join("heading_std.svg"), &svg)?;
    println!(
        "pose-uncertainty: mean position std coincident {:.4} m, stale {:.4} m; heading coincident {:.4} rad, stale {:.4} rad",
        means.0["coincident"].as_f64().unwrap_or(f64::NAN),
        means.0["stale"].as_f64().unwrap_or(f64::NAN),
        means.1["coincident"].as_f64().unwrap_or(f64::NAN),
        means.1["stale"].as_f64().unwrap_or(f64::NAN),
    );
    Ok(())
}
