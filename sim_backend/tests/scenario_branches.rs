//! The shipped scenarios reach the branches of the paper's error-recovery
//! net they are meant for. A grid search stands in for the planner (its
//! obstacles inflated by a radius) and for the robot's own body (inflated
//! by its radius), on the world as it is once the people have arrived; a
//! scripted drive along the route checks what the camera sees.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Duration;

use interfaces::geometry::{normalize_angle, Twist};
use sim_backend::world::World;
use sim_backend::{Command, Pacing, Simulator};

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"))
}

/// Length of the shortest 8-connected path (metres) for a disc of `radius`
/// from `from` to `to` through `world` (walls, objects, people), on a 10 cm
/// lattice; `None` when there is none.
fn path_length(world: &World, from: (f64, f64), to: (f64, f64), radius: f64) -> Option<f64> {
    let step = 0.1;
    let (w, h) = world.map.size_m();
    let (o, n, m) = (world.map.origin, (w / step) as i64, (h / step) as i64);
    let at = |c: i64, r: i64| (o.x + (c as f64 + 0.5) * step, o.y + (r as f64 + 0.5) * step);
    let cell = |(x, y): (f64, f64)| (((x - o.x) / step) as i64, ((y - o.y) / step) as i64);
    let free = |c: i64, r: i64| {
        let (x, y) = at(c, r);
        c >= 0 && r >= 0 && c < n && r < m && world.disc_collision(x, y, radius).is_none()
    };
    let (start, goal) = (cell(from), cell(to));
    let mut dist = vec![f64::INFINITY; (n * m) as usize];
    let idx = |c: i64, r: i64| (r * n + c) as usize;
    // Dijkstra with a deque is enough for a check: costs 1 and √2.
    let mut queue = VecDeque::new();
    dist[idx(start.0, start.1)] = 0.0;
    queue.push_back(start);
    while let Some((c, r)) = queue.pop_front() {
        let d = dist[idx(c, r)];
        for (dc, dr) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (cc, rr) = (c + dc, r + dr);
            if !free(cc, rr) {
                continue;
            }
            // No cutting corners between two blocked cells.
            if dc != 0 && dr != 0 && !(free(c + dc, r) && free(c, r + dr)) {
                continue;
            }
            let nd = d + if dc != 0 && dr != 0 {
                std::f64::consts::SQRT_2
            } else {
                1.0
            };
            if nd + 1e-9 < dist[idx(cc, rr)] {
                dist[idx(cc, rr)] = nd;
                queue.push_back((cc, rr));
            }
        }
    }
    let d = dist[idx(goal.0, goal.1)];
    d.is_finite().then_some(d * step)
}

/// The scenario's world after `seconds`, the robot standing still.
fn world_after(name: &str, seconds: u64) -> (Simulator, (f64, f64), (f64, f64)) {
    let mut sim = Simulator::load(&scenario(name), None).unwrap_or_else(|e| panic!("{e}"));
    sim_backend::run(
        &mut sim,
        Pacing::Lockstep,
        Duration::from_secs(seconds),
        |_| Some(Command::default()),
    );
    let start = sim.start_pose();
    let g = sim.scenario().goals[0].pose;
    (sim, (start.x, start.y), (g[0], g[1]))
}

/// Inflation at which a planner must see the blocked corridor as closed.
const PLANNER_INFLATION: f64 = 0.38;

#[test]
fn path_blocking_leaves_no_planned_route_but_room_for_the_robot() {
    let (before, from, to) = world_after("path_blocking", 0);
    assert!(
        path_length(before.world(), from, to, PLANNER_INFLATION).is_some(),
        "before the people come, the planner has a route"
    );
    let (sim, from, to) = world_after("path_blocking", 20);
    let people: Vec<(f64, f64)> = sim.world().people.iter().map(|p| (p.x, p.y)).collect();
    assert_eq!(
        people,
        [(17.0, 4.85), (20.0, 4.85)],
        "both people arrived and stand"
    );
    // With the people seen, no route for the planner: t11, then t13.
    assert_eq!(path_length(sim.world(), from, to, PLANNER_INFLATION), None);
    // But the robot's own body (0.25 m, and 1 cm to spare) fits through.
    let r = sim.scenario().robot.radius;
    let through = path_length(sim.world(), from, to, r + 0.01).expect("the robot fits through");
    assert!(
        through < 25.0,
        "through the gaps, not round the building: {through}"
    );
}

