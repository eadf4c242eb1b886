//! The actor shells: each component's algorithm (a plain type in this
//! crate) wrapped as a runtime [`Actor`](runtime::Actor) that speaks the
//! tree's vocabulary ([`TreeMsg`]).
//!
//! A shell does three things only: it feeds its algorithm the messages its
//! supervisor routes to it, it sends the algorithm's output back through
//! the supervisor's router (data and events alike, so that both travel in
//! the sender's own task), and in lockstep it
//! says when it is done with a tick ([`TickSink`]). Where a shell sits in a
//! tick's stages is in its doc: a shell that uses another's output of the
//! same tick is in a later stage.
//!
//! | shell | consumes | sends | emits | stage |
//! |---|---|---|---|---|
//! | [`LocalizerActor`] | odometry, detections (EKF) or scan (MCL) | `Pose` | | 0 |
//! | [`MapperActor`] | scan, `Pose` | `Obstacles` | | 1 |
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
pub use auto_move::AutoMoveActor;
pub use contour_tracking::ContourTrackingActor;
pub use localizer::{Filter, LocalizerActor};
pub use mapper::MapperActor;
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
