//! AutoMove's controller: follows a global path to the goal with regulated
//! pure pursuit, and keeps clear of what the plan did not know.
//!
//! Each control tick, from the pose estimate:
//!
//! 1. **Goal**: within the goal's tolerance, turn to its heading, then
//!    stop: [`Status::GoalReached`] ([`crate::goal_checker`], Nav2's).
//! 2. **Path check**: if a point of the path ahead (up to `check_ahead_m`)
//!    is now [`Blocked`] (on a cell the planner would not plan through for
//!    what the Mapper sees now), stop: [`Status::Blocked`], so the caller
//!    replans. A sweep that is not
//!    [well formed](crate::sweep::well_formed) (no beams, NaN angles) is a
//!    broken lidar, and one that is [blind](crate::sweep::blind) (only
//!    dropouts and returns below the minimum range) a blinded one: either
//!    stops the robot the same way.
//! 3. **Collision monitor**: the command's swept corridor (the robot's
//!    disc along its arc) is followed for a second; the speed is scaled by
//!    how much of it is free of lidar returns, and of the Mapper's people
//!    grown by how far a person walks meanwhile. Held still by a return
//!    beside the arc (a door jamb that the pose error brought close), it
//!    edges past on the nearest slow arc that is free; with none, no safe
//!    command exists: [`Status::Blocked`]. (What lies beside the corridor
//!    stops nothing: a cone ahead of the robot stopped it for a door jamb
//!    18° off its heading.)
//! 4. **Pure pursuit** towards the point `lookahead_m` along the path from
//!    the nearest one: curvature `κ = 2·y/L²` in the robot frame; the speed
//!    is regulated down on tight curvature and near the goal (Macenski et
//!    al., *Regulated Pure Pursuit*, 2023); a target more than
//!    `rotate_first` off the heading is turned to on the spot.

use crate::config::{above_zero, Invalid};
use crate::goal_checker::{AtGoal, GoalChecker};
use crate::local_costmap::{LocalCostmap, LocalCostmapConfig};
use interfaces::geometry::{normalize_angle, Pose2D, Twist};
use interfaces::messages::{LaserScan, NavGoal, Path};

/// Where the robot's centre may not go now: the map-frame point is too
/// close to an obstacle (the caller's costmap or dynamic obstacles).
pub type Blocked<'a> = &'a dyn Fn(f64, f64) -> bool;

/// How finely the path ahead is checked, metres.
const CHECK_STEP_M: f64 = 0.025;

/// The local costmap's cells, metres: it keeps each return itself, so
/// the cells only bound how many it keeps.
const LOCAL_RESOLUTION_M: f64 = 0.05;

/// AutoMove's controllers, chosen in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoMoveKind {
    /// Regulated pure pursuit with path and lidar checks.
    #[default]
    RegulatedPurePursuit,
}

/// What AutoMove does when the path ahead is blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnBlocked {
    /// Replan by itself (at most every `replan_period_s`), and report "no
    /// path" only when the replan finds none: AutoMove alone, as Nav2's
    /// controller with its planner.
    #[default]
    Replan,
    /// Stop and report "no path" at once, and wait for the error
    /// recoverer's decision (the paper's t11: the robot stopped, waiting
    /// for a new path; the replan it asks for finds one, t12, or not, t13).
    AskRecoverer,
}

/// Tuning: the `[mobile.auto_move]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoMoveConfig {
    /// The controller.
    pub kind: AutoMoveKind,
    /// When the path ahead is blocked: replan, or ask the recoverer.
    pub on_blocked: OnBlocked,
    /// While blocked, replan (or ask) at most this often, seconds.
    pub replan_period_s: f64,
    /// A plan not answered within this is taken as timed out, seconds (on
    /// the system's clock): a planner that never answers cannot leave
    /// AutoMove waiting for ever.
    pub plan_timeout_s: f64,
    /// A replan the supervisor asks for (the paper's t11) is tried again
    /// every `replan_period_s` for this long before it is reported failed
    /// (t13): people walking through a corridor block it for a moment, and
    /// a switch to ContourTracking for that is a long way round. Keep it
    /// below the recoverer's `replan_timeout_s`; 0: report the first
    /// failure, seconds.
    pub replan_patience_s: f64,
    /// A replan the supervisor asks for whose path is longer than this
    /// times what was left of the blocked path, plus `detour_slack_m`, is
    /// waited on like a failed one, for `replan_patience_s`: a person in a
    /// corridor walks on in seconds, and the long way round another
    /// building's ring costs a minute. After the patience the detour is
    /// taken. At least 1.
    pub detour_ratio: f64,
    /// The room a detour has besides `detour_ratio`, metres.
    pub detour_slack_m: f64,
    /// Lookahead distance, metres.
    pub lookahead_m: f64,
    /// Top speed, m/s.
    pub max_linear: f64,
    /// Top turn rate, rad/s.
    pub max_angular: f64,
    /// Below this radius of curvature the speed is scaled down, metres.
    pub regulate_radius_m: f64,
    /// Within this distance of the goal the speed is scaled down, metres.
    pub approach_m: f64,
    /// Turn on the spot when the target is further off than this, rad.
    pub rotate_first: f64,
    /// How far along the path the costmap check looks, metres: about what
    /// the lidar shows the Mapper, so a person standing in the corridor
    /// ahead is planned round when first seen, not 3 m before them.
    pub check_ahead_m: f64,
    /// How far short of the first blocked point of its path the robot
    /// stops, metres: it drives on while the path is mended (the planner's
    /// replan, or the recoverer's), and is not found pressed against what
    /// blocks it when a replan fails and a detour starts from there.
    pub stop_short_m: f64,
    /// The robot's radius, for the collision monitor, metres.
    pub robot_radius: f64,
    /// Room the robot slows down to keep between it and what the lidar
    /// sees, metres: nearer than this, the collision monitor scales the
    /// speed down, but does not stop.
    pub safety_margin_m: f64,
    /// What the lidar sees nearer than the robot's radius and this is a
    /// collision: the command that would bring it there is not safe,
    /// metres. Small, the lidar's noise: the planner plans through gaps
    /// that leave the robot a few centimetres, and a controller that
    /// stopped at the safety margin would stop in each of them for good.
    pub contact_margin_m: f64,
    /// How far ahead in time the collision monitor follows the command, s.
    pub collision_horizon_s: f64,
    /// The side of the local costmap's rolling window, metres.
    pub local_costmap_m: f64,
    /// The local costmap marks returns up to this far, metres.
    pub local_marking_range_m: f64,
    /// The local costmap's beams clear up to this far, metres.
    pub local_clearing_range_m: f64,
    /// Nav2's progress checker: a robot that has not moved
    /// `progress_distance_m` in this long gives the goal up as "no path",
    /// for its supervisor to decide, seconds.
    pub progress_timeout_s: f64,
    /// How far counts as progress, metres.
    pub progress_distance_m: f64,
    /// Each time the robot comes this much nearer the goal (straight
    /// line) than it has been since the goal was given, AutoMove reports
    /// progress: the recoveries before it paid off (t15 of
    /// `nets/error_recoverer_escalation.toml` forgets one), metres.
    pub progress_step_m: f64,
    /// How fast the collision monitor takes a dynamic obstacle (a person)
    /// to walk towards the robot's arc: people step up to a robot that
    /// waits, but a robot that drives on meets them half way, m/s.
    pub dynamic_speed: f64,
}

impl Default for AutoMoveConfig {
    fn default() -> Self {
        Self {
            kind: AutoMoveKind::RegulatedPurePursuit,
            on_blocked: OnBlocked::Replan,
            replan_period_s: 1.0,
            plan_timeout_s: 10.0,
            replan_patience_s: 3.0,
            detour_ratio: 1.5,
            detour_slack_m: 3.0,
            lookahead_m: 0.6,
            max_linear: 0.6,
            max_angular: 1.5,
            regulate_radius_m: 0.9,
            approach_m: 0.8,
            rotate_first: 0.9,
            check_ahead_m: 10.0,
            stop_short_m: 0.5,
            robot_radius: 0.25,
            safety_margin_m: 0.05,
            contact_margin_m: 0.01,
            collision_horizon_s: 1.0,
            local_costmap_m: 4.0,
            local_marking_range_m: 2.5,
            local_clearing_range_m: 3.0,
            dynamic_speed: 0.6,
            progress_timeout_s: 10.0,
            progress_distance_m: 0.5,
            progress_step_m: 1.0,
        }
    }
}

