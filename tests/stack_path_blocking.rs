//! The full stack on §5.3 of the paper, in lockstep with fixed seeds: the
//! supervisor tree of Fig. 3, the ErrorRecoverer on the Fig. 4 net, and the
//! simulated office where two people block the corridor.

use std::path::Path;

use petrinav::stack::{self, PolicyName, RunConfig};

fn config() -> RunConfig {
    RunConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/default.toml"))
        .expect("the shipped config")
}

/// `needle` appears in `hay` in order (not necessarily adjacent).
fn in_order(hay: &[String], needle: &[&str]) -> bool {
    let mut it = hay.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

#[test]
fn path_blocking_switches_to_contour_tracking_and_reaches_the_goal() {
    // The paper's course (Fig. 10): no handback, ContourTracking to the goal.
    let mut c = config();
    c.recovery.gspn.handback_period_s = 0.0;
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    let f = &out.report.firings;
    assert_eq!(f.first().map(String::as_str), Some("t1"), "{f:?}");
    assert!(in_order(f, &["t1", "t11", "t13"]), "{f:?}");
    let last = f.last().map(String::as_str);
    assert!(matches!(last, Some("t8" | "t9")), "{f:?}");
    assert!(!f.iter().any(|t| t == "t14"), "{f:?}");
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![], "collisions");
    assert!(in_order(
        &out.report.behaviors,
        &["auto_move", "contour_tracking"]
    ));
}

#[test]
fn past_the_people_contour_tracking_hands_back_to_auto_move_sooner_at_the_goal() {
    let mut paper = config();
    paper.recovery.gspn.handback_period_s = 0.0;
    let (handback, paper) = (
        stack::run(&config(), None).expect("the run"),
        stack::run(&paper, None).expect("the paper's run"),
    );
    assert_eq!(handback.error, None);
    let f = &handback.report.firings;
    assert!(in_order(f, &["t1", "t11", "t13", "t14"]), "{f:?}");
    let last = f.last().map(String::as_str);
    assert!(
        matches!(last, Some("t6" | "t7")),
        "AutoMove at the goal: {f:?}"
    );
    assert_eq!(handback.report.goal_reached, vec![(1, true)]);
    assert_eq!(handback.collisions, vec![], "collisions");
    assert!(in_order(
        &handback.report.behaviors,
        &["auto_move", "contour_tracking", "auto_move"]
    ));
    let at_goal = |o: &stack::Outcome| o.rows.last().map(|r| r.t).expect("rows");
    assert!(
        at_goal(&handback) < at_goal(&paper),
        "{:?} with the handback, {:?} without",
        at_goal(&handback),
        at_goal(&paper)
    );
}

#[test]
fn without_recovery_the_blocked_robot_does_not_reach_the_goal() {
    let mut c = config();
    c.recovery.policy = PolicyName::None;
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.report.goal_reached, vec![(1, false)]);
}

#[test]
fn two_runs_with_one_seed_fire_alike_and_drive_alike_on_one_thread_or_on_workers() {
    // The actors on the simulator's thread (the default), and on two
    // worker threads of their own: the ticks end alike either way.
    let run = |workers| {
        stack::run_with(
            &config(),
            &stack::RunOptions {
                seed: Some(7),
                workers,
                ..stack::RunOptions::default()
            },
        )
        .unwrap()
    };
    let (a, b, c) = (run(0), run(0), run(2));
    let pose = |o: &stack::Outcome| {
        o.rows
            .iter()
            .map(|r| (r.t, r.truth.x.to_bits(), r.truth.y.to_bits()))
            .collect::<Vec<_>>()
    };
    for other in [&b, &c] {
        assert_eq!(a.report.firings, other.report.firings);
        assert_eq!(pose(&a), pose(other));
    }
}

/// `c` on §5.3: t11 then t13, the goal reached, no collision.
fn recovers_from_path_blocking(c: &RunConfig) {
    let out = stack::run(c, None).expect("the run");
    assert_eq!(out.error, None);
    assert!(
        in_order(&out.report.firings, &["t1", "t11", "t13"]),
        "{:?}",
        out.report.firings
    );
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![], "collisions");
}

#[test]
fn swapping_the_planner_still_recovers_from_path_blocking() {
    let mut c = config();
    c.mobile.path_planner.kind = components::path_planner::PlannerKind::Dijkstra;
    recovers_from_path_blocking(&c);
}

/// Open (issue 30): with the EKF on landmarks the estimate drifts 0.25 m
/// (its standard deviation) while the robot follows the corridor past
/// the first person, the planner finds the gap beside them open, and the
/// Bug2 ContourTracking that takes over from inside the gap follows the
/// walls round the rooms north of the corridor until its budget is
/// spent. Run it with `--ignored`.
#[test]
#[ignore = "issue 30: EKF drift and Bug2 ContourTracking from inside the gap"]
fn swapping_the_planner_and_the_localizer_still_recovers_from_path_blocking() {
    let mut c = config();
    c.mobile.path_planner.kind = components::path_planner::PlannerKind::Dijkstra;
    c.localization.localizer.kind = components::config::LocalizerKind::Ekf;
    recovers_from_path_blocking(&c);
}

/// The shipped config on another scenario, keeping the recoverer's state
/// in `state`.
fn config_for(scenario: &str, state: Option<&Path>) -> RunConfig {
    let mut c = config();
    c.scenario = format!("scenarios/{scenario}.toml").into();
    c.recovery.state_file = state.map(Path::to_path_buf);
    c
}

