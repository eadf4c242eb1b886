//! Supervision trees: child specs, strategies, restart intensity, routing,
//! and the control actor that lets a supervisor act.
//!
//! A [`SupervisorSpec`] is pure data plus closures built from config. When
//! the system starts, the spec is checked (names, capacities, routers by
//! name) and the whole tree of routing [`Node`]s and mailboxes is built
//! once; supervisor tasks then start, stop and restart the actor instances
//! behind those mailboxes.
//!
//! # How a supervisor keeps track
//!
//! Every start of a child gets a new *generation*. An exit is acted on only
//! if it belongs to the child's current generation, so an exit that arrives
//! while a restart round is stopping siblings (the round's own business) is
//! absorbed into that round instead of being replayed against the fresh
//! instance afterwards, which is what OTP does. A child is `Running`,
//! `Idle` (not running, but a restart round may start it: a transient child
//! that exited normally, or one a round did not reach yet) or `Removed` (a
//! temporary child that ended).

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;
use tokio::task::{AbortHandle, Id, JoinSet};
use tracing::Instrument;

use crate::actor::{Actor, Context, Failure, Flow, Message, Slot};
use crate::clock::Clock;
use crate::mailbox::{Mailbox, SendOpts, StopSignal, TellError};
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
    /// The supervisor's own control actor.
    Control,
    /// The supervisor's own parent, or outside the tree.
    Parent,
}

/// A router's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// To the child with this index; a supervisor child routes it further.
    Child(usize),
    /// To this supervisor's control actor.
    Control,
    /// Up to this supervisor's parent, whose router decides.
    Parent,
    /// Nowhere: the message becomes a dead letter.
    Drop,
    /// To each of these children (bit `i` for child `i`, at most 64), in
    /// index order: a topic with several subscribers. Each copy is made with
    /// [`Message::duplicate`] (a message without one goes to no one, as a
    /// dead letter); a supervisor child routes its copy further. A copy
    /// that cannot be delivered (a closed mailbox, a branch whose router
    /// drops it, a bit that names no child, a full mailbox on `try_send`)
    /// is a dead letter of its own, and the others are still delivered: the
    /// send returns the first such error once every subscriber it can reach
    /// has its copy.
    Many(u64),
}

/// A supervision tree that cannot be built, with the reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SpecError(pub String);

type Router<M> = Arc<dyn Fn(&M, RouteFrom) -> Route + Send + Sync>;
type DeferredRouter<M> = Box<dyn FnOnce(&Names<'_>) -> Result<Router<M>, SpecError> + Send>;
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

/// A child that could not be started: the innermost path, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct StartFailure {
    pub(crate) path: String,
    pub(crate) reason: String,
}

impl StartFailure {
    fn as_failure(&self) -> Failure {
        Failure::new(format!("failed to start {}: {}", self.path, self.reason))
    }
}

/// What a start waits for: `Ok` once the child runs.
type Ready = oneshot::Sender<Result<(), StartFailure>>;

/// A child of a supervisor: an actor or another supervisor.
pub struct ChildSpec<M: Message> {
    name: String,
    restart: Restart,
    /// `None`: wait as long as it takes (the default for supervisors).
    shutdown: Option<Duration>,
    /// `None`: wait as long as it takes (the default for supervisors, whose
    /// children have their own).
    start_timeout: Option<Duration>,
    kind: ChildKind<M>,
}

enum ChildKind<M: Message> {
    Worker {
        start: WorkerStartFn<M>,
        capacity: usize,
    },
    Supervisor(SupervisorSpec<M>),
}

/// The default shutdown and start timeouts of an actor.
const WORKER_TIMEOUT: Duration = Duration::from_secs(5);

/// After an abort, how long to wait for the task to notice before going on
/// without it: an abort only acts at an `.await`, and a handler blocking its
/// thread may never reach one.
const ABORT_GRACE: Duration = Duration::from_millis(25);

fn worker_start<M, A, F>(factory: F) -> WorkerStartFn<M>
where
    M: Message,
    A: Actor<Routed = M>,
    F: Fn() -> A + Send + Sync + 'static,
{
    let factory = Arc::new(factory);
    Arc::new(move |ws: WorkerStart<M>| {
        let factory = Arc::clone(&factory);
        Box::pin(run_worker(move || (*factory)(), ws))
    })
}

impl<M: Message> ChildSpec<M> {
    /// An actor made by `factory` on every (re)start, with a mailbox of
    /// `capacity` messages (at least 1). Permanent, with 5 s to start and
    /// 5 s to stop.
    pub fn worker<A, F>(name: impl Into<String>, capacity: usize, factory: F) -> Self
    where
        A: Actor<Routed = M>,
        F: Fn() -> A + Send + Sync + 'static,
    {
        Self {
            name: name.into(),
            restart: Restart::Permanent,
            shutdown: Some(WORKER_TIMEOUT),
            start_timeout: Some(WORKER_TIMEOUT),
            kind: ChildKind::Worker {
                start: worker_start(factory),
                capacity,
            },
        }
    }

    /// A nested supervisor. Permanent, waiting for its children to start
    /// and to stop (each of them has its own timeouts).
    pub fn supervisor(spec: SupervisorSpec<M>) -> Self {
        Self {
            name: spec.name.clone(),
            restart: Restart::Permanent,
            shutdown: None,
            start_timeout: None,
            kind: ChildKind::Supervisor(spec),
        }
    }

    /// Sets the restart type.
    pub fn restart(mut self, restart: Restart) -> Self {
        self.restart = restart;
        self
    }

    /// Sets how long a stop may take (wall time) before the child is
    /// aborted. `Duration::MAX` waits for ever.
    pub fn shutdown(mut self, timeout: Duration) -> Self {
        self.shutdown = Some(timeout);
        self
    }

    /// Sets how long a start (the factory, `restarted` and `started`) may
    /// take, in wall time, before the child is aborted and the start counts
    /// as failed. OTP has no such limit; a robot's boot needs one.
    pub fn start_timeout(mut self, timeout: Duration) -> Self {
        self.start_timeout = Some(timeout);
        self
    }

