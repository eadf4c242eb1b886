//! ContourTracking's shell. Stage 2, like AutoMove: it steers from the
//! Localizer's pose of the same tick.

use std::sync::Arc;
use std::time::Duration;

use interfaces::geometry::Twist;
use interfaces::messages::{ComponentEvent, LaserScan};
use interfaces::tree::{Command, PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::contour_tracking::{ContourConfig, ContourTracking, Status};

/// ContourTracking as an actor: idle until its supervisor switches to it
/// with `Go`; then Bug2 on every tick until the goal is reached (emits
/// `GoalReached`) or found unreachable (emits `GoalUnreachable`).
/// `Suspend` stops it and keeps the goal and Bug2's state, `Resume` goes
/// on from there, `Cancel` drops the goal.
#[derive(Debug)]
pub struct ContourTrackingActor {
    config: ContourConfig,
    tick: Tick,
    bug: Option<ContourTracking>,
    /// A goal to start on at the end of this tick.
    starting: Option<interfaces::messages::NavGoal>,
    /// Suspended by the supervisor: the goal and Bug2's state are kept.
    suspended: bool,
    pose: Option<PoseEstimate>,
    scan: Option<Arc<LaserScan>>,
}

impl ContourTrackingActor {
    /// ContourTracking with `config`.
    pub fn new(config: ContourConfig, tick: Tick) -> Self {
        Self {
            config,
            tick,
            bug: None,
            starting: None,
            suspended: false,
            pose: None,
            scan: None,
        }
    }

    /// Starts Bug2 towards `goal`, with the m-line from where the robot is;
    /// before any pose estimate, from the first one (it started at the goal
    /// itself, so that every step "crossed" it).
    async fn start(
        &mut self,
        goal: interfaces::messages::NavGoal,
        ctx: &Context<TreeMsg>,
    ) -> Result<(), Failure> {
        let bug = match self.pose {
            Some(p) => ContourTracking::new(goal, p.pose, self.config),
            None => ContourTracking::from_first_pose(goal, self.config),
        };
        match bug {
            Ok(bug) => self.bug = Some(bug),
            Err(e) => {
                self.bug = None;
                super::refuse_settings(ctx, "the goal", &e).await?;
            }
        }
        Ok(())
    }

    async fn velocity(
        &self,
        ctx: &Context<TreeMsg>,
        stamp: Duration,
        twist: Twist,
    ) -> Result<(), Failure> {
        super::velocity(ctx, stamp, twist, "contour_tracking").await
    }

    /// Stops the robot on a command: in real time at once; in lockstep by
    /// saying nothing at the next end of the tick (the base drives only on
    /// a velocity stamped with its tick; a zero sent now could override, at
    /// random, the one another component gave for the tick the clock is at).
    async fn stop_on_command(&self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if self.tick.is_some() {
            return Ok(());
        }
        self.velocity(ctx, ctx.now(), Twist::default()).await
    }

    async fn control(&mut self, t: Duration, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some(bug) = self.bug.as_mut().filter(|_| !self.suspended) else {
            return Ok(());
        };
        let (Some(pose), Some(scan)) = (self.pose, self.scan.as_ref()) else {
            return self.velocity(ctx, t, Twist::default()).await;
        };
        let (twist, status) = bug.step(pose.pose, scan);
        let goal = bug.goal().id;
        self.velocity(ctx, t, twist).await?;
        let event = match status {
            Status::GoalReached => ComponentEvent::GoalReached { goal },
            Status::Unreachable => ComponentEvent::GoalUnreachable { goal },
            Status::MotionToGoal | Status::Following => return Ok(()),
        };
        self.bug = None;
        super::emit(ctx, event).await
    }
}

impl Actor for ContourTrackingActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Command(_, Command::Go(goal)) if !super::auto_move::valid_goal(&goal) => {
                // A goal it could never be within would be followed for ever.
                let reason = format!(
                    "goal {} refused: its pose must be finite and its tolerance a positive number, got {:?} and {}",
                    goal.id, goal.pose, goal.tolerance
                );
                self.starting = None;
                self.suspended = false;
                if self.bug.take().is_some() {
                    self.stop_on_command(ctx).await?;
                }
                let component = ctx.path().to_string();
                super::emit(ctx, ComponentEvent::Fault { component, reason }).await?;
            }
            TreeMsg::Command(_, Command::Go(goal)) => {
                self.suspended = false;
                if let Err(e) = self.config.check() {
                    // Settings out of range (a shell built in code) would
                    // fail the controller at its start: the goal is
                    // refused now, with a Fault and no Accepted, in
                    // lockstep as outside it.
                    self.starting = None;
                    if self.bug.take().is_some() {
                        self.stop_on_command(ctx).await?;
                    }
                    super::refuse_settings(ctx, "the goal", &e).await?;
                } else if self.tick.is_some() {
                    // The m-line starts where the robot is at this actor's
                    // end of the tick (in lockstep a command may come
                    // mid-tick, before the tick's pose).
                    self.bug = None;
                    self.starting = Some(goal);
                    super::accepted(ctx).await?;
                } else {
                    self.start(goal, ctx).await?;
                    super::accepted(ctx).await?;
                }
            }
            // Suspend keeps the goal, as the command says; it was dropped
            // like a Cancel, and Resume then had nothing to go on with.
            TreeMsg::Command(_, Command::Suspend)
                if self.bug.is_some() || self.starting.is_some() =>
            {
                self.suspended = true;
                self.stop_on_command(ctx).await?;
            }
            TreeMsg::Command(_, Command::Resume) if self.suspended => {
                self.suspended = false;
                if let Some(bug) = self.bug.as_mut() {
                    bug.resume();
                }
            }
            TreeMsg::Command(_, Command::Cancel)
                if self.bug.is_some() || self.starting.is_some() =>
            {
                self.bug = None;
                self.starting = None;
                self.suspended = false;
                self.stop_on_command(ctx).await?;
            }
            TreeMsg::Pose(p) => {
                self.pose = Some(p);
                if self.tick.is_none() {
                    self.control(p.stamp, ctx).await?;
                }
            }
            TreeMsg::Scan(s) => self.scan = Some(s),
            TreeMsg::EndOfTick(t) => {
                if let Some(goal) = self.starting.take() {
                    self.start(goal, ctx).await?;
                }
                self.control(t, ctx).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
