//! A topic with several subscribers: a router that fans one message out to
//! several children (some behind a sub-supervisor) delivers a copy to each,
//! in order, in the sender's own task; a message that cannot be copied is a
//! dead letter, not a silent drop.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, RouteFrom, SupervisorSpec, System,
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
