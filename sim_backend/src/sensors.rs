//! Sensor models: a 2D lidar, a camera that reports object detections, and
//! wheel odometry with Stage-like errors.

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
        .filter_map(|shape| {
            let (cx, cy) = shape.centre();
            let (dx, dy) = (cx - pose.x, cy - pose.y);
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
        })
        .collect()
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
    let mut walls = Vec::with_capacity(n);
    world
        .occupancy
        .rays_from(pose.x, pose.y, &dirs, spec.range_max, &mut walls);
    let mut ranges = Vec::with_capacity(n);
    for (i, &(dx, dy)) in dirs.iter().enumerate() {
        let mut hit = walls[i];
        for c in &cands {
            if dx * c.ux + dy * c.uy < c.cos_half {
                continue;
            }
            if let Some(t) = c.shape.ray(pose.x, pose.y, dx, dy) {
                if t <= spec.range_max && hit.is_none_or(|h| t < h) {
                    hit = Some(t);
                }
            }
        }
        let r = match hit {
            _ if spec.dropout > 0.0 && rng.gen_bool(spec.dropout.clamp(0.0, 1.0)) => f64::NAN,
            Some(t) => (t + gauss(rng, spec.noise_std)).clamp(spec.range_min, spec.range_max),
            None => f64::INFINITY,
        };
        ranges.push(r);
    }
    LaserScan {
        stamp,
        angle_min,
        angle_increment: increment,
        range_min: spec.range_min,
        range_max: spec.range_max,
        ranges,
    }
}

/// The objects the camera at `pose` sees: within range and field of view,
/// not hidden behind a wall, and not missed.
pub fn camera_frame(
    spec: &CameraSpec,
    world: &World,
    pose: &Pose2D,
    stamp: Duration,
    rng: &mut ChaCha8Rng,
) -> Detections {
    let half_fov = spec.fov_deg.to_radians() / 2.0;
    let mut objects = Vec::new();
    for o in &world.objects {
        let (dx, dy) = (o.pose.x - pose.x, o.pose.y - pose.y);
        let range = dx.hypot(dy);
        let bearing = normalize_angle(dy.atan2(dx) - pose.theta);
        if range > spec.range_max || bearing.abs() > half_fov {
            continue;
        }
        // A wall between the camera and the object's boundary hides it.
        let margin = bounding_radius(&o.shape).min(range);
        let blocked = world
            .occupancy
            .ray(pose.x, pose.y, pose.theta + bearing, range)
            .is_some_and(|t| t < range - margin);
        if blocked {
            continue;
        }
        if spec.miss_probability > 0.0 && rng.gen_bool(spec.miss_probability.clamp(0.0, 1.0)) {
            continue;
        }
        objects.push(ObjectDetection {
            id: o.id,
            label: o.label.clone(),
            range: range + gauss(rng, spec.range_std),
            bearing: normalize_angle(bearing + gauss(rng, spec.bearing_std)),
            relative_yaw: normalize_angle(o.pose.theta - pose.theta + gauss(rng, spec.yaw_std)),
        });
    }
    Detections { stamp, objects }
}

/// Wheel odometry: the true motion of each step, distorted by a fixed bias
/// per axis (Stage's `odom_error`) and by noise proportional to the motion.
#[derive(Debug, Clone)]
pub struct OdometryModel {
    bias: [f64; 3],
    noise: [f64; 3],
    pose: Pose2D,
    variance: [f64; 3],
}

impl OdometryModel {
    /// Draws the biases; odometry starts at the origin of its own frame.
    pub fn new(spec: &OdometrySpec, rng: &mut ChaCha8Rng) -> Self {
        let mut bias = [0.0; 3];
        for (b, e) in bias.iter_mut().zip(spec.bias) {
            *b = if e > 0.0 { rng.gen_range(-e..=e) } else { 0.0 };
        }
        Self {
            bias,
            noise: spec.noise,
            pose: Pose2D::default(),
            variance: [0.0; 3],
        }
    }

    /// Accumulates the true motion from `before` to `after`.
    pub fn integrate(&mut self, before: &Pose2D, after: &Pose2D, rng: &mut ChaCha8Rng) {
        let d = before.inverse().compose(after);
        let step = [d.x, d.y, d.theta];
        let mut noisy = [0.0; 3];
        for k in 0..3 {
            let sd = self.noise[k] * step[k].abs();
            noisy[k] = step[k] * (1.0 + self.bias[k]) + gauss(rng, sd);
            self.variance[k] += sd * sd + (self.bias[k] * step[k]).powi(2);
        }
        self.pose = self
            .pose
            .compose(&Pose2D::new(noisy[0], noisy[1], noisy[2]));
    }

    /// The odometry message for now.
    pub fn message(&self, stamp: Duration, twist: Twist) -> Odometry {
        let mut covariance = Matrix3::zeros();
        for k in 0..3 {
            covariance[(k, k)] = self.variance[k];
        }
        Odometry {
            stamp,
            pose: self.pose,
            twist,
            covariance,
        }
    }
}
