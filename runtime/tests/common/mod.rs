//! A probe actor that writes what happens to it into a shared log.

#![allow(dead_code, unreachable_pub)]

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use runtime::{Actor, Context, Failure, Flow, Message, Reply};

#[derive(Debug)]
pub enum Msg {
    Ping(u32),
    /// Addressed to a named sibling, through the supervisor's router.
    To(&'static str, u32),
    Fail,
    Panic,
    Exit,
    Ask(u32, Reply<u32>),
    /// Blocks the handler for this long (wall time).
    Stall(Duration),
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Ping(_) => "Ping",
            Msg::To(..) => "To",
            Msg::Fail => "Fail",
            Msg::Panic => "Panic",
            Msg::Exit => "Exit",
            Msg::Ask(..) => "Ask",
            Msg::Stall(_) => "Stall",
        }
    }
}

#[derive(Clone, Default)]
pub struct Log(Arc<Mutex<Vec<String>>>);

impl Log {
    pub fn push(&self, s: impl Into<String>) {
        self.0.lock().unwrap().push(s.into());
    }

    pub fn entries(&self) -> Vec<String> {
        self.0.lock().unwrap().clone()
    }

    pub fn count(&self, entry: &str) -> usize {
        self.entries().iter().filter(|e| *e == entry).count()
    }

    /// Waits (wall time, at most 5 s) until `entry` appears `n` times.
    pub async fn wait_for(&self, entry: &str, n: usize) {
        let until = Instant::now() + Duration::from_secs(5);
        while self.count(entry) < n {
            assert!(
                Instant::now() < until,
                "timed out waiting for {n}× `{entry}`; log: {:?}",
                self.entries()
            );
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }

    pub fn clear(&self) {
        self.0.lock().unwrap().clear();
    }
}

pub struct Probe {
    pub name: &'static str,
    pub log: Log,
    /// How long `stopping` takes.
    pub stop_delay: Duration,
}

impl Probe {
    pub fn spec(name: &'static str, log: &Log) -> impl Fn() -> Probe + Send + Sync + 'static {
        let log = log.clone();
        move || Probe {
            name,
            log: log.clone(),
            stop_delay: Duration::ZERO,
        }
    }
}

impl Actor for Probe {
    type Routed = Msg;
    type Msg = Msg;

    async fn started(&mut self, _ctx: &mut Context<Msg>) -> Result<(), Failure> {
        self.log.push(format!("start {}", self.name));
        Ok(())
    }

    async fn restarted(
        &mut self,
        reason: &Failure,
        _ctx: &mut Context<Msg>,
    ) -> Result<(), Failure> {
        self.log.push(format!("restarted {}: {reason}", self.name));
        Ok(())
    }

    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Ping(n) => self.log.push(format!("{} got {n}", self.name)),
            Msg::To(to, n) if to == self.name => self.log.push(format!("{} got {n}", self.name)),
            Msg::To(to, n) => {
                if let Err(e) = ctx.send(Msg::To(to, n)).await {
                    self.log.push(format!("{} could not send: {e}", self.name));
                }
            }
            Msg::Fail => return Err(Failure::new("asked to fail")),
            Msg::Panic => panic!("boom in {}", self.name),
            Msg::Exit => return Ok(Flow::Stop),
            Msg::Ask(n, reply) => reply.send(n * 2),
            Msg::Stall(d) => std::thread::sleep(d),
        }
        Ok(Flow::Continue)
    }

    async fn stopping(&mut self, _ctx: &mut Context<Msg>) {
        if !self.stop_delay.is_zero() {
            tokio::time::sleep(self.stop_delay).await;
        }
        self.log.push(format!("stop {}", self.name));
    }
}
