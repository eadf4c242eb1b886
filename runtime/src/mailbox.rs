//! Bounded mailboxes and the addresses that reach them from outside a tree.
//!
//! A mailbox is created once per child when the system starts and outlives
//! every instance of the actor: a restart hands the same receiver to the
//! fresh instance, so messages sent meanwhile wait and are not lost.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};

use crate::actor::Message;
use crate::clock::Clock;
use crate::telemetry::ActorStats;

/// Why a message was not delivered. The message comes back where it can.
#[derive(Debug, thiserror::Error)]
pub enum TellError<M> {
    /// The mailbox is full (only from the `try_` forms).
    #[error("mailbox of {path} is full")]
    Full {
        /// The target.
        path: Arc<str>,
        /// The message, returned.
        msg: M,
    },
    /// The system has shut down.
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
}

/// Why an [`Addr::ask`] got no answer.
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
    /// The mailbox is closed.
    #[error("mailbox of {path} is closed")]
    Closed {
        /// The target.
        path: Arc<str>,
    },
}

/// The reply half of an [`Addr::ask`], carried inside the request message.
#[derive(Debug)]
pub struct Reply<R>(oneshot::Sender<R>);

impl<R> Reply<R> {
    /// Answers the request. An asker that has timed out is ignored.
    pub fn send(self, value: R) {
        let _ = self.0.send(value);
    }
}

pub(crate) struct Mailbox<M> {
    pub(crate) path: Arc<str>,
    pub(crate) tx: mpsc::Sender<M>,
    /// The receiver while no instance runs; an instance holds it in an
    /// [`RxGuard`], which puts it back even if the instance is aborted.
    rx: Mutex<Option<mpsc::Receiver<M>>>,
    pub(crate) stats: Arc<ActorStats>,
}

impl<M: Message> Mailbox<M> {
    pub(crate) fn new(path: Arc<str>, capacity: usize, stats: Arc<ActorStats>) -> Self {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        Self {
            path,
            tx,
            rx: Mutex::new(Some(rx)),
            stats,
        }
    }

    pub(crate) fn take_receiver(self: &Arc<Self>) -> Option<RxGuard<M>> {
        let rx = self.rx.lock().ok()?.take()?;
        Some(RxGuard {
            rx: Some(rx),
            mailbox: Arc::clone(self),
        })
    }

    #[inline]
    fn note_depth(&self) {
        let used = self.tx.max_capacity() - self.tx.capacity();
        if used > self.stats.high_water.load(Ordering::Relaxed) {
            self.stats.high_water.fetch_max(used, Ordering::Relaxed);
        }
    }

    pub(crate) async fn send(&self, msg: M) -> Result<(), TellError<M>> {
        match self.tx.send(msg).await {
            Ok(()) => {
                self.note_depth();
                Ok(())
            }
            Err(mpsc::error::SendError(msg)) => Err(TellError::Closed {
                path: self.path.clone(),
                msg,
            }),
        }
    }

    pub(crate) fn try_send(&self, msg: M) -> Result<(), TellError<M>> {
        match self.tx.try_send(msg) {
            Ok(()) => {
                self.note_depth();
                Ok(())
            }
            Err(mpsc::error::TrySendError::Full(msg)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                Err(TellError::Full {
                    path: self.path.clone(),
                    msg,
                })
            }
            Err(mpsc::error::TrySendError::Closed(msg)) => Err(TellError::Closed {
                path: self.path.clone(),
                msg,
            }),
        }
    }
}

/// A receiver on loan to one actor instance.
pub(crate) struct RxGuard<M> {
    rx: Option<mpsc::Receiver<M>>,
    mailbox: Arc<Mailbox<M>>,
}

impl<M> RxGuard<M> {
    pub(crate) async fn recv(&mut self) -> Option<M> {
        match self.rx.as_mut() {
            Some(rx) => rx.recv().await,
            None => None,
        }
    }
}

impl<M> Drop for RxGuard<M> {
    fn drop(&mut self) {
        if let (Some(rx), Ok(mut slot)) = (self.rx.take(), self.mailbox.rx.lock()) {
            *slot = Some(rx);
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

    /// Sends, waiting while the mailbox is full.
    pub async fn tell(&self, msg: M) -> Result<(), TellError<M>> {
        self.mailbox.send(msg).await
    }

    /// Sends if there is room, or returns the message; counted as dropped.
    pub fn try_tell(&self, msg: M) -> Result<(), TellError<M>> {
        self.mailbox.try_send(msg)
    }

    /// Sends from a thread outside the tokio runtime (the simulator's),
    /// blocking while the mailbox is full. Panics if called inside the
    /// runtime, as tokio's `blocking_send` does.
    pub fn blocking_tell(&self, msg: M) -> Result<(), TellError<M>> {
        match self.mailbox.tx.blocking_send(msg) {
            Ok(()) => {
                self.mailbox.note_depth();
                Ok(())
            }
            Err(mpsc::error::SendError(msg)) => Err(TellError::Closed {
                path: self.mailbox.path.clone(),
                msg,
            }),
        }
    }

    /// Sends the request `make(reply)` and waits for the reply, at most
    /// `timeout` on the system clock.
    pub async fn ask<R>(
        &self,
        make: impl FnOnce(Reply<R>) -> M,
        timeout: Duration,
    ) -> Result<R, AskError> {
        let (tx, rx) = oneshot::channel();
        let path = self.mailbox.path.clone();
        if self.tell(make(Reply(tx))).await.is_err() {
            return Err(AskError::Closed { path });
        }
        match self.clock.timeout(timeout, rx).await {
            Some(Ok(v)) => Ok(v),
            Some(Err(_)) => Err(AskError::Dropped { path }),
            None => Err(AskError::Timeout { path, timeout }),
        }
    }

    /// This actor's counters.
    pub fn stats(&self) -> &ActorStats {
        &self.mailbox.stats
    }
}
