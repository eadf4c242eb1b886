//! ContourTracking: moves to the goal *without* a path planner, along walls
//! and obstacle contours, with Bug2 (Lumelsky & Stepanov, 1987) on the
//! current lidar sweep and the pose estimate alone.
//!
//! No map is consulted, so a map that is wrong (a person the planner cannot
//! get past, a door it believes closed) cannot stop it: if the goal can be
//! reached in the real world, Bug2 reaches it.
//!
//! - **Motion to goal**: turn towards the goal and drive along the *m-line*
//!   (the segment from where the task started to the goal).
//! - **Hit point**: something closer than `hit_distance_m` ahead; remember
//!   the point and its distance to the goal, and follow the contour. The
//!   side is chosen once per task, as Bug2 requires: by default the side
//!   whose free direction leads nearer the goal, or by config always a
//!   left (or right) turn.
//! - **Contour following**: keep the nearest obstacle on that side at
//!   `follow_distance_m` and perpendicular to the heading (a proportional
//!   law on distance and bearing), centring in gaps narrower than twice
//!   that, turning on the spot when something is ahead.
//! - **Leave point**: the robot crosses the m-line nearer the goal than the
//!   hit point (by `leave_margin_m`) with the way to the goal free: back to
//!   motion to goal.
//! - **Unreachable**: back at the hit point after going round (at least
//!   `min_loop_m` of contour since it), or more than `max_follow_m` of
//!   contour in one task: the robot has circled the obstacle, and the goal
//!   is reported unreachable instead of circling for ever. So is a robot
//!   boxed in: one that turns more than [`BOXED_IN_TURN`] on the contour
//!   without getting `follow_distance_m` further (everything within reach
//!   all round), which would otherwise spin on the spot for ever.

use interfaces::geometry::{normalize_angle, Pose2D, Twist};
use interfaces::messages::{LaserScan, NavGoal};
use serde::Deserialize;

use crate::config::{above_zero, Invalid};
use crate::goal_checker::AtGoal;

/// ContourTracking's implementations, chosen in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContourKind {
    /// Bug2.
    #[default]
    Bug2,
}

/// Which way to turn at a hit point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Always left, keeping the contour on the right: classic Bug2, whose
    /// way round does not depend on how a hit point happens to look.
    Left,
    /// Always right.
    Right,
    /// The side whose free tangent ends nearer the goal, judged once per
    /// task from the sweep at the first hit point: shorter when the first
    /// obstacle is all there is, misled when the nearest thing is a wall
    /// beside the one in the way.
    #[default]
    Auto,
}

/// Tuning: the `[mobile.contour_tracking]` table.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContourConfig {
    /// The algorithm.
    pub kind: ContourKind,
    /// Which way to turn at a hit point.
    pub turn: Turn,
    /// Top speed, m/s.
    pub max_linear: f64,
    /// Top turn rate, rad/s.
    pub max_angular: f64,
    /// An obstacle this close ahead (centre to surface) is a hit point,
    /// metres.
    pub hit_distance_m: f64,
    /// Distance kept from the contour (centre to surface), metres.
    pub follow_distance_m: f64,
    /// Half the angle counted as "ahead", rad.
    pub front_half_angle: f64,
    /// A leave point must be this much nearer the goal than the hit point.
    pub leave_margin_m: f64,
    /// Back within this of the hit point counts as round the obstacle.
    pub loop_radius_m: f64,
    /// ... once at least this much contour has been followed since it.
    pub min_loop_m: f64,
    /// The most contour one task may follow before giving up, metres.
    pub max_follow_m: f64,
    /// The robot's radius, for the guard on every command, metres.
    pub robot_radius: f64,
    /// No command brings the robot's disc nearer than this to a lidar
    /// return (unless it is moving away), metres: a person stepping up
    /// beside a robot that follows a wall is not run into.
    pub guard_margin_m: f64,
}

impl Default for ContourConfig {
    fn default() -> Self {
        Self {
            kind: ContourKind::Bug2,
            turn: Turn::Auto,
            max_linear: 0.4,
            max_angular: 1.2,
            hit_distance_m: 0.55,
            follow_distance_m: 0.42,
            front_half_angle: 0.45,
            leave_margin_m: 0.3,
            loop_radius_m: 0.45,
            min_loop_m: 3.0,
            max_follow_m: 400.0,
            robot_radius: 0.25,
            guard_margin_m: 0.04,
        }
    }
}

