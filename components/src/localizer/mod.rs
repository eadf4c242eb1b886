//! Localizer: an extended Kalman filter over the robot's pose (x, y, θ),
//! predicted with odometry and corrected with range–bearing detections of
//! the object map's landmarks (*Probabilistic Robotics* §7.4, with known
//! correspondences: the recognizer's ids).
//!
//! - **Prediction** composes the odometry increment (in the robot frame)
//!   onto the pose. Its noise grows linearly with the motion, as wheel
//!   odometry's does: `translation_var_per_m·|d|` along and across, and
//!   `heading_var_per_m·|d| + heading_var_per_rad·|Δθ|` in heading.
//! - **Correction** uses each detection's range and bearing with their own
//!   variances plus the landmark's map uncertainty.
//! - **Innovation gating**: a detection whose squared Mahalanobis distance
//!   exceeds χ²₂(0.99) = 9.21 disagrees with the map and is rejected. A
//!   stale map therefore corrects less, and the pose uncertainty grows:
//!   §5.1 of the paper.
//!
//! The second implementation, [`mcl::MclLocalizer`], localises with the
//! lidar on the grid map instead, with the same outputs.

use crate::config::{above_zero, Invalid};
use interfaces::geometry::{normalize_angle, Pose2D};
use interfaces::maps::ObjectMap;
use interfaces::messages::ObjectDetection;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2};

mod likelihood_sweep;
pub mod mcl;

/// χ² with 2 degrees of freedom at 0.99.
pub const GATE_99: f64 = 9.21;

/// The longest odometry increment a filter takes in one step, metres.
pub const MAX_STEP_M: f64 = 1000.0;

/// A pose and covariance a filter can start from: every number finite.
pub(crate) fn finite_start(pose: Pose2D, covariance: &Matrix3<f64>) -> bool {
    [pose.x, pose.y, pose.theta]
        .iter()
        .chain(covariance.iter())
        .all(|v| v.is_finite())
}

/// A finite increment no longer than [`MAX_STEP_M`].
pub(crate) fn plausible_step(delta: Pose2D) -> bool {
    delta.x.is_finite()
        && delta.y.is_finite()
        && delta.theta.is_finite()
        && delta.x.hypot(delta.y) <= MAX_STEP_M
}

/// Odometry noise that grows linearly with the motion, as wheel odometry's
/// does: the model both filters predict with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MotionNoise {
    /// Variance per metre of travel, along and across, m²/m.
    pub(crate) translation_var_per_m: f64,
    /// Heading variance per metre of travel, rad²/m.
    pub(crate) heading_var_per_m: f64,
    /// Heading variance per radian turned, rad²/rad.
    pub(crate) heading_var_per_rad: f64,
}

impl MotionNoise {
    /// The variances of one increment `delta`: along and across (each),
    /// and in heading.
    pub(crate) fn variances(&self, delta: Pose2D) -> (f64, f64) {
        let d = delta.x.hypot(delta.y);
        (
            self.translation_var_per_m * d,
            self.heading_var_per_m * d + self.heading_var_per_rad * delta.theta.abs(),
        )
    }

    /// The prediction's Jacobians for a robot heading `theta` and the
    /// increment `delta` (robot frame): `F`, of the new pose by the old,
    /// `G`, by the increment, and `Q`, the increment's covariance.
    pub(crate) fn jacobians(
        &self,
        theta: f64,
        delta: Pose2D,
    ) -> (Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let (s, c) = theta.sin_cos();
        let f = Matrix3::new(
            1.0,
            0.0,
            -s * delta.x - c * delta.y,
            0.0,
            1.0,
            c * delta.x - s * delta.y,
            0.0,
            0.0,
            1.0,
        );
        let g = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let (vt, vh) = self.variances(delta);
        let q = Matrix3::from_diagonal(&nalgebra::Vector3::new(vt, vt, vh));
        (f, g, q)
    }

