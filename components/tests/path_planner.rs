//! PathPlanner on random maps and on Nav2's real ones: optimal costs
//! (against Dijkstra and against the `pathfinding` crate, an independent
//! implementation of the same costs), no path through inflated cells, and
//! "no path" with its reason.

use std::path::PathBuf;

use components::path_planner::search::{neighbours, octile_between};
use components::path_planner::{
    Costmap, NoPath, PathPlanner, PlannerConfig, PlannerKind, INSCRIBED,
};
use interfaces::geometry::Pose2D;
use interfaces::maps::{Cell, GridMap, FREE, OCCUPIED};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_map(rng: &mut ChaCha8Rng, w: usize, h: usize, density: f64) -> GridMap {
    let mut g = GridMap::unknown(w, h, 0.05, Pose2D::new(-1.0, 2.0, 0.0));
    for r in 0..h {
        for c in 0..w {
            g.set(
                (c, r),
                if rng.gen_bool(density) {
                    OCCUPIED
                } else {
                    FREE
                },
            );
        }
    }
    // Walls with gaps, as in buildings.
    for _ in 0..4 {
        let c = rng.gen_range(0..w);
        let gap = rng.gen_range(0..h);
        for r in 0..h {
            if r.abs_diff(gap) > 6 {
                g.set((c, r), OCCUPIED);
            }
        }
    }
    g
}

fn planner(kind: PlannerKind, smooth: bool) -> PathPlanner {
    PathPlanner::new(PlannerConfig {
        kind,
        smooth,
        inflation_radius: 0.3,
        robot_radius: 0.1,
        ..PlannerConfig::default()
    })
    .expect("valid settings")
}

fn random_free(rng: &mut ChaCha8Rng, map: &Costmap) -> Option<Pose2D> {
    for _ in 0..1000 {
        let cell = (rng.gen_range(0..map.width), rng.gen_range(0..map.height));
        if map.traversable(cell) {
            let (x, y) = map.cell_to_world(cell);
            return Some(Pose2D::new(x, y, 0.0));
        }
    }
    None
}

/// The same search problem for the `pathfinding` crate: its own A*.
fn peer_cost(map: &Costmap, from: Cell, to: Cell, weight_milli: u32) -> Option<u64> {
    pathfinding::prelude::astar(
        &from,
        |&c| neighbours(map, c, weight_milli),
        |&c| octile_between(c, to),
        |&c| c == to,
    )
    .map(|(_, cost)| cost)
}

#[test]
fn astar_finds_the_optimal_cost_that_dijkstra_and_the_pathfinding_crate_find() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (mut astar, mut dijkstra) = (
        planner(PlannerKind::Astar, false),
        planner(PlannerKind::Dijkstra, false),
    );
    let mut compared = 0;
    for density in [0.0, 0.05, 0.15, 0.25] {
        let g = random_map(&mut rng, 120, 80, density);
        let map = Costmap::build(&g, None, &astar.config().inflation());
        for _ in 0..80 {
            let (Some(s), Some(t)) = (random_free(&mut rng, &map), random_free(&mut rng, &map))
            else {
                continue;
            };
            let a = astar.plan(&map, s, t);
            let d = dijkstra.plan(&map, s, t);
            let peer = peer_cost(
                &map,
                map.world_to_cell(s.x, s.y).unwrap(),
                map.world_to_cell(t.x, t.y).unwrap(),
                2000,
            );
            match (&a, &d) {
                (Ok(a), Ok(d)) => {
                    assert_eq!(a.cost, d.cost, "A* and Dijkstra disagree");
                    assert_eq!(Some(a.cost), peer, "the pathfinding crate disagrees");
                    assert!(a.expanded <= d.expanded);
                    compared += 1;
                }
                (Err(NoPath::Disconnected), Err(NoPath::Disconnected)) => assert_eq!(peer, None),
                other => panic!("{other:?}"),
            }
        }
    }
    assert!(compared > 60, "{compared}");
}

