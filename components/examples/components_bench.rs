//! How fast each component handles its sensor message on the office map,
//! against the sensor's rate: the goal is at least 20× faster than the
//! sensor (a 10 Hz lidar leaves 100 ms, so a sweep must take ≤ 5 ms; the
//! simulator's camera and lidar run at 10 Hz, odometry at 20 Hz).
//!
//! `cargo run --release -p components --example components_bench -- [--json]`

use std::path::PathBuf;
use std::time::{Duration, Instant};

use components::auto_mapping::{AutoMapping, AutoMappingConfig};
use components::auto_move::{AutoMove, AutoMoveConfig};
use components::localizer::mcl::{MclConfig, MclLocalizer};
use components::localizer::{EkfConfig, EkfLocalizer};
use components::mapper::{Mapper, MapperConfig};
use components::object_recognizer::{ObjectRecognizer, RecognizerConfig};
use components::path_planner::{Costmap, PathPlanner, PlannerConfig};
use interfaces::geometry::Pose2D;
use interfaces::maps::{MapObject, ObjectMap};
use interfaces::messages::{LaserScan, NavGoal, ObjectDetection};
use nalgebra::Matrix3;

/// Median time of `runs` calls of `f`.
fn time(runs: usize, mut f: impl FnMut(usize)) -> Duration {
    let mut t: Vec<Duration> = (0..runs)
        .map(|k| {
            let t0 = Instant::now();
            f(k);
            t0.elapsed()
        })
        .collect();
    t.sort();
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let json = std::env::args().any(|a| a == "--json");
    let yaml = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/maps/office.yaml");
    let (grid, _) = interfaces::map_server::load(&yaml)?;
    // A 360-beam sweep from the south corridor, cast on the map itself.
    let pose = Pose2D::new(8.0, 5.0, 0.3);
    let n = 360;
    let inc = std::f64::consts::TAU / n as f64;
    let scan = LaserScan {
        stamp: Duration::ZERO,
        angle_min: -std::f64::consts::PI,
        angle_increment: inc,
        range_min: 0.05,
        range_max: 12.0,
        ranges: (0..n)
            .map(|k| {
                let a = pose.theta - std::f64::consts::PI + inc * k as f64;
                grid.raycast(pose.x, pose.y, a, 12.0, 50)
                    .unwrap_or(f64::INFINITY)
            })
            .collect(),
    };
    let mut mapper = Mapper::new(&grid, MapperConfig::default()).expect("the office map is a grid");
    let mapper_t = time(200, |k| mapper.integrate(&scan, pose, k as f64 * 0.1));

    let mut map = ObjectMap::default();
    for (id, x, y) in [
        (1, 8.0, 4.25),
        (2, 12.0, 5.7),
        (3, 17.0, 4.3),
        (4, 22.0, 5.75),
    ] {
        map.upsert(MapObject {
            id,
            label: "landmark".into(),
            pose: Pose2D::new(x, y, 0.0),
            covariance: Matrix3::identity() * 1e-4,
            footprint: None,
        });
    }
    let detections: Vec<ObjectDetection> = map
        .objects
        .iter()
        .map(|o| {
            let (dx, dy) = (o.pose.x - pose.x, o.pose.y - pose.y);
            ObjectDetection {
                id: o.id,
                label: o.label.clone(),
                range: dx.hypot(dy),
                bearing: dy.atan2(dx) - pose.theta,
                relative_yaw: -pose.theta,
                variance: [4e-4, 1e-4, 4e-4],
            }
        })
        .collect();
    let mut ekf = EkfLocalizer::new(
        pose,
        Matrix3::identity() * 1e-3,
        map.clone(),
        EkfConfig::default(),
    )?;
    let ekf_odom_t = time(10_000, |_| ekf.predict(Pose2D::new(0.02, 0.0, 0.001)));
    let ekf_frame_t = time(10_000, |_| {
        for d in &detections {
            ekf.correct(d);
        }
    });
    // MCL: 2000 particles about the pose; every sweep is integrated (no
    // motion gate), after a small odometry step so that the particles
    // keep their spread as when driving.
    let mcl_cfg = MclConfig {
        update_min_d: 0.0,
        update_min_a: 0.0,
        ..MclConfig::default()
    };
    let mcl_sweep = |cfg: MclConfig| -> Result<(Duration, Duration), Box<dyn std::error::Error>> {
        let mut mcl = MclLocalizer::new(&grid, pose, Matrix3::identity() * 1e-2, cfg, 1)?;
        let step = Pose2D::new(0.01, 0.0, 0.0);
        let (mut odom, mut sweeps) = (Vec::new(), Vec::new());
        for _ in 0..200 {
            let t0 = Instant::now();
            mcl.predict(step);
            odom.push(t0.elapsed());
            // Back where the scan was taken: the motion only keeps the
            // particles spread.
            mcl.predict(step.inverse());
            let t0 = Instant::now();
            mcl.correct_scan(&scan);
            sweeps.push(t0.elapsed());
        }
        odom.sort();
        sweeps.sort();
        Ok((odom[odom.len() / 2], sweeps[sweeps.len() / 2]))
    };
    let (mcl_odom_t, mcl_t) = mcl_sweep(mcl_cfg)?;
    let (_, mcl_all_t) = mcl_sweep(MclConfig {
        beam_step: 1,
        ..mcl_cfg
    })?;
    // AutoMapping: EKF-SLAM over the 4 landmarks and the office grid.
    let mut slam = AutoMapping::new(
        pose,
        Matrix3::identity() * 1e-3,
        &map,
        &grid,
        AutoMappingConfig::default(),
    )?;
    let slam_frame_t = time(10_000, |_| {
        for d in &detections {
            slam.observe(d);
        }
    });
    let slam_scan_t = time(200, |_| slam.integrate_scan(&scan));
    // A larger map: the same 4 seen among 50 (the state is 153 long).
    let mut big = map.clone();
    for id in 5..=50u32 {
        big.upsert(MapObject {
            id,
            label: "landmark".into(),
            pose: Pose2D::new(
                1.0 + f64::from(id % 10) * 3.0,
                1.0 + f64::from(id / 10) * 4.0,
                0.0,
            ),
            covariance: Matrix3::identity() * 1e-4,
            footprint: None,
        });
    }
    let mut slam50 = AutoMapping::new(
        pose,
        Matrix3::identity() * 1e-3,
        &big,
        &grid,
        AutoMappingConfig::default(),
    )?;
    let slam50_frame_t = time(2_000, |_| {
        for d in &detections {
            slam50.observe(d);
        }
    });
    let slam50_odom_t = time(10_000, |_| slam50.predict(Pose2D::new(0.02, 0.0, 0.001)));
    let slam_odom_t = time(10_000, |_| slam.predict(Pose2D::new(0.02, 0.0, 0.001)));
    let mut rec = ObjectRecognizer::new(map, RecognizerConfig::default())?;
    let rec_t = time(10_000, |_| {
        for d in &detections {
            rec.observe(d, pose, &(Matrix3::identity() * 1e-3));
        }
    });
    let mut planner = PathPlanner::new(PlannerConfig::default())?;
    let costmap = Costmap::build(&grid, None, &planner.config().inflation());
    let goal = Pose2D::new(25.0, 5.0, 0.0);
    let plan = planner.plan(&costmap, Pose2D::new(5.0, 5.0, 0.0), goal)?;
    let mut am = AutoMove::new(
        NavGoal {
            id: 1,
            pose: goal,
            tolerance: 0.3,
        },
        AutoMoveConfig::default(),
    )?;
    am.set_path(&plan.path);
    let am_t = time(10_000, |_| {
        am.step(
            pose,
            Some(&scan),
            Some(&|x: f64, y: f64| {
                costmap
                    .world_to_cell(x, y)
                    .is_some_and(|c| !costmap.traversable(c))
            }),
        );
    });
    // (name, median, the sensor's period)
    let rows = [
        (
            "mapper: one 360-beam sweep",
            mapper_t,
            Duration::from_millis(100),
        ),
        (
            "ekf: one odometry message",
            ekf_odom_t,
            Duration::from_millis(50),
        ),
        (
            "ekf: one camera frame (4 landmarks)",
            ekf_frame_t,
            Duration::from_millis(100),
        ),
        (
            "mcl: one 360-beam sweep (2000 particles, 60 beams used)",
            mcl_t,
            Duration::from_millis(100),
        ),
        (
            "mcl: one 360-beam sweep (2000 particles, all 360 used)",
            mcl_all_t,
            Duration::from_millis(100),
        ),
        (
            "mcl: one odometry message (2000 particles)",
            mcl_odom_t,
            Duration::from_millis(50),
        ),
        (
            "auto_mapping: one odometry message (4 landmarks)",
            slam_odom_t,
            Duration::from_millis(50),
        ),
        (
            "auto_mapping: one camera frame (4 landmarks)",
            slam_frame_t,
            Duration::from_millis(100),
        ),
        (
            "auto_mapping: one odometry message (50 landmarks)",
            slam50_odom_t,
            Duration::from_millis(50),
        ),
        (
            "auto_mapping: one camera frame (4 of 50 landmarks)",
            slam50_frame_t,
            Duration::from_millis(100),
        ),
        (
            "auto_mapping: one 360-beam sweep into the grid",
            slam_scan_t,
            Duration::from_millis(100),
        ),
        (
            "recognizer: one camera frame (4 objects)",
            rec_t,
            Duration::from_millis(100),
        ),
        (
            "auto_move: one control tick",
            am_t,
            Duration::from_millis(50),
        ),
    ];
    if json {
        let items: Vec<String> = rows
            .iter()
            .map(|(n, t, p)| {
                format!(
                    "{{\"what\": {n:?}, \"median_us\": {:.2}, \"times_faster_than_sensor\": {:.0}}}",
                    t.as_secs_f64() * 1e6,
                    p.as_secs_f64() / t.as_secs_f64().max(1e-12)
                )
            })
            .collect();
        println!("[{}]", items.join(", "));
    } else {
        println!(
            "office map ({} × {} cells), medians:",
            grid.width, grid.height
        );
        for (n, t, p) in rows {
            println!(
                "  {n:<58} {:>9.2} µs   {:>8.0}× faster than its sensor (goal ≥ 20×)",
                t.as_secs_f64() * 1e6,
                p.as_secs_f64() / t.as_secs_f64().max(1e-12)
            );
        }
    }
    Ok(())
}
