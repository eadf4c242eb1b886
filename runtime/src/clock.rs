//! The clock every timer goes through, and the lockstep tick handshake.
//!
//! [`Clock::realtime`] follows the wall clock. [`Clock::lockstep`] is
//! simulated time: it stands still until the simulator calls
//! [`LockstepDriver::advance_to`], which moves it and wakes, in deadline
//! order, every sleeper that is due.
//!
//! # The tick handshake
//!
//! The simulator runs on its own OS thread, outside tokio. One step at
//! simulated time `t` goes like this ([`SimSide::step`]):
//!
//! 1. The simulator advances the lockstep clock to `t`. Timers due by `t`
//!    fire.
//! 2. The step's wall-clock deadline starts. The simulator publishes the
//!    sensor frames stamped `t` with [`Tick::deliver`] into the mailboxes of
//!    the actors that consume them; a mailbox that stays full past the
//!    deadline, or that has closed because the tree gave up, is an error,
//!    never a hang.
//! 3. It waits on a channel until every participant has sent its
//!    reply for `t` (a velocity command, say) through its [`ReplyPort`].
//!    Replies stamped with an earlier tick are stale and skipped. The same
//!    deadline turns a participant that never answers into an error.
//! 4. Only then does it integrate the world to the next step.
//!
//! A simulator that drives a current-thread runtime itself (the launcher's
//! bridge does, so that the whole tree runs on its thread) does the same
//! from inside `Runtime::block_on`: [`Tick::deliver_async`] to publish and
//! [`SimSide::replies`] to wait, which let the actors run meanwhile.
//!
//! Nothing here relies on tokio's paused clock, which would advance on its
//! own whenever the runtime is idle, including while the simulator thread is
//! still computing. For runs that must repeat message for message, drive the
//! actors with a current-thread tokio runtime: with one thread and
//! simulated time, the order in which tasks run depends only on the messages.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot};

/// Simulated or wall-clock time, as a duration since the clock's start.
#[derive(Clone, Debug)]
pub struct Clock(Kind);

#[derive(Clone, Debug)]
enum Kind {
    Realtime(Instant),
    Lockstep(Arc<Lockstep>),
}

#[derive(Debug, Default)]
struct Lockstep {
    state: Mutex<LockstepState>,
}

/// Pending lockstep sleeps, by deadline and then by registration order so
/// that equal deadlines wake first-come first-served. A sleep that ends
/// early (a timeout whose future finished first) removes its own entry, so
/// the map holds only sleeps still waiting.
#[derive(Debug, Default)]
struct LockstepState {
    now: Duration,
    seq: u64,
    timers: BTreeMap<(Duration, u64), oneshot::Sender<()>>,
}

/// Removes a lockstep sleep's timer if the sleep is dropped before it fires.
struct TimerEntry<'a> {
    lockstep: &'a Lockstep,
    key: Option<(Duration, u64)>,
}

impl Drop for TimerEntry<'_> {
    fn drop(&mut self) {
        if let (Some(key), Ok(mut s)) = (self.key.take(), self.lockstep.state.lock()) {
            s.timers.remove(&key);
        }
    }
}

impl Clock {
    /// Wall-clock time, starting now.
    pub fn realtime() -> Self {
        Self(Kind::Realtime(Instant::now()))
    }

    /// Simulated time starting at zero, and the driver that advances it.
    pub fn lockstep() -> (Self, LockstepDriver) {
        let shared = Arc::new(Lockstep::default());
        (
            Self(Kind::Lockstep(Arc::clone(&shared))),
            LockstepDriver(shared),
        )
    }

    /// True for simulated time.
    pub fn is_lockstep(&self) -> bool {
        matches!(self.0, Kind::Lockstep(_))
    }

    /// Time since the clock started.
    pub fn now(&self) -> Duration {
        match &self.0 {
            Kind::Realtime(origin) => origin.elapsed(),
            Kind::Lockstep(l) => l.state.lock().map(|s| s.now).unwrap_or_default(),
        }
    }

    /// Waits until the clock reads at least `t`. A `t` too far ahead to be
    /// represented (such as `Duration::MAX`) waits for ever.
    pub async fn sleep_until(&self, t: Duration) {
        match &self.0 {
            Kind::Realtime(origin) => match origin.checked_add(t) {
                Some(at) => tokio::time::sleep_until(at.into()).await,
                None => std::future::pending().await,
            },
            Kind::Lockstep(l) => {
                let (key, rx) = {
                    let Ok(mut s) = l.state.lock() else { return };
                    if s.now >= t {
                        return;
                    }
                    let (wake, rx) = oneshot::channel();
                    s.seq += 1;
                    let key = (t, s.seq);
                    s.timers.insert(key, wake);
                    (key, rx)
                };
                let mut entry = TimerEntry {
                    lockstep: l,
                    key: Some(key),
                };
                let _ = rx.await;
                // Fired: `advance_to` already took the entry out.
                entry.key = None;
            }
        }
    }

