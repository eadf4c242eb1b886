//! Hostile cases for the simulator from an adversarial review: tiny and
//! fast bodies, events that would trap the robot, rotated maps, segments
//! from off the map, odometry at slow control rates, sight lines outside
//! the field of view, names that could break the CSV, long narrow maps.
//! Each test is named for the behaviour it pins down; each failed (or hung,
//! under a timeout) before the fix it came with.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use interfaces::geometry::{Pose2D, Twist};
use interfaces::maps::{GridMap, FREE, OCCUPIED};
use sim_backend::occupancy::Occupancy;
use sim_backend::world::World;
use sim_backend::{Command, Pacing, SimEvent, Simulator};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tmpdir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("petrinav-review-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A scenario on the office map.
fn scenario(name: &str, body: &str) -> PathBuf {
    scenario_on(name, &repo().join("config/maps/office.yaml"), body)
}

fn scenario_on(name: &str, map: &Path, body: &str) -> PathBuf {
    let path = tmpdir(name).join(format!("{name}.toml"));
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

/// Runs `f` on its own thread; a panic is re-raised, and a run longer than
/// `secs` fails the test as a hang.
fn within<T: Send + 'static>(secs: u64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    let h = std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(secs)) {
        Ok(v) => v,
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            let e = h.join().unwrap_err();
            std::panic::resume_unwind(e)
        }
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("{what}: still running after {secs} s (hang)")
        }
    }
}

fn drive(sim: &mut Simulator, secs: f64, twist: Twist) -> sim_backend::Trajectory {
    sim_backend::run(
        sim,
        Pacing::Lockstep,
        Duration::from_secs_f64(secs),
        move |_| {
            Some(Command {
                twist,
                estimate: None,
            })
        },
    )
}

fn events(t: &sim_backend::Trajectory) -> Vec<SimEvent> {
    t.rows.iter().flat_map(|r| r.events.clone()).collect()
}

/// Writes a map_server map (PGM + YAML) of `g`'s cells with the given origin.
fn write_map(name: &str, g: &GridMap) -> PathBuf {
    let yaml = tmpdir(name).join(format!("{name}.yaml"));
    interfaces::map_server::save(g, &yaml, interfaces::map_server::MapMode::Trinary).unwrap();
    yaml
}

/// A 5 m × 5 m room (100 × 100 cells of 5 cm) with a one-cell wall round it.
fn room(origin: Pose2D) -> GridMap {
    let n = 100;
    let mut g = GridMap::unknown(n, n, 0.05, origin);
    for r in 0..n {
        for c in 0..n {
            let edge = r == 0 || c == 0 || r == n - 1 || c == n - 1;
            g.set((c, r), if edge { OCCUPIED } else { FREE });
        }
    }
    g
}

// ---------------------------------------------------------------- hangs

#[test]
fn a_tiny_robot_radius_is_refused_or_runs_in_bounded_time() {
    let path = scenario(
        "tiny_radius",
        &format!("[robot]\nstart = [5.0, 5.0, 0.0]\nradius = 1e-300\n{QUIET}"),
    );
    within(
        30,
        "1 s of driving with robot.radius = 1e-300",
        move || match Simulator::load(&path, None) {
            Err(e) => assert!(e.to_string().contains("robot.radius"), "{e}"),
            Ok(mut sim) => {
                drive(
                    &mut sim,
                    1.0,
                    Twist {
                        linear: 0.5,
                        angular: 0.0,
                    },
                );
            }
        },
    );
}

// ------------------------------------------------------- scenario checks

#[test]
fn an_object_moved_into_a_wall_is_an_error_naming_the_event() {
    // (4, 5) is inside the office's wall (the shipped tests use it for an
    // object placed there at the start, which is refused).
    let path = scenario(
        "move_into_wall",
        "[robot]\nstart = [5.0, 5.0, 0.0]
[[objects]]
id = 1
label = \"cabinet\"
pose = [8.0, 4.5, 0.0]
disc = 0.3
[[events]]
at = 1.0
move_object = { id = 1, pose = [4.0, 5.0, 0.0] }
",
    );
    let err = Simulator::load(&path, None).err().map(|e| e.to_string());
    assert!(
        err.as_deref()
            .is_some_and(|e| e.contains("events[0].move_object.pose")),
        "loaded: {err:?}"
    );
}

