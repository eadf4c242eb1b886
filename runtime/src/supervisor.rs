//! Supervision trees: child specs, strategies, restart intensity, routing.
//!
//! A [`SupervisorSpec`] is pure data plus closures built from config. When
//! the system starts, the whole tree of routing [`Node`]s and mailboxes is
//! built once; supervisor tasks then start, stop and restart the actor
//! instances behind those mailboxes.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;
use tokio::task::{AbortHandle, Id, JoinSet};
use tracing::Instrument;

use crate::actor::{Actor, Context, Failure, Flow, Message};
use crate::clock::Clock;
use crate::mailbox::{Mailbox, TellError};
use crate::panic::{panic_message, CatchUnwind};
use crate::system::SystemShared;
use crate::telemetry::ActorStats;

/// How a supervisor reacts when a child fails (OTP's strategies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Restart only the failed child.
    OneForOne,
    /// Stop all other children, then restart all of them.
    OneForAll,
    /// Stop the children started after the failed one, then restart it and them.
    RestForOne,
}

/// When a child is restarted (OTP's restart types).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// Always, even after a normal exit.
    Permanent,
    /// Only after a failure.
    Transient,
    /// Never.
    Temporary,
}

/// Where a routed message came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RouteFrom {
    /// The supervisor's child with this index (in spec order).
    Child(usize),
    /// The supervisor's own parent, or outside the tree.
    Parent,
}

/// A router's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// To the child with this index; a supervisor child routes it further.
    Child(usize),
    /// Up to this supervisor's parent, whose router decides.
    Parent,
    /// Nowhere: the message becomes a dead letter.
    Drop,
}

type Router<M> = Arc<dyn Fn(&M, RouteFrom) -> Route + Send + Sync>;
type WorkerStartFn<M> = Arc<dyn Fn(WorkerStart<M>) -> BoxedExit + Send + Sync>;
type BoxedExit = std::pin::Pin<Box<dyn std::future::Future<Output = Exit> + Send>>;

/// How a child ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Exit {
    /// It chose to stop.
    Normal,
    /// Its supervisor stopped it.
    Shutdown,
    /// It failed.
    Failed(Failure),
}

/// A child of a supervisor: an actor or another supervisor.
pub struct ChildSpec<M: Message> {
    name: String,
    restart: Restart,
    /// `None`: wait as long as it takes (the default for supervisors).
    shutdown: Option<Duration>,
    kind: ChildKind<M>,
}

enum ChildKind<M: Message> {
    Worker {
        start: WorkerStartFn<M>,
        capacity: usize,
    },
    Supervisor(SupervisorSpec<M>),
}

impl<M: Message> ChildSpec<M> {
    /// An actor made by `factory` on every (re)start, with a mailbox of
    /// `capacity` messages. Permanent, with a 5 s shutdown timeout.
    pub fn worker<A, F>(name: impl Into<String>, capacity: usize, factory: F) -> Self
    where
        A: Actor<Routed = M>,
        F: Fn() -> A + Send + Sync + 'static,
    {
        let factory = Arc::new(factory);
        let start: WorkerStartFn<M> = Arc::new(move |ws: WorkerStart<M>| {
            let factory = Arc::clone(&factory);
            Box::pin(run_worker(move || (*factory)(), ws))
        });
        Self {
            name: name.into(),
            restart: Restart::Permanent,
            shutdown: Some(Duration::from_secs(5)),
            kind: ChildKind::Worker { start, capacity },
        }
    }

    /// A nested supervisor. Permanent, waiting for its children to stop.
    pub fn supervisor(spec: SupervisorSpec<M>) -> Self {
        Self {
            name: spec.name.clone(),
            restart: Restart::Permanent,
            shutdown: None,
            kind: ChildKind::Supervisor(spec),
        }
    }

    /// Sets the restart type.
    pub fn restart(mut self, restart: Restart) -> Self {
        self.restart = restart;
        self
    }

    /// Sets how long a stop may take before the child is aborted.
    pub fn shutdown(mut self, timeout: Duration) -> Self {
        self.shutdown = Some(timeout);
        self
    }

