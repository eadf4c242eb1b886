//! `petrinav bench sim`: how many times faster than real time the simulator
//! runs, alone, in lockstep with a trivial controller.
//!
//! The reference case is the issue's: the office map, a 360-beam lidar at
//! 10 Hz, the camera at 10 Hz, control at 20 Hz and 5 people walking the
//! corridor loop. The controller drives forward and turns away when the
//! lidar sees something within 0.8 m ahead, so the robot keeps moving and
//! every collision check runs. Then the same run with other beam counts and
//! other numbers of people shows how the cost grows. Stage, the anchor,
//! reports about 1 000× for one simple robot; there is no Stage on this
//! machine to run beside it, so that figure is quoted, not measured.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _, Result};
use clap::Args;
use interfaces::geometry::Twist;
use serde_json::json;
use sim_backend::scenario::{
    CameraSpec, LidarSpec, ObjectSpec, OdometrySpec, PersonSpec, Rates, RobotSpec, Scenario,
};
use sim_backend::{Command, Pacing, Simulator};

#[derive(Debug, Args)]
pub(crate) struct SimBench {
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 600.0)]
    seconds: f64,
    /// Runs per configuration; medians are reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// The office map.
    #[arg(long, default_value = "config/maps/office.yaml")]
    map: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Corridor-loop corners; person k starts k corners along.
const LOOP: [[f64; 2]; 4] = [[5.0, 5.0], [25.0, 5.0], [25.0, 15.0], [5.0, 15.0]];

fn scenario(map: &Path, beams: usize, people: usize) -> Scenario {
    let person = |k: usize| {
        let start = LOOP[k % 4];
        let mut waypoints: Vec<[f64; 2]> = (0..4).map(|j| LOOP[(k + j + 1) % 4]).collect();
        // Later people walk the other way round, so they meet the robot.
        if k % 2 == 1 {
            waypoints.reverse();
        }
        // Further people start further along the corridor from their
        // corner, 0.5 m apart, so that nobody starts inside a wall (nor on
        // the robot, which starts at y = 9 in the west corridor).
        let ahead = LOOP[(k + 1) % 4];
        let along = 0.5 * (k / 4) as f64;
        let (dx, dy) = (ahead[0] - start[0], ahead[1] - start[1]);
        let len = dx.hypot(dy);
        PersonSpec {
            id: k as u32 + 1,
            start: [start[0] + along * dx / len, start[1] + along * dy / len],
            radius: 0.25,
            speed: 0.8 + 0.1 * (k % 3) as f64,
            waypoints: Some(waypoints),
            random: None,
            go_to: None,
        }
    };
    let object = |id: u32, x: f64, y: f64| ObjectSpec {
        id,
        label: "landmark".into(),
        pose: [x, y, 0.0],
        disc: Some(0.1),
        box_: None,
    };
    Scenario {
        name: format!("bench-{beams}-beams-{people}-people"),
        map: map.to_path_buf(),
        seed: 5,
        unknown: Default::default(),
        rates: Rates {
            control_hz: 20,
            lidar_hz: 10,
            camera_hz: 10,
            odometry_hz: 20,
        },
        robot: RobotSpec {
            start: [5.0, 9.0, std::f64::consts::FRAC_PI_2],
            radius: 0.25,
            limits: Default::default(),
        },
        lidar: LidarSpec {
            beams,
            ..LidarSpec::default()
        },
        camera: CameraSpec::default(),
        odometry: OdometrySpec::default(),
        objects: vec![
            object(1, 8.0, 4.25),
            object(2, 20.0, 4.25),
            object(3, 25.75, 12.0),
            object(4, 12.0, 15.75),
            object(5, 4.25, 8.0),
        ],
        people: (0..people).map(person).collect(),
        events: Vec::new(),
        goals: Vec::new(),
        variants: Vec::new(),
        stale_map_closed: Vec::new(),
    }
}

