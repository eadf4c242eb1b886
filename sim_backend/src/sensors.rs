//! Sensor models: a 2D lidar, a camera that reports object detections, and
//! wheel odometry by the odometry motion model (see [`OdometrySpec`]).

use std::f64::consts::{PI, TAU};

use std::time::Duration;

use interfaces::geometry::{normalize_angle, Pose2D, Twist};
use interfaces::messages::{Detections, LaserScan, ObjectDetection, Odometry};
use nalgebra::Matrix3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::scenario::{CameraSpec, LidarSpec, OdometrySpec};
use crate::shapes::Shape;
use crate::world::World;

fn gauss(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    if std <= 0.0 {
        return 0.0;
    }
    Normal::new(0.0, std).map_or(0.0, |n| n.sample(rng))
}

/// A shape with its bounding circle, for skipping beams that cannot hit it.
struct Candidate {
    shape: Shape,
    /// Unit vector from the sensor to the centre, and the cosine of half
    /// the angle the bounding circle spans: a beam `d` can only hit when
    /// `d · u ≥ cos_half`.
    ux: f64,
    uy: f64,
    cos_half: f64,
}

fn bounding_radius(s: &Shape) -> f64 {
    match *s {
        Shape::Disc { r, .. } => r,
        Shape::Box { hx, hy, .. } => hx.hypot(hy),
    }
}

/// The shapes (objects and people) a sweep from `pose` out to `range` may hit.
fn candidates(world: &World, pose: &Pose2D, range: f64) -> Vec<Candidate> {
    world
        .objects
        .iter()
        .map(|o| o.shape)
        .chain(world.people.iter().map(|p| p.shape()))
        .filter_map(|shape| candidate(shape, pose.x, pose.y, range))
        .collect()
}

/// `shape` as a candidate for a sweep from `(x, y)` out to `range`, or
/// `None` when it lies out of range.
fn candidate(shape: Shape, x: f64, y: f64, range: f64) -> Option<Candidate> {
    let (cx, cy) = shape.centre();
    let (dx, dy) = (cx - x, cy - y);
    let d = dx.hypot(dy);
    let r = bounding_radius(&shape);
    if d - r > range {
        return None;
    }
    if d <= r {
        // The sensor is inside the bounding circle: test every beam.
        return Some(Candidate {
            shape,
            ux: 1.0,
            uy: 0.0,
            cos_half: -2.0,
        });
    }
    Some(Candidate {
        shape,
        ux: dx / d,
        uy: dy / d,
        cos_half: (1.0 - (r / d).powi(2)).sqrt() - 1e-12,
    })
}

/// The beams, as indices to take modulo `n`, that the candidate's bounding
/// cone may cover, for beam `i` at angle `first + i·increment`.
///
/// The cone test itself still decides, so the range only needs to hold
/// every beam it covers: one beam of slack each side keeps a beam at the
/// edge from being lost to rounding. A beam visited twice takes the same
/// minimum twice, so the ranges may overlap.
fn cone_beams(
    c: &Candidate,
    first: f64,
    increment: f64,
    n: usize,
    full: bool,
) -> impl Iterator<Item = i64> {
    let last = n as i64 - 1;
    let all = [(0, last), (0, -1), (0, -1)];
    let ranges = if c.cos_half < -1.0 || increment <= 0.0 {
        all
    } else {
        let centre = (c.uy.atan2(c.ux) - first).rem_euclid(TAU);
        let half = c.cos_half.clamp(-1.0, 1.0).acos();
        let span = |shift: f64| {
            let lo = ((centre + shift - half) / increment).floor() as i64 - 1;
            let hi = ((centre + shift + half) / increment).ceil() as i64 + 1;
            (lo, hi)
        };
        if full {
            // Indices wrap round the sweep.
            let (lo, hi) = span(0.0);
            if hi - lo >= last {
                all
            } else {
                [(lo, hi), (0, -1), (0, -1)]
            }
        } else {
            // The cone may sit just before the first beam, or wrap past
            // the last one; clip each turn of the circle to the sweep.
            let clip = |(lo, hi): (i64, i64)| (lo.max(0), hi.min(last));
            [clip(span(0.0)), clip(span(-TAU)), clip(span(TAU))]
        }
    };
    ranges.into_iter().flat_map(|(lo, hi)| lo..=hi)
}