impl ContourConfig {
    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        use std::f64::consts::PI;
        above_zero("max_linear", self.max_linear, 10.0)?;
        above_zero("max_angular", self.max_angular, 20.0)?;
        above_zero("hit_distance_m", self.hit_distance_m, 100.0)?;
        above_zero("follow_distance_m", self.follow_distance_m, 100.0)?;
        above_zero("front_half_angle", self.front_half_angle, PI)?;
        above_zero("leave_margin_m", self.leave_margin_m, 100.0)?;
        above_zero("loop_radius_m", self.loop_radius_m, 100.0)?;
        above_zero("min_loop_m", self.min_loop_m, 1e6)?;
        above_zero("max_follow_m", self.max_follow_m, 1e6)?;
        above_zero("robot_radius", self.robot_radius, 100.0)?;
        above_zero("guard_margin_m", self.guard_margin_m, 100.0)?;
        if self.robot_radius + self.guard_margin_m >= self.follow_distance_m {
            return Err(Invalid::new(
                "guard_margin_m",
                format!(
                    "with `robot_radius` ({} + {}) must stay below `follow_distance_m` ({}): \
                     the guard would stop the robot at every wall it follows",
                    self.robot_radius, self.guard_margin_m, self.follow_distance_m
                ),
            ));
        }
        if self.follow_distance_m > self.hit_distance_m {
            return Err(Invalid::new(
                "follow_distance_m",
                format!(
                    "({}) must not exceed `hit_distance_m` ({})",
                    self.follow_distance_m, self.hit_distance_m
                ),
            ));
        }
        Ok(())
    }
}

/// What the tick concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Heading for the goal along the m-line.
    MotionToGoal,
    /// Following a contour.
    Following,
    /// Within the goal's tolerance; stopped.
    GoalReached,
    /// Gone all the way round without a leave point: the goal cannot be
    /// reached. Stopped.
    Unreachable,
}

/// Which hand the contour is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Right,
    Left,
}

