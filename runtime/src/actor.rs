//! The [`Actor`] trait and the [`Context`] an actor is handed.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::task::AbortHandle;

use crate::clock::Clock;
use crate::mailbox::{await_reply, AskError, Mailbox, Reply, SendOpts, StopSignal, TellError};
use crate::panic::panic_message;
use crate::supervisor::{Node, RouteFrom};
use crate::telemetry::ActorStats;

/// A message that can travel through a supervision tree.
///
/// A tree has one message vocabulary (for petrinav, the message enum of the
/// `interfaces` crate); each actor accepts the part of it that converts into
/// its own [`Actor::Msg`].
pub trait Message: Send + 'static {
    /// A short name for traces, counters and dead letters, such as the enum
    /// variant.
    fn kind(&self) -> &'static str {
        std::any::type_name::<Self>()
    }

    /// A copy, for a router that fans a message out to several actors
    /// ([`Route::Many`](crate::Route::Many)). `None` (the default) makes a
    /// fan-out of this message a dead letter.
    fn duplicate(&self) -> Option<Self>
    where
        Self: Sized,
    {
        None
    }
}

/// What the actor wants after handling a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep running.
    Continue,
    /// Stop normally: not a failure, so a transient child is not restarted.
    Stop,
}

/// Why an actor failed: a returned error or a panic, as text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Failure(pub String);

impl Failure {
    /// A failure with this reason.
    pub fn new(reason: impl std::fmt::Display) -> Self {
        Self(reason.to_string())
    }
}

/// An actor: state plus a handler for its typed messages.
///
/// Hooks run in this order: on a restart, [`Actor::restarted`] with the
/// reason the previous instance failed; then [`Actor::started`] (on every
/// start); then [`Actor::handle`] once per message; and [`Actor::stopping`]
/// once at the end of every instance that started: when the supervisor stops
/// it (after the messages queued before the stop request are handled, as an
/// OTP process that traps exits does), when the handler returns
/// [`Flow::Stop`], and when the handler fails
/// (returns `Err` or panics), as OTP calls `terminate/2`. A panic or an
/// `Err` from any hook is a failure, handled by the supervisor's strategy;
/// a panic in `stopping` is one too, and is traced at `error`.
///
/// # Where crash clean-up goes
///
/// Put what must happen however the instance ends (stop the motors, release
/// a device) in [`Actor::stopping`]. After a panic it runs on the state the
/// panic left, so keep it to clean-up that does not rely on the handler
/// having finished. It does not run when [`Actor::started`] or
/// [`Actor::restarted`] fails, nor when the instance is aborted because it
/// missed its shutdown timeout: what a start hook acquired it must release
/// itself before it returns `Err`.
///
/// # Blocking
///
/// Handlers run on the async runtime's worker threads, and the supervisor
/// can only stop an instance at an `.await`. A handler that blocks its
/// thread (heavy computation, `std::thread::sleep`, blocking I/O) stalls
/// every actor sharing that thread and cannot be stopped in time: the
/// supervisor then gives up waiting at the shutdown timeout and goes on
/// without it. Run such work with [`Context::blocking`] (tokio's blocking
/// pool), which the handler awaits: a planner or SLAM update belongs there.
pub trait Actor: Send + Sized + 'static {
    /// The message vocabulary of the tree the actor lives in.
    type Routed: Message;
    /// The messages this actor handles. A routed message that does not
    /// convert is dropped as a dead letter.
    type Msg: TryFrom<Self::Routed> + Send + 'static;

    /// Handles one message.
    fn handle(
        &mut self,
        msg: Self::Msg,
        ctx: &mut Context<Self::Routed>,
    ) -> impl Future<Output = Result<Flow, Failure>> + Send;

    /// Runs before the first message of every instance.
    fn started(
        &mut self,
        ctx: &mut Context<Self::Routed>,
    ) -> impl Future<Output = Result<(), Failure>> + Send {
        let _ = ctx;
        async { Ok(()) }
    }

    /// Runs on a fresh instance that replaces a failed one, before
    /// [`Actor::started`], with the reason of the failure.
    fn restarted(
        &mut self,
        reason: &Failure,
        ctx: &mut Context<Self::Routed>,
    ) -> impl Future<Output = Result<(), Failure>> + Send {
        let _ = (reason, ctx);
        async { Ok(()) }
    }

    /// Runs when the actor is stopped, within the child's shutdown timeout.
    fn stopping(&mut self, ctx: &mut Context<Self::Routed>) -> impl Future<Output = ()> + Send {
        let _ = ctx;
        async {}
    }
}

/// Who inside a supervisor an actor is: one of its children, or its
/// control actor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Slot {
    Child(usize),
    Control,
}

/// A timer started by [`Context::send_after`] or [`Context::interval`].
///
/// Timers belong to the actor instance that started them and end with it.
/// Dropping the handle does not cancel the timer.
#[derive(Debug, Clone)]
pub struct Timer(AbortHandle);

