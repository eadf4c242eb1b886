//! The actor shells under the message orders a flaky robot or a hostile
//! supervisor produces: replies nobody asked for, commands while a tick is
//! held, a planner that never answers or is not there, maps of another
//! size, odometry that jumps, a sweep past its deadline, a save that cannot
//! be written. A shell may fail on purpose (and is restarted); it must
//! never panic, hang or leave its asker waiting.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use components::actors::{
    AutoMappingActor, AutoMoveActor, ContourTrackingActor, Filter, LocalizerActor, MapperActor,
    PathPlannerActor, Placement,
};
use components::auto_mapping::AutoMappingConfig;
use components::auto_move::AutoMoveConfig;
use components::contour_tracking::ContourConfig;
use components::localizer::mcl::{MclConfig, MclLocalizer};
use components::localizer::{EkfConfig, EkfLocalizer};
use components::mapper::{Mapper, MapperConfig};
use components::path_planner::{PathPlanner, PlannerConfig, PlannerKind};
use interfaces::geometry::{Pose2D, Twist};
use interfaces::maps::{GridMap, MapObject, ObjectMap, FREE, OCCUPIED};
use interfaces::messages::{ComponentEvent, LaserScan, NavGoal, Odometry};
use interfaces::tree::{
    Command, Component, MapsUpdated, NoPath, PlanReply, PlanRequest, PoseEstimate, Tick, TickSink,
    TreeMsg,
};
use nalgebra::Matrix3;
use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Restart, Route, RouteFrom, SupervisorSpec,
    System,
};

type Log = Arc<Mutex<Vec<TreeMsg>>>;

/// Keeps what it is sent.
struct Sink(Log);

impl Actor for Sink {
    type Routed = TreeMsg;
    type Msg = TreeMsg;
    async fn handle(&mut self, msg: TreeMsg, _: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        self.0.lock().unwrap().push(msg);
        Ok(Flow::Continue)
    }
}

/// Stops at its first message: a temporary child that will not run again.
struct Quitter;

impl Actor for Quitter {
    type Routed = TreeMsg;
    type Msg = TreeMsg;
    async fn handle(&mut self, _: TreeMsg, _: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        Ok(Flow::Stop)
    }
}

/// The ticks a participant said it was done with.
#[derive(Debug, Default)]
struct Ticks(Mutex<Vec<Duration>>);

impl TickSink for Ticks {
    fn done(&self, t: Duration) {
        self.0.lock().unwrap().push(t);
    }
    fn command(&self, t: Duration, _: Twist, _: Option<Pose2D>) {
        self.0.lock().unwrap().push(t);
    }
}

impl Ticks {
    fn done_with(&self, t: Duration) -> bool {
        self.0.lock().unwrap().contains(&t)
    }
}

/// Waits (wall time) until a shell has reported a Fault.
async fn until_a_fault(events: &Log) {
    until("a fault", || {
        events_in(events)
            .iter()
            .any(|e| matches!(e, ComponentEvent::Fault { .. }))
    })
    .await;
}

/// Waits (wall time) until `f` holds.
async fn until(what: &str, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(10), "never: {what}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// A 10 m × 10 m room of 5 cm cells, walled round.
fn room(cells: usize) -> GridMap {
    let mut g = GridMap::unknown(cells, cells, 0.05, Pose2D::default());
    for r in 0..cells {
        for c in 0..cells {
            let edge = r == 0 || c == 0 || r == cells - 1 || c == cells - 1;
            g.set((c, r), if edge { OCCUPIED } else { FREE });
        }
    }
    g
}

fn pose_at(x: f64, y: f64, t: Duration) -> TreeMsg {
    TreeMsg::Pose(PoseEstimate {
        stamp: t,
        pose: Pose2D::new(x, y, 0.0),
        covariance: Matrix3::identity() * 1e-4,
    })
}

fn goal(id: u32, x: f64, y: f64) -> NavGoal {
    NavGoal {
        id,
        pose: Pose2D::new(x, y, 0.0),
        tolerance: 0.2,
    }
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// A path through `points`.
fn path(points: &[(f64, f64)]) -> interfaces::messages::Path {
    interfaces::messages::Path {
        poses: points
            .iter()
            .map(|&(x, y)| Pose2D::new(x, y, 0.0))
            .collect(),
    }
}

fn events_in(log: &Log) -> Vec<ComponentEvent> {
    log.lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            TreeMsg::Event(e) => Some(e.clone()),
            _ => None,
        })
        .collect()
}