impl Side {
    /// +1 with the contour on the right (turning left keeps clear).
    fn sign(self) -> f64 {
        match self {
            Side::Right => 1.0,
            Side::Left => -1.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    x: f64,
    y: f64,
    to_goal: f64,
    /// Contour followed since this hit, metres.
    followed: f64,
}

/// How far a robot following a contour may turn while it moves less than
/// `follow_distance_m` before it is boxed in, rad: a full turn and a
/// quarter, more than any corner or dead end asks.
pub const BOXED_IN_TURN: f64 = 2.5 * std::f64::consts::PI;

/// How far ahead the guard follows a command, seconds.
const GUARD_HORIZON_S: f64 = 0.5;

/// How many points of that arc it checks.
const GUARD_STEPS: usize = 10;

/// The Bug2 controller for one goal.
#[derive(Debug, Clone)]
pub struct ContourTracking {
    config: ContourConfig,
    goal: NavGoal,
    /// Where the m-line starts (the first pose seen, if not given).
    start: Option<(f64, f64)>,
    /// Turning and travel on the contour since the robot last got
    /// `follow_distance_m` anywhere.
    spin: (f64, f64),
    side: Option<Side>,
    hit: Option<Hit>,
    last: Option<Pose2D>,
    /// Contour followed in this task, metres.
    followed_total: f64,
    done: Option<Status>,
    at_goal: crate::goal_checker::GoalChecker,
}

impl ContourTracking {
    /// A controller taking the robot from `start` to `goal`. A start that
    /// is not finite is taken as unknown ([`ContourTracking::from_first_pose`]).
    pub fn new(goal: NavGoal, start: Pose2D, config: ContourConfig) -> Result<Self, Invalid> {
        let known = start.x.is_finite() && start.y.is_finite();
        Ok(Self {
            start: known.then_some((start.x, start.y)),
            ..Self::from_first_pose(goal, config)?
        })
    }

    /// A controller whose m-line starts where the robot is at its first
    /// step: for a goal given before any pose estimate (an m-line from the
    /// goal to itself would have every step "cross" it).
    ///
    /// A config out of its range (built in code: a config file's is
    /// checked as it is read) is refused, naming the key, rather than
    /// panicking at the first step's arithmetic.
    pub fn from_first_pose(goal: NavGoal, config: ContourConfig) -> Result<Self, Invalid> {
        config.check()?;
        Ok(Self {
            config,
            goal,
            start: None,
            spin: (0.0, 0.0),
            side: None,
            hit: None,
            last: None,
            followed_total: 0.0,
            done: None,
            at_goal: crate::goal_checker::GoalChecker::default(),
        })
    }

    /// Goes on after a pause: the next step does not take the motion since
    /// the last one (made, or not, while paused) as followed contour or as
    /// a crossing of the m-line.
    pub fn resume(&mut self) {
        self.last = None;
    }

    /// The goal.
    pub fn goal(&self) -> &NavGoal {
        &self.goal
    }

    /// True while following a contour.
    pub fn following(&self) -> bool {
        self.hit.is_some()
    }

    /// One control tick from the pose estimate and the latest sweep.
    pub fn step(&mut self, pose: Pose2D, scan: &LaserScan) -> (Twist, Status) {
        let (twist, status) = self.bug2(pose, scan);
        let guarded = self.guarded(scan, twist);
        if guarded != twist && status == Status::MotionToGoal {
            // Heading for the goal, the guard stopped it for something
            // beside the way (a post's corner, a door jamb): that is an
            // obstacle met, and its contour is followed. Turning on the
            // spot while Bug2 turned back to the goal stood the robot
            // there for good.
            let (twist, status) = self.meet(pose, scan);
            return (self.guarded(scan, twist), status);
        }
        (guarded, status)
    }

    /// The guard every command passes: a Bug2 step looks only ahead and at
    /// the contour, so a person who steps up beside the robot (people stop
    /// for a robot, not the other way round) would be driven into. No
    /// forward motion that brings the disc within `guard_margin_m` of a
    /// return it is not already moving away from, over the next
    /// [`GUARD_HORIZON_S`]; the robot turns on the spot instead (safe for
    /// a round robot), away from what is in the way when Bug2 asked for
    /// no turn, so that the next steps can move off.
    fn guarded(&self, scan: &LaserScan, twist: Twist) -> Twist {
        if twist.linear <= 0.0 {
            return twist;
        }
        let cfg = &self.config;
        let reach = cfg.robot_radius + cfg.guard_margin_m;
        let travel = twist.linear * GUARD_HORIZON_S;
        let returns: Vec<(f64, f64)> = crate::sweep::returns_within(scan, travel + reach).collect();
        let (v, w) = (twist.linear, twist.angular);
        let blocking = (1..=GUARD_STEPS).find_map(|i| {
            let t = GUARD_HORIZON_S * i as f64 / GUARD_STEPS as f64;
            let (px, py) = crate::sweep::arc_point(v, w, t);
            returns.iter().copied().find(|&(x, y)| {
                let d = (x - px).hypot(y - py);
                d < reach && d < x.hypot(y)
            })
        });
        let Some((_, y)) = blocking else {
            return twist;
        };
        let angular = if w.abs() >= 0.3 {
            w
        } else {
            -y.signum() * 0.5 * cfg.max_angular
        };
        Twist {
            linear: 0.0,
            angular,
        }
    }

    fn bug2(&mut self, pose: Pose2D, scan: &LaserScan) -> (Twist, Status) {
        let stop = Twist::default();
        if let Some(done) = self.done {
            return (stop, done);
        }
        // Bug2 sees only through the lidar: with no pose, a sweep whose
        // beams cannot be placed (no beams, NaN angles), or one that sees
        // nothing (only dropouts and returns too close to measure: a covered
        // lidar, a robot inside an obstacle), it stands still.
        let sees = pose.x.is_finite()
            && pose.y.is_finite()
            && pose.theta.is_finite()
            && crate::sweep::well_formed(scan)
            && !crate::sweep::blind(scan);
        if !sees {
            return (stop, self.status());
        }
        if self.start.is_none() {
            self.start = Some((pose.x, pose.y));
        }
        let (gx, gy) = (self.goal.pose.x, self.goal.pose.y);
        let to_goal = (gx - pose.x).hypot(gy - pose.y);
        match self
            .at_goal
            .check(&self.goal, pose, self.config.max_angular)
        {
            AtGoal::Reached => {
                self.done = Some(Status::GoalReached);
                return (stop, Status::GoalReached);
            }
            AtGoal::Turn(turn) => return (turn, Status::MotionToGoal),
            AtGoal::No => {}
        }
        let previous = self.last.replace(pose);
        let goal_bearing = normalize_angle((gy - pose.y).atan2(gx - pose.x) - pose.theta);
        let cfg = self.config;
        if let Some(mut hit) = self.hit {
            if let Some(prev) = previous {
                let moved = prev.distance(&pose);
                hit.followed += moved;
                self.followed_total += moved;
                self.spin.0 += normalize_angle(pose.theta - prev.theta).abs();
                self.spin.1 += moved;
                if self.spin.1 > cfg.follow_distance_m {
                    self.spin = (0.0, 0.0);
                }
            }
            let back = (pose.x - hit.x).hypot(pose.y - hit.y) < cfg.loop_radius_m;
            let boxed_in = self.spin.0 > BOXED_IN_TURN;
            if (back && hit.followed > cfg.min_loop_m)
                || self.followed_total > cfg.max_follow_m
                || boxed_in
            {
                self.done = Some(Status::Unreachable);
                return (stop, Status::Unreachable);
            }
            let crossed = previous.is_some_and(|p| self.crosses_m_line(p, pose));
            let clear = min_range(scan, goal_bearing, cfg.front_half_angle)
                > cfg.hit_distance_m + cfg.leave_margin_m;
            if crossed && to_goal < hit.to_goal - cfg.leave_margin_m && clear {
                self.hit = None;
                self.spin = (0.0, 0.0);
            } else {
                self.hit = Some(hit);
                return (self.follow(scan), Status::Following);
            }
        }
        let ahead = min_range(scan, 0.0, cfg.front_half_angle);
        let toward = min_range(scan, goal_bearing, cfg.front_half_angle);
        if toward < cfg.hit_distance_m || (goal_bearing.abs() < 0.3 && ahead < cfg.hit_distance_m) {
            return self.meet(pose, scan);
        }
        // Turn towards the goal, then drive; slow near it.
        let w = (2.0 * goal_bearing).clamp(-cfg.max_angular, cfg.max_angular);
        let v = if goal_bearing.abs() > 0.6 {
            0.0
        } else {
            let room = ((ahead - cfg.hit_distance_m) / 0.5).clamp(0.3, 1.0);
            cfg.max_linear * room * (to_goal / 0.6).clamp(0.3, 1.0)
        };
        (
            Twist {
                linear: v,
                angular: w,
            },
            Status::MotionToGoal,
        )
    }

    /// A hit point here: the side is chosen (once per task), and the
    /// contour followed from this step.
    fn meet(&mut self, pose: Pose2D, scan: &LaserScan) -> (Twist, Status) {
        let (gx, gy) = (self.goal.pose.x, self.goal.pose.y);
        if self.side.is_none() {
            self.side = Some(match self.config.turn {
                Turn::Left => Side::Right,
                Turn::Right => Side::Left,
                Turn::Auto => choose_side(scan, pose, (gx, gy)),
            });
        }
        self.hit = Some(Hit {
            x: pose.x,
            y: pose.y,
            to_goal: (gx - pose.x).hypot(gy - pose.y),
            followed: 0.0,
        });
        (self.follow(scan), Status::Following)
    }

    fn status(&self) -> Status {
        if self.hit.is_some() {
            Status::Following
        } else {
            Status::MotionToGoal
        }
    }

    /// True if the step from `a` to `b` crosses the m-line.
    fn crosses_m_line(&self, a: Pose2D, b: Pose2D) -> bool {
        let Some((sx, sy)) = self.start else {
            return false;
        };
        let (gx, gy) = (self.goal.pose.x, self.goal.pose.y);
        let side = |p: Pose2D| (gx - sx) * (p.y - sy) - (gy - sy) * (p.x - sx);
        let (da, db) = (side(a), side(b));
        let len = (gx - sx).hypot(gy - sy).max(1e-9);
        // On the line within 2 cm also counts: the step may end on it.
        da * db <= 0.0 || db.abs() / len < 0.02
    }

    /// The contour-following law.
    fn follow(&self, scan: &LaserScan) -> Twist {
        let cfg = &self.config;
        let s = self.side.unwrap_or(Side::Right).sign();
        let front = min_range(scan, 0.0, cfg.front_half_angle);
        if front < cfg.follow_distance_m {
            // Something ahead: turn away from the contour's side on the spot.
            return Twist {
                linear: 0.0,
                angular: s * cfg.max_angular,
            };
        }
        // Nearest point on the contour's side, from just ahead to behind.
        let desired = -s * std::f64::consts::FRAC_PI_2;
        let (near, bearing) = nearest_in(scan, desired, 1.35);
        let (other, _) = nearest_in(scan, -desired, 1.2);
        let d = cfg.follow_distance_m;
        let mut w = if near.is_finite() {
            // Squeezed between two contours: keep to the middle.
            let dist_err = if other < d {
                0.5 * (other - near)
            } else {
                d - near
            };
            1.5 * normalize_angle(bearing - desired) + s * 3.0 * dist_err
        } else {
            // Lost the contour (round an outside corner): arc towards it.
            -s * cfg.max_linear / d
        };
        w = w.clamp(-cfg.max_angular, cfg.max_angular);
        let room = ((front - cfg.follow_distance_m) / 0.4).clamp(0.25, 1.0);
        let v = cfg.max_linear * room * (1.0 - 0.6 * w.abs() / cfg.max_angular);
        Twist {
            linear: v,
            angular: w,
        }
    }
}

/// The shortest valid return within `half` of `bearing` (robot frame).
fn min_range(scan: &LaserScan, bearing: f64, half: f64) -> f64 {
    nearest_in(scan, bearing, half).0
}

/// The shortest valid return within `half` of `bearing`, and its bearing.
fn nearest_in(scan: &LaserScan, bearing: f64, half: f64) -> (f64, f64) {
    let mut best = (f64::INFINITY, bearing);
    for (k, r) in crate::sweep::beams(scan, 1) {
        if !(r.is_finite() && r >= scan.range_min && r < scan.range_max) {
            continue;
        }
        let b = normalize_angle(scan.bearing(k));
        if normalize_angle(b - bearing).abs() <= half && r < best.0 {
            best = (r, b);
        }
    }
    best
}

/// The side whose way along the obstacle leads nearer the goal: look along
/// each tangent direction (±90° from the nearest point ahead) as far as the
/// lidar sees free, and compare how near the goal each end is.
fn choose_side(scan: &LaserScan, pose: Pose2D, goal: (f64, f64)) -> Side {
    let (_, b) = nearest_in(scan, 0.0, std::f64::consts::FRAC_PI_2);
    let end = |turn: f64| {
        let dir = normalize_angle(b + turn);
        let free = min_range(scan, dir, 0.15).min(scan.range_max).min(5.0);
        let a = pose.theta + dir;
        let (x, y) = (pose.x + free * a.cos(), pose.y + free * a.sin());
        (goal.0 - x).hypot(goal.1 - y)
    };
    // Turning left (+90°) keeps the contour on the right.
    if end(std::f64::consts::FRAC_PI_2) <= end(-std::f64::consts::FRAC_PI_2) {
        Side::Right
    } else {
        Side::Left
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::maps::{GridMap, FREE, OCCUPIED};
    use std::time::Duration;

    /// A grid of `w × h` metres at 5 cm, walled round, with `blocks`
    /// (x0, y0, x1, y1) filled.
    fn world(w: f64, h: f64, blocks: &[(f64, f64, f64, f64)]) -> GridMap {
        let (cw, ch) = ((w / 0.05) as usize, (h / 0.05) as usize);
        let mut g = GridMap::unknown(cw, ch, 0.05, Pose2D::default());
        for r in 0..ch {
            for c in 0..cw {
                let (x, y) = ((c as f64 + 0.5) * 0.05, (r as f64 + 0.5) * 0.05);
                let edge = r == 0 || c == 0 || r == ch - 1 || c == cw - 1;
                let block = blocks
                    .iter()
                    .any(|&(x0, y0, x1, y1)| x >= x0 && x <= x1 && y >= y0 && y <= y1);
                g.set((c, r), if edge || block { OCCUPIED } else { FREE });
            }
        }
        g
    }

    fn sweep(g: &GridMap, p: Pose2D) -> LaserScan {
        let n = 360;
        let inc = std::f64::consts::TAU / n as f64;
        LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: inc,
            range_min: 0.05,
            range_max: 10.0,
            ranges: (0..n)
                .map(|k| {
                    g.raycast(
                        p.x,
                        p.y,
                        p.theta - std::f64::consts::PI + inc * k as f64,
                        10.0,
                        50,
                    )
                    .unwrap_or(f64::INFINITY)
                })
                .collect(),
        }
    }

    /// Drives a 0.25 m disc robot with the controller; fails on contact.
    fn drive(g: &GridMap, start: Pose2D, goal: (f64, f64), max_s: f64) -> (Status, Pose2D, f64) {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(goal.0, goal.1, 0.0),
            tolerance: 0.25,
        };
        let mut ct =
            ContourTracking::new(goal, start, ContourConfig::default()).expect("valid settings");
        let (mut p, dt) = (start, 0.05);
        let ticks = (max_s / dt) as usize;
        for k in 0..ticks {
            let (tw, st) = ct.step(p, &sweep(g, p));
            if matches!(st, Status::GoalReached | Status::Unreachable) {
                return (st, p, k as f64 * dt);
            }
            let th = p.theta + tw.angular * dt;
            let mid = p.theta + 0.5 * tw.angular * dt;
            p = Pose2D::new(
                p.x + tw.linear * dt * mid.cos(),
                p.y + tw.linear * dt * mid.sin(),
                normalize_angle(th),
            );
            // The disc must never touch a wall.
            for i in 0..16 {
                let a = i as f64 * std::f64::consts::TAU / 16.0;
                let (x, y) = (p.x + 0.25 * a.cos(), p.y + 0.25 * a.sin());
                let cell = g.world_to_cell(x, y).expect("on the map");
                assert_ne!(g.get(cell), Some(OCCUPIED), "touched a wall at {p:?}");
            }
        }
        (ct.status(), p, max_s)
    }

    #[test]
    fn it_goes_round_a_wall_across_the_m_line_to_the_goal() {
        // A wall across the room between start and goal, open at one end.
        let g = world(10.0, 8.0, &[(4.8, 1.5, 5.2, 8.0)]);
        let (st, p, t) = drive(&g, Pose2D::new(1.5, 5.0, 0.0), (8.5, 5.0), 200.0);
        assert_eq!(st, Status::GoalReached, "at {p:?} after {t} s");
    }

    #[test]
    fn it_solves_a_maze_with_a_dead_end_pocket() {
        // A U-shaped trap opening towards the start (the classic case that
        // defeats "drive at the goal"), then a second wall.
        let g = world(
            14.0,
            10.0,
            &[
                (5.0, 3.0, 5.4, 7.0),
                (3.0, 6.6, 5.4, 7.0),
                (3.0, 3.0, 5.4, 3.4),
                (9.0, 0.0, 9.4, 6.0),
            ],
        );
        let (st, p, t) = drive(&g, Pose2D::new(1.0, 5.0, 0.0), (12.5, 2.0), 400.0);
        assert_eq!(st, Status::GoalReached, "at {p:?} after {t} s");
    }

    #[test]
    fn it_squeezes_through_a_gap_a_planner_would_call_closed() {
        // A 1.8 m corridor with an obstacle leaving a 0.75 m gap: a planner
        // inflating by 0.4 m sees no way; a 0.5 m robot fits.
        let g = world(14.0, 1.9, &[(6.0, 0.0, 6.6, 1.1)]);
        let (st, p, t) = drive(&g, Pose2D::new(1.0, 0.9, 0.0), (12.0, 0.9), 200.0);
        assert_eq!(st, Status::GoalReached, "at {p:?} after {t} s");
    }

    #[test]
    fn a_goal_walled_in_is_reported_unreachable_not_circled_for_ever() {
        // The goal sits inside a closed box.
        let g = world(
            12.0,
            10.0,
            &[
                (7.0, 3.0, 10.0, 3.4),
                (7.0, 6.6, 10.0, 7.0),
                (7.0, 3.0, 7.4, 7.0),
                (9.6, 3.0, 10.0, 7.0),
            ],
        );
        let (st, p, t) = drive(&g, Pose2D::new(2.0, 5.0, 0.0), (8.5, 5.0), 600.0);
        assert_eq!(st, Status::Unreachable, "at {p:?} after {t} s");
    }

    #[test]
    fn bad_input_stops_the_robot_and_never_panics() {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let mut ct = ContourTracking::new(goal, Pose2D::default(), ContourConfig::default())
            .expect("valid settings");
        let empty = LaserScan {
            stamp: Duration::ZERO,
            angle_min: 0.0,
            angle_increment: 0.0,
            range_min: 0.0,
            range_max: 0.0,
            ranges: vec![f64::NAN; 4],
        };
        let (tw, _) = ct.step(Pose2D::new(f64::NAN, 0.0, 0.0), &empty);
        assert_eq!(tw, Twist::default());
        let (tw, st) = ct.step(Pose2D::default(), &empty);
        assert_eq!(st, Status::MotionToGoal);
        assert!(tw.linear.is_finite() && tw.angular.is_finite());
        assert!(ContourConfig {
            follow_distance_m: 1.0,
            ..ContourConfig::default()
        }
        .check()
        .is_err());
    }

    #[test]
    fn a_broken_lidar_sweep_stops_it_and_an_all_infinite_one_drives_on() {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let mut ct = ContourTracking::new(goal, Pose2D::default(), ContourConfig::default())
            .expect("valid settings");
        let open = LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 10.0,
            ranges: vec![f64::INFINITY; 360],
        };
        // Nothing within range all round: free, so on towards the goal.
        let (tw, st) = ct.step(Pose2D::default(), &open);
        assert!(tw.linear > 0.0 && st == Status::MotionToGoal, "{tw:?}");
        // No beams, or NaN angles: it cannot see, so it does not move (it
        // drove at full speed before).
        for broken in [
            LaserScan {
                ranges: vec![],
                ..open.clone()
            },
            LaserScan {
                angle_increment: f64::NAN,
                ..open.clone()
            },
        ] {
            let (tw, _) = ct.step(Pose2D::default(), &broken);
            assert_eq!(tw, Twist::default(), "{broken:?}");
        }
    }

