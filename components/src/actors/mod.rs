//! The actor shells: each component's algorithm (a plain type in this
//! crate) wrapped as a runtime [`Actor`](runtime::Actor) that speaks the
//! tree's vocabulary ([`TreeMsg`]).
//!
//! A shell does three things only: it feeds its algorithm the messages its
//! supervisor routes to it, it sends the algorithm's output back through
//! the supervisor's router (data and events alike, so that both travel in
//! the sender's own task), and in lockstep it
//! says when it is done with a tick ([`TickSink`](interfaces::tree::TickSink)). Where a shell sits in a
//! tick's stages is in its doc: a shell that uses another's output of the
//! same tick is in a later stage.
//!
//! | shell | consumes | sends | emits | stage |
//! |---|---|---|---|---|
//! | [`LocalizerActor`] | odometry, detections (EKF) or scan (MCL) | `Pose` | | 0 |
//! | [`MapperActor`] | scan, odometry, `Pose` | `Obstacles` | | 0 behind MCL (the last tick's `Pose`), 1 behind the EKF ([`Placement`]) |
//! | [`ObjectRecognizerActor`] | detections, `Pose` | | `PoseChanged`, `PoseUnchanged` | 1 |
//! | [`PathPlannerActor`] | `PlanRequest`, `Obstacles`, `MapsUpdated` | `PlanReply` | | none (asked) |
//! | [`AutoMoveActor`] | commands, `Pose`, scan, `Obstacles`, `PlanReply` | `PlanRequest`, `Velocity` | `NoPath`, `PathFound`, `ReplanFailed`, `GoalReached` | 2 |
//! | [`AutoMappingActor`] | commands, odometry, detections, scan, `Pose` | `MapsUpdated` | `AutoMappingDone` | 0 |
//! | [`ContourTrackingActor`] | commands, `Pose`, scan | `Velocity` | `GoalReached`, `Fault` (unreachable) | 2 |

mod auto_mapping;
mod auto_move;
mod contour_tracking;
mod localizer;
mod mapper;
mod object_recognizer;
mod path_planner;

pub use auto_mapping::AutoMappingActor;
pub use auto_move::{AutoMoveActor, PathClearance};
pub use contour_tracking::ContourTrackingActor;
pub use localizer::{Filter, LocalizerActor};
pub use mapper::{MapperActor, Placement};
pub use object_recognizer::ObjectRecognizerActor;
pub use path_planner::PathPlannerActor;

use std::time::Duration;

use interfaces::tree::{Tick, TreeMsg};
use runtime::{Context, Failure, TellError};

/// Says the shell is done with tick `t`, in lockstep.
fn done(tick: &Tick, t: Duration) {
    if let Some(sink) = tick {
        sink.done(t);
    }
}

/// Sends through the supervisor. A target that will not run again, or a
/// router with no target, loses this message (the runtime records it as a
/// dead letter) but is no reason for this component to fail; the shell's
/// own shutdown ends it anyway.
async fn send(ctx: &Context<TreeMsg>, msg: TreeMsg) -> Result<(), Failure> {
    match ctx.send(msg).await {
        Ok(()) => Ok(()),
        Err(
            TellError::Closed { .. } | TellError::Unroutable { .. } | TellError::Stopping { .. },
        ) => Ok(()),
        Err(e) => Err(Failure::new(e)),
    }
}

/// Reports an event to the supervisors. It is *routed*, not sent to a
/// control actor, so it travels in this actor's own task: in lockstep it
/// is in the error recoverer's mailbox before this actor says it is done
/// with the tick, and the recoverer (in the last stage) decides on every
/// event of a tick within that tick, whatever the threads do.
async fn emit(ctx: &Context<TreeMsg>, event: interfaces::ComponentEvent) -> Result<(), Failure> {
    send(ctx, TreeMsg::Event(event)).await
}

/// Tells the ERS this component took its command and has started on it.
async fn accepted(ctx: &Context<TreeMsg>) -> Result<(), Failure> {
    let component = ctx.path().to_string();
    emit(ctx, interfaces::ComponentEvent::Accepted { component }).await
}

/// Sends a velocity command for the base, from the controller `from`.
async fn velocity(
    ctx: &Context<TreeMsg>,
    stamp: std::time::Duration,
    twist: interfaces::geometry::Twist,
    from: &'static str,
) -> Result<(), Failure> {
    send(
        ctx,
        TreeMsg::Velocity(interfaces::tree::Velocity { stamp, twist, from }),
    )
    .await
}

/// Simulated or wall time in seconds, for the algorithms' clocks.
fn seconds(t: Duration) -> f64 {
    t.as_secs_f64()
}