/// Simulated seconds per wall second for one configuration (median).
fn factor(map: &Path, beams: usize, people: usize, seconds: f64, repeat: usize) -> Result<f64> {
    let mut runs = Vec::new();
    for _ in 0..repeat {
        let mut sim = Simulator::new(scenario(map, beams, people), map, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut twist = Twist::default();
        let t0 = Instant::now();
        sim_backend::run(
            &mut sim,
            Pacing::Lockstep,
            Duration::from_secs_f64(seconds),
            |f| {
                if let Some(scan) = &f.scan {
                    let n = scan.ranges.len();
                    // Beams within ±30° of straight ahead.
                    let ahead = (0..n)
                        .filter(|&i| scan.bearing(i).abs() < 0.52)
                        .map(|i| scan.ranges[i]);
                    let blocked =
                        ahead.fold(
                            f64::INFINITY,
                            |m, r| if r.is_finite() { m.min(r) } else { m },
                        ) < 0.8;
                    twist = if blocked {
                        Twist {
                            linear: 0.0,
                            angular: 1.2,
                        }
                    } else {
                        Twist {
                            linear: 0.8,
                            angular: 0.0,
                        }
                    };
                }
                Some(Command {
                    twist,
                    estimate: None,
                })
            },
        );
        runs.push(seconds / t0.elapsed().as_secs_f64());
    }
    runs.sort_by(f64::total_cmp);
    Ok(runs[runs.len() / 2])
}

pub(crate) fn run(b: &SimBench) -> Result<()> {
    if !(b.seconds.is_finite() && b.seconds > 0.0) || b.repeat == 0 {
        bail!("--seconds must be positive and --repeat at least 1");
    }
    if !b.map.is_file() {
        bail!(
            "{}: no such map; run from the repository root or pass --map (petrinav sim office-map writes it)",
            b.map.display()
        );
    }
    let map = b
        .map
        .canonicalize()
        .with_context(|| format!("resolving {}", b.map.display()))?;
    let reference = factor(&map, 360, 5, b.seconds, b.repeat)?;
    let mut beams = Vec::new();
    for n in [90, 180, 360, 720, 1440] {
        let f = if n == 360 {
            reference
        } else {
            factor(&map, n, 5, b.seconds, b.repeat)?
        };
        beams.push((n, f));
    }
    let mut people = Vec::new();
    for n in [0, 5, 10, 20, 40] {
        let f = if n == 5 {
            reference
        } else {
            factor(&map, 360, n, b.seconds, b.repeat)?
        };
        people.push((n, f));
    }
    // Wall time per simulated second, in microseconds: what each beam or
    // person adds.
    let cost = |f: f64| 1e6 / f;
    if b.json {
        println!(
            "{}",
            json!({
                "realtime_factor": reference,
                "goal": 5000.0,
                "stage_anchor": 1000.0,
                "vs_stage_anchor": reference / 1000.0,
                "sim_seconds": b.seconds,
                "repeat": b.repeat,
                "beam_scaling": beams.iter().map(|(n, f)| json!({"beams": n, "realtime_factor": f, "us_per_sim_s": cost(*f)})).collect::<Vec<_>>(),
                "people_scaling": people.iter().map(|(n, f)| json!({"people": n, "realtime_factor": f, "us_per_sim_s": cost(*f)})).collect::<Vec<_>>(),
            })
        );
    } else {
        println!(
            "office map, 360 beams @ 10 Hz, camera @ 10 Hz, control @ 20 Hz, 5 people, {} s simulated × {} runs",
            b.seconds, b.repeat
        );
        println!(
            "realtime factor: {reference:.0}×  (goal ≥ 5000×; Stage's published ~1000× → {:.1}× that)",
            reference / 1000.0
        );
        println!("beams   factor   µs per simulated s");
        for (n, f) in &beams {
            println!("{n:>5} {f:>9.0}× {:>10.1}", cost(*f));
        }
        println!("people  factor   µs per simulated s");
        for (n, f) in &people {
            println!("{n:>5} {f:>9.0}× {:>10.1}", cost(*f));
        }
    }
    Ok(())
}
