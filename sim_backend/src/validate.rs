//! The checks a scenario's values pass before anything is built from them.
//!
//! Everything here can be decided from the file alone; what needs the map
//! (off the map, inside a wall, the robot inside an object) is checked in
//! [`crate::Simulator::new`]. A value that would panic later, hang a sensor
//! loop or silently mean something else (a NaN yaw, a probability of 1.5,
//! zero beams) is an error naming the file and the key.

use std::collections::HashSet;
use std::path::Path;

use crate::scenario::{Scenario, ScenarioError};

/// The most beams a sweep may have: a real 2D lidar has a few thousand.
pub const MAX_BEAMS: usize = 20_000;

/// The largest mean number of false detections per camera frame.
pub const MAX_FALSE_POSITIVES: f64 = 20.0;

/// The fastest control rate: a real base takes commands at tens of Hz.
pub const MAX_CONTROL_HZ: u32 = 1000;

/// Robot and people sizes, metres: a body smaller than a centimetre or
/// larger than a lorry is a typo, and one too small makes collision checks
/// along a step unbounded.
pub const SIZE_RANGE: (f64, f64) = (0.01, 10.0);

/// The fastest a person walks or runs, m/s.
pub const MAX_PERSON_SPEED: f64 = 10.0;

fn within(
    path: &Path,
    key: &str,
    v: f64,
    (lo, hi): (f64, f64),
    unit: &str,
) -> Result<(), ScenarioError> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(
            path,
            key,
            format!("must be between {lo} and {hi} {unit}, got {v}"),
        ))
    }
}

fn invalid(path: &Path, key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        path: path.to_path_buf(),
        key: key.into(),
        message: message.into(),
    }
}

/// A finite number, or an error for `key`.
fn finite(path: &Path, key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(
            path,
            key,
            format!("must be a finite number, got {v}"),
        ))
    }
}

fn positive(path: &Path, key: &str, v: f64) -> Result<(), ScenarioError> {
    if finite(path, key, v)? > 0.0 {
        Ok(())
    } else {
        Err(invalid(path, key, format!("must be positive, got {v}")))
    }
}

fn not_negative(path: &Path, key: &str, v: f64) -> Result<(), ScenarioError> {
    if finite(path, key, v)? >= 0.0 {
        Ok(())
    } else {
        Err(invalid(path, key, format!("must not be negative, got {v}")))
    }
}

fn probability(path: &Path, key: &str, v: f64) -> Result<(), ScenarioError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(
            path,
            key,
            format!("must be a probability between 0 and 1, got {v}"),
        ))
    }
}

fn field_of_view(path: &Path, key: &str, v: f64) -> Result<(), ScenarioError> {
    if v > 0.0 && v <= 360.0 {
        Ok(())
    } else {
        Err(invalid(
            path,
            key,
            format!("must be an angle above 0 and at most 360 degrees, got {v}"),
        ))
    }
}