    /// `pose` and its `covariance` moved by the odometry increment `delta`
    /// (robot frame), linearised about `pose`: the EKF's prediction.
    pub(crate) fn propagate(
        &self,
        pose: Pose2D,
        covariance: &Matrix3<f64>,
        delta: Pose2D,
    ) -> (Pose2D, Matrix3<f64>) {
        let (f, g, q) = self.jacobians(pose.theta, delta);
        (
            pose.compose(&delta),
            f * covariance * f.transpose() + g * q * g.transpose(),
        )
    }
}

/// The motion noise the filter assumes: `[localization.localizer.ekf]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfConfig {
    /// Variance per metre of travel, along and across the motion, m²/m.
    pub translation_var_per_m: f64,
    /// Heading variance per metre of travel, rad²/m.
    pub heading_var_per_m: f64,
    /// Heading variance per radian turned, rad²/rad.
    pub heading_var_per_rad: f64,
    /// The gate on a detection's squared Mahalanobis distance.
    pub gate: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            translation_var_per_m: 5e-5,
            heading_var_per_m: 1.25e-3,
            heading_var_per_rad: 1e-3,
            gate: GATE_99,
        }
    }
}

impl EkfConfig {
    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        above_zero("translation_var_per_m", self.translation_var_per_m, 100.0)?;
        above_zero("heading_var_per_m", self.heading_var_per_m, 100.0)?;
        above_zero("heading_var_per_rad", self.heading_var_per_rad, 100.0)?;
        above_zero("gate", self.gate, 1e6)
    }
}

/// What a correction did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Correction {
    /// Used, with this squared Mahalanobis distance.
    Applied(f64),
    /// Rejected by the gate: the landmark disagrees with the map.
    Gated(f64),
    /// The map has no such landmark, or the input is not finite.
    Ignored,
}

/// The EKF localizer.
#[derive(Debug, Clone)]
pub struct EkfLocalizer {
    pose: Pose2D,
    covariance: Matrix3<f64>,
    config: EkfConfig,
    map: ObjectMap,
    /// Detections rejected by the gate so far.
    pub gated: usize,
}

impl EkfLocalizer {
    /// Starts at `pose` with `covariance`, localising against `map`.
    ///
    /// A config out of its range (built in code: a config file's is
    /// checked as it is read) is refused, naming the key, rather than
    /// panicking at the first step's arithmetic.
    pub fn new(
        pose: Pose2D,
        covariance: Matrix3<f64>,
        map: ObjectMap,
        config: EkfConfig,
    ) -> Result<Self, Invalid> {
        config.check()?;
        Ok(Self {
            pose,
            covariance,
            config,
            map,
            gated: 0,
        })
    }

    /// The pose estimate.
    pub fn pose(&self) -> Pose2D {
        self.pose
    }

    /// Its covariance.
    pub fn covariance(&self) -> Matrix3<f64> {
        self.covariance
    }

    /// Starts afresh at `pose` with `covariance`; one that is not finite,
    /// or has a negative variance, is refused.
    pub fn reset(&mut self, pose: Pose2D, covariance: Matrix3<f64>) -> bool {
        if !finite_start(pose, &covariance) || (0..3).any(|i| covariance[(i, i)] < 0.0) {
            return false;
        }
        self.pose = pose;
        self.covariance = (covariance + covariance.transpose()) * 0.5;
        true
    }

    /// Replaces the map (after AutoMapping updated it).
    pub fn set_map(&mut self, map: ObjectMap) {
        self.map = map;
    }

    /// Moves by the odometry increment `delta` (robot frame: forward, left,
    /// turn), as two successive odometry poses give it (`before⁻¹ ∘ after`).
    /// Non-finite increments, and increments longer than [`MAX_STEP_M`]
    /// (no odometry step is a kilometre; 1e300 m would overflow the
    /// covariance to ∞ and NaN, and no correction could recover it), are
    /// ignored.
    pub fn predict(&mut self, delta: Pose2D) {
        if !plausible_step(delta) {
            return;
        }
        let cfg = &self.config;
        let noise = MotionNoise {
            translation_var_per_m: cfg.translation_var_per_m,
            heading_var_per_m: cfg.heading_var_per_m,
            heading_var_per_rad: cfg.heading_var_per_rad,
        };
        (self.pose, self.covariance) = noise.propagate(self.pose, &self.covariance, delta);
    }