fn requests(log: &Log) -> Vec<PlanRequest> {
    log.lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            TreeMsg::PlanRequest(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

fn velocities(log: &Log) -> usize {
    log.lock()
        .unwrap()
        .iter()
        .filter(|m| matches!(m, TreeMsg::Velocity(_)))
        .count()
}

fn restarts(sys: &System<TreeMsg>, path: &str) -> u64 {
    sys.stats()
        .iter()
        .find(|s| s.path() == path)
        .map_or(0, |s| s.restarts())
}

/// What stands in for the PathPlanner.
#[derive(Clone, Copy, PartialEq)]
enum Planner {
    /// The real one.
    Real,
    /// Takes requests and never answers.
    Silent,
    /// The router has no route to a planner.
    Unroutable,
    /// A temporary child that has stopped: its mailbox is closed.
    Gone,
}

struct AutoMoveTree {
    sys: System<TreeMsg>,
    /// Events from AutoMove.
    events: Log,
    /// Velocities (and, for a silent planner, plan requests).
    sent: Log,
    ticks: Arc<Ticks>,
    /// The simulated clock's driver, for a tree on one (ticks then move
    /// it, as the simulator does); none on real time.
    driver: Option<runtime::clock::LockstepDriver>,
}

impl AutoMoveTree {
    /// Ends tick `at`, answering each plan asked for in it (past the
    /// `answered` first) with `path`, until the tick is done.
    async fn tick_answering(
        &self,
        at: Duration,
        answered: &mut usize,
        path: &interfaces::messages::Path,
    ) {
        if let Some(d) = &self.driver {
            d.advance_to(at);
        }
        self.tell(TreeMsg::EndOfTick(at)).await;
        let t0 = Instant::now();
        loop {
            tokio::time::sleep(ms(5)).await;
            if self.ticks.done_with(at) {
                break;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "tick {at:?} held");
            let asked = requests(&self.sent);
            if asked.len() > *answered {
                *answered = asked.len();
                self.tell(TreeMsg::PlanReply(Arc::new(PlanReply {
                    id: asked[*answered - 1].id,
                    result: Ok(path.clone()),
                })))
                .await;
            }
        }
    }

    async fn start(planner: Planner, config: AutoMoveConfig) -> Self {
        Self::start_on(planner, config, None).await
    }

    /// [`AutoMoveTree::start`] on simulated time, which the ticks move.
    async fn start_simulated(planner: Planner, config: AutoMoveConfig) -> Self {
        let (clock, driver) = Clock::lockstep();
        Self::start_on(planner, config, Some((clock, driver))).await
    }

    async fn start_on(
        planner: Planner,
        config: AutoMoveConfig,
        clock: Option<(Clock, runtime::clock::LockstepDriver)>,
    ) -> Self {
        let (events, sent) = (Log::default(), Log::default());
        let ticks = Arc::new(Ticks::default());
        let tick: Tick = Some(ticks.clone());
        let grid = Arc::new(room(200));
        let (e, s1, s2, g1) = (events.clone(), sent.clone(), sent.clone(), grid.clone());
        let mut root = SupervisorSpec::new("root")
            .intensity(10, Duration::from_secs(5))
            .control(64, move || Sink(e.clone()))
            .child(ChildSpec::worker("auto_move", 64, move || {
                AutoMoveActor::new(config, grid.clone(), tick.clone())
            }))
            .child(ChildSpec::worker("sink", 256, move || Sink(s1.clone())));
        root = match planner {
            Planner::Real => root.child(ChildSpec::worker("planner", 16, move || {
                PathPlannerActor::new(
                    PathPlanner::new(PlannerConfig::default()).expect("valid settings"),
                    g1.clone(),
                )
            })),
            Planner::Silent | Planner::Unroutable => {
                root.child(ChildSpec::worker("planner", 16, move || Sink(s2.clone())))
            }
            Planner::Gone => {
                root.child(ChildSpec::worker("planner", 16, || Quitter).restart(Restart::Temporary))
            }
        };
        let root = root.routes(move |n| {
            let (am, sink, pl) = (n.child("auto_move")?, n.child("sink")?, n.child("planner")?);
            Ok(move |m: &TreeMsg, _: RouteFrom| match m {
                TreeMsg::PlanRequest(_) if planner == Planner::Unroutable => Route::Drop,
                TreeMsg::PlanRequest(_) => pl,
                TreeMsg::PlanReply(_) => am,
                TreeMsg::Velocity(_) => sink,
                TreeMsg::Event(_) => Route::Control,
                _ => Route::Drop,
            })
        });
        let (clock, driver) = match clock {
            Some((c, d)) => (c, Some(d)),
            None => (Clock::realtime(), None),
        };
        let sys = System::start(root, clock).await.unwrap();
        if planner == Planner::Gone {
            sys.addr("/root/planner")
                .unwrap()
                .tell(TreeMsg::EndOfTick(Duration::ZERO))
                .await
                .unwrap();
            tokio::time::sleep(ms(50)).await;
        }
        Self {
            sys,
            events,
            sent,
            ticks,
            driver,
        }
    }

    async fn tell(&self, msg: TreeMsg) {
        self.sys
            .addr("/root/auto_move")
            .unwrap()
            .tell(msg)
            .await
            .unwrap();
    }

    async fn command(&self, c: Command) {
        self.tell(TreeMsg::Command(Component::AutoMove, c)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auto_move_reports_no_path_at_once_when_there_is_no_planner_to_ask() {
    for planner in [Planner::Unroutable, Planner::Gone] {
        let t = AutoMoveTree::start(planner, AutoMoveConfig::default()).await;
        t.tell(pose_at(1.0, 1.0, ms(0))).await;
        t.command(Command::Go(goal(1, 8.0, 8.0))).await;
        // The tick is not held for a reply that cannot come (it was held
        // for ever before, and the lockstep bridge gave up on the tick).
        t.tell(TreeMsg::EndOfTick(ms(50))).await;
        until("the tick is done", || t.ticks.done_with(ms(50))).await;
        until("NoPath", || {
            events_in(&t.events)
                .iter()
                .any(|e| matches!(e, ComponentEvent::NoPath { goal: 1 }))
        })
        .await;
        assert_eq!(restarts(&t.sys, "/root/auto_move"), 0);
        t.sys.shutdown().await.unwrap();
    }
}

/// Drives AutoMove through a replan to a goal in the wall, a 50 ms tick at
/// a time: how many ticks after the `Replan` the failure was reported.
async fn replan_failure_after(patience_s: f64) -> u64 {
    let config = AutoMoveConfig {
        replan_patience_s: patience_s,
        replan_period_s: 0.05,
        ..AutoMoveConfig::default()
    };
    let t = AutoMoveTree::start(Planner::Real, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    // The room's wall: never a path.
    t.command(Command::Go(goal(1, 0.0, 5.0))).await;
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    until("NoPath", || {
        events_in(&t.events)
            .iter()
            .any(|e| matches!(e, ComponentEvent::NoPath { goal: 1 }))
    })
    .await;
    t.command(Command::Replan).await;
    let mut ticks = 0;
    while !events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::ReplanFailed { goal: 1 }))
    {
        ticks += 1;
        assert!(ticks < 400, "never reported");
        let at = ms(50 + 50 * ticks);
        t.tell(TreeMsg::EndOfTick(at)).await;
        until("the tick is done", || t.ticks.done_with(at)).await;
    }
    assert!(!events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::PathFound { .. })));
    t.sys.shutdown().await.unwrap();
    ticks
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_replan_is_tried_again_for_the_patience_before_it_is_reported() {
    // Reported at the first failure without patience; with 0.6 s of it,
    // tried again every tick until then (people walk on), on the ticks'
    // clock, and then reported.
    let at_once = replan_failure_after(0.0).await;
    let patient = replan_failure_after(0.6).await;
    assert!(at_once <= 2, "{at_once} ticks");
    assert!((12..=16).contains(&patient), "{patient} ticks");
}

/// Drives AutoMove, a 50 ms tick at a time, along a straight 7 m path,
/// then through a `Replan` whose every answer is `replanned`: how many
/// ticks after the `Replan` the new path was taken (`PathFound`).
async fn replanned_path_taken_after(replanned: &[(f64, f64)]) -> u64 {
    let config = AutoMoveConfig {
        replan_patience_s: 0.6,
        replan_period_s: 0.05,
        ..AutoMoveConfig::default()
    };
    let t = AutoMoveTree::start(Planner::Silent, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 1.0))).await;
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    until("the first request", || requests(&t.sent).len() == 1).await;
    let first = requests(&t.sent)[0].clone();
    t.tell(TreeMsg::PlanReply(Arc::new(PlanReply {
        id: first.id,
        result: Ok(path(&[(1.0, 1.0), (8.0, 1.0)])),
    })))
    .await;
    until("the tick is done", || t.ticks.done_with(ms(50))).await;
    t.command(Command::Replan).await;
    let mut answered = 1;
    let mut ticks = 0;
    while !events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::PathFound { goal: 1 }))
    {
        ticks += 1;
        assert!(ticks < 400, "never taken");
        t.tick_answering(ms(50 + 50 * ticks), &mut answered, &path(replanned))
            .await;
    }
    assert!(!events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::ReplanFailed { .. })));
    t.sys.shutdown().await.unwrap();
    ticks
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_detour_taken_is_left_for_the_short_way_once_the_lidar_sees_it_open() {
    // A person stands on the short way east at (3, 1); after the patience
    // the detour north is taken. While the lidar sees someone there, or
    // does not see the spot, the short way is not asked for: the Mapper
    // forgets what is out of sight, and a closed door would be driven
    // back to over and over. Once the lidar sees it clear, the short way
    // is asked for and taken, and nothing more is asked after.
    let config = AutoMoveConfig {
        on_blocked: components::auto_move::OnBlocked::AskRecoverer,
        replan_patience_s: 0.2,
        replan_period_s: 0.05,
        ..AutoMoveConfig::default()
    };
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    let detour = path(&[(1.0, 1.0), (1.0, 8.0), (8.0, 8.0), (8.0, 1.0)]);
    let t = AutoMoveTree::start(Planner::Silent, config).await;
    let (mut at, mut answered) = onto_the_detour(&t, &short, &detour).await;
    let last_linear = || {
        t.sent.lock().unwrap().iter().rev().find_map(|m| match m {
            TreeMsg::Velocity(v) => Some(v.twist.linear),
            _ => None,
        })
    };
    // Seen still there, and then out of the lidar's sight (beyond its
    // range): the short way is not asked for, and the detour is driven.
    let taken = answered;
    for scan in [
        seeing_east(1.8, 12.0),
        seeing_east(1.8, 12.0),
        seeing_east(f64::INFINITY, 1.5),
    ] {
        t.tell(scan).await;
        at += 50;
        t.tick_answering(ms(at), &mut answered, &detour).await;
        assert_eq!(last_linear(), Some(0.0), "turning for the detour");
    }
    assert_eq!(answered, taken, "the short way asked for unseen");
    // Walked on: the Mapper clears the cell, the lidar sees the spot free.
    t.tell(obstacles(Vec::new())).await;
    t.tell(seeing_east(f64::INFINITY, 12.0)).await;
    at += 50;
    t.tick_answering(ms(at), &mut answered, &short).await;
    assert_eq!(answered, taken + 1, "the short way asked for, seen clear");
    assert!(
        last_linear().is_some_and(|v| v > 0.0),
        "off east, the short way"
    );
    for _ in 0..4 {
        at += 50;
        t.tick_answering(ms(at), &mut answered, &short).await;
    }
    assert_eq!(answered, taken + 1, "nothing more asked off the detour");
    assert_eq!(restarts(&t.sys, "/root/auto_move"), 0);
    t.sys.shutdown().await.unwrap();
}