/// One lidar sweep from the robot at `pose`.
pub fn lidar_scan(
    spec: &LidarSpec,
    world: &World,
    pose: &Pose2D,
    stamp: Duration,
    rng: &mut ChaCha8Rng,
) -> LaserScan {
    let fov = spec.fov_deg.to_radians().min(TAU);
    let n = spec.beams.max(1);
    let full = (fov - TAU).abs() < 1e-9;
    let increment = if full || n == 1 {
        fov / n as f64
    } else {
        fov / (n - 1) as f64
    };
    let angle_min = if full { -PI } else { -fov / 2.0 };
    let cands = candidates(world, pose, spec.range_max);
    // Beam directions by rotating the first one step by step: one sin_cos
    // per 64 beams instead of one per beam, so rounding cannot build up.
    let (si, ci) = increment.sin_cos();
    let mut dirs = Vec::with_capacity(n);
    let (mut dx, mut dy) = (0.0, 0.0);
    for i in 0..n {
        if i % 64 == 0 {
            let (s, c) = (pose.theta + angle_min + increment * i as f64).sin_cos();
            (dx, dy) = (c, s);
        } else {
            (dx, dy) = (dx * ci - dy * si, dx * si + dy * ci);
        }
        dirs.push((dx, dy));
    }
    let mut hits = Vec::with_capacity(n);
    world
        .occupancy
        .rays_from(pose.x, pose.y, &dirs, spec.range_max, &mut hits);
    for c in &cands {
        for k in cone_beams(c, pose.theta + angle_min, increment, n, full) {
            let i = k.rem_euclid(n as i64) as usize;
            let (dx, dy) = dirs[i];
            if dx * c.ux + dy * c.uy < c.cos_half {
                continue;
            }
            if let Some(t) = c.shape.ray(pose.x, pose.y, dx, dy) {
                if t <= spec.range_max && hits[i].is_none_or(|h| t < h) {
                    hits[i] = Some(t);
                }
            }
        }
    }
    let ranges = hits
        .iter()
        .map(|&hit| match hit {
            _ if spec.dropout > 0.0 && rng.gen_bool(spec.dropout.clamp(0.0, 1.0)) => f64::NAN,
            Some(t) => (t + gauss(rng, spec.noise_std)).clamp(spec.range_min, spec.range_max),
            None => f64::INFINITY,
        })
        .collect();
    LaserScan {
        stamp,
        angle_min,
        angle_increment: increment,
        range_min: spec.range_min,
        range_max: spec.range_max,
        ranges,
    }
}

/// Where a camera ray to `(px, py)` meets `shape` first, if it does.
fn sight_hits(shape: &Shape, x: f64, y: f64, px: f64, py: f64) -> Option<(f64, f64, f64)> {
    let (dx, dy) = (px - x, py - y);
    let len = dx.hypot(dy);
    if len < 1e-9 {
        return None;
    }
    let (ux, uy) = (dx / len, dy / len);
    shape.ray(x, y, ux, uy).map(|t| (t, ux, uy))
}

/// Points of `shape` a camera at `(x, y)` may see it by: its centre, and
/// points just inside its outline facing the camera (a box's corners and
/// edge middles, a disc's two flanks).
fn sight_points(shape: &Shape, x: f64, y: f64) -> Vec<(f64, f64)> {
    match *shape {
        Shape::Disc { x: cx, y: cy, r } => {
            let (dx, dy) = (cx - x, cy - y);
            let d = dx.hypot(dy).max(1e-9);
            // Perpendicular to the line of sight, 90% of the way out.
            let (nx, ny) = (-dy / d * 0.9 * r, dx / d * 0.9 * r);
            vec![(cx, cy), (cx + nx, cy + ny), (cx - nx, cy - ny)]
        }
        Shape::Box { pose, hx, hy } => {
            let (cx, cy) = (pose.x, pose.y);
            let (s, c) = pose.theta.sin_cos();
            let mut pts = vec![(cx, cy)];
            for (a, b) in [
                (0.95, 0.95),
                (0.95, -0.95),
                (-0.95, 0.95),
                (-0.95, -0.95),
                (0.95, 0.0),
                (-0.95, 0.0),
                (0.0, 0.95),
                (0.0, -0.95),
            ] {
                let (lx, ly) = (a * hx, b * hy);
                pts.push((cx + c * lx - s * ly, cy + s * lx + c * ly));
            }
            pts
        }
    }
}

