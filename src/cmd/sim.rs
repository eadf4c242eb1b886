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
    // Shared by the controller and the row sink, which run in turn.
    let next = std::cell::Cell::new(0usize);
    let reached = std::cell::RefCell::new(Vec::new());
    let mut estimate = start;
    // Dead reckoning from the known start pose: this command has no
    // localizer, and the simulator's ground truth is for the record only.
    let control = |frames: &sim_backend::Frames| -> Option<Command> {
        if let Some(odom) = &frames.odometry {
            estimate = start.compose(&odom.pose);
        }
        let Some(goal) = goals.get(next.get()) else {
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
            reached.borrow_mut().push((next.get(), frames.stamp));
            next.set(next.get() + 1);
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
    // Rows stream to the CSV and through the checks below: a long run
    // keeps none of them in memory.
    let mut csv = match &a.record {
        Some(path) => Some(
            sim_backend::TrajectoryCsv::create(path)
                .with_context(|| format!("writing {}", path.display()))?,
        ),
        None => None,
    };
    let mut write_error = None;
    let (mut rows, mut collisions) = (0usize, 0usize);
    let mut stuck = Stuck::default();
    sim_backend::run_with(&mut sim, pacing, until, control, |row| {
        rows += 1;
        for e in &row.events {
            match e {
                sim_backend::SimEvent::Collision { .. } => collisions += 1,
                sim_backend::SimEvent::CommandRejected { reason } => {
                    eprintln!("warning: {:.2} s: {reason}", row.t.as_secs_f64());
                }
                _ => {}
            }
        }
        if next.get() < goals.len() {
            stuck.see(row.t.as_secs_f64(), row.truth);
        } else {
            stuck.reset();
        }
        if let (Some(out), None) = (csv.as_mut(), &write_error) {
            if let Err(e) = out.push(&row) {
                write_error = Some(e);
            }
        }
    });
    let reached = reached.into_inner();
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
    if let Some((t, x, y)) = stuck.found {
        println!(
            "  stuck: from {t:.1} s the robot moved less than {STUCK_MOVE_M} m in {STUCK_WINDOW_S} s, at ({x:.2}, {y:.2})"
        );
    }
    if let (Some(path), Some(out)) = (&a.record, csv) {
        if let Some(e) = write_error {
            return Err(e).with_context(|| format!("writing {}", path.display()));
        }
        out.finish()
            .with_context(|| format!("writing {}", path.display()))?;
        println!("trajectory: {rows} rows in {}", path.display());
    }
    Ok(())
}

/// Finds, online, the first time the robot stayed within [`STUCK_MOVE_M`]
/// of one spot for [`STUCK_WINDOW_S`] while a goal was still to reach.
#[derive(Default)]
struct Stuck {
    anchor: Option<(f64, interfaces::geometry::Pose2D)>,
    found: Option<(f64, f64, f64)>,
}

impl Stuck {
    fn see(&mut self, t: f64, pose: interfaces::geometry::Pose2D) {
        if self.found.is_some() {
            return;
        }
        match self.anchor {
            Some((t0, p0)) if pose.distance(&p0) <= STUCK_MOVE_M => {
                if t - t0 >= STUCK_WINDOW_S {
                    self.found = Some((t0, p0.x, p0.y));
                }
            }
            _ => self.anchor = Some((t, pose)),
        }
    }

    fn reset(&mut self) {
        self.anchor = None;
    }
}
