//! Scenario files: the map, objects, people, scripted events, the robot's
//! start and goals, the sensor models and the seed, in TOML.
//!
//! ```toml
//! name = "path_blocking"
//! map = "../maps/office.yaml"        # relative to this file
//! seed = 7
//! unknown = "blocked"                # the map's unknown cells: "blocked" (default) or "free"
//!
//! [rates]                            # Hz; sensors divide into the control rate
//! control_hz = 20
//! lidar_hz = 10
//! camera_hz = 10
//! odometry_hz = 20
//!
//! [robot]
//! start = [2.0, 10.0, 0.0]           # x, y, yaw
//! radius = 0.25
//! [robot.limits]
//! max_linear = 1.0
//! max_angular = 2.0
//! max_linear_accel = 1.5
//! max_angular_accel = 4.0
//!
//! [lidar]                            # beams, fov_deg, range_min, range_max, noise_std, dropout
//! beams = 360
//! [camera]                           # fov_deg, range_max, range_std, bearing_std, yaw_std,
//!                                    # miss_probability, false_positives_per_frame, wrong_id_probability
//! fov_deg = 90
//! [odometry]                         # wheel error model (Siegwart §5.2.4)
//! wheel_base = 0.4
//! variance_per_metre = [1e-4, 1e-4]  # right, left wheel, m²/m
//!
//! [[objects]]
//! id = 3
//! label = "cabinet"
//! pose = [12.0, 7.5, 0.0]
//! box = [1.2, 0.6]                   # or: disc = 0.3
//!
//! [[people]]
//! id = 1
//! start = [10.0, 5.0]
//! speed = 1.0
//! waypoints = [[10.0, 5.0], [20.0, 5.0]]          # a loop; or
//! # random = { area = [x0, y0, x1, y1] }          # a seeded random walk; or
//! # go_to = { at = 12.0, target = [15.0, 5.0], via = [[12.0, 6.0]] }   # walk there at t, by way of `via`, and stay
//!
//! [[events]]
//! at = 0.0
//! move_object = { id = 3, pose = [13.0, 8.0, 0.3] }
//! # close_region = { name = "door_a", min = [x, y], max = [x, y] }
//! # open_region = "door_a"
//!
//! [[goals]]
//! pose = [27.0, 10.0, 0.0]
//! tolerance = 0.3
//!
//! [[stale_map_closed]]               # the robot's map has this closed; the world does not
//! name = "door_b"
//! min = [x, y]
//! max = [x, y]
//!
//! [[variants]]                       # optional: named runs of the same file
//! name = "nothing_moved"
//! skip_events = true
//! ```
//!
//! Unknown keys are errors. Every error names the file and the key.

use std::path::{Path, PathBuf};

use interfaces::geometry::Pose2D;
use serde::Deserialize;

use crate::kinematics::Limits;

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: {cause}")]
    Io {
        /// The scenario file.
        path: PathBuf,
        /// The cause (shown in the message, so not a `source` that a
        /// report would print again).
        cause: std::io::Error,
    },
    /// The TOML does not parse or does not fit the format.
    #[error("{path}: {message}")]
    Parse {
        /// The scenario file.
        path: PathBuf,
        /// toml's message, with line and column.
        message: String,
    },
    /// A value is wrong.
    #[error("{path}: `{key}`: {message}")]
    Invalid {
        /// The scenario file.
        path: PathBuf,
        /// The key, such as `events[1].move_object.id`.
        key: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The map could not be loaded.
    #[error("{path}: `map`: {cause}")]
    Map {
        /// The scenario file.
        path: PathBuf,
        /// The map error (in the message, not a `source` printed twice).
        cause: interfaces::map_server::MapError,
    },
}

/// Rates in Hz.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    /// Control commands (one simulator step each).
    pub control_hz: u32,
    /// Lidar sweeps.
    pub lidar_hz: u32,
    /// Camera frames.
    pub camera_hz: u32,
    /// Odometry messages.
    pub odometry_hz: u32,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            control_hz: 20,
            lidar_hz: 10,
            camera_hz: 10,
            odometry_hz: 20,
        }
    }
}