    /// The child's name, the last part of its path.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A supervisor: its children, strategy, restart intensity and router.
pub struct SupervisorSpec<M: Message> {
    pub(crate) name: String,
    strategy: Strategy,
    intensity: usize,
    period: Duration,
    children: Vec<ChildSpec<M>>,
    router: Router<M>,
}

impl<M: Message> SupervisorSpec<M> {
    /// A one-for-one supervisor allowing OTP's default of 1 restart in 5 s,
    /// whose router drops everything until [`SupervisorSpec::router`] is set.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            strategy: Strategy::OneForOne,
            intensity: 1,
            period: Duration::from_secs(5),
            children: Vec::new(),
            router: Arc::new(|_, _| Route::Drop),
        }
    }

    /// Sets the strategy.
    pub fn strategy(mut self, strategy: Strategy) -> Self {
        self.strategy = strategy;
        self
    }

    /// At most `restarts` restarts within `period` (on the system clock);
    /// one more and the supervisor gives up.
    pub fn intensity(mut self, restarts: usize, period: Duration) -> Self {
        self.intensity = restarts;
        self.period = period;
        self
    }

    /// Adds a child; children start in the order they are added.
    pub fn child(mut self, child: ChildSpec<M>) -> Self {
        self.children.push(child);
        self
    }

    /// The index of the child called `name`, for building a router.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.children.iter().position(|c| c.name == name)
    }

    /// Sets the router: where each message from a child (or from above)
    /// goes. It runs in the sender's task, so keep it quick.
    pub fn router(mut self, f: impl Fn(&M, RouteFrom) -> Route + Send + Sync + 'static) -> Self {
        self.router = Arc::new(f);
        self
    }
}

/// The routing state of one supervisor, built once when the system starts
/// and shared by its children's contexts. Mailboxes live here, so they
/// outlive every actor instance.
pub(crate) struct Node<M: Message> {
    pub(crate) path: Arc<str>,
    pub(crate) children: Vec<NodeChild<M>>,
    router: Router<M>,
    parent: Option<(Weak<Node<M>>, usize)>,
    pub(crate) system: Arc<SystemShared>,
}

pub(crate) enum NodeChild<M: Message> {
    Worker(Arc<Mailbox<M>>),
    Supervisor(Arc<Node<M>>),
}

/// Where a route ends: the node holding the mailbox (`None` for the node
/// the route started at) and the child's index there.
type Target<M> = (Option<Arc<Node<M>>>, usize);

/// Routes never loop more than this many supervisors deep.
const MAX_HOPS: usize = 32;