    /// Integrates a unicycle over `dt`.
    fn moved(p: Pose2D, tw: Twist, dt: f64) -> Pose2D {
        let mid = p.theta + 0.5 * tw.angular * dt;
        Pose2D::new(
            p.x + tw.linear * dt * mid.cos(),
            p.y + tw.linear * dt * mid.sin(),
            p.theta + tw.angular * dt,
        )
    }

    #[test]
    fn a_robot_boxed_in_all_round_is_reported_unreachable_not_spun_for_ever() {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let mut ct = ContourTracking::new(goal, Pose2D::default(), ContourConfig::default())
            .expect("valid settings");
        // Everything 0.3 m away, whichever way it turns.
        let boxed = LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 10.0,
            ranges: vec![0.3; 360],
        };
        let (mut p, dt) = (Pose2D::default(), 0.05);
        let mut status = Status::MotionToGoal;
        for _ in 0..2000 {
            let (tw, st) = ct.step(p, &boxed);
            status = st;
            if st == Status::Unreachable {
                break;
            }
            assert_eq!(tw.linear, 0.0, "it has nowhere to go");
            p = moved(p, tw, dt);
        }
        // It spun on the spot for ever (2000 ticks, 100 s) before.
        assert_eq!(status, Status::Unreachable);
        assert_eq!(ct.step(p, &boxed).0, Twist::default());
    }

    #[test]
    fn a_goal_given_before_any_pose_starts_the_m_line_at_the_first_pose() {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let scan = LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 10.0,
            ranges: vec![f64::INFINITY; 360],
        };
        let mut ct = ContourTracking::from_first_pose(goal.clone(), ContourConfig::default())
            .expect("valid settings");
        let nowhere = Pose2D::new(f64::NAN, 0.0, 0.0);
        assert_eq!(
            ContourTracking::new(goal.clone(), nowhere, ContourConfig::default())
                .expect("valid settings")
                .start,
            None
        );
        ct.step(Pose2D::new(0.0, 1.0, 0.0), &scan);
        assert_eq!(ct.start, Some((0.0, 1.0)));
        // The m-line from (0, 1) to (5, 0): a step beside it, not across,
        // does not cross; one across does. With the line from the goal to
        // itself, every step "crossed" it.
        let (a, b) = (Pose2D::new(1.0, 2.0, 0.0), Pose2D::new(1.5, 2.0, 0.0));
        assert!(!ct.crosses_m_line(a, b));
        assert!(ct.crosses_m_line(a, Pose2D::new(1.5, 0.0, 0.0)));
    }

    #[test]
    fn a_goal_inside_a_solid_obstacle_is_gone_round_and_reported_unreachable() {
        // The goal is the middle of a 2 m × 4 m block in open space.
        let g = world(12.0, 10.0, &[(6.0, 3.0, 8.0, 7.0)]);
        let (st, p, t) = drive(&g, Pose2D::new(2.0, 5.0, 0.0), (7.0, 5.0), 600.0);
        assert_eq!(st, Status::Unreachable, "at {p:?} after {t} s");
    }

    #[test]
    fn a_contour_longer_than_max_follow_m_is_given_up_as_unreachable() {
        // A wall 8 m long across the way; the goal behind it; at most 3 m of
        // contour allowed.
        let g = world(14.0, 12.0, &[(6.0, 2.0, 6.4, 10.0)]);
        let config = ContourConfig {
            max_follow_m: 3.0,
            ..ContourConfig::default()
        };
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(11.0, 6.0, 0.0),
            tolerance: 0.25,
        };
        let start = Pose2D::new(2.0, 6.0, 0.0);
        let mut ct = ContourTracking::new(goal, start, config).expect("valid settings");
        let (mut p, dt) = (start, 0.05);
        let mut status = Status::MotionToGoal;
        for _ in 0..4000 {
            let (tw, st) = ct.step(p, &sweep(&g, p));
            status = st;
            if st == Status::Unreachable || st == Status::GoalReached {
                break;
            }
            p = moved(p, tw, dt);
        }
        assert_eq!(status, Status::Unreachable, "at {p:?}");
        assert!(
            ct.followed_total > 3.0 && ct.followed_total < 3.5,
            "{}",
            ct.followed_total
        );
    }

    #[test]
    fn a_blind_lidar_stops_it() {
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.2,
        };
        let mut ct = ContourTracking::new(goal, Pose2D::default(), ContourConfig::default())
            .expect("valid settings");
        // Every beam below the minimum range or a dropout: a covered lidar,
        // or a robot inside an obstacle. It drove at full speed before.
        let blind = LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 10.0,
            ranges: (0..360)
                .map(|k| if k % 2 == 0 { 0.0 } else { f64::NAN })
                .collect(),
        };
        assert_eq!(ct.step(Pose2D::default(), &blind).0, Twist::default());
    }

    #[test]
    fn a_person_stepped_up_beside_the_robot_is_turned_from_not_driven_into() {
        // The robot heads along +x towards the goal; a person-sized block
        // stands at its front left, 2 cm clear of its disc sideways.
        let g = world(6.0, 6.0, &[(2.15, 2.27, 2.45, 2.57)]);
        let p = Pose2D::new(2.0, 2.0, 0.0);
        let goal = NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 2.0, 0.0),
            tolerance: 0.2,
        };
        let ct = ContourTracking::new(goal, p, ContourConfig::default()).expect("valid settings");
        let ahead = Twist {
            linear: 0.3,
            angular: 0.0,
        };
        let tw = ct.guarded(&sweep(&g, p), ahead);
        assert_eq!(tw.linear, 0.0, "{tw:?}");
        assert!(tw.angular < 0.0, "turns right, away from it: {tw:?}");
        // Past it, moving away: free to go.
        let past = Pose2D::new(2.7, 2.0, 0.0);
        assert_eq!(ct.guarded(&sweep(&g, past), ahead), ahead);
        // A wall followed at `follow_distance_m` does not stop it.
        let wall = world(6.0, 6.0, &[(0.0, 2.42, 6.0, 2.6)]);
        assert_eq!(ct.guarded(&sweep(&wall, p), ahead), ahead);
        assert!(ContourConfig {
            guard_margin_m: 0.2,
            ..ContourConfig::default()
        }
        .check()
        .is_err());
    }

    #[test]
    fn a_post_or_a_jamb_the_guard_stops_it_for_is_gone_round_not_stood_at() {
        // A post whose corner the disc would pass 2 cm from, and a 0.6 m
        // doorway entered 4 cm off its centre: each is reached past.
        let post = world(10.0, 4.0, &[(4.0, 0.0, 4.4, 1.2)]);
        let (st, p, t) = drive(&post, Pose2D::new(1.0, 1.47, 0.0), (8.0, 1.47), 120.0);
        assert_eq!(st, Status::GoalReached, "at {p:?} after {t} s");
        let door = world(10.0, 6.0, &[(4.8, 0.0, 5.2, 2.7), (4.8, 3.3, 5.2, 6.0)]);
        let (st, p, t) = drive(&door, Pose2D::new(1.0, 2.96, 0.0), (8.0, 2.96), 120.0);
        assert_eq!(st, Status::GoalReached, "at {p:?} after {t} s");
    }
}