/// The robot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Start pose: x, y, yaw.
    pub start: [f64; 3],
    /// Footprint radius, metres.
    #[serde(default = "default_robot_radius")]
    pub radius: f64,
    /// Speed and acceleration limits.
    #[serde(default)]
    pub limits: Limits,
}

fn default_robot_radius() -> f64 {
    0.25
}

/// The 2D lidar.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSpec {
    /// Beams per sweep.
    pub beams: usize,
    /// Field of view, degrees (360 for all round).
    pub fov_deg: f64,
    /// Shortest range, metres.
    pub range_min: f64,
    /// Longest range, metres.
    pub range_max: f64,
    /// Gaussian range noise, metres.
    pub noise_std: f64,
    /// Probability that a beam returns nothing (NaN).
    pub dropout: f64,
}

impl Default for LidarSpec {
    fn default() -> Self {
        Self {
            beams: 360,
            fov_deg: 360.0,
            range_min: 0.05,
            range_max: 12.0,
            noise_std: 0.01,
            dropout: 0.0,
        }
    }
}

/// The camera, as an object detector.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// Field of view, degrees.
    pub fov_deg: f64,
    /// Longest detection range, metres.
    pub range_max: f64,
    /// Range noise, metres.
    pub range_std: f64,
    /// Bearing noise, radians.
    pub bearing_std: f64,
    /// Relative-orientation noise, radians.
    pub yaw_std: f64,
    /// Probability that a visible object is missed.
    pub miss_probability: f64,
    /// Mean number of false detections per frame (a Poisson count): a
    /// phantom, somewhere in view, reported with the id of a random object.
    pub false_positives_per_frame: f64,
    /// Probability that a true detection reports another object's id.
    pub wrong_id_probability: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            fov_deg: 90.0,
            range_max: 6.0,
            range_std: 0.02,
            bearing_std: 0.01,
            yaw_std: 0.02,
            miss_probability: 0.05,
            false_positives_per_frame: 0.0,
            wrong_id_probability: 0.0,
        }
    }
}

/// Wheel-odometry noise, by the error model of a differential drive in
/// Siegwart, Nourbakhsh & Scaramuzza, *Introduction to Autonomous Mobile
/// Robots* (2nd ed., §5.2.4): each wheel's measured travel has Gaussian
/// noise whose variance grows linearly with how far the wheel turned,
/// `k·|travel|`, independently for the two wheels. Pose, heading and their
/// correlations follow from the wheel base. The variance being linear in
/// the travel (a random walk per metre) makes a route's error the same at
/// any step rate, and driving straight drifts in heading too.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometrySpec {
    /// Distance between the wheels, metres.
    pub wheel_base: f64,
    /// Variance per metre of travel of the right and the left wheel, m²/m.
    pub variance_per_metre: [f64; 2],
}

impl Default for OdometrySpec {
    fn default() -> Self {
        Self {
            wheel_base: 0.4,
            // 1 cm per √m of wheel travel: about 2° of heading drift per √m
            // driving straight.
            variance_per_metre: [1e-4, 1e-4],
        }
    }
}

/// An object of the ground-truth object map.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Id, as detections report it.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// x, y, yaw.
    pub pose: [f64; 3],
    /// Disc footprint radius.
    pub disc: Option<f64>,
    /// Box footprint: length, width.
    #[serde(rename = "box")]
    pub box_: Option<[f64; 2]>,
}

/// A random walk inside an area.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomWalk {
    /// x0, y0, x1, y1.
    pub area: [f64; 4],
}

/// Walk to a place at a time (by way of some points) and stay there.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoTo {
    /// When to set off, seconds.
    pub at: f64,
    /// Where to stand.
    pub target: [f64; 2],
    /// Points to walk through on the way, in order (through a door, say).
    #[serde(default)]
    pub via: Vec<[f64; 2]>,
}