#[test]
fn path_blocking_detour_has_a_way_round_for_the_planner() {
    let (before, from, to) = world_after("path_blocking_detour", 0);
    let direct = path_length(before.world(), from, to, PLANNER_INFLATION).expect("a route");
    let (sim, from, to) = world_after("path_blocking_detour", 20);
    let person = &sim.world().people[0];
    assert_eq!((person.x, person.y), (17.0, 4.85));
    // The corridor is closed for the planner (t11)...
    let blocked_corridor = {
        let (s, f, _) = world_after("path_blocking", 20);
        path_length(s.world(), f, (19.5, 5.0), PLANNER_INFLATION)
    };
    assert_eq!(blocked_corridor, None);
    // ...but the replan finds the way round (t12), clearly longer.
    let detour = path_length(sim.world(), from, to, PLANNER_INFLATION).expect("a detour");
    assert!(detour > direct + 10.0, "detour {detour} vs direct {direct}");
}

/// Drives `name` through its goals on ground truth (a check of the
/// scenario, not navigation), and returns what the camera saw: (time, goal
/// index, object id, where it saw it).
fn drive_and_look(
    name: &str,
    variant: Option<&str>,
    seconds: u64,
) -> Vec<(f64, usize, u32, f64, f64)> {
    let mut sim = Simulator::load(&scenario(name), variant).unwrap_or_else(|e| panic!("{e}"));
    let goals: Vec<[f64; 3]> = sim.scenario().goals.iter().map(|g| g.pose).collect();
    let mut next = 0;
    let mut seen = Vec::new();
    let mut truth = sim.ground_truth();
    loop {
        if sim.now() >= Duration::from_secs(seconds) || next == goals.len() {
            break;
        }
        let f = sim.sense();
        if let Some(d) = &f.detections {
            for o in &d.objects {
                let a = truth.theta + o.bearing;
                seen.push((
                    f.stamp.as_secs_f64(),
                    next,
                    o.id,
                    truth.x + o.range * a.cos(),
                    truth.y + o.range * a.sin(),
                ));
            }
        }
        let g = goals[next];
        let (dx, dy) = (g[0] - truth.x, g[1] - truth.y);
        let twist = if dx.hypot(dy) < 0.3 {
            next += 1;
            Twist::default()
        } else {
            let heading = normalize_angle(dy.atan2(dx) - truth.theta);
            Twist {
                linear: if heading.abs() < 0.3 { 0.7 } else { 0.0 },
                angular: 2.0 * heading,
            }
        };
        sim.advance(twist);
        truth = sim.ground_truth();
    }
    assert_eq!(
        next,
        goals.len(),
        "{name}: the scripted drive reached every goal"
    );
    seen
}

#[test]
fn map_update_changes_are_seen_on_their_tasks() {
    let seen = drive_and_look("map_update", None, 300);
    let near = |x: f64, y: f64, (px, py): (f64, f64)| (x - px).hypot(y - py) < 0.4;
    // Object 3, moved before the run, is seen at its new place on task 2
    // (index 1), early in the task.
    let task2_start = seen.iter().find(|s| s.1 == 1).map(|s| s.0).unwrap();
    let first = seen
        .iter()
        .find(|s| s.2 == 3 && near(s.3, s.4, (25.6, 12.0)))
        .expect("object 3 seen moved");
    assert_eq!(first.1, 1, "on task 2: {first:?}");
    let task2_end = seen.iter().rev().find(|s| s.1 == 1).map(|s| s.0).unwrap();
    assert!(
        first.0 - task2_start < 0.3 * (task2_end - task2_start),
        "seen early in task 2: at {} of {task2_start}..{task2_end}",
        first.0
    );
    // Object 4, moved at 20 s during task 1, is seen moved on task 3.
    let moved4 = seen
        .iter()
        .find(|s| s.2 == 4 && near(s.3, s.4, (13.0, 15.65)))
        .expect("object 4 seen moved");
    assert_eq!(moved4.1, 2, "on task 3: {moved4:?}");
    assert!(moved4.0 > 20.0);
}

#[test]
fn pose_uncertainty_route_turns_and_sees_landmarks_after_the_turn() {
    let seen = drive_and_look("pose_uncertainty", Some("matching_map"), 200);
    // The leg north (goal index 1) sees the fire hose in the east corridor.
    assert!(
        seen.iter().any(|s| s.1 == 1 && s.2 == 5),
        "{:?}",
        &seen[..seen.len().min(5)]
    );
    // Every landmark is seen somewhere on the route.
    for id in [1, 2, 3, 4, 5] {
        assert!(seen.iter().any(|s| s.2 == id), "object {id} never seen");
    }
}
