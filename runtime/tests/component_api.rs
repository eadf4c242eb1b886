//! What the navigation components need from the runtime: timers on the
//! clock, request and reply inside the tree, supervisors that act through a
//! control actor, routers built by child name, and restart intensity on
//! simulated time.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use runtime::{
    Actor, AskError, ChildSpec, Clock, Context, Failure, Flow, Message, Reply, Route, RouteFrom,
    SupervisorSpec, System, SystemError, TellError, Timer,
};

#[derive(Debug)]
enum Msg {
    /// A control-loop tick.
    Tick,
    /// A one-shot timer's message.
    Timeout(u32),
    /// Arm a one-shot timer of this many ms, carrying this id.
    Arm(u64, u32),
    /// Cancel the armed timer.
    Disarm,
    /// AutoMove asks the planner for a path to `goal`.
    PlanRequest(u32, Reply<Vec<u32>>),
    /// Start navigating to `goal`.
    Go(u32),
    /// An event for the supervisor's control actor.
    Event(&'static str),
    /// A command from a control actor to a child.
    Command(&'static str),
    /// Crash.
    Fail,
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Tick => "Tick",
            Msg::Timeout(_) => "Timeout",
            Msg::Arm(..) => "Arm",
            Msg::Disarm => "Disarm",
            Msg::PlanRequest(..) => "PlanRequest",
            Msg::Go(_) => "Go",
            Msg::Event(_) => "Event",
            Msg::Command(_) => "Command",
            Msg::Fail => "Fail",
        }
    }
}

#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<String>>>);

