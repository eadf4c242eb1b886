//! Components that crash mid-run: the supervisor restarts them, the
//! ErrorRecoverer tells the fresh instance what the live marking says it
//! is doing, and the run still reaches its goal (`[[faults]]` in config).

use petrinav::stack::{self, Outcome, RunConfig};
use supervisors::supervised::FaultSpec;
use supervisors::tree::paths;

fn shipped_config() -> RunConfig {
    RunConfig::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/default.toml"
    )))
    .expect("the shipped config")
}

/// The shipped config on the paper's course: no handback, so
/// ContourTracking drives the rest of the way once it has the robot.
fn paper_config() -> RunConfig {
    let mut c = shipped_config();
    c.recovery.gspn.handback_period_s = 0.0;
    c
}

fn run_with_fault(actor: &str, at_s: f64) -> Outcome {
    run_faulted(shipped_config(), actor, at_s)
}

fn run_faulted(mut c: RunConfig, actor: &str, at_s: f64) -> Outcome {
    c.faults = vec![FaultSpec {
        actor: actor.into(),
        at_s,
        during: Default::default(),
    }];
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.collisions, vec![], "collisions");
    assert_eq!(out.restarts, 1, "one restart");
    assert_eq!(
        out.report.goal_reached,
        vec![(1, true)],
        "{:?}",
        out.report.firings
    );
    out
}

/// §5.3's course: t11 then t13, and the goal reached at the end (by
/// ContourTracking, or by AutoMove after the handback, t14).
fn switched_and_arrived(firings: &[String]) -> bool {
    let at = |t: &str| firings.iter().position(|f| f == t);
    at("t11") < at("t13")
        && at("t11").is_some()
        && matches!(
            firings.last().map(String::as_str),
            Some("t6" | "t7" | "t8" | "t9")
        )
}

#[test]
fn auto_move_crashing_mid_route_is_sent_the_goal_again_and_reaches_it() {
    let out = run_with_fault(paths::AUTO_MOVE, 10.0);
    let r = &out.report;
    assert_eq!(r.resumed.len(), 1, "{:?}", r.resumed);
    let (t, who, sent) = &r.resumed[0];
    assert!((*t - 10.0).abs() < 0.2, "resumed at {t}");
    assert_eq!(who, paths::AUTO_MOVE);
    assert!(
        matches!(sent.as_slice(), [go] if go.starts_with("AutoMove Go")),
        "{sent:?}"
    );
    // The recovery itself still runs its course after the restart.
    assert_eq!(r.firings.first().map(String::as_str), Some("t1"));
    assert!(r.firings.iter().any(|f| f == "t13"), "{:?}", r.firings);
}

#[test]
fn contour_tracking_crashing_mid_way_is_started_again_towards_the_goal() {
    // In the fault-free run on the paper's net ContourTracking drives
    // from 41.9 s to 208.6 s; it crashes 4 s in.
    let out = run_faulted(paper_config(), paths::CONTOUR_TRACKING, 46.0);
    let r = &out.report;
    let (_, who, sent) = &r.resumed[0];
    assert_eq!(who, paths::CONTOUR_TRACKING);
    assert!(
        matches!(sent.as_slice(), [go] if go.starts_with("ContourTracking Go")),
        "{sent:?}"
    );
    assert!(switched_and_arrived(&r.firings), "{:?}", r.firings);
}

#[test]
fn auto_move_crashing_while_suspended_stays_idle_and_contour_tracking_goes_on() {
    let out = run_faulted(paper_config(), paths::AUTO_MOVE, 90.0);
    let r = &out.report;
    let (_, who, sent) = &r.resumed[0];
    assert_eq!(who, paths::AUTO_MOVE);
    assert_eq!(sent, &Vec::<String>::new(), "suspended: nothing to resume");
    assert!(switched_and_arrived(&r.firings), "{:?}", r.firings);
    assert_eq!(r.behaviors, ["auto_move", "contour_tracking"]);
}

