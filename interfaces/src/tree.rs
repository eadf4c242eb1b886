//! The one message type of the actor tree: what the sensor drivers, the
//! components and the supervisors of Fig. 3 say to each other.
//!
//! The runtime routes one vocabulary per tree, so every component's input
//! and output is a variant here. It lives in `interfaces` because no
//! component may import another: AutoMove and the PathPlanner meet only in
//! this file. Everything is a plain value (large payloads behind an
//! [`Arc`], so that a scan delivered to four components is one
//! allocation); request and reply pairs carry an id instead of a reply
//! channel, so that a supervisor can log, time out and reroute them.
//!
//! # Ticks
//!
//! In lockstep mode the simulator's driver sends each tick's frames, then
//! [`TreeMsg::EndOfTick`] in *stages*: a component that consumes another's
//! output for the same tick (the Mapper needs the Localizer's pose of the
//! tick) is in a later stage, so that the output is in its mailbox before
//! the tick's end is. Each participant says it is done through its
//! [`TickSink`]; the controller does so by sending the tick's velocity
//! command. In real time there are no ticks and no sink.

use std::fmt;
use std::sync::Arc;
use std::time::Duration;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::geometry::{Pose2D, Twist};
use crate::maps::{Cell, GridMap, ObjectMap};
use crate::messages::{ComponentEvent, Detections, LaserScan, NavGoal, Odometry, Path};

/// The localizer's estimate of the robot's pose in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEstimate {
    /// The time it is for.
    pub stamp: Duration,
    /// The pose.
    pub pose: Pose2D,
    /// Covariance of (x, y, θ).
    pub covariance: Matrix3<f64>,
}

/// The obstacles the Mapper sees now that the grid map does not have
/// (people, moved objects, a closed door): the dynamic layer of the
/// probability map, as cells of the grid map.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DynamicObstacles {
    /// The time they were seen.
    pub stamp: Duration,
    /// Occupied cells of things never seen moving (a shut door, a
    /// cabinet), in the grid map's indices: walls to the planner.
    pub cells: Vec<Cell>,
    /// Occupied cells of things seen moving: people, whom the planner
    /// gives more room.
    pub people: Vec<Cell>,
}

impl DynamicObstacles {
    /// Every occupied cell, the still ones first.
    pub fn all(&self) -> impl Iterator<Item = &Cell> {
        self.cells.iter().chain(&self.people)
    }
}

/// Why the planner has no path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum NoPath {
    /// The start is off the map.
    #[error("the start is off the map")]
    StartOffMap,
    /// The goal is off the map.
    #[error("the goal is off the map")]
    GoalOffMap,
    /// The robot at the start would overlap an obstacle (or stands in
    /// unknown space).
    #[error("the start is in an obstacle or too close to one (cost {0})")]
    StartOccupied(u8),
    /// The robot at the goal would overlap an obstacle.
    #[error("the goal is in an obstacle or too close to one (cost {0})")]
    GoalOccupied(u8),
    /// No traversable cells join them.
    #[error("the goal cannot be reached from the start: no way through")]
    Disconnected,
    /// The search ran past its deadline.
    #[error("planning took longer than its deadline")]
    TimedOut,
    /// No planner could answer: it failed while planning, or it is not
    /// running.
    #[error("the planner could not answer: it failed or is not running")]
    Unavailable,
}

/// A request to the PathPlanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRequest {
    /// Matches the reply.
    pub id: u64,
    /// From here.
    pub start: Pose2D,
    /// To here.
    pub goal: Pose2D,
    /// Where the way to this goal was found blocked and has not been seen
    /// clear since (map frame): obstacles to the planner, whatever the
    /// Mapper says of them now (a walker who stopped in a doorway and has
    /// faded from its map is still in it, for all the robot knows).
    #[serde(default)]
    pub avoid: Vec<(f64, f64)>,
}

/// The PathPlanner's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanReply {
    /// The request's id.
    pub id: u64,
    /// The path, or why there is none.
    pub result: Result<Path, NoPath>,
}

/// The components a supervisor commands, so that its router can deliver a
/// command to the one it is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Component {
    /// AutoMove.
    AutoMove,
    /// ContourTracking.
    ContourTracking,
    /// AutoMapping.
    AutoMapping,
    /// The PathPlanner.
    PathPlanner,
    /// The Mapper.
    Mapper,
    /// The Localizer.
    Localizer,
    /// The ObjectRecognizer.
    ObjectRecognizer,
}