/// True if some part of object `k` can be seen from the camera at `pose`
/// with half field of view `half_fov`: along one of its sight lines inside
/// the field of view, neither a wall nor another object nor a person stands
/// in front of where the line meets it.
fn visible(world: &World, k: usize, pose: &Pose2D, half_fov: f64) -> bool {
    let (x, y) = (pose.x, pose.y);
    let shape = &world.objects[k].shape;
    sight_points(shape, x, y).into_iter().any(|(px, py)| {
        let Some((t, ux, uy)) = sight_hits(shape, x, y, px, py) else {
            return false;
        };
        if normalize_angle(uy.atan2(ux) - pose.theta).abs() > half_fov {
            return false;
        }
        if world
            .occupancy
            .ray_dir(x, y, ux, uy, t)
            .is_some_and(|w| w < t)
        {
            return false;
        }
        let others = world
            .objects
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .map(|(_, o)| o.shape)
            .chain(world.people.iter().map(|p| p.shape()));
        others
            .into_iter()
            .all(|o| o.ray(x, y, ux, uy).is_none_or(|u| u >= t))
    })
}

/// One camera frame: every object whose centre is in the field of view and
/// in range and that is not hidden (see [`visible`]), with noise, misses,
/// wrong ids and phantoms as `spec` says. Each object's noise comes from
/// its own stream in `object_rngs` (aligned with `world.objects`), so that
/// two runs that differ in one object differ in nothing else; misses,
/// wrong ids and phantoms come from `rng`.
pub fn camera_frame(
    spec: &CameraSpec,
    world: &World,
    pose: &Pose2D,
    stamp: Duration,
    object_rngs: &mut [ChaCha8Rng],
    rng: &mut ChaCha8Rng,
) -> Detections {
    let half_fov = spec.fov_deg.to_radians() / 2.0;
    let variance = [
        spec.range_std.powi(2),
        spec.bearing_std.powi(2),
        spec.yaw_std.powi(2),
    ];
    let mut objects = Vec::new();
    for (k, o) in world.objects.iter().enumerate() {
        let (dx, dy) = (o.pose.x - pose.x, o.pose.y - pose.y);
        let range = dx.hypot(dy);
        let bearing = normalize_angle(dy.atan2(dx) - pose.theta);
        if range > spec.range_max || bearing.abs() > half_fov || !visible(world, k, pose, half_fov)
        {
            continue;
        }
        let Some(orng) = object_rngs.get_mut(k) else {
            continue;
        };
        // Every visible object draws the same numbers whether or not it is
        // then missed, so its stream stays in step across variants.
        let noise = [
            gauss(orng, spec.range_std),
            gauss(orng, spec.bearing_std),
            gauss(orng, spec.yaw_std),
        ];
        let missed: f64 = orng.gen();
        if missed < spec.miss_probability {
            continue;
        }
        let mut id = o.id;
        if spec.wrong_id_probability > 0.0
            && world.objects.len() > 1
            && rng.gen_bool(spec.wrong_id_probability)
        {
            let other = rng.gen_range(0..world.objects.len() - 1);
            id = world.objects[if other >= k { other + 1 } else { other }].id;
        }
        let label = world
            .objects
            .iter()
            .find(|x| x.id == id)
            .map_or_else(|| o.label.clone(), |x| x.label.clone());
        objects.push(ObjectDetection {
            id,
            label,
            range: (range + noise[0]).max(0.0),
            bearing: normalize_angle(bearing + noise[1]),
            relative_yaw: normalize_angle(o.pose.theta - pose.theta + noise[2]),
            variance,
        });
    }
    if spec.false_positives_per_frame > 0.0 && !world.objects.is_empty() {
        let count = rand_distr::Poisson::new(spec.false_positives_per_frame)
            .map_or(0.0, |p| p.sample(rng)) as usize;
        for _ in 0..count {
            let o = &world.objects[rng.gen_range(0..world.objects.len())];
            objects.push(ObjectDetection {
                id: o.id,
                label: o.label.clone(),
                range: rng.gen_range(0.0..spec.range_max),
                bearing: rng.gen_range(-half_fov..=half_fov),
                relative_yaw: rng.gen_range(-PI..PI),
                variance,
            });
        }
    }
    Detections { stamp, objects }
}

/// Wheel odometry: the robot's motion measured through its wheels with the
/// noise of [`OdometrySpec`], accumulated in the odometry frame (which
/// starts at the robot's start pose, as the origin), with the covariance
/// the robot can compute itself.
///
/// The covariance is propagated from the *measured* wheel travel, never the
/// true motion, by the model's Jacobians (Siegwart et al., eqs. 5.9–5.11):
/// what an EKF on the robot would carry. The reported velocity is the
/// measured one too.
#[derive(Debug, Clone)]
pub struct OdometryModel {
    wheel_base: f64,
    k: [f64; 2],
    pose: Pose2D,
    covariance: Matrix3<f64>,
    twist: Twist,
}