    /// Corrects with a detection of a mapped landmark. A detection with a
    /// non-positive range or variance is ignored: a negative variance made
    /// the innovation covariance indefinite and the correction
    /// meaningless, a zero one claims a perfect sensor.
    pub fn correct(&mut self, d: &ObjectDetection) -> Correction {
        let finite = [d.range, d.bearing, d.variance[0], d.variance[1]]
            .iter()
            .all(|v| v.is_finite())
            && d.range > 0.0
            && d.variance[0] > 0.0
            && d.variance[1] > 0.0;
        let Some(landmark) = self.map.get(d.id).filter(|_| finite) else {
            return Correction::Ignored;
        };
        let (dx, dy) = (landmark.pose.x - self.pose.x, landmark.pose.y - self.pose.y);
        let q = dx * dx + dy * dy;
        if q < 1e-12 {
            return Correction::Ignored;
        }
        let r = q.sqrt();
        let predicted = Vector2::new(r, normalize_angle(dy.atan2(dx) - self.pose.theta));
        let nu = Vector2::new(
            d.range - predicted.x,
            normalize_angle(d.bearing - predicted.y),
        );
        let h = Matrix2x3::new(-dx / r, -dy / r, 0.0, dy / q, -dx / q, -1.0);
        // The landmark's own uncertainty enters as measurement noise.
        let hl = Matrix2::new(dx / r, dy / r, -dy / q, dx / q);
        let lm = landmark.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        let noise = Matrix2::new(d.variance[0], 0.0, 0.0, d.variance[1]) + hl * lm * hl.transpose();
        let s = h * self.covariance * h.transpose() + noise;
        let Some(s_inv) = s.try_inverse() else {
            return Correction::Ignored;
        };
        let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
        if !d2.is_finite() {
            return Correction::Ignored;
        }
        if d2 > self.config.gate {
            self.gated += 1;
            return Correction::Gated(d2);
        }
        let k: Matrix3x2<f64> = self.covariance * h.transpose() * s_inv;
        let dxp = k * nu;
        self.pose = Pose2D::new(
            self.pose.x + dxp[0],
            self.pose.y + dxp[1],
            self.pose.theta + dxp[2],
        );
        // Joseph form: stays symmetric and positive.
        let ikh = Matrix3::identity() - k * h;
        self.covariance = ikh * self.covariance * ikh.transpose() + k * noise * k.transpose();
        Correction::Applied(d2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::maps::MapObject;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gauss(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
        let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen());
        sd * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Landmarks every 4 m over the loop's area: some always in view.
    fn landmarks() -> ObjectMap {
        let mut m = ObjectMap::default();
        let mut id = 0;
        for gx in [-4.0, 0.0, 4.0, 8.0, 12.0, 16.0] {
            for gy in [-2.0, 2.0, 6.0, 10.0, 14.0, 18.0] {
                id += 1;
                m.upsert(MapObject {
                    id,
                    label: "landmark".into(),
                    pose: Pose2D::new(gx, gy, 0.0),
                    covariance: Matrix3::identity() * 1e-6,
                    footprint: None,
                });
            }
        }
        m
    }

    /// Per step: forward 0.04 m, turning on the corners of a loop.
    fn route() -> Vec<Pose2D> {
        let mut out = Vec::new();
        for k in 0..1200 {
            let turn = if (k / 150) % 2 == 1 { 0.0105 } else { 0.0 };
            out.push(Pose2D::new(0.04, 0.0, turn));
        }
        out
    }

    const VAR: [f64; 3] = [0.05 * 0.05, 0.02 * 0.02, 0.0];

    /// One run: the true pose moves by the route, odometry reports it with
    /// the filter's own motion noise, and every 5th step the landmarks in
    /// range are detected. Returns per-step (NEES, position σ, error).
    fn run(seed: u64, truth_map: &ObjectMap, filter_map: ObjectMap) -> Vec<(f64, f64, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let cfg = EkfConfig::default();
        let start = Pose2D::new(1.0, 1.0, 0.0);
        let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-4, 1e-4, 1e-4));
        let mut truth = Pose2D::new(
            start.x + gauss(&mut rng, 0.01),
            start.y + gauss(&mut rng, 0.01),
            gauss(&mut rng, 0.01),
        );
        let mut ekf = EkfLocalizer::new(start, p0, filter_map, cfg).expect("valid settings");
        let mut out = Vec::new();
        for (k, step) in route().into_iter().enumerate() {
            truth = truth.compose(&step);
            let d = step.x.hypot(step.y);
            let tv = (cfg.translation_var_per_m * d).sqrt();
            let hv =
                (cfg.heading_var_per_m * d + cfg.heading_var_per_rad * step.theta.abs()).sqrt();
            let measured = Pose2D::new(
                step.x + gauss(&mut rng, tv),
                step.y + gauss(&mut rng, tv),
                step.theta + gauss(&mut rng, hv),
            );
            ekf.predict(measured);
            if k % 5 == 0 {
                for l in &truth_map.objects {
                    let (dx, dy) = (l.pose.x - truth.x, l.pose.y - truth.y);
                    if dx.hypot(dy) > 6.0 {
                        continue;
                    }
                    let det = ObjectDetection {
                        id: l.id,
                        label: l.label.clone(),
                        range: dx.hypot(dy) + gauss(&mut rng, VAR[0].sqrt()),
                        bearing: normalize_angle(
                            dy.atan2(dx) - truth.theta + gauss(&mut rng, VAR[1].sqrt()),
                        ),
                        relative_yaw: 0.0,
                        variance: VAR,
                    };
                    ekf.correct(&det);
                }
            }
            let p = ekf.pose();
            let e = nalgebra::Vector3::new(
                p.x - truth.x,
                p.y - truth.y,
                normalize_angle(p.theta - truth.theta),
            );
            let c = ekf.covariance();
            let nees =
                (e.transpose() * c.try_inverse().unwrap_or_else(Matrix3::identity) * e)[(0, 0)];
            out.push((nees, (c[(0, 0)] + c[(1, 1)]).sqrt(), e.x.hypot(e.y)));
        }
        out
    }

