//! One test per line of the supervision table in the crate docs.

mod common;

use std::time::Duration;

use common::{Log, Msg, Probe};
use runtime::{ChildSpec, Clock, Restart, Strategy, SupervisorSpec, System, SystemError};

fn three(strategy: Strategy, log: &Log) -> SupervisorSpec<Msg> {
    SupervisorSpec::new("root")
        .strategy(strategy)
        .intensity(10, Duration::from_secs(60))
        .child(ChildSpec::worker("a", 16, Probe::spec("a", log)))
        .child(ChildSpec::worker("b", 16, Probe::spec("b", log)))
        .child(ChildSpec::worker("c", 16, Probe::spec("c", log)))
}

async fn tell(sys: &System<Msg>, path: &str, msg: Msg) {
    sys.addr(path)
        .expect("path exists")
        .tell(msg)
        .await
        .unwrap();
}

/// Entries of the log after the initial start-up.
fn after_start(log: &Log) -> Vec<String> {
    log.entries().into_iter().skip(3).collect()
}

#[tokio::test]
async fn children_start_in_order_and_stop_in_reverse() {
    let log = Log::default();
    let sys = System::start(three(Strategy::OneForOne, &log), Clock::realtime())
        .await
        .unwrap();
    assert_eq!(log.entries(), ["start a", "start b", "start c"]);
    sys.shutdown().await.unwrap();
    assert_eq!(
        log.entries(),
        ["start a", "start b", "start c", "stop c", "stop b", "stop a"]
    );
}

#[tokio::test]
async fn child_missing_shutdown_timeout_is_aborted() {
    let log = Log::default();
    let slow_log = log.clone();
    let spec = SupervisorSpec::new("root")
        .child(ChildSpec::worker("a", 4, Probe::spec("a", &log)))
        .child(
            ChildSpec::worker("slow", 4, move || Probe {
                name: "slow",
                log: slow_log.clone(),
                stop_delay: Duration::from_secs(30),
            })
            .shutdown(Duration::from_millis(50)),
        );
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let t0 = std::time::Instant::now();
    sys.shutdown().await.unwrap();
    assert!(t0.elapsed() < Duration::from_secs(5));
    // `slow` never finished its stopping hook; `a` was still stopped after it.
    assert_eq!(log.entries(), ["start a", "start slow", "stop a"]);
}

/// Fails `/root/b` of three children under `strategy` and returns what the
/// log shows after the first start-up, once `last` has started again.
async fn after_b_fails(strategy: Strategy, last: &str) -> Vec<String> {
    let log = Log::default();
    let sys = System::start(three(strategy, &log), Clock::realtime())
        .await
        .unwrap();
    tell(&sys, "/root/b", Msg::Fail).await;
    log.wait_for(last, 2).await;
    let got = after_start(&log);
    sys.shutdown().await.unwrap();
    got
}

const B_FAILED: &str = "restarted b: handling `Fail`: asked to fail";

fn sibling_restarted(name: &str) -> String {
    format!("restarted {name}: sibling /root/b failed: handling `Fail`: asked to fail")
}

#[tokio::test]
async fn one_for_one_restarts_only_the_failed_child() {
    let got = after_b_fails(Strategy::OneForOne, "start b").await;
    // The failed instance's `stopping` runs first (OTP's terminate/2).
    assert_eq!(got, ["stop b", B_FAILED, "start b"]);
}

#[tokio::test]
async fn one_for_all_restarts_every_sibling() {
    let got = after_b_fails(Strategy::OneForAll, "start c").await;
    let (a, c) = (sibling_restarted("a"), sibling_restarted("c"));
    assert_eq!(
        got,
        ["stop b", "stop c", "stop a", &a, "start a", B_FAILED, "start b", &c, "start c"]
    );
}

#[tokio::test]
async fn rest_for_one_restarts_younger_siblings_only() {
    let got = after_b_fails(Strategy::RestForOne, "start c").await;
    let c = sibling_restarted("c");
    // `a`, older than `b`, is neither stopped nor started again.
    assert_eq!(
        got,
        ["stop b", "stop c", B_FAILED, "start b", &c, "start c"]
    );
}

