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
    /// Simulated seconds to run at most (the whole time when the scenario
    /// has no goals).
    #[arg(long, default_value_t = 120.0)]
    seconds: f64,
    /// Seed every random stream with this instead of the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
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

/// Longest run `sim run` accepts: a year of simulated time.
const MAX_SECONDS: f64 = 365.0 * 24.0 * 3600.0;

/// How far the robot must move in [`STUCK_WINDOW_S`] while a goal is
/// pending not to count as stuck.
const STUCK_MOVE_M: f64 = 0.05;
const STUCK_WINDOW_S: f64 = 5.0;

fn run_scenario(a: &RunArgs) -> Result<()> {
    if !(a.seconds > 0.0 && a.seconds <= MAX_SECONDS) {
        anyhow::bail!(
            "--seconds must be a number of seconds above 0 and at most {MAX_SECONDS} (a year), got {}",
            a.seconds
        );
    }
    let until = Duration::try_from_secs_f64(a.seconds)
        .with_context(|| format!("--seconds {}", a.seconds))?;
    let mut scenario = sim_backend::Scenario::read(&a.scenario)?;
    if let Some(seed) = a.seed {
        scenario.seed = seed;
    }
    let mut sim = Simulator::new(scenario, &a.scenario, a.variant.as_deref())?;
    let goals = sim.scenario().goals.clone();
    let start = sim_backend::scenario::pose3(sim.scenario().robot.start);
    let pacing = match a.realtime {
        Some(speed) if speed > 0.0 && speed.is_finite() => Pacing::Realtime { speed },
        Some(speed) => anyhow::bail!("--realtime must be a positive number, got {speed}"),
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
        let Some(goal) = goals.get(next) else {
            // Every goal reached: stop. No goals at all: stand and let the
            // world run for the whole time.
            if !goals.is_empty() {
                return None;
            }
            return Some(Command {
                twist: Twist::default(),
                estimate: Some(estimate),
            });
        };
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
    let traj = sim_backend::run(&mut sim, pacing, until, control);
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
    let done_at = (reached.len() == goals.len())
        .then(|| reached.last().map(|(_, t)| t.as_secs_f64()))
        .flatten();
    if let Some((t, x, y)) = stuck(&traj, done_at, goals.is_empty()) {
        println!(
            "  stuck: from {t:.1} s the robot moved less than {STUCK_MOVE_M} m in {STUCK_WINDOW_S} s, at ({x:.2}, {y:.2})"
        );
    }
    for r in &traj.rows {
        for e in &r.events {
            if let sim_backend::SimEvent::CommandRejected { reason } = e {
                eprintln!("warning: {:.2} s: {reason}", r.t.as_secs_f64());
            }
        }
    }
    if let Some(path) = &a.record {
        traj.write_csv(path)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("trajectory: {} rows in {}", traj.rows.len(), path.display());
    }
    Ok(())
}

/// The first time the robot, with a goal still to reach, stayed within
/// [`STUCK_MOVE_M`] of one spot for [`STUCK_WINDOW_S`], and where.
fn stuck(
    traj: &sim_backend::Trajectory,
    done_at: Option<f64>,
    no_goals: bool,
) -> Option<(f64, f64, f64)> {
    if no_goals {
        return None;
    }
    let rows = &traj.rows;
    for (i, r) in rows.iter().enumerate() {
        let t0 = r.t.as_secs_f64();
        if done_at.is_some_and(|d| t0 >= d) {
            return None;
        }
        // Rows of the window that starts here; stuck if it is complete
        // and none left the spot.
        let mut window = rows[i..]
            .iter()
            .take_while(|q| q.t.as_secs_f64() - t0 <= STUCK_WINDOW_S);
        let stayed = window.all(|q| q.truth.distance(&r.truth) <= STUCK_MOVE_M);
        let complete = rows
            .last()
            .is_some_and(|q| q.t.as_secs_f64() - t0 >= STUCK_WINDOW_S);
        if stayed && complete {
            return Some((t0, r.truth.x, r.truth.y));
        }
    }
    None
}
