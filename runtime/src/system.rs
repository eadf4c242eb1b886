//! A running supervision tree: start it, reach its mailboxes from outside,
//! wait for it, stop it.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tracing::Instrument;

use crate::actor::Message;
use crate::clock::Clock;
use crate::mailbox::{Addr, Mailbox};
use crate::supervisor::{run_supervisor, Exit, Node, SupervisorSpec};
use crate::telemetry::ActorStats;

/// A message that was dropped instead of delivered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadLetter {
    /// The actor or supervisor where it was dropped.
    pub path: String,
    /// Its kind.
    pub kind: &'static str,
    /// Why: a panic message, a missing route, a type the actor refuses.
    pub reason: String,
}

/// How a system ended, when not by [`System::shutdown`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SystemError {
    /// The root supervisor exceeded its restart intensity.
    #[error("the root supervisor gave up: {0}")]
    RootGaveUp(String),
    /// The root supervisor's task itself went away.
    #[error("the root supervisor's task ended unexpectedly: {0}")]
    RootLost(String),
    /// The spec cannot be built: a duplicate or malformed name, a mailbox
    /// of capacity 0, a router naming a child that does not exist.
    #[error("invalid supervision tree: {0}")]
    InvalidSpec(String),
    /// A child failed to start (its factory, `restarted` or `started`
    /// failed, or it missed its start timeout). As in OTP, no later child
    /// was started, and the ones already started were stopped.
    #[error("failed to start {path}: {reason}")]
    FailedToStart {
        /// The child that failed, such as `/root/mobile/path_planner`.
        path: String,
        /// Why.
        reason: String,
    },
}

/// What all supervisors of one system share.
#[derive(Default)]
pub(crate) struct SystemShared {
    dead_letters: Mutex<Vec<DeadLetter>>,
    stats: Mutex<Vec<Arc<ActorStats>>>,
}

/// Dead letters kept for inspection; later ones are only traced.
const KEEP_DEAD_LETTERS: usize = 10_000;

impl SystemShared {
    pub(crate) fn dead_letter(&self, path: &str, kind: &'static str, reason: &str) {
        tracing::warn!(actor = %path, kind, reason, "dead letter");
        if let Ok(mut d) = self.dead_letters.lock() {
            if d.len() < KEEP_DEAD_LETTERS {
                d.push(DeadLetter {
                    path: path.to_string(),
                    kind,
                    reason: reason.to_string(),
                });
            }
        }
    }

    pub(crate) fn register(&self, stats: Arc<ActorStats>) {
        if let Ok(mut s) = self.stats.lock() {
            s.push(stats);
        }
    }
}

/// A running supervision tree.
pub struct System<M: Message> {
    mailboxes: HashMap<Arc<str>, Arc<Mailbox<M>>>,
    shared: Arc<SystemShared>,
    clock: Clock,
    root: JoinHandle<Exit>,
    stop: Option<oneshot::Sender<()>>,
}

impl<M: Message> System<M> {
    /// Checks the spec, builds the tree under `root` (its path is
    /// `/<name>`), starts every child in order, and returns once all have
    /// started. A child that fails to start fails the whole start, as in
    /// OTP: the children started before it are stopped, none after it is
    /// started, and the error names it.
    ///
    /// The tokio runtime must have its time driver enabled: start and
    /// shutdown timeouts are measured in wall time.
    pub async fn start(root: SupervisorSpec<M>, clock: Clock) -> Result<Self, SystemError> {
        let mut root = root;
        root.prepare()
            .map_err(|e| SystemError::InvalidSpec(e.to_string()))?;
        let shared = Arc::new(SystemShared::default());
        let path: Arc<str> = format!("/{}", root.name).into();
        let node = Node::build(&root, path.clone(), None, &shared);
        let mut mailboxes = HashMap::new();
        node.collect(&mut mailboxes);
        let (stop_tx, stop_rx) = oneshot::channel();
        let (ready_tx, ready_rx) = oneshot::channel();
        let span = tracing::info_span!("actor", path = %path);
        let tree = Arc::clone(&node);
        let run = run_supervisor(node, Arc::new(root), clock.clone(), stop_rx, ready_tx);
        let root = tokio::spawn(
            async move {
                let exit = run.await;
                // Nothing in the tree runs again: close every mailbox, so
                // that waiting senders finish and later sends are refused.
                let why = match &exit {
                    Exit::Failed(_) => "the root supervisor gave up",
                    Exit::Normal | Exit::Shutdown => "the system has shut down",
                };
                tree.close_all(why);
                exit
            }
            .instrument(span),
        );
        match ready_rx.await {
            Ok(Ok(())) => Ok(Self {
                mailboxes,
                shared,
                clock,
                root,
                stop: Some(stop_tx),
            }),
            Ok(Err(failure)) => {
                let _ = root.await;
                Err(SystemError::FailedToStart {
                    path: failure.path,
                    reason: failure.reason,
                })
            }
            Err(_) => Err(match root.await {
                Err(e) => SystemError::RootLost(e.to_string()),
                Ok(exit) => SystemError::RootLost(format!("{exit:?} before it had started")),
            }),
        }
    }

    /// The mailbox at `path` (such as `/root/mobile/auto_move`, or a
    /// supervisor's path for its control actor), for code outside the tree.
    pub fn addr(&self, path: &str) -> Option<Addr<M>> {
        self.mailboxes.get(path).map(|mailbox| Addr {
            mailbox: Arc::clone(mailbox),
            clock: self.clock.clone(),
        })
    }

    /// The system's clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// Dead letters so far (the first 10 000).
    pub fn dead_letters(&self) -> Vec<DeadLetter> {
        self.shared
            .dead_letters
            .lock()
            .map(|d| d.clone())
            .unwrap_or_default()
    }

    /// Every actor's counters, in tree order.
    pub fn stats(&self) -> Vec<Arc<ActorStats>> {
        self.shared
            .stats
            .lock()
            .map(|s| s.clone())
            .unwrap_or_default()
    }

    /// Waits until the root supervisor ends by itself: `Err` with the reason
    /// when it gave up.
    pub async fn wait(mut self) -> Result<(), SystemError> {
        let root = &mut self.root;
        Self::outcome(root.await)
    }

    /// Stops every child in reverse order and waits for the root.
    pub async fn shutdown(mut self) -> Result<(), SystemError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        let root = &mut self.root;
        Self::outcome(root.await)
    }

    /// Waits for the root and turns the outcome into the process's exit
    /// code, for a program's `main`: success when the tree stopped, and when
    /// the root gave up, the reason on stderr (and as an error event) and
    /// exit code 1.
    pub async fn exit_code(self) -> std::process::ExitCode {
        match self.wait().await {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                tracing::error!(reason = %e, "the actor system ended");
                eprintln!("error: {e}");
                std::process::ExitCode::FAILURE
            }
        }
    }

    fn outcome(r: Result<Exit, tokio::task::JoinError>) -> Result<(), SystemError> {
        match r {
            Ok(Exit::Normal | Exit::Shutdown) => Ok(()),
            Ok(Exit::Failed(f)) => Err(SystemError::RootGaveUp(f.0)),
            Err(e) => Err(SystemError::RootLost(e.to_string())),
        }
    }
}
