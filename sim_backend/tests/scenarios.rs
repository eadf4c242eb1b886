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
bias = [0.0, 0.0, 0.0]
noise = [0.0, 0.0, 0.0]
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
    let (truth, odom) = run("[odometry]\nbias = [0.05, 0.05, 0.05]\nnoise = [0.02, 0.02, 0.02]\n");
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
            assert_eq!(traj.rows.len(), 100, "{file}");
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
        assert_eq!(traj.rows.len(), 200, "{name}");
        assert!(hits > 0, "{name}: the lidar never saw a wall");
    }
}