#[test]
fn paths_stay_out_of_inscribed_cells_and_smoothing_adds_no_cost_exposure() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut p = planner(PlannerKind::Astar, true);
    for _ in 0..5 {
        let g = random_map(&mut rng, 100, 70, 0.08);
        let map = Costmap::build(&g, None, &p.config().inflation());
        for _ in 0..20 {
            let (Some(s), Some(t)) = (random_free(&mut rng, &map), random_free(&mut rng, &map))
            else {
                continue;
            };
            let Ok(plan) = p.plan(&map, s, t) else {
                continue;
            };
            for c in &plan.cells {
                assert!(map.get(*c).unwrap() < INSCRIBED, "{c:?}");
            }
            // Each smoothed waypoint lies on the plan, and the straight legs
            // between them cross no cell costlier than the plan's worst on
            // that stretch.
            let worst = plan
                .cells
                .iter()
                .map(|c| map.get(*c).unwrap())
                .max()
                .unwrap();
            for leg in plan.path.poses.windows(2) {
                let steps = (leg[0].distance(&leg[1]) / 0.01).ceil() as usize + 1;
                for k in 0..=steps {
                    let f = k as f64 / steps as f64;
                    let (x, y) = (
                        leg[0].x + f * (leg[1].x - leg[0].x),
                        leg[0].y + f * (leg[1].y - leg[0].y),
                    );
                    let c = map.world_to_cell(x, y).unwrap();
                    assert!(
                        map.get(c).unwrap() <= worst.max(map.get(plan.cells[0]).unwrap()),
                        "leg {leg:?} at {c:?}"
                    );
                }
            }
            assert!(plan.path.length() <= plan.cells.len() as f64 * 0.05 * 1.5);
        }
    }
}

fn corridor_with_a_gap(gap_open: bool) -> GridMap {
    // Two rooms joined by a door in a wall at column 40.
    let mut g = GridMap::unknown(80, 40, 0.05, Pose2D::default());
    g.cells.fill(FREE);
    for r in 0..40 {
        if gap_open && (15..25).contains(&r) {
            continue;
        }
        g.set((40, r), OCCUPIED);
    }
    g
}

#[test]
fn no_path_says_why_start_goal_or_disconnected() {
    let mut p = planner(PlannerKind::Astar, true);
    let open = Costmap::build(&corridor_with_a_gap(true), None, &p.config().inflation());
    let closed = Costmap::build(&corridor_with_a_gap(false), None, &p.config().inflation());
    let (s, t) = (Pose2D::new(0.5, 1.0, 0.0), Pose2D::new(3.5, 1.0, 0.0));
    assert!(p.plan(&open, s, t).is_ok());
    assert_eq!(p.plan(&closed, s, t).unwrap_err(), NoPath::Disconnected);
    // A goal in the wall, or so close that the robot would touch it, with
    // no cell it could stand on within the goal tolerance.
    let mut exact = PathPlanner::new(PlannerConfig {
        goal_tolerance_m: 0.0,
        ..p.config().clone()
    })
    .expect("valid settings");
    assert!(matches!(
        exact.plan(&open, s, Pose2D::new(2.025, 0.2, 0.0)),
        Err(NoPath::GoalOccupied(254))
    ));
    assert!(matches!(
        exact.plan(&open, s, Pose2D::new(2.1, 0.2, 0.0)),
        Err(NoPath::GoalOccupied(253))
    ));
    // Within the tolerance of one it can stand on: planned to that.
    let near = p.plan(&open, s, Pose2D::new(2.1, 0.2, 0.0)).unwrap();
    let end = near.path.poses.last().unwrap();
    assert!((end.x - 2.1).hypot(end.y - 0.2) <= p.config().goal_tolerance_m + 1e-9);
    assert!(open.traversable(open.world_to_cell(end.x, end.y).unwrap()));
    assert!(matches!(
        p.plan(&open, Pose2D::new(2.025, 0.2, 0.0), t),
        Err(NoPath::StartOccupied(_))
    ));
    // A start inside the inflation but clear of the wall: the robot may
    // drive out, so it gets a path that begins where it stands.
    let out = p.plan(&open, Pose2D::new(2.1, 0.2, 0.0), t).unwrap();
    assert_eq!(out.path.poses[0], Pose2D::new(2.1, 0.2, 0.0));
    assert_eq!(
        p.plan(&open, s, Pose2D::new(9.0, 1.0, 0.0)).unwrap_err(),
        NoPath::GoalOffMap
    );
    assert_eq!(
        p.plan(&open, Pose2D::new(f64::NAN, 0.0, 0.0), t)
            .unwrap_err(),
        NoPath::StartOffMap
    );
}