#[test]
fn auto_move_crashing_while_contour_tracking_drives_holds_the_goal_suspended_for_the_handback() {
    // t13 at 41.9 s, the handback (t14) at 191.9 s in the fault-free run;
    // the crash is at 90 s.
    // The restarted AutoMove had no goal, dropped every CheckPath, and
    // ContourTracking drove to the goal.
    let out = run_with_fault(paths::AUTO_MOVE, 90.0);
    let r = &out.report;
    let (_, who, sent) = &r.resumed[0];
    assert_eq!(who, paths::AUTO_MOVE);
    assert!(
        matches!(sent.as_slice(), [go, suspend] if go.starts_with("AutoMove Go") && suspend == "AutoMove Suspend"),
        "{sent:?}"
    );
    let at = |t: &str| r.firings.iter().position(|f| f == t);
    assert!(
        at("t14").is_some() && at("t13") < at("t14"),
        "{:?}",
        r.firings
    );
    assert!(
        matches!(r.firings.last().map(String::as_str), Some("t6" | "t7")),
        "{:?}",
        r.firings
    );
}

#[test]
fn a_fault_naming_no_component_is_refused_naming_the_key() {
    let mut c = RunConfig {
        faults: vec![FaultSpec {
            actor: "/root/mobile/teleporter".into(),
            at_s: 1.0,
            during: Default::default(),
        }],
        ..RunConfig::default()
    };
    let e = c.check().expect_err("refused");
    assert!(e.contains("[[faults]]") && e.contains("teleporter"), "{e}");
    c.faults[0] = FaultSpec {
        actor: paths::AUTO_MOVE.into(),
        at_s: f64::NAN,
        during: Default::default(),
    };
    assert!(c.check().expect_err("refused").contains("at_s"));
    // Two for one component: the second would have been dropped unsaid.
    let at = |at_s| FaultSpec {
        actor: paths::LOCALIZER.into(),
        at_s,
        during: Default::default(),
    };
    c.faults = vec![at(5.0), at(12.0)];
    let e = c.check().expect_err("refused");
    assert!(
        e.contains("named twice") && e.contains(paths::LOCALIZER),
        "{e}"
    );
}

#[test]
fn a_crash_at_the_end_of_a_tick_does_not_hold_the_lockstep() {
    // The crashed instance never says it is done with the tick; the fresh
    // one does, so the run goes on instead of failing at the bridge's
    // 30 s deadline.
    for actor in [paths::AUTO_MOVE, paths::MAPPER, paths::LOCALIZER] {
        let mut c = shipped_config();
        c.faults = vec![FaultSpec {
            actor: actor.into(),
            at_s: 10.0,
            during: supervisors::supervised::During::EndOfTick,
        }];
        let out = stack::run(&c, None).expect("the run");
        assert_eq!(out.error, None, "{actor}");
        assert_eq!(out.restarts, 1, "{actor}");
        // Measured: after the Localizer's restart the replan finds the way
        // round by the north corridor (the second person not yet seen),
        // and ContourTracking, started from the east, follows the walls
        // into the middle room until the time limit (a limit of Bug2, on
        // the issue). The lockstep itself went on to the end.
        if actor != paths::LOCALIZER {
            assert!(
                out.report.goal_reached.iter().all(|g| g.1),
                "{actor}: {:?}",
                out.report.firings
            );
        }
    }
}