    /// Waits for `d` on this clock (saturating: `Duration::MAX` waits for
    /// ever).
    pub async fn sleep(&self, d: Duration) {
        self.sleep_until(self.now().saturating_add(d)).await;
    }

    /// Runs `fut`, giving up after `d` on this clock.
    pub async fn timeout<F: Future>(&self, d: Duration, fut: F) -> Option<F::Output> {
        tokio::select! {
            biased;
            v = fut => Some(v),
            _ = self.sleep(d) => None,
        }
    }
}

/// The simulator's handle on a lockstep clock.
#[derive(Debug, Clone)]
pub struct LockstepDriver(Arc<Lockstep>);

impl LockstepDriver {
    /// Moves simulated time to `t` (never backwards) and wakes every timer
    /// due by then, earliest first.
    pub fn advance_to(&self, t: Duration) {
        let due = {
            let Ok(mut s) = self.0.state.lock() else {
                return;
            };
            if t > s.now {
                s.now = t;
            }
            let now = s.now;
            let mut due = Vec::new();
            while s.timers.first_key_value().is_some_and(|(k, _)| k.0 <= now) {
                if let Some((_, wake)) = s.timers.pop_first() {
                    due.push(wake);
                }
            }
            due
        };
        for wake in due {
            let _ = wake.send(());
        }
    }

    /// The current simulated time.
    pub fn now(&self) -> Duration {
        self.0.state.lock().map(|s| s.now).unwrap_or_default()
    }

    /// Sleeps still waiting on the clock.
    pub fn pending_timers(&self) -> usize {
        self.0.state.lock().map(|s| s.timers.len()).unwrap_or(0)
    }
}

/// Where an actor sends its reply for a tick. Cloneable; handed to the
/// actors that take part in the handshake through their configuration.
#[derive(Debug, Clone)]
pub struct ReplyPort<R>(mpsc::UnboundedSender<(Duration, R)>);

impl<R> ReplyPort<R> {
    /// Replies for tick `t`. Never blocks: the channel is unbounded, and the
    /// simulator drains it every step.
    pub fn reply(&self, t: Duration, value: R) {
        let _ = self.0.send((t, value));
    }
}

/// Why a lockstep step failed.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum HandshakeError {
    /// Some participant did not reply for the tick in time.
    #[error("tick at {tick:?}: {got} of {expected} replies within {deadline:?} of wall time")]
    MissingReplies {
        /// The tick.
        tick: Duration,
        /// Replies received.
        got: usize,
        /// Replies expected.
        expected: usize,
        /// The wall-clock deadline.
        deadline: Duration,
    },
    /// Every reply port was dropped: the actors are gone.
    #[error("tick at {0:?}: the actors have shut down")]
    Disconnected(Duration),
    /// A frame could not be published before the step's deadline: the
    /// consumer's mailbox stayed full.
    #[error("tick at {tick:?}: the mailbox of {path} stayed full for {deadline:?} of wall time")]
    PublishTimedOut {
        /// The tick.
        tick: Duration,
        /// The consumer.
        path: String,
        /// The wall-clock deadline.
        deadline: Duration,
    },
    /// A frame could not be published at all: the consumer will not run
    /// again (the tree gave up or shut down).
    #[error("tick at {tick:?}: could not publish to {path}: {reason}")]
    Undeliverable {
        /// The tick.
        tick: Duration,
        /// The consumer.
        path: String,
        /// Why.
        reason: String,
    },
}

/// One step in progress: its simulated time, and its wall-clock deadline
/// for publishing frames and gathering replies.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    time: Duration,
    deadline: Duration,
    until: Option<Instant>,
}

impl Tick {
    /// The step's simulated time.
    pub fn time(&self) -> Duration {
        self.time
    }

    /// The wall-clock instant the step gives up at (`None`: never).
    pub fn until(&self) -> Option<Instant> {
        self.until
    }

    /// Publishes `msg` into `addr`'s mailbox, waiting for room no later
    /// than the step's deadline. From the simulator's own thread, outside
    /// the runtime.
    pub fn deliver<M: crate::Message>(
        &self,
        addr: &crate::Addr<M>,
        msg: M,
    ) -> Result<(), HandshakeError> {
        addr.blocking_tell_until(msg, self.until)
            .map_err(|e| self.refused(addr, e))
    }