impl AutoMoveConfig {
    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        use std::f64::consts::PI;
        above_zero("replan_period_s", self.replan_period_s, 3600.0)?;
        above_zero("plan_timeout_s", self.plan_timeout_s, 3600.0)?;
        if !(self.replan_patience_s.is_finite() && (0.0..=3600.0).contains(&self.replan_patience_s))
        {
            return Err(Invalid::new(
                "replan_patience_s",
                format!(
                    "must be a number of seconds in [0, 3600], got {}",
                    self.replan_patience_s
                ),
            ));
        }
        if !(self.detour_ratio.is_finite() && (1.0..=1e6).contains(&self.detour_ratio)) {
            return Err(Invalid::new(
                "detour_ratio",
                format!("must be a ratio in [1, 1e6], got {}", self.detour_ratio),
            ));
        }
        if !(self.detour_slack_m.is_finite() && (0.0..=1e6).contains(&self.detour_slack_m)) {
            return Err(Invalid::new(
                "detour_slack_m",
                format!(
                    "must be a number of metres in [0, 1e6], got {}",
                    self.detour_slack_m
                ),
            ));
        }
        above_zero("lookahead_m", self.lookahead_m, 100.0)?;
        above_zero("max_linear", self.max_linear, 10.0)?;
        above_zero("max_angular", self.max_angular, 20.0)?;
        above_zero("regulate_radius_m", self.regulate_radius_m, 100.0)?;
        above_zero("approach_m", self.approach_m, 100.0)?;
        above_zero("rotate_first", self.rotate_first, PI)?;
        above_zero("check_ahead_m", self.check_ahead_m, 1000.0)?;
        crate::config::within("stop_short_m", self.stop_short_m, 0.0, 100.0)?;
        above_zero("robot_radius", self.robot_radius, 10.0)?;
        above_zero("safety_margin_m", self.safety_margin_m, 10.0)?;
        crate::config::within("contact_margin_m", self.contact_margin_m, 0.0, 10.0)?;
        above_zero("collision_horizon_s", self.collision_horizon_s, 60.0)?;
        above_zero("local_costmap_m", self.local_costmap_m, 20.0)?;
        above_zero("local_marking_range_m", self.local_marking_range_m, 100.0)?;
        above_zero("local_clearing_range_m", self.local_clearing_range_m, 100.0)?;
        if self.local_clearing_range_m < self.local_marking_range_m {
            return Err(Invalid::new(
                "local_clearing_range_m",
                format!(
                    "({}) must be at least `local_marking_range_m` ({}), or a mark out of clearing range stays for good",
                    self.local_clearing_range_m, self.local_marking_range_m
                ),
            ));
        }
        above_zero("dynamic_speed", self.dynamic_speed, 10.0)?;
        above_zero("progress_timeout_s", self.progress_timeout_s, 3600.0)?;
        above_zero("progress_distance_m", self.progress_distance_m, 100.0)?;
        above_zero("progress_step_m", self.progress_step_m, 1000.0)
    }
}

/// Why a tick concluded [`Status::Blocked`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Block {
    /// The path ahead crosses what the planner would not plan through.
    Path,
    /// No command near the one wanted is safe: something is in the swept
    /// corridor of each.
    NoSafeCommand,
    /// The pose or the lidar cannot be trusted.
    Sensors,
}

/// What the tick concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Driving along the path.
    Following,
    /// Within the goal's tolerance; stopped.
    GoalReached,
    /// The way ahead is blocked (costmap or lidar); stopped, replan.
    Blocked,
    /// No path to follow; stopped.
    NoPath,
}

/// The controller.
#[derive(Debug, Clone)]
pub struct AutoMove {
    config: AutoMoveConfig,
    goal: NavGoal,
    path: Vec<Pose2D>,
    /// The path segment nearest the robot (never going back), and how far
    /// along it the robot's projection lies, metres.
    progress: usize,
    along: f64,
    /// The last commanded speed, m/s.
    last_v: f64,
    /// Dynamic obstacles, map frame.
    dynamic: Vec<(f64, f64)>,
    /// The grid map: a lidar return the map does not explain may be a
    /// person walking, before the Mapper has seen them long enough.
    map: Option<std::sync::Arc<interfaces::maps::GridMap>>,
    /// Where the way was last found blocked: the first path point the
    /// costmap check stopped at, or the lookahead point when the lidar
    /// stopped the robot.
    blocked_at: Option<(f64, f64)>,
    /// Why the last tick was blocked, if it was.
    block: Option<Block>,
    /// How far along the path a start too close to an obstacle may be
    /// left, metres ([`AutoMove::set_start_escape`]).
    start_escape_m: f64,
    /// The local costmap, and a fingerprint of the last sweep it took
    /// (a sweep is stepped on twice at 20 Hz control and a 10 Hz lidar).
    local: LocalCostmap,
    local_stamp: Option<u64>,
    /// Where this tick found the path ahead blocked, if it did.
    path_block: Option<(f64, f64)>,
    at_goal: GoalChecker,
}

impl AutoMove {
    /// A controller for `goal`, with no path yet.
    ///
    /// A config out of its range (built in code: a config file's is
    /// checked as it is read) is refused, naming the key, rather than
    /// panicking at the first step's arithmetic.
    pub fn new(goal: NavGoal, config: AutoMoveConfig) -> Result<Self, Invalid> {
        config.check()?;
        Ok(Self {
            config,
            goal,
            path: Vec::new(),
            progress: 0,
            along: 0.0,
            last_v: 0.0,
            dynamic: Vec::new(),
            map: None,
            blocked_at: None,
            block: None,
            start_escape_m: 0.0,
            local: LocalCostmap::new(LocalCostmapConfig {
                size_m: config.local_costmap_m,
                resolution: LOCAL_RESOLUTION_M,
                obstacle_max_range_m: config.local_marking_range_m,
                raytrace_max_range_m: config.local_clearing_range_m,
            }),
            local_stamp: None,
            path_block: None,
            at_goal: GoalChecker::default(),
        })
    }

    /// Where the way was last found blocked, map frame.
    pub fn blocked_at(&self) -> Option<(f64, f64)> {
        self.blocked_at
    }

    /// A path that starts on cells the path check calls blocked (the robot
    /// too close to an obstacle) is not blocked for its first `m` metres,
    /// as far as the planner's escape from such a start reaches: it is
    /// the way out.
    pub fn set_start_escape(&mut self, m: f64) {
        self.start_escape_m = if m.is_finite() { m.max(0.0) } else { 0.0 };
    }

    /// Why the last tick was [`Status::Blocked`], if it was.
    pub fn block(&self) -> Option<Block> {
        self.block
    }

    /// Where the last tick found the path ahead blocked (on a cell the
    /// planner would not plan through, for what the Mapper sees now), if
    /// it did. The controller drives on along it as far as it safely
    /// can: the blocked path is for the planner to mend (the recoverer's
    /// replan, or Nav2's 1 Hz one), and the collision check stops the
    /// robot short of what blocks it.
    pub fn path_blocked_ahead(&self) -> Option<(f64, f64)> {
        self.path_block
    }

    /// Empties the local costmap (Nav2's `ClearEntireCostmap` on the local
    /// costmap): what is really there is seen again at the next sweep.
    pub fn clear_local_costmap(&mut self) {
        self.local.clear();
    }

    /// The grid map the robot navigates by: the collision monitor takes a
    /// lidar return off its walls as someone who may walk towards the arc
    /// (a walker moves through the Mapper's cells faster than their
    /// evidence builds up).
    pub fn set_map(&mut self, map: std::sync::Arc<interfaces::maps::GridMap>) {
        self.map = Some(map);
    }

    /// The dynamic obstacles the Mapper sees now (map-frame points): the
    /// collision monitor expects them to walk towards the robot.
    pub fn set_dynamic_obstacles(&mut self, points: Vec<(f64, f64)>) {
        self.dynamic = points;
    }

    /// Follows `path` from now on (a plan or a replan). A path with a
    /// point that is not finite is no path: it is dropped
    /// ([`Status::NoPath`], so the caller replans).
    pub fn set_path(&mut self, path: &Path) {
        let finite = path
            .poses
            .iter()
            .all(|p| p.x.is_finite() && p.y.is_finite());
        self.path = if finite {
            path.poses.clone()
        } else {
            Vec::new()
        };
        self.progress = 0;
        self.along = 0.0;
    }

    /// How much of the path is left from the robot's progress along it,
    /// metres; none without a path.
    pub fn remaining_length(&self) -> Option<f64> {
        if self.path.len() < 2 {
            return None;
        }
        let rest: f64 = self.path[self.progress..]
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum();
        Some((rest - self.along).max(0.0))
    }

    /// True if `path` is a detour against what is left of the path being
    /// followed: longer than `detour_ratio` times it plus `detour_slack_m`.
    pub fn is_detour(&self, path: &Path) -> bool {
        self.remaining_length().is_some_and(|rest| {
            path.length() > self.config.detour_ratio * rest + self.config.detour_slack_m
        })
    }