/// Drives AutoMove from (1, 1) towards (8, 1) on `short` until a person
/// (the Mapper's cell at (3, 1), seen 1.8 m east) blocks it, then answers
/// the recoverer's replan with `detour` until it is taken. Returns the
/// last tick's time (ms) and the requests answered.
async fn onto_the_detour(
    t: &AutoMoveTree,
    short: &interfaces::messages::Path,
    detour: &interfaces::messages::Path,
) -> (u64, usize) {
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 1.0))).await;
    let mut answered = 0;
    t.tick_answering(ms(50), &mut answered, short).await;
    t.tell(obstacles(vec![(60, 20)])).await;
    t.tell(seeing_east(1.8, 12.0)).await;
    let mut at = 50;
    let seen = |what: fn(&ComponentEvent) -> bool| events_in(&t.events).iter().any(what);
    while !seen(|e| matches!(e, ComponentEvent::PathBlocked { goal: 1 })) {
        at += 50;
        assert!(at < 3000, "the blocked way never reported");
        t.tick_answering(ms(at), &mut answered, short).await;
    }
    t.command(Command::Replan).await;
    while !seen(|e| matches!(e, ComponentEvent::PathFound { goal: 1 })) {
        at += 50;
        assert!(at < 6000, "the detour never taken");
        t.tick_answering(ms(at), &mut answered, detour).await;
    }
    (at, answered)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replanned_detour_is_waited_on_for_the_patience_and_then_taken() {
    // A little way round a person is taken at once; the long way round
    // the building (here 7 m out and back) is waited on, the short way
    // asked for again each tick, until the patience (0.6 s) is over.
    let round_the_person = replanned_path_taken_after(&[(1.0, 1.0), (4.5, 2.0), (8.0, 1.0)]).await;
    let round_the_building =
        replanned_path_taken_after(&[(1.0, 1.0), (1.0, 8.0), (8.0, 8.0), (8.0, 1.0)]).await;
    assert!(round_the_person <= 2, "{round_the_person} ticks");
    assert!(
        (12..=16).contains(&round_the_building),
        "{round_the_building} ticks"
    );
}

/// AutoMove suspended with goal `(x, y)` in the 10 m room, asked
/// `CheckPath` at a tick's end: whether it said `PathClear`, and whether
/// it sent the base anything but a stop after the check.
async fn check_path_in_room(x: f64, y: f64) -> (bool, bool) {
    let t = AutoMoveTree::start(Planner::Real, AutoMoveConfig::default()).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, x, y))).await;
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    until("the tick is done", || t.ticks.done_with(ms(50))).await;
    t.command(Command::Suspend).await;
    t.tell(TreeMsg::EndOfTick(ms(100))).await;
    until("the tick is done", || t.ticks.done_with(ms(100))).await;
    let before = t.sent.lock().unwrap().len();
    t.command(Command::CheckPath).await;
    t.tell(TreeMsg::EndOfTick(ms(150))).await;
    until("the checked tick is done", || t.ticks.done_with(ms(150))).await;
    let clear = events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::PathClear { goal: 1 }));
    let drove = t.sent.lock().unwrap()[before..].iter().any(
        |m| matches!(m, TreeMsg::Velocity(v) if v.twist.linear != 0.0 || v.twist.angular != 0.0),
    );
    assert_eq!(restarts(&t.sys, "/root/auto_move"), 0);
    t.sys.shutdown().await.unwrap();
    (clear, drove)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn suspended_auto_move_asked_to_check_says_path_clear_only_if_there_is_one_and_stays_put() {
    assert_eq!(check_path_in_room(8.0, 8.0).await, (true, false));
    // The room's wall: no path, and nothing said.
    assert_eq!(check_path_in_room(0.0, 5.0).await, (false, false));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auto_move_takes_a_planner_that_never_answers_as_timed_out() {
    let config = AutoMoveConfig {
        plan_timeout_s: 0.2,
        ..AutoMoveConfig::default()
    };
    let t = AutoMoveTree::start(Planner::Silent, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 8.0))).await;
    // In lockstep the plan is asked for at the end of the tick.
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    until("a request", || requests(&t.sent).len() == 1).await;
    // Waited for ever, stopped, before.
    until("NoPath after the timeout", || {
        events_in(&t.events)
            .iter()
            .any(|e| matches!(e, ComponentEvent::NoPath { goal: 1 }))
    })
    .await;
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn suspend_or_cancel_while_a_tick_is_held_for_a_plan_frees_the_tick() {
    let t = AutoMoveTree::start(Planner::Silent, AutoMoveConfig::default()).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 8.0))).await;
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    tokio::time::sleep(ms(100)).await;
    assert!(!t.ticks.done_with(ms(50)), "held for the plan");
    t.command(Command::Suspend).await;
    until("the held tick is freed by Suspend", || {
        t.ticks.done_with(ms(50))
    })
    .await;
    t.command(Command::Resume).await;
    t.tell(TreeMsg::EndOfTick(ms(100))).await;
    tokio::time::sleep(ms(100)).await;
    assert!(!t.ticks.done_with(ms(100)), "held again after Resume");
    t.command(Command::Cancel).await;
    until("the held tick is freed by Cancel", || {
        t.ticks.done_with(ms(100))
    })
    .await;
    assert_eq!(restarts(&t.sys, "/root/auto_move"), 0);
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_reply_with_an_unknown_id_or_for_a_replaced_goal_is_ignored() {
    let t = AutoMoveTree::start(Planner::Silent, AutoMoveConfig::default()).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 8.0))).await;
    t.tell(TreeMsg::EndOfTick(ms(50))).await;
    until("the first request", || requests(&t.sent).len() == 1).await;
    // Go again while the first plan is awaited: the second goal replaces
    // the first, and the tick held for the first plan is freed.
    t.command(Command::Go(goal(2, 8.0, 2.0))).await;
    until("the held tick is freed by the new goal", || {
        t.ticks.done_with(ms(50))
    })
    .await;
    t.tell(TreeMsg::EndOfTick(ms(100))).await;
    until("the second request", || requests(&t.sent).len() == 2).await;
    let (first, second) = (requests(&t.sent)[0].clone(), requests(&t.sent)[1].clone());
    assert_eq!(second.goal, Pose2D::new(8.0, 2.0, 0.0));
    let path = |to: Pose2D| interfaces::messages::Path {
        poses: vec![Pose2D::new(1.0, 1.0, 0.0), to],
    };
    // A reply nobody asked for, and the first goal's: the first was taken
    // (and followed towards the second goal) when Go did not drop it.
    for stale in [
        PlanReply {
            id: 999,
            result: Ok(path(Pose2D::new(5.0, 5.0, 0.0))),
        },
        PlanReply {
            id: first.id,
            result: Ok(path(first.goal)),
        },
    ] {
        t.tell(TreeMsg::PlanReply(Arc::new(stale))).await;
    }
    tokio::time::sleep(ms(100)).await;
    assert!(
        !t.ticks.done_with(ms(100)),
        "still waiting for its own reply"
    );
    assert_eq!(velocities(&t.sent), 0, "nothing followed");
    t.tell(TreeMsg::PlanReply(Arc::new(PlanReply {
        id: second.id,
        result: Ok(path(second.goal)),
    })))
    .await;
    until("the tick is done once its reply came", || {
        t.ticks.done_with(ms(100))
    })
    .await;
    assert!(velocities(&t.sent) > 0);
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_that_is_not_finite_or_has_no_tolerance_is_refused_with_a_fault() {
    let t = AutoMoveTree::start(Planner::Real, AutoMoveConfig::default()).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    for bad in [
        NavGoal {
            tolerance: f64::NAN,
            ..goal(1, 8.0, 8.0)
        },
        NavGoal {
            tolerance: -1.0,
            ..goal(2, 8.0, 8.0)
        },
        NavGoal {
            pose: Pose2D::new(f64::INFINITY, 0.0, 0.0),
            ..goal(3, 8.0, 8.0)
        },
    ] {
        t.command(Command::Go(bad)).await;
    }
    until("three faults", || {
        events_in(&t.events)
            .iter()
            .filter(|e| matches!(e, ComponentEvent::Fault { .. }))
            .count()
            == 3
    })
    .await;
    assert!(events_in(&t.events)
        .iter()
        .all(|e| !matches!(e, ComponentEvent::AutoMoveStarted { .. })));
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replan_period_of_1e300_seconds_does_not_panic_the_shell() {
    // Built in code, past the config's check: Duration::from_secs_f64
    // panicked on every tick.
    let config = AutoMoveConfig {
        replan_period_s: 1e300,
        ..AutoMoveConfig::default()
    };
    let t = AutoMoveTree::start(Planner::Real, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 8.0))).await;
    for k in 1..=5 {
        t.tell(pose_at(1.0, 1.0, ms(50 * k))).await;
        t.tell(TreeMsg::EndOfTick(ms(50 * k))).await;
    }
    until("five ticks", || t.ticks.done_with(ms(250))).await;
    assert_eq!(restarts(&t.sys, "/root/auto_move"), 0);
    t.sys.shutdown().await.unwrap();
}

