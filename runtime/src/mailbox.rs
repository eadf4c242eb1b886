//! Bounded mailboxes and the addresses that reach them from outside a tree.
//!
//! A mailbox is created once per child when the system starts and outlives
//! every instance of the actor: a restart hands the same receiver to the
//! fresh instance, so messages sent meanwhile wait and are not lost.
//!
//! A mailbox is *open* while its actor runs or will run again (a restart is
//! under way, or a sibling's restart round may start it), and *closed* once
//! its supervisor has decided it will not run again: a temporary child that
//! ended, a transient child that exited normally, a subtree its parent gave
//! up on, or a whole system that stopped. Closing wakes every sender waiting
//! for room, turns what is still queued into dead letters, and makes every
//! later send a dead letter that returns [`TellError::Closed`] at once. A
//! closed mailbox opens again if a restart round starts its actor after all.
//!
//! The underlying channel never closes (the mailbox keeps a sender so that
//! it can outlive instances), so closing is a flag checked beside the
//! channel: one relaxed load on the fast path, and a wake-up for waiters.

use std::future::Future;
use std::pin::pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Poll, Wake, Waker};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot, Notify};

use crate::actor::Message;
use crate::clock::Clock;
use crate::system::SystemShared;
use crate::telemetry::ActorStats;

/// Why a message was not delivered. The message comes back where it can.
#[derive(Debug, thiserror::Error)]
pub enum TellError<M> {
    /// The mailbox is full: from the `try_` forms, from a bounded blocking
    /// send that ran out of time, and from a start hook sending to a sibling
    /// that has not started yet (waiting there would deadlock the start).
    #[error("mailbox of {path} is full")]
    Full {
        /// The target.
        path: Arc<str>,
        /// The message, returned.
        msg: M,
    },
    /// The target will not run again (or the system has shut down); the
    /// message was recorded as a dead letter.
    #[error("mailbox of {path} is closed")]
    Closed {
        /// The target.
        path: Arc<str>,
        /// The message, returned.
        msg: M,
    },
    /// The supervisor's router found no target; the message is a dead letter.
    #[error("no route for a `{kind}` message: {why}")]
    Unroutable {
        /// The message kind.
        kind: &'static str,
        /// What the router said.
        why: String,
    },
    /// The sender is being stopped, so it stopped waiting for room.
    #[error("{sender} is stopping; gave up waiting for room in the mailbox of {path}")]
    Stopping {
        /// The actor that was sending.
        sender: Arc<str>,
        /// The target.
        path: Arc<str>,
        /// The message, returned.
        msg: M,
    },
}

impl<M> TellError<M> {
    /// The undelivered message, where it came back.
    pub fn into_message(self) -> Option<M> {
        match self {
            TellError::Full { msg, .. }
            | TellError::Closed { msg, .. }
            | TellError::Stopping { msg, .. } => Some(msg),
            TellError::Unroutable { .. } => None,
        }
    }
}

/// Why an ask got no answer.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum AskError {
    /// No reply within the timeout (measured on the system's clock).
    #[error("no reply from {path} within {timeout:?}")]
    Timeout {
        /// The target.
        path: Arc<str>,
        /// The timeout.
        timeout: Duration,
    },
    /// The request was dropped unanswered, for example by a failing handler.
    #[error("{path} dropped the request without replying")]
    Dropped {
        /// The target.
        path: Arc<str>,
    },
    /// The target will not run again, or the system has shut down.
    #[error("mailbox of {path} is closed")]
    Closed {
        /// The target.
        path: Arc<str>,
    },
    /// The request could not be delivered, or no answer could come in
    /// time: no route, a full mailbox or a target not started yet during
    /// start-up, a request to the asker itself.
    #[error("the request was not delivered: {0}")]
    NotDelivered(String),
    /// The asker was asked to stop while it waited for the reply.
    #[error("{asker} is stopping; gave up waiting for the reply")]
    Stopping {
        /// The asking actor.
        asker: Arc<str>,
    },
}

