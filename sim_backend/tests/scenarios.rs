//! The simulator on the office map: analytic sensor checks, collisions,
//! repeatability, the shipped scenarios, and bad input.

use std::path::{Path, PathBuf};
use std::time::Duration;

use interfaces::geometry::Twist;
use sim_backend::{Command, Pacing, SimEvent, Simulator};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Writes a scenario on the office map into a temporary folder.
fn scenario(name: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("petrinav-sim-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    let map = repo().join("config/maps/office.yaml");
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\nmap = {:?}\nseed = 1\n{body}",
            map.display().to_string()
        ),
    )
    .unwrap();
    path
}

const QUIET: &str = "
[lidar]
noise_std = 0.0
[camera]
range_std = 0.0
bearing_std = 0.0
yaw_std = 0.0
miss_probability = 0.0
[odometry]
variance_per_metre = [0.0, 0.0]
";

#[test]
fn lidar_ranges_match_the_geometry() {
    let path = scenario(
        "lidar",
        &format!(
            "[robot]\nstart = [10.0, 5.0, 0.0]\n{QUIET}
[[objects]]
id = 1
label = \"post\"
pose = [13.0, 5.0, 0.0]
disc = 0.2
[[objects]]
id = 2
label = \"crate\"
pose = [7.0, 5.0, 0.0]
box = [0.4, 1.0]
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let scan = sim.sense().scan.expect("a sweep at t = 0");
    assert_eq!(scan.ranges.len(), 360);
    let beam = |deg: f64| {
        ((deg.to_radians() - scan.angle_min) / scan.angle_increment).round() as usize % 360
    };
    let near = |got: f64, want: f64| assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    // East: the near side of the post, 3 m away with radius 0.2.
    near(scan.ranges[beam(0.0)], 2.8);
    // West: the crate's face at x = 7.2.
    near(scan.ranges[beam(180.0)], 2.8);
    // North: the first wall cell of the inner block starts at y = 5.90.
    near(scan.ranges[beam(90.0)], 0.9);
    // South: the last wall cell of the south wall ends at y = 4.10.
    near(scan.ranges[beam(-90.0)], 0.9);
    // 45° up: the same wall, along the diagonal.
    near(scan.ranges[beam(45.0)], 0.9 * std::f64::consts::SQRT_2);
    // Beams grazing past the post: y offset 0.2·sin → miss at 5°.
    let off = scan.ranges[beam(5.0)];
    assert!(off > 3.0, "{off}");
}

#[test]
fn camera_sees_objects_in_view_but_not_through_walls() {
    let path = scenario(
        "camera",
        &format!(
            "[robot]\nstart = [10.0, 5.0, 0.0]\n{QUIET}
[[objects]]
id = 1
label = \"cabinet\"
pose = [13.0, 5.7, 0.5]
box = [1.0, 0.4]
[[objects]]
id = 2
label = \"hidden\"
pose = [14.0, 8.0, 0.0]
disc = 0.2
[[objects]]
id = 3
label = \"behind\"
pose = [7.0, 5.0, 0.0]
disc = 0.2
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let d = sim.sense().detections.expect("a frame at t = 0");
    assert_eq!(d.objects.len(), 1, "{:?}", d.objects);
    let o = &d.objects[0];
    assert_eq!((o.id, o.label.as_str()), (1, "cabinet"));
    assert!((o.range - 3.0f64.hypot(0.7)).abs() < 1e-12);
    assert!((o.bearing - 0.7f64.atan2(3.0)).abs() < 1e-12);
    assert!((o.relative_yaw - 0.5).abs() < 1e-12);
}

#[test]
fn odometry_without_error_follows_the_motion_and_with_error_drifts() {
    let run = |body: &str| {
        let path = scenario("odom", &format!("[robot]\nstart = [5.0, 5.0, 0.0]\n{body}"));
        let mut sim = Simulator::load(&path, None).unwrap();
        sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(20), |_| {
            Some(Command {
                twist: Twist {
                    linear: 0.8,
                    angular: 0.0,
                },
                estimate: None,
            })
        });
        // Odometry at 20 Hz is due at every tick, the last one included.
        let odom = sim.sense().odometry.expect("odometry at the end");
        (sim.ground_truth(), odom)
    };
    let (truth, odom) = run(QUIET);
    assert!((truth.x - 5.0 - odom.pose.x).abs() < 1e-9 && odom.pose.y.abs() < 1e-9);
    let (truth, odom) = run("[odometry]\nvariance_per_metre = [4e-4, 4e-4]\n");
    let err = (truth.x - 5.0 - odom.pose.x).hypot(truth.y - 5.0 - odom.pose.y);
    assert!(err > 1e-3, "odometry should drift, error {err}");
    assert!(odom.covariance[(0, 0)] > 0.0);
}

#[test]
fn a_fast_robot_is_stopped_at_a_thin_wall_not_tunnelled_through() {
    // 40 m/s at 20 Hz is 2 m per step; the wall is 0.15 m thick.
    let path = scenario(
        "tunnel",
        &format!(
            "[robot]\nstart = [5.0, 10.0, 0.0]\nlimits = {{ max_linear = 40.0, max_angular = 1.0, max_linear_accel = 1000.0, max_angular_accel = 1.0 }}\n{QUIET}"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let mut events = Vec::new();
    for _ in 0..5 {
        sim.sense();
        events.extend(sim.advance(Twist {
            linear: 40.0,
            angular: 0.0,
        }));
    }
    assert_eq!(
        events,
        [SimEvent::Collision {
            with: "wall".into()
        }]
    );
    let p = sim.ground_truth();
    // The inner block's west wall starts at x = 5.90; the robot stops short.
    assert!(p.x + 0.25 <= 5.90 + 1e-9 && p.x > 5.4, "{p:?}");
    assert_eq!(sim.velocity(), Twist::default());
}

#[test]
fn a_closed_door_stops_the_lidar() {
    let path = scenario(
        "door",
        &format!(
            "[robot]\nstart = [9.0, 5.0, 1.5707963267948966]\n{QUIET}
[[events]]
at = 1.0
close_region = {{ name = \"door_i1\", min = [8.5, 5.9], max = [9.5, 6.1] }}
[[events]]
at = 2.0
open_region = \"door_i1\"
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let ahead = |sim: &mut Simulator| {
        let scan = loop {
            if let Some(s) = sim.sense().scan {
                break s;
            }
            sim.advance(Twist::default());
        };
        let i = ((std::f64::consts::FRAC_PI_2 - std::f64::consts::FRAC_PI_2 - scan.angle_min)
            / scan.angle_increment)
            .round() as usize;
        sim.advance(Twist::default());
        scan.ranges[i]
    };
    // Through the open door of room I1 to its far wall at y = 13.9.
    let open = ahead(&mut sim);
    assert!((open - 8.9).abs() < 1e-9, "{open}");
    while sim.now() < Duration::from_secs(1) {
        sim.sense();
        sim.advance(Twist::default());
    }
    let closed = ahead(&mut sim);
    assert!(closed < 1.0, "{closed}");
    while sim.now() < Duration::from_secs(2) {
        sim.sense();
        sim.advance(Twist::default());
    }
    assert!((ahead(&mut sim) - 8.9).abs() < 1e-9);
}

/// Every frame of a run, as bits.
fn fingerprint(path: &Path, variant: Option<&str>, seconds: u64) -> Vec<u64> {
    let mut sim = Simulator::load(path, variant).unwrap();
    let mut bits = Vec::new();
    let traj = sim_backend::run(
        &mut sim,
        Pacing::Lockstep,
        Duration::from_secs(seconds),
        |f| {
            if let Some(s) = &f.scan {
                bits.extend(s.ranges.iter().map(|r| r.to_bits()));
            }
            if let Some(d) = &f.detections {
                for o in &d.objects {
                    bits.extend([u64::from(o.id), o.range.to_bits(), o.bearing.to_bits()]);
                }
            }
            if let Some(o) = &f.odometry {
                bits.extend([
                    o.pose.x.to_bits(),
                    o.pose.y.to_bits(),
                    o.pose.theta.to_bits(),
                ]);
            }
            let t = f.stamp.as_secs_f64();
            Some(Command {
                twist: Twist {
                    linear: 0.6,
                    angular: 0.3 * (0.5 * t).sin(),
                },
                estimate: None,
            })
        },
    );
    for r in &traj.rows {
        bits.extend([
            r.truth.x.to_bits(),
            r.truth.y.to_bits(),
            r.truth.theta.to_bits(),
        ]);
    }
    bits
}

#[test]
fn the_same_seed_gives_a_bit_identical_run() {
    let path = repo().join("config/scenarios/path_blocking.toml");
    let a = fingerprint(&path, None, 20);
    let b = fingerprint(&path, None, 20);
    assert!(a.len() > 50_000);
    assert_eq!(a, b);
    // And the comparison can fail: another seed, another run.
    // The copy goes to a temporary folder, so its map path is made absolute.
    let map = repo().join("config/maps/office.yaml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("seed = 53", "seed = 54")
        .replace(
            "\"../maps/office.yaml\"",
            &format!("{:?}", map.display().to_string()),
        );
    let dir = std::env::temp_dir().join(format!("petrinav-sim-seed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let other = dir.join("path_blocking_seed54.toml");
    std::fs::write(&other, text).unwrap();
    let c = fingerprint(&other, None, 20);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_ne!(a, c);
}

#[test]
fn shipped_scenarios_load_and_run() {
    for (file, variants) in [
        ("path_blocking.toml", vec![None]),
        ("path_blocking_detour.toml", vec![None]),
        ("map_update.toml", vec![None]),
        (
            "pose_uncertainty.toml",
            vec![Some("stale_map"), Some("matching_map")],
        ),
    ] {
        for v in variants {
            let path = repo().join("config/scenarios").join(file);
            let mut sim = Simulator::load(&path, v).unwrap_or_else(|e| panic!("{e}"));
            assert!(!sim.scenario().goals.is_empty(), "{file}");
            let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(5), |_| {
                Some(Command::default())
            });
            assert_eq!(traj.rows.len(), 101, "{file}");
        }
    }
}

#[test]
fn the_pose_uncertainty_variants_differ_only_in_object_3() {
    let path = repo().join("config/scenarios/pose_uncertainty.toml");
    let stale = Simulator::load(&path, Some("stale_map")).unwrap();
    let matching = Simulator::load(&path, Some("matching_map")).unwrap();
    let pose = |s: &Simulator, id| s.world().objects.iter().find(|o| o.id == id).unwrap().pose;
    assert_ne!(pose(&stale, 3), pose(&matching, 3));
    for id in [1, 2, 4] {
        assert_eq!(pose(&stale, id), pose(&matching, id));
    }
}

#[test]
fn bad_scenarios_get_errors_naming_the_file_and_key() {
    let cases = [
        ("map = \"nowhere.yaml\"\n", "`map`"),
        ("[robot]\nstart = [5.0, 5.0, 0.0]\n[[objects]]\nid = 1\nlabel = \"a\"\npose = [8.0, 4.5, 0.0]\ndisc = 0.1\n[[events]]\nat = 1.0\nmove_object = { id = 7, pose = [8.0, 4.5, 0.0] }\n", "`events[0].move_object.id`"),
        ("[robot]\nstart = [5.0, 5.0, 0.0]\n[[goals]]\npose = [45.0, 5.0, 0.0]\n", "`goals[0].pose`"),
        ("[robot]\nstart = [5.0, 5.0, 0.0]\nwheels = 3\n", "unknown field `wheels`"),
        ("[robot]\nstart = [4.0, 5.0, 0.0]\n", "`robot.start`: the robot would start inside a wall"),
        ("[robot]\nstart = [5.0, 5.0, 0.0]\n[[objects]]\nid = 1\nlabel = \"a\"\npose = [8.0, 4.5, 0.0]\n", "`objects[0]`"),
    ];
    for (k, (body, want)) in cases.iter().enumerate() {
        let path = if body.starts_with("map") {
            let dir = std::env::temp_dir().join(format!("petrinav-sim-bad-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let p = dir.join("bad.toml");
            std::fs::write(
                &p,
                format!("{body}seed = 1\n[robot]\nstart = [5.0, 5.0, 0.0]\n"),
            )
            .unwrap();
            p
        } else {
            scenario(&format!("bad{k}"), body)
        };
        let err = Simulator::load(&path, None)
            .err()
            .unwrap_or_else(|| panic!("case {k} loaded"))
            .to_string();
        assert!(err.contains(want), "case {k}: {err}");
        assert!(
            err.contains(&path.display().to_string()),
            "case {k} does not name the file: {err}"
        );
    }
}

#[test]
fn runs_on_the_nav2_maps() {
    let shared = match std::env::var_os("PETRINAV_SHARED") {
        Some(p) => PathBuf::from(p),
        None => repo().join("../shared"),
    };
    for name in [
        "depot",
        "tb3_sandbox",
        "map_circular",
        "warehouse",
        "100by100_10",
    ] {
        let yaml = shared.join("maps/nav2").join(format!("{name}.yaml"));
        let (grid, _) = interfaces::map_server::load(&yaml)
            .unwrap_or_else(|e| panic!("{e} (set PETRINAV_SHARED)"));
        // The free cell farthest from any wall, as the start.
        let world = sim_backend::world::World::new(grid.clone());
        let mut best = None;
        for r in (0..grid.height).step_by(4) {
            for c in (0..grid.width).step_by(4) {
                if grid.get((c, r)) != Some(interfaces::maps::FREE) {
                    continue;
                }
                let (x, y) = grid.cell_to_world((c, r));
                let clear = world.occupancy.ray(x, y, 0.0, 50.0).unwrap_or(50.0);
                if !world.occupancy.disc_hits_wall(x, y, 0.3)
                    && best.is_none_or(|(_, _, b)| clear > b)
                {
                    best = Some((x, y, clear));
                }
            }
        }
        let (x, y, _) = best.unwrap_or_else(|| panic!("{name}: no free start"));
        let dir = std::env::temp_dir().join(format!("petrinav-nav2-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        std::fs::write(
            &path,
            format!(
                "name = \"{name}\"\nmap = {:?}\nseed = 3\n[robot]\nstart = [{x}, {y}, 0.0]\n",
                yaml.display().to_string()
            ),
        )
        .unwrap();
        let mut sim = Simulator::load(&path, None).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut hits = 0;
        let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(10), |f| {
            if let Some(s) = &f.scan {
                hits += s.ranges.iter().filter(|r| r.is_finite()).count();
            }
            Some(Command {
                twist: Twist {
                    linear: 0.3,
                    angular: 0.4,
                },
                estimate: None,
            })
        });
        // One row per tick, and the state after the last step.
        assert_eq!(traj.rows.len(), 201, "{name}");
        assert!(hits > 0, "{name}: the lidar never saw a wall");
    }
}

#[test]
fn hostile_values_are_errors_naming_the_file_and_key() {
    const R: &str = "[robot]\nstart = [5.0, 5.0, 0.0]\n";
    let obj = |extra: &str| format!("{R}[[objects]]\nid = 1\nlabel = \"a\"\n{extra}\n");
    let person = |extra: &str| format!("{R}[[people]]\nid = 1\nstart = [8.0, 5.0]\n{extra}\n");
    let cases: Vec<(String, &str)> = vec![
        ("[robot]\nstart = [5.0, 5.0, nan]\n".into(), "`robot.start`"),
        ("[robot]\nstart = [5.0, 5.0, inf]\n".into(), "`robot.start`"),
        (
            obj("pose = [8.0, 4.5, nan]\ndisc = 0.1"),
            "`objects[0].pose`",
        ),
        (
            obj("pose = [8.0, 4.5, 0.0]\ndisc = inf"),
            "`objects[0].disc`",
        ),
        (
            obj("pose = [4.0, 5.0, 0.0]\ndisc = 0.3"),
            "`objects[0].pose`: object 1 at (4, 5) is inside a wall",
        ),
        (
            obj("pose = [5.2, 5.0, 0.0]\ndisc = 0.3"),
            "`robot.start`: the robot would start inside a object 1",
        ),
        (
            format!("{R}[[goals]]\npose = [8.0, 5.0, nan]\n"),
            "`goals[0].pose`",
        ),
        (
            format!("{R}[[goals]]\npose = [8.0, 5.0, 0.0]\ntolerance = nan\n"),
            "`goals[0].tolerance`",
        ),
        (
            format!("{R}[[goals]]\npose = [8.0, 5.0, 0.0]\ntolerance = -1.0\n"),
            "`goals[0].tolerance`",
        ),
        (
            format!(
                "{}[[events]]\nat = 1.0\nmove_object = {{ id = 1, pose = [8.0, 4.5, nan] }}\n",
                obj("pose = [8.0, 4.5, 0.0]\ndisc = 0.1")
            ),
            "`events[0].move_object.pose`",
        ),
        (person("radius = inf"), "`people[0].radius`"),
        (person("speed = inf"), "`people[0].speed`"),
        (person("waypoints = []"), "`people[0].waypoints`"),
        (
            format!("{}[[people]]\nid = 1\nstart = [9.0, 5.0]\n", person("")),
            "`people[1].id`: id 1 is used twice",
        ),
        (
            format!("{R}[[people]]\nid = 1\nstart = [4.0, 5.0]\n"),
            "`people[0].start`: person 1 would start inside a wall",
        ),
        (format!("{R}[lidar]\nbeams = 0\n"), "`lidar.beams`"),
        (format!("{R}[lidar]\nbeams = 100000000\n"), "`lidar.beams`"),
        (format!("{R}[lidar]\ndropout = 2.0\n"), "`lidar.dropout`"),
        (
            format!("{R}[lidar]\nnoise_std = -1.0\n"),
            "`lidar.noise_std`",
        ),
        (
            format!("{R}[lidar]\nrange_min = 5.0\nrange_max = 2.0\n"),
            "`lidar.range_min`",
        ),
        (
            format!("{R}[camera]\nfov_deg = -30.0\n"),
            "`camera.fov_deg`",
        ),
        (
            format!("{R}[camera]\nmiss_probability = 1.5\n"),
            "`camera.miss_probability`",
        ),
        (
            format!("{R}[odometry]\nvariance_per_metre = [nan, 0.0]\n"),
            "`odometry.variance_per_metre[0]`",
        ),
        (
            format!("{R}[rates]\nodometry_hz = 0\n"),
            "`rates.odometry_hz`",
        ),
        (
            format!("{R}[[events]]\nat = 3.0\nopen_region = \"door\"\n"),
            "`events[0].open_region`: no region `door`",
        ),
    ];
    for (k, (body, want)) in cases.iter().enumerate() {
        let path = scenario(&format!("hostile{k}"), body);
        let err = Simulator::load(&path, None)
            .err()
            .unwrap_or_else(|| panic!("case {k} loaded: {body}"))
            .to_string();
        assert!(err.contains(want), "case {k}: {err}");
        assert!(err.contains(&path.display().to_string()), "case {k}: {err}");
    }
}

#[test]
fn trajectory_rows_pair_each_time_with_the_pose_at_that_time() {
    let path = scenario(
        "timing",
        &format!(
            "[robot]\nstart = [5.0, 5.0, 0.0]\n{QUIET}
[[objects]]
id = 1
label = \"post\"
pose = [8.0, 6.5, 0.0]
disc = 0.1
[[events]]
at = 0.0
move_object = {{ id = 1, pose = [8.0, 6.4, 0.0] }}
[[events]]
at = 2.0
move_object = {{ id = 1, pose = [8.0, 6.6, 0.0] }}
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(3), |_| {
        Some(Command {
            twist: Twist {
                linear: 0.5,
                angular: 0.0,
            },
            estimate: None,
        })
    });
    let first = &traj.rows[0];
    assert_eq!(first.t, Duration::ZERO);
    assert_eq!(first.truth.x, 5.0, "the first row is the start");
    assert!(matches!(
        first.events[..],
        [SimEvent::ObjectMoved { id: 1, .. }]
    ));
    // The event at 2.0 s is on the row of 2.0 s, not the tick before.
    let moved: Vec<f64> = traj
        .rows
        .iter()
        .filter(|r| !r.events.is_empty())
        .map(|r| r.t.as_secs_f64())
        .collect();
    assert_eq!(moved, [0.0, 2.0]);
    // Each row's pose is where the robot is at that row's time.
    for r in &traj.rows {
        let want = 5.0 + sim_backend_distance(r.t.as_secs_f64());
        assert!(
            (r.truth.x - want).abs() < 1e-9,
            "t {:?}: {} vs {want}",
            r.t,
            r.truth.x
        );
    }
    assert_eq!(traj.rows.last().unwrap().t, Duration::from_secs(3));
}

/// How far a robot starting at rest has come after `t` s commanded at
/// 0.5 m/s with the default acceleration limit of 1.5 m/s², at 20 Hz
/// steps (the speed changes once per step).
fn sim_backend_distance(t: f64) -> f64 {
    let (dt, mut v, mut x) = (0.05, 0.0_f64, 0.0);
    let steps = (t / dt).round() as usize;
    for _ in 0..steps {
        v = (v + 1.5 * dt).min(0.5);
        x += v * dt;
    }
    x
}

#[test]
fn non_finite_commands_stop_the_robot_and_are_recorded() {
    let path = scenario("nan", &format!("[robot]\nstart = [5.0, 5.0, 0.0]\n{QUIET}"));
    let mut sim = Simulator::load(&path, None).unwrap();
    let mut k = 0;
    let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(2), |_| {
        k += 1;
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        Some(Command {
            twist: match k {
                1..=10 => Twist {
                    linear: 0.5,
                    angular: 0.0,
                },
                11 => Twist {
                    linear: bad[0],
                    angular: 0.0,
                },
                12 => Twist {
                    linear: 0.0,
                    angular: bad[0],
                },
                13 => Twist {
                    linear: bad[1],
                    angular: bad[2],
                },
                _ => Twist {
                    linear: 0.0,
                    angular: 1e300,
                },
            },
            estimate: None,
        })
    });
    let rejected = traj
        .rows
        .iter()
        .flat_map(|r| &r.events)
        .filter(|e| matches!(e, SimEvent::CommandRejected { .. }))
        .count();
    assert_eq!(rejected, 3);
    for r in &traj.rows {
        assert!(r.truth.x.is_finite() && r.truth.y.is_finite() && r.truth.theta.is_finite());
        for e in &r.events {
            assert!(!matches!(e, SimEvent::Collision { .. }), "{e:?}");
        }
    }
}

/// The detections of the first camera frame of a quiet scenario with these
/// objects, the robot at (10, 5) facing +x.
fn seen(objects: &str) -> Vec<u32> {
    let path = scenario(
        "seen",
        &format!("[robot]\nstart = [10.0, 5.0, 0.0]\n{QUIET}\n{objects}"),
    );
    let mut sim = Simulator::load(&path, None).unwrap_or_else(|e| panic!("{e}"));
    let mut ids: Vec<u32> = sim
        .sense()
        .detections
        .expect("a frame at t = 0")
        .objects
        .iter()
        .map(|o| o.id)
        .collect();
    ids.sort_unstable();
    ids
}

#[test]
fn an_object_right_behind_a_larger_one_is_hidden_but_one_peeking_out_is_seen() {
    // A 1.2 m box at 12 m across the line of sight; a disc just behind it.
    let wall_of_box =
        "[[objects]]\nid = 1\nlabel = \"crate\"\npose = [12.0, 5.0, 0.0]\nbox = [0.4, 1.2]\n";
    let behind = "[[objects]]\nid = 2\nlabel = \"post\"\npose = [12.6, 5.0, 0.0]\ndisc = 0.2\n";
    assert_eq!(seen(&format!("{wall_of_box}{behind}")), [1]);
    // Beside the box's end, it peeks out and is seen.
    let peeking = "[[objects]]\nid = 2\nlabel = \"post\"\npose = [12.6, 5.75, 0.0]\ndisc = 0.2\n";
    assert_eq!(seen(&format!("{wall_of_box}{peeking}")), [1, 2]);
    // A person standing in front hides it too.
    let person = "[[people]]\nid = 1\nstart = [11.0, 5.0]\nradius = 0.3\nspeed = 0.0\n";
    assert_eq!(seen(&format!("{behind}{person}")), Vec::<u32>::new());
}

#[test]
fn a_box_behind_a_wall_is_not_seen_even_when_its_corners_are_near_the_wall() {
    // The corridor's south wall spans y 3.85..4.15 (a door at x 10.75..11.75);
    // a long shelf just beyond it, so close that its bounding circle reaches
    // past the wall towards the robot.
    let hidden =
        "[[objects]]\nid = 7\nlabel = \"shelf\"\npose = [9.2, 3.6, 0.0]\nbox = [2.0, 0.3]\n";
    assert_eq!(seen(hidden), Vec::<u32>::new());
    // Below the door it is in plain sight.
    let in_sight =
        "[[objects]]\nid = 7\nlabel = \"shelf\"\npose = [11.6, 3.6, 0.0]\nbox = [0.6, 0.3]\n";
    assert_eq!(seen(in_sight), [7]);
}

#[test]
fn detections_report_their_variance_and_phantoms_and_wrong_ids_come_at_their_rates() {
    let path = scenario(
        "rates",
        "[robot]\nstart = [10.0, 5.0, 0.0]
[rates]
camera_hz = 20
[camera]
range_std = 0.05
bearing_std = 0.02
yaw_std = 0.03
miss_probability = 0.0
false_positives_per_frame = 0.5
wrong_id_probability = 0.2
[[objects]]
id = 1
label = \"a\"
pose = [12.0, 5.5, 0.0]
disc = 0.2
[[objects]]
id = 2
label = \"b\"
pose = [12.0, 4.5, 0.0]
disc = 0.2
",
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let frames = 2000;
    let (mut total, mut wrong) = (0usize, 0usize);
    for _ in 0..frames {
        let d = sim.sense().detections.expect("camera at 20 Hz");
        for o in &d.objects {
            assert_eq!(
                o.variance,
                [0.05f64.powi(2), 0.02f64.powi(2), 0.03f64.powi(2)]
            );
            total += 1;
            // True detections are at bearing ±0.46; the other id's object
            // sits on the other side.
            if (o.id == 1) != (o.bearing > 0.0) && (o.range - 2.06).abs() < 0.3 {
                wrong += 1;
            }
        }
        sim.advance(Twist::default());
    }
    // Two true detections a frame plus 0.5 phantoms on average.
    let per_frame = total as f64 / frames as f64;
    assert!((per_frame - 2.5).abs() < 0.1, "{per_frame}");
    let wrong_rate = wrong as f64 / (2 * frames) as f64;
    assert!((wrong_rate - 0.2).abs() < 0.04, "{wrong_rate}");
}

#[test]
fn the_pose_uncertainty_variants_share_every_camera_stream_but_the_moved_objects() {
    let path = repo().join("config/scenarios/pose_uncertainty.toml");
    let run = |variant| {
        let mut sim = Simulator::load(&path, Some(variant)).unwrap();
        let mut seen = Vec::new();
        sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(30), |f| {
            if let Some(d) = &f.detections {
                for o in d.objects.iter().filter(|o| o.id != 3) {
                    seen.push((f.stamp, o.id, o.range.to_bits(), o.bearing.to_bits()));
                }
            }
            Some(Command {
                twist: Twist {
                    linear: 0.6,
                    angular: 0.0,
                },
                estimate: None,
            })
        });
        seen
    };
    let (stale, matching) = (run("stale_map"), run("matching_map"));
    assert!(stale.len() > 50, "{}", stale.len());
    assert_eq!(stale, matching);
}

#[test]
fn unknown_map_cells_are_solid_unless_the_scenario_says_free() {
    let shared = match std::env::var_os("PETRINAV_SHARED") {
        Some(p) => PathBuf::from(p),
        None => repo().join("../shared"),
    };
    let yaml = shared.join("maps/nav2/tb3_sandbox.yaml");
    let (grid, _) = interfaces::map_server::load(&yaml).unwrap();
    // An unknown cell with unknown cells around it.
    let mut cell = None;
    'find: for r in 2..grid.height - 2 {
        for c in 2..grid.width - 2 {
            let around = (r - 2..=r + 2).all(|rr| {
                (c - 2..=c + 2).all(|cc| grid.get((cc, rr)) == Some(interfaces::maps::UNKNOWN))
            });
            if around {
                cell = Some((c, r));
                break 'find;
            }
        }
    }
    let (x, y) = grid.cell_to_world(cell.expect("tb3_sandbox has unknown space"));
    let write = |unknown: &str| {
        let dir =
            std::env::temp_dir().join(format!("petrinav-unknown-{}-{unknown}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("s.toml");
        std::fs::write(
            &p,
            format!(
                "map = {:?}\nseed = 1\n{unknown}[robot]\nstart = [{x}, {y}, 0.0]\nradius = 0.02\n",
                yaml.display().to_string()
            ),
        )
        .unwrap();
        p
    };
    let blocked = Simulator::load(&write(""), None).err().expect("refused");
    assert!(
        blocked
            .to_string()
            .contains("`robot.start`: the robot would start inside a wall"),
        "{blocked}"
    );
    Simulator::load(&write("unknown = \"free\"\n"), None).expect("free unknown space");
    let bad = Simulator::load(&write("unknown = \"maybe\"\n"), None)
        .err()
        .unwrap();
    assert!(bad.to_string().contains("unknown variant `maybe`"), "{bad}");
}

#[test]
fn a_person_the_robot_has_come_near_may_always_walk_away_from_it() {
    // The robot stands 2 cm behind a person, inside the room people leave
    // it; the person sets off away from it, and is not held there.
    let path = scenario(
        "walk-away",
        &format!(
            "[robot]\nstart = [8.0, 5.0, 0.0]\n{QUIET}
[[people]]
id = 4
start = [8.52, 5.0]
speed = 1.0
go_to = {{ at = 0.0, target = [11.0, 5.0] }}
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(5), |_| {
        Some(Command {
            twist: Twist::default(),
            estimate: None,
        })
    });
    let person = &sim.world().people[0];
    assert!(
        (person.x - 11.0).abs() < 1e-9,
        "held by the robot at {}",
        person.x
    );
    assert!(!traj
        .rows
        .iter()
        .flat_map(|r| &r.events)
        .any(|e| matches!(e, SimEvent::Contact { .. } | SimEvent::Collision { .. })));
}

#[test]
fn a_person_walking_into_the_standing_robot_stops_and_the_robot_can_leave() {
    // The person's target is the robot's own spot.
    let path = scenario(
        "contact",
        &format!(
            "[robot]\nstart = [8.0, 5.0, 3.14159]\n{QUIET}
[[people]]
id = 4
start = [11.0, 5.0]
speed = 1.0
go_to = {{ at = 0.0, target = [8.0, 5.0] }}
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let mut k = 0;
    let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(10), |_| {
        k += 1;
        // Stand for 5 s, then drive away (west).
        let linear = if k > 100 { 0.5 } else { 0.0 };
        Some(Command {
            twist: Twist {
                linear,
                angular: 0.0,
            },
            estimate: None,
        })
    });
    let events: Vec<&SimEvent> = traj.rows.iter().flat_map(|r| &r.events).collect();
    let contacts: Vec<_> = events
        .iter()
        .filter(|e| matches!(e, SimEvent::Contact { person: 4, with } if with == "robot"))
        .collect();
    assert_eq!(contacts.len(), 1, "{events:?}");
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, SimEvent::Collision { .. })),
        "{events:?}"
    );
    // The person stands where the robot stood, not on top of it.
    let person = &sim.world().people[0];
    let end = traj.rows.last().unwrap().truth;
    assert!((person.x - end.x).hypot(person.y - end.y) >= person.radius + 0.25);
    // The robot got away: 2 m west of where it stood.
    assert!(end.x < 6.0, "{end:?}");
}

#[test]
fn the_prior_object_map_is_the_file_before_any_event_moved_an_object() {
    let path = repo().join("config/scenarios/pose_uncertainty.toml");
    let stale = Simulator::load(&path, Some("stale_map")).unwrap();
    let prior = stale.prior_object_map();
    // Object 3 moved at t = 0 in the world, not in the map the robot has.
    let truth = stale
        .world()
        .objects
        .iter()
        .find(|o| o.id == 3)
        .unwrap()
        .pose;
    let believed = prior.get(3).unwrap().pose;
    assert!(truth.distance(&believed) > 1.0, "{truth:?} vs {believed:?}");
    assert_eq!(prior.objects.len(), 5);
    assert_eq!(
        stale.start_pose(),
        sim_backend::scenario::pose3(stale.scenario().robot.start)
    );
    let matching = Simulator::load(&path, Some("matching_map")).unwrap();
    assert_eq!(matching.prior_object_map(), prior);
}