impl Timer {
    /// Stops the timer. A message it already delivered stays in the mailbox.
    pub fn cancel(&self) {
        self.0.abort();
    }

    /// True once the timer has fired for the last time or been cancelled.
    pub fn is_finished(&self) -> bool {
        self.0.is_finished()
    }
}

/// What an actor can reach: its own path, the clock, its own timers, and its
/// supervisor.
///
/// There is no way to get another actor's address from here. Everything an
/// actor sends goes to its supervisor: through its router
/// ([`Context::send`], [`Context::ask`]) or to its control actor
/// ([`Context::emit`]).
pub struct Context<M: Message> {
    pub(crate) path: Arc<str>,
    pub(crate) node: Arc<Node<M>>,
    pub(crate) slot: Slot,
    pub(crate) clock: Clock,
    pub(crate) stats: Arc<ActorStats>,
    pub(crate) mailbox: Arc<Mailbox<M>>,
    pub(crate) signal: Arc<StopSignal>,
    /// In `started` or `restarted`, which the supervisor waits for.
    pub(crate) starting: bool,
    /// In `stopping`: sends wait for room (within the shutdown timeout)
    /// instead of giving up at the stop request that led here.
    pub(crate) stopping: bool,
    pub(crate) timers: Vec<AbortHandle>,
}

impl<M: Message> Drop for Context<M> {
    fn drop(&mut self) {
        for t in &self.timers {
            t.abort();
        }
    }
}

impl<M: Message> Context<M> {
    /// The actor's path, such as `/root/mobile/auto_move`.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The clock all of this actor's timers must use.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// The current time on [`Context::clock`].
    pub fn now(&self) -> Duration {
        self.clock.now()
    }

    fn from(&self) -> RouteFrom {
        match self.slot {
            Slot::Child(i) => RouteFrom::Child(i),
            Slot::Control => RouteFrom::Control,
        }
    }