    #[test]
    fn the_filter_is_consistent_on_a_route_with_turns() {
        // Mean NEES over 50 runs at each of 24 checkpoints: χ²(150)/50 has a
        // 95% interval of [2.40, 3.65].
        let runs: Vec<Vec<(f64, f64, f64)>> =
            (0..50).map(|s| run(s, &landmarks(), landmarks())).collect();
        let mut outside = 0;
        for t in (49..1200).step_by(50) {
            let mean = runs.iter().map(|r| r[t].0).sum::<f64>() / runs.len() as f64;
            if !(2.40..=3.65).contains(&mean) {
                outside += 1;
            }
        }
        // 95% intervals: a few of 24 checkpoints may fall outside by chance.
        assert!(
            outside <= 4,
            "{outside} of 24 checkpoints outside the 95% interval"
        );
        // And the error stays within 3σ of the filter's own covariance.
        let within = runs
            .iter()
            .flatten()
            .filter(|(_, sd, e)| *e <= 3.0 * sd)
            .count();
        assert!(within as f64 / (50.0 * 1200.0) > 0.98, "{within}");
    }

    #[test]
    fn a_stale_map_raises_the_pose_uncertainty() {
        let truth = landmarks();
        let mut stale = landmarks();
        // The map still has every third landmark where it was before it
        // moved 1.5 m.
        for o in truth.objects.iter().filter(|o| o.id % 3 == 0) {
            let old = Pose2D::new(o.pose.x + 1.5, o.pose.y, 0.0);
            stale.update_pose(o.id, old, Matrix3::identity() * 1e-6);
        }
        let sd = |map: ObjectMap| {
            let r: Vec<f64> = (0..20)
                .flat_map(|s| run(s, &truth, map.clone()))
                .map(|(_, sd, _)| sd)
                .collect();
            r.iter().sum::<f64>() / r.len() as f64
        };
        let (coincident, with_stale) = (sd(landmarks()), sd(stale));
        // Measured: 0.0131 m against 0.0117 m (1.12×) with a third of the
        // landmarks moved among many.
        assert!(
            with_stale > 1.05 * coincident,
            "stale {with_stale} vs coincident {coincident}"
        );
    }