#[test]
fn the_door_is_too_narrow_once_inflated_for_a_wide_robot() {
    let g = corridor_with_a_gap(true);
    // The door is 0.5 m wide: a robot of radius 0.3 does not fit.
    let mut wide = PathPlanner::new(PlannerConfig {
        robot_radius: 0.3,
        ..PlannerConfig::default()
    })
    .expect("valid settings");
    let map = Costmap::build(&g, None, &wide.config().inflation());
    let r = wide.plan(&map, Pose2D::new(0.5, 1.0, 0.0), Pose2D::new(3.5, 1.0, 0.0));
    assert_eq!(r.unwrap_err(), NoPath::Disconnected);
}

fn nav2(name: &str) -> PathBuf {
    let shared = std::env::var_os("PETRINAV_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
    shared.join("maps/nav2").join(format!("{name}.yaml"))
}

#[test]
fn plans_on_nav2_maps_match_the_pathfinding_crate() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for name in ["tb3_sandbox", "depot", "warehouse"] {
        let (g, _) = interfaces::map_server::load(&nav2(name))
            .unwrap_or_else(|e| panic!("{e} (set PETRINAV_SHARED)"));
        let mut p = planner(PlannerKind::Astar, true);
        let map = Costmap::build(&g, None, &p.config().inflation());
        let mut planned = 0;
        for _ in 0..10 {
            let (Some(s), Some(t)) = (random_free(&mut rng, &map), random_free(&mut rng, &map))
            else {
                continue;
            };
            let peer = peer_cost(
                &map,
                map.world_to_cell(s.x, s.y).unwrap(),
                map.world_to_cell(t.x, t.y).unwrap(),
                2000,
            );
            match p.plan(&map, s, t) {
                Ok(plan) => {
                    assert_eq!(Some(plan.cost), peer, "{name}");
                    planned += 1;
                }
                Err(NoPath::Disconnected) => assert_eq!(peer, None, "{name}"),
                Err(e) => panic!("{name}: {e}"),
            }
        }
        assert!(planned >= 3, "{name}: {planned}");
    }
}

/// A snake of corridors 3 cells wide, walls every 4 rows, open at
/// alternate ends: the only way from the bottom to the top row runs the
/// whole map, `w·h/4` cells.
fn snake(w: usize, h: usize) -> GridMap {
    let mut g = GridMap::unknown(w, h, 0.05, Pose2D::default());
    g.cells.fill(FREE);
    for r in 0..h {
        for c in 0..w {
            let gap = if (r / 4) % 2 == 0 { c == w - 2 } else { c == 1 };
            if (r % 4 == 0 && !gap) || c == 0 || c == w - 1 {
                g.set((c, r), OCCUPIED);
            }
        }
    }
    g
}

#[test]
fn a_long_path_through_costly_cells_does_not_overflow_its_cost() {
    // Every cell within 0.5 m of a wall at full cost (no fall-off) and the
    // heaviest weight the config allows: each move costs about a million,
    // and the snake's 300 000 moves add up past u32::MAX.
    let g = snake(2000, 600);
    let config = PlannerConfig {
        robot_radius: 0.0,
        inflation_radius: 0.5,
        cost_scaling_factor: 0.0,
        cost_weight: 1000.0,
        smooth: false,
        ..PlannerConfig::default()
    };
    let map = Costmap::build(&g, None, &config.inflation());
    let (start, goal) = (Pose2D::new(0.1, 0.1, 0.0), Pose2D::new(0.1, 29.85, 0.0));
    let astar = PathPlanner::new(config.clone())
        .expect("valid settings")
        .plan(&map, start, goal)
        .expect("the snake is open");
    let dijkstra = PathPlanner::new(PlannerConfig {
        kind: PlannerKind::Dijkstra,
        ..config
    })
    .expect("valid settings")
    .plan(&map, start, goal)
    .expect("the snake is open");
    assert!(
        astar.cost > u64::from(u32::MAX),
        "{} does not need 64 bits: the test is too small",
        astar.cost
    );
    assert_eq!(astar.cost, dijkstra.cost);
    // The cost is the sum of the moves of the path it returned.
    let weight = 1_000_000;
    let summed: u64 = astar
        .cells
        .windows(2)
        .map(|w| {
            neighbours(&map, w[0], weight)
                .into_iter()
                .find(|(c, _)| *c == w[1])
                .map(|(_, m)| m)
                .expect("consecutive cells are neighbours")
        })
        .sum();
    assert_eq!(summed, astar.cost);
}