#[test]
fn a_restarted_localizer_starts_from_the_last_estimate_not_the_start() {
    let mut c = shipped_config();
    c.faults = vec![FaultSpec {
        actor: paths::LOCALIZER.into(),
        at_s: 10.0,
        during: Default::default(),
    }];
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.collisions, vec![], "collisions");
    assert_eq!(out.restarts, 1, "one restart");
    // One run, whatever the threads do: the restart's event used to race
    // the end of its tick, and the Localizer was given its last estimate a
    // tick early or late (measured: the goal at 145.1 s in 2 runs of 6,
    // 146.2 s in the others).
    let again = stack::run(&c, None).expect("the run again");
    assert_eq!(out.report.firings, again.report.firings);
    let course = |o: &Outcome| {
        o.rows
            .iter()
            .map(|r| (r.t, r.truth.x.to_bits(), r.truth.y.to_bits()))
            .collect::<Vec<_>>()
    };
    assert!(course(&out) == course(&again), "two courses");
    assert_eq!(
        out.report.goal_reached,
        vec![(1, true)],
        "{:?}",
        out.report.firings
    );
    let (_, who, sent) = &out.report.resumed[0];
    assert_eq!(who, paths::LOCALIZER);
    assert!(
        matches!(sent.as_slice(), [s] if s.starts_with("Localizer SetPose")),
        "{sent:?}"
    );
    // By 10 s the robot is 3 m from its start: an estimate started there
    // again would be off by as much.
    let worst = out
        .rows
        .iter()
        .filter(|r| r.t.as_secs_f64() > 10.0)
        .filter_map(|r| r.estimate.map(|e| e.distance(&r.truth)))
        .fold(0.0, f64::max);
    assert!(
        worst < 0.5,
        "the estimate was {worst:.2} m off after the restart"
    );
}

#[test]
fn a_fault_or_a_timeout_too_large_for_a_duration_is_refused_not_a_panic() {
    // 1e300 s is finite, and `Duration::from_secs_f64` panicked on it.
    for at_s in [1e300, 1e7, f64::INFINITY, -0.5] {
        let c = RunConfig {
            faults: vec![FaultSpec {
                actor: paths::AUTO_MOVE.into(),
                at_s,
                during: Default::default(),
            }],
            ..RunConfig::default()
        };
        let e = c.check().expect_err("refused");
        assert!(e.contains("[[faults]]") && e.contains("at_s"), "{e}");
        // Even unchecked, arming it is no panic.
        let _ = supervisors::supervised::Fault::new(&c.faults[0]);
    }
    let mut c = RunConfig::default();
    c.recovery.gspn.replan_timeout_s = 1e300;
    let e = c.check().expect_err("refused");
    assert!(e.contains("replan_timeout_s"), "{e}");
    // Checked with the config, so that the error names the config's file
    // (the recoverer's own check names the net's).
    for bad in [-1.0, f64::NAN, f64::INFINITY, 1e300] {
        let mut c = RunConfig::default();
        c.recovery.gspn.handback_period_s = bad;
        let e = c.check().expect_err("refused");
        assert!(e.contains("handback_period_s"), "{e}");
    }
}

#[test]
fn a_path_planner_crashing_on_a_plan_request_is_asked_again_and_the_goal_is_reached() {
    // At 0.05 s the planner's first message is AutoMove's plan request:
    // it died with the planner, and AutoMove held its lockstep tick for the
    // reply until the bridge's 30 s deadline ended the run.
    let started = std::time::Instant::now();
    let out = run_with_fault(paths::PATH_PLANNER, 0.05);
    assert!(started.elapsed().as_secs() < 25, "no wait for a deadline");
    let (_, who, sent) = &out.report.resumed[0];
    assert_eq!(who, paths::PATH_PLANNER);
    assert_eq!(sent, &vec!["AutoMove Resume".to_string()]);
    assert!(
        switched_and_arrived(&out.report.firings),
        "{:?}",
        out.report.firings
    );
}

#[test]
fn a_run_with_a_fault_is_the_same_run_every_time() {
    // The recoverer's commands went out mid-tick: ContourTracking took its
    // `Go` at the tick it was sent or at the next, whichever its thread
    // came to first, and with AutoMove restarted at 10 s the trajectory
    // (and, under load, whether Bug2 reached the goal) changed run to run.
    let traj = |o: &Outcome| -> Vec<String> {
        o.rows
            .iter()
            .map(|r| format!("{:?} {:?}", r.t, r.truth))
            .collect()
    };
    let a = run_with_fault(paths::AUTO_MOVE, 10.0);
    for _ in 0..2 {
        let b = run_with_fault(paths::AUTO_MOVE, 10.0);
        assert_eq!(a.report.firings, b.report.firings);
        assert_eq!(a.sim_time, b.sim_time);
        assert!(traj(&a) == traj(&b), "the trajectories differ");
    }
}