impl AskError {
    pub(crate) fn from_tell<M>(e: TellError<M>) -> Self {
        match e {
            TellError::Closed { path, .. } => AskError::Closed { path },
            other => AskError::NotDelivered(other.to_string()),
        }
    }
}

/// The reply half of an ask, carried inside the request message.
#[derive(Debug)]
pub struct Reply<R>(oneshot::Sender<R>);

impl<R> Reply<R> {
    /// A reply port and the receiver its answer arrives on.
    pub(crate) fn pair() -> (Self, oneshot::Receiver<R>) {
        let (tx, rx) = oneshot::channel();
        (Self(tx), rx)
    }

    /// Answers the request. An asker that has timed out is ignored.
    pub fn send(self, value: R) {
        let _ = self.0.send(value);
    }
}

/// Waits for the reply of a request already delivered, at most `timeout` on
/// `clock`.
pub(crate) async fn await_reply<R>(
    clock: &Clock,
    path: Arc<str>,
    rx: oneshot::Receiver<R>,
    timeout: Duration,
) -> Result<R, AskError> {
    match clock.timeout(timeout, rx).await {
        Some(Ok(v)) => Ok(v),
        Some(Err(_)) => Err(AskError::Dropped { path }),
        None => Err(AskError::Timeout { path, timeout }),
    }
}

/// A request to stop an actor instance, visible to a send it is waiting in.
#[derive(Debug, Default)]
pub(crate) struct StopSignal {
    requested: AtomicBool,
    /// Set when the supervisor aborts the instance: an instance whose
    /// thread was blocked must not handle anything more once it wakes.
    killed: AtomicBool,
    notify: Notify,
}

impl StopSignal {
    pub(crate) fn kill(&self) {
        self.killed.store(true, Ordering::SeqCst);
        self.request();
    }

    pub(crate) fn is_killed(&self) -> bool {
        self.killed.load(Ordering::Relaxed)
    }

    pub(crate) fn request(&self) {
        self.requested.store(true, Ordering::SeqCst);
        self.notify.notify_waiters();
    }

    pub(crate) fn is_requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }

    pub(crate) async fn requested(&self) {
        loop {
            let notified = self.notify.notified();
            let mut notified = pin!(notified);
            notified.as_mut().enable();
            if self.is_requested() {
                return;
            }
            notified.await;
        }
    }
}

/// How a routed send may wait.
#[derive(Clone, Copy, Default)]
pub(crate) struct SendOpts<'a> {
    /// The sender's stop request: waiting for room ends when it comes.
    pub(crate) sender: Option<(&'a Arc<str>, &'a StopSignal)>,
    /// Fail with `Full` rather than wait for a mailbox whose actor is not
    /// running: set while the sender is in a start hook, which its
    /// supervisor waits for before it starts anyone else.
    pub(crate) no_wait_for_idle: bool,
}

/// Why a send stopped waiting for room.
enum NoRoom {
    Closed,
    Idle,
    Stopping,
}

pub(crate) struct Mailbox<M> {
    pub(crate) path: Arc<str>,
    tx: mpsc::Sender<M>,
    /// The receiver while no instance runs; an instance holds it in an
    /// [`RxGuard`], which puts it back even if the instance is aborted.
    rx: Mutex<Option<mpsc::Receiver<M>>>,
    /// Woken when an instance hands the receiver back.
    returned: Notify,
    /// Set once the actor will not run again.
    closed: AtomicBool,
    /// Woken when the mailbox closes.
    closing: Notify,
    /// An instance holds the receiver.
    running: AtomicBool,
    pub(crate) stats: Arc<ActorStats>,
    system: Arc<SystemShared>,
}

impl<M: Message> Mailbox<M> {
    /// `capacity` is at least 1: specs with 0 are refused when the system
    /// starts.
    pub(crate) fn new(
        path: Arc<str>,
        capacity: usize,
        stats: Arc<ActorStats>,
        system: Arc<SystemShared>,
    ) -> Self {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        Self {
            path,
            tx,
            rx: Mutex::new(Some(rx)),
            returned: Notify::new(),
            closed: AtomicBool::new(false),
            closing: Notify::new(),
            running: AtomicBool::new(false),
            stats,
            system,
        }
    }