    /// [`Tick::deliver`] from inside the runtime (a step the simulator
    /// drives with `Runtime::block_on`): waiting for room lets the actors
    /// run, which on a current-thread runtime is the only way room is made.
    ///
    /// The deadline is a tokio timer: the runtime needs its time driver
    /// (`enable_time` or `enable_all`), or tokio panics saying so.
    pub async fn deliver_async<M: crate::Message>(
        &self,
        addr: &crate::Addr<M>,
        msg: M,
    ) -> Result<(), HandshakeError> {
        let sent = match self.until {
            Some(until) => match tokio::time::timeout_at(until.into(), addr.tell(msg)).await {
                Ok(sent) => sent,
                Err(_) => return Err(self.timed_out(addr.path())),
            },
            None => addr.tell(msg).await,
        };
        sent.map_err(|e| self.refused(addr, e))
    }

    fn timed_out(&self, path: &str) -> HandshakeError {
        HandshakeError::PublishTimedOut {
            tick: self.time,
            path: path.to_string(),
            deadline: self.deadline,
        }
    }

    fn refused<M: crate::Message>(
        &self,
        addr: &crate::Addr<M>,
        e: crate::TellError<M>,
    ) -> HandshakeError {
        match e {
            crate::TellError::Full { .. } => self.timed_out(addr.path()),
            e => HandshakeError::Undeliverable {
                tick: self.time,
                path: addr.path().to_string(),
                reason: e.to_string(),
            },
        }
    }
}

/// The simulator thread's end of the handshake.
#[derive(Debug)]
pub struct SimSide<R> {
    driver: LockstepDriver,
    replies: mpsc::UnboundedReceiver<(Duration, R)>,
    deadline: Duration,
}

/// A lockstep handshake: the simulator's side, and the port actors reply on.
/// `deadline` is the wall time a step may wait for replies.
pub fn handshake<R>(driver: LockstepDriver, deadline: Duration) -> (SimSide<R>, ReplyPort<R>) {
    let (tx, rx) = mpsc::unbounded_channel();
    (
        SimSide {
            driver,
            replies: rx,
            deadline,
        },
        ReplyPort(tx),
    )
}

impl<R> SimSide<R> {
    /// One step at simulated time `t`: advance the clock, `publish` the
    /// frames for `t` (through [`Tick::deliver`]), then wait for `expected`
    /// replies stamped `t`. Publishing and waiting share one deadline.
    pub fn step(
        &mut self,
        t: Duration,
        publish: impl FnOnce(&Tick) -> Result<(), HandshakeError>,
        expected: usize,
    ) -> Result<Vec<R>, HandshakeError> {
        let mut got = Vec::with_capacity(expected);
        if expected == 0 {
            self.driver.advance_to(t);
            let tick = Tick {
                time: t,
                deadline: self.deadline,
                until: Instant::now().checked_add(self.deadline),
            };
            publish(&tick)?;
            return Ok(got);
        }
        match self.step_until(t, publish, |r| {
            got.push(r);
            got.len() >= expected
        }) {
            Ok(()) => Ok(got),
            Err(HandshakeError::MissingReplies { tick, deadline, .. }) => {
                Err(HandshakeError::MissingReplies {
                    tick,
                    got: got.len(),
                    expected,
                    deadline,
                })
            }
            Err(e) => Err(e),
        }
    }

    /// One step at simulated time `t`, like [`SimSide::step`], but the
    /// caller decides when the tick is complete: every reply stamped `t` is
    /// handed to `accept`, which returns true once it has all it waits for
    /// (a reply from each participant, say). `Err(MissingReplies)` reports
    /// how many replies came.
    pub fn step_until(
        &mut self,
        t: Duration,
        publish: impl FnOnce(&Tick) -> Result<(), HandshakeError>,
        accept: impl FnMut(R) -> bool,
    ) -> Result<(), HandshakeError> {
        let tick = self.begin(t);
        self.phase(&tick, publish, accept)
    }

    /// Starts the step at simulated time `t`: advances the clock and starts
    /// the step's deadline. Then run its phases with [`SimSide::phase`].
    pub fn begin(&self, t: Duration) -> Tick {
        self.driver.advance_to(t);
        Tick {
            time: t,
            deadline: self.deadline,
            until: Instant::now().checked_add(self.deadline),
        }
    }