/// The signed travel of the right and left wheels that moves a base with
/// this wheel base from `before` to `after` along one arc.
fn wheel_travel(before: &Pose2D, after: &Pose2D, wheel_base: f64) -> (f64, f64) {
    let (dx, dy) = (after.x - before.x, after.y - before.y);
    let turn = normalize_angle(after.theta - before.theta);
    let chord = dx.hypot(dy);
    let half = 0.5 * turn;
    // Arc length from the chord; backwards when the chord points behind
    // the mid-arc heading.
    let mut arc = if half.abs() > 1e-9 {
        chord * half / half.sin()
    } else {
        chord
    };
    let mid = before.theta + half;
    if dx * mid.cos() + dy * mid.sin() < 0.0 {
        arc = -arc;
    }
    let spread = 0.5 * wheel_base * turn;
    (arc + spread, arc - spread)
}

impl OdometryModel {
    /// Odometry at the origin of its own frame, with no uncertainty yet.
    pub fn new(spec: &OdometrySpec) -> Self {
        Self {
            wheel_base: spec.wheel_base,
            k: spec.variance_per_metre,
            pose: Pose2D::default(),
            covariance: Matrix3::zeros(),
            twist: Twist::default(),
        }
    }

    /// Measures the true motion from `before` to `after`, taken in `dt`
    /// seconds, through the wheels, with noise.
    pub fn integrate(&mut self, before: &Pose2D, after: &Pose2D, dt: f64, rng: &mut ChaCha8Rng) {
        let b = self.wheel_base;
        let (right, left) = wheel_travel(before, after, b);
        let right = right + gauss(rng, (self.k[0] * right.abs()).sqrt());
        let left = left + gauss(rng, (self.k[1] * left.abs()).sqrt());
        let ds = 0.5 * (right + left);
        let dth = (right - left) / b;
        let phi = self.pose.theta + 0.5 * dth;
        let (s, c) = phi.sin_cos();
        let fp = Matrix3::new(1.0, 0.0, -ds * s, 0.0, 1.0, ds * c, 0.0, 0.0, 1.0);
        let q = ds / (2.0 * b);
        let fw = nalgebra::Matrix3x2::new(
            0.5 * c - q * s,
            0.5 * c + q * s,
            0.5 * s + q * c,
            0.5 * s - q * c,
            1.0 / b,
            -1.0 / b,
        );
        let wheels =
            nalgebra::Matrix2::new(self.k[0] * right.abs(), 0.0, 0.0, self.k[1] * left.abs());
        self.covariance = fp * self.covariance * fp.transpose() + fw * wheels * fw.transpose();
        self.pose = Pose2D::new(
            self.pose.x + ds * c,
            self.pose.y + ds * s,
            self.pose.theta + dth,
        );
        if dt > 0.0 {
            self.twist = Twist {
                linear: ds / dt,
                angular: dth / dt,
            };
        }
    }

