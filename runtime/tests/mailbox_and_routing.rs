//! Bounded mailboxes, asks, and routing through supervisors.

mod common;

use std::time::Duration;

use common::{Log, Msg, Probe};
use runtime::{
    Actor, AskError, ChildSpec, Clock, Context, Failure, Flow, Route, RouteFrom, SupervisorSpec,
    System, TellError,
};

async fn one(capacity: usize, log: &Log, clock: Clock) -> System<Msg> {
    System::start(
        SupervisorSpec::new("root").child(ChildSpec::worker("a", capacity, Probe::spec("a", log))),
        clock,
    )
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn try_tell_on_a_full_mailbox_is_refused_and_counted() {
    let log = Log::default();
    let sys = one(2, &log, Clock::realtime()).await;
    let a = sys.addr("/root/a").unwrap();
    a.tell(Msg::Stall(Duration::from_millis(200)))
        .await
        .unwrap();
    // Let the actor take the stall message out of its mailbox.
    tokio::time::sleep(Duration::from_millis(50)).await;
    a.try_tell(Msg::Ping(1)).unwrap();
    a.try_tell(Msg::Ping(2)).unwrap();
    let refused = a.try_tell(Msg::Ping(3)).unwrap_err();
    assert!(matches!(
        refused,
        TellError::Full {
            msg: Msg::Ping(3),
            ..
        }
    ));
    assert_eq!(a.stats().dropped(), 1);
    assert_eq!(a.stats().high_water(), 2);
    log.wait_for("a got 2", 1).await;
    assert_eq!(log.count("a got 3"), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tell_waits_while_the_mailbox_is_full() {
    let log = Log::default();
    let sys = one(1, &log, Clock::realtime()).await;
    let a = sys.addr("/root/a").unwrap();
    a.tell(Msg::Stall(Duration::from_millis(150)))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(30)).await;
    a.tell(Msg::Ping(1)).await.unwrap();
    // The mailbox (capacity 1) is full until the stall ends.
    let blocked = tokio::time::timeout(Duration::from_millis(50), a.tell(Msg::Ping(2))).await;
    assert!(blocked.is_err(), "tell should have waited for room");
    tokio::time::timeout(Duration::from_secs(5), a.tell(Msg::Ping(2)))
        .await
        .expect("room appears once the stall ends")
        .unwrap();
    log.wait_for("a got 2", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn ask_returns_the_reply() {
    let log = Log::default();
    let sys = one(4, &log, Clock::realtime()).await;
    let a = sys.addr("/root/a").unwrap();
    let v = a
        .ask(|r| Msg::Ask(21, r), Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(v, 42);
    assert_eq!(a.stats().handled(), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ask_times_out_on_the_system_clock() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let sys = one(4, &log, clock).await;
    let a = sys.addr("/root/a").unwrap();
    a.tell(Msg::Stall(Duration::from_millis(300)))
        .await
        .unwrap();
    let asking = tokio::spawn({
        let a = a.clone();
        async move { a.ask(|r| Msg::Ask(1, r), Duration::from_secs(1)).await }
    });
    // Wall time passes, but simulated time does not: no timeout yet.
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(!asking.is_finished());
    driver.advance_to(Duration::from_secs(2));
    let err = asking.await.unwrap().unwrap_err();
    assert!(matches!(err, AskError::Timeout { .. }), "{err:?}");
    sys.shutdown().await.unwrap();
}

fn by_name(spec: &SupervisorSpec<Msg>, names: &[&'static str]) -> Vec<(&'static str, usize)> {
    names
        .iter()
        .filter_map(|n| spec.index_of(n).map(|i| (*n, i)))
        .collect()
}

#[tokio::test]
async fn routed_message_reaches_a_sibling_through_the_supervisor() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .child(ChildSpec::worker("a", 4, Probe::spec("a", &log)))
        .child(ChildSpec::worker("b", 4, Probe::spec("b", &log)));
    let table = by_name(&spec, &["a", "b"]);
    let spec = spec.router(move |m, _from| match m {
        Msg::To(name, _) => table
            .iter()
            .find(|(n, _)| n == name)
            .map_or(Route::Drop, |(_, i)| Route::Child(*i)),
        _ => Route::Drop,
    });
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    // Told to `a`, which hands it to its supervisor, which routes it to `b`.
    sys.addr("/root/a")
        .unwrap()
        .tell(Msg::To("b", 7))
        .await
        .unwrap();
    log.wait_for("b got 7", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn route_crosses_frameworks_through_the_parent() {
    let log = Log::default();
    let vision = SupervisorSpec::new("vision").child(ChildSpec::worker(
        "recognizer",
        4,
        Probe::spec("recognizer", &log),
    ));
    let vision_table = by_name(&vision, &["recognizer"]);
    let vision = vision.router(move |m, from| match (m, from) {
        (Msg::To(name, _), RouteFrom::Parent) => vision_table
            .iter()
            .find(|(n, _)| n == name)
            .map_or(Route::Drop, |(_, i)| Route::Child(*i)),
        (Msg::To(..), RouteFrom::Child(_)) => Route::Parent,
        _ => Route::Drop,
    });
    let mobile = SupervisorSpec::new("mobile").child(ChildSpec::worker(
        "auto_move",
        4,
        Probe::spec("auto_move", &log),
    ));
    let mobile = mobile.router(|m, from| match (m, from) {
        (Msg::To("auto_move", _), _) => Route::Child(0),
        (Msg::To(..), RouteFrom::Child(_)) => Route::Parent,
        _ => Route::Drop,
    });
    let root = SupervisorSpec::new("root")
        .child(ChildSpec::supervisor(vision))
        .child(ChildSpec::supervisor(mobile))
        .router(|m, _| match m {
            Msg::To("recognizer", _) => Route::Child(0),
            Msg::To("auto_move", _) => Route::Child(1),
            _ => Route::Drop,
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    let am = sys.addr("/root/mobile/auto_move").unwrap();
    am.tell(Msg::To("recognizer", 3)).await.unwrap();
    log.wait_for("recognizer got 3", 1).await;
    sys.addr("/root/vision/recognizer")
        .unwrap()
        .tell(Msg::To("auto_move", 4))
        .await
        .unwrap();
    log.wait_for("auto_move got 4", 1).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn unroutable_message_becomes_a_dead_letter() {
    let log = Log::default();
    let sys = one(4, &log, Clock::realtime()).await;
    // The default router drops everything.
    sys.addr("/root/a")
        .unwrap()
        .tell(Msg::To("nobody", 1))
        .await
        .unwrap();
    log.wait_for(
        "a could not send: no route for a `To` message: dropped by the router of /root",
        1,
    )
    .await;
    let dead = sys.dead_letters();
    assert_eq!(dead.len(), 1);
    assert_eq!((dead[0].path.as_str(), dead[0].kind), ("/root", "To"));
    sys.shutdown().await.unwrap();
}

/// An actor that accepts only pings from the tree's vocabulary.
struct PingOnly(Log);

struct Ping(u32);

impl TryFrom<Msg> for Ping {
    type Error = Msg;
    fn try_from(m: Msg) -> Result<Self, Msg> {
        match m {
            Msg::Ping(n) => Ok(Ping(n)),
            other => Err(other),
        }
    }
}

impl Actor for PingOnly {
    type Routed = Msg;
    type Msg = Ping;

    async fn handle(&mut self, msg: Ping, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        self.0.push(format!("ping {}", msg.0));
        Ok(Flow::Continue)
    }
}

#[tokio::test]
async fn message_the_actor_does_not_accept_is_a_dead_letter() {
    let log = Log::default();
    let l = log.clone();
    let spec =
        SupervisorSpec::new("root").child(ChildSpec::worker("p", 4, move || PingOnly(l.clone())));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let p = sys.addr("/root/p").unwrap();
    p.tell(Msg::Fail).await.unwrap();
    p.tell(Msg::Ping(5)).await.unwrap();
    log.wait_for("ping 5", 1).await;
    let dead = sys.dead_letters();
    assert_eq!(dead.len(), 1);
    assert_eq!((dead[0].path.as_str(), dead[0].kind), ("/root/p", "Fail"));
    // Refusing a message is not a failure.
    assert_eq!(p.stats().restarts(), 0);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn counters_track_handled_messages_and_handling_time() {
    let log = Log::default();
    let sys = one(8, &log, Clock::realtime()).await;
    let a = sys.addr("/root/a").unwrap();
    for n in 0..5 {
        a.tell(Msg::Ping(n)).await.unwrap();
    }
    a.tell(Msg::Stall(Duration::from_millis(20))).await.unwrap();
    a.ask(|r| Msg::Ask(0, r), Duration::from_secs(5))
        .await
        .unwrap();
    let stats = sys.stats();
    assert_eq!(stats.len(), 1);
    assert_eq!(stats[0].path(), "/root/a");
    assert_eq!(stats[0].handled(), 7);
    assert!(stats[0].handling_time() >= Duration::from_millis(20));
    assert_eq!(stats[0].capacity(), 8);
    sys.shutdown().await.unwrap();
}