    /// One phase of a step begun with [`SimSide::begin`]: `publish`, then
    /// hand every reply stamped with the tick's time to `accept` until it
    /// returns true. A step may have several phases (a pipeline whose later
    /// stages consume the earlier ones' output); all share its deadline.
    pub fn phase(
        &mut self,
        tick: &Tick,
        publish: impl FnOnce(&Tick) -> Result<(), HandshakeError>,
        mut accept: impl FnMut(R) -> bool,
    ) -> Result<(), HandshakeError> {
        publish(tick)?;
        let mut got = 0;
        loop {
            let next = crate::mailbox::block_on_until(self.replies.recv(), tick.until);
            if let Some(done) = self.take(tick, next, &mut got, &mut accept) {
                return done;
            }
        }
    }

    /// The waiting half of [`SimSide::phase`], for a step driven from
    /// inside the runtime (`Runtime::block_on`): the caller has published
    /// with [`Tick::deliver_async`]. Awaiting, unlike blocking, lets the
    /// actors run on the same thread, so a current-thread runtime can carry
    /// the whole tree and the simulator with no thread handing over to
    /// another. Like [`Tick::deliver_async`] it needs the runtime's time
    /// driver for the deadline.
    pub async fn replies(
        &mut self,
        tick: &Tick,
        mut accept: impl FnMut(R) -> bool,
    ) -> Result<(), HandshakeError> {
        let mut got = 0;
        loop {
            let next = match tick.until {
                Some(until) => tokio::time::timeout_at(until.into(), self.replies.recv())
                    .await
                    .ok(),
                None => Some(self.replies.recv().await),
            };
            if let Some(done) = self.take(tick, next, &mut got, &mut accept) {
                return done;
            }
        }
    }

    /// One wait's outcome: `None` (deadline passed), `Some(None)` (every
    /// port dropped), or a reply. Returns the phase's end, if this is it.
    fn take(
        &self,
        tick: &Tick,
        next: Option<Option<(Duration, R)>>,
        got: &mut usize,
        accept: &mut impl FnMut(R) -> bool,
    ) -> Option<Result<(), HandshakeError>> {
        let t = tick.time;
        match next {
            Some(Some((stamp, r))) if stamp == t => {
                *got += 1;
                accept(r).then_some(Ok(()))
            }
            Some(Some(_)) => None,
            None => Some(Err(HandshakeError::MissingReplies {
                tick: t,
                got: *got,
                expected: *got + 1,
                deadline: self.deadline,
            })),
            Some(None) => Some(Err(HandshakeError::Disconnected(t))),
        }
    }

    /// The clock driver, for stepping time without a handshake.
    pub fn driver(&self) -> &LockstepDriver {
        &self.driver
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "current_thread")]
    async fn lockstep_time_moves_only_when_driven() {
        let (clock, driver) = Clock::lockstep();
        let c = clock.clone();
        let sleeper = tokio::spawn(async move {
            c.sleep(Duration::from_millis(100)).await;
            c.now()
        });
        // However long the runtime idles, simulated time stands still.
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert_eq!(clock.now(), Duration::ZERO);
        assert!(!sleeper.is_finished());
        driver.advance_to(Duration::from_millis(50));
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        driver.advance_to(Duration::from_millis(150));
        let woke_at = sleeper.await.unwrap();
        assert_eq!(woke_at, Duration::from_millis(150));
    }

    #[tokio::test(flavor = "current_thread")]
    async fn lockstep_timers_fire_in_deadline_order() {
        let (clock, driver) = Clock::lockstep();
        let order = Arc::new(Mutex::new(Vec::new()));
        let mut tasks = Vec::new();
        for ms in [30u64, 10, 20] {
            let (c, o) = (clock.clone(), Arc::clone(&order));
            tasks.push(tokio::spawn(async move {
                c.sleep_until(Duration::from_millis(ms)).await;
                o.lock().unwrap().push(ms);
            }));
            tokio::task::yield_now().await;
        }
        driver.advance_to(Duration::from_millis(100));
        for t in tasks {
            t.await.unwrap();
        }
        assert_eq!(*order.lock().unwrap(), vec![10, 20, 30]);
    }

    #[test]
    fn missing_reply_is_an_error_not_a_hang() {
        let (_clock, driver) = Clock::lockstep();
        let (mut sim, port) = handshake::<u32>(driver, Duration::from_millis(50));
        port.reply(Duration::from_millis(1), 7);
        let got = sim.step(Duration::from_millis(1), |_| Ok(()), 1).unwrap();
        assert_eq!(got, vec![7]);
        // A stale reply for the old tick does not count for the new one.
        port.reply(Duration::from_millis(1), 8);
        let err = sim
            .step(Duration::from_millis(2), |_| Ok(()), 1)
            .unwrap_err();
        assert!(matches!(err, HandshakeError::MissingReplies { got: 0, .. }));
    }
}