    /// The child's name, the last part of its path.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// The control actor of a supervisor.
struct ControlSpec<M: Message> {
    start: WorkerStartFn<M>,
    capacity: usize,
}

/// The router of a supervisor: given, or built from child names when the
/// system starts.
enum RouterSlot<M: Message> {
    Ready(Router<M>),
    /// In a mutex only so that the spec is `Sync`; it is taken once.
    ByName(std::sync::Mutex<Option<DeferredRouter<M>>>),
}

/// A supervisor: its children, strategy, restart intensity, router, and an
/// optional control actor.
pub struct SupervisorSpec<M: Message> {
    pub(crate) name: String,
    strategy: Strategy,
    intensity: usize,
    period: Duration,
    children: Vec<ChildSpec<M>>,
    router: RouterSlot<M>,
    control: Option<ControlSpec<M>>,
}

/// The children of a supervisor by name, for building its router with
/// [`SupervisorSpec::routes`]. Every name is checked when the system starts.
pub struct Names<'a> {
    supervisor: &'a str,
    children: Vec<&'a str>,
}

impl Names<'_> {
    /// The index of the child called `name`.
    pub fn index(&self, name: &str) -> Result<usize, SpecError> {
        self.children
            .iter()
            .position(|c| *c == name)
            .ok_or_else(|| {
                SpecError(format!(
                    "the router of {} names `{name}`, which is not one of its children ({})",
                    self.supervisor,
                    self.children.join(", ")
                ))
            })
    }

    /// The route to the child called `name`.
    pub fn child(&self, name: &str) -> Result<Route, SpecError> {
        self.index(name).map(Route::Child)
    }

    /// The route to every child named, in index order ([`Route::Many`]).
    pub fn children(&self, names: &[&str]) -> Result<Route, SpecError> {
        let mut mask = 0u64;
        for name in names {
            let i = self.index(name)?;
            if i >= 64 {
                return Err(SpecError(format!(
                    "the router of {} fans out to `{name}`, child {i}: only the first 64 children can share a message",
                    self.supervisor
                )));
            }
            mask |= 1 << i;
        }
        Ok(if mask.count_ones() == 1 {
            Route::Child(mask.trailing_zeros() as usize)
        } else {
            Route::Many(mask)
        })
    }

    /// What [`RouteFrom`] says for a message from the child called `name`.
    pub fn from_child(&self, name: &str) -> Result<RouteFrom, SpecError> {
        self.index(name).map(RouteFrom::Child)
    }
}

impl<M: Message> SupervisorSpec<M> {
    /// A one-for-one supervisor allowing OTP's default of 1 restart in 5 s,
    /// whose router drops everything until one is set.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            strategy: Strategy::OneForOne,
            intensity: 1,
            period: Duration::from_secs(5),
            children: Vec::new(),
            router: RouterSlot::Ready(Arc::new(|_, _| Route::Drop)),
            control: None,
        }
    }

    /// Sets the strategy.
    pub fn strategy(mut self, strategy: Strategy) -> Self {
        self.strategy = strategy;
        self
    }

    /// At most `restarts` restarts within `period` (on the system clock, so
    /// simulated time in lockstep); one more and the supervisor gives up.
    pub fn intensity(mut self, restarts: usize, period: Duration) -> Self {
        self.intensity = restarts;
        self.period = period;
        self
    }

    /// Adds a child; children start in the order they are added. Names must
    /// be unique, non-empty and free of `/`: checked when the system starts.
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
        self.router = RouterSlot::Ready(Arc::new(f));
        self
    }

    /// Sets a router built from child names when the system starts:
    /// `build` looks each name up once ([`Names::child`]), so a name that is
    /// not a child fails [`System::start`](crate::System::start) with the
    /// supervisor's path, and routing itself costs no lookups.
    ///
    /// ```
    /// # use runtime::{Route, SupervisorSpec, Message};
    /// # enum Msg { Plan, Path }
    /// # impl Message for Msg {}
    /// let spec = SupervisorSpec::<Msg>::new("mobile").routes(|names| {
    ///     let planner = names.child("path_planner")?;
    ///     let auto_move = names.child("auto_move")?;
    ///     Ok(move |m: &Msg, _from| match m {
    ///         Msg::Plan => planner,
    ///         Msg::Path => auto_move,
    ///     })
    /// });
    /// ```
    pub fn routes<R>(
        mut self,
        build: impl FnOnce(&Names<'_>) -> Result<R, SpecError> + Send + 'static,
    ) -> Self
    where
        R: Fn(&M, RouteFrom) -> Route + Send + Sync + 'static,
    {
        let deferred: DeferredRouter<M> =
            Box::new(move |names| build(names).map(|r| Arc::new(r) as Router<M>));
        self.router = RouterSlot::ByName(std::sync::Mutex::new(Some(deferred)));
        self
    }

    /// Gives the supervisor a control actor: the place for its logic. What
    /// children [`emit`](crate::Context::emit), and what the router sends to
    /// [`Route::Control`], reaches it; it sends to its children through the
    /// same router (from [`RouteFrom::Control`]) and emits to the parent
    /// supervisor's control actor. Its path is the supervisor's, so
    /// [`System::addr`](crate::System::addr) of the supervisor reaches it. It
    /// starts before the children and stops after them; when it fails it
    /// alone is restarted (counted in the intensity).
    pub fn control<A, F>(mut self, capacity: usize, factory: F) -> Self
    where
        A: Actor<Routed = M>,
        F: Fn() -> A + Send + Sync + 'static,
    {
        self.control = Some(ControlSpec {
            start: worker_start(factory),
            capacity,
        });
        self
    }

    /// Checks names and capacities in the whole tree, without building
    /// routers. [`System::start`](crate::System::start) runs it too.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.validate_at(&format!("/{}", self.name))
    }

    fn validate_at(&self, path: &str) -> Result<(), SpecError> {
        check_name(&self.name, path)?;
        if self.period.is_zero() {
            return Err(SpecError(format!(
                "{path}: a restart period of zero counts no restarts, so a crash loop would never escalate; give it a period above zero (OTP requires one too)"
            )));
        }
        if let Some(c) = &self.control {
            check_capacity(c.capacity, &format!("{path} (its control actor)"))?;
        }
        let mut seen = HashMap::new();
        for (i, c) in self.children.iter().enumerate() {
            let child_path = format!("{path}/{}", c.name);
            check_name(&c.name, &child_path)?;
            if let Some(j) = seen.insert(c.name.as_str(), i) {
                return Err(SpecError(format!(
                    "{path} has two children named `{}` (number {} and {}): a path must name one actor",
                    c.name,
                    j + 1,
                    i + 1
                )));
            }
            match &c.kind {
                ChildKind::Worker { capacity, .. } => check_capacity(*capacity, &child_path)?,
                ChildKind::Supervisor(sub) => sub.validate_at(&child_path)?,
            }
        }
        Ok(())
    }

    /// Validates, then builds the routers given by name, in the whole tree.
    pub(crate) fn prepare(&mut self) -> Result<(), SpecError> {
        self.validate()?;
        self.build_routers(&format!("/{}", self.name))
    }

    fn build_routers(&mut self, path: &str) -> Result<(), SpecError> {
        let slot = std::mem::replace(&mut self.router, RouterSlot::Ready(Arc::new(drop_all)));
        self.router = match slot {
            RouterSlot::ByName(build) => {
                let names = Names {
                    supervisor: path,
                    children: self.children.iter().map(|c| c.name.as_str()).collect(),
                };
                let build =
                    build.into_inner().ok().flatten().ok_or_else(|| {
                        SpecError(format!("{path}: its router was already built"))
                    })?;
                RouterSlot::Ready(build(&names)?)
            }
            ready => ready,
        };
        for c in &mut self.children {
            if let ChildKind::Supervisor(sub) = &mut c.kind {
                let sub_path = format!("{path}/{}", c.name);
                sub.build_routers(&sub_path)?;
            }
        }
        Ok(())
    }

    fn ready_router(&self) -> Router<M> {
        match &self.router {
            RouterSlot::Ready(r) => Arc::clone(r),
            // `prepare` resolved every router before anything was built.
            RouterSlot::ByName(_) => Arc::new(drop_all),
        }
    }

    /// A copy that shares the closures, for restarting a nested supervisor.
    fn share(&self) -> SupervisorSpec<M> {
        SupervisorSpec {
            name: self.name.clone(),
            strategy: self.strategy,
            intensity: self.intensity,
            period: self.period,
            children: self.children.iter().map(ChildSpec::share).collect(),
            router: RouterSlot::Ready(self.ready_router()),
            control: self.control.as_ref().map(|c| ControlSpec {
                start: Arc::clone(&c.start),
                capacity: c.capacity,
            }),
        }
    }
}