/// A tree of one shell under test, whose sends all go to a sink.
async fn one(spec: ChildSpec<TreeMsg>) -> (System<TreeMsg>, Log, Log) {
    let (events, sent) = (Log::default(), Log::default());
    let (e, s) = (events.clone(), sent.clone());
    let root = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(5))
        .control(64, move || Sink(e.clone()))
        .child(spec)
        .child(ChildSpec::worker("sink", 1024, move || Sink(s.clone())))
        .routes(|n| {
            let sink = n.child("sink")?;
            Ok(move |m: &TreeMsg, _: RouteFrom| match m {
                TreeMsg::Event(_) => Route::Control,
                _ => sink,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    (sys, events, sent)
}

async fn tell(sys: &System<TreeMsg>, path: &str, msg: TreeMsg) {
    sys.addr(path).unwrap().tell(msg).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_planner_past_its_deadline_answers_timed_out_and_serves_the_next_request() {
    // Dijkstra corner to corner on 4 M open cells: about 0.4 s, far longer
    // than 50 ms.
    let config = PlannerConfig {
        kind: PlannerKind::Dijkstra,
        deadline_ms: 50,
        ..PlannerConfig::default()
    };
    let grid = Arc::new(room(2000));
    let (sys, _, sent) = one(ChildSpec::worker("planner", 16, move || {
        PathPlannerActor::new(
            PathPlanner::new(config.clone()).expect("valid settings"),
            grid.clone(),
        )
    }))
    .await;
    let far = PlanRequest {
        id: 1,
        start: Pose2D::new(1.0, 1.0, 0.0),
        goal: Pose2D::new(98.0, 98.0, 0.0),
        avoid: Vec::new(),
    };
    let near = PlanRequest {
        id: 2,
        start: Pose2D::new(1.0, 1.0, 0.0),
        goal: Pose2D::new(1.3, 1.0, 0.0),
        avoid: Vec::new(),
    };
    let t0 = Instant::now();
    tell(&sys, "/root/planner", TreeMsg::PlanRequest(far)).await;
    tell(&sys, "/root/planner", TreeMsg::PlanRequest(near)).await;
    let replies = || -> Vec<PlanReply> {
        sent.lock()
            .unwrap()
            .iter()
            .filter_map(|m| match m {
                TreeMsg::PlanReply(r) => Some((**r).clone()),
                _ => None,
            })
            .collect()
    };
    until("two replies", || replies().len() == 2).await;
    // The far search stops at its deadline and frees the planner: the near
    // one is answered at once. The search ran on (about 0.4 s) holding the
    // planner's lock before, and the actor waited on that lock on a worker.
    let took = t0.elapsed();
    assert!(took < ms(300), "{took:?}");
    let r = replies();
    assert_eq!((r[0].id, &r[0].result), (1, &Err(NoPath::TimedOut)));
    assert_eq!(r[1].id, 2);
    assert!(r[1].result.is_ok(), "{:?}", r[1].result);
    assert_eq!(restarts(&sys, "/root/planner"), 0);
    sys.shutdown().await.unwrap();
}

fn sweep(n: usize, range: f64, t: Duration) -> TreeMsg {
    TreeMsg::Scan(Arc::new(LaserScan {
        stamp: t,
        angle_min: -std::f64::consts::PI,
        angle_increment: std::f64::consts::TAU / n as f64,
        range_min: 0.05,
        range_max: 8.0,
        ranges: vec![range; n],
    }))
}

fn maps(cells: usize) -> TreeMsg {
    TreeMsg::MapsUpdated(MapsUpdated {
        grid: Arc::new(room(cells)),
        objects: Arc::new(ObjectMap::default()),
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn maps_of_another_size_are_taken_by_the_mapper_planner_and_mcl_without_a_failure() {
    let big = Arc::new(room(200));
    let (g1, g2, g3) = (big.clone(), big.clone(), big.clone());
    let (events, sent) = (Log::default(), Log::default());
    let (e, s) = (events.clone(), sent.clone());
    let root = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(5))
        .control(64, move || Sink(e.clone()))
        .child(ChildSpec::worker("mapper", 64, move || {
            MapperActor::new(
                Mapper::new(&g1, MapperConfig::default()).unwrap(),
                Placement::TickEstimate,
                None,
            )
        }))
        .child(ChildSpec::worker("planner", 64, move || {
            PathPlannerActor::new(
                PathPlanner::new(PlannerConfig::default()).expect("valid settings"),
                g2.clone(),
            )
        }))
        .child(ChildSpec::worker("localizer", 64, move || {
            let mcl = MclLocalizer::new(
                &g3,
                Pose2D::new(5.0, 5.0, 0.0),
                Matrix3::identity() * 0.01,
                MclConfig::default(),
                1,
            )
            .unwrap();
            LocalizerActor::new(Filter::Mcl(Box::new(mcl)), None)
        }))
        .child(ChildSpec::worker("sink", 1024, move || Sink(s.clone())))
        .routes(|n| {
            let sink = n.child("sink")?;
            Ok(move |m: &TreeMsg, _: RouteFrom| match m {
                TreeMsg::Event(_) => Route::Control,
                _ => sink,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    for who in ["/root/mapper", "/root/planner", "/root/localizer"] {
        // Bigger, then much smaller, then a single cell.
        for cells in [400, 20, 1] {
            tell(&sys, who, maps(cells)).await;
            tell(&sys, who, pose_at(0.5, 0.5, ms(0))).await;
            tell(&sys, who, sweep(360, 0.4, ms(0))).await;
            let odo = Odometry {
                stamp: ms(0),
                pose: Pose2D::default(),
                twist: Twist::default(),
                covariance: Matrix3::zeros(),
            };
            tell(&sys, who, TreeMsg::Odometry(odo)).await;
            tell(
                &sys,
                who,
                TreeMsg::PlanRequest(PlanRequest {
                    id: cells as u64,
                    start: Pose2D::new(0.5, 0.5, 0.0),
                    goal: Pose2D::new(0.7, 0.5, 0.0),
                    avoid: Vec::new(),
                }),
            )
            .await;
        }
    }
    let replies = || {
        sent.lock()
            .unwrap()
            .iter()
            .filter(|m| matches!(m, TreeMsg::PlanReply(_)))
            .count()
    };
    until("the planner answers on every map", || replies() == 3).await;
    tokio::time::sleep(ms(200)).await;
    for who in ["/root/mapper", "/root/planner", "/root/localizer"] {
        assert_eq!(restarts(&sys, who), 0, "{who}");
    }
    assert!(events_in(&events).is_empty(), "{:?}", events_in(&events));
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_malformed_grid_in_new_maps_is_refused_with_a_fault_and_the_old_map_kept() {
    let grid = Arc::new(room(200));
    let (g1, g2, g3) = (grid.clone(), grid.clone(), grid.clone());
    let (events, sent) = (Log::default(), Log::default());
    let (e, s) = (events.clone(), sent.clone());
    let root = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(5))
        .control(64, move || Sink(e.clone()))
        .child(ChildSpec::worker("mapper", 64, move || {
            MapperActor::new(
                Mapper::new(&g1, MapperConfig::default()).unwrap(),
                Placement::TickEstimate,
                None,
            )
        }))
        .child(ChildSpec::worker("planner", 64, move || {
            PathPlannerActor::new(
                PathPlanner::new(PlannerConfig::default()).expect("valid settings"),
                g2.clone(),
            )
        }))
        .child(ChildSpec::worker("localizer", 64, move || {
            let mcl = MclLocalizer::new(
                &g3,
                Pose2D::new(5.0, 5.0, 0.0),
                Matrix3::identity() * 0.01,
                MclConfig::default(),
                1,
            )
            .unwrap();
            LocalizerActor::new(Filter::Mcl(Box::new(mcl)), None)
        }))
        .child(ChildSpec::worker("sink", 1024, move || Sink(s.clone())))
        .routes(|n| {
            let sink = n.child("sink")?;
            Ok(move |m: &TreeMsg, _: RouteFrom| match m {
                TreeMsg::Event(_) => Route::Control,
                _ => sink,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    // A 200 × 200 grid with its last row missing.
    let mut broken = room(200);
    broken.cells.truncate(200 * 199);
    let bad = TreeMsg::MapsUpdated(MapsUpdated {
        grid: Arc::new(broken),
        objects: Arc::new(ObjectMap::default()),
    });
    for who in ["/root/mapper", "/root/planner", "/root/localizer"] {
        tell(&sys, who, bad.clone()).await;
    }
    until("three faults", || {
        events_in(&events)
            .iter()
            .filter(|e| matches!(e, ComponentEvent::Fault { reason, .. } if reason.contains("malformed")))
            .count()
            == 3
    })
    .await;
    // The Mapper indexed out of bounds (a restart) and MCL failed (a
    // restart) before; each keeps its old map and serves.
    tell(
        &sys,
        "/root/planner",
        TreeMsg::PlanRequest(PlanRequest {
            id: 7,
            start: Pose2D::new(1.0, 1.0, 0.0),
            goal: Pose2D::new(8.0, 8.0, 0.0),
            avoid: Vec::new(),
        }),
    )
    .await;
    until("a plan on the old map", || {
        sent.lock()
            .unwrap()
            .iter()
            .any(|m| matches!(m, TreeMsg::PlanReply(r) if r.id == 7 && r.result.is_ok()))
    })
    .await;
    for who in ["/root/mapper", "/root/planner", "/root/localizer"] {
        assert_eq!(restarts(&sys, who), 0, "{who}");
    }
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_mcl_sweep_past_its_deadline_fails_the_localizer_which_restarts_and_serves() {
    let grid = Arc::new(room(200));
    let instances = Arc::new(AtomicUsize::new(0));
    let n = instances.clone();
    let (sys, _, sent) = one(ChildSpec::worker("localizer", 64, move || {
        let mcl = MclLocalizer::new(
            &grid,
            Pose2D::new(5.0, 5.0, 0.0),
            Matrix3::identity() * 0.01,
            MclConfig {
                beam_step: 1,
                ..MclConfig::default()
            },
            1,
        )
        .unwrap();
        // The first instance has no time at all for a sweep.
        let deadline = if n.fetch_add(1, Ordering::SeqCst) == 0 {
            Duration::ZERO
        } else {
            Duration::from_secs(1)
        };
        LocalizerActor::new(Filter::Mcl(Box::new(mcl)), None).with_deadline(deadline)
    }))
    .await;
    // A sweep of 4096 beams for 2000 particles: tens of milliseconds, well
    // past a zero deadline (the timer's granularity is a millisecond).
    tell(&sys, "/root/localizer", sweep(4096, 3.0, ms(0))).await;
    until("a restart", || restarts(&sys, "/root/localizer") == 1).await;
    // The sweep that failed it is dropped, not retried; the new instance
    // takes the next sweep and odometry and publishes its estimate.
    tell(&sys, "/root/localizer", sweep(360, 3.0, ms(50))).await;
    let odo = Odometry {
        stamp: ms(50),
        pose: Pose2D::default(),
        twist: Twist::default(),
        covariance: Matrix3::zeros(),
    };
    tell(&sys, "/root/localizer", TreeMsg::Odometry(odo)).await;
    until("an estimate", || {
        sent.lock()
            .unwrap()
            .iter()
            .any(|m| matches!(m, TreeMsg::Pose(p) if p.pose.x.is_finite()))
    })
    .await;
    tokio::time::sleep(ms(100)).await;
    assert_eq!(restarts(&sys, "/root/localizer"), 1);
    assert_eq!(instances.load(Ordering::SeqCst), 2);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_localizer_takes_an_odometry_jump_as_a_new_reference_not_as_motion() {
    let (sys, _, sent) = one(ChildSpec::worker("localizer", 64, || {
        let ekf = EkfLocalizer::new(
            Pose2D::new(1.0, 1.0, 0.0),
            Matrix3::identity() * 1e-4,
            ObjectMap::default(),
            EkfConfig::default(),
        )
        .expect("valid settings");
        LocalizerActor::new(Filter::Ekf(Box::new(ekf)), None)
    }))
    .await;
    // 3 cm a step, then the odometry frame jumps by a megametre, then
    // 3 cm a step again.
    for (k, x) in [0.0, 0.03, 1e6, 1e6 + 0.03, 1e6 + 0.06]
        .into_iter()
        .enumerate()
    {
        let odo = Odometry {
            stamp: ms(50 * k as u64),
            pose: Pose2D::new(x, 0.0, 0.0),
            twist: Twist::default(),
            covariance: Matrix3::zeros(),
        };
        tell(&sys, "/root/localizer", TreeMsg::Odometry(odo)).await;
    }
    let last = || {
        sent.lock().unwrap().iter().rev().find_map(|m| match m {
            TreeMsg::Pose(p) if p.stamp == ms(200) => Some(*p),
            _ => None,
        })
    };
    until("the last estimate", || last().is_some()).await;
    let p = last().unwrap();
    // Three steps of 3 cm: 1.09 m, with a covariance of centimetres.
    assert!((p.pose.x - 1.09).abs() < 1e-9, "{:?}", p.pose);
    assert!(p.covariance[(0, 0)] < 1e-3, "{}", p.covariance);
    sys.shutdown().await.unwrap();
}

fn prior() -> ObjectMap {
    let mut m = ObjectMap::default();
    m.upsert(MapObject {
        id: 1,
        label: "plant".into(),
        pose: Pose2D::new(3.0, 1.0, 0.0),
        covariance: Matrix3::identity() * 1e-4,
        footprint: None,
    });
    m
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auto_mapping_finishing_without_starting_does_nothing_and_a_failed_save_is_a_fault() {
    let base = std::env::temp_dir().join(format!("petrinav-actors-{}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    // A folder that cannot be made: its parent is a file.
    let blocker = base.join("a-file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let save_to: PathBuf = blocker.join("maps");
    let grid = Arc::new(room(200));
    let (sys, events, sent) = one(ChildSpec::worker("auto_mapping", 64, move || {
        AutoMappingActor::new(
            AutoMappingConfig::default(),
            grid.clone(),
            Arc::new(prior()),
            Some(save_to.clone()),
            None,
        )
    }))
    .await;
    let am = "/root/auto_mapping";
    let cmd = |c| TreeMsg::Command(Component::AutoMapping, c);
    tell(&sys, am, cmd(Command::FinishMapping)).await;
    tell(&sys, am, pose_at(1.0, 1.0, ms(0))).await;
    tell(&sys, am, cmd(Command::StartMapping)).await;
    tell(&sys, am, cmd(Command::StartMapping)).await;
    tell(&sys, am, sweep(360, 2.0, ms(0))).await;
    tell(&sys, am, cmd(Command::FinishMapping)).await;
    until("AutoMappingDone", || {
        events_in(&events)
            .iter()
            .any(|e| matches!(e, ComponentEvent::AutoMappingDone))
    })
    .await;
    let ev = events_in(&events);
    // Each StartMapping is answered: the first started, the second found
    // it mapping already.
    let accepted = |e: &ComponentEvent| matches!(e, ComponentEvent::Accepted { .. });
    assert_eq!(ev.iter().filter(|e| accepted(e)).count(), 2, "{ev:?}");
    let ev: Vec<ComponentEvent> = ev.into_iter().filter(|e| !accepted(e)).collect();
    // The save's failure is reported; the actor kept its maps and
    // published them (it failed and lost them before).
    assert!(
        matches!(&ev[0], ComponentEvent::Fault { reason, .. } if reason.contains("not saved")),
        "{ev:?}"
    );
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert!(sent
        .lock()
        .unwrap()
        .iter()
        .any(|m| matches!(m, TreeMsg::MapsUpdated(u) if u.objects.get(1).is_some())));
    assert_eq!(restarts(&sys, am), 0);
    sys.shutdown().await.unwrap();
    let _ = std::fs::remove_dir_all(&base);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contour_tracking_refuses_a_goal_it_could_never_reach_within_its_tolerance() {
    let (sys, events, sent) = one(ChildSpec::worker("contour_tracking", 64, || {
        ContourTrackingActor::new(ContourConfig::default(), None)
    }))
    .await;
    let ct = "/root/contour_tracking";
    let bad = NavGoal {
        tolerance: f64::NAN,
        ..goal(1, 5.0, 0.0)
    };
    tell(
        &sys,
        ct,
        TreeMsg::Command(Component::ContourTracking, Command::Go(bad)),
    )
    .await;
    tell(&sys, ct, sweep(360, f64::INFINITY, ms(0))).await;
    tell(&sys, ct, pose_at(0.0, 0.0, ms(0))).await;
    until_a_fault(&events).await;
    tokio::time::sleep(ms(100)).await;
    // It does not drive at a goal it would follow for ever.
    assert_eq!(velocities(&sent), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shells_built_with_settings_out_of_range_refuse_the_goal_with_a_fault_only() {
    let bad = ContourConfig {
        max_angular: -1.0,
        ..ContourConfig::default()
    };
    for lockstep in [false, true] {
        let ticks = Arc::new(Ticks::default());
        let tick: Tick = if lockstep { Some(ticks.clone()) } else { None };
        let (sys, events, sent) = one(ChildSpec::worker("contour_tracking", 64, move || {
            ContourTrackingActor::new(bad, tick.clone())
        }))
        .await;
        let ct = "/root/contour_tracking";
        let go = TreeMsg::Command(Component::ContourTracking, Command::Go(goal(1, 5.0, 0.0)));
        tell(&sys, ct, go).await;
        tell(&sys, ct, sweep(360, f64::INFINITY, ms(0))).await;
        tell(&sys, ct, pose_at(0.0, 0.0, ms(0))).await;
        if lockstep {
            tell(&sys, ct, TreeMsg::EndOfTick(ms(0))).await;
        }
        until_a_fault(&events).await;
        tokio::time::sleep(ms(100)).await;
        let ev = events_in(&events);
        assert!(
            !ev.iter()
                .any(|e| matches!(e, ComponentEvent::Accepted { .. })),
            "lockstep {lockstep}: {ev:?}"
        );
        assert_eq!(velocities(&sent), 0, "lockstep {lockstep}");
        assert_eq!(restarts(&sys, ct), 0);
        sys.shutdown().await.unwrap();
    }
    // AutoMove's shell, likewise, without a restart.
    let bad = AutoMoveConfig {
        max_angular: -1.0,
        ..AutoMoveConfig::default()
    };
    let grid = Arc::new(room(200));
    let (sys, events, _) = one(ChildSpec::worker("auto_move", 64, move || {
        AutoMoveActor::new(bad, grid.clone(), None)
    }))
    .await;
    let am = "/root/auto_move";
    tell(&sys, am, pose_at(1.0, 1.0, ms(0))).await;
    let go = TreeMsg::Command(Component::AutoMove, Command::Go(goal(1, 5.0, 1.0)));
    tell(&sys, am, go).await;
    until("a fault", || {
        events_in(&events).iter().any(
            |e| matches!(e, ComponentEvent::Fault { reason, .. } if reason.contains("max_angular")),
        )
    })
    .await;
    assert!(!events_in(&events).iter().any(|e| matches!(
        e,
        ComponentEvent::Accepted { .. } | ComponentEvent::AutoMoveStarted { .. }
    )));
    assert_eq!(restarts(&sys, am), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_new_map_is_taken_off_the_workers_so_that_other_actors_keep_running() {
    let small = Arc::new(room(100));
    let (g1, g2) = (small.clone(), small.clone());
    let (events, sent) = (Log::default(), Log::default());
    let (e, s) = (events.clone(), sent.clone());
    let root = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(5))
        .control(64, move || Sink(e.clone()))
        .child(ChildSpec::worker("mapper", 64, move || {
            MapperActor::new(
                Mapper::new(&g1, MapperConfig::default()).unwrap(),
                Placement::TickEstimate,
                None,
            )
        }))
        .child(ChildSpec::worker("localizer", 64, move || {
            let mcl = MclLocalizer::new(
                &g2,
                Pose2D::new(2.0, 2.0, 0.0),
                Matrix3::identity() * 0.01,
                MclConfig::default(),
                1,
            )
            .unwrap();
            LocalizerActor::new(Filter::Mcl(Box::new(mcl)), None)
        }))
        .child(ChildSpec::worker("sink", 1024, move || Sink(s.clone())))
        .routes(|n| {
            let sink = n.child("sink")?;
            Ok(move |m: &TreeMsg, _: RouteFrom| match m {
                TreeMsg::Event(_) => Route::Control,
                _ => sink,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    // 2500 × 2500 cells: each shell's distance transform takes a quarter
    // of a second or more, and the runtime has a single worker.
    let big = maps(2500);
    tell(&sys, "/root/mapper", big.clone()).await;
    tell(&sys, "/root/localizer", big).await;
    // Wall time on this thread, not the runtime's timers: those are driven
    // by the worker, which is the thing being measured.
    std::thread::sleep(ms(20));
    let t0 = Instant::now();
    tell(&sys, "/root/sink", TreeMsg::EndOfTick(ms(1))).await;
    while !sent
        .lock()
        .unwrap()
        .iter()
        .any(|m| matches!(m, TreeMsg::EndOfTick(_)))
    {
        assert!(t0.elapsed() < Duration::from_secs(10));
        std::thread::sleep(ms(1));
    }
    // Both transforms ran inline on the one worker before, and the sink
    // waited for them (half a second).
    let waited = t0.elapsed();
    assert!(waited < ms(100), "{waited:?}");
    // And both shells serve on the new map afterwards.
    tell(&sys, "/root/mapper", pose_at(50.0, 50.0, ms(0))).await;
    tell(&sys, "/root/mapper", sweep(360, 2.0, ms(0))).await;
    until("obstacles on the new map", || {
        sent.lock()
            .unwrap()
            .iter()
            .any(|m| matches!(m, TreeMsg::Obstacles(_)))
    })
    .await;
    assert_eq!(restarts(&sys, "/root/mapper"), 0);
    assert_eq!(restarts(&sys, "/root/localizer"), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contour_tracking_suspended_keeps_its_goal_and_resumes_towards_it() {
    let (sys, events, sent) = one(ChildSpec::worker("contour_tracking", 64, || {
        ContourTrackingActor::new(ContourConfig::default(), None)
    }))
    .await;
    let ct = "/root/contour_tracking";
    let cmd = |c| TreeMsg::Command(Component::ContourTracking, c);
    let moving = || {
        sent.lock()
            .unwrap()
            .iter()
            .rev()
            .find_map(|m| match m {
                TreeMsg::Velocity(v) => Some(v.twist.linear),
                _ => None,
            })
            .unwrap_or(0.0)
    };
    tell(&sys, ct, sweep(360, f64::INFINITY, ms(0))).await;
    tell(&sys, ct, cmd(Command::Go(goal(1, 5.0, 0.0)))).await;
    tell(&sys, ct, pose_at(0.0, 0.0, ms(0))).await;
    until("it drives", || moving() > 0.0).await;
    tell(&sys, ct, cmd(Command::Suspend)).await;
    tell(&sys, ct, pose_at(0.1, 0.0, ms(50))).await;
    tokio::time::sleep(ms(50)).await;
    assert_eq!(moving(), 0.0, "suspended");
    // The goal was dropped on Suspend before: Resume did nothing.
    tell(&sys, ct, cmd(Command::Resume)).await;
    tell(&sys, ct, pose_at(0.1, 0.0, ms(100))).await;
    until("it drives on after Resume", || moving() > 0.0).await;
    tell(&sys, ct, pose_at(4.9, 0.0, ms(150))).await;
    until("the goal is reached", || {
        events_in(&events)
            .iter()
            .any(|e| matches!(e, ComponentEvent::GoalReached { goal: 1 }))
    })
    .await;
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_camera_frame_of_twenty_thousand_detections_does_not_hold_a_worker_for_seconds() {
    let grid = Arc::new(room(200));
    let (sys, _, sent) = one(ChildSpec::worker("auto_mapping", 64, move || {
        AutoMappingActor::new(
            AutoMappingConfig::default(),
            grid.clone(),
            Arc::new(prior()),
            None,
            None,
        )
    }))
    .await;
    let am = "/root/auto_mapping";
    let cmd = |c| TreeMsg::Command(Component::AutoMapping, c);
    tell(&sys, am, pose_at(1.0, 1.0, ms(0))).await;
    tell(&sys, am, cmd(Command::StartMapping)).await;
    let detection = |id: u32| interfaces::messages::ObjectDetection {
        id,
        label: "box".into(),
        range: 2.0,
        bearing: 0.1,
        relative_yaw: 0.0,
        variance: [4e-4, 1e-4, 4e-4],
    };
    let frame = |objects| {
        TreeMsg::Detections(Arc::new(interfaces::messages::Detections {
            stamp: ms(0),
            objects,
        }))
    };
    // Fill the filter to its landmark cap: every update then costs the
    // square of 3 × 256 rows.
    tell(&sys, am, frame((10..265).map(detection).collect())).await;
    let t0 = Instant::now();
    tell(
        &sys,
        am,
        frame((0..20_000).map(|k| detection(10 + k % 255)).collect()),
    )
    .await;
    tell(&sys, am, cmd(Command::FinishMapping)).await;
    until("the maps", || {
        sent.lock()
            .unwrap()
            .iter()
            .any(|m| matches!(m, TreeMsg::MapsUpdated(_)))
    })
    .await;
    // Every one of the 20 000 was an update before: tens of seconds on a
    // worker. Capped at 256 a frame, it is well under a second alone; the
    // bound leaves room for a loaded 2-core machine (2.6 s seen).
    let took = t0.elapsed();
    assert!(took < Duration::from_secs(8), "{took:?}");
    assert_eq!(restarts(&sys, am), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pose_estimate_that_is_not_finite_stops_auto_move_without_a_no_path() {
    let t = AutoMoveTree::start(Planner::Real, AutoMoveConfig::default()).await;
    let nan = TreeMsg::Pose(PoseEstimate {
        stamp: ms(0),
        pose: Pose2D::new(f64::NAN, 1.0, 0.0),
        covariance: Matrix3::identity(),
    });
    t.tell(nan.clone()).await;
    t.command(Command::Go(goal(1, 8.0, 8.0))).await;
    for k in 1..=3 {
        t.tell(nan.clone()).await;
        t.tell(TreeMsg::EndOfTick(ms(50 * k))).await;
    }
    until("three ticks", || t.ticks.done_with(ms(150))).await;
    // A plan from NaN came back "start off the map": a NoPath (t11) for a
    // bad estimate, before.
    assert!(
        events_in(&t.events)
            .iter()
            .all(|e| !matches!(e, ComponentEvent::NoPath { .. })),
        "{:?}",
        events_in(&t.events)
    );
    // A good estimate and it plans and drives.
    t.tell(pose_at(1.0, 1.0, ms(200))).await;
    t.tell(TreeMsg::EndOfTick(ms(200))).await;
    until("the tick after the good pose", || {
        t.ticks.done_with(ms(200))
    })
    .await;
    t.tell(pose_at(1.0, 1.0, ms(250))).await;
    t.tell(TreeMsg::EndOfTick(ms(250))).await;
    until("it drives", || {
        t.sent.lock().unwrap().iter().any(
            |m| matches!(m, TreeMsg::Velocity(v) if v.twist.linear > 0.0 || v.twist.angular != 0.0),
        )
    })
    .await;
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_handback_through_where_the_way_was_blocked_waits_until_the_lidar_sees_it_clear() {
    // The short way east is found blocked by a person at (3, 1); then
    // ContourTracking has the robot (Suspend). Asked whether the planner
    // has a path again, a path back through the person's spot is no
    // handback while the lidar still sees someone there, and one once it
    // sees the spot clear; a path clear of the spot is one at once.
    let config = AutoMoveConfig {
        on_blocked: components::auto_move::OnBlocked::AskRecoverer,
        replan_period_s: 0.05,
        ..AutoMoveConfig::default()
    };
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    let round = path(&[(1.0, 1.0), (1.0, 8.0), (8.0, 8.0), (8.0, 1.0)]);
    let t = AutoMoveTree::start(Planner::Silent, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 1.0))).await;
    let mut answered = 0;
    t.tick_answering(ms(50), &mut answered, &short).await;
    t.tell(obstacles(vec![(60, 20)])).await;
    t.tell(seeing_east(1.8, 12.0)).await;
    let mut at = 50;
    while !events_in(&t.events)
        .iter()
        .any(|e| matches!(e, ComponentEvent::PathBlocked { goal: 1 }))
    {
        at += 50;
        assert!(at < 2000, "the blocked way never reported");
        t.tick_answering(ms(at), &mut answered, &short).await;
    }
    t.command(Command::Suspend).await;
    // The Mapper has forgotten the person; the planner's path is the
    // short way again.
    t.tell(obstacles(Vec::new())).await;
    assert!(
        !handed_back(&t, &short, ms(at + 50), &mut answered).await,
        "handed back through the person still seen"
    );
    assert!(
        handed_back(&t, &round, ms(at + 100), &mut answered).await,
        "a path round the spot is a handback"
    );
    t.tell(seeing_east(f64::INFINITY, 12.0)).await;
    assert!(
        handed_back(&t, &short, ms(at + 150), &mut answered).await,
        "the spot seen clear: the short way is a handback"
    );
    t.sys.shutdown().await.unwrap();
}

/// Asks a suspended AutoMove `CheckPath`, its planner answering `answer`
/// at the tick `at`: whether it said `PathClear`.
async fn handed_back(
    t: &AutoMoveTree,
    answer: &interfaces::messages::Path,
    at: Duration,
    answered: &mut usize,
) -> bool {
    let clears = || {
        events_in(&t.events)
            .iter()
            .filter(|e| matches!(e, ComponentEvent::PathClear { goal: 1 }))
            .count()
    };
    let before = clears();
    t.command(Command::CheckPath).await;
    t.tick_answering(at, answered, answer).await;
    clears() > before
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_is_reported_a_step_at_a_time_and_only_nearer_the_goal_than_ever() {
    let t = AutoMoveTree::start(Planner::Silent, AutoMoveConfig::default()).await;
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 1.0))).await;
    let mut answered = 0;
    t.tick_answering(ms(50), &mut answered, &short).await;
    let progress = || {
        events_in(&t.events)
            .iter()
            .filter(|e| matches!(e, ComponentEvent::Progress { goal: 1 }))
            .count()
    };
    // 7 m from the goal at the start; each pose is one tick.
    let mut at = 50;
    let mut seen = Vec::new();
    for x in [1.5, 2.1, 1.2, 2.9, 3.2, 5.4] {
        at += 50;
        t.tell(pose_at(x, 1.0, ms(at))).await;
        t.tick_answering(ms(at), &mut answered, &short).await;
        seen.push(progress());
    }
    // 1.1 m nearer: one; back and forth inside what was reached: none;
    // 2.2 m: the second; 4.4 m: two more at once.
    assert_eq!(seen, [0, 1, 1, 1, 2, 4]);
    t.sys.shutdown().await.unwrap();
}

/// An AutoMove driving east from (1, 1) towards (8, 1) between two jambs
/// 0.48 m apart, 0.1–0.3 m ahead, where the controller finds no safe
/// command; `rounds` times told as `NoPath` and answered with a
/// `Replan` (the planner, silent, answered with the same path east), the
/// way free after the last; the Mapper's still obstacles at `seen`.
/// Returns the tree, the last tick's time, the requests answered, and
/// each replan request's `avoid`.
async fn blocked_between_jambs(
    rounds: usize,
    seen: Vec<(usize, usize)>,
) -> (AutoMoveTree, u64, usize, Vec<Vec<(f64, f64)>>) {
    let config = AutoMoveConfig {
        on_blocked: components::auto_move::OnBlocked::AskRecoverer,
        replan_period_s: 0.05,
        ..AutoMoveConfig::default()
    };
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    let t = AutoMoveTree::start(Planner::Silent, config).await;
    t.tell(pose_at(1.0, 1.0, ms(0))).await;
    t.command(Command::Go(goal(1, 8.0, 1.0))).await;
    let mut answered = 0;
    t.tick_answering(ms(50), &mut answered, &short).await;
    t.tell(obstacles(seen)).await;
    let jambs = jambs_ahead();
    t.tell(seeing(&jambs)).await;
    let mut at = 50;
    let mut asked_after = Vec::new();
    for round in 1..=rounds {
        let no_paths = || {
            events_in(&t.events)
                .iter()
                .filter(|e| matches!(e, ComponentEvent::NoPath { goal: 1 }))
                .count()
        };
        while no_paths() < round {
            at += 50;
            assert!(at < 5000, "no safe command never reported");
            t.tick_answering(ms(at), &mut answered, &short).await;
        }
        t.command(Command::Replan).await;
        if round == rounds {
            // Free ahead now: the last replan's path is driven.
            t.tell(seeing(&[])).await;
        }
        let before = requests(&t.sent).len();
        at += 50;
        t.tick_answering(ms(at), &mut answered, &short).await;
        let asked = requests(&t.sent);
        if asked.len() > before {
            asked_after.push(asked[before].avoid.clone());
        }
    }
    (t, at, answered, asked_after)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gap_the_robot_twice_found_no_safe_command_in_is_closed_to_the_next_plan() {
    // The first time may be a person stepping in: the replan is asked for
    // as it was. Led back to the same spot by that replan, the gap ahead
    // is kept closed to the next plans of this goal, and forgotten with
    // the goal (the lidar sees free floor there, so it is not "seen
    // clear" as a kept obstacle is).
    let (t, mut at, mut answered, asked_after) = blocked_between_jambs(2, Vec::new()).await;
    assert_eq!(asked_after.len(), 2, "{asked_after:?}");
    assert!(asked_after[0].is_empty(), "{:?}", asked_after[0]);
    assert_eq!(asked_after[1].len(), 1, "{:?}", asked_after[1]);
    let (x, y) = asked_after[1][0];
    assert!(
        (1.1..=1.8).contains(&x) && (y - 1.0).abs() < 0.1,
        "the gap ahead closed: {x} {y}"
    );
    t.command(Command::Go(goal(2, 1.0, 8.0))).await;
    at += 50;
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    t.tick_answering(ms(at), &mut answered, &short).await;
    let asked = requests(&t.sent);
    assert!(
        asked.last().is_some_and(|r| r.avoid.is_empty()),
        "kept past the goal"
    );
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gap_beside_something_only_the_mapper_has_seen_is_not_closed_to_the_planner() {
    // The same gap with a thing the maps do not show 0.4 m off it (a
    // person standing, as far as anyone knows, who may walk on): the
    // replans are asked for as before, nothing kept.
    let (t, _, _, asked_after) = blocked_between_jambs(2, vec![(26, 26)]).await;
    assert_eq!(asked_after.len(), 2, "{asked_after:?}");
    assert!(asked_after.iter().all(|a| a.is_empty()), "{asked_after:?}");
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_only_the_squeezes_close_is_asked_for_again_without_them() {
    // The squeeze is the controller's guess, not something seen: if the
    // planner finds no way through with it, the plan is asked for again
    // without it, and nothing is reported failed.
    let (t, mut at, mut answered, _) = blocked_between_jambs(2, Vec::new()).await;
    t.command(Command::Replan).await;
    at += 50;
    t.tell(TreeMsg::EndOfTick(ms(at))).await;
    let t0 = Instant::now();
    let asked = loop {
        tokio::time::sleep(ms(5)).await;
        let asked = requests(&t.sent);
        if asked.len() > answered {
            break asked;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the replan never asked for"
        );
    };
    assert_eq!(asked[answered].avoid.len(), 1, "{:?}", asked[answered]);
    t.tell(TreeMsg::PlanReply(Arc::new(PlanReply {
        id: asked[answered].id,
        result: Err(NoPath::Disconnected),
    })))
    .await;
    answered += 1;
    let t0 = Instant::now();
    let again = loop {
        tokio::time::sleep(ms(5)).await;
        let asked = requests(&t.sent);
        if asked.len() > answered {
            break asked[answered].clone();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "not asked for again: {:?}",
            events_in(&t.events)
        );
    };
    assert!(again.avoid.is_empty(), "{again:?}");
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    t.tell(TreeMsg::PlanReply(Arc::new(PlanReply {
        id: again.id,
        result: Ok(short.clone()),
    })))
    .await;
    answered += 1;
    at += 50;
    t.tick_answering(ms(at), &mut answered, &short).await;
    let events = events_in(&t.events);
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, ComponentEvent::ReplanFailed { .. })),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .filter(|e| matches!(e, ComponentEvent::PathFound { goal: 1 }))
            .count()
            >= 3,
        "{events:?}"
    );
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_a_handback_the_paths_that_failed_elsewhere_no_longer_count_as_stuck() {
    // Three times without a safe command at one spot: a replan there now
    // counts as none (the robot is stuck, t13). Handed back (Resume)
    // after another behaviour moved it, a replan is a path again.
    let (t, mut at, mut answered, _) = blocked_between_jambs(3, Vec::new()).await;
    let failed = || {
        events_in(&t.events)
            .iter()
            .filter(|e| matches!(e, ComponentEvent::ReplanFailed { goal: 1 }))
            .count()
    };
    assert_eq!(failed(), 1, "stuck after three: {:?}", events_in(&t.events));
    t.command(Command::Suspend).await;
    t.tell(seeing(&[])).await;
    t.tell(pose_at(1.0, 3.0, ms(at))).await;
    t.command(Command::Resume).await;
    let short = path(&[(1.0, 3.0), (8.0, 1.0)]);
    at += 50;
    t.tick_answering(ms(at), &mut answered, &short).await;
    t.command(Command::Replan).await;
    at += 50;
    t.tick_answering(ms(at), &mut answered, &short).await;
    assert_eq!(failed(), 1, "{:?}", events_in(&t.events));
    t.sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_on_a_detour_that_finds_no_safe_command_tells_the_recoverer_while_it_looks_for_the_short_way(
) {
    // On the detour north round a person at (3, 1), the lidar sees the
    // short way's blocked spot clear: a shorter way is asked for once a
    // replan period. The robot, facing north, finds no safe command
    // between two jambs: that is told to the recoverer (NoPath), not held
    // back for ever by the asks for the short way.
    let config = AutoMoveConfig {
        on_blocked: components::auto_move::OnBlocked::AskRecoverer,
        replan_patience_s: 0.2,
        replan_period_s: 0.2,
        ..AutoMoveConfig::default()
    };
    let short = path(&[(1.0, 1.0), (8.0, 1.0)]);
    let detour = path(&[(1.0, 1.0), (1.0, 8.0), (8.0, 8.0), (8.0, 1.0)]);
    // On simulated time, as in a run: the asks' clock is the ticks'.
    let t = AutoMoveTree::start_simulated(Planner::Silent, config).await;
    let (mut at, mut answered) = onto_the_detour(&t, &short, &detour).await;
    let seen = |what: fn(&ComponentEvent) -> bool| events_in(&t.events).iter().any(what);
    let jambs = jambs_ahead();
    let asked = answered;
    for _ in 0..40 {
        at += 50;
        t.tell(TreeMsg::Pose(PoseEstimate {
            stamp: ms(at),
            pose: Pose2D::new(1.0, 1.0, std::f64::consts::FRAC_PI_2),
            covariance: Matrix3::identity() * 1e-4,
        }))
        .await;
        t.tell(seeing(&jambs)).await;
        t.tick_answering(ms(at), &mut answered, &detour).await;
        if seen(|e| matches!(e, ComponentEvent::NoPath { goal: 1 })) {
            break;
        }
    }
    assert!(
        answered > asked,
        "the short way never asked for: no test of the clash"
    );
    assert!(
        seen(|e| matches!(e, ComponentEvent::NoPath { goal: 1 })),
        "no safe command never told"
    );
    t.sys.shutdown().await.unwrap();
}

/// Two door jambs 0.48 m apart, 0.1–0.3 m ahead (robot frame): a gap the
/// controller finds no safe command in.
fn jambs_ahead() -> Vec<(f64, f64)> {
    (0..10)
        .flat_map(|i| {
            let x = 0.11 + 0.02 * f64::from(i);
            [(x, 0.24), (x, -0.24)]
        })
        .collect()
}

/// A full turn of beams seeing only `points` (robot frame), each as the
/// beam nearest its bearing.
fn seeing(points: &[(f64, f64)]) -> TreeMsg {
    let n = 360;
    let inc = std::f64::consts::TAU / n as f64;
    let mut ranges = vec![f64::INFINITY; n];
    for &(x, y) in points {
        let k = ((y.atan2(x) + std::f64::consts::PI) / inc).round() as usize % n;
        ranges[k] = ranges[k].min(x.hypot(y));
    }
    TreeMsg::Scan(Arc::new(LaserScan {
        stamp: Duration::ZERO,
        angle_min: -std::f64::consts::PI,
        angle_increment: inc,
        range_min: 0.05,
        range_max: 12.0,
        ranges,
    }))
}

/// A full turn of beams from (1, 1) reaching `range_max`, seeing a return
/// at `east` due east.
fn seeing_east(east: f64, range_max: f64) -> TreeMsg {
    let n = 360;
    let mut ranges = vec![f64::INFINITY; n];
    for r in &mut ranges[175..=185] {
        *r = east;
    }
    TreeMsg::Scan(Arc::new(LaserScan {
        stamp: Duration::ZERO,
        angle_min: -std::f64::consts::PI,
        angle_increment: std::f64::consts::TAU / n as f64,
        range_min: 0.05,
        range_max,
        ranges,
    }))
}

/// The Mapper's still obstacles at `cells`, no people.
fn obstacles(cells: Vec<(usize, usize)>) -> TreeMsg {
    TreeMsg::Obstacles(Arc::new(interfaces::tree::DynamicObstacles {
        stamp: Duration::ZERO,
        cells,
        people: Vec::new(),
    }))
}