#[tokio::test]
async fn poison_message_is_dead_lettered_not_retried() {
    let log = Log::default();
    let sys = System::start(three(Strategy::OneForOne, &log), Clock::realtime())
        .await
        .unwrap();
    tell(&sys, "/root/a", Msg::Panic).await;
    tell(&sys, "/root/a", Msg::Ping(1)).await;
    log.wait_for("a got 1", 1).await;
    // One restart only: the panicking message was not handed to the new instance.
    assert_eq!(log.count("start a"), 2);
    let dead = sys.dead_letters();
    assert_eq!(dead.len(), 1);
    assert_eq!(dead[0].path, "/root/a");
    assert_eq!(dead[0].kind, "Panic");
    assert!(dead[0].reason.contains("boom in a"), "{:?}", dead[0]);
    assert_eq!(sys.addr("/root/a").unwrap().stats().restarts(), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn returned_error_is_a_failure() {
    let log = Log::default();
    let sys = System::start(three(Strategy::OneForOne, &log), Clock::realtime())
        .await
        .unwrap();
    tell(&sys, "/root/c", Msg::Fail).await;
    log.wait_for("start c", 2).await;
    assert!(sys.dead_letters().is_empty());
    assert_eq!(sys.addr("/root/c").unwrap().stats().restarts(), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn permanent_child_restarted_after_normal_exit() {
    let log = Log::default();
    let sys = System::start(three(Strategy::OneForOne, &log), Clock::realtime())
        .await
        .unwrap();
    tell(&sys, "/root/a", Msg::Exit).await;
    log.wait_for("start a", 2).await;
    assert!(log
        .entries()
        .contains(&"restarted a: exited normally".to_string()));
    sys.shutdown().await.unwrap();
}

fn with_restart(restart: Restart, strategy: Strategy, log: &Log) -> SupervisorSpec<Msg> {
    SupervisorSpec::new("root")
        .strategy(strategy)
        .intensity(10, Duration::from_secs(60))
        .child(ChildSpec::worker("a", 16, Probe::spec("a", log)))
        .child(ChildSpec::worker("t", 16, Probe::spec("t", log)).restart(restart))
        .child(ChildSpec::worker("c", 16, Probe::spec("c", log)))
}

#[tokio::test]
async fn transient_child_not_restarted_after_normal_exit() {
    let log = Log::default();
    let sys = System::start(
        with_restart(Restart::Transient, Strategy::OneForOne, &log),
        Clock::realtime(),
    )
    .await
    .unwrap();
    tell(&sys, "/root/t", Msg::Exit).await;
    log.wait_for("stop t", 1).await;
    // Give a wrong restart every chance to happen.
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(log.count("start t"), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn transient_child_restarted_after_failure() {
    let log = Log::default();
    let sys = System::start(
        with_restart(Restart::Transient, Strategy::OneForOne, &log),
        Clock::realtime(),
    )
    .await
    .unwrap();
    tell(&sys, "/root/t", Msg::Fail).await;
    log.wait_for("start t", 2).await;
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn temporary_child_never_restarted() {
    let log = Log::default();
    // Not after its own failure...
    let sys = System::start(
        with_restart(Restart::Temporary, Strategy::OneForOne, &log),
        Clock::realtime(),
    )
    .await
    .unwrap();
    tell(&sys, "/root/t", Msg::Fail).await;
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(log.count("start t"), 1);
    sys.shutdown().await.unwrap();
    // ...nor when a sibling's failure restarts everyone under one_for_all.
    let log = Log::default();
    let sys = System::start(
        with_restart(Restart::Temporary, Strategy::OneForAll, &log),
        Clock::realtime(),
    )
    .await
    .unwrap();
    tell(&sys, "/root/a", Msg::Fail).await;
    log.wait_for("start c", 2).await;
    assert_eq!(log.count("start t"), 1);
    assert_eq!(log.count("stop t"), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn intensity_exceeded_escalates_to_parent() {
    let log = Log::default();
    let inner = SupervisorSpec::new("mobile")
        .intensity(1, Duration::from_secs(60))
        .child(ChildSpec::worker("x", 16, Probe::spec("x", &log)))
        .child(ChildSpec::worker("y", 16, Probe::spec("y", &log)));
    let root = SupervisorSpec::new("root")
        .intensity(5, Duration::from_secs(60))
        .child(ChildSpec::worker("a", 16, Probe::spec("a", &log)))
        .child(ChildSpec::supervisor(inner));
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    assert_eq!(log.entries(), ["start a", "start x", "start y"]);
    tell(&sys, "/root/mobile/y", Msg::Fail).await;
    log.wait_for("start y", 2).await;
    // The second failure within the period exceeds an intensity of 1.
    tell(&sys, "/root/mobile/y", Msg::Fail).await;
    log.wait_for("start y", 3).await;
    log.wait_for("start x", 2).await;
    let got: Vec<String> = log.entries().into_iter().skip(6).collect();
    // mobile stopped its remaining child (x) and failed; root restarted it
    // as a whole, so both children start afresh; `a` was not touched.
    assert_eq!(got, ["stop y", "stop x", "start x", "start y"]);
    assert_eq!(log.count("start a"), 1);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn restarts_outside_the_period_do_not_escalate() {
    let log = Log::default();
    let (clock, driver) = Clock::lockstep();
    let spec = SupervisorSpec::new("root")
        .intensity(1, Duration::from_secs(1))
        .child(ChildSpec::worker("a", 16, Probe::spec("a", &log)));
    let sys = System::start(spec, clock).await.unwrap();
    for k in 0..5u64 {
        // Each failure comes 2 s (simulated) after the last: never two in 1 s.
        driver.advance_to(Duration::from_secs(2 * k));
        tell(&sys, "/root/a", Msg::Fail).await;
        log.wait_for("start a", k as usize + 2).await;
    }
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn root_giving_up_ends_the_system_with_the_reason() {
    let log = Log::default();
    let spec = SupervisorSpec::new("root")
        .intensity(0, Duration::from_secs(60))
        .child(ChildSpec::worker("a", 16, Probe::spec("a", &log)))
        .child(ChildSpec::worker("b", 16, Probe::spec("b", &log)));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    sys.addr("/root/b").unwrap().tell(Msg::Fail).await.unwrap();
    let err = tokio::time::timeout(Duration::from_secs(5), sys.wait())
        .await
        .expect("the root gives up");
    let Err(SystemError::RootGaveUp(reason)) = err else {
        panic!("expected the root to give up, got {err:?}");
    };
    assert!(
        reason.contains("/root: reached max restart intensity"),
        "{reason}"
    );
    assert!(
        reason.contains("/root/b: handling `Fail`: asked to fail"),
        "{reason}"
    );
    assert_eq!(log.entries(), ["start a", "start b", "stop b", "stop a"]);
}

#[tokio::test]
async fn messages_sent_during_restart_are_delivered() {
    let log = Log::default();
    let slow_log = log.clone();
    let spec = SupervisorSpec::new("root")
        .intensity(10, Duration::from_secs(60))
        .child(ChildSpec::worker("a", 64, move || {
            // A slow factory: the restart takes a while, and the test keeps
            // sending meanwhile.
            std::thread::sleep(Duration::from_millis(5));
            Probe {
                name: "a",
                log: slow_log.clone(),
                stop_delay: Duration::ZERO,
            }
        }));
    let sys = System::start(spec, Clock::realtime()).await.unwrap();
    let a = sys.addr("/root/a").unwrap();
    a.tell(Msg::Fail).await.unwrap();
    for n in 0..20 {
        a.tell(Msg::Ping(n)).await.unwrap();
    }
    for n in 0..20 {
        log.wait_for(&format!("a got {n}"), 1).await;
    }
    assert_eq!(log.count("start a"), 2);
    sys.shutdown().await.unwrap();
}

#[tokio::test]
async fn restarted_hook_receives_the_failure_reason() {
    let log = Log::default();
    let sys = System::start(three(Strategy::OneForOne, &log), Clock::realtime())
        .await
        .unwrap();
    tell(&sys, "/root/a", Msg::Panic).await;
    log.wait_for("start a", 2).await;
    assert!(
        log.entries()
            .contains(&"restarted a: panicked handling `Panic`: boom in a".to_string()),
        "{:?}",
        log.entries()
    );
    sys.shutdown().await.unwrap();
}