/// Checks every value that does not need the map.
pub(crate) fn check_values(s: &Scenario, path: &Path) -> Result<(), ScenarioError> {
    for (key, hz) in [
        ("rates.lidar_hz", s.rates.lidar_hz),
        ("rates.camera_hz", s.rates.camera_hz),
        ("rates.odometry_hz", s.rates.odometry_hz),
    ] {
        if hz == 0 {
            return Err(invalid(path, key, "must be at least 1 Hz"));
        }
    }
    if s.rates.control_hz > MAX_CONTROL_HZ {
        return Err(invalid(
            path,
            "rates.control_hz",
            format!(
                "must be at most {MAX_CONTROL_HZ} Hz, got {}",
                s.rates.control_hz
            ),
        ));
    }
    finite(path, "robot.start", s.robot.start[2])?;
    within(path, "robot.radius", s.robot.radius, SIZE_RANGE, "m")?;
    // A step must turn less than a quarter turn, or the base's motion over
    // the step is ambiguous (and odometry folds it back).
    if s.rates.control_hz > 0 {
        let turn = s.robot.limits.max_angular / f64::from(s.rates.control_hz);
        if turn > std::f64::consts::FRAC_PI_2 {
            return Err(invalid(
                path,
                "robot.limits.max_angular",
                format!(
                    "turns {turn:.2} rad in one control step at {} Hz; at most π/2 (raise rates.control_hz or lower the limit)",
                    s.rates.control_hz
                ),
            ));
        }
    }
    let l = &s.lidar;
    if !(1..=MAX_BEAMS).contains(&l.beams) {
        return Err(invalid(
            path,
            "lidar.beams",
            format!("must be between 1 and {MAX_BEAMS}, got {}", l.beams),
        ));
    }
    field_of_view(path, "lidar.fov_deg", l.fov_deg)?;
    not_negative(path, "lidar.range_min", l.range_min)?;
    positive(path, "lidar.range_max", l.range_max)?;
    if l.range_min >= l.range_max {
        return Err(invalid(
            path,
            "lidar.range_min",
            format!(
                "must be below lidar.range_max ({}), got {}",
                l.range_max, l.range_min
            ),
        ));
    }
    not_negative(path, "lidar.noise_std", l.noise_std)?;
    probability(path, "lidar.dropout", l.dropout)?;
    let c = &s.camera;
    field_of_view(path, "camera.fov_deg", c.fov_deg)?;
    positive(path, "camera.range_max", c.range_max)?;
    not_negative(path, "camera.range_std", c.range_std)?;
    not_negative(path, "camera.bearing_std", c.bearing_std)?;
    not_negative(path, "camera.yaw_std", c.yaw_std)?;
    probability(path, "camera.miss_probability", c.miss_probability)?;
    probability(path, "camera.wrong_id_probability", c.wrong_id_probability)?;
    if !(0.0..=MAX_FALSE_POSITIVES).contains(&c.false_positives_per_frame) {
        return Err(invalid(
            path,
            "camera.false_positives_per_frame",
            format!(
                "must be a mean count between 0 and {MAX_FALSE_POSITIVES}, got {}",
                c.false_positives_per_frame
            ),
        ));
    }
    within(
        path,
        "odometry.wheel_base",
        s.odometry.wheel_base,
        SIZE_RANGE,
        "m",
    )?;
    for (k, v) in s.odometry.variance_per_metre.iter().enumerate() {
        within(
            path,
            &format!("odometry.variance_per_metre[{k}]"),
            *v,
            (0.0, 1.0),
            "m²/m",
        )?;
    }
    for (i, o) in s.objects.iter().enumerate() {
        finite(path, &format!("objects[{i}].pose"), o.pose[2])?;
        if let Some(r) = o.disc {
            within(path, &format!("objects[{i}].disc"), r, SIZE_RANGE, "m")?;
        }
        if let Some([len, w]) = o.box_ {
            within(path, &format!("objects[{i}].box"), len, SIZE_RANGE, "m")?;
            within(path, &format!("objects[{i}].box"), w, SIZE_RANGE, "m")?;
        }
    }
    let mut ids = HashSet::new();
    for (i, p) in s.people.iter().enumerate() {
        if !ids.insert(p.id) {
            return Err(invalid(
                path,
                format!("people[{i}].id"),
                format!("id {} is used twice", p.id),
            ));
        }
        within(
            path,
            &format!("people[{i}].radius"),
            p.radius,
            SIZE_RANGE,
            "m",
        )?;
        within(
            path,
            &format!("people[{i}].speed"),
            p.speed,
            (0.0, MAX_PERSON_SPEED),
            "m/s",
        )?;
        if p.waypoints.as_ref().is_some_and(|w| w.is_empty()) {
            return Err(invalid(
                path,
                format!("people[{i}].waypoints"),
                "needs at least one waypoint",
            ));
        }
        if let Some(rw) = &p.random {
            let [x0, y0, x1, y1] = rw.area;
            if !(x0 < x1 && y0 < y1) {
                return Err(invalid(
                    path,
                    format!("people[{i}].random.area"),
                    "must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1",
                ));
            }
        }
        if let Some(g) = &p.go_to {
            not_negative(path, &format!("people[{i}].go_to.at"), g.at)?;
        }
    }
    for (i, g) in s.goals.iter().enumerate() {
        finite(path, &format!("goals[{i}].pose"), g.pose[2])?;
        positive(path, &format!("goals[{i}].tolerance"), g.tolerance)?;
    }
    check_events(s, path)
}

/// Events in time order: a region opens only after it was closed.
fn check_events(s: &Scenario, path: &Path) -> Result<(), ScenarioError> {
    let mut order: Vec<usize> = (0..s.events.len()).collect();
    order.sort_by(|a, b| s.events[*a].at.total_cmp(&s.events[*b].at));
    for (i, r) in s.stale_map_closed.iter().enumerate() {
        if !(r.min[0] < r.max[0] && r.min[1] < r.max[1]) {
            return Err(invalid(
                path,
                format!("stale_map_closed[{i}]"),
                "`min` must lie below and left of `max`",
            ));
        }
    }
    let mut closed = HashSet::new();
    for i in order {
        let e = &s.events[i];
        if let Some(m) = &e.move_object {
            finite(path, &format!("events[{i}].move_object.pose"), m.pose[2])?;
        }
        if let Some(r) = &e.close_region {
            if r.name.is_empty() || r.name.chars().any(char::is_control) {
                return Err(invalid(
                    path,
                    format!("events[{i}].close_region.name"),
                    "must be a non-empty name without control characters",
                ));
            }
            if !(r.min[0] < r.max[0] && r.min[1] < r.max[1]) {
                return Err(invalid(
                    path,
                    format!("events[{i}].close_region"),
                    "`min` must lie below and left of `max`",
                ));
            }
            closed.insert(r.name.as_str());
        }
        if let Some(name) = &e.open_region {
            if !closed.contains(name.as_str()) {
                return Err(invalid(
                    path,
                    format!("events[{i}].open_region"),
                    format!("no region `{name}` was closed before {} s", e.at),
                ));
            }
        }
    }
    Ok(())
}
