//! AutoMove's shell. Stage 2: it steers from the Localizer's pose and the
//! Mapper's obstacles of the same tick.

use std::sync::Arc;
use std::time::Duration;

use interfaces::geometry::{Pose2D, Twist};
use interfaces::maps::GridMap;
use interfaces::messages::{ComponentEvent, LaserScan, NavGoal, Path};
use interfaces::tree::{
    Command, DynamicObstacles, NoPath, PlanReply, PlanRequest, PoseEstimate, Tick, TreeMsg,
};
use runtime::{Actor, Context, Failure, Flow, TellError, Timer};

use crate::auto_move::{
    AutoMove, AutoMoveConfig, OnBlocked, RecoveryBehavior, RecoveryStatus, Status,
};

/// The most blocked spots AutoMove keeps for the planner to avoid.
const KEPT: usize = 32;

/// The most squeezes kept for one goal ([`AutoMoveActor::squeezes`]).
const SQUEEZES: usize = 16;

/// What the Mapper alone has seen this near a gap's point may be what
/// left the robot no safe command there, and no squeeze is kept for it,
/// metres: the robot's reach either side of the gap.
const UNMAPPED_NEAR_M: f64 = 0.6;

/// How near a kept obstacle cell, and how far past it, the lidar must see
/// free for it to be let go, metres: less than the Mapper's static margin,
/// so that a wall beside a shut door's cell never holds it.
const KEPT_CLEAR_M: f64 = 0.15;

/// What AutoMove is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// No goal.
    Idle,
    /// Driving (or planning) towards the goal.
    Active,
    /// Suspended by the supervisor; the goal is kept.
    Suspended,
    /// The planner found no path; stopped until the supervisor decides.
    AwaitingDecision,
    /// Carrying out a recovery behaviour (a spin, a back-up); the goal,
    /// if any, is kept, and AutoMove holds when it ends.
    Recovering,
}

/// Why a plan was asked for: it decides which event its failure is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Why {
    /// A new goal, a resume, or the path ran out: failure is `NoPath` (t11).
    Fresh,
    /// The path ahead became blocked: failure is `NoPath` too.
    Blocked,
    /// The supervisor asked for a replan: success is `PathFound` (t12),
    /// failure `ReplanFailed` (t13).
    Decision,
    /// Suspended, the supervisor asked whether there is a path again:
    /// success is `PathClear`, failure nothing.
    Check,
    /// On a detour, whether the short way has opened again: a path
    /// shorter than the detour's rest is taken, anything else changes
    /// nothing.
    Shortcut,
    /// Nav2's `ComputePathToPose`: success is `PathFound` and the path is
    /// followed; failure `ReplanFailed`, and the last path is kept.
    Compute,
}

/// AutoMove as an actor: plans through the PathPlanner, follows the path,
/// replans when it is blocked, and reports to its supervisor.
///
/// - `Go` starts a goal; `Suspend`, `Resume`, `Replan` and `Cancel` are the
///   supervisor's decisions.
/// - A failed plan stops the robot and emits `NoPath` (or `ReplanFailed`
///   after a `Replan`); AutoMove then waits for the supervisor.
/// - While blocked it replans at most once per `replan_period_s`.
/// - In lockstep, a tick in which a plan is asked for is held until the
///   reply, so the run does not depend on how fast the planner's thread is.
#[derive(Debug)]
pub struct AutoMoveActor {
    config: AutoMoveConfig,
    grid: Arc<GridMap>,
    tick: Tick,
    goal: Option<NavGoal>,
    controller: Option<AutoMove>,
    mode: Mode,
    pose: Option<PoseEstimate>,
    scan: Option<Arc<LaserScan>>,
    /// The Mapper's obstacles, as the planner sees them.
    obstacles: ObstacleIndex,
    /// How near the path the planner keeps them.
    clearance: PathClearance,
    next_id: u64,
    pending: Option<(u64, Why)>,
    /// Answers the pending plan `TimedOut` if the planner never does.
    plan_timer: Option<Timer>,
    held: Option<Duration>,
    last_plan: Option<Duration>,
    /// When a shorter way than the detour was last asked for: on a clock
    /// of its own, so that the asks (each second while the short way is
    /// seen clear) never hold back the replan a blocked robot asks for.
    /// Sharing `last_plan`, they kept a robot stopped in a doorway from
    /// ever telling the recoverer, until the progress checker gave the
    /// goal up (permanent_blocking office world 9417553957523551156).
    last_shortcut: Option<Duration>,
    /// Where and when the robot last made progress.
    progress: Option<(Pose2D, Duration)>,
    /// Times this goal was given up for want of progress.
    stalls: u32,
    /// The nearest the robot has come to this goal (straight line, less
    /// the progress steps reported), metres.
    nearest: Option<f64>,
    /// Where the robot last found no safe command: found again within
    /// `progress_distance_m` of it, the path it was given since led it
    /// nowhere, a stall as the progress checker's.
    unsafe_at: Option<Pose2D>,
    /// A plan to ask for at the end of this tick.
    deferred: Option<Why>,
    /// The recovery behaviour under way, and the time of its last step.
    recovery: Option<(RecoveryBehavior, Option<Duration>)>,
    /// When the supervisor last asked for a replan: failures are retried
    /// until `replan_patience_s` after it.
    decision_since: Option<Duration>,
    /// A failed replan to try again at this time.
    retry_at: Option<Duration>,
    /// The patience of the `Replan` just taken starts at the next end of
    /// the tick (lockstep).
    patience_from_tick: bool,
    /// The path followed is a detour, taken after the patience, round the
    /// way blocked at this point: once the lidar sees the point clear, the
    /// short way is asked for again, at most every `replan_period_s`.
    detour: Option<(f64, f64)>,
    /// The obstacle cell that last blocked the path ahead (its centre):
    /// the point a detour then waits to see clear. The blocked path point
    /// itself may be free floor beside a person off the way's middle, and
    /// seen clear at once: the robot left the detour, found the short way
    /// blocked by the same person again, and shuttled between the two
    /// until the time ran out (a permanent_blocking office world, seed
    /// 9941515878664706522, 25 times in 130 s).
    blocked_by: Option<(f64, f64)>,
    /// Where the way to this goal was last found blocked (the obstacle
    /// cell, or the path point if no cell): a handback (t14) is for a path
    /// that keeps clear of it, unless the lidar sees it clear now. Handed
    /// back onto the way that had just failed, the robot was blocked again
    /// within a second, 25 times in 80 s (a permanent_blocking office
    /// world, seed 16336804377378364962).
    last_blocked: Option<(f64, f64)>,

