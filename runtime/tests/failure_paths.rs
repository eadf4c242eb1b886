//! What the runtime does when components really fail: crash during a
//! restart, die for good, block their thread, hang or fail while starting,
//! or panic while stopping. One test per defect found in review, named for
//! the behaviour it pins down.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{Log, Msg, Probe};
use runtime::clock::{handshake, HandshakeError};
use runtime::{
    Actor, AskError, ChildSpec, Clock, Context, Failure, Flow, Restart, Route, Strategy,
    SupervisorSpec, System, SystemError, TellError,
};

fn probe(name: &'static str, log: &Log) -> ChildSpec<Msg> {
    ChildSpec::worker(name, 16, Probe::spec(name, log))
}

fn slow_stopping(name: &'static str, log: &Log, delay: Duration) -> ChildSpec<Msg> {
    let log = log.clone();
    ChildSpec::worker(name, 16, move || Probe {
        name,
        log: log.clone(),
        stop_delay: delay,
    })
}

/// Routes `Msg::To(name, _)` to the child called `name`.
fn by_name(spec: SupervisorSpec<Msg>, names: &'static [&'static str]) -> SupervisorSpec<Msg> {
    spec.routes(move |children| {
        let table = names
            .iter()
            .map(|n| Ok((*n, children.child(n)?)))
            .collect::<Result<Vec<_>, runtime::SpecError>>()?;
        Ok(move |m: &Msg, _from| match m {
            Msg::To(to, _) => table
                .iter()
                .find(|(n, _)| n == to)
                .map_or(Route::Drop, |(_, r)| *r),
            _ => Route::Drop,
        })
    })
}

async fn start(spec: SupervisorSpec<Msg>, clock: Clock) -> System<Msg> {
    System::start(spec, clock).await.expect("the tree starts")
}

// ---- 1. A failure during a restart round is part of that round ----------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failure_while_a_one_for_all_round_stops_siblings_is_absorbed_into_it() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .strategy(Strategy::OneForAll)
        .intensity(2, Duration::from_secs(60))
        .child(probe("a", &log))
        .child(probe("b", &log))
        .child(slow_stopping("c", &log, Duration::from_millis(200)));
    let sys = start(spec, Clock::realtime()).await;
    sys.addr("/root/b").unwrap().tell(Msg::Fail).await.unwrap();
    // While the supervisor waits for c's slow `stopping`, a fails too.
    tokio::time::sleep(Duration::from_millis(50)).await;
    sys.addr("/root/a").unwrap().tell(Msg::Fail).await.unwrap();
    log.wait_for("start c", 2).await;
    // Room for a wrong second or third round to show itself.
    tokio::time::sleep(Duration::from_millis(400)).await;
    for name in ["a", "b", "c"] {
        assert_eq!(
            log.count(&format!("start {name}")),
            2,
            "{:?}",
            log.entries()
        );
        let restarts = sys
            .addr(&format!("/root/{name}"))
            .unwrap()
            .stats()
            .restarts();
        assert_eq!(restarts, 1, "{name}: {:?}", log.entries());
    }
    assert!(
        !log.entries().iter().any(|e| e.contains("mailbox")),
        "{:?}",
        log.entries()
    );
    // The live instances are the ones the round started: they answer.
    for name in ["a", "b", "c"] {
        let a = sys.addr(&format!("/root/{name}")).unwrap();
        assert_eq!(
            a.ask(|r| Msg::Ask(2, r), Duration::from_secs(5)).await,
            Ok(4)
        );
    }
    sys.shutdown().await.expect("the root did not give up");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failure_of_a_child_outside_the_round_gets_a_round_of_its_own() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .strategy(Strategy::RestForOne)
        .intensity(5, Duration::from_secs(60))
        .child(probe("a", &log))
        .child(probe("b", &log))
        .child(slow_stopping("c", &log, Duration::from_millis(200)));
    let sys = start(spec, Clock::realtime()).await;
    sys.addr("/root/b").unwrap().tell(Msg::Fail).await.unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    // a is older than b: b's round leaves it alone, so its failure is new.
    sys.addr("/root/a").unwrap().tell(Msg::Fail).await.unwrap();
    log.wait_for("start a", 2).await;
    log.wait_for("start c", 3).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(log.count("start a"), 2, "{:?}", log.entries());
    assert_eq!(log.count("start b"), 3, "{:?}", log.entries());
    assert_eq!(log.count("start c"), 3, "{:?}", log.entries());
    sys.shutdown().await.unwrap();
}

