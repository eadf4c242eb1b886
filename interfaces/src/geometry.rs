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

/// `(sin a, cos a)` like [`f64::sin_cos`], within 2 ulp of it (the
/// same value, nearly always; near a zero of either, within 2⁻⁶¹
/// absolutely, where libm is no closer to the truth), for headings: a particle filter takes
/// thousands of them a sweep, and one polynomial on every lane of a vector
/// is several times faster than libm's `sincos` one call at a time.
/// [`sin_cos_into`] gives the same bits for a whole slice.
///
/// The angle is reduced by the nearest multiple of π/2 (in two parts, the
/// first of 33 bits, so that the product is exact up to 2²⁰ quarter
/// turns), and the sine and cosine of the rest, within ±π/4, are their
/// Taylor series to the 15th and 16th power, whose next terms are below
/// 10⁻¹⁶ there. Beyond ±10⁵ rad, libm's own.
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    if a.abs() > REDUCED_UP_TO {
        return a.sin_cos();
    }
    reduced_sin_cos(a)
}

/// [`sin_cos`] of every angle of `angles`, into `out` (cleared first):
/// the same bits, eight or four lanes at a time where the machine has
/// AVX2.
pub fn sin_cos_into(angles: &[f64], out: &mut Vec<(f64, f64)>) {
    out.clear();
    out.resize(angles.len(), (0.0, 1.0));
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present; the body is safe code, compiled
            // for it.
            unsafe { sin_cos_avx2(angles, out) };
            return;
        }
    }
    sin_cos_lanes(angles, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sin_cos_avx2(angles: &[f64], out: &mut [(f64, f64)]) {
    sin_cos_lanes(angles, out);
}

/// The loop LLVM vectorises: no branch, and the few angles out of range
/// put right afterwards.
#[inline(always)]
fn sin_cos_lanes(angles: &[f64], out: &mut [(f64, f64)]) {
    for (o, &a) in out.iter_mut().zip(angles) {
        *o = reduced_sin_cos(a);
    }
    for (o, &a) in out.iter_mut().zip(angles) {
        if a.abs() > REDUCED_UP_TO {
            *o = a.sin_cos();
        }
    }
}

/// Where [`sin_cos`]'s reduction stops being exact.
const REDUCED_UP_TO: f64 = 1e5;

/// [`sin_cos`] within ±[`REDUCED_UP_TO`], written with no branch; NaN and
/// ±∞ give NaNs, as libm's.
#[inline(always)]
fn reduced_sin_cos(a: f64) -> (f64, f64) {
    // π/2 = PIO2_HI + PIO2_LO, PIO2_HI of 33 significant bits.
    const PIO2_HI: f64 = 1.570_796_326_734_125_6;
    const PIO2_LO: f64 = 6.077_100_506_506_192e-11;
    let n = (a * std::f64::consts::FRAC_2_PI).round();
    let r = (a - n * PIO2_HI) - n * PIO2_LO;
    let z = r * r;
    // 1/k! for the odd and even powers, alternating in sign.
    let sin_r = r + r
        * z
        * (-1.0 / 6.0
            + z * (1.0 / 120.0
                + z * (-1.0 / 5040.0
                    + z * (1.0 / 362_880.0
                        + z * (-1.0 / 39_916_800.0
                            + z * (1.0 / 6_227_020_800.0 + z * (-1.0 / 1_307_674_368_000.0)))))));
    let cos_r = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40_320.0
                        + z * (-1.0 / 3_628_800.0
                            + z * (1.0 / 479_001_600.0
                                + z * (-1.0 / 87_178_291_200.0
                                    + z * (1.0 / 20_922_789_888_000.0))))))));
    // The quarter turn, 0..=3, in floating point (a vector of f64 has no
    // cheap conversion to integers on AVX2).
    let q = n - 4.0 * (n * 0.25).floor();
    let odd = q == 1.0 || q == 3.0;
    let (s, c) = if odd { (cos_r, sin_r) } else { (sin_r, cos_r) };
    let s = if q >= 2.0 { -s } else { s };
    let c = if q == 1.0 || q == 2.0 { -c } else { c };
    // sin(±0) is ±0 (the sums above give +0 for both).
    let s = if a == 0.0 { a } else { s };
    (s, c)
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

    /// Units in the last place between `a` and the reference `b`, on a
    /// scale no finer than `b`'s own or 2⁻⁵³ (an absolute floor near 0,
    /// where libm's result is no more exact than ours).
    fn ulps(a: f64, b: f64) -> f64 {
        let unit = (b.abs().max(1.0 / 1024.0) * f64::EPSILON).max(f64::EPSILON / 2.0);
        (a - b).abs() / unit
    }

    #[test]
    fn sin_cos_is_libm_s_within_two_ulp_and_one_slice_gives_its_bits() {
        let mut uniform = crate::uniform_source(0x853c_49e6_748f_ea9bu64);
        let pi = std::f64::consts::PI;
        let mut angles: Vec<f64> = (0..400_000).map(|_| uniform(-pi, pi)).collect();
        angles.extend((0..100_000).map(|_| uniform(-2e5, 2e5)));
        // Quarter turns and a hair either side; tiny, zero, huge, NaN, ∞.
        for k in -8..=8 {
            let q = f64::from(k) * std::f64::consts::FRAC_PI_2;
            angles.extend([q, q.next_up(), q.next_down(), q + 1e-9, q - 1e-9]);
        }
        angles.extend([
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            1e-8,
            1e5,
            -1e5,
            1e5 + 1.0,
            1e300,
        ]);
        angles.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        let mut many = Vec::new();
        sin_cos_into(&angles, &mut many);
        let mut worst: f64 = 0.0;
        for (&a, &(s, c)) in angles.iter().zip(&many) {
            let (one_s, one_c) = sin_cos(a);
            assert_eq!(
                (one_s.to_bits(), one_c.to_bits()),
                (s.to_bits(), c.to_bits()),
                "{a}"
            );
            let (ls, lc) = a.sin_cos();
            if a == 0.0 {
                assert_eq!(
                    (s.to_bits(), c.to_bits()),
                    (ls.to_bits(), lc.to_bits()),
                    "{a}"
                );
            }
            if ls.is_nan() {
                assert!(s.is_nan() && c.is_nan(), "{a}");
                continue;
            }
            worst = worst.max(ulps(s, ls)).max(ulps(c, lc));
            assert!(
                ulps(s, ls) <= 2.0 && ulps(c, lc) <= 2.0,
                "{a}: ({s}, {c}) against ({ls}, {lc})"
            );
            assert!(s.abs() <= 1.0 && c.abs() <= 1.0, "{a}");
        }
        assert!(
            worst > 0.0,
            "never differs: is libm being compared with itself?"
        );
    }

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