    /// One control tick: the velocity command and the status.
    pub fn step(
        &mut self,
        pose: Pose2D,
        scan: Option<&LaserScan>,
        blocked: Option<Blocked<'_>>,
    ) -> (Twist, Status) {
        self.block = None;
        self.path_block = None;
        if let Some(scan) = scan {
            let seen = fingerprint(scan);
            if self.local_stamp != Some(seen) {
                self.local_stamp = Some(seen);
                self.local.integrate(scan, pose);
            }
        }
        let (twist, status) = self.control(pose, scan, blocked);
        self.last_v = twist.linear;
        (twist, status)
    }

    fn control(
        &mut self,
        pose: Pose2D,
        scan: Option<&LaserScan>,
        blocked: Option<Blocked<'_>>,
    ) -> (Twist, Status) {
        let stop = Twist::default();
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            self.block = Some(Block::Sensors);
            return (stop, Status::Blocked);
        }
        // A sweep whose beams cannot be placed (NaN angles, no beams), or
        // that sees nothing at all (only dropouts and returns too close to
        // measure), would make every lidar check pass: with the lidar
        // broken or blinded, stand still.
        if scan.is_some_and(|s| !crate::sweep::well_formed(s) || crate::sweep::blind(s)) {
            self.block = Some(Block::Sensors);
            return (stop, Status::Blocked);
        }
        let to_goal = (self.goal.pose.x - pose.x).hypot(self.goal.pose.y - pose.y);
        match self
            .at_goal
            .check(&self.goal, pose, self.config.max_angular)
        {
            AtGoal::Reached => return (stop, Status::GoalReached),
            AtGoal::Turn(turn) => return (turn, Status::Following),
            AtGoal::No => {}
        }
        if self.path.is_empty() {
            return (stop, Status::NoPath);
        }
        self.advance_progress(pose);
        let mut blocked_in = None;
        if let Some(blocked) = blocked {
            if let Some((at, along)) = self.path_blocked(blocked) {
                self.blocked_at = Some(at);
                self.path_block = Some(at);
                blocked_in = Some(along);
            }
        }
        let target = self.lookahead_point();
        let (dx, dy) = (target.x - pose.x, target.y - pose.y);
        let (s, c) = pose.theta.sin_cos();
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        let bearing = ly.atan2(lx);
        let cfg = &self.config;
        if bearing.abs() > cfg.rotate_first {
            let w = bearing.signum() * cfg.max_angular.min(2.0 * bearing.abs());
            return (
                Twist {
                    linear: 0.0,
                    angular: w,
                },
                Status::Following,
            );
        }
        let l2 = (lx * lx + ly * ly).max(1e-9);
        let curvature = 2.0 * ly / l2;
        let mut v = cfg.max_linear;
        let radius = 1.0 / curvature.abs().max(1e-9);
        if radius < cfg.regulate_radius_m {
            v *= radius / cfg.regulate_radius_m;
        }
        if to_goal < cfg.approach_m {
            v *= (to_goal / cfg.approach_m).max(0.2);
        }
        if let Some(along) = blocked_in {
            // Slow as the approach to a goal does, to a stop short of it.
            v *= ((along - cfg.stop_short_m) / cfg.approach_m).clamp(0.0, 1.0);
        }
        let mut w = curvature * v;
        if w.abs() > cfg.max_angular {
            // Keep the curvature: slow down rather than cut the corner.
            v *= cfg.max_angular / w.abs();
            w = w.signum() * cfg.max_angular;
        }
        if let Some(scan) = scan {
            // Keep the curvature here too, so the slowed robot stays on the
            // arc that was checked.
            let around = Surroundings {
                dynamic: &self.dynamic,
                local: &self.local,
            };
            let k = collision_scale(scan, v, w, cfg, pose, &around, self.map.as_deref());
            if k == 0.0 {
                // Something beside the arc, not ahead (a door jamb the
                // pose error put the robot close to): edge past it on a
                // nearby arc that is free, as a local planner would.
                if let Some(edge) = edge_past(scan, v, w, cfg, pose, &around, (lx, ly)) {
                    return (edge, Status::Following);
                }
                // Held still by what is near: blocked, so the caller replans.
                self.blocked_at = Some((target.x, target.y));
                self.block = Some(Block::NoSafeCommand);
                return (stop, Status::Blocked);
            }
            v *= k;
            w *= k;
        }
        (
            Twist {
                linear: v,
                angular: w,
            },
            Status::Following,
        )
    }

    fn advance_progress(&mut self, pose: Pose2D) {
        // The nearest point on the segments of a window ahead, so that a
        // path that loops back on itself cannot pull progress backwards.
        let segments = self.path.len().saturating_sub(1);
        let mut best = (f64::INFINITY, self.progress, self.along);
        for k in self.progress..(self.progress + 50).min(segments) {
            let (a, b) = (self.path[k], self.path[k + 1]);
            let (vx, vy) = (b.x - a.x, b.y - a.y);
            let len2 = vx * vx + vy * vy;
            let f = if len2 > 0.0 {
                (((pose.x - a.x) * vx + (pose.y - a.y) * vy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            // Not behind where the robot already was on this segment.
            let len = len2.sqrt();
            let along = if k == self.progress {
                (f * len).max(self.along)
            } else {
                f * len
            };
            let (px, py) = (
                a.x + vx * along / len.max(1e-12),
                a.y + vy * along / len.max(1e-12),
            );
            let d = (px - pose.x).hypot(py - pose.y);
            if d < best.0 {
                best = (d, k, along);
            }
        }
        (self.progress, self.along) = (best.1, best.2);
    }

    /// The point `lookahead_m` along the path from the robot's projection.
    fn lookahead_point(&self) -> Pose2D {
        let mut left = self.config.lookahead_m + self.along;
        for k in self.progress..self.path.len().saturating_sub(1) {
            let (a, b) = (self.path[k], self.path[k + 1]);
            let seg = (b.x - a.x).hypot(b.y - a.y);
            if seg >= left && seg > 0.0 {
                let f = left / seg;
                return Pose2D::new(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), 0.0);
            }
            left -= seg;
        }
        self.path[self.path.len() - 1]
    }

    /// The first point of the path ahead of the robot, up to
    /// `check_ahead_m` from its projection on the path, is blocked. Points
    /// are sampled every [`CHECK_STEP_M`] and no further, so a segment of
    /// megametres (a map of megametre cells) costs what 3 m does; and what
    /// lies behind the robot on its segment (a person crossing behind it)
    /// does not stop it. With the point, how far along the path it is.
    fn path_blocked(&self, blocked: Blocked<'_>) -> Option<((f64, f64), f64)> {
        let budget = self.config.check_ahead_m;
        // The planner plans from the robot's cell, and the path handed on
        // starts at the robot's own pose: the stretch from there to the
        // next cell's centre may clip the corner of a cell the planner
        // would not enter. Within a cell's diagonal of the robot, a
        // blocked point is the planner's rounding, not a blocked path
        // (stopped there for it, the robot was given the same path back,
        // t11 t12 eighteen times in a permanent_blocking office world,
        // seed 16336804377378364962); what is that near is for the
        // collision monitor.
        let own_cell = self
            .map
            .as_ref()
            .map_or(0.0, |m| m.resolution * std::f64::consts::SQRT_2);
        let mut travelled = 0.0;
        // The planner starts a path from where the robot is even when that
        // is too close to an obstacle (a person stepped up to it), and
        // leads it out: the blocked stretch it starts with, up to the
        // escape's reach, is the way out, not a blocked path.
        let mut leaving = true;
        for k in self.progress..self.path.len().saturating_sub(1) {
            let (a, b) = (self.path[k], self.path[k + 1]);
            let seg = (b.x - a.x).hypot(b.y - a.y);
            let from = if k == self.progress {
                self.along.clamp(0.0, seg)
            } else {
                0.0
            };
            let rest = seg - from;
            let reach = (budget - travelled).min(rest).max(0.0);
            let n = (reach / CHECK_STEP_M).ceil().max(1.0) as usize;
            for i in 0..=n {
                let ahead = reach * i as f64 / n as f64;
                let d = from + ahead;
                let f = if seg > 0.0 { d / seg } else { 0.0 };
                let (x, y) = (a.x + f * (b.x - a.x), a.y + f * (b.y - a.y));
                let along = travelled + ahead;
                if along <= own_cell {
                    continue;
                }
                if !blocked(x, y) {
                    leaving = false;
                } else if !(leaving && along <= self.start_escape_m) {
                    return Some(((x, y), along));
                }
            }
            travelled += rest;
            if travelled >= budget {
                break;
            }
        }
        None
    }
}

/// True if the sweep, taken at `pose`, sees `(x, y)` and 0.3 m past it
/// free: each beam within a person's width of it reaches further, or has
/// no return. A point behind a corner, beyond the lidar's range, or in a
/// dropout is not seen, and so not seen free.
pub fn seen_clear(scan: &LaserScan, pose: Pose2D, at: (f64, f64)) -> bool {
    seen_clear_by(scan, pose, at, 0.3)
}

/// [`seen_clear`] within `past` metres of the point, and as far past it.
pub fn seen_clear_by(scan: &LaserScan, pose: Pose2D, at: (f64, f64), past: f64) -> bool {
    seen_clear_within(scan, pose, at, past, 0.0)
}

/// [`seen_clear_by`] from an estimate: the beams that may have passed the
/// point are those within two standard deviations of the estimate's
/// heading and position of it as well. From 10 m, a heading 0.02 rad off
/// (a 1.6σ error of MCL's) looks 0.2 m beside the point: past the person
/// who stood there, the short way was seen clear, taken, and driven back
/// to (temporary_blocking office world 2733835166949410537).
pub fn seen_clear_from(
    scan: &LaserScan,
    estimate: &interfaces::tree::PoseEstimate,
    at: (f64, f64),
    past: f64,
) -> bool {
    let c = &estimate.covariance;
    let (var_xy, var_theta) = (c[(0, 0)] + c[(1, 1)], c[(2, 2)]);
    // An estimate that cannot say how sure it is sees nothing clear.
    if !(var_xy >= 0.0 && var_theta >= 0.0) {
        return false;
    }
    let (position, heading) = (var_xy.sqrt(), var_theta.sqrt());
    let (dx, dy) = (at.0 - estimate.pose.x, at.1 - estimate.pose.y);
    let slack = 2.0 * (position + heading * dx.hypot(dy));
    seen_clear_within(scan, estimate.pose, at, past, slack)
}

/// [`seen_clear_by`], the beams within `past` plus `slack` metres of the
/// point (beside it) checked.
fn seen_clear_within(
    scan: &LaserScan,
    pose: Pose2D,
    (x, y): (f64, f64),
    past: f64,
    slack: f64,
) -> bool {
    let past_m = if past.is_finite() { past.max(0.0) } else { 0.3 };
    // An estimate that cannot say where it is sees nothing clear.
    if !(slack.is_finite() && slack >= 0.0) {
        return false;
    }
    if !crate::sweep::well_formed(scan) || scan.angle_increment == 0.0 {
        return false;
    }
    let (lx, ly) = pose.inverse().transform_point(x, y);
    let d = lx.hypot(ly);
    // A point beyond the lidar's reach (or not a point) is not seen.
    if d.is_nan() || d + past_m >= scan.range_max {
        return false;
    }
    let bearing = ly.atan2(lx);
    let beside = past_m + slack;
    let half = (beside / d.max(beside)).atan();
    let mut seen = false;
    for (k, r) in crate::sweep::beams(scan, 1) {
        let off = interfaces::geometry::normalize_angle(scan.bearing(k) - bearing);
        if off.abs() > half {
            continue;
        }
        // A dropout, or a return too close to measure (−∞ included), is
        // not a beam that saw past the point.
        if r.is_nan() || r < scan.range_min || (r.is_finite() && r < d + past_m) {
            return false;
        }
        seen = true;
    }
    seen
}

/// The collision monitor (after Nav2's): follows the command's arc for
/// `collision_horizon_s` and finds the first moment the robot's disc,
/// grown by the safety margin, would touch a lidar return. The speed is
/// scaled by how much of the horizon is free, down to a stop when contact
/// is less than two tenths of it away: the robot slows for a person
/// crossing ahead instead of running into them from the side.
fn collision_scale(
    scan: &LaserScan,
    v: f64,
    w: f64,
    cfg: &AutoMoveConfig,
    pose: Pose2D,
    around: &Surroundings<'_>,
    map: Option<&interfaces::maps::GridMap>,
) -> f64 {
    if v <= 0.0 {
        return 1.0;
    }
    let mut near = Near::around(scan, v * cfg.collision_horizon_s, cfg, pose, around);
    if let Some(map) = map {
        near.add_unmapped(scan, v * cfg.collision_horizon_s, cfg, pose, map);
    }
    if near.returns.is_empty() && near.people.is_empty() {
        return 1.0;
    }
    // A return already within reach (a person who stepped up behind the
    // robot) stops only an arc that comes nearer it: driving off is how
    // the robot gets its room back, and a stop for it would be a livelock.
    let floor = near.floors();
    let slow = near.floors_at(near.reach);
    let mut scale: f64 = 1.0;
    for (i, (x, y), grown) in near.arc(v, w, cfg) {
        let free = (i - 1) as f64 / ARC_STEPS as f64;
        if near.touches((x, y), &floor) {
            return scale.min(if free < 0.2 { 0.0 } else { free });
        }
        // Within the safety margin but clear of contact: slowly (the gap
        // the planner found, between a door jamb and a person).
        if near.touches((x, y), &slow) {
            scale = scale.min(free.max(SLOW_SCALE));
        }
        // Where a person *might* walk only slows the robot: what the Mapper
        // calls dynamic may be a cabinet the map lacks, and stopping for
        // one for good would be a livelock. The lidar stops it.
        if near
            .people
            .iter()
            .any(|p| within(*p, (x, y), grown * grown))
        {
            scale = scale.min(free.max(0.25));
        }
    }
    scale
}

/// How many points of an arc the collision monitor checks.
const ARC_STEPS: usize = 20;

/// The least speed scale for an arc that comes within the safety margin
/// of a return, and no nearer than contact.
const SLOW_SCALE: f64 = 0.3;

/// What the collision monitor knows besides the sweep: the Mapper's
/// people (map frame), and what the local costmap remembers.
struct Surroundings<'a> {
    dynamic: &'a [(f64, f64)],
    local: &'a LocalCostmap,
}