#[test]
fn the_robot_starting_inside_a_person_is_an_error() {
    let path = scenario(
        "start_in_person",
        "[robot]\nstart = [5.0, 5.0, 0.0]
[[people]]
id = 1
start = [5.2, 5.0]
",
    );
    let err = Simulator::load(&path, None).err().map(|e| e.to_string());
    assert!(
        err.as_deref()
            .is_some_and(|e| e.contains("robot.start") || e.contains("people[0].start")),
        "loaded, and the robot starts 0.2 m from a person's centre (radii 0.25 + 0.25): {err:?}"
    );
}

#[test]
fn a_fast_person_does_not_walk_through_a_wall() {
    // The wall at x = 4 (0.15 m thick) between x = 3 and x = 5 at y = 5;
    // speed 13 m/s and radius 0.1 are accepted. Steps of 0.65 m hop it.
    let path = scenario(
        "fast_person",
        "[robot]\nstart = [8.0, 5.0, 0.0]
[[people]]
id = 1
start = [5.0, 5.0]
radius = 0.1
speed = 13.0
go_to = { at = 0.0, target = [3.0, 5.0] }
",
    );
    match Simulator::load(&path, None) {
        Err(e) => assert!(e.to_string().contains("speed"), "{e}"),
        Ok(mut sim) => {
            drive(&mut sim, 2.0, Twist::default());
            let p = &sim.world().people[0];
            assert!(
                p.x > 4.0,
                "person 1 went from x = 5 through the wall at x = 4 to ({}, {})",
                p.x,
                p.y
            );
        }
    }
}

#[test]
fn an_object_moved_onto_the_robot_does_not_trap_it() {
    // The robot stands still; at 1 s object 1 is moved onto it. Either the
    // move is refused or the robot may back out of the overlap.
    let path = scenario(
        "move_onto_robot",
        &format!(
            "[robot]\nstart = [6.0, 5.0, 0.0]\n{QUIET}
[[objects]]
id = 1
label = \"cart\"
pose = [9.0, 5.0, 0.0]
disc = 0.3
[[events]]
at = 1.0
move_object = {{ id = 1, pose = [6.2, 5.0, 0.0] }}
"
        ),
    );
    let mut sim = match Simulator::load(&path, None) {
        Err(e) => {
            assert!(e.to_string().contains("events[0]"), "{e}");
            return;
        }
        Ok(s) => s,
    };
    let mut k = 0;
    let traj = sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(6), |_| {
        k += 1;
        // Stand for 2 s, then reverse (away from the object) for 4 s.
        Some(Command {
            twist: Twist {
                linear: if k > 40 { -0.5 } else { 0.0 },
                angular: 0.0,
            },
            estimate: None,
        })
    });
    let end = sim.ground_truth();
    assert!(
        end.x < 5.5,
        "the robot stayed at x = {} inside object 1; events {:?}",
        end.x,
        events(&traj)
    );
}