fn drop_all<M>(_: &M, _: RouteFrom) -> Route {
    Route::Drop
}

fn check_name(name: &str, path: &str) -> Result<(), SpecError> {
    if name.is_empty() || name.contains('/') {
        return Err(SpecError(format!(
            "{path}: `{name}` is not a valid name (it must be non-empty and contain no `/`)"
        )));
    }
    Ok(())
}

fn check_capacity(capacity: usize, path: &str) -> Result<(), SpecError> {
    if capacity == 0 {
        return Err(SpecError(format!(
            "{path}: a mailbox of capacity 0 can hold no message; give it at least 1"
        )));
    }
    let most = tokio::sync::Semaphore::MAX_PERMITS;
    if capacity > most {
        return Err(SpecError(format!(
            "{path}: a mailbox of capacity {capacity} is more than the channel holds ({most})"
        )));
    }
    Ok(())
}

impl<M: Message> ChildSpec<M> {
    fn share(&self) -> ChildSpec<M> {
        ChildSpec {
            name: self.name.clone(),
            restart: self.restart,
            shutdown: self.shutdown,
            start_timeout: self.start_timeout,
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

/// The routing state of one supervisor, built once when the system starts
/// and shared by its children's contexts. Mailboxes live here, so they
/// outlive every actor instance.
pub(crate) struct Node<M: Message> {
    pub(crate) path: Arc<str>,
    pub(crate) children: Vec<NodeChild<M>>,
    pub(crate) control: Option<Arc<Mailbox<M>>>,
    router: Router<M>,
    parent: Option<(Weak<Node<M>>, usize)>,
    pub(crate) system: Arc<SystemShared>,
}

pub(crate) enum NodeChild<M: Message> {
    Worker(Arc<Mailbox<M>>),
    Supervisor(Arc<Node<M>>),
}

/// Where a route ends: the node holding the mailbox (`None` for the node
/// the route started at) and the slot there.
type Target<M> = (Option<Arc<Node<M>>>, Slot);

/// A mailbox and the copy of a fanned-out message it gets.
type Delivery<M> = (Arc<Mailbox<M>>, M);

/// A fan-out's deliveries, and the first error of a branch that reaches no
/// mailbox (already a dead letter).
type FanOut<M> = (Vec<Delivery<M>>, Option<TellError<M>>);

/// Routes never loop more than this many supervisors deep.
const MAX_HOPS: usize = 32;

/// `resolve`'s word for "this route fans out": the caller follows it with
/// `resolve_all`. A request (an ask) cannot fan out, and says so.
const FAN_OUT: &str = "a request cannot be fanned out to several actors (Route::Many)";

fn new_mailbox<M: Message>(
    path: Arc<str>,
    capacity: usize,
    system: &Arc<SystemShared>,
) -> Arc<Mailbox<M>> {
    let stats = Arc::new(ActorStats::new(path.clone(), capacity));
    system.register(Arc::clone(&stats));
    Arc::new(Mailbox::new(path, capacity, stats, Arc::clone(system)))
}

impl<M: Message> Node<M> {
    pub(crate) fn build(
        spec: &SupervisorSpec<M>,
        path: Arc<str>,
        parent: Option<(Weak<Node<M>>, usize)>,
        system: &Arc<SystemShared>,
    ) -> Arc<Self> {
        Arc::new_cyclic(|me| {
            let control = spec
                .control
                .as_ref()
                .map(|c| new_mailbox(path.clone(), c.capacity, system));
            let children = spec
                .children
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let child_path: Arc<str> = format!("{path}/{}", c.name).into();
                    match &c.kind {
                        ChildKind::Worker { capacity, .. } => {
                            NodeChild::Worker(new_mailbox(child_path, *capacity, system))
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
                control,
                router: spec.ready_router(),
                parent,
                system: Arc::clone(system),
            }
        })
    }

    /// Follows routers from this node until a mailbox is reached: the
    /// mailbox's node (`None` for this one, so the common sibling route
    /// costs no reference counting) and the slot there.
    fn resolve(&self, msg: &M, from: RouteFrom) -> Result<Target<M>, String> {
        let mut hop: Option<Arc<Node<M>>> = None;
        let mut from = from;
        for _ in 0..MAX_HOPS {
            let node: &Node<M> = hop.as_deref().unwrap_or(self);
            match (node.router)(msg, from) {
                Route::Child(i) => match node.children.get(i) {
                    Some(NodeChild::Worker(_)) => return Ok((hop, Slot::Child(i))),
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
                Route::Control => {
                    return match node.control {
                        Some(_) => Ok((hop, Slot::Control)),
                        None => Err(format!(
                            "{} routed to its control actor, and it has none",
                            node.path
                        )),
                    }
                }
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
                Route::Many(_) => return Err(FAN_OUT.to_string()),
            }
        }
        Err(format!(
            "more than {MAX_HOPS} supervisors on the route: a routing loop"
        ))
    }

    /// Every mailbox a fanned-out message goes to, in order, and why each
    /// branch that reaches none does not (a sub-supervisor's router drops
    /// it, a bit names no child, a loop). Rare enough (one topic, a few
    /// subscribers) to follow the routers again rather than slow the
    /// single-target path.
    fn resolve_all(
        self: &Arc<Self>,
        msg: &M,
        from: RouteFrom,
        out: &mut Vec<Arc<Mailbox<M>>>,
        failed: &mut Vec<String>,
        depth: usize,
    ) {
        if depth > MAX_HOPS {
            failed.push(format!(
                "more than {MAX_HOPS} supervisors on the route: a routing loop"
            ));
            return;
        }
        let children: Vec<usize> = match (self.router)(msg, from) {
            Route::Many(mask) => (0..64).filter(|i| mask & (1 << i) != 0).collect(),
            Route::Child(i) => vec![i],
            Route::Control => {
                match &self.control {
                    Some(mb) => out.push(Arc::clone(mb)),
                    None => failed.push(format!(
                        "{} routed to its control actor, and it has none",
                        self.path
                    )),
                }
                return;
            }
            Route::Parent => {
                match &self.parent {
                    Some((weak, me)) => match weak.upgrade() {
                        Some(p) => {
                            p.resolve_all(msg, RouteFrom::Child(*me), out, failed, depth + 1)
                        }
                        None => failed.push(format!("{} has shut down", self.path)),
                    },
                    None => failed.push(format!("{} is the root and has no parent", self.path)),
                }
                return;
            }
            Route::Drop => {
                failed.push(format!("dropped by the router of {}", self.path));
                return;
            }
        };
        for i in children {
            match self.children.get(i) {
                Some(NodeChild::Worker(mb)) => out.push(Arc::clone(mb)),
                Some(NodeChild::Supervisor(sub)) => {
                    sub.resolve_all(msg, RouteFrom::Parent, out, failed, depth + 1)
                }
                None => failed.push(format!(
                    "{} routed to child {i}, which does not exist",
                    self.path
                )),
            }
        }
    }

    /// The mailboxes of a fanned-out message, from this node, after
    /// recording a dead letter for each branch that reaches none; the
    /// first such branch's error, if any.
    fn fan_out_targets(
        self: &Arc<Self>,
        msg: &M,
        from: RouteFrom,
    ) -> (Vec<Arc<Mailbox<M>>>, Option<TellError<M>>) {
        let (mut out, mut failed) = (Vec::new(), Vec::new());
        self.resolve_all(msg, from, &mut out, &mut failed, 0);
        let mut first = None;
        for why in failed {
            let e = self.unroutable(msg, why);
            first.get_or_insert(e);
        }
        (out, first)
    }

    /// The fanned-out message's mailboxes, each with its copy (the last
    /// with the original), and the first error of a branch that reaches
    /// none (already a dead letter); or the dead letter the whole message
    /// became (no target at all, no `duplicate`).
    fn fan_out_copies(
        self: &Arc<Self>,
        msg: M,
        from: RouteFrom,
    ) -> Result<FanOut<M>, TellError<M>> {
        let (targets, first) = self.fan_out_targets(&msg, from);
        if targets.is_empty() {
            return Err(
                first.unwrap_or_else(|| self.unroutable(&msg, "a fan-out to no one".into()))
            );
        }
        let mut copies = Vec::with_capacity(targets.len());
        for _ in 1..targets.len() {
            match msg.duplicate() {
                Some(copy) => copies.push(copy),
                None => {
                    return Err(self.unroutable(
                        &msg,
                        "a fan-out needs `Message::duplicate`, and this message has none".into(),
                    ))
                }
            }
        }
        copies.push(msg);
        Ok((targets.into_iter().zip(copies).collect(), first))
    }

    /// Delivers a copy to every target, in order. A target that cannot take
    /// its copy (its mailbox closed: a dead letter) does not keep the copy
    /// from the targets after it, which would otherwise lose a topic to one
    /// dead subscriber; the first such error is returned once all are
    /// served. A sender being stopped stops at once.
    async fn fan_out(
        self: &Arc<Self>,
        msg: M,
        from: RouteFrom,
        opts: SendOpts<'_>,
    ) -> Result<(), TellError<M>> {
        let (deliveries, mut first) = self.fan_out_copies(msg, from)?;
        for (mb, copy) in deliveries {
            match mb.send(copy, opts).await {
                Ok(()) => {}
                Err(e @ TellError::Stopping { .. }) => return Err(e),
                Err(e) => {
                    first.get_or_insert(e);
                }
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// [`Node::fan_out`] without waiting: a full mailbox loses its copy
    /// (counted as a drop), the others still get theirs.
    fn try_fan_out(self: &Arc<Self>, msg: M, from: RouteFrom) -> Result<(), TellError<M>> {
        let (deliveries, mut first) = self.fan_out_copies(msg, from)?;
        for (mb, copy) in deliveries {
            if let Err(e) = mb.try_send(copy) {
                first.get_or_insert(e);
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// The mailbox in `slot`, if it holds one.
    pub(crate) fn mailbox(&self, slot: Slot) -> Option<&Arc<Mailbox<M>>> {
        match slot {
            Slot::Child(i) => match self.children.get(i) {
                Some(NodeChild::Worker(mb)) => Some(mb),
                _ => None,
            },
            Slot::Control => self.control.as_ref(),
        }
    }

    fn unroutable(&self, msg: &M, why: String) -> TellError<M> {
        let kind = msg.kind();
        self.system.dead_letter(&self.path, kind, &why);
        TellError::Unroutable { kind, why }
    }

    /// The target mailbox of `msg`, or the dead letter it became.
    fn target(&self, msg: &M, from: RouteFrom) -> Result<Target<M>, String> {
        let (node, slot) = self.resolve(msg, from)?;
        let found = match &node {
            None => self.mailbox(slot).is_some(),
            Some(n) => n.mailbox(slot).is_some(),
        };
        if found {
            Ok((node, slot))
        } else {
            Err(format!("{slot:?} is not an actor"))
        }
    }

    pub(crate) async fn route_and_send(
        self: &Arc<Self>,
        msg: M,
        from: RouteFrom,
        opts: SendOpts<'_>,
    ) -> Result<(), TellError<M>> {
        match self.resolve(&msg, from) {
            Ok((None, slot)) => match self.mailbox(slot) {
                Some(mb) => mb.send(msg, opts).await,
                None => Err(self.unroutable(&msg, format!("{slot:?} is not an actor"))),
            },
            Ok((Some(node), slot)) => match node.mailbox(slot) {
                Some(mb) => mb.send(msg, opts).await,
                None => Err(self.unroutable(&msg, format!("{slot:?} is not an actor"))),
            },
            Err(why) if why == FAN_OUT => self.fan_out(msg, from, opts).await,
            Err(why) => Err(self.unroutable(&msg, why)),
        }
    }

    /// The mailbox `msg` is routed to, or the dead letter it became.
    pub(crate) fn route_target(
        &self,
        msg: &M,
        from: RouteFrom,
    ) -> Result<Arc<Mailbox<M>>, TellError<M>> {
        let (node, slot) = self
            .target(msg, from)
            .map_err(|why| self.unroutable(msg, why))?;
        let owner: &Node<M> = node.as_deref().unwrap_or(self);
        owner
            .mailbox(slot)
            .cloned()
            .ok_or_else(|| self.unroutable(msg, format!("{slot:?} is not an actor")))
    }

    pub(crate) fn route_and_try_send(
        self: &Arc<Self>,
        msg: M,
        from: RouteFrom,
    ) -> Result<(), TellError<M>> {
        match self.resolve(&msg, from) {
            Ok((None, slot)) => match self.mailbox(slot) {
                Some(mb) => mb.try_send(msg),
                None => Err(self.unroutable(&msg, format!("{slot:?} is not an actor"))),
            },
            Ok((Some(node), slot)) => match node.mailbox(slot) {
                Some(mb) => mb.try_send(msg),
                None => Err(self.unroutable(&msg, format!("{slot:?} is not an actor"))),
            },
            Err(why) if why == FAN_OUT => self.try_fan_out(msg, from),
            Err(why) => Err(self.unroutable(&msg, why)),
        }
    }

    /// Delivers an event from `slot` to the nearest control actor at or
    /// above this supervisor (above it, for the control actor itself).
    pub(crate) async fn emit(
        &self,
        event: M,
        slot: Slot,
        opts: SendOpts<'_>,
    ) -> Result<(), TellError<M>> {
        if slot != Slot::Control {
            if let Some(c) = &self.control {
                return c.send(event, opts).await;
            }
        }
        let mut up = self.parent.as_ref().and_then(|(w, _)| w.upgrade());
        while let Some(node) = up {
            if let Some(c) = &node.control {
                return c.send(event, opts).await;
            }
            up = node.parent.as_ref().and_then(|(w, _)| w.upgrade());
        }
        let why = format!("no control actor at or above {} to emit to", self.path);
        Err(self.unroutable(&event, why))
    }

    /// Every mailbox in this subtree, by path.
    pub(crate) fn collect(&self, into: &mut HashMap<Arc<str>, Arc<Mailbox<M>>>) {
        if let Some(c) = &self.control {
            into.insert(c.path.clone(), Arc::clone(c));
        }
        for c in &self.children {
            match c {
                NodeChild::Worker(mb) => {
                    into.insert(mb.path.clone(), Arc::clone(mb));
                }
                NodeChild::Supervisor(sub) => sub.collect(into),
            }
        }
    }

    /// Closes every mailbox in this subtree: none of its actors will run
    /// again.
    pub(crate) fn close_all(&self, why: &str) {
        if let Some(c) = &self.control {
            c.close(why);
        }
        for c in &self.children {
            match c {
                NodeChild::Worker(mb) => mb.close(why),
                NodeChild::Supervisor(sub) => sub.close_all(why),
            }
        }
    }
}

/// Everything a worker instance needs to run.
pub(crate) struct WorkerStart<M: Message> {
    mailbox: Arc<Mailbox<M>>,
    node: Arc<Node<M>>,
    slot: Slot,
    clock: Clock,
    stop: oneshot::Receiver<()>,
    signal: Arc<StopSignal>,
    ready: Ready,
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
        slot,
        clock,
        mut stop,
        signal,
        ready,
        restarted,
    } = ws;
    let path = mailbox.path.clone();
    let system = Arc::clone(&node.system);
    let fail_start = |ready: Ready, reason: String| {
        let _ = ready.send(Err(StartFailure {
            path: path.to_string(),
            reason: reason.clone(),
        }));
        Exit::Failed(Failure::new(reason))
    };
    // An earlier instance that was abandoned while blocking its thread may
    // still hold the receiver; the start timeout bounds this wait.
    let mut rx = mailbox.take_receiver().await;
    let mut actor = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(factory)) {
        Ok(a) => a,
        Err(p) => {
            return fail_start(
                ready,
                format!("factory panicked: {}", panic_message(p.as_ref())),
            )
        }
    };
    let mut ctx = Context {
        path: path.clone(),
        stats: Arc::clone(&mailbox.stats),
        node,
        slot,
        clock,
        mailbox: Arc::clone(&mailbox),
        signal,
        starting: true,
        stopping: false,
        timers: Vec::new(),
    };
    // A supervisor that gives up waiting for this start asks it to stop:
    // the start hooks are dropped there (nothing started, so no `stopping`).
    let hooks = tokio::select! {
        biased;
        _ = &mut stop => None,
        r = start_hooks(&mut actor, &mut ctx, restarted.as_ref()) => Some(r),
    };
    match hooks {
        None => return Exit::Shutdown,
        Some(Err(why)) => return fail_start(ready, why),
        Some(Ok(())) => {}
    }
    ctx.starting = false;
    let _ = ready.send(Ok(()));
    // After a stop request, as an OTP process that traps exits: the
    // messages queued before it are handled first (a child's last report to
    // its control actor, say), then `stopping` runs. The shutdown timeout
    // bounds it all.
    let mut backlog: Option<usize> = None;
    loop {
        if ctx.signal.is_killed() {
            // Aborted while its thread was blocked: it takes nothing more
            // out of the mailbox; what is queued is for the next instance,
            // or becomes dead letters if there is none.
            return Exit::Shutdown;
        }
        let msg = match &mut backlog {
            Some(0) => None,
            Some(left) => {
                *left -= 1;
                rx.try_recv()
            }
            None => tokio::select! {
                biased;
                _ = &mut stop => {
                    backlog = Some(rx.len());
                    continue;
                }
                m = rx.recv() => m,
            },
        };
        let Some(msg) = msg else {
            return finish(&mut actor, &mut ctx, Exit::Shutdown).await;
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
        let exit = match result {
            Ok(Ok(Flow::Continue)) => continue,
            Ok(Ok(Flow::Stop)) => Exit::Normal,
            Ok(Err(f)) => Exit::Failed(Failure::new(format!("handling `{kind}`: {f}"))),
            Err(panic) => {
                // The poison message is gone with the panic; it is reported,
                // never handed to the next instance.
                system.dead_letter(&path, kind, &format!("handler panicked: {panic}"));
                Exit::Failed(Failure::new(format!("panicked handling `{kind}`: {panic}")))
            }
        };
        return finish(&mut actor, &mut ctx, exit).await;
    }
}

/// Runs `stopping` once at the end of an instance. A panic there is a
/// failure of a normal exit, is added to a failure's reason, and is traced
/// at `error` in every case (a stop the supervisor asked for stays a stop).
async fn finish<A: Actor>(actor: &mut A, ctx: &mut Context<RoutedOf<A>>, exit: Exit) -> Exit {
    ctx.stopping = true;
    let result = {
        let fut = std::pin::pin!(actor.stopping(ctx));
        CatchUnwind(fut).await
    };
    let Err(panic) = result else {
        return exit;
    };
    tracing::error!(actor = %ctx.path(), reason = %panic, "stopping panicked");
    match exit {
        Exit::Normal => Exit::Failed(Failure::new(format!("stopping panicked: {panic}"))),
        Exit::Failed(f) => Exit::Failed(Failure::new(format!(
            "{f}; then stopping panicked: {panic}"
        ))),
        Exit::Shutdown => Exit::Shutdown,
    }
}

type RoutedOf<A> = <A as Actor>::Routed;

/// `restarted` (after a failure) and `started`, with their failure as text.
async fn start_hooks<A: Actor>(
    actor: &mut A,
    ctx: &mut Context<RoutedOf<A>>,
    restarted: Option<&Failure>,
) -> Result<(), String> {
    if let Some(reason) = restarted {
        let fut = std::pin::pin!(actor.restarted(reason, ctx));
        if let Some(why) = hook_failure("restarted", CatchUnwind(fut).await) {
            return Err(why);
        }
    }
    let fut = std::pin::pin!(actor.started(ctx));
    match hook_failure("started", CatchUnwind(fut).await) {
        Some(why) => Err(why),
        None => Ok(()),
    }
}

fn hook_failure(hook: &str, r: Result<Result<(), Failure>, String>) -> Option<String> {
    match r {
        Ok(Ok(())) => None,
        Ok(Err(f)) => Some(format!("{hook}: {f}")),
        Err(p) => Some(format!("{hook} panicked: {p}")),
    }
}

struct Running {
    id: Id,
    abort: AbortHandle,
    stop: Option<oneshot::Sender<()>>,
    signal: Option<Arc<StopSignal>>,
}

enum State {
    Running(Running),
    /// Not running; a restart round may start it.
    Idle,
    /// A temporary child that ended: never started again by this instance
    /// of the supervisor.
    Removed,
}

/// A running supervisor: its children's tasks and its restart history.
/// Slots `0..n` are the spec's children; slot `n`, if present, the control
/// actor.
struct Supervisor<M: Message> {
    node: Arc<Node<M>>,
    spec: Arc<SupervisorSpec<M>>,
    clock: Clock,
    set: JoinSet<Exit>,
    states: Vec<State>,
    /// The generation of each slot's latest start.
    gens: Vec<u64>,
    /// Which slot and generation each task is.
    tasks: HashMap<Id, (usize, u64)>,
    restarts: VecDeque<Duration>,
    /// Exits of current instances seen while waiting for something else.
    pending: VecDeque<(usize, u64, Exit)>,
}

pub(crate) async fn run_supervisor<M: Message>(
    node: Arc<Node<M>>,
    spec: Arc<SupervisorSpec<M>>,
    clock: Clock,
    mut stop: oneshot::Receiver<()>,
    ready: Ready,
) -> Exit {
    let n = spec.children.len() + usize::from(spec.control.is_some());
    let mut sup = Supervisor {
        node,
        spec,
        clock,
        set: JoinSet::new(),
        states: (0..n).map(|_| State::Idle).collect(),
        gens: vec![0; n],
        tasks: HashMap::new(),
        restarts: VecDeque::new(),
        pending: VecDeque::new(),
    };
    // OTP: children start in order, and the first that fails to start
    // fails the supervisor's own start; the ones already started stop.
    // A parent that gives up waiting (its start timeout) asks it to stop:
    // the children started so far then stop properly, youngest first.
    let order: Vec<usize> = sup
        .control_slot()
        .into_iter()
        .chain(0..sup.n_children())
        .collect();
    for i in order {
        let started = tokio::select! {
            biased;
            _ = &mut stop => None,
            r = sup.start_child(i, None) => Some(r),
        };
        match started {
            Some(Ok(())) => {}
            Some(Err(failure)) => {
                sup.stop_all().await;
                let exit = Exit::Failed(failure.as_failure());
                let _ = ready.send(Err(failure));
                return exit;
            }
            None => {
                sup.stop_all().await;
                return Exit::Shutdown;
            }
        }
    }
    let _ = ready.send(Ok(()));
    loop {
        // A stop request comes first, even while failures keep the
        // supervisor busy (a child failing to restart, again and again).
        if !matches!(
            stop.try_recv(),
            Err(tokio::sync::oneshot::error::TryRecvError::Empty)
        ) {
            sup.stop_all().await;
            return Exit::Shutdown;
        }
        if let Some((i, gen, exit)) = sup.pending.pop_front() {
            if sup.gens[i] == gen {
                if let Some(exit) = sup.child_exited(i, exit).await {
                    return exit;
                }
            }
            continue;
        }
        tokio::select! {
            biased;
            _ = &mut stop => {
                sup.stop_all().await;
                return Exit::Shutdown;
            }
            Some(res) = sup.set.join_next_with_id() => {
                let (id, exit) = flatten(res);
                if let Some(i) = sup.current(id) {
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
    fn n_children(&self) -> usize {
        self.spec.children.len()
    }

    fn control_slot(&self) -> Option<usize> {
        self.spec.control.as_ref().map(|_| self.n_children())
    }

    fn slot(&self, i: usize) -> Slot {
        if i < self.n_children() {
            Slot::Child(i)
        } else {
            Slot::Control
        }
    }

    fn is_supervisor(&self, i: usize) -> bool {
        self.spec
            .children
            .get(i)
            .is_some_and(|c| matches!(c.kind, ChildKind::Supervisor(_)))
    }

    fn child_path(&self, i: usize) -> String {
        match self.spec.children.get(i) {
            Some(c) => format!("{}/{}", self.node.path, c.name),
            None => self.node.path.to_string(),
        }
    }

    fn restart_of(&self, i: usize) -> Restart {
        self.spec
            .children
            .get(i)
            .map_or(Restart::Permanent, |c| c.restart)
    }

    fn shutdown_of(&self, i: usize) -> Option<Duration> {
        self.spec
            .children
            .get(i)
            .map_or(Some(WORKER_TIMEOUT), |c| c.shutdown)
    }

    fn start_timeout_of(&self, i: usize) -> Option<Duration> {
        self.spec
            .children
            .get(i)
            .map_or(Some(WORKER_TIMEOUT), |c| c.start_timeout)
    }

    /// The slot of a task that ended, if it was its slot's running instance;
    /// the slot is then idle. Exits of stale or abandoned tasks are `None`.
    fn current(&mut self, id: Id) -> Option<usize> {
        let (i, gen) = self.tasks.remove(&id)?;
        match &self.states[i] {
            State::Running(r) if r.id == id && self.gens[i] == gen => {
                self.states[i] = State::Idle;
                Some(i)
            }
            _ => None,
        }
    }

    /// Waits (until `deadline`, wall time) for task `target` to end, keeping
    /// the exits of current instances that end meanwhile for later.
    async fn wait_exit(&mut self, target: Id, deadline: Option<Instant>) -> Option<Exit> {
        loop {
            let next = match deadline {
                Some(d) => {
                    match tokio::time::timeout_at(d.into(), self.set.join_next_with_id()).await {
                        Ok(n) => n,
                        Err(_) => return None,
                    }
                }
                None => self.set.join_next_with_id().await,
            };
            let (id, exit) = flatten(next?);
            if id == target {
                return Some(exit);
            }
            let gen = self.tasks.get(&id).map(|(_, g)| *g);
            if let (Some(i), Some(gen)) = (self.current(id), gen) {
                self.pending.push_back((i, gen, exit));
            }
        }
    }

    /// Starts slot `i` and waits until it runs. A child that fails to start,
    /// or does not start within its start timeout, is left idle and its
    /// failure returned.
    ///
    /// Boxed with an explicit `Send`: supervisors start supervisors, and the
    /// compiler cannot infer `Send` through that recursion.
    fn start_child(
        &mut self,
        i: usize,
        restarted: Option<Failure>,
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = Result<(), StartFailure>> + Send + '_>>
    {
        Box::pin(async move {
            if matches!(self.states[i], State::Running(_)) {
                // Never replace a live instance without stopping it.
                self.stop_child(i).await;
            }
            self.gens[i] += 1;
            let gen = self.gens[i];
            let (stop_tx, stop_rx) = oneshot::channel();
            let (ready_tx, ready_rx) = oneshot::channel();
            let path = self.child_path(i);
            let span = tracing::info_span!("actor", path = %path);
            let slot = self.slot(i);
            let worker = match slot {
                Slot::Control => self.spec.control.as_ref().map(|c| &c.start),
                Slot::Child(c) => match &self.spec.children[c].kind {
                    ChildKind::Worker { start, .. } => Some(start),
                    ChildKind::Supervisor(_) => None,
                },
            };
            let (abort, signal) = match (worker, slot) {
                (Some(start), _) => {
                    let Some(mb) = self.node.mailbox(slot) else {
                        return Err(StartFailure {
                            path,
                            reason: "no mailbox was built for it".into(),
                        });
                    };
                    mb.reopen();
                    if restarted.is_some() {
                        mb.stats.restarts.fetch_add(1, Ordering::Relaxed);
                    }
                    let signal = Arc::new(StopSignal::default());
                    let fut = start(WorkerStart {
                        mailbox: Arc::clone(mb),
                        node: Arc::clone(&self.node),
                        slot,
                        clock: self.clock.clone(),
                        stop: stop_rx,
                        signal: Arc::clone(&signal),
                        ready: ready_tx,
                        restarted,
                    });
                    (self.set.spawn(fut.instrument(span)), Some(signal))
                }
                (None, Slot::Child(c)) => {
                    let (ChildKind::Supervisor(sub), Some(NodeChild::Supervisor(sub_node))) =
                        (&self.spec.children[c].kind, self.node.children.get(c))
                    else {
                        return Err(StartFailure {
                            path,
                            reason: "its node does not match its spec".into(),
                        });
                    };
                    let fut = run_supervisor(
                        Arc::clone(sub_node),
                        Arc::new(sub.share()),
                        self.clock.clone(),
                        stop_rx,
                        ready_tx,
                    );
                    (self.set.spawn(fut.instrument(span)), None)
                }
                (None, Slot::Control) => {
                    return Err(StartFailure {
                        path,
                        reason: "it has no control actor".into(),
                    })
                }
            };
            let id = abort.id();
            self.tasks.insert(id, (i, gen));
            self.states[i] = State::Running(Running {
                id,
                abort,
                stop: Some(stop_tx),
                signal,
            });
            let timeout = self.start_timeout_of(i);
            let outcome = match timeout {
                Some(d) => tokio::time::timeout(d, ready_rx).await.ok(),
                None => Some(ready_rx.await),
            };
            match outcome {
                Some(Ok(Ok(()))) => Ok(()),
                Some(Ok(Err(failure))) => {
                    // The instance ends by itself right after saying so.
                    self.reap(i, id).await;
                    Err(failure)
                }
                Some(Err(_)) => {
                    let reason = match self.reap(i, id).await {
                        Some(Exit::Failed(f)) => f.0,
                        _ => "ended before it had started".to_string(),
                    };
                    Err(StartFailure { path, reason })
                }
                None => {
                    let d = timeout.unwrap_or_default();
                    if self.is_supervisor(i) {
                        // Asked to stop, it stops the children it started.
                        tracing::error!(actor = %path, "did not start within {d:?}; stopping it");
                        self.stop_child(i).await;
                    } else {
                        tracing::error!(actor = %path, "did not start within {d:?}; aborting");
                        self.kill(i).await;
                    }
                    Err(StartFailure {
                        path,
                        reason: format!("did not start within its start timeout of {d:?}"),
                    })
                }
            }
        })
    }

    /// Collects the exit of slot `i`'s instance `id`, which is ending by
    /// itself; leaves the slot idle.
    async fn reap(&mut self, i: usize, id: Id) -> Option<Exit> {
        self.states[i] = State::Idle;
        self.tasks.remove(&id);
        let deadline = Instant::now().checked_add(WORKER_TIMEOUT);
        let exit = self.wait_exit(id, deadline).await;
        if exit.is_none() {
            tracing::error!(actor = %self.child_path(i), "did not end after failing to start; going on without it");
        }
        exit
    }

    /// Aborts slot `i`'s instance and waits briefly for it; one that is
    /// blocking its thread is left behind.
    async fn kill(&mut self, i: usize) {
        let State::Running(r) = std::mem::replace(&mut self.states[i], State::Idle) else {
            return;
        };
        self.tasks.remove(&r.id);
        if let Some(signal) = &r.signal {
            signal.kill();
        }
        r.abort.abort();
        let grace = Instant::now().checked_add(ABORT_GRACE);
        if self.wait_exit(r.id, grace).await.is_none() {
            tracing::error!(
                actor = %self.child_path(i),
                "did not stop after being aborted: a handler is blocking its thread \
                 (blocking work belongs on Context::blocking); going on without it"
            );
        }
    }

    /// Stops every child, youngest first, then the control actor.
    async fn stop_all(&mut self) {
        for j in (0..self.n_children()).rev() {
            self.stop_child(j).await;
        }
        if let Some(c) = self.control_slot() {
            self.stop_child(c).await;
        }
    }

    /// Stops slot `j` within its shutdown timeout, aborting it past that.
    async fn stop_child(&mut self, j: usize) {
        let State::Running(mut r) = std::mem::replace(&mut self.states[j], State::Idle) else {
            return;
        };
        if let Some(signal) = &r.signal {
            signal.request();
        }
        if let Some(stop) = r.stop.take() {
            let _ = stop.send(());
        }
        let timeout = self.shutdown_of(j);
        let deadline = timeout.and_then(|d| Instant::now().checked_add(d));
        let id = r.id;
        self.tasks.remove(&id);
        if self.wait_exit(id, deadline).await.is_some() {
            return;
        }
        tracing::warn!(actor = %self.child_path(j), "missed its shutdown timeout of {:?}; aborting", timeout.unwrap_or_default());
        self.tasks.insert(id, (j, self.gens[j]));
        self.states[j] = State::Running(r);
        self.kill(j).await;
    }

    /// Closes slot `i`'s mailboxes: it will not run again.
    fn close_child(&self, i: usize) {
        let why = "the actor has stopped and will not run again";
        match self.slot(i) {
            Slot::Control => {
                if let Some(c) = &self.node.control {
                    c.close(why);
                }
            }
            Slot::Child(c) => match self.node.children.get(c) {
                Some(NodeChild::Worker(mb)) => mb.close(why),
                Some(NodeChild::Supervisor(sub)) => sub.close_all(why),
                None => {}
            },
        }
    }

    /// Applies the restart type, intensity and strategy to slot `i`'s exit.
    /// Returns the supervisor's own exit when it gives up.
    async fn child_exited(&mut self, i: usize, exit: Exit) -> Option<Exit> {
        let path = self.child_path(i);
        let failure = match &exit {
            Exit::Failed(f) => {
                tracing::warn!(actor = %path, t = self.clock.now().as_secs_f64(), reason = %f, "child failed");
                Some(f.clone())
            }
            Exit::Normal | Exit::Shutdown => None,
        };
        let restart = self.restart_of(i);
        let again = match restart {
            Restart::Permanent => true,
            Restart::Transient => failure.is_some(),
            Restart::Temporary => false,
        };
        if !again {
            self.states[i] = match restart {
                Restart::Temporary => State::Removed,
                _ => State::Idle,
            };
            tracing::info!(actor = %path, "ended; not restarted");
            self.close_child(i);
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
            self.stop_all().await;
            return Some(Exit::Failed(Failure::new(why)));
        }
        if self.slot(i) == Slot::Control {
            tracing::warn!(actor = %path, reason = %reason, "restarting the control actor");
            self.start_or_retry(i, reason).await;
            return None;
        }
        self.restart_round(i, reason).await;
        None
    }

    /// Starts slot `i` again; a failed start is a new failure of `i`,
    /// handled next (and counted in the intensity). False if it failed.
    async fn start_or_retry(&mut self, i: usize, why: Failure) -> bool {
        match self.start_child(i, Some(why)).await {
            Ok(()) => true,
            Err(failure) => {
                let gen = self.gens[i];
                self.pending
                    .push_front((i, gen, Exit::Failed(failure.as_failure())));
                false
            }
        }
    }

    /// One restart round for the failure of child `i`. Exits of the children
    /// the round stops, whatever their reason, are part of the round and are
    /// not acted on again. If a child fails to start, the rest of the round
    /// waits: that failure is handled next, as a round of its own.
    async fn restart_round(&mut self, i: usize, reason: Failure) {
        let n = self.n_children();
        let range = match self.spec.strategy {
            Strategy::OneForOne => i..i + 1,
            Strategy::OneForAll => 0..n,
            Strategy::RestForOne => i..n,
        };
        for j in range.clone().rev() {
            if j != i {
                self.stop_child(j).await;
            }
        }
        let sibling_reason =
            Failure::new(format!("sibling {} failed: {reason}", self.child_path(i)));
        for j in range {
            if matches!(self.states[j], State::Removed) {
                continue;
            }
            if j != i && self.restart_of(j) == Restart::Temporary {
                // OTP: a temporary child stopped by a round is removed.
                self.states[j] = State::Removed;
                self.close_child(j);
                continue;
            }
            let why = if j == i {
                reason.clone()
            } else {
                sibling_reason.clone()
            };
            tracing::warn!(actor = %self.child_path(j), t = self.clock.now().as_secs_f64(), reason = %why, "restarting");
            if !self.start_or_retry(j, why).await {
                return;
            }
        }
    }
}
