//! A topic with several subscribers: a router that fans one message out to
//! several children (some behind a sub-supervisor) delivers a copy to each,
//! in order, in the sender's own task; a message that cannot be copied is a
//! dead letter, not a silent drop.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Route, RouteFrom, SupervisorSpec,
    System,
};

#[derive(Debug, Clone, PartialEq)]
enum Msg {
    /// The publisher sends this many numbers.
    Publish(u32),
    /// A number on the topic.
    Number(u32),
    /// A number that cannot be copied.
    Single(u32),
}

impl Message for Msg {
    fn duplicate(&self) -> Option<Self> {
        match self {
            Msg::Single(_) => None,
            other => Some(other.clone()),
        }
    }
}

type Seen = Arc<Mutex<Vec<(String, u32)>>>;

struct Publisher;

impl Actor for Publisher {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Publish(n) = msg {
            for k in 0..n {
                ctx.send(Msg::Number(k)).await.map_err(Failure::new)?;
            }
            let single = ctx.send(Msg::Single(99)).await;
            assert!(
                single.is_err(),
                "a message without duplicate cannot fan out"
            );
        }
        Ok(Flow::Continue)
    }
}

struct Subscriber(Seen);

impl Actor for Subscriber {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Number(k) | Msg::Single(k) = msg {
            self.0.lock().unwrap().push((ctx.path().to_string(), k));
        }
        Ok(Flow::Continue)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fanned_out_message_reaches_every_subscriber_in_order() {
    let seen: Seen = Arc::default();
    let (a, b, c) = (seen.clone(), seen.clone(), seen.clone());
    let inner = SupervisorSpec::new("inner")
        .child(ChildSpec::worker("c", 64, move || Subscriber(c.clone())))
        .routes(|names| {
            let c = names.child("c")?;
            Ok(move |_: &Msg, _| c)
        });
    let root = SupervisorSpec::new("root")
        .child(ChildSpec::worker("publisher", 8, || Publisher))
        .child(ChildSpec::worker("a", 64, move || Subscriber(a.clone())))
        .child(ChildSpec::worker("b", 64, move || Subscriber(b.clone())))
        .child(ChildSpec::supervisor(inner))
        .routes(|names| {
            let topic = names.children(&["a", "b", "inner"])?;
            let publisher = names.child("publisher")?;
            Ok(move |m: &Msg, from: RouteFrom| match (m, from) {
                (Msg::Publish(_), _) => publisher,
                _ => topic,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    sys.addr("/root/publisher")
        .unwrap()
        .tell(Msg::Publish(20))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let seen = seen.lock().unwrap().clone();
    for who in ["/root/a", "/root/b", "/root/inner/c"] {
        let got: Vec<u32> = seen
            .iter()
            .filter(|(p, _)| p == who)
            .map(|&(_, k)| k)
            .collect();
        assert_eq!(got, (0..20).collect::<Vec<_>>(), "{who}");
    }
    assert!(sys
        .dead_letters()
        .iter()
        .any(|d| d.reason.contains("duplicate")));
    sys.shutdown().await.unwrap();
}

#[test]
fn a_fan_out_to_an_unknown_child_fails_the_start() {
    let root = SupervisorSpec::<Msg>::new("root")
        .child(ChildSpec::worker("a", 8, || Publisher))
        .routes(|names| {
            let topic = names.children(&["a", "nobody"])?;
            Ok(move |_: &Msg, _| topic)
        });
    let rt = tokio::runtime::Runtime::new().unwrap();
    let r = rt.block_on(System::start(root, Clock::realtime()));
    assert!(r.is_err());
}

/// Publishes `n` numbers with `send` or `try_send` when told, and keeps
/// what each send returned.
struct Recording {
    try_send: bool,
    results: Arc<Mutex<Vec<Result<(), String>>>>,
}

impl Actor for Recording {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Publish(n) = msg {
            for k in 0..n {
                let r = if self.try_send {
                    ctx.try_send(Msg::Number(k))
                } else {
                    ctx.send(Msg::Number(k)).await
                };
                self.results
                    .lock()
                    .unwrap()
                    .push(r.map_err(|e| e.to_string()));
            }
        }
        Ok(Flow::Continue)
    }
}

/// Stops at its first message: a temporary child that will not run again.
struct Quitter;

impl Actor for Quitter {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, _: Msg, _: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Stop)
    }
}

/// Takes one message and then sits on it: its mailbox fills.
struct Stuck;

impl Actor for Stuck {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, _: Msg, _: &mut Context<Msg>) -> Result<Flow, Failure> {
        tokio::time::sleep(Duration::from_secs(30)).await;
        Ok(Flow::Continue)
    }
}

fn numbers(seen: &Seen, who: &str) -> Vec<u32> {
    seen.lock()
        .unwrap()
        .iter()
        .filter(|(p, _)| p == who)
        .map(|&(_, k)| k)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fan_out_past_a_dead_subscriber_still_reaches_the_ones_after_it() {
    let seen: Seen = Arc::default();
    let results = Arc::new(Mutex::new(Vec::new()));
    let (b, c, r) = (seen.clone(), seen.clone(), results.clone());
    let root = SupervisorSpec::new("root")
        .child(ChildSpec::worker("publisher", 8, move || Recording {
            try_send: false,
            results: r.clone(),
        }))
        .child(ChildSpec::worker("dead", 8, || Quitter).restart(runtime::Restart::Temporary))
        .child(ChildSpec::worker("b", 64, move || Subscriber(b.clone())))
        .child(ChildSpec::worker("c", 64, move || Subscriber(c.clone())))
        .routes(|names| {
            let topic = names.children(&["dead", "b", "c"])?;
            let publisher = names.child("publisher")?;
            Ok(move |m: &Msg, _: RouteFrom| match m {
                Msg::Publish(_) => publisher,
                _ => topic,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    // The first subscriber stops for good: its mailbox closes.
    sys.addr("/root/dead")
        .unwrap()
        .tell(Msg::Number(0))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    sys.addr("/root/publisher")
        .unwrap()
        .tell(Msg::Publish(10))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    // Delivery stopped at the dead one before: b and c got nothing.
    for who in ["/root/b", "/root/c"] {
        assert_eq!(numbers(&seen, who), (0..10).collect::<Vec<_>>(), "{who}");
    }
    // Each send says a copy was lost, and each lost copy is a dead letter.
    let results = results.lock().unwrap().clone();
    assert_eq!(results.len(), 10);
    assert!(results
        .iter()
        .all(|r| r.as_ref().is_err_and(|e| e.contains("closed"))));
    assert!(
        sys.dead_letters()
            .iter()
            .filter(|d| d.path == "/root/dead")
            .count()
            >= 10
    );
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fan_out_into_a_branch_that_drops_it_or_a_bit_beyond_the_children_still_reaches_the_rest()
{
    let seen: Seen = Arc::default();
    let results = Arc::new(Mutex::new(Vec::new()));
    let (a, b, r) = (seen.clone(), seen.clone(), results.clone());
    // A sub-supervisor whose router drops numbers.
    let inner = SupervisorSpec::new("inner")
        .child(ChildSpec::worker("x", 8, || Quitter))
        .router(|_: &Msg, _| Route::Drop);
    let root = SupervisorSpec::new("root")
        .child(ChildSpec::worker("publisher", 8, move || Recording {
            try_send: false,
            results: r.clone(),
        }))
        .child(ChildSpec::supervisor(inner))
        .child(ChildSpec::worker("a", 64, move || Subscriber(a.clone())))
        .child(ChildSpec::worker("b", 64, move || Subscriber(b.clone())))
        // A hand-written mask: the inner supervisor, a, b, and bits 4..64
        // that name no child.
        .router(|m: &Msg, _| match m {
            Msg::Publish(_) => Route::Child(0),
            _ => Route::Many(!0b1),
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    sys.addr("/root/publisher")
        .unwrap()
        .tell(Msg::Publish(5))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    // Nobody got anything before: one bad branch failed the whole fan-out.
    for who in ["/root/a", "/root/b"] {
        assert_eq!(numbers(&seen, who), (0..5).collect::<Vec<_>>(), "{who}");
    }
    let results = results.lock().unwrap().clone();
    assert!(results.iter().all(|r| r
        .as_ref()
        .is_err_and(|e| e.contains("dropped by the router of /root/inner"))));
    let dead = sys.dead_letters();
    assert!(dead.iter().any(|d| d.reason.contains("does not exist")));
    assert!(dead.iter().any(|d| d.reason.contains("/root/inner")));
    sys.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_try_send_fan_out_past_a_full_subscriber_still_reaches_the_others() {
    let seen: Seen = Arc::default();
    let results = Arc::new(Mutex::new(Vec::new()));
    let (b, r) = (seen.clone(), results.clone());
    let root = SupervisorSpec::new("root")
        .child(ChildSpec::worker("publisher", 8, move || Recording {
            try_send: true,
            results: r.clone(),
        }))
        .child(ChildSpec::worker("stuck", 1, || Stuck).shutdown(Duration::from_millis(100)))
        .child(ChildSpec::worker("b", 64, move || Subscriber(b.clone())))
        .routes(|names| {
            let topic = names.children(&["stuck", "b"])?;
            let publisher = names.child("publisher")?;
            Ok(move |m: &Msg, _: RouteFrom| match m {
                Msg::Publish(_) => publisher,
                _ => topic,
            })
        });
    let sys = System::start(root, Clock::realtime()).await.unwrap();
    sys.addr("/root/publisher")
        .unwrap()
        .tell(Msg::Publish(20))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    // The stuck subscriber takes one and holds one; b gets all twenty.
    assert_eq!(numbers(&seen, "/root/b"), (0..20).collect::<Vec<_>>());
    let full = results
        .lock()
        .unwrap()
        .iter()
        .filter(|r| r.as_ref().is_err_and(|e| e.contains("full")))
        .count();
    assert!(full >= 18, "{full}");
    sys.shutdown().await.unwrap();
}