    #[test]
    fn a_detection_far_from_the_map_is_gated_and_nan_is_ignored() {
        let mut ekf = EkfLocalizer::new(
            Pose2D::new(1.0, 1.0, 0.0),
            Matrix3::identity() * 1e-4,
            landmarks(),
            EkfConfig::default(),
        )
        .expect("valid settings");
        // Landmark 8 is at (0, 2).
        let good = ObjectDetection {
            id: 8,
            label: "l".into(),
            range: 1.0f64.hypot(1.0),
            bearing: 1.0f64.atan2(-1.0),
            relative_yaw: 0.0,
            variance: VAR,
        };
        assert!(matches!(ekf.correct(&good), Correction::Applied(_)));
        let bad = ObjectDetection {
            range: good.range + 2.0,
            ..good.clone()
        };
        assert!(matches!(ekf.correct(&bad), Correction::Gated(_)));
        assert_eq!(ekf.gated, 1);
        let nan = ObjectDetection {
            range: f64::NAN,
            ..good
        };
        assert_eq!(ekf.correct(&nan), Correction::Ignored);
        ekf.predict(Pose2D::new(f64::NAN, 0.0, 0.0));
        assert!(ekf.pose().x.is_finite());
    }

    #[test]
    fn a_detection_with_a_negative_or_zero_variance_or_range_is_ignored() {
        let mut ekf = EkfLocalizer::new(
            Pose2D::new(1.0, 1.0, 0.0),
            Matrix3::identity() * 1e-4,
            landmarks(),
            EkfConfig::default(),
        )
        .expect("valid settings");
        let good = ObjectDetection {
            id: 8,
            label: "l".into(),
            range: 1.0f64.hypot(1.0),
            bearing: 1.0f64.atan2(-1.0),
            relative_yaw: 0.0,
            variance: VAR,
        };
        let (p, c) = (ekf.pose(), ekf.covariance());
        for bad in [
            // Applied before, with a squared distance of −0.0.
            ObjectDetection {
                variance: [-1.0, -1.0, 0.0],
                ..good.clone()
            },
            ObjectDetection {
                variance: [0.0, VAR[1], 0.0],
                ..good.clone()
            },
            ObjectDetection {
                range: -good.range,
                ..good.clone()
            },
        ] {
            assert_eq!(ekf.correct(&bad), Correction::Ignored, "{bad:?}");
        }
        assert_eq!((ekf.pose(), ekf.covariance()), (p, c));
        assert!(matches!(ekf.correct(&good), Correction::Applied(_)));
    }

    #[test]
    fn an_odometry_step_of_1e300_metres_is_ignored_and_the_filter_stays_usable() {
        let mut ekf = EkfLocalizer::new(
            Pose2D::new(1.0, 1.0, 0.0),
            Matrix3::identity() * 1e-4,
            landmarks(),
            EkfConfig::default(),
        )
        .expect("valid settings");
        let (p, c) = (ekf.pose(), ekf.covariance());
        // The covariance went to ±∞ and every later detection was ignored.
        ekf.predict(Pose2D::new(1e300, 1e300, 0.0));
        ekf.predict(Pose2D::new(MAX_STEP_M + 1.0, 0.0, 0.0));
        assert_eq!((ekf.pose(), ekf.covariance()), (p, c));
        ekf.predict(Pose2D::new(0.1, 0.0, 0.0));
        assert!(ekf.covariance().iter().all(|v| v.is_finite()));
    }
}
