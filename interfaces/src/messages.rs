//! Messages between the simulator or robot driver, the components and the
//! supervisors. Times are [`Duration`]s on the system clock.

use std::time::Duration;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::geometry::{Pose2D, Twist};

/// Pose and velocity from wheel odometry, with the pose covariance over
/// (x, y, θ).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// When it was measured.
    pub stamp: Duration,
    /// Pose in the odometry frame.
    pub pose: Pose2D,
    /// Velocity in the robot frame.
    pub twist: Twist,
    /// Covariance of (x, y, θ).
    pub covariance: Matrix3<f64>,
}

/// One sweep of a 2D lidar, like ROS `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// When the sweep was taken.
    pub stamp: Duration,
    /// Bearing of the first beam, radians in the robot frame.
    pub angle_min: f64,
    /// Angle between beams.
    pub angle_increment: f64,
    /// Shortest valid range, metres.
    pub range_min: f64,
    /// Longest valid range, metres.
    pub range_max: f64,
    /// One range per beam; `f64::INFINITY` for no return, `NaN` for a dropout.
    pub ranges: Vec<f64>,
}

impl LaserScan {
    /// The bearing of beam `i`.
    pub fn bearing(&self, i: usize) -> f64 {
        self.angle_min + self.angle_increment * i as f64
    }
}

/// A recognised object, seen from the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectDetection {
    /// Object id, as in the [`ObjectMap`](crate::ObjectMap).
    pub id: u32,
    /// Class label, such as `door` or `cabinet`.
    pub label: String,
    /// Distance, metres.
    pub range: f64,
    /// Bearing in the robot frame, radians.
    pub bearing: f64,
    /// The object's heading relative to the robot's, radians.
    pub relative_yaw: f64,
    /// Variances of (range, bearing, relative yaw): the detector's own
    /// noise model, in m², rad², rad².
    pub variance: [f64; 3],
}

/// All detections of one camera frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Detections {
    /// When the frame was taken.
    pub stamp: Duration,
    /// What was recognised.
    pub objects: Vec<ObjectDetection>,
}

/// A planned path in the map frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    /// Waypoints from start to goal.
    pub poses: Vec<Pose2D>,
}

impl Path {
    /// Length along the waypoints, metres.
    pub fn length(&self) -> f64 {
        self.poses.windows(2).map(|w| w[0].distance(&w[1])).sum()
    }
}

/// A navigation goal, like Nav2's NavigateToPose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavGoal {
    /// Goal id, for matching results.
    pub id: u32,
    /// Where to go, in the map frame.
    pub pose: Pose2D,
    /// How close counts as reached, metres.
    pub tolerance: f64,
}

/// How a navigation goal ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavResult {
    /// Reached within tolerance.
    Reached {
        /// The goal.
        id: u32,
    },
    /// Given up, with the reason.
    Failed {
        /// The goal.
        id: u32,
        /// Why.
        reason: String,
    },
    /// Cancelled by the caller.
    Canceled {
        /// The goal.
        id: u32,
    },
}

/// What a component reports to its supervisor about itself or the world.
/// The error recovery supervisor maps these to transitions of the GSPN
/// (the mapping is configuration; see DESIGN.md §1.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ComponentEvent {
    /// AutoMove began driving to a goal.
    AutoMoveStarted {
        /// The goal.
        goal: u32,
    },
    /// The ObjectRecognizer saw an object away from its mapped pose.
    PoseChanged {
        /// The object.
        object: u32,
        /// Where it was seen, map frame.
        observed: Pose2D,
    },
    /// The ObjectRecognizer saw an object where the map has it.
    PoseUnchanged {
        /// The object.
        object: u32,
    },
    /// The PathPlanner found no path, or AutoMove cannot go on: no safe
    /// command, or no progress.
    NoPath {
        /// The goal.
        goal: u32,
    },
    /// AutoMove found the path ahead blocked by what the Mapper sees now
    /// (it drives on as far as it safely can).
    PathBlocked {
        /// The goal.
        goal: u32,
    },
    /// A replan after a blocked path succeeded.
    PathFound {
        /// The goal.
        goal: u32,
    },
    /// A replan after a blocked path failed.
    ReplanFailed {
        /// The goal.
        goal: u32,
    },
    /// Asked while ContourTracking drives ([`crate::tree::Command::CheckPath`]),
    /// AutoMove has a path to the goal again from where the robot is: the
    /// planner can take over (the handback).
    PathClear {
        /// The goal.
        goal: u32,
    },
    /// AutoMove has brought the robot another step nearer the goal, in
    /// a straight line, than it has been since the goal was given
    /// (`[mobile.auto_move] progress_step_m`): the recoveries before paid
    /// off (t15, which empties the escalation counter one token a step).
    Progress {
        /// The goal.
        goal: u32,
    },
    /// The robot reached the goal.
    GoalReached {
        /// The goal.
        goal: u32,
    },
    /// ContourTracking went all the way round without a way to the goal:
    /// it cannot be reached.
    GoalUnreachable {
        /// The goal.
        goal: u32,
    },
    /// AutoMapping finished updating the object map.
    AutoMappingDone,
    /// Something failed inside a component, for the record.
    Fault {
        /// The component's path.
        component: String,
        /// What went wrong.
        reason: String,
    },
    /// A component took a command and has started on it (ContourTracking a
    /// goal, AutoMapping a map update): the ERS's commands are answered,
    /// and one that is not, in time, is taken as failed.
    Accepted {
        /// The component's path.
        component: String,
    },
    /// A recovery behaviour (a spin, a back-up) has ended.
    BehaviorDone {
        /// Which: `spin`, `back_up`.
        behavior: String,
        /// It went all the way; false: stopped short (something in the
        /// way, or out of time).
        succeeded: bool,
    },
    /// A component was restarted by its supervisor after a failure: it
    /// starts afresh, and whatever it was told to do before is gone.
    Restarted {
        /// The component's path.
        component: String,
    },
}
