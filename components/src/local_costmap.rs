//! The controller's local costmap: a rolling window round the robot with an
//! obstacle layer that marks and clears by ray tracing, as Nav2's local
//! costmap has it (`rolling_window: true`, an obstacle layer; the
//! inflation is the collision check's: contact is the footprint).
//!
//! The planner's costmap (the grid map and the Mapper's layer) covers the
//! whole map and remembers what it saw for the route; this one covers the
//! few metres the controller's commands can reach in their horizon, and
//! remembers what the lidar saw there a moment ago and does not see now:
//! a return lost in a dropout, below the lidar's minimum range, or hidden
//! behind a person who stepped in front of it. Each marked cell keeps the
//! return that marked it (not only the cell), so that the collision check
//! measures to the surface, as it does to the sweep's own returns, and a
//! wall the robot passes 2 cm beyond contact does not move a cell's width
//! nearer.
//!
//! A marked cell is cleared when a beam passes through it, within the
//! clearing range; the window moves with the robot, and what falls off
//! its edge is forgotten. [`LocalCostmap::clear`] empties it (Nav2's
//! `ClearEntireCostmap` on the local costmap).

use interfaces::geometry::Pose2D;
use interfaces::maps::GridMap;
use interfaces::messages::LaserScan;

/// How the local costmap is made: a part of `[mobile.auto_move]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalCostmapConfig {
    /// The window's side, metres.
    pub size_m: f64,
    /// Its cells' side, metres.
    pub resolution: f64,
    /// Returns further than this mark nothing, metres.
    pub obstacle_max_range_m: f64,
    /// Beams clear the cells they cross up to this far, metres.
    pub raytrace_max_range_m: f64,
}

impl Default for LocalCostmapConfig {
    /// Nav2's local costmap: 3 m square at 5 cm, marking to 2.5 m and
    /// clearing to 3 m.
    fn default() -> Self {
        Self {
            size_m: 4.0,
            resolution: 0.05,
            obstacle_max_range_m: 2.5,
            raytrace_max_range_m: 3.0,
        }
    }
}

/// The rolling window.
#[derive(Debug, Clone)]
pub struct LocalCostmap {
    config: LocalCostmapConfig,
    /// The window as a grid (its cells' values unused): its origin is
    /// the window's lower-left corner in the map frame.
    window: GridMap,
    /// The return that marked each cell, map frame.
    marks: Vec<Option<(f64, f64)>>,
    /// The marked cells, so that a look-up costs what is marked.
    marked: Vec<usize>,
}

impl LocalCostmap {
    /// An empty window of `config`'s size, centred on the map origin
    /// until the first sweep.
    pub fn new(config: LocalCostmapConfig) -> Self {
        let res = if config.resolution.is_finite() && config.resolution > 0.0 {
            config.resolution
        } else {
            0.05
        };
        let side = if config.size_m.is_finite() && config.size_m > 0.0 {
            ((config.size_m / res).ceil() as usize).clamp(2, 2048)
        } else {
            80
        };
        let window = GridMap::unknown(side, side, res, Pose2D::default());
        Self {
            config,
            marks: vec![None; side * side],
            marked: Vec::new(),
            window,
        }
    }

    /// Forgets everything it saw.
    pub fn clear(&mut self) {
        for &i in &self.marked {
            self.marks[i] = None;
        }
        self.marked.clear();
    }

    /// Moves the window to be centred on `(x, y)` (to the nearest cell),
    /// keeping what it saw that is still inside.
    fn centre_on(&mut self, x: f64, y: f64) {
        let res = self.window.resolution;
        let half = 0.5 * self.window.width as f64 * res;
        let ox = ((x - half) / res).floor() * res;
        let oy = ((y - half) / res).floor() * res;
        if ox == self.window.origin.x && oy == self.window.origin.y {
            return;
        }
        self.window.origin = Pose2D::new(ox, oy, 0.0);
        let kept: Vec<(f64, f64)> = self.marked.iter().filter_map(|&i| self.marks[i]).collect();
        self.clear();
        for p in kept {
            if let Some((c, r)) = self.window.world_to_cell(p.0, p.1) {
                self.mark(r * self.window.width + c, p);
            }
        }
    }

    fn mark(&mut self, i: usize, p: (f64, f64)) {
        if self.marks[i].is_none() {
            self.marked.push(i);
        }
        self.marks[i] = Some(p);
    }