// ---- 2. A child that will not run again closes its mailbox --------------

fn with_temporary(log: &Log, capacity: usize) -> SupervisorSpec<Msg> {
    by_name(
        SupervisorSpec::new("root")
            .intensity(10, Duration::from_secs(60))
            .child(probe("a", log))
            .child(
                ChildSpec::worker("t", capacity, Probe::spec("t", log)).restart(Restart::Temporary),
            ),
        &["a", "t"],
    )
}

#[tokio::test]
async fn tell_to_a_dead_temporary_child_is_refused_as_a_dead_letter() {
    let log = Log::default();
    let sys = start(with_temporary(&log, 2), Clock::realtime()).await;
    let t = sys.addr("/root/t").unwrap();
    t.tell(Msg::Fail).await.unwrap();
    log.wait_for("stop t", 1).await;
    // However many: never blocks on the full mailbox of a dead child.
    let sending = async {
        for n in 0..50 {
            let err = loop {
                match t.tell(Msg::Ping(n)).await {
                    // The exit may not have been handled yet.
                    Ok(()) => tokio::time::sleep(Duration::from_millis(1)).await,
                    Err(e) => break e,
                }
            };
            assert!(matches!(err, TellError::Closed { .. }), "{err:?}");
        }
    };
    tokio::time::timeout(Duration::from_secs(5), sending)
        .await
        .expect("sends to a dead child return at once");
    assert!(matches!(
        t.try_tell(Msg::Ping(99)),
        Err(TellError::Closed { .. })
    ));
    let dead = sys.dead_letters();
    assert!(
        dead.iter().any(|d| d.path == "/root/t" && d.kind == "Ping"),
        "{dead:?}"
    );
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn sibling_routing_to_a_dead_child_gets_closed_at_once() {
    let log = Log::default();
    let sys = start(with_temporary(&log, 1), Clock::realtime()).await;
    sys.addr("/root/t").unwrap().tell(Msg::Fail).await.unwrap();
    log.wait_for("stop t", 1).await;
    tokio::time::sleep(Duration::from_millis(20)).await;
    let a = sys.addr("/root/a").unwrap();
    for n in 0..5 {
        a.tell(Msg::To("t", n)).await.unwrap();
    }
    log.wait_for("a could not send: mailbox of /root/t is closed", 5)
        .await;
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ask_to_a_dead_child_fails_at_once_even_on_a_frozen_lockstep_clock() {
    let log = Log::default();
    let (clock, _driver) = Clock::lockstep();
    let sys = start(with_temporary(&log, 4), clock).await;
    let t = sys.addr("/root/t").unwrap();
    t.tell(Msg::Fail).await.unwrap();
    log.wait_for("stop t", 1).await;
    tokio::time::sleep(Duration::from_millis(20)).await;
    // Simulated time never moves here: only an immediate answer can end it.
    let asked = tokio::time::timeout(
        Duration::from_secs(2),
        t.ask(|r| Msg::Ask(1, r), Duration::from_secs(3600)),
    )
    .await
    .expect("no waiting on a dead child");
    assert!(matches!(asked, Err(AskError::Closed { .. })), "{asked:?}");
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_queued_for_a_child_that_dies_for_good_is_dropped_not_left_waiting() {
    let log = Log::default();
    let (clock, _driver) = Clock::lockstep();
    let sys = start(with_temporary(&log, 4), clock).await;
    let t = sys.addr("/root/t").unwrap();
    t.tell(Msg::Stall(Duration::from_millis(100)))
        .await
        .unwrap();
    t.tell(Msg::Fail).await.unwrap();
    // Queued behind the failure: the mailbox closes with it inside.
    let asked = tokio::time::timeout(
        Duration::from_secs(2),
        t.ask(|r| Msg::Ask(1, r), Duration::from_secs(3600)),
    )
    .await
    .expect("the queued request is answered by the closing");
    assert!(
        matches!(
            asked,
            Err(AskError::Dropped { .. } | AskError::Closed { .. })
        ),
        "{asked:?}"
    );
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_shutdown_sends_are_closed_and_waiting_senders_finish() {
    let log = Log::default();
    let sys = start(
        SupervisorSpec::new("root").child(
            ChildSpec::worker("a", 1, Probe::spec("a", &log)).shutdown(Duration::from_millis(50)),
        ),
        Clock::realtime(),
    )
    .await;
    let a = sys.addr("/root/a").unwrap();
    a.tell(Msg::Stall(Duration::from_millis(300)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(30)).await;
    a.tell(Msg::Ping(1)).await.unwrap();
    // Full now: this one waits for room.
    let waiting = tokio::spawn({
        let a = a.clone();
        async move { a.tell(Msg::Ping(2)).await }
    });
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert!(!waiting.is_finished());
    sys.shutdown().await.unwrap();
    let waited = tokio::time::timeout(Duration::from_secs(2), waiting)
        .await
        .expect("a waiting sender finishes when the system stops")
        .unwrap();
    assert!(
        matches!(waited, Err(TellError::Closed { .. })),
        "{waited:?}"
    );
    assert!(matches!(
        a.try_tell(Msg::Ping(3)),
        Err(TellError::Closed { .. })
    ));
    assert!(matches!(
        a.tell(Msg::Ping(4)).await,
        Err(TellError::Closed { .. })
    ));
}

#[tokio::test]
async fn a_transient_child_that_exited_normally_refuses_messages() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .child(ChildSpec::worker("t", 4, Probe::spec("t", &log)).restart(Restart::Transient));
    let sys = start(spec, Clock::realtime()).await;
    let t = sys.addr("/root/t").unwrap();
    t.tell(Msg::Exit).await.unwrap();
    log.wait_for("stop t", 1).await;
    let refused = tokio::time::timeout(Duration::from_secs(2), async {
        loop {
            if let Err(e) = t.tell(Msg::Ping(1)).await {
                return e;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    })
    .await
    .expect("refused soon after the exit");
    assert!(matches!(refused, TellError::Closed { .. }));
    sys.shutdown().await.unwrap();
}

// ---- 3. Shutdown does not wait for ever on a child blocking its thread --

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_goes_on_without_a_child_that_blocks_its_thread() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root").child(probe("a", &log)).child(
        ChildSpec::worker("blocker", 4, Probe::spec("blocker", &log))
            .shutdown(Duration::from_millis(50)),
    );
    let sys = start(spec, Clock::realtime()).await;
    sys.addr("/root/blocker")
        .unwrap()
        .tell(Msg::Stall(Duration::from_millis(1500)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let t0 = Instant::now();
    sys.shutdown().await.unwrap();
    let took = t0.elapsed();
    assert!(took < Duration::from_millis(700), "shutdown took {took:?}");
    // The older sibling was still stopped properly.
    assert_eq!(log.count("stop a"), 1);
}

/// Does its heavy work on the blocking pool.
struct Planner {
    log: Log,
}

#[derive(Debug)]
enum Work {
    Plan(Duration),
    PanicInWork,
}

impl TryFrom<Msg> for Work {
    type Error = Msg;
    fn try_from(m: Msg) -> Result<Self, Msg> {
        match m {
            Msg::Stall(d) => Ok(Work::Plan(d)),
            Msg::Panic => Ok(Work::PanicInWork),
            other => Err(other),
        }
    }
}

impl Actor for Planner {
    type Routed = Msg;
    type Msg = Work;
    async fn handle(&mut self, msg: Work, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Work::Plan(d) => {
                let cells = ctx
                    .blocking(move || {
                        std::thread::sleep(d);
                        42
                    })
                    .await?;
                self.log.push(format!("planned {cells}"));
            }
            Work::PanicInWork => {
                ctx.blocking(|| panic!("planner bug")).await?;
            }
        }
        Ok(Flow::Continue)
    }
    async fn restarted(
        &mut self,
        reason: &Failure,
        _ctx: &mut Context<Msg>,
    ) -> Result<(), Failure> {
        self.log.push(format!("restarted: {reason}"));
        Ok(())
    }
    async fn stopping(&mut self, _ctx: &mut Context<Msg>) {
        self.log.push("planner stopping");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn blocking_work_on_the_blocking_pool_keeps_the_actor_stoppable() {
    let log = Log::default();
    let l = log.clone();
    let spec = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .child(
            ChildSpec::worker("planner", 4, move || Planner { log: l.clone() })
                .shutdown(Duration::from_millis(50)),
        );
    let sys = start(spec, Clock::realtime()).await;
    let planner = sys.addr("/root/planner").unwrap();
    planner
        .tell(Msg::Stall(Duration::from_millis(10)))
        .await
        .unwrap();
    log.wait_for("planned 42", 1).await;
    // A panic in the work is a failure of the actor, not of a worker thread.
    planner.tell(Msg::Panic).await.unwrap();
    log.wait_for("planner stopping", 1).await;
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(
        log.entries()
            .iter()
            .any(|e| e.contains("blocking work panicked: planner bug")),
        "{:?}",
        log.entries()
    );
    planner
        .tell(Msg::Stall(Duration::from_millis(1500)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let t0 = Instant::now();
    sys.shutdown().await.unwrap();
    let took = t0.elapsed();
    assert!(took < Duration::from_millis(700), "shutdown took {took:?}");
}

// ---- 4. The simulator's handshake never hangs ---------------------------

#[test]
fn publishing_into_a_mailbox_that_stays_full_is_an_error_within_the_deadline() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = rt.block_on(start(
        SupervisorSpec::new("root").child(
            ChildSpec::worker("consumer", 1, Probe::spec("consumer", &log))
                .shutdown(Duration::from_millis(50)),
        ),
        clock,
    ));
    let consumer = sys.addr("/root/consumer").unwrap();
    let (mut sim, _port) = handshake::<u32>(driver, Duration::from_millis(150));
    let t0 = Instant::now();
    // The consumer is stuck for 2 s: its mailbox (1) fills and stays full.
    let err = sim
        .step(
            Duration::from_millis(50),
            |tick| {
                tick.deliver(&consumer, Msg::Stall(Duration::from_millis(2000)))?;
                std::thread::sleep(Duration::from_millis(20));
                for n in 0..3 {
                    tick.deliver(&consumer, Msg::Ping(n))?;
                }
                Ok(())
            },
            1,
        )
        .unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(1), "{:?}", t0.elapsed());
    assert!(
        matches!(&err, HandshakeError::PublishTimedOut { path, .. } if path == "/root/consumer"),
        "{err:?}"
    );
    rt.block_on(sys.shutdown()).unwrap();
}

#[test]
fn publishing_into_a_tree_that_gave_up_is_an_error_not_a_hang() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = rt.block_on(start(
        SupervisorSpec::new("root")
            .intensity(0, Duration::from_secs(60))
            .child(ChildSpec::worker(
                "consumer",
                1,
                Probe::spec("consumer", &log),
            )),
        clock,
    ));
    let consumer = sys.addr("/root/consumer").unwrap();
    rt.block_on(consumer.tell(Msg::Fail)).unwrap();
    let gave_up = rt.block_on(sys.wait());
    assert!(matches!(gave_up, Err(SystemError::RootGaveUp(_))));
    let (mut sim, port) = handshake::<u32>(driver, Duration::from_secs(3600));
    let t0 = Instant::now();
    let err = sim
        .step(
            Duration::from_millis(50),
            |tick| {
                for n in 0..5 {
                    tick.deliver(&consumer, Msg::Ping(n))?;
                }
                Ok(())
            },
            1,
        )
        .unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(1));
    assert!(
        matches!(err, HandshakeError::Undeliverable { .. }),
        "{err:?}"
    );
    drop(port);
}

// ---- 5. and 6. Starting: no deadlock, a timeout, and OTP's failed start --

/// In `started`, sends `n` messages to a younger sibling; logs each refusal.
struct Flooder {
    n: u32,
    log: Log,
}

impl Actor for Flooder {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        for k in 0..self.n {
            if let Err(e) = ctx.send(Msg::To("young", k)).await {
                self.log.push(format!("refused {k}: {e}"));
            }
        }
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_hook_flooding_a_younger_sibling_fails_fast_instead_of_deadlocking() {
    let log = Log::default();
    let l = log.clone();
    let spec = by_name(
        SupervisorSpec::new("root")
            .child(ChildSpec::worker("flooder", 4, move || Flooder {
                n: 10,
                log: l.clone(),
            }))
            .child(ChildSpec::worker("young", 3, Probe::spec("young", &log))),
        &["flooder", "young"],
    );
    let sys = tokio::time::timeout(
        Duration::from_secs(3),
        System::start(spec, Clock::realtime()),
    )
    .await
    .expect("the boot does not deadlock")
    .unwrap();
    // Three fit (queued for the sibling's start); the other seven are refused.
    log.wait_for("young got 2", 1).await;
    let refused = log
        .entries()
        .iter()
        .filter(|e| e.starts_with("refused"))
        .count();
    assert_eq!(refused, 7, "{:?}", log.entries());
    assert!(log
        .entries()
        .contains(&"refused 3: mailbox of /root/young is full".to_string()));
    sys.shutdown().await.unwrap();
}

/// Fails, panics or hangs in `started`.
struct BadStart {
    how: &'static str,
    log: Log,
}

impl Actor for BadStart {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push(format!("start {}", self.how));
        match self.how {
            "fail" => Err(Failure::new("no driver")),
            "panic" => panic!("driver exploded"),
            _ => {
                tokio::time::sleep(Duration::from_secs(3600)).await;
                Ok(())
            }
        }
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

fn bad(how: &'static str, log: &Log) -> ChildSpec<Msg> {
    let log = log.clone();
    ChildSpec::worker(how, 4, move || BadStart {
        how,
        log: log.clone(),
    })
}

#[tokio::test]
async fn a_child_failing_in_started_fails_the_boot_with_its_path() {
    for how in ["fail", "panic"] {
        let log = Log::default();
        let mobile = SupervisorSpec::new("mobile")
            .child(probe("mapper", &log))
            .child(bad(how, &log))
            .child(probe("auto_move", &log));
        let spec = SupervisorSpec::new("root")
            .child(probe("driver", &log))
            .child(ChildSpec::supervisor(mobile))
            .child(probe("recoverer", &log));
        let err = System::start(spec, Clock::realtime())
            .await
            .err()
            .expect("the boot fails");
        let SystemError::FailedToStart { path, reason } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(path, &format!("/root/mobile/{how}"));
        assert!(reason.contains("started"), "{reason}");
        assert!(reason.contains(if how == "fail" {
            "no driver"
        } else {
            "driver exploded"
        }));
        // Nothing after the failed child started; what had started stopped,
        // youngest first.
        assert_eq!(
            log.entries(),
            [
                "start driver",
                "start mapper",
                &format!("start {how}"),
                "stop mapper",
                "stop driver"
            ],
        );
    }
}

#[tokio::test]
async fn a_child_hanging_in_started_fails_the_boot_at_its_start_timeout() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .child(probe("a", &log))
        .child(bad("hang", &log).start_timeout(Duration::from_millis(100)))
        .child(probe("c", &log));
    let t0 = Instant::now();
    let err = System::start(spec, Clock::realtime())
        .await
        .err()
        .expect("fails");
    assert!(t0.elapsed() < Duration::from_secs(2));
    let SystemError::FailedToStart { path, reason } = &err else {
        panic!("{err:?}");
    };
    assert_eq!(path, "/root/hang");
    assert!(reason.contains("start timeout"), "{reason}");
    assert_eq!(log.entries(), ["start a", "start hang", "stop a"]);
}

#[tokio::test]
async fn a_child_failing_to_restart_counts_as_a_failure_and_escalates() {
    // Starts fine the first time, then fails every `started`.
    let starts = Arc::new(Mutex::new(0));
    let log = Log::default();
    struct Flaky(Arc<Mutex<u32>>);
    impl Actor for Flaky {
        type Routed = Msg;
        type Msg = Msg;
        async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
            let mut n = self.0.lock().unwrap();
            *n += 1;
            if *n > 1 {
                return Err(Failure::new("sensor unplugged"));
            }
            Ok(())
        }
        async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
            Err(Failure::new("lost the sensor"))
        }
    }
    let s = Arc::clone(&starts);
    let spec = SupervisorSpec::new("root")
        .intensity(3, Duration::from_secs(60))
        .child(probe("a", &log))
        .child(ChildSpec::worker("flaky", 4, move || Flaky(Arc::clone(&s))));
    let sys = start(spec, Clock::realtime()).await;
    sys.addr("/root/flaky")
        .unwrap()
        .tell(Msg::Ping(0))
        .await
        .unwrap();
    let ended = tokio::time::timeout(Duration::from_secs(5), sys.wait())
        .await
        .expect("gives up");
    let Err(SystemError::RootGaveUp(reason)) = ended else {
        panic!("{ended:?}");
    };
    assert!(reason.contains("sensor unplugged"), "{reason}");
    // The first start, then one failed restart per allowed restart.
    assert_eq!(*starts.lock().unwrap(), 4);
}

// ---- 7. A sender waiting on a stopped sibling still gets its `stopping` --

/// On `Ping(n)`, streams `n` messages to `b`, as fast as `b` takes them.
struct Streamer {
    log: Log,
}

impl Actor for Streamer {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Ping(n) = msg {
            for k in 0..n {
                if let Err(e) = ctx.send(Msg::To("b", k)).await {
                    self.log.push(format!("stream ended: {e}"));
                    break;
                }
            }
        }
        Ok(Flow::Continue)
    }
    async fn stopping(&mut self, _ctx: &mut Context<Msg>) {
        self.log.push("stop streamer");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sender_waiting_on_a_stopped_sibling_still_runs_stopping_at_shutdown() {
    let log = Log::default();
    let l = log.clone();
    let spec = by_name(
        SupervisorSpec::new("root")
            .child(ChildSpec::worker("streamer", 4, move || Streamer {
                log: l.clone(),
            }))
            .child(ChildSpec::worker("b", 2, Probe::spec("b", &log))),
        &["streamer", "b"],
    );
    let sys = start(spec, Clock::realtime()).await;
    // b stalls, so the stream fills b's mailbox and the streamer waits.
    sys.addr("/root/b")
        .unwrap()
        .tell(Msg::Stall(Duration::from_millis(100)))
        .await
        .unwrap();
    sys.addr("/root/streamer")
        .unwrap()
        .tell(Msg::Ping(1_000))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(30)).await;
    let t0 = Instant::now();
    sys.shutdown().await.unwrap();
    let took = t0.elapsed();
    assert!(took < Duration::from_secs(2), "shutdown took {took:?}");
    assert_eq!(log.count("stop streamer"), 1, "{:?}", log.entries());
    assert!(
        log.entries()
            .iter()
            .any(|e| e.starts_with("stream ended: /root/streamer is stopping")),
        "{:?}",
        log.entries()
    );
}

// ---- 8. `stopping`: a panic there is a failure; it runs after a crash ----

struct PanicsInStopping {
    log: Log,
}

impl Actor for PanicsInStopping {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push("start p");
        Ok(())
    }
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(match msg {
            Msg::Exit => Flow::Stop,
            _ => Flow::Continue,
        })
    }
    async fn stopping(&mut self, _ctx: &mut Context<Msg>) {
        panic!("motor driver gone");
    }
}

#[tokio::test]
async fn a_panic_in_stopping_after_a_normal_exit_is_a_failure() {
    let log = Log::default();
    let l = log.clone();
    let spec = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .child(
            ChildSpec::worker("p", 4, move || PanicsInStopping { log: l.clone() })
                .restart(Restart::Transient),
        );
    let sys = start(spec, Clock::realtime()).await;
    let p = sys.addr("/root/p").unwrap();
    p.tell(Msg::Exit).await.unwrap();
    // Transient: a normal exit would not be restarted; this one is.
    log.wait_for("start p", 2).await;
    assert_eq!(p.stats().restarts(), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn stopping_runs_when_a_handler_fails_or_panics() {
    for crash in [Msg::Fail, Msg::Panic] {
        let log = Log::default();
        let sys = start(
            SupervisorSpec::new("root")
                .intensity(5, Duration::from_secs(60))
                .child(probe("motor", &log)),
            Clock::realtime(),
        )
        .await;
        sys.addr("/root/motor").unwrap().tell(crash).await.unwrap();
        log.wait_for("start motor", 2).await;
        // The crashed instance stopped its motors before the new one began.
        assert_eq!(log.entries()[1], "stop motor", "{:?}", log.entries());
        sys.shutdown().await.unwrap();
    }
}

// ---- 9. Duration::MAX never panics --------------------------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn duration_max_timeouts_never_panic() {
    let log = Log::default();
    for clock in [Clock::realtime(), Clock::lockstep().0] {
        let spec = SupervisorSpec::new("root").child(
            ChildSpec::worker("a", 4, Probe::spec("a", &log))
                .shutdown(Duration::MAX)
                .start_timeout(Duration::MAX),
        );
        let sys = start(spec, clock.clone()).await;
        let a = sys.addr("/root/a").unwrap();
        assert_eq!(a.ask(|r| Msg::Ask(3, r), Duration::MAX).await, Ok(6));
        assert_eq!(clock.timeout(Duration::MAX, async { 7 }).await, Some(7));
        let never =
            tokio::time::timeout(Duration::from_millis(20), clock.sleep(Duration::MAX)).await;
        assert!(never.is_err());
        sys.shutdown().await.unwrap();
    }
}

// ---- 10. Lockstep timers that end early are freed -----------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn early_timeouts_free_their_lockstep_timers() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    for _ in 0..10_000 {
        assert_eq!(
            clock.timeout(Duration::from_secs(1), async { 1 }).await,
            Some(1)
        );
    }
    let sys = start(
        SupervisorSpec::new("root").child(probe("a", &log)),
        clock.clone(),
    )
    .await;
    let a = sys.addr("/root/a").unwrap();
    for n in 0..2_000 {
        assert_eq!(
            a.ask(|r| Msg::Ask(n, r), Duration::from_secs(5)).await,
            Ok(2 * n)
        );
    }
    assert_eq!(driver.pending_timers(), 0);
    // A sleep still waiting is still there, and fires.
    let sleeper = tokio::spawn({
        let c = clock.clone();
        async move { c.sleep(Duration::from_secs(1)).await }
    });
    while driver.pending_timers() == 0 {
        tokio::task::yield_now().await;
    }
    driver.advance_to(Duration::from_secs(2));
    sleeper.await.unwrap();
    assert_eq!(driver.pending_timers(), 0);
    sys.shutdown().await.unwrap();
}

// ---- 11. and 12. Specs that cannot be built; OTP's transient rule --------

#[tokio::test]
async fn duplicate_child_names_are_rejected() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .child(probe("a", &log))
        .child(probe("a", &log));
    let err = System::start(spec, Clock::realtime())
        .await
        .err()
        .expect("refused");
    assert!(
        matches!(&err, SystemError::InvalidSpec(why) if why.contains("/root has two children named `a`")),
        "{err}"
    );
    let nested = SupervisorSpec::new("root").child(ChildSpec::supervisor(
        SupervisorSpec::new("mobile")
            .child(probe("planner", &log))
            .child(probe("planner", &log)),
    ));
    let err = System::start(nested, Clock::realtime())
        .await
        .err()
        .expect("refused");
    assert!(
        err.to_string().contains("/root/mobile has two children"),
        "{err}"
    );
    let slash = SupervisorSpec::new("root").child(probe("mobile/planner", &log));
    assert!(matches!(
        System::start(slash, Clock::realtime()).await,
        Err(SystemError::InvalidSpec(_))
    ));
    assert!(
        log.entries().is_empty(),
        "nothing started: {:?}",
        log.entries()
    );
}

