//! Differential-drive (unicycle) kinematics with velocity and acceleration
//! limits, integrated exactly over a step.
//!
//! Within a step the velocity is constant, so the robot moves on a circular
//! arc (or a straight line when it does not turn), and the pose at any
//! fraction of the step has a closed form: no integration error, whatever
//! the step.

use interfaces::geometry::{Pose2D, Twist};
use serde::Deserialize;

/// Limits of the base.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Fastest forward or backward speed, m/s.
    pub max_linear: f64,
    /// Fastest turn, rad/s.
    pub max_angular: f64,
    /// Largest change of speed per second, m/s².
    pub max_linear_accel: f64,
    /// Largest change of turn rate per second, rad/s².
    pub max_angular_accel: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_linear: 1.0,
            max_angular: 2.0,
            max_linear_accel: 1.5,
            max_angular_accel: 4.0,
        }
    }
}

/// The velocity the base actually takes for one step of `dt` from
/// `current`, given the command: clamped to the speed limits, then moved
/// towards no faster than the acceleration limits allow.
pub fn limited(current: Twist, command: Twist, limits: &Limits, dt: f64) -> Twist {
    // min/max rather than clamp: they never panic, whatever comes in (the
    // simulator refuses non-finite commands before this).
    let step = |cur: f64, cmd: f64, max: f64, acc: f64| {
        let target = cmd.min(max).max(-max);
        let d = acc * dt;
        target.min(cur + d).max(cur - d)
    };
    Twist {
        linear: step(
            current.linear,
            command.linear,
            limits.max_linear,
            limits.max_linear_accel,
        ),
        angular: step(
            current.angular,
            command.angular,
            limits.max_angular,
            limits.max_angular_accel,
        ),
    }
}

/// The pose after moving with constant `twist` for `t` seconds from `start`.
pub fn arc(start: Pose2D, twist: Twist, t: f64) -> Pose2D {
    let (v, w) = (twist.linear, twist.angular);
    let th = start.theta;
    if w.abs() < 1e-9 {
        // The limit of the arc as ω → 0, to second order.
        let th_mid = th + 0.5 * w * t;
        return Pose2D::new(
            start.x + v * t * th_mid.cos(),
            start.y + v * t * th_mid.sin(),
            th + w * t,
        );
    }
    let th1 = th + w * t;
    Pose2D::new(
        start.x + v / w * (th1.sin() - th.sin()),
        start.y - v / w * (th1.cos() - th.cos()),
        th1,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_twist_follows_the_closed_form_circle() {
        // v = 0.5 m/s, ω = 0.25 rad/s: a circle of radius 2 centred at (0, 2).
        let twist = Twist {
            linear: 0.5,
            angular: 0.25,
        };
        let mut pose = Pose2D::new(0.0, 0.0, 0.0);
        // Many big steps land exactly where one long one does.
        for _ in 0..100 {
            pose = arc(pose, twist, 0.37);
        }
        let t: f64 = 37.0;
        let th = 0.25 * t;
        let want = Pose2D::new(2.0 * th.sin(), 2.0 - 2.0 * th.cos(), th);
        assert!(pose.distance(&want) < 1e-9, "{pose:?} vs {want:?}");
        assert!((pose.theta - want.theta).abs() < 1e-9);
    }

    #[test]
    fn straight_motion_has_no_turn() {
        let p = arc(
            Pose2D::new(1.0, 1.0, std::f64::consts::FRAC_PI_4),
            Twist {
                linear: 2.0,
                angular: 0.0,
            },
            1.0,
        );
        let s = std::f64::consts::SQRT_2;
        assert!((p.x - (1.0 + s)).abs() < 1e-12 && (p.y - (1.0 + s)).abs() < 1e-12);
    }

    #[test]
    fn limits_clamp_speed_and_acceleration() {
        let l = Limits::default();
        let from_rest = limited(
            Twist::default(),
            Twist {
                linear: 5.0,
                angular: -9.0,
            },
            &l,
            0.1,
        );
        assert!((from_rest.linear - 0.15).abs() < 1e-12);
        assert!((from_rest.angular + 0.4).abs() < 1e-12);
        let mut v = Twist::default();
        for _ in 0..100 {
            v = limited(
                v,
                Twist {
                    linear: 5.0,
                    angular: 0.0,
                },
                &l,
                0.1,
            );
        }
        assert_eq!(v.linear, 1.0);
    }
}