/// A person: a disc that moves by one behaviour (or stands).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonSpec {
    /// Id.
    pub id: u32,
    /// Where the person starts.
    pub start: [f64; 2],
    /// Disc radius, metres.
    #[serde(default = "default_person_radius")]
    pub radius: f64,
    /// Walking speed, m/s.
    #[serde(default = "default_person_speed")]
    pub speed: f64,
    /// A waypoint loop.
    pub waypoints: Option<Vec<[f64; 2]>>,
    /// A random walk.
    pub random: Option<RandomWalk>,
    /// Walk somewhere at a time and stay.
    pub go_to: Option<GoTo>,
}

fn default_person_radius() -> f64 {
    0.25
}

fn default_person_speed() -> f64 {
    1.0
}

/// Move an object.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveObject {
    /// Which object.
    pub id: u32,
    /// Its new pose.
    pub pose: [f64; 3],
}

/// A static obstacle region, such as a closed door.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Name, for reopening.
    pub name: String,
    /// Lower-left corner.
    pub min: [f64; 2],
    /// Upper-right corner.
    pub max: [f64; 2],
}

/// A scripted change of the world at a time.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventSpec {
    /// When, seconds.
    pub at: f64,
    /// Move an object (§5.2's environment change).
    pub move_object: Option<MoveObject>,
    /// Add a static obstacle region.
    pub close_region: Option<Region>,
    /// Remove a region added earlier, by name.
    pub open_region: Option<String>,
}

/// A navigation goal.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// x, y, yaw.
    pub pose: [f64; 3],
    /// How close counts, metres.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
}

fn default_tolerance() -> f64 {
    0.3
}

/// A named run of the same scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its name.
    pub name: String,
    /// Run without the scripted events.
    #[serde(default)]
    pub skip_events: bool,
}

/// A scenario as written in its file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A name for reports.
    #[serde(default)]
    pub name: String,
    /// The map YAML, relative to the scenario file.
    pub map: PathBuf,
    /// Seeds every random stream of the run.
    pub seed: u64,
    /// What the map's unknown cells are in the world: `blocked` (the
    /// default) or `free`.
    #[serde(default)]
    pub unknown: crate::occupancy::UnknownCells,
    /// Rates.
    #[serde(default)]
    pub rates: Rates,
    /// The robot.
    pub robot: RobotSpec,
    /// The lidar.
    #[serde(default)]
    pub lidar: LidarSpec,
    /// The camera.
    #[serde(default)]
    pub camera: CameraSpec,
    /// Odometry errors.
    #[serde(default)]
    pub odometry: OdometrySpec,
    /// Ground-truth objects.
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    /// People.
    #[serde(default)]
    pub people: Vec<PersonSpec>,
    /// Scripted events.
    #[serde(default)]
    pub events: Vec<EventSpec>,
    /// Goals, in order.
    #[serde(default)]
    pub goals: Vec<GoalSpec>,
    /// Named variants.
    #[serde(default)]
    pub variants: Vec<Variant>,
    /// A stale grid map: regions the robot's map shows occupied that the
    /// world does not have (a door the map has closed that stands open).
    /// The world is the map file; the robot is given the file with these
    /// filled in ([`crate::Simulator::robot_grid_map`]).
    #[serde(default)]
    pub stale_map_closed: Vec<Region>,
}

impl Scenario {
    /// Reads and parses a scenario file. The map path is resolved against
    /// the file's folder; [`crate::Simulator::new`] validates the rest.
    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        let mut s: Scenario = toml::from_str(&text).map_err(|e| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if s.map.is_relative() {
            s.map = path.parent().unwrap_or_else(|| Path::new(".")).join(&s.map);
        }
        Ok(s)
    }
}

/// A pose from `[x, y, yaw]`.
pub fn pose3(p: [f64; 3]) -> Pose2D {
    Pose2D::new(p[0], p[1], p[2])
}