    /// Takes the receiver for a new instance, waiting while an earlier
    /// instance (an aborted one whose thread is still blocked) holds it.
    pub(crate) async fn take_receiver(self: &Arc<Self>) -> RxGuard<M> {
        loop {
            let returned = self.returned.notified();
            let mut returned = pin!(returned);
            returned.as_mut().enable();
            if let Some(rx) = self.rx.lock().ok().and_then(|mut slot| slot.take()) {
                self.running.store(true, Ordering::SeqCst);
                return RxGuard {
                    rx: Some(rx),
                    mailbox: Arc::clone(self),
                };
            }
            returned.await;
        }
    }

    pub(crate) fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    /// An instance holds the receiver.
    pub(crate) fn is_running(&self) -> bool {
        self.running.load(Ordering::SeqCst)
    }

    /// Marks the mailbox closed, wakes every waiting sender, and turns what
    /// is queued into dead letters with `why`.
    pub(crate) fn close(&self, why: &str) {
        self.closed.store(true, Ordering::SeqCst);
        self.closing.notify_waiters();
        self.drain(why);
    }

    /// Opens a closed mailbox again, for an actor that is starting after all.
    pub(crate) fn reopen(&self) {
        self.closed.store(false, Ordering::SeqCst);
    }

    fn drain(&self, why: &str) {
        let Ok(mut slot) = self.rx.lock() else { return };
        if let Some(rx) = slot.as_mut() {
            while let Ok(m) = rx.try_recv() {
                self.system.dead_letter(&self.path, m.kind(), why);
            }
        }
    }

    fn refuse_closed(&self, msg: M) -> TellError<M> {
        self.system.dead_letter(
            &self.path,
            msg.kind(),
            "the actor has stopped and will not run again",
        );
        TellError::Closed {
            path: self.path.clone(),
            msg,
        }
    }

    #[inline]
    fn note_depth(&self) {
        let used = self.tx.max_capacity() - self.tx.capacity();
        if used > self.stats.high_water.load(Ordering::Relaxed) {
            self.stats.high_water.fetch_max(used, Ordering::Relaxed);
        }
    }

    /// After a message went in: if the mailbox closed meanwhile, nobody will
    /// take it out, so it becomes a dead letter like the rest.
    #[inline]
    fn delivered(&self) {
        if self.is_closed() {
            self.drain("the actor has stopped and will not run again");
        } else {
            self.note_depth();
        }
    }

    /// Sends, waiting while the mailbox is full (unless `opts` says not to).
    pub(crate) async fn send(&self, msg: M, opts: SendOpts<'_>) -> Result<(), TellError<M>> {
        if self.is_closed() {
            return Err(self.refuse_closed(msg));
        }
        match self.tx.try_send(msg) {
            Ok(()) => {
                self.delivered();
                Ok(())
            }
            Err(mpsc::error::TrySendError::Full(msg)) => self.send_when_room(msg, opts).await,
            Err(mpsc::error::TrySendError::Closed(msg)) => Err(self.refuse_closed(msg)),
        }
    }

    #[cold]
    async fn send_when_room(&self, msg: M, opts: SendOpts<'_>) -> Result<(), TellError<M>> {
        match self.room(opts).await {
            Ok(permit) => {
                permit.send(msg);
                self.delivered();
                Ok(())
            }
            Err(no) => Err(self.no_room(no, msg, opts)),
        }
    }