impl<M: Message> Node<M> {
    pub(crate) fn build(
        spec: &SupervisorSpec<M>,
        path: Arc<str>,
        parent: Option<(Weak<Node<M>>, usize)>,
        system: &Arc<SystemShared>,
    ) -> Arc<Self> {
        Arc::new_cyclic(|me| {
            let children = spec
                .children
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let child_path: Arc<str> = format!("{path}/{}", c.name).into();
                    match &c.kind {
                        ChildKind::Worker { capacity, .. } => {
                            let stats = Arc::new(ActorStats::new(child_path.clone(), *capacity));
                            system.register(Arc::clone(&stats));
                            NodeChild::Worker(Arc::new(Mailbox::new(child_path, *capacity, stats)))
                        }
                        ChildKind::Supervisor(sub) => NodeChild::Supervisor(Node::build(
                            sub,
                            child_path,
                            Some((me.clone(), i)),
                            system,
                        )),
                    }
                })
                .collect();
            Node {
                path,
                children,
                router: Arc::clone(&spec.router),
                parent,
                system: Arc::clone(system),
            }
        })
    }

    /// Follows routers from this node until a mailbox is reached: the
    /// mailbox's node (`None` for this one, so the common sibling route
    /// costs no reference counting) and the child's index there.
    fn resolve(&self, msg: &M, from: RouteFrom) -> Result<Target<M>, String> {
        let mut hop: Option<Arc<Node<M>>> = None;
        let mut from = from;
        for _ in 0..MAX_HOPS {
            let node: &Node<M> = hop.as_deref().unwrap_or(self);
            match (node.router)(msg, from) {
                Route::Child(i) => match node.children.get(i) {
                    Some(NodeChild::Worker(_)) => return Ok((hop, i)),
                    Some(NodeChild::Supervisor(sub)) => {
                        let sub = Arc::clone(sub);
                        from = RouteFrom::Parent;
                        hop = Some(sub);
                    }
                    None => {
                        return Err(format!(
                            "{} routed to child {i}, which does not exist",
                            node.path
                        ))
                    }
                },
                Route::Parent => match &node.parent {
                    Some((weak, me)) => match weak.upgrade() {
                        Some(p) => {
                            from = RouteFrom::Child(*me);
                            hop = Some(p);
                        }
                        None => return Err(format!("{} has shut down", node.path)),
                    },
                    None => return Err(format!("{} is the root and has no parent", node.path)),
                },
                Route::Drop => return Err(format!("dropped by the router of {}", node.path)),
            }
        }
        Err(format!(
            "more than {MAX_HOPS} supervisors on the route: a routing loop"
        ))
    }

    /// The mailbox of worker child `i` (which [`Self::resolve`] checked).
    fn worker(&self, i: usize) -> Option<&Mailbox<M>> {
        match self.children.get(i) {
            Some(NodeChild::Worker(mb)) => Some(mb),
            _ => None,
        }
    }

    fn unroutable(&self, msg: &M, why: String) -> TellError<M> {
        let kind = msg.kind();
        self.system.dead_letter(&self.path, kind, &why);
        TellError::Unroutable { kind, why }
    }

    pub(crate) async fn route_and_send(&self, msg: M, from: RouteFrom) -> Result<(), TellError<M>> {
        match self.resolve(&msg, from) {
            Ok((None, i)) => match self.worker(i) {
                Some(mb) => mb.send(msg).await,
                None => Err(self.unroutable(&msg, format!("child {i} is not an actor"))),
            },
            Ok((Some(node), i)) => match node.worker(i) {
                Some(mb) => mb.send(msg).await,
                None => Err(self.unroutable(&msg, format!("child {i} is not an actor"))),
            },
            Err(why) => Err(self.unroutable(&msg, why)),
        }
    }

    pub(crate) fn route_and_try_send(&self, msg: M, from: RouteFrom) -> Result<(), TellError<M>> {
        match self.resolve(&msg, from) {
            Ok((None, i)) => match self.worker(i) {
                Some(mb) => mb.try_send(msg),
                None => Err(self.unroutable(&msg, format!("child {i} is not an actor"))),
            },
            Ok((Some(node), i)) => match node.worker(i) {
                Some(mb) => mb.try_send(msg),
                None => Err(self.unroutable(&msg, format!("child {i} is not an actor"))),
            },
            Err(why) => Err(self.unroutable(&msg, why)),
        }
    }

    /// The mailbox at `path`, below this node.
    pub(crate) fn find(&self, path: &str) -> Option<Arc<Mailbox<M>>> {
        for c in &self.children {
            match c {
                NodeChild::Worker(mb) if &*mb.path == path => return Some(Arc::clone(mb)),
                NodeChild::Supervisor(sub) => {
                    if let Some(mb) = sub.find(path) {
                        return Some(mb);
                    }
                }
                NodeChild::Worker(_) => {}
            }
        }
        None
    }
}

/// Everything a worker instance needs to run.
pub(crate) struct WorkerStart<M: Message> {
    mailbox: Arc<Mailbox<M>>,
    node: Arc<Node<M>>,
    index: usize,
    clock: Clock,
    stop: oneshot::Receiver<()>,
    ready: oneshot::Sender<()>,
    restarted: Option<Failure>,
}