    fn opts(&self) -> SendOpts<'_> {
        SendOpts {
            sender: (!self.stopping).then_some((&self.path, &self.signal)),
            no_wait_for_idle: self.starting,
        }
    }

    /// Sends through the supervisor's router, waiting while the target's
    /// mailbox is full (back-pressure). The wait ends early, with an error,
    /// when the target will not run again ([`TellError::Closed`]), when this
    /// actor is being stopped ([`TellError::Stopping`]), and, during
    /// `started`/`restarted`, when the target has not started yet
    /// ([`TellError::Full`]): waiting there would deadlock the start.
    pub async fn send(&self, msg: impl Into<M>) -> Result<(), TellError<M>> {
        self.node
            .route_and_send(msg.into(), self.from(), self.opts())
            .await
    }

    /// Sends through the supervisor's router, failing at once if the
    /// target's mailbox is full.
    pub fn try_send(&self, msg: impl Into<M>) -> Result<(), TellError<M>> {
        self.node.route_and_try_send(msg.into(), self.from())
    }

    /// Sends an event to "my supervisor": its control actor (see
    /// [`SupervisorSpec::control`](crate::SupervisorSpec::control)). A
    /// supervisor without one passes the event up to the nearest supervisor
    /// above that has one; from a control actor, the event goes to the
    /// parent supervisor's. With none on the way up it is a dead letter.
    pub async fn emit(&self, event: impl Into<M>) -> Result<(), TellError<M>> {
        self.node.emit(event.into(), self.slot, self.opts()).await
    }

    /// Sends the request `make(reply)` through the supervisor's router and
    /// waits for the typed reply, at most `timeout` on the clock.
    ///
    /// It fails at once, rather than wait out the timeout, where no answer
    /// can come in time: a request routed back to the asker itself (OTP's
    /// `calling_self`); from `started`/`restarted`, a target that has not
    /// started (the supervisor starts it only after this hook); and when
    /// this actor is asked to stop while it waits ([`AskError::Stopping`]).
    pub async fn ask<R>(
        &self,
        make: impl FnOnce(Reply<R>) -> M,
        timeout: Duration,
    ) -> Result<R, AskError> {
        let (reply, rx) = Reply::pair();
        let msg = make(reply);
        let target = self
            .node
            .route_target(&msg, self.from())
            .map_err(AskError::from_tell)?;
        if Arc::ptr_eq(&target, &self.mailbox) {
            return Err(AskError::NotDelivered(format!(
                "{} asked itself: the request would wait behind the handler that waits for it",
                self.path
            )));
        }
        target
            .send(msg, self.opts())
            .await
            .map_err(AskError::from_tell)?;
        if self.starting && !target.is_running() {
            return Err(AskError::NotDelivered(format!(
                "{} has not started yet; it starts after {}'s start hook, which cannot wait for it",
                target.path, self.path
            )));
        }
        let path = target.path.clone();
        if self.stopping {
            return await_reply(&self.clock, path, rx, timeout).await;
        }
        tokio::select! {
            biased;
            r = await_reply(&self.clock, path, rx, timeout) => r,
            _ = self.signal.requested() => Err(AskError::Stopping {
                asker: self.path.clone(),
            }),
        }
    }

    /// Delivers `msg` to this actor itself after `delay` on the clock (a
    /// replan timeout, say). Cancel it with [`Timer::cancel`]; it is
    /// cancelled anyway when this instance ends.
    pub fn send_after(&mut self, delay: Duration, msg: impl Into<M>) -> Timer {
        let (mailbox, clock, msg) = (Arc::clone(&self.mailbox), self.clock.clone(), msg.into());
        // The deadline counts from now, not from when the timer task first
        // runs (simulated time may move on before it does).
        let at = clock.now().saturating_add(delay);
        let task = tokio::spawn(async move {
            clock.sleep_until(at).await;
            let _ = mailbox.send(msg, SendOpts::default()).await;
        });
        self.track(task.abort_handle())
    }

    /// Delivers `make()` to this actor every `period` on the clock, first
    /// one period from now, for a control loop (a message enum that holds a
    /// [`Reply`] cannot be cloned, hence the closure). Ticks stay on the
    /// grid `start + k·period`; a tick that finds the mailbox full is
    /// skipped (counted as dropped) rather than queued behind, as is every
    /// tick that a jump of simulated time passes over. A zero period is a
    /// failure.
    pub fn interval<T: Into<M>>(
        &mut self,
        period: Duration,
        mut make: impl FnMut() -> T + Send + 'static,
    ) -> Result<Timer, Failure> {
        if period.is_zero() {
            return Err(Failure::new(format!(
                "{}: an interval needs a period above zero",
                self.path
            )));
        }
        let (mailbox, clock) = (Arc::clone(&self.mailbox), self.clock.clone());
        let start = clock.now();
        let task = tokio::spawn(async move {
            let mut next = start.saturating_add(period);
            loop {
                clock.sleep_until(next).await;
                if let Err(TellError::Closed { .. }) = mailbox.try_send(make().into()) {
                    return;
                }
                let after = next_tick(start, period, clock.now());
                if after <= next {
                    // Time has reached the end of what a Duration holds:
                    // there is no later tick.
                    return;
                }
                next = after;
            }
        });
        Ok(self.track(task.abort_handle()))
    }

    fn track(&mut self, handle: AbortHandle) -> Timer {
        if self.timers.len() >= 64 {
            self.timers.retain(|t| !t.is_finished());
        }
        self.timers.push(handle.clone());
        Timer(handle)
    }

    /// Runs `work` on tokio's blocking pool and awaits it, so the handler
    /// does not block a worker thread and stays stoppable. A panic in `work`
    /// comes back as a [`Failure`].
    pub async fn blocking<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Failure> {
        match tokio::task::spawn_blocking(work).await {
            Ok(v) => Ok(v),
            Err(e) if e.is_panic() => Err(Failure::new(format!(
                "{}: blocking work panicked: {}",
                self.path,
                panic_message(e.into_panic().as_ref())
            ))),
            Err(_) => Err(Failure::new(format!(
                "{}: blocking work was cancelled",
                self.path
            ))),
        }
    }

    /// Like [`Context::blocking`], but a failure if `work` takes longer than
    /// `deadline` of wall time (computation time, which simulated time does
    /// not measure). The thread cannot be interrupted: `work` runs on to its
    /// end and its result is discarded.
    pub async fn blocking_within<T: Send + 'static>(
        &self,
        deadline: Duration,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Failure> {
        let t0 = Instant::now();
        match tokio::time::timeout(deadline, self.blocking(work)).await {
            Ok(r) => r,
            Err(_) => Err(Failure::new(format!(
                "{}: blocking work missed its deadline of {deadline:?} (ran {:?})",
                self.path,
                t0.elapsed()
            ))),
        }
    }

    /// True once the supervisor has asked this instance to stop.
    pub fn is_stopping(&self) -> bool {
        self.signal.is_requested()
    }

    /// This actor's counters.
    pub fn stats(&self) -> &ActorStats {
        &self.stats
    }
}

/// The first tick on the grid `start + k·period` after `now`.
fn next_tick(start: Duration, period: Duration, now: Duration) -> Duration {
    let (p, since) = (period.as_nanos(), now.saturating_sub(start).as_nanos());
    let k = since / p + 1;
    let nanos = start.as_nanos().saturating_add(k.saturating_mul(p));
    match u64::try_from(nanos / 1_000_000_000) {
        Ok(secs) => Duration::new(secs, (nanos % 1_000_000_000) as u32),
        Err(_) => Duration::MAX,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_ticks_stay_on_their_grid() {
        let ms = Duration::from_millis;
        assert_eq!(next_tick(ms(0), ms(50), ms(50)), ms(100));
        assert_eq!(next_tick(ms(10), ms(50), ms(59)), ms(60));
        // A jump over several ticks lands on the next grid point.
        assert_eq!(next_tick(ms(0), ms(50), ms(1_234)), ms(1_250));
        assert_eq!(next_tick(ms(0), ms(1), Duration::MAX), Duration::MAX);
    }
}
