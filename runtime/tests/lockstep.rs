//! A small actor system run twice in lockstep with the same seed gives the
//! same ordered event log, message for message; another seed does not.

use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use runtime::clock::{handshake, ReplyPort};
use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Route, RouteFrom, SupervisorSpec,
    System,
};

#[derive(Debug)]
enum Msg {
    /// From the simulator: a range measurement at time t.
    Tick(Duration, f64),
    Reading(Duration, f64),
    Command(Duration, f64),
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Tick(..) => "Tick",
            Msg::Reading(..) => "Reading",
            Msg::Command(..) => "Command",
        }
    }
}

type Log = Arc<Mutex<Vec<String>>>;

fn log(l: &Log, t: Duration, who: &str, what: String) {
    l.lock()
        .unwrap()
        .push(format!("{:>6}ms {who}: {what}", t.as_millis()));
}

/// Adds seeded noise to the simulator's range and passes it on.
struct Sensor {
    rng: ChaCha8Rng,
    log: Log,
}

impl Actor for Sensor {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Tick(t, range) = msg {
            let noisy = range + self.rng.gen_range(-0.05..0.05);
            log(&self.log, t, "sensor", format!("{:x}", noisy.to_bits()));
            ctx.send(Msg::Reading(t, noisy))
                .await
                .map_err(Failure::new)?;
        }
        Ok(Flow::Continue)
    }
}

/// Turns readings into speed commands, with its own seeded jitter.
struct Planner {
    rng: ChaCha8Rng,
    log: Log,
}

impl Actor for Planner {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Reading(t, r) = msg {
            let v = (r - 0.5).clamp(0.0, 1.0) * self.rng.gen_range(0.9..1.1);
            log(&self.log, t, "planner", format!("{:x}", v.to_bits()));
            ctx.send(Msg::Command(t, v)).await.map_err(Failure::new)?;
        }
        Ok(Flow::Continue)
    }
}

/// Hands the command back to the simulator, closing the tick.
struct Controller {
    port: ReplyPort<f64>,
    log: Log,
}

impl Actor for Controller {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Command(t, v) = msg {
            log(&self.log, t, "controller", format!("{:x}", v.to_bits()));
            self.port.reply(t, v);
        }
        Ok(Flow::Continue)
    }
}

/// Wakes every 250 ms of simulated time.
struct Watchdog {
    log: Log,
}

impl Actor for Watchdog {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        let (clock, log) = (ctx.clock().clone(), Arc::clone(&self.log));
        tokio::spawn(async move {
            loop {
                clock.sleep(Duration::from_millis(250)).await;
                let t = clock.now();
                log.lock()
                    .unwrap()
                    .push(format!("{:>6}ms watchdog", t.as_millis()));
            }
        });
        Ok(())
    }
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

/// Runs 200 steps of 50 ms with this seed and returns the event log and the
/// commands the simulator received.
fn run(seed: u64) -> (Vec<String>, Vec<f64>) {
    let events: Log = Arc::default();
    let (clock, driver) = Clock::lockstep();
    let (mut sim, port) = handshake::<f64>(driver, Duration::from_secs(10));
    let (addr_tx, addr_rx) = mpsc::channel();
    let (done_tx, done_rx) = tokio::sync::oneshot::channel::<()>();
    let l = Arc::clone(&events);
    let actors = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        rt.block_on(async move {
            let (l1, l2, l3, l4) = (l.clone(), l.clone(), l.clone(), l.clone());
            let spec = SupervisorSpec::new("root")
                .child(ChildSpec::worker("sensor", 8, move || Sensor {
                    rng: ChaCha8Rng::seed_from_u64(seed),
                    log: l1.clone(),
                }))
                .child(ChildSpec::worker("planner", 8, move || Planner {
                    rng: ChaCha8Rng::seed_from_u64(seed ^ 0xA5A5),
                    log: l2.clone(),
                }))
                .child(ChildSpec::worker("controller", 8, move || Controller {
                    port: port.clone(),
                    log: l3.clone(),
                }))
                .child(ChildSpec::worker("watchdog", 8, move || Watchdog {
                    log: l4.clone(),
                }))
                .router(|m, from| match (m, from) {
                    (Msg::Reading(..), RouteFrom::Child(0)) => Route::Child(1),
                    (Msg::Command(..), RouteFrom::Child(1)) => Route::Child(2),
                    _ => Route::Drop,
                });
            let sys = System::start(spec, clock).await.unwrap();
            addr_tx.send(sys.addr("/root/sensor").unwrap()).unwrap();
            let _ = done_rx.await;
            sys.shutdown().await.unwrap();
        });
    });
    let sensor = addr_rx.recv().unwrap();
    let mut commands = Vec::new();
    for k in 0..200u64 {
        let t = Duration::from_millis(50 * k);
        let range = 1.0 + (k as f64 * 0.1).sin();
        let replies = sim
            .step(
                t,
                |tick| tick.deliver(&sensor, Msg::Tick(tick.time(), range)),
                1,
            )
            .unwrap();
        commands.extend(replies);
    }
    done_tx.send(()).unwrap();
    actors.join().unwrap();
    let events = events.lock().unwrap().clone();
    (events, commands)
}

#[test]
fn same_seed_and_lockstep_config_give_the_same_run() {
    let (log_a, cmd_a) = run(7);
    let (log_b, cmd_b) = run(7);
    // 200 ticks × 3 actors, plus the watchdog every 250 ms over 9.95 s.
    assert_eq!(log_a.len(), 200 * 3 + 39, "{:?}", &log_a[..10]);
    assert_eq!(cmd_a.len(), 200);
    assert_eq!(log_a, log_b);
    assert_eq!(
        cmd_a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        cmd_b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // The comparison can fail: another seed gives another run.
    let (log_c, _) = run(8);
    assert_ne!(log_a, log_c);
}