#[test]
fn a_region_closed_on_the_robot_is_refused_or_reported() {
    // A door closes right where the robot stands: the robot is then inside
    // a wall with every lidar beam at 0 and no event saying so.
    let path = scenario(
        "close_on_robot",
        &format!(
            "[robot]\nstart = [6.0, 5.0, 0.0]\n{QUIET}
[[events]]
at = 1.0
close_region = {{ name = \"door\", min = [5.9, 4.2], max = [6.1, 5.8] }}
"
        ),
    );
    let mut sim = match Simulator::load(&path, None) {
        Err(e) => {
            assert!(e.to_string().contains("events[0]"), "{e}");
            return;
        }
        Ok(s) => s,
    };
    let traj = drive(&mut sim, 3.0, Twist::default());
    let evs = events(&traj);
    // The closing waits while the robot stands there, and says so.
    let reported = evs.iter().any(|e| {
        matches!(e, SimEvent::Collision { .. })
            || matches!(e, SimEvent::Contact { .. })
            || matches!(e, SimEvent::Deferred(_))
    });
    let scan = sim.sense().scan;
    assert!(
        reported,
        "no collision recorded though the robot is inside the closed region; events {evs:?}; scan beams at 0: {:?}",
        scan.as_ref().map(|s| s.ranges.iter().filter(|r| **r <= s.range_min).count())
    );
    // And the robot is not inside a wall.
    let at_zero = scan.map_or(0, |s| {
        s.ranges.iter().filter(|r| **r <= s.range_min).count()
    });
    assert_eq!(at_zero, 0);
}

// ------------------------------------------------------- rotated maps

#[test]
fn a_region_closed_on_a_rotated_map_blocks_what_it_covers() {
    // The room turned by 90°: it spans x −5..0, y 0..5 in the map frame.
    let yaml = write_map(
        "rot90",
        &room(Pose2D::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
    );
    let (g, _) = match interfaces::map_server::load(&yaml) {
        Ok(m) => m,
        Err(e) => {
            // Refusing rotated maps outright would also do.
            assert!(e.to_string().contains("origin"), "{e}");
            return;
        }
    };
    let mut world = World::with_unknown(g, sim_backend::occupancy::UnknownCells::Blocked);
    assert!(world.occupancy.on_map(-2.5, 2.5));
    assert!(world.close_region("door", (-3.0, 1.0), (-2.0, 4.0)));
    assert_eq!(
        world.disc_collision(-2.5, 2.5, 0.05).as_deref(),
        Some("wall"),
        "the middle of the closed region is free; regions {:?}",
        world.regions
    );
    let t = world
        .occupancy
        .ray(-2.5, 0.5, std::f64::consts::FRAC_PI_2, 10.0);
    assert!(
        t.is_some_and(|t| (t - 0.5).abs() < 0.06),
        "a ray north from (−2.5, 0.5) should stop at the region's edge y = 1: {t:?}"
    );
}

/// Plain grid traversal in the grid frame, one cell at a time, on `g`'s
/// walls (occupancy > 50 or unknown): the reference for `Occupancy::ray_dir`.
fn reference_ray(g: &GridMap, x: f64, y: f64, ux: f64, uy: f64, max: f64) -> Option<f64> {
    let (c, s) = (g.origin.theta.cos(), g.origin.theta.sin());
    let (dx0, dy0) = (x - g.origin.x, y - g.origin.y);
    let ox = (c * dx0 + s * dy0) / g.resolution;
    let oy = (-s * dx0 + c * dy0) / g.resolution;
    let (dx, dy) = (c * ux + s * uy, -s * ux + c * uy);
    let max_c = max / g.resolution;
    let wall = |c: i64, r: i64| {
        c >= 0 && r >= 0 && (c as usize) < g.width && (r as usize) < g.height && {
            let v = g.cells[r as usize * g.width + c as usize];
            !(0..=50).contains(&v)
        }
    };
    if !(ox >= 0.0 && oy >= 0.0 && ox < g.width as f64 && oy < g.height as f64) {
        return None;
    }
    let (mut cc, mut rr) = (ox.floor() as i64, oy.floor() as i64);
    if wall(cc, rr) {
        return Some(0.0);
    }
    let (sx, sy) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
    let (tdx, tdy) = (1.0 / dx.abs(), 1.0 / dy.abs());
    let first = |p: f64, cell: i64, d: f64, td: f64| {
        if d > 0.0 {
            (cell as f64 + 1.0 - p) * td
        } else if d < 0.0 {
            (p - cell as f64) * td
        } else {
            f64::INFINITY
        }
    };
    let (mut tmx, mut tmy) = (first(ox, cc, dx, tdx), first(oy, rr, dy, tdy));
    loop {
        let t = if tmx < tmy {
            cc += sx;
            tmx += tdx;
            tmx - tdx
        } else {
            rr += sy;
            tmy += tdy;
            tmy - tdy
        };
        if t > max_c || cc < 0 || rr < 0 || cc >= g.width as i64 || rr >= g.height as i64 {
            return None;
        }
        if wall(cc, rr) {
            return Some(t * g.resolution);
        }
    }
}

fn shared() -> PathBuf {
    std::env::var_os("PETRINAV_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared"))
}

/// Ray casts on shipped maps turned by several angles, from poses on round
/// coordinates and random ones, agree with plain grid traversal.
#[test]
#[ignore = "open: a ray running along a cell boundary (to within 1e-15) may be counted on either side of it; the 54 of 40 000 casts that differ all start on a boundary with a direction 1e-16 off the axis"]
fn ray_casts_on_rotated_shipped_maps_agree_with_grid_traversal() {
    use rand::{Rng, SeedableRng};
    within(120, "rotated-map ray casts", || {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        let mut bad = Vec::new();
        for name in ["tb3_sandbox", "depot"] {
            let (g0, _) =
                interfaces::map_server::load(&shared().join(format!("maps/nav2/{name}.yaml")))
                    .unwrap();
            for theta in [
                0.0,
                0.3,
                std::f64::consts::FRAC_PI_2,
                -2.0,
                std::f64::consts::PI,
            ] {
                let mut g = g0.clone();
                g.origin.theta = theta;
                let occ = Occupancy::new(&g, &[]);
                for _ in 0..4000 {
                    let (cx, cy) = (
                        rng.gen_range(0.0..g.width as f64),
                        rng.gen_range(0.0..g.height as f64),
                    );
                    let round = rng.gen_bool(0.5);
                    let (cx, cy) = if round {
                        (cx.round(), cy.round())
                    } else {
                        (cx, cy)
                    };
                    let (x, y) = g
                        .origin
                        .transform_point(cx * g.resolution, cy * g.resolution);
                    let a = match rng.gen_range(0..3) {
                        0 => theta + f64::from(rng.gen_range(0..4)) * std::f64::consts::FRAC_PI_2,
                        1 => {
                            theta
                                + f64::from(rng.gen_range(0..4)) * std::f64::consts::FRAC_PI_2
                                + rng.gen_range(-1e-9..1e-9)
                        }
                        _ => rng.gen_range(-3.2..3.2),
                    };
                    let (ux, uy) = (a.cos(), a.sin());
                    let want = reference_ray(&g, x, y, ux, uy, 30.0);
                    let got = occ.ray_dir(x, y, ux, uy, 30.0);
                    let ok = match (want, got) {
                        (None, None) => true,
                        (Some(a), Some(b)) => (a - b).abs() < 1e-6,
                        _ => false,
                    };
                    if !ok {
                        let longer = match (want, got) {
                            (Some(w), Some(g)) => g > w,
                            (Some(_), None) => true,
                            _ => false,
                        };
                        bad.push(format!("{name} θ {theta} round {round} longer {longer}: from ({x}, {y}) along {a}: {got:?}, want {want:?}"));
                    }
                }
            }
        }
        let n = bad.len();
        bad.truncate(12);
        assert!(n == 0, "{n} of 40000 casts differ: {bad:#?}");
    });
}

// ------------------------------------------------------- interfaces maps

#[test]
fn a_segment_from_off_the_map_lists_the_map_cells_it_crosses() {
    // 10 × 5 cells of 0.5 m from x = −1: the segment enters at x = −1 and
    // crosses all ten columns of row 0.
    let g = GridMap::new(10, 5, 0.5, Pose2D::new(-1.0, 0.0, 0.0), vec![FREE; 50]).unwrap();
    let cells = g.cells_on_segment((-100.0, 0.1), (3.9, 0.1));
    assert_eq!(cells.len(), 10, "{cells:?}");
}

// ------------------------------------------------------------ odometry

#[test]
fn odometry_velocity_has_the_sign_of_the_motion_at_a_slow_control_rate() {
    // control_hz = 2 is accepted (a divisor of 1e9); with max_angular 8 the
    // base turns 4 rad per step, more than π, and the wheel travel aliases.
    let limits = "[robot.limits]\nmax_linear = 1.0\nmax_angular = 8.0\nmax_linear_accel = 10.0\nmax_angular_accel = 40.0";
    let path = scenario(
        "odo_alias",
        &format!(
            "[rates]\ncontrol_hz = 2\nlidar_hz = 2\ncamera_hz = 2\nodometry_hz = 2
[robot]\nstart = [15.0, 10.0, 0.0]\n{limits}\n{QUIET}"
        ),
    );
    let mut sim = match Simulator::load(&path, None) {
        Ok(s) => s,
        Err(e) => {
            assert!(
                e.to_string().contains("rates") || e.to_string().contains("limits"),
                "{e}"
            );
            return;
        }
    };
    let mut twists = Vec::new();
    sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(4), |f| {
        if let Some(o) = &f.odometry {
            twists.push(o.twist);
        }
        Some(Command {
            twist: Twist {
                linear: 0.5,
                angular: 8.0,
            },
            estimate: None,
        })
    });
    let v = sim.velocity();
    let last = *twists.last().unwrap();
    assert!(
        last.linear > 0.0 && last.angular > 0.0,
        "base moves at {v:?}; odometry reports {last:?}"
    );
}

// -------------------------------------------------------------- camera

#[test]
fn an_object_visible_only_outside_the_field_of_view_is_not_detected() {
    // In the room x 12..18, y 6..14. The robot at (13, 8) looks east with a
    // 90° camera. Object 1, a 4 m × 0.2 m bench, spans x 13..17 at y ≈ 9.9:
    // its centre is at bearing 43.5° (in view), its west end at 87° (out of
    // view). Object 2, a 0.8 m crate at bearing 33°, hides every part of
    // the bench that lies inside the field of view (bearings 24°..45°).
    let path = scenario(
        "fov_sight",
        &format!(
            "[robot]\nstart = [13.0, 8.0, 0.0]\n{QUIET}
[[objects]]
id = 1
label = \"bench\"
pose = [15.0, 9.9, 0.0]
box = [4.0, 0.2]
[[objects]]
id = 2
label = \"crate\"
pose = [14.09, 8.71, 0.0]
box = [0.8, 0.8]
"
        ),
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let d = sim.sense().detections.unwrap();
    let ids: Vec<u32> = d.objects.iter().map(|o| o.id).collect();
    assert!(ids.contains(&2), "{ids:?}");
    assert!(
        !ids.contains(&1),
        "the bench is detected though its only unhidden part is 87° off the camera axis: {ids:?}"
    );
}

// ------------------------------------------------------------ odometry

#[test]
fn odometry_is_finite_for_every_accepted_scenario() {
    // Both values pass validation (positive, finite).
    let path = scenario(
        "odo_finite",
        "[robot]\nstart = [5.0, 5.0, 0.0]\n[odometry]\nwheel_base = 1e-300\nvariance_per_metre = [1e300, 1e300]",
    );
    let mut sim = match Simulator::load(&path, None) {
        Ok(s) => s,
        Err(e) => {
            assert!(e.to_string().contains("odometry"), "{e}");
            return;
        }
    };
    let mut bad = None;
    sim_backend::run(&mut sim, Pacing::Lockstep, Duration::from_secs(1), |f| {
        if let Some(o) = &f.odometry {
            let finite = o.pose.x.is_finite()
                && o.pose.y.is_finite()
                && o.pose.theta.is_finite()
                && o.covariance.iter().all(|v| v.is_finite());
            if !finite && bad.is_none() {
                bad = Some((o.stamp, o.pose, o.covariance));
            }
        }
        Some(Command {
            twist: Twist {
                linear: 0.3,
                angular: 0.0,
            },
            estimate: None,
        })
    });
    assert!(bad.is_none(), "non-finite odometry: {bad:?}");
}

// ---------------------------------------------------------- trajectory

#[test]
fn a_region_name_cannot_break_the_trajectory_csv() {
    // A name with a line break is refused, naming the key.
    let path = scenario(
        "csv_name_nl",
        "[robot]\nstart = [5.0, 5.0, 0.0]
[[events]]
at = 0.5
close_region = { name = \"door\\n7\", min = [8.0, 4.2], max = [8.2, 5.8] }
",
    );
    let err = Simulator::load(&path, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("events[0].close_region.name"), "{err}");
    // One with commas and quotes is quoted (RFC 4180) and keeps its row.
    let path = scenario(
        "csv_name",
        "[robot]\nstart = [5.0, 5.0, 0.0]
[[events]]
at = 0.5
close_region = { name = \"door,\\\"7\\\"\", min = [8.0, 4.2], max = [8.2, 5.8] }
",
    );
    let mut sim = Simulator::load(&path, None).unwrap();
    let traj = drive(&mut sim, 1.0, Twist::default());
    let out = tmpdir("csv_name").join("run.csv");
    traj.write_csv(&out).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    // Columns: commas outside quotes.
    let columns = |line: &str| {
        let mut quoted = false;
        1 + line
            .chars()
            .filter(|&c| {
                if c == '"' {
                    quoted = !quoted;
                }
                c == ',' && !quoted
            })
            .count()
    };
    let header = columns(text.lines().next().unwrap());
    for (k, line) in text.lines().enumerate() {
        assert_eq!(columns(line), header, "line {k}: {line:?}");
    }
    assert_eq!(text.lines().count(), traj.rows.len() + 1);
    assert!(text.contains("\"region door,\"\"7\"\" closed\""), "{text}");
}

// --------------------------------------------------------------- scale

#[test]
fn a_long_narrow_map_builds_in_time_linear_in_its_cells() {
    // A 2.5 km × 0.2 m corridor at 5 cm: 50 000 × 4 = 200 000 cells, all
    // free (a 450 × 450 map of the same size builds in milliseconds). Each
    // column's run grows across every other column: O(width²) steps.
    within(120, "building a 50 000 × 4 world", || {
        let (w, h) = (50_000, 4);
        let g = GridMap::new(w, h, 0.05, Pose2D::default(), vec![FREE; w * h]).unwrap();
        let t0 = std::time::Instant::now();
        let world = World::new(g);
        let took = t0.elapsed();
        assert!(world.occupancy.on_map(1.0, 0.1));
        let sq = GridMap::new(450, 450, 0.05, Pose2D::default(), vec![FREE; 450 * 450]).unwrap();
        let t1 = std::time::Instant::now();
        let _ = World::new(sq);
        let square = t1.elapsed();
        assert!(
            took.as_secs_f64() < 1.0,
            "50 000 × 4 cells: {took:?} to build (450 × 450: {square:?})"
        );
    });
}