    /// Waits for room, the mailbox closing, or the sender's stop request.
    /// The message stays with the caller, so nothing is lost if this future
    /// is dropped.
    async fn room(&self, opts: SendOpts<'_>) -> Result<mpsc::Permit<'_, M>, NoRoom> {
        loop {
            let closing = self.closing.notified();
            let mut closing = pin!(closing);
            closing.as_mut().enable();
            // A start hook must also stop waiting when the target stops
            // running meanwhile (it crashed): registered before the check.
            let returned = self.returned.notified();
            let mut returned = pin!(returned);
            returned.as_mut().enable();
            if self.is_closed() {
                return Err(NoRoom::Closed);
            }
            if opts.no_wait_for_idle && !self.is_running() {
                return Err(NoRoom::Idle);
            }
            let stop = async {
                match opts.sender {
                    Some((_, signal)) => signal.requested().await,
                    None => std::future::pending().await,
                }
            };
            let stopped_running = async {
                if opts.no_wait_for_idle {
                    returned.await;
                } else {
                    std::future::pending::<()>().await;
                }
            };
            tokio::select! {
                biased;
                _ = &mut closing => continue,
                _ = stop => return Err(NoRoom::Stopping),
                _ = stopped_running => continue,
                permit = self.tx.reserve() => return permit.map_err(|_| NoRoom::Closed),
            }
        }
    }

    fn no_room(&self, no: NoRoom, msg: M, opts: SendOpts<'_>) -> TellError<M> {
        let path = self.path.clone();
        match no {
            NoRoom::Closed => self.refuse_closed(msg),
            NoRoom::Idle => TellError::Full { path, msg },
            NoRoom::Stopping => TellError::Stopping {
                sender: opts.sender.map_or_else(|| path.clone(), |(p, _)| p.clone()),
                path,
                msg,
            },
        }
    }

    /// Sends if there is room; a full mailbox is counted as a drop.
    pub(crate) fn try_send(&self, msg: M) -> Result<(), TellError<M>> {
        if self.is_closed() {
            return Err(self.refuse_closed(msg));
        }
        match self.tx.try_send(msg) {
            Ok(()) => {
                self.delivered();
                Ok(())
            }
            Err(mpsc::error::TrySendError::Full(msg)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                Err(TellError::Full {
                    path: self.path.clone(),
                    msg,
                })
            }
            Err(mpsc::error::TrySendError::Closed(msg)) => Err(self.refuse_closed(msg)),
        }
    }
}

/// A receiver on loan to one actor instance.
pub(crate) struct RxGuard<M: Message> {
    rx: Option<mpsc::Receiver<M>>,
    mailbox: Arc<Mailbox<M>>,
}

impl<M: Message> RxGuard<M> {
    pub(crate) async fn recv(&mut self) -> Option<M> {
        match self.rx.as_mut() {
            Some(rx) => rx.recv().await,
            None => None,
        }
    }

    /// The next queued message, without waiting.
    pub(crate) fn try_recv(&mut self) -> Option<M> {
        self.rx.as_mut().and_then(|rx| rx.try_recv().ok())
    }

    /// Messages queued now.
    pub(crate) fn len(&self) -> usize {
        self.rx.as_ref().map_or(0, |rx| rx.len())
    }
}

impl<M: Message> Drop for RxGuard<M> {
    fn drop(&mut self) {
        if let (Some(rx), Ok(mut slot)) = (self.rx.take(), self.mailbox.rx.lock()) {
            *slot = Some(rx);
        }
        self.mailbox.running.store(false, Ordering::SeqCst);
        self.mailbox.returned.notify_waiters();
        // An instance that was left behind (blocking its thread) hands the
        // queue back after the mailbox closed: what waits in it will never
        // be handled, so it becomes dead letters now, and queued requests
        // are answered by their reply ports closing.
        if self.mailbox.is_closed() {
            self.mailbox
                .drain("the actor has stopped and will not run again");
        }
    }
}

/// The address of an actor's mailbox, for code outside the supervision tree
/// (the simulator, a robot driver, tests). Actors never see one.
pub struct Addr<M> {
    pub(crate) mailbox: Arc<Mailbox<M>>,
    pub(crate) clock: Clock,
}

impl<M> Clone for Addr<M> {
    fn clone(&self) -> Self {
        Self {
            mailbox: Arc::clone(&self.mailbox),
            clock: self.clock.clone(),
        }
    }
}

impl<M: Message> Addr<M> {
    /// The actor's path.
    pub fn path(&self) -> &str {
        &self.mailbox.path
    }