/// What the collision monitor checks an arc against, in the robot frame.
struct Near {
    /// Lidar returns within reach of the arc.
    returns: Vec<(f64, f64)>,
    /// Dynamic obstacles that could walk into reach of it.
    people: Vec<(f64, f64)>,
    /// The robot's radius and safety margin, metres.
    reach: f64,
    /// The robot's radius and the contact margin: nearer is a collision,
    /// metres.
    contact: f64,
}

impl Near {
    fn around(
        scan: &LaserScan,
        travel: f64,
        cfg: &AutoMoveConfig,
        pose: Pose2D,
        around: &Surroundings<'_>,
    ) -> Self {
        let reach = cfg.robot_radius + cfg.safety_margin_m;
        // Dynamic obstacles (people) in the robot frame: they may walk
        // towards the arc at up to `dynamic_speed` while the robot drives it.
        let inv = pose.inverse();
        let people = around
            .dynamic
            .iter()
            .map(|&(x, y)| inv.transform_point(x, y))
            .filter(|&(x, y)| {
                x.hypot(y) <= travel + reach + cfg.dynamic_speed * cfg.collision_horizon_s
            })
            .collect();
        let mut returns: Vec<(f64, f64)> =
            crate::sweep::returns_within(scan, travel + reach).collect();
        // What the local costmap remembers near, and the sweep does not
        // see now: the same surfaces, mostly, which change nothing.
        returns.extend(
            around
                .local
                .returns_near(pose.x, pose.y, travel + reach)
                .map(|(x, y)| inv.transform_point(x, y)),
        );
        Self {
            returns,
            people,
            reach,
            contact: cfg.robot_radius + cfg.contact_margin_m.min(cfg.safety_margin_m),
        }
    }

    /// Adds the lidar returns that no wall of `map` explains (within 0.15
    /// m) to the people who may walk towards the arc.
    fn add_unmapped(
        &mut self,
        scan: &LaserScan,
        travel: f64,
        cfg: &AutoMoveConfig,
        pose: Pose2D,
        map: &interfaces::maps::GridMap,
    ) {
        let range = travel + self.reach + cfg.dynamic_speed * cfg.collision_horizon_s;
        let n = (0.15 / map.resolution).ceil() as i64;
        let wall = |x: f64, y: f64| {
            let Some((c, r)) = map.world_to_cell(x, y) else {
                return true;
            };
            (-n..=n).any(|dr| {
                (-n..=n).any(|dc| {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    cc < 0
                        || rr < 0
                        || map
                            .get((cc as usize, rr as usize))
                            .is_none_or(|v| !(0..=50).contains(&v))
                })
            })
        };
        let (s, c) = pose.theta.sin_cos();
        for (k, r) in crate::sweep::beams(scan, 1) {
            if !(r.is_finite() && r >= scan.range_min && r <= range) {
                continue;
            }
            let b = scan.bearing(k);
            let (lx, ly) = (r * b.cos(), r * b.sin());
            let (wx, wy) = (pose.x + c * lx - s * ly, pose.y + s * lx + c * ly);
            if !wall(wx, wy) {
                self.people.push((lx, ly));
            }
        }
    }

    /// Each return's allowed distance, squared: contact, or where it
    /// already is if that is nearer.
    fn floors(&self) -> Vec<f64> {
        self.floors_at(self.contact)
    }