    /// What the collision monitor takes as known: the grid map with the
    /// object map's objects drawn in.
    known: Arc<GridMap>,
    /// What the way to this goal was found blocked by (the obstacle cell
    /// nearest the first blocked point of the path), kept until the lidar
    /// sees it clear: the planner avoids them whatever the Mapper says of
    /// them now (a walker who stopped in a doorway and faded from its map,
    /// a map cleared by a recovery).
    kept: Vec<(f64, f64)>,
    /// Where the robot twice found no safe command on the path it was
    /// given (the lookahead point it could not reach), between things the
    /// maps know: a gap the planner calls wide enough that the controller
    /// cannot pass. Free floor the lidar sees clear at once, so kept (not
    /// seen clear) until the robot is a progress step nearer the goal or
    /// the goal changes. Replanned
    /// without it, the robot in permanent_blocking office world
    /// 9417553957523551156 was led back into a doorway a landmark half
    /// fills, three times, and ContourTracking gave up there boxed in.
    squeezes: Vec<(f64, f64)>,
    /// A plan to ask for again, now, without the squeezes: they alone may
    /// have closed every way (they are the controller's guess, not what
    /// the lidar sees), and a "no way through" of theirs would send the
    /// robot to its last resort with a way open.
    unsqueezed: Option<Why>,
    /// Blocked paths told to the recoverer since its last decision: one
    /// that does not answer (its net has no transition for a blocked path
    /// in the state it is in, as while AutoMapping drives) leaves the path
    /// to be mended here, as Nav2's planner would.
    unanswered: u32,
}

/// Blocked paths told to a recoverer that has not answered, after which
/// AutoMove asks its planner itself: one each `replan_period_s`.
const UNANSWERED_ASKS: u32 = 3;

impl AutoMoveActor {
    /// AutoMove with `config`, on `grid` (for the obstacles' cells).
    pub fn new(config: AutoMoveConfig, grid: Arc<GridMap>, tick: Tick) -> Self {
        Self {
            config,
            known: Arc::clone(&grid),
            grid,
            tick,
            goal: None,
            controller: None,
            mode: Mode::Idle,
            pose: None,
            scan: None,
            obstacles: ObstacleIndex::default(),
            clearance: PathClearance::default(),
            next_id: 0,
            pending: None,
            plan_timer: None,
            held: None,
            last_plan: None,
            last_shortcut: None,
            progress: None,
            stalls: 0,
            nearest: None,
            unsafe_at: None,
            deferred: None,
            recovery: None,
            decision_since: None,
            retry_at: None,
            patience_from_tick: false,
            detour: None,
            blocked_by: None,
            last_blocked: None,
            kept: Vec::new(),
            squeezes: Vec::new(),
            unsqueezed: None,
            unanswered: 0,
        }
    }

    /// The path is checked with the clearances the planner plans with: a
    /// path point it would not plan through is a blocked path, and one it
    /// would is not. (A check stricter than the planner stopped the robot
    /// for a replan that gave the same path, over and over.)
    pub fn with_path_clearance(mut self, clearance: PathClearance) -> Self {
        self.clearance = clearance;
        self
    }

    /// The objects of `objects` are known to the collision monitor: a lidar
    /// return from one is not someone who may walk into the robot's way.
    pub fn with_known_objects(mut self, objects: &interfaces::maps::ObjectMap) -> Self {
        self.known = Arc::new(known_obstacles(&self.grid, objects));
        self
    }

    async fn velocity(
        &self,
        ctx: &Context<TreeMsg>,
        stamp: Duration,
        twist: Twist,
    ) -> Result<(), Failure> {
        super::velocity(ctx, stamp, twist, "auto_move").await
    }