async fn run_worker<A, F>(factory: F, ws: WorkerStart<RoutedOf<A>>) -> Exit
where
    A: Actor,
    F: FnOnce() -> A,
{
    let WorkerStart {
        mailbox,
        node,
        index,
        clock,
        mut stop,
        ready,
        restarted,
    } = ws;
    let path = mailbox.path.clone();
    let system = Arc::clone(&node.system);
    let mut ctx = Context {
        path: path.clone(),
        stats: Arc::clone(&mailbox.stats),
        node,
        index,
        clock,
    };
    let Some(mut rx) = mailbox.take_receiver() else {
        return Exit::Failed(Failure::new(format!(
            "{path}: mailbox still held by another instance"
        )));
    };
    let mut actor = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(factory)) {
        Ok(a) => a,
        Err(p) => {
            return Exit::Failed(Failure::new(format!(
                "factory panicked: {}",
                panic_message(p.as_ref())
            )))
        }
    };
    if let Some(reason) = &restarted {
        let fut = std::pin::pin!(actor.restarted(reason, &mut ctx));
        if let Some(exit) = hook_failure("restarted", CatchUnwind(fut).await) {
            return exit;
        }
    }
    {
        let fut = std::pin::pin!(actor.started(&mut ctx));
        if let Some(exit) = hook_failure("started", CatchUnwind(fut).await) {
            return exit;
        }
    }
    let _ = ready.send(());
    loop {
        let msg = tokio::select! {
            biased;
            _ = &mut stop => {
                let fut = std::pin::pin!(actor.stopping(&mut ctx));
                let _ = CatchUnwind(fut).await;
                return Exit::Shutdown;
            }
            m = rx.recv() => m,
        };
        let Some(msg) = msg else {
            return Exit::Shutdown;
        };
        let kind = msg.kind();
        let Ok(typed) = A::Msg::try_from(msg) else {
            system.dead_letter(&path, kind, "the actor does not accept this message");
            continue;
        };
        tracing::trace!(kind, "handle");
        let t0 = Instant::now();
        let result = {
            let fut = std::pin::pin!(actor.handle(typed, &mut ctx));
            CatchUnwind(fut).await
        };
        // Only the running instance writes these two counters, so a plain
        // load and store suffice: no locked read-modify-write per message.
        let stats = &ctx.stats;
        let handled = stats.handled.load(Ordering::Relaxed);
        stats.handled.store(handled + 1, Ordering::Relaxed);
        let ns = stats.handling_ns.load(Ordering::Relaxed);
        stats
            .handling_ns
            .store(ns + t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        match result {
            Ok(Ok(Flow::Continue)) => {}
            Ok(Ok(Flow::Stop)) => {
                let fut = std::pin::pin!(actor.stopping(&mut ctx));
                let _ = CatchUnwind(fut).await;
                return Exit::Normal;
            }
            Ok(Err(f)) => return Exit::Failed(Failure::new(format!("handling `{kind}`: {f}"))),
            Err(panic) => {
                // The poison message is gone with the panic; it is reported,
                // never handed to the next instance.
                system.dead_letter(&path, kind, &format!("handler panicked: {panic}"));
                return Exit::Failed(Failure::new(format!("panicked handling `{kind}`: {panic}")));
            }
        }
    }
}

type RoutedOf<A> = <A as Actor>::Routed;

fn hook_failure(hook: &str, r: Result<Result<(), Failure>, String>) -> Option<Exit> {
    match r {
        Ok(Ok(())) => None,
        Ok(Err(f)) => Some(Exit::Failed(Failure::new(format!("{hook}: {f}")))),
        Err(p) => Some(Exit::Failed(Failure::new(format!("{hook} panicked: {p}")))),
    }
}

struct Running {
    id: Id,
    abort: AbortHandle,
    stop: Option<oneshot::Sender<()>>,
}

/// A running supervisor: its children's tasks and its restart history.
struct Supervisor<M: Message> {
    node: Arc<Node<M>>,
    spec: Arc<SupervisorSpec<M>>,
    clock: Clock,
    set: JoinSet<Exit>,
    running: Vec<Option<Running>>,
    /// Children that ended and will not be restarted.
    removed: Vec<bool>,
    restarts: VecDeque<Duration>,
    /// Exits seen while waiting for a particular child to stop.
    pending: VecDeque<(usize, Exit)>,
}

