//! `petrinav sim ...`: the simulated backend on its own.
//!
//! `office-map` writes the office map the shipped scenarios use. `run`
//! drives a scenario with a plain go-to-goal controller on dead reckoning
//! (no planner or localizer: the navigation stack is not part of this
//! command) and records the trajectory, for checking scenarios by eye and
//! for plots.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use interfaces::geometry::{normalize_angle, Twist};
use sim_backend::{Command, Pacing, Simulator};

#[derive(Debug, Subcommand)]
pub(crate) enum SimCommand {
    /// Write the office map (30 m × 20 m at 5 cm) as map_server YAML + PGM.
    OfficeMap {
        /// The YAML to write; the PGM goes beside it.
        #[arg(short, long, default_value = "config/maps/office.yaml")]
        output: PathBuf,
    },
    /// Run a scenario with a go-to-goal controller and record the trajectory.
    Run(RunArgs),
}

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// The scenario TOML.
    scenario: PathBuf,
    /// A named variant of the scenario.
    #[arg(long)]
    variant: Option<String>,
    /// Simulated seconds to run at most.
    #[arg(long, default_value_t = 120.0)]
    seconds: f64,
    /// Pace to the wall clock at this multiple of real time.
    #[arg(long)]
    realtime: Option<f64>,
    /// Write the trajectory as CSV here.
    #[arg(long)]
    record: Option<PathBuf>,
}

pub(crate) fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::OfficeMap { output } => {
            let grid = sim_backend::office::generate();
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            interfaces::map_server::save(&grid, &output, interfaces::map_server::MapMode::Trinary)?;
            println!(
                "wrote {} and its PGM ({} × {} cells)",
                output.display(),
                grid.width,
                grid.height
            );
            Ok(())
        }
        SimCommand::Run(a) => run_scenario(&a),
    }
}

fn run_scenario(a: &RunArgs) -> Result<()> {
    if !(a.seconds > 0.0 && a.seconds.is_finite()) {
        anyhow::bail!("--seconds must be a positive number, got {}", a.seconds);
    }
    let mut sim = Simulator::load(&a.scenario, a.variant.as_deref())?;
    let goals = sim.scenario().goals.clone();
    let start = sim_backend::scenario::pose3(sim.scenario().robot.start);
    let pacing = match a.realtime {
        Some(speed) if speed > 0.0 => Pacing::Realtime { speed },
        Some(speed) => anyhow::bail!("--realtime must be positive, got {speed}"),
        None => Pacing::Lockstep,
    };
    let mut next = 0usize;
    let mut reached = Vec::new();
    let mut estimate = start;
    // Dead reckoning from the known start pose: this command has no
    // localizer, and the simulator's ground truth is for the record only.
    let control = |frames: &sim_backend::Frames| -> Option<Command> {
        if let Some(odom) = &frames.odometry {
            estimate = start.compose(&odom.pose);
        }
        let goal = goals.get(next)?;
        let (dx, dy) = (goal.pose[0] - estimate.x, goal.pose[1] - estimate.y);
        if dx.hypot(dy) < goal.tolerance {
            reached.push((next, frames.stamp));
            next += 1;
            return Some(Command {
                twist: Twist::default(),
                estimate: Some(estimate),
            });
        }
        let heading = normalize_angle(dy.atan2(dx) - estimate.theta);
        Some(Command {
            twist: Twist {
                linear: if heading.abs() < 0.5 { 0.8 } else { 0.0 },
                angular: 1.5 * heading,
            },
            estimate: Some(estimate),
        })
    };
    let traj = sim_backend::run(
        &mut sim,
        pacing,
        Duration::from_secs_f64(a.seconds),
        control,
    );
    let collisions = traj
        .rows
        .iter()
        .flat_map(|r| &r.events)
        .filter(|e| matches!(e, sim_backend::SimEvent::Collision { .. }))
        .count();
    println!(
        "{}: {:.1} s simulated, {} of {} goals reached by dead reckoning, {} collisions",
        sim.scenario().name,
        sim.now().as_secs_f64(),
        reached.len(),
        goals.len(),
        collisions
    );
    for (i, t) in &reached {
        println!("  goal {i} reached at {:.2} s", t.as_secs_f64());
    }
    if let Some(path) = &a.record {
        traj.write_csv(path)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("trajectory: {} rows in {}", traj.rows.len(), path.display());
    }
    Ok(())
}