    /// Adds a sweep taken from the robot at `pose` (map frame): each beam
    /// clears what it crosses within the clearing range and marks where
    /// it ends within the marking range. A pose that is not finite, or a
    /// sweep that is not [well formed](crate::sweep::well_formed), adds
    /// nothing.
    pub fn integrate(&mut self, scan: &LaserScan, pose: Pose2D) {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return;
        }
        if !crate::sweep::well_formed(scan) {
            return;
        }
        self.centre_on(pose.x, pose.y);
        let o = self.window.to_grid(pose.x, pose.y);
        let cells_per_m = 1.0 / self.window.resolution;
        let (w, h) = (self.window.width, self.window.height);
        let mut hits = Vec::new();
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let returned = range.is_finite() && range < scan.range_max;
            let reach = if returned { range } else { scan.range_max };
            let b = pose.theta + scan.bearing(k);
            let (s, c) = b.sin_cos();
            let cleared = reach.min(self.config.raytrace_max_range_m) * cells_per_m;
            // Short of the return by half a cell: the cell it lies in is
            // the surface's.
            let upto = (cleared - 0.5).max(0.0);
            let end = (o.0 + upto * c, o.1 + upto * s);
            let marks = &mut self.marks;
            self.window.walk_segment(o, end, |_, i| {
                marks[i] = None;
            });
            if returned && range <= self.config.obstacle_max_range_m {
                let p = (pose.x + range * c, pose.y + range * s);
                if let Some((col, row)) = self.window.world_to_cell(p.0, p.1) {
                    if col < w && row < h {
                        hits.push((row * w + col, p));
                    }
                }
            }
        }
        self.marked.retain(|&i| self.marks[i].is_some());
        for (i, p) in hits {
            self.mark(i, p);
        }
    }

    /// The returns it remembers within `radius` of `(x, y)`, map frame.
    pub fn returns_near(
        &self,
        x: f64,
        y: f64,
        radius: f64,
    ) -> impl Iterator<Item = (f64, f64)> + '_ {
        let r2 = radius * radius;
        self.marked
            .iter()
            .filter_map(|&i| self.marks[i])
            .filter(move |&(px, py)| (px - x) * (px - x) + (py - y) * (py - y) <= r2)
    }

    /// How many cells are marked.
    pub fn marked(&self) -> usize {
        self.marked.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn sweep(ranges: Vec<f64>) -> LaserScan {
        let n = ranges.len();
        LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / n as f64,
            range_min: 0.05,
            range_max: 12.0,
            ranges,
        }
    }

    /// A sweep of 360 beams seeing a wall 1 m ahead across ±10°.
    fn wall_ahead(at: f64) -> LaserScan {
        let mut r = vec![f64::INFINITY; 360];
        for k in 170..=190 {
            r[k] = at;
        }
        sweep(r)
    }

    #[test]
    fn what_was_seen_is_kept_until_a_beam_passes_through_it() {
        let mut lc = LocalCostmap::new(LocalCostmapConfig::default());
        let pose = Pose2D::new(3.0, 2.0, 0.0);
        lc.integrate(&wall_ahead(1.0), pose);
        let near: Vec<_> = lc.returns_near(4.0, 2.0, 0.1).collect();
        assert!(!near.is_empty(), "marked where the wall is");
        // Exact returns, not cell centres.
        assert!(near
            .iter()
            .any(|p| (p.0 - 4.0).abs() < 1e-9 && (p.1 - 2.0).abs() < 1e-9));
        // A sweep of dropouts says nothing: the wall is remembered.
        lc.integrate(&sweep(vec![f64::NAN; 360]), pose);
        assert!(lc.returns_near(4.0, 2.0, 0.1).next().is_some());
        // The wall is gone and the beams reach past it: cleared.
        lc.integrate(&wall_ahead(2.0), pose);
        assert!(lc.returns_near(4.0, 2.0, 0.1).next().is_none());
        assert!(lc.returns_near(5.0, 2.0, 0.1).next().is_some());
        lc.clear();
        assert_eq!(lc.marked(), 0);
    }

    #[test]
    fn the_window_rolls_with_the_robot_and_forgets_what_it_leaves_behind() {
        let mut lc = LocalCostmap::new(LocalCostmapConfig::default());
        lc.integrate(&wall_ahead(1.0), Pose2D::new(3.0, 2.0, 0.0));
        // 1 m on, facing away: the wall behind is still inside the window.
        let mut none = sweep(vec![f64::INFINITY; 360]);
        none.ranges[0] = f64::NAN;
        let away = Pose2D::new(3.5, 2.0, std::f64::consts::PI);
        let mut ahead_only = vec![f64::NAN; 360];
        ahead_only[180] = 0.3;
        lc.integrate(&sweep(ahead_only.clone()), away);
        assert!(lc.returns_near(4.0, 2.0, 0.1).next().is_some());
        // 10 m away: it fell off the edge.
        lc.integrate(
            &sweep(ahead_only),
            Pose2D::new(13.0, 2.0, std::f64::consts::PI),
        );
        assert!(lc.returns_near(4.0, 2.0, 0.1).next().is_none());
    }

    #[test]
    fn far_returns_mark_nothing_and_hostile_input_changes_nothing() {
        let mut lc = LocalCostmap::new(LocalCostmapConfig::default());
        lc.integrate(&wall_ahead(2.8), Pose2D::new(0.0, 0.0, 0.0));
        assert_eq!(lc.marked(), 0, "beyond the 2.5 m marking range");
        lc.integrate(&wall_ahead(1.0), Pose2D::new(f64::NAN, 0.0, 0.0));
        let mut broken = wall_ahead(1.0);
        broken.angle_increment = f64::NAN;
        lc.integrate(&broken, Pose2D::default());
        assert_eq!(lc.marked(), 0);
        // Settings that are not numbers make a small window, not a panic.
        let odd = LocalCostmap::new(LocalCostmapConfig {
            size_m: f64::NAN,
            resolution: -1.0,
            ..LocalCostmapConfig::default()
        });
        assert_eq!(odd.marked(), 0);
    }
}