pub(crate) async fn run_supervisor<M: Message>(
    node: Arc<Node<M>>,
    spec: Arc<SupervisorSpec<M>>,
    clock: Clock,
    mut stop: oneshot::Receiver<()>,
    ready: oneshot::Sender<()>,
) -> Exit {
    let n = spec.children.len();
    let mut sup = Supervisor {
        node,
        spec,
        clock,
        set: JoinSet::new(),
        running: (0..n).map(|_| None).collect(),
        removed: vec![false; n],
        restarts: VecDeque::new(),
        pending: VecDeque::new(),
    };
    for i in 0..n {
        sup.start_child(i, None).await;
    }
    let _ = ready.send(());
    loop {
        if let Some((i, exit)) = sup.pending.pop_front() {
            if let Some(exit) = sup.child_exited(i, exit).await {
                return exit;
            }
            continue;
        }
        tokio::select! {
            biased;
            _ = &mut stop => {
                sup.stop_children(0).await;
                return Exit::Shutdown;
            }
            Some(res) = sup.set.join_next_with_id() => {
                let (id, exit) = flatten(res);
                if let Some(i) = sup.index_of(id) {
                    sup.running[i] = None;
                    if let Some(exit) = sup.child_exited(i, exit).await {
                        return exit;
                    }
                }
            }
        }
    }
}

fn flatten(res: Result<(Id, Exit), tokio::task::JoinError>) -> (Id, Exit) {
    match res {
        Ok(v) => v,
        Err(e) => {
            let id = e.id();
            let why = if e.is_panic() {
                format!("panicked: {}", panic_message(e.into_panic().as_ref()))
            } else {
                "aborted".to_string()
            };
            (id, Exit::Failed(Failure::new(why)))
        }
    }
}

impl<M: Message> Supervisor<M> {
    fn index_of(&self, id: Id) -> Option<usize> {
        self.running
            .iter()
            .position(|r| r.as_ref().is_some_and(|r| r.id == id))
    }

    fn child_path(&self, i: usize) -> String {
        format!("{}/{}", self.node.path, self.spec.children[i].name)
    }

    /// Starts child `i` and waits until it is running (or has failed).
    ///
    /// Boxed with an explicit `Send`: supervisors start supervisors, and the
    /// compiler cannot infer `Send` through that recursion.
    fn start_child(
        &mut self,
        i: usize,
        restarted: Option<Failure>,
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send + '_>> {
        Box::pin(async move {
            let (stop_tx, stop_rx) = oneshot::channel();
            let (ready_tx, ready_rx) = oneshot::channel();
            let path = self.child_path(i);
            let span = tracing::info_span!("actor", path = %path);
            let abort = match (&self.spec.children[i].kind, &self.node.children[i]) {
                (ChildKind::Worker { start, .. }, NodeChild::Worker(mb)) => {
                    if restarted.is_some() {
                        mb.stats.restarts.fetch_add(1, Ordering::Relaxed);
                    }
                    let fut = start(WorkerStart {
                        mailbox: Arc::clone(mb),
                        node: Arc::clone(&self.node),
                        index: i,
                        clock: self.clock.clone(),
                        stop: stop_rx,
                        ready: ready_tx,
                        restarted,
                    });
                    self.set.spawn(fut.instrument(span))
                }
                (ChildKind::Supervisor(sub), NodeChild::Supervisor(sub_node)) => {
                    let fut = run_supervisor(
                        Arc::clone(sub_node),
                        Arc::new(sub.share()),
                        self.clock.clone(),
                        stop_rx,
                        ready_tx,
                    );
                    self.set.spawn(fut.instrument(span))
                }
                _ => unreachable!("nodes are built from the same spec"),
            };
            self.running[i] = Some(Running {
                id: abort.id(),
                abort,
                stop: Some(stop_tx),
            });
            // A child that fails while starting drops `ready`; its exit then
            // arrives through the join set like any other.
            let _ = ready_rx.await;
        })
    }

    /// Stops the running children with index `from..`, youngest first.
    async fn stop_children(&mut self, from: usize) {
        for j in (from..self.running.len()).rev() {
            self.stop_child(j).await;
        }
    }

    async fn stop_child(&mut self, j: usize) {
        let Some(mut r) = self.running[j].take() else {
            return;
        };
        if let Some(stop) = r.stop.take() {
            let _ = stop.send(());
        }
        let deadline = self.spec.children[j].shutdown.map(|d| Instant::now() + d);
        loop {
            let next = match deadline {
                Some(d) => {
                    match tokio::time::timeout_at(d.into(), self.set.join_next_with_id()).await {
                        Ok(n) => n,
                        Err(_) => {
                            tracing::warn!(actor = %self.child_path(j), "missed its shutdown timeout; aborting");
                            r.abort.abort();
                            // Wait for the aborted task without a deadline.
                            self.wait_for(r.id).await;
                            return;
                        }
                    }
                }
                None => self.set.join_next_with_id().await,
            };
            let Some(res) = next else { return };
            let (id, exit) = flatten(res);
            if id == r.id {
                return;
            }
            self.note_other_exit(id, exit);
        }
    }