    /// The odometry message for now.
    pub fn message(&self, stamp: Duration) -> Odometry {
        Odometry {
            stamp,
            pose: self.pose,
            twist: self.twist,
            covariance: self.covariance,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A route with straights, turns on the spot and arcs, sampled at `hz`,
    /// from a start away from the origin.
    fn route(hz: u32) -> Vec<Pose2D> {
        let dt = 1.0 / f64::from(hz);
        let legs = [
            (0.8, 0.0, 4.0),
            (0.0, 1.0, 1.6),
            (0.5, 0.4, 5.0),
            (0.0, -1.2, 1.0),
            (0.7, -0.1, 4.0),
        ];
        let mut pose = Pose2D::new(5.0, -3.0, 0.3);
        let mut out = vec![pose];
        for (v, w, secs) in legs {
            let steps = (secs * f64::from(hz)).round() as usize;
            for _ in 0..steps {
                pose = crate::kinematics::arc(
                    pose,
                    Twist {
                        linear: v,
                        angular: w,
                    },
                    dt,
                );
                out.push(pose);
            }
        }
        out
    }

    /// The odometry's error at the end of `route` in each of `runs` seeded
    /// runs, in the odometry frame, and the mean reported covariance.
    fn end_errors(hz: u32, runs: u64) -> (Vec<nalgebra::Vector3<f64>>, Matrix3<f64>) {
        let poses = route(hz);
        let spec = OdometrySpec::default();
        let truth = poses[0].inverse().compose(&poses[poses.len() - 1]);
        let mut errors = Vec::new();
        let mut reported = Matrix3::zeros();
        for seed in 0..runs {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut odo = OdometryModel::new(&spec);
            for w in poses.windows(2) {
                odo.integrate(&w[0], &w[1], 1.0 / f64::from(hz), &mut rng);
            }
            let m = odo.message(Duration::ZERO);
            errors.push(nalgebra::Vector3::new(
                m.pose.x - truth.x,
                m.pose.y - truth.y,
                normalize_angle(m.pose.theta - truth.theta),
            ));
            reported += m.covariance / runs as f64;
        }
        (errors, reported)
    }

    fn sample_covariance(e: &[nalgebra::Vector3<f64>]) -> Matrix3<f64> {
        let n = e.len() as f64;
        let mean = e.iter().sum::<nalgebra::Vector3<f64>>() / n;
        e.iter()
            .map(|x| (x - mean) * (x - mean).transpose())
            .sum::<Matrix3<f64>>()
            / (n - 1.0)
    }

    #[test]
    fn reported_odometry_covariance_matches_the_error_over_seeded_runs() {
        let (errors, reported) = end_errors(20, 2000);
        let sampled = sample_covariance(&errors);
        for i in 0..3 {
            let rel = (sampled[(i, i)] - reported[(i, i)]).abs() / reported[(i, i)];
            assert!(
                rel < 0.10,
                "axis {i}: sampled {sampled}, reported {reported}"
            );
            for j in 0..i {
                let scale = (reported[(i, i)] * reported[(j, j)]).sqrt();
                let off = (sampled[(i, j)] - reported[(i, j)]).abs() / scale;
                assert!(
                    off < 0.10,
                    "({i}, {j}): sampled {sampled}, reported {reported}"
                );
            }
        }
        // Straight driving has heading error too.
        assert!(sampled[(2, 2)] > 1e-5, "{sampled}");
    }

    #[test]
    fn odometry_error_does_not_depend_on_the_step_rate() {
        let slow = sample_covariance(&end_errors(20, 1500).0);
        let fast = sample_covariance(&end_errors(100, 1500).0);
        for i in 0..3 {
            let rel = (slow[(i, i)] - fast[(i, i)]).abs() / fast[(i, i)];
            assert!(rel < 0.15, "axis {i}: 20 Hz {slow}, 100 Hz {fast}");
        }
    }

    #[test]
    fn odometry_reports_the_measured_velocity_not_the_true_one() {
        let poses = route(20);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut odo = OdometryModel::new(&OdometrySpec::default());
        odo.integrate(&poses[0], &poses[1], 0.05, &mut rng);
        let m = odo.message(Duration::ZERO);
        assert!((m.twist.linear - 0.8).abs() > 1e-9);
        assert!((m.twist.linear - 0.8).abs() < 0.2, "{:?}", m.twist);
    }

    /// Every beam that passes a candidate's cone test is among the beams
    /// `cone_beams` lists, for full sweeps and for partial ones, with
    /// shapes near the sensor, far away, and straddling the sweep's seam.
    #[test]
    fn cone_beams_hold_every_beam_the_cone_covers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let n = rng.gen_range(1..800);
            let fov = if rng.gen_bool(0.5) {
                TAU
            } else {
                rng.gen_range(0.1..TAU)
            };
            let full = (fov - TAU).abs() < 1e-9;
            let increment = if full || n == 1 {
                fov / n as f64
            } else {
                fov / (n - 1) as f64
            };
            let first: f64 = rng.gen_range(-10.0..10.0);
            let shape = Shape::Disc {
                x: rng.gen_range(-5.0..5.0),
                y: rng.gen_range(-5.0..5.0),
                r: rng.gen_range(0.01..2.0),
            };
            // Nothing is out of an infinite range.
            let c = candidate(shape, 0.0, 0.0, f64::INFINITY).unwrap();
            let listed: std::collections::HashSet<usize> =
                cone_beams(&c, first, increment, n, full)
                    .map(|k| k.rem_euclid(n as i64) as usize)
                    .collect();
            for i in 0..n {
                let (s, co) = (first + increment * i as f64).sin_cos();
                if co * c.ux + s * c.uy >= c.cos_half {
                    assert!(
                        listed.contains(&i),
                        "beam {i} of {n} (fov {fov}, first {first}) missed for {c:?}",
                        c = (c.ux, c.uy, c.cos_half)
                    );
                }
            }
        }
    }
}
