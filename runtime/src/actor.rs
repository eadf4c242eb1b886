//! The [`Actor`] trait and the [`Context`] an actor is handed.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use crate::clock::Clock;
use crate::mailbox::TellError;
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
/// when the supervisor stops the actor or the handler returns [`Flow::Stop`].
/// A panic or an `Err` from any hook is a failure, handled by the
/// supervisor's strategy.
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

/// What an actor can reach: its own path, the clock, and its supervisor.
///
/// There is no way to get another actor's address from here. Everything an
/// actor sends goes to its supervisor's router, which decides where it goes.
pub struct Context<M: Message> {
    pub(crate) path: Arc<str>,
    pub(crate) node: Arc<Node<M>>,
    pub(crate) index: usize,
    pub(crate) clock: Clock,
    pub(crate) stats: Arc<ActorStats>,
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

    /// Sends through the supervisor, waiting while the target's mailbox is
    /// full (back-pressure).
    pub async fn send(&self, msg: impl Into<M>) -> Result<(), TellError<M>> {
        self.node
            .route_and_send(msg.into(), RouteFrom::Child(self.index))
            .await
    }

    /// Sends through the supervisor, failing at once if the target's
    /// mailbox is full.
    pub fn try_send(&self, msg: impl Into<M>) -> Result<(), TellError<M>> {
        self.node
            .route_and_try_send(msg.into(), RouteFrom::Child(self.index))
    }

    /// This actor's counters.
    pub fn stats(&self) -> &ActorStats {
        &self.stats
    }
}
