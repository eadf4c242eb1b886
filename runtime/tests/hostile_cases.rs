//! Hostile cases from an adversarial review of the failure paths: restarts
//! that never succeed, asks that could never be answered, instances left
//! behind while blocking their thread, start and stop hooks that send,
//! timers at the end of time, specs that tokio cannot build. Each test is
//! named for the behaviour it pins down; each failed (or hung, under a
//! timeout) before the fix it came with.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{Log, Msg, Probe};
use runtime::{
    Actor, AskError, ChildSpec, Clock, Context, Failure, Flow, Route, SupervisorSpec, System,
    SystemError,
};

fn probe(name: &'static str, log: &Log) -> ChildSpec<Msg> {
    ChildSpec::worker(name, 16, Probe::spec(name, log))
}

/// Routes `Msg::To(name, _)` to the child called `name`, and every `Ask`
/// to the child called `ask_target`.
fn routed(
    spec: SupervisorSpec<Msg>,
    names: &'static [&'static str],
    ask_target: &'static str,
) -> SupervisorSpec<Msg> {
    spec.routes(move |children| {
        let table = names
            .iter()
            .map(|n| Ok((*n, children.child(n)?)))
            .collect::<Result<Vec<_>, runtime::SpecError>>()?;
        let ask = children.child(ask_target)?;
        Ok(move |m: &Msg, _from| match m {
            Msg::To(to, _) => table
                .iter()
                .find(|(n, _)| n == to)
                .map_or(Route::Drop, |(_, r)| *r),
            Msg::Ask(..) => ask,
            _ => Route::Drop,
        })
    })
}

// ---------------------------------------------------------------------------
// A. A supervisor busy with restart rounds never sees its stop request.
// ---------------------------------------------------------------------------

/// Starts fine the first time; every later start fails after `delay` (a
/// driver whose reconnect attempt times out). Fails on any message.
struct Reconnecting {
    starts: Arc<Mutex<u32>>,
    delay: Duration,
    log: Log,
}

impl Actor for Reconnecting {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        let n = {
            let mut n = self.starts.lock().unwrap();
            *n += 1;
            *n
        };
        self.log.push(format!("start attempt {n}"));
        if n == 1 {
            return Ok(());
        }
        tokio::time::sleep(self.delay).await;
        Err(Failure::new("device did not answer"))
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Err(Failure::new("lost the device"))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_is_not_starved_by_a_child_that_keeps_failing_to_restart() {
    let log = Log::default();
    let (starts, l) = (Arc::new(Mutex::new(0)), log.clone());
    let s = Arc::clone(&starts);
    // 10 restarts in 1 s; each attempt takes 150 ms, so the intensity is
    // never exceeded: the driver retries for as long as the robot runs.
    let spec = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(1))
        .child(probe("planner", &log))
        .child(ChildSpec::worker("driver", 4, move || Reconnecting {
            starts: Arc::clone(&s),
            delay: Duration::from_millis(150),
            log: l.clone(),
        }));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    sys.addr("/root/driver")
        .unwrap()
        .tell(Msg::Ping(0))
        .await
        .unwrap();
    log.wait_for("start attempt 3", 1).await;
    let t0 = Instant::now();
    let stopped = tokio::time::timeout(Duration::from_secs(3), sys.shutdown()).await;
    let attempts_after = *starts.lock().unwrap();
    assert!(
        stopped.is_ok(),
        "shutdown did not return within 3 s; the supervisor kept restarting \
         the driver ({attempts_after} start attempts so far)"
    );
    assert!(t0.elapsed() < Duration::from_secs(1));
    assert_eq!(log.count("stop planner"), 1, "{:?}", log.entries());
}

// ---------------------------------------------------------------------------
// B. Asks that wait their whole timeout (or for ever) when they could end.
// ---------------------------------------------------------------------------

/// In `started`, asks the younger sibling `young` (not started yet).
struct AsksInStarted {
    log: Log,
}