/// What a supervisor tells a component to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Drive to this goal (AutoMove, ContourTracking).
    Go(NavGoal),
    /// Stop the robot and hold, keeping the goal.
    Suspend,
    /// Go on towards the held goal, planning afresh.
    Resume,
    /// The recoverer's decision after a blocked path (the paper's t11):
    /// stop, and plan again now (AutoMove), answered `PathFound` or
    /// `ReplanFailed`.
    Replan,
    /// Nav2's `ComputePathToPose`: plan from where the robot is now, and
    /// follow the path found from then on (`PathFound`); with none
    /// (`ReplanFailed`), go on along the last one (AutoMove). The robot is
    /// not stopped for it.
    ComputePath,
    /// Plan from where the robot is without driving, while another
    /// component has the robot (AutoMove, suspended): a path found is
    /// reported as `PathClear`, none as nothing.
    CheckPath,
    /// Drop the goal and stop.
    Cancel,
    /// Start building the maps (AutoMapping).
    StartMapping,
    /// Finish mapping: save and publish the maps (AutoMapping).
    FinishMapping,
    /// Start afresh from this estimate (the Localizer; RViz's "2D Pose
    /// Estimate", AMCL's `initialpose`): a restarted Localizer is given
    /// the last estimate the tree had, not the run's start.
    SetPose(PoseEstimate),
    /// Forget what was seen (Nav2's `ClearEntireCostmap`): the evidence
    /// for obstacles the grid map does not have (the Mapper: the global
    /// costmap's obstacle layer), or the local costmap (AutoMove).
    ClearMap,
    /// Turn on the spot by this many radians, then hold (AutoMove; Nav2's
    /// `Spin` recovery). Answered with `BehaviorDone`.
    Spin(f64),
    /// Back straight up this far at this speed, then hold (AutoMove;
    /// Nav2's `BackUp`). Answered with `BehaviorDone`.
    BackUp {
        /// How far, metres.
        distance_m: f64,
        /// How fast, m/s.
        speed_mps: f64,
    },
}

/// Updated maps, from AutoMapping to whoever navigates by them.
#[derive(Debug, Clone, PartialEq)]
pub struct MapsUpdated {
    /// The grid map.
    pub grid: Arc<GridMap>,
    /// The object map.
    pub objects: Arc<ObjectMap>,
}

/// A component's velocity command for the base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Velocity {
    /// The tick or time it is for.
    pub stamp: Duration,
    /// The command.
    pub twist: Twist,
    /// Who sent it (`auto_move`, `contour_tracking`).
    pub from: &'static str,
}

/// The tree's message.
#[derive(Debug, Clone)]
pub enum TreeMsg {
    /// A lidar sweep.
    Scan(Arc<LaserScan>),
    /// Wheel odometry.
    Odometry(Odometry),
    /// A camera frame's detections.
    Detections(Arc<Detections>),
    /// The bumper is pressed against this.
    Bumper(String),
    /// Every frame of this tick that this stage needs has been sent.
    EndOfTick(Duration),
    /// The Localizer's estimate.
    Pose(PoseEstimate),
    /// The Mapper's dynamic obstacles.
    Obstacles(Arc<DynamicObstacles>),
    /// A plan request, to the PathPlanner.
    PlanRequest(PlanRequest),
    /// A plan, from the PathPlanner.
    PlanReply(Arc<PlanReply>),
    /// A supervisor's command to a component.
    Command(Component, Command),
    /// New maps, from AutoMapping.
    MapsUpdated(MapsUpdated),
    /// A component's report to its supervisor.
    Event(ComponentEvent),
    /// A velocity command for the base.
    Velocity(Velocity),
}

impl TreeMsg {
    /// The variant's name, for traces and routers.
    pub fn kind(&self) -> &'static str {
        match self {
            TreeMsg::Scan(_) => "Scan",
            TreeMsg::Odometry(_) => "Odometry",
            TreeMsg::Detections(_) => "Detections",
            TreeMsg::Bumper(_) => "Bumper",
            TreeMsg::EndOfTick(_) => "EndOfTick",
            TreeMsg::Pose(_) => "Pose",
            TreeMsg::Obstacles(_) => "Obstacles",
            TreeMsg::PlanRequest(_) => "PlanRequest",
            TreeMsg::PlanReply(_) => "PlanReply",
            TreeMsg::Command(..) => "Command",
            TreeMsg::MapsUpdated(_) => "MapsUpdated",
            TreeMsg::Event(_) => "Event",
            TreeMsg::Velocity(_) => "Velocity",
        }
    }
}

#[cfg(feature = "tree")]
impl runtime::Message for TreeMsg {
    fn kind(&self) -> &'static str {
        TreeMsg::kind(self)
    }

    /// Every message can be shared: a pose, a scan or the obstacles go to
    /// several components at once (the big payloads are behind an `Arc`).
    fn duplicate(&self) -> Option<Self> {
        Some(self.clone())
    }
}

/// Where a lockstep participant says it has finished with a tick. The
/// launcher implements it over the simulator's handshake; components hold
/// an `Option<Arc<dyn TickSink>>`, `None` in real time.
pub trait TickSink: Send + Sync + fmt::Debug {
    /// This participant is done with tick `t`.
    fn done(&self, t: Duration);
    /// The controller's command for tick `t`, with the robot's estimate for
    /// the record; the controller is done with the tick too.
    fn command(&self, t: Duration, twist: Twist, estimate: Option<Pose2D>);
}

/// A participant's optional sink.
pub type Tick = Option<Arc<dyn TickSink>>;