#[test]
fn a_robot_radius_of_kilometres_or_a_micrometre_cell_plans_in_bounded_time() {
    let g = random_map(&mut ChaCha8Rng::seed_from_u64(9), 200, 200, 0.02);
    for (robot_radius, inflation_radius) in [(1e3, 1e3), (1e9, 1e9), (5.0, 1e12)] {
        let config = PlannerConfig {
            robot_radius,
            inflation_radius,
            ..PlannerConfig::default()
        };
        let t = std::time::Instant::now();
        let map = Costmap::build(&g, None, &config.inflation());
        // Stamping dynamic obstacles with a disc wider than the map.
        let stamped = map.with_obstacles(&[(10, 10), (150, 20)], &config.inflation());
        let mut with = g.clone();
        with.set((10, 10), OCCUPIED);
        with.set((150, 20), OCCUPIED);
        let rebuilt = Costmap::build(&with, None, &config.inflation());
        assert_eq!(
            (0..200)
                .flat_map(|r| (0..200).map(move |c| (c, r)))
                .map(|c| stamped.get(c))
                .collect::<Vec<_>>(),
            (0..200)
                .flat_map(|r| (0..200).map(move |c| (c, r)))
                .map(|c| rebuilt.get(c))
                .collect::<Vec<_>>(),
            "stamping and rebuilding differ"
        );
        // A planner refuses such settings (`PlannerConfig::check`); the
        // costmap, built from them all the same, is planned on by one with
        // the defaults. The start is inscribed everywhere: the search for
        // the nearest free cell is cut to the map.
        assert!(PathPlanner::new(config.clone()).is_err());
        let r = PathPlanner::new(PlannerConfig::default())
            .expect("valid settings")
            .plan(
                &stamped,
                Pose2D::new(-1.0 + 5.0, 2.0 + 5.0, 0.0),
                Pose2D::new(-1.0 + 6.0, 2.0 + 6.0, 0.0),
            );
        assert!(
            matches!(r, Err(NoPath::StartOccupied(_))),
            "{robot_radius}: {r:?}"
        );
        assert!(
            t.elapsed() < std::time::Duration::from_secs(2),
            "{robot_radius} m took {:?}",
            t.elapsed()
        );
    }
    // A map of micrometre cells: the disc is cut to the map too.
    let mut tiny = g.clone();
    tiny.resolution = 1e-6;
    let config = PlannerConfig::default();
    let t = std::time::Instant::now();
    let map = Costmap::build(&tiny, None, &config.inflation());
    let _ = map.with_obstacles(&[(100, 100)], &config.inflation());
    assert!(t.elapsed() < std::time::Duration::from_secs(2));
}

#[test]
fn a_search_past_its_deadline_stops_there_and_says_timed_out() {
    let mut g = GridMap::unknown(2000, 2000, 0.05, Pose2D::default());
    g.cells.fill(FREE);
    let mut p = PathPlanner::new(PlannerConfig {
        kind: PlannerKind::Dijkstra,
        ..PlannerConfig::default()
    })
    .expect("valid settings");
    let map = Costmap::build(&g, None, &p.config().inflation());
    let (a, b) = (Pose2D::new(1.0, 1.0, 0.0), Pose2D::new(98.0, 98.0, 0.0));
    // A short plan first sizes the search's arrays for this map (4 M
    // cells: 0.1 s to 0.2 s on a loaded machine), which is not the search
    // the deadline is about.
    p.plan(&map, a, Pose2D::new(1.5, 1.0, 0.0))
        .expect("a short plan");
    let t = std::time::Instant::now();
    let deadline = t + std::time::Duration::from_millis(5);
    // A full Dijkstra here expands 4 M cells, about 0.4 s.
    assert_eq!(
        p.plan_until(&map, a, b, Some(deadline)).unwrap_err(),
        NoPath::TimedOut
    );
    assert!(
        t.elapsed() < std::time::Duration::from_millis(100),
        "{:?}",
        t.elapsed()
    );
    // The same planner plans again afterwards, and without a deadline to
    // the end.
    assert!(p.plan_until(&map, a, b, None).is_ok());
}