    /// Each return's allowed distance, squared: `r`, or where it already
    /// is if that is nearer.
    fn floors_at(&self, r: f64) -> Vec<f64> {
        self.returns
            .iter()
            .map(|&(x, y)| {
                let f = x.hypot(y).min(r);
                f * f - 1e-9
            })
            .collect()
    }

    /// True if the robot at `at` is nearer a return than its floor allows.
    fn touches(&self, at: (f64, f64), floors: &[f64]) -> bool {
        self.returns
            .iter()
            .zip(floors)
            .any(|(p, f2)| within(*p, at, *f2))
    }

    /// True if the robot at `at` touches no return (below its floor) and
    /// comes within its reach of no person: a point a slow move may pass.
    fn clear_at(&self, at: (f64, f64), floors: &[f64]) -> bool {
        let people = self.reach * self.reach;
        !self.touches(at, floors) && !self.people.iter().any(|p| within(*p, at, people))
    }

    /// The points of the arc `(v, w)` over the horizon: (step from 1,
    /// point, how far a person could have closed in by then).
    fn arc(
        &self,
        v: f64,
        w: f64,
        cfg: &AutoMoveConfig,
    ) -> impl Iterator<Item = (usize, (f64, f64), f64)> + '_ {
        let (horizon, speed, reach) = (cfg.collision_horizon_s, cfg.dynamic_speed, self.reach);
        (1..=ARC_STEPS).map(move |i| {
            let t = horizon * i as f64 / ARC_STEPS as f64;
            (i, crate::sweep::arc_point(v, w, t), reach + speed * t)
        })
    }
}

fn within((px, py): (f64, f64), (x, y): (f64, f64), r2: f64) -> bool {
    (px - x) * (px - x) + (py - y) * (py - y) < r2
}

/// A slow arc along which no lidar return comes within contact, or, if
/// one already is (the pose error put the robot close to a door jamb),
/// comes any closer; and no person comes within the safety margin: of
/// those, the one that ends nearest `target` (the lookahead point, robot
/// frame), the turn rate nearest `w` breaking ties. None if every one
/// brushes something. The robot then slides past what is beside it, or
/// threads the gap the planner found, rather than standing still in a
/// doorway for good.
fn edge_past(
    scan: &LaserScan,
    v: f64,
    w: f64,
    cfg: &AutoMoveConfig,
    pose: Pose2D,
    around: &Surroundings<'_>,
    target: (f64, f64),
) -> Option<Twist> {
    const TURNS: i32 = 8;
    let slow = v.min(EDGE_SPEED);
    let near = Near::around(scan, slow * cfg.collision_horizon_s, cfg, pose, around);
    let floor = near.floors();
    let clear = |t: &Twist| {
        near.arc(t.linear, t.angular, cfg)
            .all(|(_, at, _)| near.clear_at(at, &floor))
    };
    let score = |t: &Twist| {
        let (x, y) = crate::sweep::arc_point(t.linear, t.angular, cfg.collision_horizon_s);
        (x - target.0).hypot(y - target.1) + 0.01 * (t.angular - w).abs()
    };
    let arc = [slow, 0.5 * slow]
        .into_iter()
        .flat_map(|speed| {
            (-TURNS..=TURNS).map(move |k| Twist {
                linear: speed,
                angular: cfg.max_angular * f64::from(k) / f64::from(TURNS),
            })
        })
        .filter(|t| clear(t))
        .min_by(|a, b| score(a).total_cmp(&score(b)))
        // Only an arc that brings the robot nearer the target by half its
        // length: one that leads away, or curls up on the spot, is no way
        // past.
        .filter(|t| score(t) < target.0.hypot(target.1) - 0.5 * t.linear * cfg.collision_horizon_s);
    // No arc free, but what is close (within the safety margin) is all on
    // one side (the jamb slightly ahead): turning on the spot is safe for a
    // round robot, and away from it the next tick's arcs can move off.
    let close: Vec<f64> = near
        .returns
        .iter()
        .filter(|&&(x, y)| x.hypot(y) < near.reach)
        .map(|&(_, y)| y)
        .collect();
    let side = if close.iter().all(|&y| y < 0.0) {
        1.0
    } else if close.iter().all(|&y| y > 0.0) {
        -1.0
    } else {
        0.0
    };
    arc.or_else(|| {
        (!close.is_empty() && side != 0.0).then_some(Twist {
            linear: 0.0,
            angular: side * 0.5 * cfg.max_angular,
        })
    })
    .or_else(|| free_heading(&near, &floor, slow * cfg.collision_horizon_s, target, cfg))
}

/// A turn on the spot towards a heading whose straight run of `run`
/// metres is free and leads towards `target` (robot frame), the heading
/// nearest it first; none if that is the heading already (within a
/// tenth of a radian) or no free heading leads there.
///
/// What is close on both sides (a doorway a landmark half fills, entered
/// and then given a path back out) leaves no forward arc free and no
/// one side to turn from; a round robot may still turn on the spot, and
/// from a free heading the next ticks' arcs drive it out. Without this
/// the robot stood in the doorway of permanent_blocking office world
/// 9417553957523551156 facing the jamb it had turned to, the free way
/// out 60° to its right.
fn free_heading(
    near: &Near,
    floor: &[f64],
    run: f64,
    target: (f64, f64),
    cfg: &AutoMoveConfig,
) -> Option<Twist> {
    const HEADINGS: i32 = 36;
    const STEPS: i32 = 8;
    let toward = target.1.atan2(target.0);
    let free = |phi: f64| {
        let (s, c) = phi.sin_cos();
        (1..=STEPS).all(|k| {
            let d = run * f64::from(k) / f64::from(STEPS);
            near.clear_at((d * c, d * s), floor)
        })
    };
    // Within 53° of the target (cos > 0.6): the arcs' own test in
    // `edge_past` (nearer the target by half the run) then takes the
    // straight run once the robot faces it.
    let best = (0..HEADINGS)
        .map(|k| {
            normalize_angle(toward + std::f64::consts::TAU * f64::from(k) / f64::from(HEADINGS))
        })
        .filter(|&phi| (phi - toward).cos() > 0.6 && free(phi))
        .min_by(|a, b| (a - toward).cos().total_cmp(&(b - toward).cos()).reverse())?;
    (best.abs() > 0.1).then_some(Twist {
        linear: 0.0,
        angular: best.signum() * 0.5 * cfg.max_angular,
    })
}

/// A recovery behaviour AutoMove carries out on a supervisor's command:
/// Nav2's behaviour server's `Spin` and `BackUp`, driven open loop on the
/// pose estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryBehavior {
    kind: RecoveryKind,
    /// The heading turned through so far, rad; the distance backed, m.
    done: f64,
    last: Option<Pose2D>,
    /// Seconds left before it gives up.
    time_left: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RecoveryKind {
    Spin { angle: f64 },
    BackUp { distance: f64, speed: f64 },
}

/// What a recovery behaviour's step concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoveryStatus {
    /// Still going.
    Running,
    /// It went all the way.
    Succeeded,
    /// It stopped short: something behind the robot, or out of time.
    Failed,
}

/// How fast a spin turns, rad/s (Nav2's default `max_rotational_vel`).
const SPIN_SPEED: f64 = 1.0;

impl RecoveryBehavior {
    /// Turn on the spot by `angle` radians (either sign); a turn that is
    /// not a number turns nothing.
    pub fn spin(angle: f64) -> Self {
        let angle = if angle.is_finite() { angle } else { 0.0 };
        Self {
            kind: RecoveryKind::Spin { angle },
            done: 0.0,
            last: None,
            // Nav2's `time_allowance` is 10 s.
            time_left: 10.0f64.max(angle.abs() / SPIN_SPEED * 2.0),
        }
    }

    /// Back straight up `distance` metres at `speed` m/s.
    pub fn back_up(distance: f64, speed: f64) -> Self {
        let distance = if distance.is_finite() {
            distance.abs()
        } else {
            0.0
        };
        let speed = if speed.is_finite() && speed > 0.0 {
            speed.min(0.5)
        } else {
            0.05
        };
        Self {
            kind: RecoveryKind::BackUp { distance, speed },
            done: 0.0,
            last: None,
            time_left: distance / speed * 2.0 + 5.0,
        }
    }

