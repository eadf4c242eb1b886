//! Poses and velocities in the plane: metres, radians, and REP-103 frames
//! (x forward, y left, yaw counter-clockwise).

use serde::{Deserialize, Serialize};

/// Wraps an angle to (−π, π].
pub fn normalize_angle(a: f64) -> f64 {
    // `%` is exact and returns `a` itself when |a| < 2π, which is nearly
    // every call (a heading plus a small turn); skipping the libm `fmod`
    // there gives the same bits at a fraction of the cost (NaN passes
    // through either way).
    let mut a = a;
    if a.abs() >= std::f64::consts::TAU {
        a %= std::f64::consts::TAU;
    }
    if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    } else if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    a
}

/// A position and heading in the plane.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2D {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Yaw in radians, counter-clockwise from the x axis.
    pub theta: f64,
}

impl Pose2D {
    /// A pose; the heading is wrapped to (−π, π].
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: normalize_angle(theta),
        }
    }

    /// `self ⊕ other`: `other`, given in this pose's frame, in the parent frame.
    pub fn compose(&self, other: &Pose2D) -> Pose2D {
        let (s, c) = self.theta.sin_cos();
        Pose2D::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            self.theta + other.theta,
        )
    }

    /// The inverse transform: `p.compose(&p.inverse())` is the identity.
    pub fn inverse(&self) -> Pose2D {
        let (s, c) = self.theta.sin_cos();
        Pose2D::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }

    /// A point given in this pose's frame, in the parent frame.
    pub fn transform_point(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (self.x + c * x - s * y, self.y + s * x + c * y)
    }

    /// Euclidean distance between the positions.
    pub fn distance(&self, other: &Pose2D) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A velocity command or estimate for a differential-drive base.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Forward speed, m/s.
    pub linear: f64,
    /// Turn rate, rad/s, counter-clockwise.
    pub angular: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composing_with_the_inverse_gives_the_identity() {
        let p = Pose2D::new(1.5, -2.0, 2.5);
        let id = p.compose(&p.inverse());
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.theta.abs() < 1e-12);
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        assert!((normalize_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((normalize_angle(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((normalize_angle(0.5) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn skipping_the_remainder_below_two_pi_wraps_to_the_same_bits() {
        use std::f64::consts::{PI, TAU};
        let by_remainder = |a: f64| {
            let a = a % TAU;
            if a <= -PI {
                a + TAU
            } else if a > PI {
                a - TAU
            } else {
                a
            }
        };
        let mut edges = vec![
            0.0,
            -0.0,
            PI,
            -PI,
            TAU,
            -TAU,
            f64::from_bits(TAU.to_bits() - 1),
            -f64::from_bits(TAU.to_bits() - 1),
            f64::from_bits(PI.to_bits() + 1),
            -f64::from_bits(PI.to_bits() + 1),
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        // A deterministic sweep across (−4π, 4π) with irregular steps.
        let mut a = -4.0 * PI;
        while a < 4.0 * PI {
            edges.push(a);
            a += 0.000_731_9 * (1.0 + (a * 7.3).sin().abs());
        }
        for a in edges {
            let (fast, slow) = (normalize_angle(a), by_remainder(a));
            assert!(
                fast.to_bits() == slow.to_bits() || (fast.is_nan() && slow.is_nan()),
                "{a}: {fast} vs {slow}"
            );
        }
    }

    #[test]
    fn a_point_ahead_of_a_turned_robot_lies_along_its_heading() {
        let p = Pose2D::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let (x, y) = p.transform_point(2.0, 0.0);
        assert!((x - 1.0).abs() < 1e-12 && (y - 3.0).abs() < 1e-12);
    }
}
