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
    let out = stack::run(&config(), None).expect("the run");
    assert_eq!(out.error, None);
    let f = &out.report.firings;
    assert_eq!(f.first().map(String::as_str), Some("t1"), "{f:?}");
    assert!(in_order(f, &["t1", "t11", "t13"]), "{f:?}");
    let last = f.last().map(String::as_str);
    assert!(matches!(last, Some("t8" | "t9")), "{f:?}");
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![], "collisions");
    assert!(in_order(
        &out.report.behaviors,
        &["auto_move", "contour_tracking"]
    ));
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
fn two_runs_with_one_seed_fire_alike_and_drive_alike() {
    let (a, b) = (
        stack::run(&config(), Some(7)).unwrap(),
        stack::run(&config(), Some(7)).unwrap(),
    );
    assert_eq!(a.report.firings, b.report.firings);
    let pose = |o: &stack::Outcome| {
        o.rows
            .iter()
            .map(|r| (r.t, r.truth.x.to_bits(), r.truth.y.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(pose(&a), pose(&b));
}

#[test]
fn swapping_the_planner_and_the_localizer_still_recovers_from_path_blocking() {
    let mut c = config();
    c.mobile.path_planner.kind = components::path_planner::PlannerKind::Dijkstra;
    c.localization.localizer.kind = components::config::LocalizerKind::Ekf;
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    assert!(
        in_order(&out.report.firings, &["t1", "t11", "t13"]),
        "{:?}",
        out.report.firings
    );
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![], "collisions");
}
