//! ObjectRecognizer: turns camera detections into map-frame object poses
//! and decides, object by object, whether the object map still holds.
//!
//! 1. A detection (range, bearing, relative yaw, each with its variance) is
//!    taken into the map frame through the robot's pose estimate; its
//!    covariance adds the detection's noise and the pose's uncertainty,
//!    propagated by the Jacobians of that transform.
//! 2. It is compared with the object map's entry by the Mahalanobis
//!    distance of the innovation, against the sum of both covariances.
//! 3. A sequential probability ratio test (Wald's SPRT) per object weighs
//!    "unchanged" (the squared distance is χ² with 3 degrees of freedom)
//!    against "changed" (the same, spread `changed_spread` times wider). One
//!    detection's log-likelihood ratio is capped at ±`max_step`, so a
//!    single phantom or wrong id cannot decide: it takes about
//!    `threshold / max_step` consistent detections. A decision resets the
//!    test; the recognizer reports a change of state ([`Verdict`]), which
//!    is the event for t4 (changed) or t5 (unchanged).

use std::collections::HashMap;

use crate::config::{above_zero, Invalid};
use interfaces::geometry::{normalize_angle, Pose2D};
use interfaces::maps::ObjectMap;
use interfaces::messages::ObjectDetection;
use nalgebra::{Matrix3, Vector3};

/// The recognizer's implementations, chosen in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecognizerKind {
    /// Mahalanobis gating and Wald's sequential test per object.
    #[default]
    Sprt,
}

/// How sure the test must be: the `[vision.object_recognizer]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecognizerConfig {
    /// The implementation.
    pub kind: RecognizerKind,
    /// Probability of calling an unchanged object changed (Wald's α).
    pub false_alarm: f64,
    /// Probability of missing a change (Wald's β).
    pub miss: f64,
    /// How much wider the innovation of a moved object is taken to be.
    pub changed_spread: f64,
    /// The most one detection may move the test.
    pub max_step: f64,
}

impl Default for RecognizerConfig {
    fn default() -> Self {
        Self {
            kind: RecognizerKind::Sprt,
            false_alarm: 0.01,
            miss: 0.01,
            changed_spread: 25.0,
            max_step: 2.0,
        }
    }
}

impl RecognizerConfig {
    /// Checks the values, each within its range. `max_step` must stay below
    /// both of Wald's thresholds, so that no single detection decides.
    pub fn check(&self) -> Result<(), Invalid> {
        for (key, v) in [("false_alarm", self.false_alarm), ("miss", self.miss)] {
            if !(v > 0.0 && v < 0.5) {
                return Err(Invalid::new(key, format!("must be in (0, 0.5), got {v}")));
            }
        }
        above_zero("changed_spread", self.changed_spread, 1e6)?;
        if self.changed_spread <= 1.0 {
            return Err(Invalid::new(
                "changed_spread",
                format!("must be above 1, got {}", self.changed_spread),
            ));
        }
        let (a, b) = (self.false_alarm, self.miss);
        let bound = ((1.0 - b) / a).ln().min(-(b / (1.0 - a)).ln());
        if !(self.max_step > 0.0 && self.max_step < bound) {
            return Err(Invalid::new(
                "max_step",
                format!(
                    "must be above 0 and below {bound:.3} (Wald's thresholds for these `false_alarm` and `miss`), or one detection decides; got {}",
                    self.max_step
                ),
            ));
        }
        Ok(())
    }
}