#[tokio::test]
async fn a_zero_capacity_mailbox_is_rejected() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root").child(ChildSpec::worker("a", 0, Probe::spec("a", &log)));
    let err = System::start(spec, Clock::realtime())
        .await
        .err()
        .expect("refused");
    assert!(
        err.to_string().contains("/root/a: a mailbox of capacity 0"),
        "{err}"
    );
}

#[tokio::test]
async fn one_for_all_starts_a_normally_exited_transient_child_again() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .strategy(Strategy::OneForAll)
        .intensity(5, Duration::from_secs(60))
        .child(probe("a", &log))
        .child(ChildSpec::worker("t", 4, Probe::spec("t", &log)).restart(Restart::Transient));
    let sys = start(spec, Clock::realtime()).await;
    let t = sys.addr("/root/t").unwrap();
    t.tell(Msg::Exit).await.unwrap();
    log.wait_for("stop t", 1).await;
    tokio::time::sleep(Duration::from_millis(30)).await;
    assert_eq!(log.count("start t"), 1);
    // OTP keeps a transient child's spec: a sibling's round starts it again.
    sys.addr("/root/a").unwrap().tell(Msg::Fail).await.unwrap();
    log.wait_for("start t", 2).await;
    // And its mailbox is open again.
    t.tell(Msg::Ping(5)).await.unwrap();
    log.wait_for("t got 5", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn addr_finds_every_actor_of_a_large_tree() {
    let log = Log::default();
    let mut spec = SupervisorSpec::new("root");
    for k in 0..40 {
        let mut sub = SupervisorSpec::new(format!("s{k}"));
        for j in 0..50 {
            sub = sub.child(ChildSpec::worker(
                format!("w{j}"),
                1,
                Probe::spec("w", &log),
            ));
        }
        spec = spec.child(ChildSpec::supervisor(sub));
    }
    let sys = start(spec, Clock::realtime()).await;
    for k in 0..40 {
        for j in 0..50 {
            let path = format!("/root/s{k}/w{j}");
            assert_eq!(sys.addr(&path).map(|a| a.path().to_string()), Some(path));
        }
    }
    assert!(sys.addr("/root/s0/w50").is_none());
    assert!(sys.addr("/root/s40/w0").is_none());
    sys.shutdown().await.unwrap();
}
