//! When a goal is reached: Nav2's `SimpleGoalChecker`, stateful, for every
//! component that drives the robot to a goal (AutoMove, ContourTracking),
//! so that a goal counts the same whoever gets there.
//!
//! A goal is reached with the robot within its position tolerance (the
//! goal's own, Nav2's `xy_goal_tolerance` of 0.25 m in the evaluation's
//! worlds) and its heading within [`YAW_GOAL_TOLERANCE`] of the goal's
//! (Nav2's `yaw_goal_tolerance`). Once within the position tolerance it
//! stays so while the robot turns on the spot to the heading (Nav2's
//! `stateful: true`): the turn may drift it a centimetre out.

use interfaces::geometry::{normalize_angle, Pose2D, Twist};
use interfaces::messages::NavGoal;

/// Nav2's `yaw_goal_tolerance`, rad.
pub const YAW_GOAL_TOLERANCE: f64 = 0.25;

/// What the checker says of a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AtGoal {
    /// Not within the position tolerance yet.
    No,
    /// Within it, and to turn on the spot by this command to the goal's
    /// heading.
    Turn(Twist),
    /// Reached.
    Reached,
}

/// The stateful goal checker of one goal.
#[derive(Debug, Clone, Default)]
pub struct GoalChecker {
    within: bool,
}

impl GoalChecker {
    /// Where `pose` stands for `goal`, turning at up to `max_angular`.
    pub fn check(&mut self, goal: &NavGoal, pose: Pose2D, max_angular: f64) -> AtGoal {
        let to_goal = (goal.pose.x - pose.x).hypot(goal.pose.y - pose.y);
        self.within |= to_goal <= goal.tolerance;
        if !self.within {
            return AtGoal::No;
        }
        let off = normalize_angle(goal.pose.theta - pose.theta);
        // A goal without a heading to keep (not a number) is reached on
        // its position.
        if !off.is_finite() || off.abs() <= YAW_GOAL_TOLERANCE {
            return AtGoal::Reached;
        }
        let w = off.signum() * max_angular.min((2.0 * off.abs()).max(0.2));
        AtGoal::Turn(Twist {
            linear: 0.0,
            angular: w,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn goal(theta: f64) -> NavGoal {
        NavGoal {
            id: 1,
            pose: Pose2D::new(2.0, 1.0, theta),
            tolerance: 0.25,
        }
    }

    #[test]
    fn a_goal_is_reached_within_its_position_and_heading_tolerances() {
        let mut c = GoalChecker::default();
        assert_eq!(
            c.check(&goal(0.0), Pose2D::new(1.5, 1.0, 0.0), 1.0),
            AtGoal::No
        );
        // There, facing the wrong way: turn to the goal's heading.
        match c.check(&goal(1.5), Pose2D::new(1.9, 1.0, 0.0), 1.0) {
            AtGoal::Turn(t) => assert!(t.linear == 0.0 && t.angular > 0.0, "{t:?}"),
            other => panic!("{other:?}"),
        }
        // The turn drifted it just out: still within (stateful).
        assert!(matches!(
            c.check(&goal(1.5), Pose2D::new(1.74, 1.0, 1.0), 1.0),
            AtGoal::Turn(_)
        ));
        assert_eq!(
            c.check(&goal(1.5), Pose2D::new(1.74, 1.0, 1.4), 1.0),
            AtGoal::Reached
        );
    }
}