/// What the recognizer concluded about one object.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The object is away from its mapped pose (t4), seen here.
    Changed {
        /// The object.
        id: u32,
        /// Its estimated map-frame pose.
        observed: Pose2D,
        /// The covariance of that estimate.
        covariance: Matrix3<f64>,
        /// The last detection's squared Mahalanobis distance.
        distance2: f64,
    },
    /// The object is where the map has it (t5).
    Unchanged {
        /// The object.
        id: u32,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Track {
    llr: f64,
    changed: Option<bool>,
}

/// The recognizer: the object map it checks, and one test per object.
#[derive(Debug, Clone)]
pub struct ObjectRecognizer {
    map: ObjectMap,
    config: RecognizerConfig,
    tracks: HashMap<u32, Track>,
}

/// A detection in the map frame, with its covariance.
pub fn to_map_frame(
    d: &ObjectDetection,
    robot: Pose2D,
    robot_covariance: &Matrix3<f64>,
) -> (Pose2D, Matrix3<f64>) {
    let a = robot.theta + d.bearing;
    let (s, c) = a.sin_cos();
    let pose = Pose2D::new(
        robot.x + d.range * c,
        robot.y + d.range * s,
        robot.theta + d.relative_yaw,
    );
    // ∂(x, y, yaw)/∂(robot x, y, θ) and ∂/∂(range, bearing, relative yaw).
    let jr = Matrix3::new(1.0, 0.0, -d.range * s, 0.0, 1.0, d.range * c, 0.0, 0.0, 1.0);
    let jm = Matrix3::new(c, -d.range * s, 0.0, s, d.range * c, 0.0, 0.0, 0.0, 1.0);
    let m = Matrix3::from_diagonal(&Vector3::new(d.variance[0], d.variance[1], d.variance[2]));
    (
        pose,
        jr * robot_covariance * jr.transpose() + jm * m * jm.transpose(),
    )
}

impl ObjectRecognizer {
    /// A recognizer checking `map`.
    ///
    /// A config out of its range (built in code: a config file's is
    /// checked as it is read) is refused, naming the key, rather than
    /// panicking at the first step's arithmetic.
    pub fn new(map: ObjectMap, config: RecognizerConfig) -> Result<Self, Invalid> {
        config.check()?;
        Ok(Self {
            map,
            config,
            tracks: HashMap::new(),
        })
    }

    /// Replaces the object map (after AutoMapping updated it); every test
    /// starts afresh.
    pub fn set_map(&mut self, map: ObjectMap) {
        self.map = map;
        self.tracks.clear();
    }

    /// Wald's thresholds: decide "changed" above `upper`, "unchanged"
    /// below `lower`.
    fn thresholds(&self) -> (f64, f64) {
        let (a, b) = (self.config.false_alarm, self.config.miss);
        (((1.0 - b) / a).ln(), (b / (1.0 - a)).ln())
    }

    /// Takes one detection seen from `robot` (with its covariance); returns
    /// a verdict when the object's state changes (or is first decided).
    /// Ids the map does not have, non-finite inputs, a range that is not
    /// positive and negative variances are ignored.
    pub fn observe(
        &mut self,
        d: &ObjectDetection,
        robot: Pose2D,
        robot_covariance: &Matrix3<f64>,
    ) -> Option<Verdict> {
        let finite = [
            d.range,
            d.bearing,
            d.relative_yaw,
            robot.x,
            robot.y,
            robot.theta,
        ]
        .iter()
        .chain(d.variance.iter())
        .all(|v| v.is_finite());
        // A negative variance (the detection's, or the pose's) is no
        // covariance: the distance it gives means nothing and could decide
        // the test either way.
        let sane = finite
            && d.range > 0.0
            && d.variance.iter().all(|&v| v >= 0.0)
            && robot_covariance.iter().all(|v| v.is_finite())
            && (0..3).all(|i| robot_covariance[(i, i)] >= 0.0);
        if !sane {
            return None;
        }
        let entry = self.map.get(d.id)?;
        let (observed, cov) = to_map_frame(d, robot, robot_covariance);
        let nu = Vector3::new(
            observed.x - entry.pose.x,
            observed.y - entry.pose.y,
            normalize_angle(observed.theta - entry.pose.theta),
        );
        let s = cov + entry.covariance;
        let inv = s.try_inverse()?;
        let d2 = (nu.transpose() * inv * nu)[(0, 0)];
        if !d2.is_finite() || d2 < 0.0 {
            return None;
        }
        // log f1/f0 for a χ²(3) spread k times: −(3/2)·ln k + (d²/2)(1 − 1/k).
        let k = self.config.changed_spread;
        let step = (-1.5 * k.ln() + 0.5 * d2 * (1.0 - 1.0 / k))
            .clamp(-self.config.max_step, self.config.max_step);
        let (upper, lower) = self.thresholds();
        let track = self.tracks.entry(d.id).or_default();
        track.llr += step;
        let decided = if track.llr >= upper {
            Some(true)
        } else if track.llr <= lower {
            Some(false)
        } else {
            None
        };
        let changed = decided?;
        track.llr = 0.0;
        if track.changed == Some(changed) {
            return None;
        }
        track.changed = Some(changed);
        Some(if changed {
            Verdict::Changed {
                id: d.id,
                observed,
                covariance: cov,
                distance2: d2,
            }
        } else {
            Verdict::Unchanged { id: d.id }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::maps::MapObject;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn map() -> ObjectMap {
        let mut m = ObjectMap::default();
        m.upsert(MapObject {
            id: 3,
            label: "plant".into(),
            pose: Pose2D::new(5.0, 2.0, 0.4),
            covariance: Matrix3::identity() * 1e-4,
            footprint: None,
        });
        m
    }

    const VAR: [f64; 3] = [0.02 * 0.02, 0.01 * 0.01, 0.02 * 0.02];

    /// A detection of an object at `truth` from `robot`, with the camera's
    /// noise; with probability `outliers`, a phantom somewhere in view.
    fn detect(
        rng: &mut ChaCha8Rng,
        robot: Pose2D,
        truth: Pose2D,
        outliers: f64,
    ) -> ObjectDetection {
        let g = |rng: &mut ChaCha8Rng, sd: f64| {
            // Box–Muller.
            let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen());
            sd * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let (dx, dy) = (truth.x - robot.x, truth.y - robot.y);
        let mut d = ObjectDetection {
            id: 3,
            label: "plant".into(),
            range: dx.hypot(dy) + g(rng, VAR[0].sqrt()),
            bearing: normalize_angle(dy.atan2(dx) - robot.theta) + g(rng, VAR[1].sqrt()),
            relative_yaw: normalize_angle(truth.theta - robot.theta) + g(rng, VAR[2].sqrt()),
            variance: VAR,
        };
        if rng.gen_bool(outliers) {
            d.range = rng.gen_range(0.5..6.0);
            d.bearing = rng.gen_range(-0.7..0.7);
        }
        d
    }

    #[test]
    fn an_unmoved_object_seen_with_noise_and_phantoms_rarely_raises_a_false_alarm() {
        let robot = Pose2D::new(1.0, 1.0, 0.2);
        let cov = Matrix3::identity() * 1e-4;
        let truth = map().get(3).unwrap().pose;
        let (mut frames, mut alarms) = (0, 0);
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut r =
                ObjectRecognizer::new(map(), RecognizerConfig::default()).expect("valid settings");
            for _ in 0..1000 {
                frames += 1;
                if let Some(Verdict::Changed { .. }) =
                    r.observe(&detect(&mut rng, robot, truth, 0.05), robot, &cov)
                {
                    alarms += 1;
                }
            }
        }
        let rate = alarms as f64 / frames as f64;
        // Measured: the rate per detection, with 5% phantoms.
        assert!(rate < 1e-3, "{alarms} false alarms in {frames} detections");
    }

    #[test]
    fn a_moved_object_is_called_changed_within_a_few_detections_and_unchanged_after_the_map_follows(
    ) {
        let robot = Pose2D::new(1.0, 1.0, 0.2);
        let cov = Matrix3::identity() * 1e-4;
        let moved = Pose2D::new(5.5, 2.3, 0.4);
        let mut delays = Vec::new();
        for seed in 0..50 {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
            let mut r =
                ObjectRecognizer::new(map(), RecognizerConfig::default()).expect("valid settings");
            let delay = (1..=50).find(|_| {
                matches!(
                    r.observe(&detect(&mut rng, robot, moved, 0.05), robot, &cov),
                    Some(Verdict::Changed { .. })
                )
            });
            delays.push(delay.expect("the move is found"));
        }
        delays.sort_unstable();
        // A single detection never decides; a handful do.
        assert!(delays[0] >= 2, "{delays:?}");
        assert!(
            delays[delays.len() / 2] <= 4 && delays[delays.len() - 1] <= 10,
            "{delays:?}"
        );
        // Once the map has the new pose, the object is unchanged again.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut r =
            ObjectRecognizer::new(map(), RecognizerConfig::default()).expect("valid settings");
        while !matches!(
            r.observe(&detect(&mut rng, robot, moved, 0.0), robot, &cov),
            Some(Verdict::Changed { .. })
        ) {}
        let mut updated = map();
        updated.update_pose(3, moved, Matrix3::identity() * 1e-4);
        r.set_map(updated);
        let verdict =
            (0..20).find_map(|_| r.observe(&detect(&mut rng, robot, moved, 0.0), robot, &cov));
        assert_eq!(verdict, Some(Verdict::Unchanged { id: 3 }));
    }

    #[test]
    fn a_detection_in_the_map_frame_carries_the_pose_uncertainty() {
        let d = ObjectDetection {
            id: 3,
            label: "plant".into(),
            range: 4.0,
            bearing: 0.0,
            relative_yaw: 0.0,
            variance: [0.0, 0.0, 0.0],
        };
        // Heading uncertainty alone swings the object sideways by range·σθ.
        let mut cov = Matrix3::zeros();
        cov[(2, 2)] = 0.01;
        let (p, c) = to_map_frame(&d, Pose2D::new(0.0, 0.0, 0.0), &cov);
        assert!((p.x - 4.0).abs() < 1e-12);
        assert!((c[(1, 1)] - 16.0 * 0.01).abs() < 1e-12, "{c}");
        assert!(c[(0, 0)].abs() < 1e-12);
    }

    #[test]
    fn unknown_ids_and_non_finite_inputs_are_ignored() {
        let mut r =
            ObjectRecognizer::new(map(), RecognizerConfig::default()).expect("valid settings");
        let mut d = ObjectDetection {
            id: 99,
            label: "x".into(),
            range: 1.0,
            bearing: 0.0,
            relative_yaw: 0.0,
            variance: VAR,
        };
        let cov = Matrix3::identity();
        assert_eq!(r.observe(&d, Pose2D::default(), &cov), None);
        d.id = 3;
        d.range = f64::NAN;
        assert_eq!(r.observe(&d, Pose2D::default(), &cov), None);
    }

    #[test]
    fn a_detection_or_pose_with_a_negative_variance_is_ignored() {
        let robot = Pose2D::new(1.0, 1.0, 0.2);
        let cov = Matrix3::identity() * 1e-4;
        let truth = map().get(3).unwrap().pose;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut r =
            ObjectRecognizer::new(map(), RecognizerConfig::default()).expect("valid settings");
        let mut negative_pose = cov;
        negative_pose[(1, 1)] = -1.0;
        for _ in 0..50 {
            let mut d = detect(&mut rng, robot, truth, 0.0);
            let good = d.clone();
            d.variance = [-1e-4, VAR[1], VAR[2]];
            assert_eq!(r.observe(&d, robot, &cov), None);
            assert_eq!(r.observe(&good, robot, &negative_pose), None);
            let backwards = ObjectDetection {
                range: -good.range,
                ..good
            };
            assert_eq!(r.observe(&backwards, robot, &cov), None);
        }
        // None of them moved the test: the first good detections decide
        // as from scratch (a handful, never one).
        let first = (1..=20)
            .find(|_| {
                r.observe(&detect(&mut rng, robot, truth, 0.0), robot, &cov)
                    .is_some()
            })
            .expect("decided");
        assert!(first >= 2, "{first}");
    }
}
