//! Exact ray and overlap tests against the shapes in the world: discs
//! (people, round objects) and boxes (furniture), in the map frame.

use interfaces::geometry::Pose2D;
use interfaces::maps::Footprint;

/// A shape placed in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A disc.
    Disc {
        /// Centre x.
        x: f64,
        /// Centre y.
        y: f64,
        /// Radius.
        r: f64,
    },
    /// A box: centre, heading, and half extents along its own axes.
    Box {
        /// Pose of the centre.
        pose: Pose2D,
        /// Half the length (own x axis).
        hx: f64,
        /// Half the width (own y axis).
        hy: f64,
    },
}

impl Shape {
    /// The shape of `footprint` at `pose`.
    pub fn placed(footprint: Footprint, pose: Pose2D) -> Self {
        match footprint {
            Footprint::Disc { radius } => Shape::Disc {
                x: pose.x,
                y: pose.y,
                r: radius,
            },
            Footprint::Box { length, width } => Shape::Box {
                pose,
                hx: length / 2.0,
                hy: width / 2.0,
            },
        }
    }

    /// Distance along the ray from `(ox, oy)` in unit direction `(dx, dy)` to
    /// the shape's boundary; 0 when the origin is inside.
    pub fn ray(&self, ox: f64, oy: f64, dx: f64, dy: f64) -> Option<f64> {
        match *self {
            Shape::Disc { x, y, r } => ray_disc(ox - x, oy - y, dx, dy, r),
            Shape::Box { pose, hx, hy } => {
                let (s, c) = pose.theta.sin_cos();
                let (px, py) = (ox - pose.x, oy - pose.y);
                // Into the box's frame.
                let (lx, ly) = (c * px + s * py, -s * px + c * py);
                let (ldx, ldy) = (c * dx + s * dy, -s * dx + c * dy);
                ray_box(lx, ly, ldx, ldy, hx, hy)
            }
        }
    }

    /// True when a disc of radius `r` at `(px, py)` overlaps the shape.
    pub fn overlaps_disc(&self, px: f64, py: f64, r: f64) -> bool {
        match *self {
            Shape::Disc { x, y, r: rs } => (px - x).hypot(py - y) < r + rs,
            Shape::Box { pose, hx, hy } => {
                let (s, c) = pose.theta.sin_cos();
                let (qx, qy) = (px - pose.x, py - pose.y);
                let (lx, ly) = (c * qx + s * qy, -s * qx + c * qy);
                let ex = (lx.abs() - hx).max(0.0);
                let ey = (ly.abs() - hy).max(0.0);
                ex.hypot(ey) < r
            }
        }
    }

    /// The shape's centre.
    pub fn centre(&self) -> (f64, f64) {
        match *self {
            Shape::Disc { x, y, .. } => (x, y),
            Shape::Box { pose, .. } => (pose.x, pose.y),
        }
    }
}

/// Ray from `o` (relative to the disc centre) along unit `d` against a disc.
fn ray_disc(ox: f64, oy: f64, dx: f64, dy: f64, r: f64) -> Option<f64> {
    let b = ox * dx + oy * dy;
    let c = ox * ox + oy * oy - r * r;
    if c <= 0.0 {
        return Some(0.0);
    }
    if b > 0.0 {
        return None;
    }
    let disc = b * b - c;
    (disc >= 0.0).then(|| -b - disc.sqrt())
}

/// Slab test against the axis-aligned box [−hx, hx] × [−hy, hy].
fn ray_box(ox: f64, oy: f64, dx: f64, dy: f64, hx: f64, hy: f64) -> Option<f64> {
    if ox.abs() <= hx && oy.abs() <= hy {
        return Some(0.0);
    }
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for (o, d, h) in [(ox, dx, hx), (oy, dy, hy)] {
        if d.abs() < 1e-300 {
            if o.abs() > h {
                return None;
            }
        } else {
            let (a, b) = ((-h - o) / d, (h - o) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1 && t0 >= 0.0).then_some(t0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_a_disc_at_the_near_side() {
        let d = Shape::Disc {
            x: 5.0,
            y: 0.0,
            r: 1.0,
        };
        assert!((d.ray(0.0, 0.0, 1.0, 0.0).unwrap() - 4.0).abs() < 1e-12);
        // Grazing at y = 0.6: 5 - sqrt(1 - 0.36) = 4.2.
        assert!((d.ray(0.0, 0.6, 1.0, 0.0).unwrap() - 4.2).abs() < 1e-12);
        assert_eq!(d.ray(0.0, 1.5, 1.0, 0.0), None);
        assert_eq!(d.ray(0.0, 0.0, -1.0, 0.0), None);
        assert_eq!(d.ray(5.0, 0.2, 1.0, 0.0), Some(0.0));
    }

    #[test]
    fn ray_hits_a_turned_box_on_its_face() {
        // A 2 × 1 box at (4, 0) turned 90°: its long side now spans y.
        let b = Shape::Box {
            pose: Pose2D::new(4.0, 0.0, std::f64::consts::FRAC_PI_2),
            hx: 1.0,
            hy: 0.5,
        };
        assert!((b.ray(0.0, 0.0, 1.0, 0.0).unwrap() - 3.5).abs() < 1e-12);
        assert!((b.ray(0.0, 0.9, 1.0, 0.0).unwrap() - 3.5).abs() < 1e-12);
        assert_eq!(b.ray(0.0, 1.1, 1.0, 0.0), None);
        // Diagonal onto the corner region: hits the face x = 3.5 at y = 0.5.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let t = b.ray(3.0, 0.0, s, s).unwrap();
        assert!((t - 0.5 / s).abs() < 1e-12, "{t}");
    }

    #[test]
    fn disc_overlap_with_a_box_uses_the_nearest_point() {
        let b = Shape::Box {
            pose: Pose2D::new(0.0, 0.0, 0.0),
            hx: 1.0,
            hy: 1.0,
        };
        assert!(b.overlaps_disc(1.2, 0.0, 0.25));
        assert!(!b.overlaps_disc(1.3, 0.0, 0.25));
        // Near the corner the distance is diagonal: (0.2, 0.2) → 0.283.
        assert!(!b.overlaps_disc(1.2, 1.2, 0.28));
        assert!(b.overlaps_disc(1.2, 1.2, 0.29));
    }
}