#[test]
fn map_update_learns_lambda3_over_lambda1_maps_the_moved_object_and_keeps_the_rates() {
    let dir = std::env::temp_dir().join(format!("petrinav-map-update-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let state = dir.join("er_state.json");
    let out = stack::run(&config_for("map_update", Some(&state)), None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.collisions, vec![], "collisions");
    let f = &out.report.firings;
    // Task 1 sees no change (t7); task 2 sees the plant moved (t4, t6), so
    // lambda3 > lambda1 and the next decision is t3; then t10 and AutoMove.
    assert!(
        in_order(f, &["t1", "t7", "t1", "t4", "t6", "t3", "t10", "t1"]),
        "{f:?}"
    );
    assert!(
        out.report.goal_reached.iter().all(|g| g.1),
        "{:?}",
        out.report.goal_reached
    );
    let map = out
        .report
        .object_map
        .as_ref()
        .expect("AutoMapping published a map");
    let plant = map.get(3).expect("the plant");
    let off = (plant.pose.x - 25.6).hypot(plant.pose.y - 12.0);
    assert!(
        off < 0.15,
        "the moved plant is mapped {off:.3} m from its true pose"
    );
    // The learned rates were saved, and the next run starts from them.
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state).expect("the state file")).unwrap();
    let again = stack::run(&config_for("map_update", Some(&state)), None).expect("run 2");
    for t in ["t1", "t2", "t3", "t4", "t5"] {
        assert_eq!(
            again.report.rates_before.get(t).copied(),
            saved["rates"][t].as_f64(),
            "{t}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_corrupt_state_file_is_kept_and_the_run_starts_from_the_initial_rates() {
    let dir = std::env::temp_dir().join(format!("petrinav-corrupt-state-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let state = dir.join("er_state.json");
    std::fs::write(&state, "{ not json").unwrap();
    let out = stack::run(&config_for("path_blocking", Some(&state)), None).expect("the run");
    assert_eq!(out.report.rates_before.get("t1"), Some(&1000.0));
    assert_eq!(
        std::fs::read_to_string(&state).unwrap(),
        "{ not json",
        "kept, not overwritten"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pose_uncertainty_is_half_again_as_large_with_the_stale_map() {
    let mean_std = |variant: &str| {
        let mut c = config_for("pose_uncertainty", None);
        c.variant = Some(variant.into());
        c.localization.localizer.kind = components::config::LocalizerKind::Ekf;
        let out = stack::run(&c, None).expect("the run");
        assert_eq!(out.error, None);
        let (_, _, n) = out.report.pose_std_sums;
        assert!(n > 100, "{n} estimates");
        // Along the route past object 3, where the two maps differ:
        // within the camera's 7 m of where the map has it.
        out.mean_pose_std_near(&[(17.0, 4.3)], 7.0)
            .expect("estimates")
            .0
    };
    let (stale, matching) = (mean_std("stale_map"), mean_std("matching_map"));
    println!("mean position std: stale {stale:.4} m, matching {matching:.4} m");
    assert!(
        stale >= 1.5 * matching,
        "stale {stale:.4} m against matching {matching:.4} m"
    );
}

#[test]
fn path_blocking_detour_fires_t11_then_t12_and_auto_move_resumes_to_the_goal() {
    // The person leaves a way round through the middle room: AutoMove,
    // blocked, stops and asks (t11); the replan the recoverer asks for
    // finds the way round (t12), and AutoMove drives it to the goal.
    let out = stack::run(&config_for("path_blocking_detour", None), None).expect("the run");
    assert_eq!(out.error, None);
    let f = &out.report.firings;
    assert!(in_order(f, &["t1", "t11", "t12"]), "{f:?}");
    assert!(!f.iter().any(|t| t == "t13"), "{f:?}");
    assert_eq!(f.last().map(String::as_str), Some("t7"), "{f:?}");
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.report.behaviors, ["auto_move"]);
    assert_eq!(out.collisions, vec![], "collisions");
    // It went round: north of the middle room, well off the corridor.
    assert!(out.rows.iter().any(|r| r.truth.y > 10.0));
}

#[test]
fn the_escalation_net_runs_path_blocking_to_the_goal_with_its_counter_bounded() {
    // `nets/error_recoverer_escalation.toml` with the events its header
    // names: the same §5.3 course (t11, then t13 once no way is left),
    // and P7, the recoveries without progress, never past K = 3.
    let mut c = config();
    c.recovery.net = "nets/error_recoverer_escalation.toml".into();
    for (kind, ts) in [
        ("no_path", &["t11", "t17"][..]),
        ("path_blocked", &["t11", "t17"]),
        ("path_found", &["t12", "t13"]),
        ("progress", &["t15", "t18"]),
    ] {
        c.recovery
            .gspn
            .events
            .insert(kind.into(), ts.iter().map(|t| t.to_string()).collect());
    }
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    let f = &out.report.firings;
    assert!(in_order(f, &["t1", "t11", "t13"]), "{f:?}");
    assert_eq!(out.report.goal_reached, vec![(1, true)], "{f:?}");
    assert_eq!(out.collisions, vec![], "collisions");
    // The counter, replayed from the firings: t11 adds, t15/t18/t16 take.
    let mut p7 = 0i32;
    for t in f {
        match t.as_str() {
            "t11" => p7 += 1,
            "t15" | "t16" | "t18" => p7 -= 1,
            _ => {}
        }
        assert!((0..=3).contains(&p7), "P7 = {p7} after {t} in {f:?}");
    }
    assert!(f.iter().any(|t| t == "t15" || t == "t18"), "{f:?}");
}
