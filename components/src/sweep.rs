//! What every component that reads the lidar needs from a sweep before it
//! uses it: whether it can be read at all, and at most [`MAX_BEAMS`] of its
//! beams.
//!
//! A sweep comes from outside (a simulator, a robot's driver), so nothing
//! bounds how many beams it has or whether its angles are numbers. A
//! component's work is proportional to the beams it reads (a ray traced per
//! beam by the Mapper and AutoMapping, a look-up per beam and particle by
//! MCL, a scan of all beams per control law), so an unbounded sweep would
//! stall a worker or miss a deadline: 10⁶ beams took the Mapper 1.7 s on a
//! worker thread and MCL 7 s. A sweep with more beams is read evenly
//! decimated; at 4096 beams a full turn is sampled every 0.09°, 8 mm at
//! 5 m, finer than any grid map the components use.

use interfaces::messages::LaserScan;

/// The most beams a component reads from one sweep.
pub const MAX_BEAMS: usize = 4096;

/// True when the sweep can be read: its angles are finite, its range
/// limits are finite with `0 ≤ range_min < range_max`, and it has beams.
/// A sweep that is not is no sweep at all: a component that needs the lidar
/// to move safely stops.
pub fn well_formed(scan: &LaserScan) -> bool {
    scan.angle_min.is_finite()
        && scan.angle_increment.is_finite()
        && scan.range_min.is_finite()
        && scan.range_min >= 0.0
        && scan.range_max.is_finite()
        && scan.range_max > scan.range_min
        && !scan.ranges.is_empty()
}

/// True when no beam of the sweep says anything: each is a dropout (NaN)
/// or closer than `range_min` (a covered or dazzled lidar, or one inside
/// an obstacle). A beam with no return (`∞`, or at `range_max`) does say
/// something: free space to the range limit. A controller that steers by
/// the lidar cannot move on a blind sweep.
pub fn blind(scan: &LaserScan) -> bool {
    beams(scan, 1).all(|(_, r)| r.is_nan() || r < scan.range_min)
}

/// The step between the beams read from a sweep of `n`: 1 up to
/// [`MAX_BEAMS`], then whatever keeps them within it.
pub fn stride(n: usize) -> usize {
    n.div_ceil(MAX_BEAMS).max(1)
}

/// The beams read from `scan`, as (index, range): every one up to
/// [`MAX_BEAMS`], evenly decimated beyond; at least every `step`-th.
pub fn beams(scan: &LaserScan, step: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
    let step = step.max(stride(scan.ranges.len()));
    scan.ranges.iter().copied().enumerate().step_by(step)
}

/// The returns of `scan` no further than `range`, as points in the robot
/// frame: what a collision check follows an arc against. Dropouts, returns
/// too close to measure and beams with no return are left out.
pub fn returns_within(scan: &LaserScan, range: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
    beams(scan, 1)
        .filter(move |&(_, r)| r.is_finite() && r >= scan.range_min && r <= range)
        .map(|(k, r)| {
            let b = scan.bearing(k);
            (r * b.cos(), r * b.sin())
        })
}

/// Where a robot at the origin of its frame is after `t` seconds of
/// linear speed `v` and turn rate `w`, on the arc they make.
pub fn arc_point(v: f64, w: f64, t: f64) -> (f64, f64) {
    if w.abs() < 1e-9 {
        (v * t, 0.0)
    } else {
        let th = w * t;
        (v / w * th.sin(), v / w * (1.0 - th.cos()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn scan(n: usize) -> LaserScan {
        LaserScan {
            stamp: Duration::ZERO,
            angle_min: -3.0,
            angle_increment: 6.0 / n as f64,
            range_min: 0.05,
            range_max: 10.0,
            ranges: vec![1.0; n],
        }
    }

    #[test]
    fn a_sweep_of_a_million_beams_is_read_as_at_most_max_beams() {
        assert_eq!(beams(&scan(360), 1).count(), 360);
        assert_eq!(beams(&scan(360), 6).count(), 60);
        assert_eq!(beams(&scan(MAX_BEAMS), 1).count(), MAX_BEAMS);
        let n = beams(&scan(1_000_000), 1).count();
        assert!(n <= MAX_BEAMS && n > MAX_BEAMS / 2, "{n}");
        assert_eq!(beams(&scan(10), usize::MAX).count(), 1);
    }

    #[test]
    fn a_sweep_without_beams_or_with_non_finite_angles_or_limits_is_not_well_formed() {
        assert!(well_formed(&scan(1)));
        assert!(!well_formed(&scan(0)));
        for bad in [
            |s: &mut LaserScan| s.angle_increment = f64::NAN,
            |s: &mut LaserScan| s.angle_min = f64::INFINITY,
            |s: &mut LaserScan| s.range_min = -1.0,
            |s: &mut LaserScan| s.range_min = f64::NAN,
            |s: &mut LaserScan| s.range_max = f64::INFINITY,
            |s: &mut LaserScan| s.range_max = 0.0,
        ] {
            let mut s = scan(10);
            bad(&mut s);
            assert!(!well_formed(&s), "{s:?}");
        }
    }

    #[test]
    fn a_sweep_of_dropouts_and_too_close_returns_is_blind_and_one_of_no_returns_is_not() {
        let mut s = scan(4);
        s.ranges = vec![f64::NAN, 0.01, 0.0, f64::NAN];
        assert!(blind(&s));
        s.ranges[2] = f64::INFINITY;
        assert!(!blind(&s), "a beam with no return sees free space");
        s.ranges = vec![f64::INFINITY; 4];
        assert!(!blind(&s));
        s.ranges[0] = 3.0;
        assert!(!blind(&s));
    }
}