    /// Its name in events: `spin`, `back_up`.
    pub fn name(&self) -> &'static str {
        match self.kind {
            RecoveryKind::Spin { .. } => "spin",
            RecoveryKind::BackUp { .. } => "back_up",
        }
    }

    /// One step of `dt` seconds from `pose`: the velocity and how it
    /// stands. `clearance` is how close behind the robot a lidar return
    /// stops a back-up, metres.
    pub fn step(
        &mut self,
        pose: Pose2D,
        scan: Option<&LaserScan>,
        dt: f64,
        clearance: f64,
    ) -> (Twist, RecoveryStatus) {
        if let Some(last) = self.last {
            self.done += match self.kind {
                RecoveryKind::Spin { .. } => normalize_angle(pose.theta - last.theta).abs(),
                RecoveryKind::BackUp { .. } => last.distance(&pose),
            };
        }
        self.last = Some(pose);
        self.time_left -= dt.max(0.0);
        let stop = |s| (Twist::default(), s);
        match self.kind {
            RecoveryKind::Spin { angle } => {
                let left = angle.abs() - self.done;
                if left <= 0.02 {
                    return stop(RecoveryStatus::Succeeded);
                }
                if self.time_left <= 0.0 {
                    return stop(RecoveryStatus::Failed);
                }
                let w = (2.0 * left).clamp(0.2, SPIN_SPEED) * angle.signum();
                (
                    Twist {
                        linear: 0.0,
                        angular: w,
                    },
                    RecoveryStatus::Running,
                )
            }
            RecoveryKind::BackUp { distance, speed } => {
                if self.done >= distance - 0.005 {
                    return stop(RecoveryStatus::Succeeded);
                }
                let blocked = match scan {
                    Some(scan) => {
                        !crate::sweep::well_formed(scan)
                            || obstacle_ahead_at(scan, std::f64::consts::PI, clearance, 0.6)
                    }
                    None => true,
                };
                if blocked || self.time_left <= 0.0 {
                    return stop(RecoveryStatus::Failed);
                }
                (
                    Twist {
                        linear: -speed,
                        angular: 0.0,
                    },
                    RecoveryStatus::Running,
                )
            }
        }
    }
}

/// A sweep's fingerprint: its stamp, angles and the beams read from it
/// (FNV-1a), to take each sweep into the local costmap once.
fn fingerprint(scan: &LaserScan) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: u64| {
        h ^= v;
        h = h.wrapping_mul(0x0100_0000_01b3);
    };
    eat(scan.stamp.as_nanos() as u64);
    eat(scan.angle_min.to_bits());
    eat(scan.angle_increment.to_bits());
    eat(scan.ranges.len() as u64);
    for (_, r) in crate::sweep::beams(scan, 1) {
        eat(r.to_bits());
    }
    h
}

/// How fast the robot edges past something beside it, m/s.
const EDGE_SPEED: f64 = 0.15;