    /// Sends, waiting while the mailbox is full. A mailbox whose actor will
    /// not run again refuses at once with [`TellError::Closed`].
    pub async fn tell(&self, msg: M) -> Result<(), TellError<M>> {
        self.mailbox.send(msg, SendOpts::default()).await
    }

    /// Sends if there is room, or returns the message; counted as dropped.
    pub fn try_tell(&self, msg: M) -> Result<(), TellError<M>> {
        self.mailbox.try_send(msg)
    }

    /// Sends from a thread that is not running async tasks (the
    /// simulator's, or tokio's blocking pool), blocking while the mailbox is
    /// full. Never call it from an async task: it would block that worker
    /// thread, and on a current-thread runtime the very actor it waits for.
    pub fn blocking_tell(&self, msg: M) -> Result<(), TellError<M>> {
        self.blocking_tell_until(msg, None)
    }

    /// Like [`Addr::blocking_tell`], but gives the message back as
    /// [`TellError::Full`] once `deadline` (wall time) passes.
    pub fn blocking_tell_until(
        &self,
        msg: M,
        deadline: Option<Instant>,
    ) -> Result<(), TellError<M>> {
        if self.mailbox.is_closed() {
            return Err(self.mailbox.refuse_closed(msg));
        }
        // The fast path needs no waker; the slow one parks this thread.
        let msg = match self.mailbox.tx.try_send(msg) {
            Ok(()) => {
                self.mailbox.delivered();
                return Ok(());
            }
            Err(mpsc::error::TrySendError::Full(msg))
            | Err(mpsc::error::TrySendError::Closed(msg)) => msg,
        };
        match block_on_until(self.mailbox.room(SendOpts::default()), deadline) {
            Some(Ok(permit)) => {
                permit.send(msg);
                self.mailbox.delivered();
                Ok(())
            }
            Some(Err(no)) => Err(self.mailbox.no_room(no, msg, SendOpts::default())),
            None => Err(TellError::Full {
                path: self.mailbox.path.clone(),
                msg,
            }),
        }
    }

    /// Sends the request `make(reply)` and waits for the reply, at most
    /// `timeout` on the system clock. A closed mailbox answers at once with
    /// [`AskError::Closed`]; a request left undelivered when the actor stops
    /// for good with [`AskError::Dropped`].
    pub async fn ask<R>(
        &self,
        make: impl FnOnce(Reply<R>) -> M,
        timeout: Duration,
    ) -> Result<R, AskError> {
        let (reply, rx) = Reply::pair();
        let path = self.mailbox.path.clone();
        self.tell(make(reply)).await.map_err(AskError::from_tell)?;
        await_reply(&self.clock, path, rx, timeout).await
    }

    /// This actor's counters.
    pub fn stats(&self) -> &ActorStats {
        &self.mailbox.stats
    }
}

/// Wakes a parked thread.
struct ThreadWaker(std::thread::Thread);

impl Wake for ThreadWaker {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        self.0.unpark();
    }
}

/// Drives `fut` on this (non-runtime) thread, parking between polls; `None`
/// if `deadline` passes first. tokio's sync primitives need no runtime.
pub(crate) fn block_on_until<F: Future>(fut: F, deadline: Option<Instant>) -> Option<F::Output> {
    let waker = Waker::from(Arc::new(ThreadWaker(std::thread::current())));
    let mut cx = std::task::Context::from_waker(&waker);
    let mut fut = pin!(fut);
    loop {
        if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
            return Some(v);
        }
        match deadline {
            None => std::thread::park(),
            Some(d) => {
                let now = Instant::now();
                if now >= d {
                    return None;
                }
                std::thread::park_timeout(d - now);
            }
        }
    }
}