/// A config's seconds as a duration, never a panic: NaN and negative are
/// zero, and what a `Duration` cannot hold is `Duration::MAX`. (The config
/// checks keep such values out; a shell built in code must not panic on
/// them either.)
fn duration_s(s: f64) -> Duration {
    if s.is_nan() || s <= 0.0 {
        Duration::ZERO
    } else {
        Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX)
    }
}

/// The fastest odometry may honestly report the robot moving, m/s, and
/// the slack on top, m: a reading further from the last than
/// `ODOMETRY_JUMP_SPEED · Δt + ODOMETRY_JUMP_SLACK_M` is a jump (a driver
/// that restarted its odometry frame, a glitch), not motion.
pub const ODOMETRY_JUMP_SPEED: f64 = 5.0;
/// See [`ODOMETRY_JUMP_SPEED`].
pub const ODOMETRY_JUMP_SLACK_M: f64 = 0.5;

/// Whether odometry moving from `from` to `to` in `seconds` is motion, not
/// a jump (see [`ODOMETRY_JUMP_SPEED`]).
fn odometry_moved(
    from: &interfaces::geometry::Pose2D,
    to: &interfaces::geometry::Pose2D,
    seconds: f64,
) -> bool {
    from.distance(to) <= ODOMETRY_JUMP_SPEED * seconds + ODOMETRY_JUMP_SLACK_M
}

/// A reading's pose, if it is finite (a driver's NaN is ignored).
fn finite_odometry(o: &interfaces::messages::Odometry) -> Option<interfaces::geometry::Pose2D> {
    let p = o.pose;
    (p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()).then_some(p)
}

/// The last odometry reading, for the increments a filter predicts with.
#[derive(Debug, Default)]
struct OdometryTrack {
    last: Option<(Duration, interfaces::geometry::Pose2D)>,
}

impl OdometryTrack {
    /// The increment (robot frame) from the last reading to `o`, or `None`
    /// for the first reading, a non-finite one (ignored) or a jump. After a
    /// jump the new reading is the reference: the filter loses the jump,
    /// not every step after it.
    fn step(
        &mut self,
        o: &interfaces::messages::Odometry,
        who: &str,
    ) -> Option<interfaces::geometry::Pose2D> {
        let p = finite_odometry(o)?;
        let (t0, prev) = self.last.replace((o.stamp, p))?;
        let dt = o.stamp.saturating_sub(t0).as_secs_f64();
        if !odometry_moved(&prev, &p, dt) {
            let d = prev.distance(&p);
            tracing::warn!(actor = %who, metres = d, seconds = dt, "odometry jumped; taking the new reading as the reference");
            return None;
        }
        Some(prev.inverse().compose(&p))
    }
}

/// A task the component cannot take with its settings, which are out of
/// range (a shell built in code; the config file's are checked as read):
/// reported as a `Fault`, and the robot is not driven by them.
async fn refuse_settings(
    ctx: &Context<TreeMsg>,
    what: &str,
    e: &crate::config::Invalid,
) -> Result<(), Failure> {
    let reason = format!("{what} refused: the component's settings are out of range: {e}");
    tracing::warn!(actor = %ctx.path(), %reason);
    let component = ctx.path().to_string();
    emit(ctx, interfaces::ComponentEvent::Fault { component, reason }).await
}

/// A `MapsUpdated` whose grid is not one ([`GridMap::validate`]): reported
/// as a `Fault`, and the shell keeps the map it has. Taking it would make
/// the Mapper index out of bounds, MCL fail and restart on its old map,
/// and the planner read the missing cells.
///
/// [`GridMap::validate`]: interfaces::maps::GridMap::validate
async fn refuse_grid(
    ctx: &Context<TreeMsg>,
    e: &(dyn std::fmt::Display + Sync),
) -> Result<(), Failure> {
    let reason = format!("new maps refused, the grid is malformed: {e}");
    tracing::warn!(actor = %ctx.path(), %reason);
    let component = ctx.path().to_string();
    emit(ctx, interfaces::ComponentEvent::Fault { component, reason }).await
}

/// The most detections a shell takes from one camera frame. A frame comes
/// from outside and nothing bounds it, while each detection costs
/// AutoMapping an update of its whole covariance (half a millisecond at
/// its landmark cap) inline on a worker: 10 000 in one frame would hold the
/// worker for seconds. A real frame holds a few dozen.
pub const MAX_DETECTIONS: usize = 256;

/// The detections of `frame` a shell takes: the first [`MAX_DETECTIONS`],
/// and a warning when there were more.
fn detections<'a>(
    frame: &'a interfaces::messages::Detections,
    who: &str,
) -> &'a [interfaces::messages::ObjectDetection] {
    let all = &frame.objects;
    if all.len() > MAX_DETECTIONS {
        tracing::warn!(actor = %who, detections = all.len(), kept = MAX_DETECTIONS, "a camera frame with too many detections");
    }
    &all[..all.len().min(MAX_DETECTIONS)]
}