    /// Asks the PathPlanner for a plan from the latest pose. The request
    /// is always answered: by the planner, at once here when there is no
    /// planner to ask (its mailbox is closed, the router has none), or,
    /// should the planner never answer, by a timer after
    /// `plan_timeout_s` ([`NoPath::TimedOut`]). Without that, AutoMove
    /// would wait for ever, stopped, and hold its lockstep tick.
    async fn request_plan(&mut self, ctx: &mut Context<TreeMsg>, why: Why) -> Result<(), Failure> {
        let (Some(goal), Some(pose)) = (&self.goal, self.pose) else {
            return Ok(());
        };
        // No plan from a pose that is not one: the planner would say "the
        // start is off the map", a NoPath (t11) for what is only a bad
        // estimate. The robot stands still until the next good one.
        let p = pose.pose;
        if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()) {
            return Ok(());
        }
        self.next_id += 1;
        let id = self.next_id;
        tracing::debug!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), id, why = ?why, "plan asked for");
        self.pending = Some((id, why));
        if why == Why::Shortcut {
            self.last_shortcut = Some(ctx.now());
        } else {
            self.last_plan = Some(ctx.now());
        }
        let request = TreeMsg::PlanRequest(PlanRequest {
            id,
            start: pose.pose,
            goal: goal.pose,
            avoid: self.kept.iter().chain(&self.squeezes).copied().collect(),
        });
        if let Some(t) = self.plan_timer.take() {
            t.cancel();
        }
        match ctx.send(request).await {
            Ok(()) => {
                let timeout = super::duration_s(self.config.plan_timeout_s);
                let late = PlanReply {
                    id,
                    result: Err(NoPath::TimedOut),
                };
                self.plan_timer = Some(ctx.send_after(timeout, TreeMsg::PlanReply(Arc::new(late))));
                Ok(())
            }
            Err(TellError::Closed { .. } | TellError::Unroutable { .. }) => {
                let none = PlanReply {
                    id,
                    result: Err(NoPath::Unavailable),
                };
                self.on_reply(&none, ctx).await
            }
            Err(TellError::Stopping { .. }) => Ok(()),
            Err(e) => Err(Failure::new(e)),
        }
    }

    /// Asks for a plan now in real time; in lockstep at this actor's end of
    /// the tick, once the Mapper's obstacles of the tick are with the
    /// planner (a command can arrive while the tick's earlier stages run).
    async fn plan_soon(&mut self, ctx: &mut Context<TreeMsg>, why: Why) -> Result<(), Failure> {
        if self.tick.is_some() {
            self.deferred = Some(why);
            Ok(())
        } else {
            self.request_plan(ctx, why).await
        }
    }

    async fn on_reply(&mut self, reply: &PlanReply, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some((id, why)) = self.pending else {
            return Ok(());
        };
        if reply.id != id {
            return Ok(());
        }
        self.pending = None;
        if let Some(t) = self.plan_timer.take() {
            t.cancel();
        }
        let Some(goal) = self.goal.as_ref().map(|g| g.id) else {
            return Ok(());
        };
        let closed = matches!(
            reply.result,
            Err(NoPath::Disconnected | NoPath::StartOccupied(_))
        );
        if closed && !self.squeezes.is_empty() {
            self.squeezes.clear();
            self.unsqueezed = Some(why);
            return Ok(());
        }
        if why == Why::Check {
            if let (Mode::Suspended, Ok(path)) = (self.mode, &reply.result) {
                if self.handback_allowed(path) {
                    super::emit(ctx, ComponentEvent::PathClear { goal }).await?;
                } else {
                    tracing::debug!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), goal, "a path again, but through where the way failed: no handback");
                }
            }
            return Ok(());
        }
        if why == Why::Compute {
            return self.computed(reply, goal, ctx).await;
        }
        if self.mode != Mode::Active {
            return Ok(());
        }
        if why == Why::Shortcut {
            self.take_shortcut(reply, ctx);
            return Ok(());
        }
        // A path the robot has already twice failed to make progress on
        // counts as none: the supervisor should try something else (t13).
        let stuck = why == Why::Decision && self.stalls >= 2;
        // In lockstep the reply comes while its tick is held: the tick's
        // time, as the patience's start and the retries are reckoned in.
        let now = self.held.unwrap_or_else(|| ctx.now());
        // A detour is waited on like a failure: the short way may open.
        let wanting = match &reply.result {
            Err(_) => true,
            Ok(path) => self.controller.as_ref().is_some_and(|c| c.is_detour(path)),
        };
        let patient = why == Why::Decision
            && !stuck
            && wanting
            && self.decision_since.is_some_and(|since| {
                now.saturating_sub(since).as_secs_f64() < self.config.replan_patience_s
            });
        if patient {
            // Stopped, the replan is tried again in a moment: the way may
            // clear (people walk on). The supervisor hears only the outcome.
            tracing::debug!(actor = %ctx.path(), t = now.as_secs_f64(), goal, detour = reply.result.is_ok(), "replan failed or a detour: trying again");
            self.mode = Mode::AwaitingDecision;
            self.retry_at =
                Some(now.saturating_add(super::duration_s(self.config.replan_period_s)));
            return self.velocity(ctx, now, Twist::default()).await;
        }
        match &reply.result {
            Ok(path) if !stuck => {
                if let Some(c) = self.controller.as_mut() {
                    c.set_path(path);
                }
                let blocked_by = self.blocked_by.take();
                self.detour = if wanting && why == Why::Decision {
                    blocked_by.or_else(|| self.controller.as_ref().and_then(AutoMove::blocked_at))
                } else {
                    None
                };
                if why == Why::Decision {
                    super::emit(ctx, ComponentEvent::PathFound { goal }).await?;
                }
            }
            result => {
                let reason = match result {
                    Err(e) => e.to_string(),
                    Ok(_) => "a path the robot could not make progress on, twice".into(),
                };
                tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), goal, %reason, "no path");
                self.mode = Mode::AwaitingDecision;
                let event = if why == Why::Decision {
                    ComponentEvent::ReplanFailed { goal }
                } else {
                    ComponentEvent::NoPath { goal }
                };
                self.velocity(ctx, ctx.now(), Twist::default()).await?;
                super::emit(ctx, event).await?;
            }
        }
        Ok(())
    }

    /// The answer to a [`Why::Compute`] plan: a path found is followed from
    /// now on (and a robot stopped for want of one drives again); none
    /// leaves the last path as it is, the robot on it (Nav2: a failed
    /// plan does not stop the controller).
    async fn computed(
        &mut self,
        reply: &PlanReply,
        goal: u32,
        ctx: &Context<TreeMsg>,
    ) -> Result<(), Failure> {
        match &reply.result {
            Ok(path) => {
                if let Some(c) = self.controller.as_mut() {
                    c.set_path(path);
                }
                self.detour = None;
                if self.mode == Mode::AwaitingDecision {
                    self.mode = Mode::Active;
                }
                super::emit(ctx, ComponentEvent::PathFound { goal }).await
            }
            Err(e) => {
                tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), goal, reason = %e, "no path computed: the last one is kept");
                super::emit(ctx, ComponentEvent::ReplanFailed { goal }).await
            }
        }
    }

    /// Tries a failed replan again if its time has come.
    async fn retry_if_due(
        &mut self,
        t: Duration,
        ctx: &mut Context<TreeMsg>,
    ) -> Result<(), Failure> {
        if self.retry_at.is_some_and(|at| t >= at) && self.mode == Mode::AwaitingDecision {
            self.retry_at = None;
            self.mode = Mode::Active;
            self.plan_soon(ctx, Why::Decision).await?;
        } else if self.mode == Mode::Active
            && self.pending.is_none()
            && self.deferred.is_none()
            && [self.last_plan, self.last_shortcut].iter().all(|last| {
                last.is_none_or(|at| {
                    t.saturating_sub(at).as_secs_f64() >= self.config.replan_period_s
                })
            })
            && self.short_way_seen_clear()
        {
            self.plan_soon(ctx, Why::Shortcut).await?;
        }
        Ok(())
    }

    /// True on a detour whose blocked point the lidar now sees clear: the
    /// people who closed the short way have walked on. What is out of
    /// sight is not taken as clear: the Mapper forgets what it no longer
    /// sees, and a closed door behind the robot would be planned through
    /// and driven back to, over and over.
    fn short_way_seen_clear(&self) -> bool {
        let (Some(at), Some(pose), Some(scan)) = (self.detour, self.pose, self.scan.as_deref())
        else {
            return false;
        };
        crate::auto_move::seen_clear_from(scan, &pose, at, 0.3)
    }

    /// Takes the reply to a [`Why::Shortcut`] plan if it is shorter than
    /// the rest of the detour by `detour_slack_m`: the long way round would
    /// cost a minute. Its failure, or a path no shorter, leaves the detour
    /// as it is.
    fn take_shortcut(&mut self, reply: &PlanReply, ctx: &Context<TreeMsg>) {
        let (Ok(path), Some(c)) = (&reply.result, self.controller.as_mut()) else {
            return;
        };
        let Some(rest) = c.remaining_length() else {
            return;
        };
        let length = path.length();
        if length + self.config.detour_slack_m < rest {
            c.set_path(path);
            self.detour = None;
            let goal = self.goal.as_ref().map_or(0, |g| g.id);
            tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), goal, rest, length, "the short way is open again: off the detour");
        }
    }

    /// One step of the recovery behaviour under way, at time `t`.
    async fn recover(&mut self, t: Duration, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some(pose) = self.pose else {
            return self.velocity(ctx, t, Twist::default()).await;
        };
        let clearance = self.config.robot_radius + self.config.safety_margin_m;
        let scan = self.scan.clone();
        let Some((behavior, last)) = self.recovery.as_mut() else {
            return Ok(());
        };
        let dt = last.map_or(0.0, |l| t.saturating_sub(l).as_secs_f64());
        *last = Some(t);
        let (twist, status) = behavior.step(pose.pose, scan.as_deref(), dt, clearance);
        let behavior = behavior.name().to_string();
        self.velocity(ctx, t, twist).await?;
        if status != RecoveryStatus::Running {
            let succeeded = status == RecoveryStatus::Succeeded;
            tracing::info!(actor = %ctx.path(), t = t.as_secs_f64(), behavior, succeeded, "recovery behaviour done");
            self.recovery = None;
            self.mode = if self.goal.is_some() {
                Mode::Suspended
            } else {
                Mode::Idle
            };
            super::emit(
                ctx,
                ComponentEvent::BehaviorDone {
                    behavior,
                    succeeded,
                },
            )
            .await?;
        }
        Ok(())
    }

    /// True if `path` may be handed back to (t14): it keeps
    /// `progress_distance_m` from where the robot last found no safe
    /// command, and the clearance the planner gives people from where the
    /// way was last found blocked, unless the lidar sees that point clear
    /// now (the person who stood there walked on). Both are forgotten
    /// once the robot comes a progress step nearer the goal.
    fn handback_allowed(&self, path: &Path) -> bool {
        let near = |(x, y): (f64, f64), r: f64| {
            let to_segment = |a: &Pose2D, b: &Pose2D| {
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l2 = dx * dx + dy * dy;
                let f = if l2 > 0.0 {
                    (((x - a.x) * dx + (y - a.y) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (a.x + f * dx - x).hypot(a.y + f * dy - y)
            };
            match path.poses.as_slice() {
                [one] => to_segment(one, one) < r,
                poses => poses.windows(2).any(|w| to_segment(&w[0], &w[1]) < r),
            }
        };
        if let Some(u) = self.unsafe_at {
            if near((u.x, u.y), self.config.progress_distance_m) {
                return false;
            }
        }
        let Some(b) = self.last_blocked else {
            return true;
        };
        let seen_clear = match (self.pose, self.scan.as_deref()) {
            (Some(pose), Some(scan)) => crate::auto_move::seen_clear_from(scan, &pose, b, 0.3),
            _ => false,
        };
        seen_clear || !near(b, self.clearance.people_m)
    }

    /// Reports a `Progress` for each `progress_step_m` the robot has come
    /// nearer the goal than ever on it (a detour round the other way
    /// reports none until it is past the point it turned back at).
    async fn report_progress(&mut self, at: Pose2D, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some(goal) = self.goal.as_ref() else {
            return Ok(());
        };
        let (id, d) = (goal.id, goal.pose.distance(&at));
        let step = self.config.progress_step_m;
        let nearest = *self.nearest.get_or_insert(d);
        if !(d.is_finite() && nearest.is_finite()) {
            return Ok(());
        }
        let steps = ((nearest - d) / step).floor();
        if steps >= 1.0 {
            // At most a few a tick: a pose that jumped (a relocalisation)
            // is not many metres of progress to report one by one.
            for _ in 0..(steps as u32).min(4) {
                super::emit(ctx, ComponentEvent::Progress { goal: id }).await?;
            }
            self.nearest = Some(nearest - steps * step);
            // Where it failed before is behind it now.
            self.unsafe_at = None;
            self.last_blocked = None;
            self.squeezes.clear();
        }
        Ok(())
    }

    /// One control step for time `t`.
    async fn control(&mut self, t: Duration, ctx: &mut Context<TreeMsg>) -> Result<(), Failure> {
        if self.mode == Mode::Recovering {
            return self.recover(t, ctx).await;
        }
        if self.mode == Mode::Suspended {
            // Another behaviour drives (ContourTracking): its progress
            // towards this goal is reported too (t18).
            if let Some(p) = self.pose {
                self.report_progress(p.pose, ctx).await?;
            }
            return Ok(());
        }
        if self.mode != Mode::Active || self.pending.is_some() {
            return Ok(());
        }
        let (Some(pose), Some(controller)) = (self.pose, self.controller.as_mut()) else {
            return self.velocity(ctx, t, Twist::default()).await;
        };
        let (grid, obstacles) = (&self.grid, &self.obstacles);
        let blocked = |x: f64, y: f64| obstacles.blocks(grid, x, y);
        let (twist, status) = controller.step(pose.pose, self.scan.as_deref(), Some(&blocked));
        let blocked_ahead = controller.path_blocked_ahead();
        tracing::trace!(actor = %ctx.path(), t = t.as_secs_f64(), ?status, v = twist.linear, w = twist.angular, x = pose.pose.x, y = pose.pose.y, th = pose.pose.theta, "control");
        self.report_progress(pose.pose, ctx).await?;
        // The progress checker (Nav2's): stuck for too long is "no path"
        // for the supervisor to decide on, not a silent wait for ever.
        let anchor = *self.progress.get_or_insert((pose.pose, t));
        if anchor.0.distance(&pose.pose) >= self.config.progress_distance_m {
            self.progress = Some((pose.pose, t));
        } else if t.saturating_sub(anchor.1).as_secs_f64() >= self.config.progress_timeout_s {
            self.progress = None;
            self.stalls += 1;
            self.mode = Mode::AwaitingDecision;
            self.velocity(ctx, t, Twist::default()).await?;
            let goal = self.goal.as_ref().map_or(0, |g| g.id);
            tracing::warn!(actor = %ctx.path(), t = t.as_secs_f64(), goal, "no progress: giving the goal up as no path");
            return super::emit(ctx, ComponentEvent::NoPath { goal }).await;
        }
        self.velocity(ctx, t, twist).await?;
        let period = super::duration_s(self.config.replan_period_s);
        let may_replan = self
            .last_plan
            .is_none_or(|at| t.saturating_sub(at) >= period);
        let goal = self.goal.as_ref().map_or(0, |g| g.id);
        match status {
            Status::Following => {}
            Status::GoalReached => {
                self.goal = None;
                self.mode = Mode::Idle;
                self.controller = None;
                return super::emit(ctx, ComponentEvent::GoalReached { goal }).await;
            }
            Status::Blocked if may_replan && self.config.on_blocked == OnBlocked::AskRecoverer => {
                // No safe command: stopped, waiting for the recoverer's
                // decision (a replan it asks for, or another behaviour).
                self.last_plan = Some(t);
                self.mode = Mode::AwaitingDecision;
                self.velocity(ctx, t, Twist::default()).await?;
                let again = self.no_safe_command_at(pose.pose);
                self.stalls += u32::from(again);
                // Held still by what is near, not by a cell on the path:
                // the controller's point is the one to see clear.
                self.blocked_by = None;
                let why = controller_block(self.controller.as_ref());
                let (x, y) = (pose.pose.x, pose.pose.y);
                tracing::info!(actor = %ctx.path(), t = t.as_secs_f64(), goal, why, x, y, "no safe command: asking the recoverer");
                return super::emit(ctx, ComponentEvent::NoPath { goal }).await;
            }
            Status::Blocked if may_replan => {
                self.no_safe_command_at(pose.pose);
                return self.request_plan(ctx, Why::Blocked).await;
            }
            Status::NoPath if may_replan => return self.request_plan(ctx, Why::Fresh).await,
            Status::Blocked | Status::NoPath => return Ok(()),
        }
        // The path ahead is blocked: the controller drives on as far as it
        // safely can, and the path is for the planner to mend. Asked of
        // the recoverer (the paper's t11, and it stops the robot for the
        // replan) or replanned here, at most every `replan_period_s`.
        if let (Some((bx, by)), true) = (blocked_ahead, may_replan) {
            self.last_plan = Some(t);
            let by_cell = self.obstacles.blocker(&self.grid, bx, by);
            if let Some(at) = by_cell {
                self.keep(at);
            }
            self.blocked_by = by_cell;
            self.last_blocked = Some(by_cell.unwrap_or((bx, by)));
            let (cell_x, cell_y) = by_cell.unwrap_or((f64::NAN, f64::NAN));
            let (x, y) = (pose.pose.x, pose.pose.y);
            match self.config.on_blocked {
                OnBlocked::AskRecoverer if self.unanswered >= UNANSWERED_ASKS => {
                    // A new path if there is one, the last kept if not:
                    // the recoverer still decides what else to do.
                    tracing::info!(actor = %ctx.path(), t = t.as_secs_f64(), goal, x, y, at_x = bx, at_y = by, cell_x, cell_y, "path blocked, the recoverer silent: replanning");
                    self.plan_soon(ctx, Why::Compute).await?;
                }
                OnBlocked::AskRecoverer => {
                    self.unanswered += 1;
                    tracing::info!(actor = %ctx.path(), t = t.as_secs_f64(), goal, x, y, at_x = bx, at_y = by, cell_x, cell_y, "path blocked: telling the recoverer");
                    super::emit(ctx, ComponentEvent::PathBlocked { goal }).await?;
                }
                OnBlocked::Replan => self.plan_soon(ctx, Why::Blocked).await?,
            }
        }
        Ok(())
    }

    /// Lets go of the kept obstacles the lidar now sees free, at them and
    /// just past them: what blocked the path there has gone. While AutoMove
    /// has the robot, driving or stopped for want of a path; not while it
    /// is suspended and another behaviour drives (ContourTracking): the
    /// path it is asked for then (`CheckPath`, the handback) is one that
    /// avoids what its way was last found blocked by, or none.
    fn forget_cleared(&mut self) {
        if !matches!(self.mode, Mode::Active | Mode::AwaitingDecision) {
            return;
        }
        if let (Some(scan), Some(pose)) = (self.scan.as_deref(), self.pose) {
            self.kept
                .retain(|&p| !crate::auto_move::seen_clear_from(scan, &pose, p, KEPT_CLEAR_M));
        }
    }

    /// Notes that the controller found no safe command with the robot at
    /// `at`, and says whether it had already found none there (within
    /// `progress_distance_m`): the path given since led back to the same
    /// spot, whose gap ahead is then kept closed to the planner.
    fn no_safe_command_at(&mut self, at: Pose2D) -> bool {
        let again = self
            .unsafe_at
            .is_some_and(|p| p.distance(&at) < self.config.progress_distance_m);
        self.unsafe_at = Some(at);
        let Some(controller) = self.controller.as_ref() else {
            return again;
        };
        // Only a gap too narrow to drive between what the maps know (the
        // walls, and the object map's objects): a pose or a sweep that
        // cannot be trusted says nothing of the way ahead, and what only
        // the Mapper has seen beside the gap may be a person standing,
        // who walks on. (Kept for a person who stood there, the way
        // stayed closed after they had gone: temporary_blocking office
        // world 14590944185294560099.)
        let ahead = controller.blocked_at();
        let unmapped = ahead.is_some_and(|(x, y)| {
            self.obstacles
                .unmapped_near(&self.known, x, y, UNMAPPED_NEAR_M)
        });
        let narrow =
            controller.block() == Some(crate::auto_move::Block::NoSafeCommand) && !unmapped;
        if let (true, true, Some(ahead)) = (again, narrow, ahead) {
            let known = self
                .squeezes
                .iter()
                .any(|p| (p.0 - ahead.0).hypot(p.1 - ahead.1) < self.grid.resolution);
            if !known && ahead.0.is_finite() && ahead.1.is_finite() {
                if self.squeezes.len() == SQUEEZES {
                    self.squeezes.remove(0);
                }
                self.squeezes.push(ahead);
                tracing::debug!(
                    x = ahead.0,
                    y = ahead.1,
                    "no safe command twice here: the gap ahead kept closed"
                );
            }
        }
        again
    }

    /// Keeps `at`, what the way was found blocked by, for the planner to
    /// avoid until the lidar sees it clear: one point for a spot (within a
    /// quarter of a metre), and the latest [`KEPT`] of them.
    fn keep(&mut self, at: (f64, f64)) {
        if !(at.0.is_finite() && at.1.is_finite()) {
            return;
        }
        if self
            .kept
            .iter()
            .any(|p| (p.0 - at.0).hypot(p.1 - at.1) < 0.25)
        {
            return;
        }
        if self.kept.len() == KEPT {
            self.kept.remove(0);
        }
        self.kept.push(at);
    }

    fn set_obstacles(&mut self, o: &DynamicObstacles) {
        self.obstacles = ObstacleIndex::new(&self.grid, o, self.clearance);
        if let Some(c) = self.controller.as_mut() {
            c.set_dynamic_obstacles(self.obstacles.people.clone());
        }
    }

    /// Ends tick `t`: held while a plan is awaited, else done.
    fn end_tick(&mut self, t: Duration) {
        if self.pending.is_some() && (self.mode == Mode::Active || self.checking()) {
            self.held = Some(t);
        } else {
            super::done(&self.tick, t);
        }
    }

    /// A check for a path is awaited while suspended.
    fn checking(&self) -> bool {
        let asked = |why| self.pending.is_some_and(|(_, w)| w == why) && self.goal.is_some();
        (self.mode == Mode::Suspended && asked(Why::Check))
            || (self.mode != Mode::Recovering && asked(Why::Compute))
    }

    /// Stops the robot on a command. In lockstep the base drives only on a
    /// velocity stamped with the tick, so saying nothing at the next end of
    /// the tick stops it; a zero sent now would be stamped with whichever
    /// tick the clock is at, and could override, at random, the velocity
    /// another component gave the base for that tick.
    async fn stop_on_command(&self, ctx: &Context<TreeMsg>, now: Duration) -> Result<(), Failure> {
        if self.tick.is_some() {
            return Ok(());
        }
        self.velocity(ctx, now, Twist::default()).await
    }

    async fn command(&mut self, c: Command, ctx: &mut Context<TreeMsg>) -> Result<(), Failure> {
        let now = ctx.now();
        // Any decision replaces a replan being retried; a new `Replan`
        // starts its patience afresh. In lockstep from the next end of the
        // tick, when its plan is asked for: a command arrives while the
        // clock may stand at either side of a tick, and the patience would
        // run a tick longer or shorter from run to run.
        if c == Command::ComputePath {
            // Not a decision either: Nav2's planner, asked at its rate.
            if self.goal.is_some() && self.mode != Mode::Recovering {
                if self.tick.is_some() {
                    self.deferred = Some(Why::Compute);
                } else {
                    self.request_plan(ctx, Why::Compute).await?;
                }
            }
            return Ok(());
        }
        if c == Command::CheckPath {
            // Not a decision: only a question, asked of AutoMove
            // suspended with a goal, and once at a time.
            if self.goal.is_some() && self.mode == Mode::Suspended && self.pending.is_none() {
                if self.tick.is_some() {
                    self.deferred = Some(Why::Check);
                } else {
                    self.request_plan(ctx, Why::Check).await?;
                }
            }
            return Ok(());
        }
        self.retry_at = None;
        self.decision_since = None;
        self.unanswered = 0;
        self.patience_from_tick = c == Command::Replan && self.tick.is_some();
        if c == Command::Replan && self.tick.is_none() {
            self.decision_since = Some(now);
        }
        match c {
            Command::Go(goal) if !valid_goal(&goal) => {
                // A goal it could never be within (NaN, no tolerance) would
                // be driven at for ever: refused, and the robot stops.
                let reason = format!(
                    "goal {} refused: its pose must be finite and its tolerance a positive number, got {:?} and {}",
                    goal.id, goal.pose, goal.tolerance
                );
                self.goal = None;
                self.controller = None;
                self.pending = None;
                self.mode = Mode::Idle;
                self.stop_on_command(ctx, now).await?;
                let component = ctx.path().to_string();
                super::emit(ctx, ComponentEvent::Fault { component, reason }).await?;
            }
            Command::Go(goal) => {
                let mut controller = match AutoMove::new(goal.clone(), self.config) {
                    Ok(c) => c,
                    Err(e) => {
                        self.goal = None;
                        self.controller = None;
                        self.pending = None;
                        self.mode = Mode::Idle;
                        self.stop_on_command(ctx, now).await?;
                        return super::refuse_settings(ctx, "the goal", &e).await;
                    }
                };
                controller.set_dynamic_obstacles(self.obstacles.people.clone());
                controller.set_map(Arc::clone(&self.known));
                // The planner leads a robot too close to an obstacle out
                // within its clearance from people and a cell.
                controller.set_start_escape(self.clearance.people_m + self.grid.resolution);
                self.controller = Some(controller);
                let id = goal.id;
                self.goal = Some(goal);
                // A plan still awaited was for the goal this one replaces:
                // its reply must not be followed towards this goal.
                self.pending = None;
                if let Some(t) = self.plan_timer.take() {
                    t.cancel();
                }
                self.stalls = 0;
                self.nearest = None;
                self.unsafe_at = None;
                self.recovery = None;
                self.detour = None;
                self.blocked_by = None;
                self.last_blocked = None;
                self.kept.clear();
                self.squeezes.clear();
                self.mode = Mode::Active;
                self.last_plan = None;
                self.last_shortcut = None;
                self.progress = None;
                super::emit(ctx, ComponentEvent::AutoMoveStarted { goal: id }).await?;
                self.plan_soon(ctx, Why::Fresh).await?;
            }
            Command::Suspend => {
                if self.recovery.take().is_some() && self.goal.is_none() {
                    self.mode = Mode::Idle;
                    self.stop_on_command(ctx, now).await?;
                }
                if self.goal.is_some() {
                    self.mode = Mode::Suspended;
                    self.pending = None;
                    self.stop_on_command(ctx, now).await?;
                }
            }
            Command::Resume | Command::Replan => {
                if self.goal.is_some() {
                    self.recovery = None;
                    self.mode = Mode::Active;
                    // A replan mends the path of the goal under way, as
                    // Nav2's planner does beside a FollowPath that runs
                    // on: the progress checker keeps its clock. Reset at
                    // every replan (t11 t12, once a second), its 10 s never
                    // ran out, `stalls` never rose, and nothing escalated
                    // to t13: a BARN robot stood still through 71 pairs.
                    // A resume follows another behaviour's moves: afresh,
                    // and the paths the robot failed to make progress on
                    // were from elsewhere. Counted on, the first blocked
                    // path after a handback sent the robot straight back
                    // to ContourTracking, with a way open (t11 t13 t14
                    // over and over, permanent_blocking office world
                    // 16336804377378364962).
                    if c == Command::Resume {
                        self.progress = None;
                        self.stalls = 0;
                    }
                    let why = if c == Command::Replan {
                        Why::Decision
                    } else {
                        Why::Fresh
                    };
                    self.plan_soon(ctx, why).await?;
                }
            }
            Command::Cancel => {
                self.recovery = None;
                self.goal = None;
                self.controller = None;
                self.pending = None;
                self.mode = Mode::Idle;
                self.stop_on_command(ctx, now).await?;
            }
            Command::Spin(_) | Command::BackUp { .. } => {
                let behavior = match c {
                    Command::Spin(angle) => RecoveryBehavior::spin(angle),
                    Command::BackUp {
                        distance_m,
                        speed_mps,
                    } => RecoveryBehavior::back_up(distance_m, speed_mps),
                    _ => return Ok(()),
                };
                self.pending = None;
                if let Some(t) = self.plan_timer.take() {
                    t.cancel();
                }
                self.recovery = Some((behavior, None));
                self.mode = Mode::Recovering;
                self.progress = None;
            }
            Command::ClearMap => {
                if let Some(c) = self.controller.as_mut() {
                    tracing::info!(actor = %ctx.path(), t = now.as_secs_f64(), "local costmap cleared");
                    c.clear_local_costmap();
                }
            }
            Command::CheckPath
            | Command::ComputePath
            | Command::StartMapping
            | Command::FinishMapping
            | Command::SetPose(_) => {}
        }
        Ok(())
    }
}

impl Actor for AutoMoveActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Command(_, c) => {
                let again = matches!(c, Command::Resume | Command::Replan);
                self.command(c, ctx).await?;
                // Asked to plan again while a tick is held for a plan (one
                // lost with a crashed planner, say): the held tick is this
                // actor's end of the tick already, and the plan is asked
                // for now; deferred, it would wait for an end of tick that
                // does not come while the tick is held. (A new `Go` frees
                // the held tick instead, below.)
                if again && self.held.is_some() && self.mode == Mode::Active {
                    if let Some(why) = self.deferred.take() {
                        self.request_plan(ctx, why).await?;
                    }
                }
                // A decision that leaves nothing to wait for frees a held tick.
                if self.pending.is_none() || (self.mode != Mode::Active && !self.checking()) {
                    if let Some(t) = self.held.take() {
                        super::done(&self.tick, t);
                    }
                }
            }
            TreeMsg::Pose(p) => {
                self.pose = Some(p);
                if self.tick.is_none() {
                    self.forget_cleared();
                    self.retry_if_due(p.stamp, ctx).await?;
                    self.control(p.stamp, ctx).await?;
                }
            }
            TreeMsg::Scan(s) => self.scan = Some(s),
            TreeMsg::Obstacles(o) => self.set_obstacles(&o),
            TreeMsg::PlanReply(r) => {
                self.on_reply(&r, ctx).await?;
                if let Some(why) = self.unsqueezed.take() {
                    self.request_plan(ctx, why).await?;
                }
                if let Some(t) = self.held.take() {
                    self.control(t, ctx).await?;
                    self.end_tick(t);
                }
            }
            TreeMsg::EndOfTick(t) => {
                if std::mem::take(&mut self.patience_from_tick) {
                    self.decision_since = Some(t);
                }
                self.forget_cleared();
                self.retry_if_due(t, ctx).await?;
                if let Some(why) = self.deferred.take() {
                    let check = (why == Why::Check && self.mode == Mode::Suspended)
                        || (why == Why::Compute && self.mode != Mode::Recovering);
                    if self.mode == Mode::Active || check {
                        self.request_plan(ctx, why).await?;
                    }
                }
                self.control(t, ctx).await?;
                self.end_tick(t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// `grid` with `objects`' footprints (and 10 cm round them) occupied.
fn known_obstacles(grid: &GridMap, objects: &interfaces::maps::ObjectMap) -> GridMap {
    use interfaces::maps::Footprint;
    let mut out = grid.clone();
    for o in &objects.objects {
        let (half_x, half_y, disc) = match o.footprint {
            Some(Footprint::Disc { radius }) => (radius, radius, true),
            Some(Footprint::Box { length, width }) => (length / 2.0, width / 2.0, false),
            None => (0.2, 0.2, true),
        };
        let pad = 0.1;
        let reach = half_x.hypot(half_y) + pad;
        if !(reach.is_finite() && reach < 10.0) {
            continue;
        }
        let (p, (s, c)) = (o.pose, o.pose.theta.sin_cos());
        let n = (reach / grid.resolution).ceil() as i64;
        let Some((c0, r0)) = grid.world_to_cell(p.x, p.y) else {
            continue;
        };
        for dr in -n..=n {
            for dc in -n..=n {
                let (cc, rr) = (c0 as i64 + dc, r0 as i64 + dr);
                if cc < 0 || rr < 0 || cc as usize >= grid.width || rr as usize >= grid.height {
                    continue;
                }
                let (x, y) = grid.cell_to_world((cc as usize, rr as usize));
                let (dx, dy) = (x - p.x, y - p.y);
                let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                let inside = if disc {
                    lx.hypot(ly) <= half_x + pad
                } else {
                    lx.abs() <= half_x + pad && ly.abs() <= half_y + pad
                };
                if inside {
                    out.set((cc as usize, rr as usize), interfaces::maps::OCCUPIED);
                }
            }
        }
    }
    out
}

/// How near the path's cells the planner keeps the Mapper's obstacle
/// cells (the edge of an obstacle cell to a path cell's centre): the
/// robot's radius, and for people its radius and the margin people are
/// given. The same numbers as the planner's, or the two disagree on what
/// is blocked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathClearance {
    /// From things never seen moving, metres.
    pub still_m: f64,
    /// From people, metres.
    pub people_m: f64,
}

impl Default for PathClearance {
    /// A 0.25 m robot, people given no more room than walls.
    fn default() -> Self {
        Self {
            still_m: 0.25,
            people_m: 0.25,
        }
    }
}

/// The side of the buckets obstacles are sorted into, metres: at least
/// any clearance, so that a point's neighbours are in its bucket's 3 × 3.
const BUCKET_M: f64 = 1.0;

/// An obstacle cell's centre, and how near a path cell's centre may come
/// to it, squared.
type Kept = (f64, f64, f64);

/// The Mapper's obstacle cells, bucketed, with the clearance each keeps:
/// "is this point on a cell the planner would not enter?" costs the few
/// obstacles near it, not all of them.
#[derive(Debug, Clone, Default)]
struct ObstacleIndex {
    /// Cell centres and how near a path cell's centre may come, squared.
    buckets: std::collections::HashMap<(i64, i64), Vec<Kept>, BuildBucketHasher>,
    /// The people's cell centres, for the collision monitor.
    people: Vec<(f64, f64)>,
}

impl ObstacleIndex {
    fn new(grid: &GridMap, o: &DynamicObstacles, clearance: PathClearance) -> Self {
        let mut out = Self::default();
        let half = 0.5 * grid.resolution;
        let mut add =
            |cells: &[interfaces::maps::Cell], reach: f64, people: Option<&mut Vec<_>>| {
                let reach = (reach + half).min(BUCKET_M);
                let mut people = people;
                for &c in cells
                    .iter()
                    .filter(|c| c.0 < grid.width && c.1 < grid.height)
                {
                    let (x, y) = grid.cell_to_world(c);
                    out.buckets
                        .entry(bucket(x, y))
                        .or_default()
                        .push((x, y, reach * reach));
                    if let Some(p) = people.as_deref_mut() {
                        p.push((x, y));
                    }
                }
            };
        add(&o.cells, clearance.still_m, None);
        let mut people = Vec::new();
        add(&o.people, clearance.people_m, Some(&mut people));
        out.people = people;
        out
    }

    /// True if an obstacle cell within `r` of `(x, y)` is one `known`
    /// (the maps) does not show occupied: something only the Mapper has
    /// seen, standing or walking.
    fn unmapped_near(&self, known: &GridMap, x: f64, y: f64, r: f64) -> bool {
        let (bx, by) = bucket(x, y);
        let reach = (r / BUCKET_M).ceil() as i64;
        (-reach..=reach).any(|dy| {
            (-reach..=reach).any(|dx| {
                self.buckets
                    .get(&(bx + dx, by + dy))
                    .into_iter()
                    .flatten()
                    .any(|&(ox, oy, _)| {
                        (ox - x).hypot(oy - y) <= r
                            && known
                                .world_to_cell(ox, oy)
                                .and_then(|c| known.get(c))
                                .is_none_or(|v| (0..=50).contains(&v))
                    })
            })
        })
    }

    /// True if the cell holding `(x, y)` is one the planner would not
    /// plan through for these obstacles.
    fn blocks(&self, grid: &GridMap, x: f64, y: f64) -> bool {
        self.blocker(grid, x, y).is_some()
    }

    /// The obstacle cell (its centre) nearest the cell holding `(x, y)`
    /// of those that make it one the planner would not plan through.
    fn blocker(&self, grid: &GridMap, x: f64, y: f64) -> Option<(f64, f64)> {
        if self.buckets.is_empty() {
            return None;
        }
        let cell = grid.world_to_cell(x, y)?;
        let (cx, cy) = grid.cell_to_world(cell);
        let (bx, by) = bucket(cx, cy);
        let mut best: Option<(f64, (f64, f64))> = None;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &(ox, oy, r2) in self.buckets.get(&(bx + dx, by + dy)).into_iter().flatten() {
                    let d2 = (ox - cx) * (ox - cx) + (oy - cy) * (oy - cy);
                    if d2 < r2 && best.is_none_or(|b| d2 < b.0) {
                        best = Some((d2, (ox, oy)));
                    }
                }
            }
        }
        best.map(|b| b.1)
    }
}

/// The hasher of the buckets' keys: two small integers, hashed a few
/// thousand times a tick by the path check, where SipHash's resistance to
/// chosen keys buys nothing (the keys are cells of the map) and cost half
/// the check's time. The multiply-rotate step of rustc's FxHasher.
#[derive(Debug, Clone, Copy, Default)]
struct BucketHasher(u64);

impl std::hash::Hasher for BucketHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

type BuildBucketHasher = std::hash::BuildHasherDefault<BucketHasher>;

fn bucket(x: f64, y: f64) -> (i64, i64) {
    ((x / BUCKET_M).floor() as i64, (y / BUCKET_M).floor() as i64)
}

/// Why the controller was blocked, for the log.
fn controller_block(c: Option<&AutoMove>) -> &'static str {
    match c.and_then(AutoMove::block) {
        Some(crate::auto_move::Block::Path) => "path",
        Some(crate::auto_move::Block::NoSafeCommand) => "no safe command",
        Some(crate::auto_move::Block::Sensors) => "sensors",
        None => "",
    }
}

/// A goal that can be reached: a finite pose and a positive, finite
/// tolerance.
pub(super) fn valid_goal(goal: &NavGoal) -> bool {
    let p = goal.pose;
    p.x.is_finite()
        && p.y.is_finite()
        && p.theta.is_finite()
        && goal.tolerance.is_finite()
        && goal.tolerance > 0.0
}