/// True if a lidar return lies closer than `distance` within `half_angle`
/// of `bearing` (robot frame).
fn obstacle_ahead_at(scan: &LaserScan, bearing: f64, distance: f64, half_angle: f64) -> bool {
    crate::sweep::beams(scan, 1).any(|(k, r)| {
        r.is_finite()
            && r >= scan.range_min
            && r < distance
            && normalize_angle(scan.bearing(k) - bearing).abs() <= half_angle
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path_planner::{Costmap, PathPlanner, PlannerConfig};
    use interfaces::maps::{GridMap, FREE, OCCUPIED};

    /// An L-shaped corridor world: 12 m × 8 m, walls round a block.
    fn world() -> GridMap {
        let mut g = GridMap::unknown(240, 160, 0.05, Pose2D::default());
        for r in 0..160 {
            for c in 0..240 {
                let edge = r == 0 || c == 0 || r == 159 || c == 239;
                let block = (40..200).contains(&c) && (40..160).contains(&r);
                g.set((c, r), if edge || block { OCCUPIED } else { FREE });
            }
        }
        g
    }

    fn drive(
        grid: &GridMap,
        start: Pose2D,
        goal: Pose2D,
        blocked: Option<(usize, usize)>,
    ) -> (Pose2D, Status, usize) {
        let mut planner = PathPlanner::new(PlannerConfig::default()).expect("valid settings");
        let map = Costmap::build(grid, None, &planner.config().inflation());
        let plan = planner.plan(&map, start, goal).expect("a plan");
        let after = blocked.map(|cell| {
            let mut g = grid.clone();
            for r in cell.1..cell.1 + 20 {
                for c in cell.0..cell.0 + 20 {
                    g.set((c, r), OCCUPIED);
                }
            }
            Costmap::build(&g, None, &planner.config().inflation())
        });
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: goal,
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&plan.path);
        let (mut pose, dt) = (start, 0.05);
        for k in 0..4000 {
            let cm = if k > 40 { after.as_ref() } else { Some(&map) };
            let check = |x: f64, y: f64| {
                cm.and_then(|m| m.world_to_cell(x, y))
                    .is_some_and(|c| !cm.is_some_and(|m| m.traversable(c)))
            };
            let (tw, status) = am.step(pose, None, Some(&check));
            if status != Status::Following {
                return (pose, status, k);
            }
            // A blocked path is reported (the caller replans), and the
            // robot would drive on as far as the lidar lets it.
            if am.path_blocked_ahead().is_some() {
                return (pose, Status::Blocked, k);
            }
            // Unicycle, exact over the tick.
            pose = if tw.angular.abs() < 1e-9 {
                Pose2D::new(
                    pose.x + tw.linear * dt * pose.theta.cos(),
                    pose.y + tw.linear * dt * pose.theta.sin(),
                    pose.theta,
                )
            } else {
                let th = pose.theta + tw.angular * dt;
                Pose2D::new(
                    pose.x + tw.linear / tw.angular * (th.sin() - pose.theta.sin()),
                    pose.y - tw.linear / tw.angular * (th.cos() - pose.theta.cos()),
                    th,
                )
            };
            assert!(
                map.traversable(map.world_to_cell(pose.x, pose.y).unwrap()),
                "drove into an obstacle at {pose:?}"
            );
        }
        (pose, Status::Following, 4000)
    }

    #[test]
    fn it_follows_the_plan_round_a_corner_to_the_goal() {
        let (pose, status, ticks) = drive(
            &world(),
            Pose2D::new(1.0, 1.0, 0.0),
            Pose2D::new(11.0, 7.0, 0.0),
            None,
        );
        assert_eq!(status, Status::GoalReached, "at {pose:?}");
        // 16 m of corridor at up to 0.6 m/s: well under a minute.
        assert!(ticks < 1200, "{ticks} ticks");
    }

    #[test]
    fn a_path_blocked_in_the_costmap_is_reported_for_a_replan() {
        let (_, status, ticks) = drive(
            &world(),
            Pose2D::new(1.0, 1.0, 0.0),
            Pose2D::new(11.0, 1.0, 0.0),
            Some((150, 10)),
        );
        assert_eq!(status, Status::Blocked);
        assert!(ticks > 40);
    }

    #[test]
    fn the_collision_monitor_slows_for_a_person_beside_the_arc() {
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: Pose2D::new(5.0, 0.0, 0.0),
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(5.0, 0.0, 0.0)],
        });
        // Something 0.5 m away at 0.6 rad: outside the stop cone, but the
        // robot driving straight on would brush it within a second.
        let scan = |range: f64| LaserScan {
            stamp: std::time::Duration::ZERO,
            angle_min: 0.6,
            angle_increment: 0.1,
            range_min: 0.05,
            range_max: 8.0,
            ranges: vec![range],
        };
        let (free, _) = am.step(Pose2D::default(), Some(&scan(3.0)), None);
        let (slowed, st) = am.step(Pose2D::default(), Some(&scan(0.5)), None);
        assert_eq!(st, Status::Following);
        assert!(
            slowed.linear > 0.0 && slowed.linear < 0.8 * free.linear,
            "{slowed:?} {free:?}"
        );
        // The same on both sides, closer than the robot is wide: no arc
        // near the path is free.
        let both = LaserScan {
            angle_min: -0.6,
            angle_increment: 1.2,
            ranges: vec![0.28, 0.28],
            ..scan(0.28)
        };
        let (stopped, st) = am.step(Pose2D::default(), Some(&both), None);
        assert_eq!(stopped.linear, 0.0, "{stopped:?}");
        assert_eq!(
            st,
            Status::Blocked,
            "held still: blocked, so that it replans"
        );
    }

    #[test]
    fn the_lidar_stops_it_for_what_the_plan_did_not_know() {
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: Pose2D::new(5.0, 0.0, 0.0),
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(5.0, 0.0, 0.0)],
        });
        // Something across the way 0.3 m ahead: every arc near the path
        // runs into it.
        let scan = LaserScan {
            stamp: std::time::Duration::ZERO,
            angle_min: -0.8,
            angle_increment: 0.1,
            range_min: 0.05,
            range_max: 8.0,
            ranges: vec![0.3; 17],
        };
        assert_eq!(
            am.step(Pose2D::default(), Some(&scan), None).1,
            Status::Blocked
        );
        let clear = LaserScan {
            ranges: vec![2.0; 17],
            ..scan
        };
        let (tw, st) = am.step(Pose2D::default(), Some(&clear), None);
        assert_eq!(st, Status::Following);
        assert!(tw.linear > 0.0);
        assert_eq!(
            am.step(Pose2D::new(4.9, 0.0, 0.0), None, None).1,
            Status::GoalReached
        );
        assert_eq!(
            am.step(Pose2D::new(f64::NAN, 0.0, 0.0), None, None).1,
            Status::Blocked
        );
    }

    #[test]
    fn a_broken_lidar_sweep_stops_the_robot_and_a_huge_one_is_read_in_bounded_time() {
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: Pose2D::new(5.0, 0.0, 0.0),
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(5.0, 0.0, 0.0)],
        });
        let good = LaserScan {
            stamp: std::time::Duration::ZERO,
            angle_min: -0.1,
            angle_increment: 0.1,
            range_min: 0.05,
            range_max: 8.0,
            ranges: vec![f64::INFINITY; 3],
        };
        let (tw, st) = am.step(Pose2D::default(), Some(&good), None);
        assert!(tw.linear > 0.0 && st == Status::Following);
        // NaN angles used to make every return "not ahead", and no beams
        // "nothing there": full speed with the lidar broken.
        for broken in [
            LaserScan {
                angle_increment: f64::NAN,
                ranges: vec![0.2; 3],
                ..good.clone()
            },
            LaserScan {
                ranges: vec![],
                ..good.clone()
            },
            LaserScan {
                range_max: f64::NAN,
                ..good.clone()
            },
            // Blind: a dropout and returns too close to measure.
            LaserScan {
                ranges: vec![f64::NAN, 0.01, 0.0],
                ..good.clone()
            },
        ] {
            let (tw, st) = am.step(Pose2D::default(), Some(&broken), None);
            assert_eq!((tw, st), (Twist::default(), Status::Blocked), "{broken:?}");
        }
        // A wall 0.3 m ahead in a sweep of a million beams still stops it.
        let n = 1_000_000;
        let mut huge = LaserScan {
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / n as f64,
            ranges: vec![f64::INFINITY; n],
            ..good
        };
        for k in n / 2 - 150_000..n / 2 + 150_000 {
            huge.ranges[k] = 0.3;
        }
        let t = std::time::Instant::now();
        let (tw, st) = am.step(Pose2D::default(), Some(&huge), None);
        assert_eq!((tw.linear, st), (0.0, Status::Blocked));
        assert!(t.elapsed() < std::time::Duration::from_millis(100));
    }

    /// A lidar sweep of 360 beams that sees only the given points (in the
    /// robot frame), each as the beam nearest its bearing.
    fn sweep_seeing(points: &[(f64, f64)]) -> LaserScan {
        let n = 360;
        let inc = std::f64::consts::TAU / n as f64;
        let mut ranges = vec![f64::INFINITY; n];
        for &(x, y) in points {
            let k = ((y.atan2(x) + std::f64::consts::PI) / inc).round() as usize % n;
            ranges[k] = ranges[k].min(x.hypot(y));
        }
        LaserScan {
            stamp: std::time::Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: inc,
            range_min: 0.05,
            range_max: 12.0,
            ranges,
        }
    }

    #[test]
    fn a_door_jamb_beside_the_robot_is_edged_past_not_waited_at_for_ever() {
        // The path runs straight through a doorway, but the pose error has
        // the robot 0.2 m right of it: the right jamb's corner is 0.29 m
        // off, within the safety margin of the straight arc but clear of
        // contact. It drives past, slowly.
        let mut am = straight(5.0);
        let jamb: Vec<(f64, f64)> = (0..10).map(|i| (0.11 + 0.02 * i as f64, -0.29)).collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&jamb)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.linear > 0.0, "{tw:?}");
        let (free, _) = am.step(Pose2D::default(), Some(&sweep_seeing(&[])), None);
        assert!(tw.linear < free.linear, "slowed: {tw:?} {free:?}");
        // A jamb it would touch on the straight arc: it turns away from it.
        let touching: Vec<(f64, f64)> = (0..10).map(|i| (0.11 + 0.02 * i as f64, -0.24)).collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&touching)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.angular > 0.0, "turns away from the jamb: {tw:?}");
        // Already inside the reach of a return right beside it, or of a
        // person who stepped up behind it, the robot drives on: its arc
        // leaves them, and a stop for them would be for good.
        let beside = [(0.0, -0.28), (-0.03, -0.28), (-0.06, -0.28)];
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&beside)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.linear > 0.0, "{tw:?}");
        let behind: Vec<(f64, f64)> = (0..8)
            .map(|i| {
                let a = 2.3 + 0.1 * i as f64;
                (0.27 * a.cos(), 0.27 * a.sin())
            })
            .collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&behind)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.linear > EDGE_SPEED, "at its pace, not edging: {tw:?}");
        // With it within contact a little ahead too, the robot turns away
        // from it.
        let ahead = [(0.05, -0.25), (0.0, -0.25)];
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&ahead)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.angular > 0.0, "{tw:?}");
        // Between two jambs 0.58 m apart it fits, and drives on, slowly;
        // between two 0.48 m apart it does not, and stays blocked.
        let walls: Vec<(f64, f64)> = jamb.iter().flat_map(|&(x, y)| [(x, y), (x, -y)]).collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&walls)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.linear > 0.0 && tw.linear < free.linear, "{tw:?}");
        let narrow: Vec<(f64, f64)> = touching
            .iter()
            .flat_map(|&(x, y)| [(x, y), (x, -y)])
            .collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&narrow)), None);
        assert_eq!((tw, st), (Twist::default(), Status::Blocked));
    }

    #[test]
    fn a_robot_facing_a_wall_it_cannot_edge_along_turns_to_the_free_way_out() {
        // The path leads off 45° to the left; a wall crosses the robot's
        // front 0.28 m ahead, inside the safety margin of every forward
        // arc and close on both sides, so no arc is free and there is no
        // one side to turn from. Along the wall (north) the way is free
        // and leads towards the path: the robot turns to it on the spot,
        // and once facing it drives on.
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: Pose2D::new(3.0, 3.0, 0.0),
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(3.0, 3.0, 0.0)],
        });
        let wall: Vec<(f64, f64)> = (0..41).map(|i| (0.28, -0.4 + 0.02 * i as f64)).collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&wall)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(
            tw.linear == 0.0 && tw.angular > 0.0,
            "a left turn on the spot: {tw:?}"
        );
        // Facing north, the wall is on the right, level with the robot.
        let north = Pose2D::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let beside: Vec<(f64, f64)> = wall.iter().map(|&(x, y)| (y, -x)).collect();
        let (tw, st) = am.step(north, Some(&sweep_seeing(&beside)), None);
        assert_eq!(st, Status::Following, "{tw:?}");
        assert!(tw.linear > 0.0, "driving out along the wall: {tw:?}");
        // With the way along the wall closed too, it stays blocked: no
        // turn towards a heading that is not free.
        let boxed: Vec<(f64, f64)> = wall
            .iter()
            .copied()
            .chain((0..15).map(|i| (0.28 - 0.02 * i as f64, 0.27)))
            .collect();
        let (tw, st) = am.step(Pose2D::default(), Some(&sweep_seeing(&boxed)), None);
        assert_eq!((tw, st), (Twist::default(), Status::Blocked));
    }

    #[test]
    fn a_point_is_seen_clear_only_with_every_beam_near_it_reaching_past_it() {
        let pose = Pose2D::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        // 2 m ahead of the robot, which faces +y.
        let spot = (1.0, 3.0);
        let free = sweep_seeing(&[]);
        assert!(seen_clear(&free, pose, spot));
        // Someone standing there, or a wall before it.
        assert!(!seen_clear(&sweep_seeing(&[(1.9, 0.0)]), pose, spot));
        assert!(!seen_clear(&sweep_seeing(&[(1.0, 0.05)]), pose, spot));
        // Beyond them, and off to the side: clear.
        assert!(seen_clear(
            &sweep_seeing(&[(2.6, 0.0), (1.0, 1.0)]),
            pose,
            spot
        ));
        // A dropout, or beyond the lidar's range: not seen.
        let mut dropout = free.clone();
        let k = ((0.0f64 + std::f64::consts::PI) / dropout.angle_increment).round() as usize;
        dropout.ranges[k] = f64::NAN;
        assert!(!seen_clear(&dropout, pose, spot));
        let blind = LaserScan {
            ranges: vec![f64::NEG_INFINITY; free.ranges.len()],
            ..free.clone()
        };
        assert!(!seen_clear(&blind, pose, spot));
        let short = LaserScan {
            range_max: 2.0,
            ..free.clone()
        };
        assert!(!seen_clear(&short, pose, spot));
    }

    #[test]
    fn a_point_seen_from_afar_is_clear_only_if_the_heading_error_hides_nothing_there() {
        // Someone 10 m ahead, just left of where the way was found blocked.
        let person: Vec<(f64, f64)> = (0..6).map(|i| (10.0, 0.1 + 0.1 * f64::from(i))).collect();
        let sweep = sweep_seeing(&person);
        let spot = (10.0, -0.1);
        assert!(
            !seen_clear(&sweep, Pose2D::default(), spot),
            "from the true pose they are seen"
        );
        // The estimate faces 0.02 rad further left (1.7 of its sigmas).
        let off = Pose2D::new(0.0, 0.0, 0.02);
        assert!(
            seen_clear(&sweep, off, spot),
            "taken at its word, the estimate looks past them"
        );
        let estimate = interfaces::tree::PoseEstimate {
            stamp: std::time::Duration::ZERO,
            pose: off,
            covariance: nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
                1e-4,
                1e-4,
                0.012f64.powi(2),
            )),
        };
        assert!(!seen_clear_from(&sweep, &estimate, spot, 0.3));
        // Near, the same error hides nothing: what is free is seen free.
        assert!(seen_clear_from(&sweep, &estimate, (2.0, -0.1), 0.3));
        // An estimate that does not know where it is sees nothing clear.
        let lost = interfaces::tree::PoseEstimate {
            covariance: nalgebra::Matrix3::from_diagonal_element(f64::NAN),
            ..estimate
        };
        assert!(!seen_clear_from(&sweep, &lost, (2.0, -0.1), 0.3));
    }

    fn straight(to: f64) -> AutoMove {
        let mut am = AutoMove::new(
            NavGoal {
                id: 1,
                pose: Pose2D::new(to, 0.0, 0.0),
                tolerance: 0.2,
            },
            AutoMoveConfig::default(),
        )
        .expect("valid settings");
        am.set_path(&Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(to, 0.0, 0.0)],
        });
        am
    }

    #[test]
    fn a_path_segment_of_megametres_is_checked_only_check_ahead_m_ahead_of_the_robot() {
        // One segment of 5000 km, as a map of megametre cells plans.
        let mut am = straight(5e6);
        let calls = std::cell::Cell::new(0usize);
        let count = |_: f64, _: f64| {
            calls.set(calls.get() + 1);
            false
        };
        let (_, st) = am.step(Pose2D::default(), None, Some(&count));
        assert_eq!(st, Status::Following);
        // check_ahead_m in 2.5 cm steps; 2·10⁸ checks (0.4 s a tick) before.
        let most = (am.config.check_ahead_m / CHECK_STEP_M) as usize + 2;
        assert!(calls.get() <= most, "{} checks", calls.get());
        // Far along the segment the checks still start at the robot.
        let far = Pose2D::new(2e6, 0.0, 0.0);
        let ahead = |x: f64, _: f64| x > 2e6 + 2.0 && x < 2e6 + 2.5;
        assert_eq!(am.step(far, None, Some(&ahead)).1, Status::Following);
        let at = am.path_blocked_ahead().expect("reported blocked");
        assert!(at.0 > 2e6 + 2.0 && at.0 < 2e6 + 2.5, "{at:?}");
    }

    #[test]
    fn an_obstacle_behind_the_robot_on_its_segment_does_not_stop_it() {
        let mut am = straight(10.0);
        // A person crossing the path 1 m behind the robot.
        let behind = |x: f64, _: f64| (x - 3.0).abs() < 0.2;
        am.step(Pose2D::new(2.0, 0.0, 0.0), None, Some(&behind));
        let (tw, st) = am.step(Pose2D::new(4.0, 0.0, 0.0), None, Some(&behind));
        assert_eq!(st, Status::Following);
        assert!(tw.linear > 0.0);
        assert_eq!(am.path_blocked_ahead(), None);
    }

    #[test]
    fn a_blocked_cell_the_path_clips_beside_the_robot_is_the_planners_rounding_not_a_blocked_path()
    {
        // The path starts at the robot's own pose, and its first stretch
        // to the next cell's centre clips a cell the check calls blocked
        // 4 cm ahead: the planner planned from the robot's cell, round it.
        let mut am = straight(10.0);
        am.set_map(std::sync::Arc::new(world()));
        let clipped = |x: f64, _: f64| (0.03..0.06).contains(&x);
        am.step(Pose2D::new(0.0, 0.0, 0.0), None, Some(&clipped));
        assert_eq!(am.path_blocked_ahead(), None);
        // The same cell a little further on is a blocked path.
        let ahead = |x: f64, _: f64| (0.2..0.25).contains(&x);
        am.step(Pose2D::new(0.0, 0.0, 0.0), None, Some(&ahead));
        assert!(am.path_blocked_ahead().is_some());
    }

    #[test]
    fn a_path_with_a_point_that_is_not_finite_is_not_followed() {
        let mut am = straight(5.0);
        am.set_path(&Path {
            poses: vec![
                Pose2D::new(0.0, 0.0, 0.0),
                Pose2D::new(5.0, f64::INFINITY, 0.0),
            ],
        });
        // An infinite segment was sampled usize::MAX times: a hang.
        let never = |_: f64, _: f64| false;
        let (tw, st) = am.step(Pose2D::default(), None, Some(&never));
        assert_eq!((tw, st), (Twist::default(), Status::NoPath));
    }
    #[test]
    fn a_spin_turns_through_its_angle_and_then_succeeds() {
        let mut b = RecoveryBehavior::spin(1.57);
        let mut pose = Pose2D::new(1.0, 1.0, 3.0);
        let mut turned = 0.0;
        for _ in 0..400 {
            let (tw, s) = b.step(pose, None, 0.05, 0.4);
            if s == RecoveryStatus::Succeeded {
                assert!((turned - 1.57f64).abs() < 0.06, "turned {turned}");
                return;
            }
            assert_eq!(s, RecoveryStatus::Running);
            assert_eq!(tw.linear, 0.0);
            turned += tw.angular * 0.05;
            pose.theta = normalize_angle(pose.theta + tw.angular * 0.05);
        }
        panic!("the spin never ended");
    }

    #[test]
    fn a_back_up_stops_short_for_a_wall_behind_the_robot() {
        let clear = sweep_seeing(&[(3.0, 0.0)]);
        let mut b = RecoveryBehavior::back_up(0.3, 0.05);
        let (tw, s) = b.step(Pose2D::new(0.0, 0.0, 0.0), Some(&clear), 0.05, 0.4);
        assert_eq!(s, RecoveryStatus::Running);
        assert!(tw.linear < 0.0);
        let wall_behind = sweep_seeing(&[(-0.35, 0.0)]);
        let (tw, s) = b.step(Pose2D::new(-0.01, 0.0, 0.0), Some(&wall_behind), 0.05, 0.4);
        assert_eq!(s, RecoveryStatus::Failed);
        assert_eq!(tw.linear, 0.0);
        // All the way back with nothing behind: done.
        let mut b = RecoveryBehavior::back_up(0.3, 0.05);
        b.step(Pose2D::new(0.0, 0.0, 0.0), Some(&clear), 0.05, 0.4);
        let (_, s) = b.step(Pose2D::new(-0.3, 0.0, 0.0), Some(&clear), 0.05, 0.4);
        assert_eq!(s, RecoveryStatus::Succeeded);
    }
    #[test]
    fn a_lidar_return_off_the_map_walls_slows_the_robot_as_a_walker_would() {
        // Someone 0.8 m away at 0.9 rad, walking in: the lidar stop does not
        // reach them, and the Mapper has not marked them yet. With the map,
        // the monitor sees a return no wall explains and slows down; a wall
        // there is left alone.
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let path = Path {
            poses: vec![Pose2D::new(0.0, 0.0, 0.0), Pose2D::new(5.0, 0.0, 0.0)],
        };
        let scan = LaserScan {
            stamp: std::time::Duration::ZERO,
            angle_min: 0.9,
            angle_increment: 0.1,
            range_min: 0.05,
            range_max: 8.0,
            ranges: vec![0.8],
        };
        let mut open = GridMap::unknown(200, 200, 0.05, Pose2D::new(-5.0, -5.0, 0.0));
        open.cells.iter_mut().for_each(|c| *c = FREE);
        let mut walled = open.clone();
        let (wx, wy) = (0.8 * 0.9f64.cos(), 0.8 * 0.9f64.sin());
        let cell = walled.world_to_cell(wx, wy).expect("on the map");
        walled.set(cell, OCCUPIED);
        let speed = |map: Option<GridMap>| {
            let mut am =
                AutoMove::new(goal.clone(), AutoMoveConfig::default()).expect("valid settings");
            am.set_path(&path);
            if let Some(m) = map {
                am.set_map(std::sync::Arc::new(m));
            }
            am.step(Pose2D::default(), Some(&scan), None).0.linear
        };
        let (blind, walker, wall) = (speed(None), speed(Some(open)), speed(Some(walled)));
        assert!(blind > 0.0);
        assert!(walker < 0.8 * blind, "{walker} against {blind}");
        assert_eq!(wall, blind, "a mapped wall does not slow it");
    }
}