impl Actor for AsksInStarted {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        let r = ctx
            .ask(|r| Msg::Ask(21, r), Duration::from_secs(3600))
            .await;
        self.log.push(format!("asked: {r:?}"));
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_hook_asking_a_sibling_not_started_yet_does_not_hold_up_the_boot() {
    let log = Log::default();
    let l = log.clone();
    let spec = routed(
        SupervisorSpec::new("root")
            .child(ChildSpec::worker("early", 4, move || AsksInStarted {
                log: l.clone(),
            }))
            .child(probe("young", &log)),
        &["early", "young"],
        "young",
    );
    let t0 = Instant::now();
    let started = tokio::time::timeout(
        Duration::from_secs(10),
        System::start(spec, Clock::realtime()),
    )
    .await
    .expect("System::start returns");
    let took = t0.elapsed();
    // The reply can never come before `early` has started: the ask should
    // fail at once (as a send to a not-started sibling with a full mailbox
    // does), not hold the boot until the start timeout kills the child.
    assert!(
        took < Duration::from_secs(1),
        "boot took {took:?}, ended with {:?}",
        started.as_ref().err()
    );
    let sys = started.expect("the boot succeeds");
    sys.shutdown().await.unwrap();
}

/// Routes its `Ask` through the router, which sends it back to itself.
struct AsksItself {
    log: Log,
}

impl Actor for AsksItself {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Ping(n) => {
                let t0 = Instant::now();
                let r = ctx.ask(|r| Msg::Ask(n, r), Duration::from_secs(2)).await;
                self.log
                    .push(format!("asked in {:?}: {r:?}", t0.elapsed().as_millis()));
            }
            Msg::Ask(n, r) => r.send(n),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_ask_routed_back_to_the_asker_fails_at_once() {
    // OTP's gen_server:call to self exits at once with `calling_self`; here
    // the ask waits out its whole timeout (for ever on a frozen lockstep
    // clock), and meanwhile the actor cannot be stopped.
    let log = Log::default();
    let l = log.clone();
    let spec = routed(
        SupervisorSpec::new("root").child(ChildSpec::worker("me", 4, move || AsksItself {
            log: l.clone(),
        })),
        &["me"],
        "me",
    );
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    sys.addr("/root/me")
        .unwrap()
        .tell(Msg::Ping(1))
        .await
        .unwrap();
    let until = Instant::now() + Duration::from_secs(4);
    while log.entries().is_empty() && Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let e = log.entries();
    assert_eq!(e.len(), 1, "{e:?}");
    let ms: u64 = e[0]
        .strip_prefix("asked in ")
        .and_then(|s| s.split(':').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(ms < 200, "the self-ask took {ms} ms: {e:?}");
    assert!(!e[0].contains("Timeout"), "{e:?}");
    sys.shutdown().await.unwrap();
}

/// Answers asks; a `Ping` keeps its handler busy (async) for 300 ms.
struct BusyAnswerer;

impl Actor for BusyAnswerer {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Ping(_) => tokio::time::sleep(Duration::from_millis(300)).await,
            Msg::Ask(n, r) => r.send(n * 2),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// On `Ping`, asks the sibling `b` and waits for the answer.
struct Asker {
    log: Log,
}

impl Actor for Asker {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Ping(n) = msg {
            let r = ctx.ask(|r| Msg::Ask(n, r), Duration::from_secs(3600)).await;
            self.log.push(format!("asker got {r:?}"));
        }
        Ok(Flow::Continue)
    }
    async fn stopping(&mut self, _ctx: &mut Context<Msg>) {
        self.log.push("stop asker");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_actor_waiting_for_a_reply_at_shutdown_still_runs_stopping() {
    // The older `asker` waits for a reply from the younger `b`; `b` is
    // stopped first (reverse order) with the request still queued. Nothing
    // ends the ask: not `asker`'s stop request (as it does for a waiting
    // send), not `b` stopping for good. `asker` is aborted at its shutdown
    // timeout, its `stopping` (stop the motors) never runs.
    let log = Log::default();
    let l = log.clone();
    let spec = routed(
        SupervisorSpec::new("root")
            .child(ChildSpec::worker("asker", 4, move || Asker {
                log: l.clone(),
            }))
            .child(ChildSpec::worker("b", 4, || BusyAnswerer)),
        &["asker", "b"],
        "b",
    );
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    sys.addr("/root/b")
        .unwrap()
        .tell(Msg::Ping(0))
        .await
        .unwrap();
    sys.addr("/root/asker")
        .unwrap()
        .tell(Msg::Ping(1))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let t0 = Instant::now();
    sys.shutdown().await.unwrap();
    let took = t0.elapsed();
    assert_eq!(log.count("stop asker"), 1, "{:?}", log.entries());
    assert!(took < Duration::from_secs(2), "shutdown took {took:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_queued_for_a_child_abandoned_at_shutdown_is_dropped_not_left_waiting() {
    // `blocker` blocks its thread past its shutdown timeout and is
    // abandoned while holding its receiver. Closing at shutdown cannot
    // drain it, and when the thread returns the queue goes back into the
    // mailbox with the request inside: the asker (a simulator holding an
    // Addr, say) waits for ever on a lockstep clock.
    let log = Log::default();
    let (clock, _driver) = Clock::lockstep();
    let spec = SupervisorSpec::new("root").child(
        ChildSpec::worker("blocker", 4, Probe::spec("blocker", &log))
            .shutdown(Duration::from_millis(50)),
    );
    let sys = System::start(spec, clock).await.unwrap();
    let blocker = sys.addr("/root/blocker").unwrap();
    blocker
        .tell(Msg::Stall(Duration::from_millis(400)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let asking = tokio::spawn({
        let b = blocker.clone();
        async move { b.ask(|r| Msg::Ask(1, r), Duration::from_secs(3600)).await }
    });
    blocker.tell(Msg::Ping(7)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    sys.shutdown().await.unwrap();
    let asked = tokio::time::timeout(Duration::from_secs(2), asking).await;
    let dead = {
        // Give the abandoned thread time to return.
        tokio::time::sleep(Duration::from_millis(500)).await;
        blocker.try_tell(Msg::Ping(8)).ok();
        log.entries()
    };
    let asked =
        asked.unwrap_or_else(|_| panic!("the ask never ended after shutdown (log: {dead:?})"));
    assert!(
        matches!(
            asked,
            Ok(Err(AskError::Dropped { .. } | AskError::Closed { .. }))
        ),
        "{asked:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn messages_queued_for_an_abandoned_child_of_a_subtree_given_up_on_become_dead_letters() {
    // A temporary subtree gives up; its `blocker` child is blocking its
    // thread and is abandoned while holding its receiver. The parent closes
    // the subtree's mailboxes, but the queue of `blocker` is not there to
    // drain: the two Pings queued before are neither handled nor dead
    // letters, and an ask queued with them waits for ever.
    let log = Log::default();
    let sub = SupervisorSpec::new("sub")
        .intensity(0, Duration::from_secs(60))
        .child(
            ChildSpec::worker("blocker", 8, Probe::spec("blocker", &log))
                .shutdown(Duration::from_millis(50)),
        )
        .child(probe("x", &log));
    let spec = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .child(ChildSpec::supervisor(sub).restart(runtime::Restart::Temporary))
        .child(probe("other", &log));
    let (clock, _driver) = Clock::lockstep();
    let sys = System::start(spec, clock).await.unwrap();
    let blocker = sys.addr("/root/sub/blocker").unwrap();
    blocker
        .tell(Msg::Stall(Duration::from_millis(300)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    blocker.tell(Msg::Ping(1)).await.unwrap();
    blocker.tell(Msg::Ping(2)).await.unwrap();
    let asking = tokio::spawn({
        let b = blocker.clone();
        async move { b.ask(|r| Msg::Ask(1, r), Duration::from_secs(3600)).await }
    });
    tokio::time::sleep(Duration::from_millis(20)).await;
    sys.addr("/root/sub/x")
        .unwrap()
        .tell(Msg::Fail)
        .await
        .unwrap();
    // The subtree is given up on; the blocked thread returns at 300 ms.
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert!(matches!(
        blocker.try_tell(Msg::Ping(3)),
        Err(runtime::TellError::Closed { .. })
    ));
    let dead: Vec<_> = sys
        .dead_letters()
        .into_iter()
        .filter(|d| d.path == "/root/sub/blocker")
        .map(|d| d.kind)
        .collect();
    let asked = tokio::time::timeout(Duration::from_millis(500), asking).await;
    assert!(
        asked.is_ok(),
        "the ask queued for the abandoned child never ended; dead letters there: {dead:?}"
    );
    assert!(
        dead.iter().filter(|k| **k == "Ping").count() >= 3,
        "Ping 1 and 2 were accepted, never handled, never dead-lettered: {dead:?}; log {:?}",
        log.entries()
    );
    sys.shutdown().await.unwrap();
}

// ---------------------------------------------------------------------------
// C. A start hook waiting for room in a sibling that fails meanwhile.
// ---------------------------------------------------------------------------

/// `Ping` keeps it busy 200 ms (async) and then fails it.
struct SlowThenFails {
    log: Log,
}

impl Actor for SlowThenFails {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push("start consumer");
        Ok(())
    }
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Fail => {
                tokio::time::sleep(Duration::from_millis(200)).await;
                Err(Failure::new("consumer crashed"))
            }
            _ => Ok(Flow::Continue),
        }
    }
}

/// In `started`, sends one message to `consumer`.
struct Announces {
    log: Log,
}

impl Actor for Announces {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        let r = ctx.send(Msg::To("consumer", 0)).await;
        self.log.push(format!("announced: {}", r.is_ok()));
        Ok(())
    }
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Fail => Err(Failure::new("producer crashed")),
            _ => Ok(Flow::Continue),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_hook_waiting_on_a_sibling_that_fails_meanwhile_does_not_deadlock_the_restart() {
    // `producer` restarts; its `started` waits for room in `consumer`'s full
    // mailbox. `consumer` then crashes: nobody will empty that mailbox until
    // the supervisor restarts it, and the supervisor is waiting for
    // `producer` to start. The send keeps waiting (the idle check is made
    // once, before the wait), so the restart hangs for the whole start
    // timeout, then `producer` is killed and counted as a failure.
    let log = Log::default();
    let (l1, l2) = (log.clone(), log.clone());
    let spec = routed(
        SupervisorSpec::new("root")
            .intensity(10, Duration::from_secs(60))
            .child(ChildSpec::worker("consumer", 1, move || SlowThenFails {
                log: l1.clone(),
            }))
            .child(ChildSpec::worker("producer", 4, move || Announces {
                log: l2.clone(),
            })),
        &["consumer", "producer"],
        "consumer",
    );
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    log.wait_for("announced: true", 1).await;
    // Empty the boot message, then keep the consumer busy with a full queue.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let consumer = sys.addr("/root/consumer").unwrap();
    consumer.tell(Msg::Fail).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    consumer.tell(Msg::Ping(1)).await.unwrap();
    let t0 = Instant::now();
    sys.addr("/root/producer")
        .unwrap()
        .tell(Msg::Fail)
        .await
        .unwrap();
    log.wait_for("start consumer", 2).await;
    let took = t0.elapsed();
    assert!(
        took < Duration::from_secs(2),
        "the consumer was restarted only after {took:?}: {:?}",
        log.entries()
    );
    assert_eq!(
        sys.addr("/root/producer").unwrap().stats().restarts(),
        1,
        "{:?}",
        log.entries()
    );
    sys.shutdown().await.unwrap();
}

// ---------------------------------------------------------------------------
// D. Timers on the lockstep clock.
// ---------------------------------------------------------------------------

/// On `Ping`, arms a 100 ms one-shot, tells the simulator, then computes
/// for 50 ms of wall time (a planner step) before returning.
struct ArmsThenComputes {
    log: Log,
    armed: std::sync::mpsc::Sender<()>,
}

impl Actor for ArmsThenComputes {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Ping(_) => {
                self.log.push(format!("armed at {}", ctx.now().as_millis()));
                ctx.send_after(Duration::from_millis(100), Msg::Exit);
                let _ = self.armed.send(());
                // Stands for computing the reply for this tick.
                std::thread::sleep(Duration::from_millis(50));
            }
            Msg::Exit => self
                .log
                .push(format!("timer fired at {}", ctx.now().as_millis())),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

#[test]
fn send_after_counts_its_delay_from_when_it_is_armed() {
    // A deterministic lockstep run: current-thread runtime, simulator on its
    // own thread. The actor arms a 100 ms timer at t = 0 and tells the
    // simulator; the simulator moves to t = 60 while the handler is still
    // computing. The timer task has not been polled yet, so it reads the
    // clock only then and sets its deadline to 160 instead of 100.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let (armed_tx, armed_rx) = std::sync::mpsc::channel();
    let (l, tx) = (log.clone(), Mutex::new(armed_tx));
    let spec =
        SupervisorSpec::new("root").child(ChildSpec::worker("ctl", 8, move || ArmsThenComputes {
            log: l.clone(),
            armed: tx.lock().unwrap().clone(),
        }));
    let sim = {
        let driver = driver.clone();
        std::thread::spawn(move || {
            armed_rx.recv().unwrap();
            driver.advance_to(Duration::from_millis(60));
        })
    };
    rt.block_on(async {
        let sys = System::start(spec, clock).await.unwrap();
        sys.addr("/root/ctl")
            .unwrap()
            .tell(Msg::Ping(0))
            .await
            .unwrap();
        while log.entries().is_empty() {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        sim.join().unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        driver.advance_to(Duration::from_millis(100));
        let until = Instant::now() + Duration::from_millis(500);
        while log.entries().len() < 2 && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        assert_eq!(
            log.entries(),
            ["armed at 0", "timer fired at 100"],
            "pending lockstep timers: {}",
            driver.pending_timers()
        );
        sys.shutdown().await.unwrap();
    });
}

/// Ticks every 50 ms from `started`; logs each tick.
struct Ticker {
    log: Log,
}

impl Actor for Ticker {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        ctx.interval(Duration::from_millis(50), || Msg::Ping(0))?;
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        self.log.push("tick");
        Ok(Flow::Continue)
    }
}

#[test]
fn an_interval_does_not_spin_once_lockstep_time_reaches_duration_max() {
    // "Run to the end": advance_to(Duration::MAX). The next grid point
    // saturates to Duration::MAX, which is never after `now`, so the
    // interval task loops try_send -> sleep_until (returns at once) without
    // ever yielding: on a current-thread runtime nothing else runs again,
    // not even shutdown.
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let log = Log::default();
        let (clock, driver) = Clock::lockstep();
        let l = log.clone();
        let spec = SupervisorSpec::new("root").child(ChildSpec::worker("ticker", 4, move || {
            Ticker { log: l.clone() }
        }));
        rt.block_on(async {
            let sys = System::start(spec, clock).await.unwrap();
            driver.advance_to(Duration::from_millis(50));
            tokio::time::sleep(Duration::from_millis(20)).await;
            driver.advance_to(Duration::MAX);
            tokio::time::sleep(Duration::from_millis(20)).await;
            sys.shutdown().await.unwrap();
        });
        let _ = done_tx.send(log.count("tick"));
    });
    let ticks = done_rx
        .recv_timeout(Duration::from_secs(5))
        .expect("the runtime is stuck in the interval task");
    assert!(ticks >= 2, "{ticks}");
}

// ---------------------------------------------------------------------------
// E. Specs that should not be accepted as they are.
// ---------------------------------------------------------------------------

/// Fails right after every start, through a zero-delay timer.
struct CrashLoop;

impl Actor for CrashLoop {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        ctx.send_after(Duration::ZERO, Msg::Fail);
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Err(Failure::new("crash"))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_zero_restart_period_is_rejected_or_still_stops_a_crash_loop() {
    // OTP requires a period above zero. Here `intensity(3, ZERO)` is
    // accepted and, on the real-time clock, no two restarts are ever "within
    // zero": a crash loop spins at full speed for ever and never escalates.
    let spec = SupervisorSpec::new("root")
        .intensity(3, Duration::ZERO)
        .child(ChildSpec::worker("looping", 4, || CrashLoop));
    let sys = match System::start(spec, Clock::realtime()).await {
        Err(SystemError::InvalidSpec(_)) => return,
        other => other.unwrap(),
    };
    let restarts = sys.addr("/root/looping").unwrap();
    let ended = tokio::time::timeout(Duration::from_secs(2), sys.wait()).await;
    assert!(
        matches!(ended, Ok(Err(SystemError::RootGaveUp(_)))),
        "no escalation after {} restarts in 2 s",
        restarts.stats().restarts()
    );
}

#[tokio::test]
async fn a_mailbox_capacity_too_large_for_tokio_is_rejected_not_a_panic() {
    // Only 0 is checked; tokio's channel asserts capacity <= usize::MAX >> 3,
    // so `System::start` panics inside `Node::build` instead of returning
    // `InvalidSpec` (think of a capacity read from config as "unbounded").
    let log = Log::default();
    let spec = SupervisorSpec::new("root").child(ChildSpec::worker(
        "a",
        usize::MAX,
        Probe::spec("a", &log),
    ));
    let started = tokio::spawn(System::start(spec, Clock::realtime())).await;
    assert!(
        matches!(started, Ok(Err(SystemError::InvalidSpec(_)))),
        "System::start panicked: {:?}",
        started.err()
    );
}

// ---------------------------------------------------------------------------
// F. A subtree killed at its own start (or shutdown) timeout.
// ---------------------------------------------------------------------------

/// Hangs in `started` (async), longer than its subtree's start timeout.
struct SlowStart {
    log: Log,
}

impl Actor for SlowStart {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push("start calibrating");
        tokio::time::sleep(Duration::from_secs(3)).await;
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subtree_missing_its_start_timeout_still_stops_the_children_it_started() {
    // `mobile` may take 300 ms to start. Its `motors` child starts (enables
    // the motors); `calibrating` is slower. At 300 ms the root aborts the
    // whole `mobile` task: its JoinSet is dropped, so `motors` is aborted
    // without `stopping` (the motors stay enabled), nobody waits for it, and
    // the error names `/root/mobile`, not the child that was late.
    let log = Log::default();
    let l = log.clone();
    let mobile = SupervisorSpec::new("mobile")
        .child(probe("motors", &log))
        .child(ChildSpec::worker("calibrating", 4, move || SlowStart {
            log: l.clone(),
        }));
    let spec = SupervisorSpec::new("root")
        .child(probe("driver", &log))
        .child(ChildSpec::supervisor(mobile).start_timeout(Duration::from_millis(300)));
    let err = tokio::time::timeout(
        Duration::from_secs(5),
        System::start(spec, Clock::realtime()),
    )
    .await
    .expect("start returns")
    .err()
    .expect("the boot fails");
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(
        log.entries(),
        [
            "start driver",
            "start motors",
            "start calibrating",
            "stop motors",
            "stop driver"
        ],
        "{err}"
    );
}

// ---------------------------------------------------------------------------
// G. Clean-up in `stopping` that needs to send.
// ---------------------------------------------------------------------------

/// The supervisor's control actor: takes 30 ms (async) per event.
struct BusyControl {
    log: Log,
}

impl Actor for BusyControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        tokio::time::sleep(Duration::from_millis(30)).await;
        if let Msg::To(what, n) = msg {
            self.log.push(format!("control heard {what} {n}"));
        }
        Ok(Flow::Continue)
    }
}

/// Reports to the control actor from `stopping` that it has stopped.
struct ReportsOnStop {
    log: Log,
}

impl Actor for ReportsOnStop {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Ping(n) = msg {
            ctx.emit(Msg::To("busy", n)).await.map_err(Failure::new)?;
        }
        Ok(Flow::Continue)
    }
    async fn stopping(&mut self, ctx: &mut Context<Msg>) {
        let r = ctx.emit(Msg::To("motors_off", 0)).await;
        self.log.push(format!(
            "reported: {}",
            r.map_or_else(|e| e.to_string(), |()| "ok".into())
        ));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_event_emitted_from_stopping_waits_for_room_in_a_running_control_actor() {
    // The docs put crash clean-up in `stopping`. At shutdown the children
    // stop first and the control actor last, so it is still running and
    // draining. But `stopping` runs with the stop request already set, so a
    // send that finds the mailbox momentarily full fails at once with
    // `Stopping`: the "motors off" report is lost, with 5 s of shutdown
    // timeout left to wait in.
    let log = Log::default();
    let (l1, l2) = (log.clone(), log.clone());
    let spec = SupervisorSpec::new("root")
        .control(1, move || BusyControl { log: l1.clone() })
        .child(ChildSpec::worker("driver", 8, move || ReportsOnStop {
            log: l2.clone(),
        }));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let driver = sys.addr("/root/driver").unwrap();
    for n in 0..3 {
        driver.tell(Msg::Ping(n)).await.unwrap();
    }
    tokio::time::sleep(Duration::from_millis(10)).await;
    sys.shutdown().await.unwrap();
    assert!(
        log.entries()
            .contains(&"control heard motors_off 0".to_string()),
        "{:?}",
        log.entries()
    );
}