impl Log {
    fn push(&self, s: impl Into<String>) {
        self.0.lock().unwrap().push(s.into());
    }
    fn entries(&self) -> Vec<String> {
        self.0.lock().unwrap().clone()
    }
    fn count(&self, e: &str) -> usize {
        self.entries().iter().filter(|x| *x == e).count()
    }
    async fn wait_for(&self, e: &str, n: usize) {
        let until = Instant::now() + Duration::from_secs(5);
        while self.count(e) < n {
            assert!(
                Instant::now() < until,
                "no {n}× `{e}`: {:?}",
                self.entries()
            );
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }
}

/// Yields until `f` holds (wall time, at most 5 s): lockstep wake-ups reach
/// their tasks asynchronously.
async fn settle(mut f: impl FnMut() -> bool) {
    let until = Instant::now() + Duration::from_secs(5);
    while !f() {
        assert!(Instant::now() < until, "condition never held");
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
}

// ---- Timers -------------------------------------------------------------

/// A 20 Hz control loop with a one-shot timeout it can arm and cancel.
struct Controller {
    log: Log,
    armed: Option<Timer>,
}

impl Actor for Controller {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        ctx.interval(Duration::from_millis(50), || Msg::Tick)?;
        Ok(())
    }
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Tick => self.log.push(format!("tick {}", ctx.now().as_millis())),
            Msg::Arm(ms, id) => {
                self.armed = Some(ctx.send_after(Duration::from_millis(ms), Msg::Timeout(id)));
            }
            Msg::Disarm => {
                if let Some(t) = self.armed.take() {
                    t.cancel();
                }
            }
            Msg::Timeout(id) => self
                .log
                .push(format!("timeout {id} at {}", ctx.now().as_millis())),
            Msg::Fail => return Err(Failure::new("asked to fail")),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

async fn controller(clock: Clock, log: &Log) -> System<Msg> {
    let l = log.clone();
    let spec = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .child(ChildSpec::worker("controller", 8, move || Controller {
            log: l.clone(),
            armed: None,
        }));
    System::start(spec, clock).await.unwrap()
}

fn ticks(log: &Log) -> Vec<String> {
    log.entries()
        .into_iter()
        .filter(|e| e.starts_with("tick"))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interval_ticks_follow_lockstep_time_at_twenty_hertz() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = controller(clock, &log).await;
    // Wall time passes; simulated time does not: no tick.
    tokio::time::sleep(Duration::from_millis(30)).await;
    assert!(ticks(&log).is_empty());
    for k in 1..=20u64 {
        driver.advance_to(Duration::from_millis(50 * k));
        settle(|| ticks(&log).len() == k as usize).await;
    }
    let expected: Vec<String> = (1..=20).map(|k| format!("tick {}", 50 * k)).collect();
    assert_eq!(ticks(&log), expected);
    // A jump over many periods gives one tick, not a burst of stale ones.
    driver.advance_to(Duration::from_millis(5_000));
    settle(|| ticks(&log).len() == 21).await;
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(ticks(&log).len(), 21);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn send_after_fires_on_the_clock_and_a_cancelled_one_never_does() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = controller(clock, &log).await;
    let c = sys.addr("/root/controller").unwrap();
    c.tell(Msg::Arm(120, 1)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    driver.advance_to(Duration::from_millis(119));
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(log.count("timeout 1 at 119"), 0);
    driver.advance_to(Duration::from_millis(130));
    log.wait_for("timeout 1 at 130", 1).await;
    c.tell(Msg::Arm(100, 2)).await.unwrap();
    c.tell(Msg::Disarm).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    driver.advance_to(Duration::from_millis(1_000));
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(
        !log.entries().iter().any(|e| e.starts_with("timeout 2")),
        "{:?}",
        log.entries()
    );
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn timers_end_with_the_instance_that_started_them() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = controller(clock, &log).await;
    let c = sys.addr("/root/controller").unwrap();
    c.tell(Msg::Arm(500, 9)).await.unwrap();
    c.tell(Msg::Fail).await.unwrap();
    settle(|| c.stats().restarts() == 1).await;
    tokio::time::sleep(Duration::from_millis(20)).await;
    // The restarted instance armed its own interval; the old one's interval
    // and one-shot are gone, so each tick comes once.
    driver.advance_to(Duration::from_millis(600));
    settle(|| !ticks(&log).is_empty()).await;
    tokio::time::sleep(Duration::from_millis(30)).await;
    assert_eq!(ticks(&log), ["tick 600"], "{:?}", log.entries());
    assert!(!log.entries().iter().any(|e| e.starts_with("timeout 9")));
    sys.shutdown().await.unwrap();
}

// ---- Request and reply inside the tree ----------------------------------

struct Planner;

impl Actor for Planner {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::PlanRequest(goal, reply) = msg {
            // Goal 13 is unreachable: the planner never answers it.
            if goal != 13 {
                reply.send((0..=goal).collect());
            } else {
                std::mem::forget(reply);
            }
        }
        Ok(Flow::Continue)
    }
}

struct AutoMove {
    log: Log,
}

impl Actor for AutoMove {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Go(goal) = msg {
            match ctx
                .ask(|r| Msg::PlanRequest(goal, r), Duration::from_secs(1))
                .await
            {
                Ok(path) => self.log.push(format!("path {path:?}")),
                Err(AskError::Timeout { path, .. }) => {
                    self.log.push(format!("no answer from {path}"))
                }
                Err(e) => self.log.push(format!("ask failed: {e}")),
            }
        }
        Ok(Flow::Continue)
    }
}

fn mobile(log: &Log) -> SupervisorSpec<Msg> {
    let l = log.clone();
    SupervisorSpec::new("mobile")
        .child(ChildSpec::worker("path_planner", 8, || Planner))
        .child(ChildSpec::worker("auto_move", 8, move || AutoMove {
            log: l.clone(),
        }))
        .routes(|names| {
            let planner = names.child("path_planner")?;
            Ok(move |m: &Msg, _from: RouteFrom| match m {
                Msg::PlanRequest(..) => planner,
                _ => Route::Drop,
            })
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ask_inside_the_tree_returns_the_typed_reply_or_times_out_on_the_clock() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let root = SupervisorSpec::new("root").child(ChildSpec::supervisor(mobile(&log)));
    let sys = System::start(root, clock).await.unwrap();
    let am = sys.addr("/root/mobile/auto_move").unwrap();
    am.tell(Msg::Go(3)).await.unwrap();
    log.wait_for("path [0, 1, 2, 3]", 1).await;
    am.tell(Msg::Go(13)).await.unwrap();
    // The timeout is simulated time: nothing until the clock moves.
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(log.entries().len(), 1);
    driver.advance_to(Duration::from_secs(2));
    log.wait_for("no answer from /root/mobile/path_planner", 1)
        .await;
    sys.shutdown().await.unwrap();
}

// ---- A supervisor that acts ---------------------------------------------

/// Gathers its children's events and commands them; passes some up.
struct MobileControl {
    log: Log,
}

impl Actor for MobileControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Event("no_path") => {
                self.log.push("mobile: no_path");
                // An error-related event: up to the recovery supervisor.
                ctx.emit(Msg::Event("no_path"))
                    .await
                    .map_err(Failure::new)?;
            }
            Msg::Event(e) => self.log.push(format!("mobile: {e}")),
            Msg::Command(c) => {
                self.log.push(format!("mobile: carrying out {c}"));
                ctx.send(Msg::Command(c)).await.map_err(Failure::new)?;
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// The root's control actor, standing in for the error recovery supervisor.
struct RootControl {
    log: Log,
}

impl Actor for RootControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Event(e) = msg {
            self.log.push(format!("root: {e}"));
            if e == "no_path" {
                ctx.send(Msg::Command("suspend"))
                    .await
                    .map_err(Failure::new)?;
            }
        }
        Ok(Flow::Continue)
    }
}

/// A component that reports events and obeys commands.
struct Component {
    name: &'static str,
    log: Log,
}

impl Actor for Component {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Event(e) => ctx.emit(Msg::Event(e)).await.map_err(Failure::new)?,
            Msg::Command(c) => self.log.push(format!("{}: {c}", self.name)),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

fn acting_tree(log: &Log) -> SupervisorSpec<Msg> {
    let (l1, l2, l3, l4) = (log.clone(), log.clone(), log.clone(), log.clone());
    let mobile = SupervisorSpec::new("mobile")
        .control(8, move || MobileControl { log: l1.clone() })
        .child(ChildSpec::worker("auto_move", 8, move || Component {
            name: "auto_move",
            log: l2.clone(),
        }))
        .routes(|names| {
            let auto_move = names.child("auto_move")?;
            Ok(move |m: &Msg, from: RouteFrom| match (m, from) {
                // Commands from above go to the control actor, which decides.
                (Msg::Command(_), RouteFrom::Parent) => Route::Control,
                (Msg::Command(_), RouteFrom::Control) => auto_move,
                _ => Route::Drop,
            })
        });
    // `vision` has no control actor: its children's events pass through it.
    let vision =
        SupervisorSpec::new("vision").child(ChildSpec::worker("recognizer", 8, move || {
            Component {
                name: "recognizer",
                log: l3.clone(),
            }
        }));
    SupervisorSpec::new("root")
        .control(8, move || RootControl { log: l4.clone() })
        .child(ChildSpec::supervisor(vision))
        .child(ChildSpec::supervisor(mobile))
        .routes(|names| {
            let mobile = names.child("mobile")?;
            Ok(move |m: &Msg, from: RouteFrom| match (m, from) {
                (Msg::Command(_), RouteFrom::Control) => mobile,
                _ => Route::Drop,
            })
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_control_actor_gathers_events_and_carries_out_commands() {
    let log = Log::default();
    let sys = System::start(acting_tree(&log), Clock::realtime())
        .await
        .unwrap();
    // AutoMove reports "no path": its supervisor hears it and passes it up;
    // the root decides to suspend; mobile's control actor carries that out.
    sys.addr("/root/mobile/auto_move")
        .unwrap()
        .tell(Msg::Event("no_path"))
        .await
        .unwrap();
    let want = [
        "mobile: no_path",
        "root: no_path",
        "mobile: carrying out suspend",
        "auto_move: suspend",
    ];
    for w in want {
        log.wait_for(w, 1).await;
    }
    assert_eq!(log.entries(), want);
    // A supervisor's own address reaches its control actor.
    sys.addr("/root/mobile")
        .unwrap()
        .tell(Msg::Event("goal_reached"))
        .await
        .unwrap();
    log.wait_for("mobile: goal_reached", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_event_passes_through_a_supervisor_without_a_control_actor() {
    let log = Log::default();
    let sys = System::start(acting_tree(&log), Clock::realtime())
        .await
        .unwrap();
    sys.addr("/root/vision/recognizer")
        .unwrap()
        .tell(Msg::Event("object_moved"))
        .await
        .unwrap();
    log.wait_for("root: object_moved", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_event_with_no_control_actor_above_is_a_dead_letter() {
    let log = Log::default();
    let l = log.clone();
    let spec = SupervisorSpec::new("root").child(ChildSpec::worker("c", 4, move || Component {
        name: "c",
        log: l.clone(),
    }));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let c = sys.addr("/root/c").unwrap();
    c.tell(Msg::Event("lost")).await.unwrap();
    settle(|| !sys.dead_letters().is_empty()).await;
    let dead = sys.dead_letters();
    assert!(dead[0].reason.contains("no control actor"), "{dead:?}");
    sys.shutdown().await.unwrap();
}

/// A control actor that crashes on `Fail` and counts its starts.
struct FragileControl {
    log: Log,
}

impl Actor for FragileControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push("control started");
        Ok(())
    }
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Fail => Err(Failure::new("control bug")),
            Msg::Event(e) => {
                self.log.push(format!("control: {e}"));
                Ok(Flow::Continue)
            }
            _ => Ok(Flow::Continue),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_control_actor_is_restarted_alone() {
    let log = Log::default();
    let (l1, l2) = (log.clone(), log.clone());
    let spec = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .control(4, move || FragileControl { log: l1.clone() })
        .child(ChildSpec::worker("auto_move", 4, move || Component {
            name: "auto_move",
            log: l2.clone(),
        }));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let control = sys.addr("/root").unwrap();
    let auto_move = sys.addr("/root/auto_move").unwrap();
    control.tell(Msg::Fail).await.unwrap();
    log.wait_for("control started", 2).await;
    assert_eq!(control.stats().restarts(), 1);
    assert_eq!(auto_move.stats().restarts(), 0);
    // The children's events reach the new instance.
    auto_move.tell(Msg::Event("alive")).await.unwrap();
    log.wait_for("control: alive", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn a_router_naming_an_unknown_child_fails_the_start() {
    let log = Log::default();
    let spec =
        SupervisorSpec::new("root").child(ChildSpec::supervisor(mobile(&log).routes(|names| {
            let planner = names.child("path_planer")?;
            Ok(move |_: &Msg, _| planner)
        })));
    let err = System::start(spec, Clock::realtime())
        .await
        .err()
        .expect("refused");
    let SystemError::InvalidSpec(why) = &err else {
        panic!("{err:?}");
    };
    assert!(
        why.contains("the router of /root/mobile names `path_planer`"),
        "{why}"
    );
    assert!(why.contains("path_planner, auto_move"), "{why}");
}

// ---- Restart intensity on simulated time --------------------------------

struct CrashesOnTick;

impl Actor for CrashesOnTick {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Tick => Err(Failure::new("crash loop")),
            _ => Ok(Flow::Continue),
        }
    }
}

/// Crashes the child once per simulated `step`, `crashes` times or until the
/// root gives up; returns whether it gave up.
async fn crash_loop(step: Duration, crashes: u32) -> bool {
    let (clock, driver) = Clock::lockstep();
    let spec = SupervisorSpec::new("root")
        .intensity(3, Duration::from_secs(10))
        .child(ChildSpec::worker("looping", 4, || CrashesOnTick));
    let sys = System::start(spec, clock).await.unwrap();
    let a = sys.addr("/root/looping").unwrap();
    for k in 1..=crashes {
        driver.advance_to(step * k);
        if a.tell(Msg::Tick).await.is_err() {
            break;
        }
        let until = Instant::now() + Duration::from_secs(5);
        while a.stats().restarts() < u64::from(k) && Instant::now() < until {
            // A closed mailbox: the root gave up and the tree is gone.
            if matches!(a.try_tell(Msg::Disarm), Err(TellError::Closed { .. })) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }
    match tokio::time::timeout(Duration::from_millis(500), sys.wait()).await {
        Ok(Err(SystemError::RootGaveUp(_))) => true,
        Ok(other) => panic!("{other:?}"),
        Err(_) => false,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_loop_escalates_when_simulated_time_runs_fast() {
    // Four crashes one simulated second apart: four restarts within 10 s
    // exceed 3, however little wall time passes.
    assert!(crash_loop(Duration::from_secs(1), 4).await);
    // Twenty crashes 5 s apart: never more than 2 within any 10 s.
    assert!(!crash_loop(Duration::from_secs(5), 20).await);
}