    async fn wait_for(&mut self, target: Id) {
        while let Some(res) = self.set.join_next_with_id().await {
            let (id, exit) = flatten(res);
            if id == target {
                return;
            }
            self.note_other_exit(id, exit);
        }
    }

    fn note_other_exit(&mut self, id: Id, exit: Exit) {
        if let Some(k) = self.index_of(id) {
            self.running[k] = None;
            self.pending.push_back((k, exit));
        }
    }

    /// Applies the restart type, intensity and strategy to child `i`'s exit.
    /// Returns the supervisor's own exit when it gives up.
    async fn child_exited(&mut self, i: usize, exit: Exit) -> Option<Exit> {
        let child = &self.spec.children[i];
        let path = self.child_path(i);
        let failure = match &exit {
            Exit::Failed(f) => {
                tracing::warn!(actor = %path, reason = %f, "child failed");
                Some(f.clone())
            }
            Exit::Normal | Exit::Shutdown => None,
        };
        let restart = match child.restart {
            Restart::Permanent => true,
            Restart::Transient => failure.is_some(),
            Restart::Temporary => false,
        };
        if !restart {
            self.removed[i] = true;
            return None;
        }
        let reason = failure.unwrap_or_else(|| Failure::new("exited normally"));
        let now = self.clock.now();
        self.restarts.push_back(now);
        while self
            .restarts
            .front()
            .is_some_and(|t| now.saturating_sub(*t) > self.spec.period)
        {
            self.restarts.pop_front();
        }
        if self.restarts.len() > self.spec.intensity {
            let why = format!(
                "{}: reached max restart intensity ({} in {:?}); last failure of {path}: {reason}",
                self.node.path, self.spec.intensity, self.spec.period
            );
            tracing::error!(actor = %self.node.path, reason = %why, "giving up; escalating to parent");
            self.stop_children(0).await;
            return Some(Exit::Failed(Failure::new(why)));
        }
        let sibling_reason = Failure::new(format!("sibling {path} failed: {reason}"));
        let first = match self.spec.strategy {
            Strategy::OneForOne => {
                tracing::warn!(actor = %path, reason = %reason, "restarting");
                self.start_child(i, Some(reason)).await;
                return None;
            }
            Strategy::OneForAll => 0,
            Strategy::RestForOne => i,
        };
        for j in (first..self.running.len()).rev() {
            if j != i {
                self.stop_child(j).await;
            }
        }
        for j in first..self.running.len() {
            if self.removed[j] {
                continue;
            }
            if j != i && self.spec.children[j].restart == Restart::Temporary {
                self.removed[j] = true;
                continue;
            }
            let why = if j == i {
                reason.clone()
            } else {
                sibling_reason.clone()
            };
            tracing::warn!(actor = %self.child_path(j), reason = %why, "restarting");
            self.start_child(j, Some(why)).await;
        }
        None
    }
}

impl<M: Message> SupervisorSpec<M> {
    /// A copy that shares the closures, for restarting a nested supervisor.
    fn share(&self) -> SupervisorSpec<M> {
        SupervisorSpec {
            name: self.name.clone(),
            strategy: self.strategy,
            intensity: self.intensity,
            period: self.period,
            children: self.children.iter().map(ChildSpec::share).collect(),
            router: Arc::clone(&self.router),
        }
    }
}

impl<M: Message> ChildSpec<M> {
    fn share(&self) -> ChildSpec<M> {
        ChildSpec {
            name: self.name.clone(),
            restart: self.restart,
            shutdown: self.shutdown,
            kind: match &self.kind {
                ChildKind::Worker { start, capacity } => ChildKind::Worker {
                    start: Arc::clone(start),
                    capacity: *capacity,
                },
                ChildKind::Supervisor(s) => ChildKind::Supervisor(s.share()),
            },
        }
    }
}
