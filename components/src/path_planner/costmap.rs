//! The planner's costmap: the grid map, plus what the Mapper's probability
//! map says is an obstacle, inflated the way Nav2's inflation layer does.
//!
//! Every cell gets a cost from 0 to 255:
//!
//! - [`LETHAL`] (254): an obstacle;
//! - [`INSCRIBED`] (253): the robot's centre here would put its footprint
//!   on an obstacle: within the robot radius of the obstacle cell's edge
//!   (its centre's distance less half a cell), the only cost besides
//!   [`LETHAL`] that the planner will not enter, as in Nav2;
//! - 1..=252: within the inflation radius, `252·exp(−k·(d − r))` for a cell
//!   `d` metres from the nearest obstacle, with `r` the robot radius and `k`
//!   the cost scaling factor: the planner prefers to keep its distance;
//! - 0: free and clear;
//! - [`UNKNOWN_COST`] (255): unknown, when unknown space is not to be
//!   entered.
//!
//! Distances come from an exact Euclidean distance transform (Felzenszwalb
//! & Huttenlocher), so the inflation is a true circle at every scale.
//!
//! The grid is stored with a one-cell lethal border, so the search never
//! needs a bounds check; the border is inflated as any obstacle is (as
//! Nav2 keeps a footprint within the costmap's bounds).

use interfaces::maps::{Cell, GridMap, ProbabilityMap, UNKNOWN};

/// An obstacle.
pub const LETHAL: u8 = 254;
/// Within the robot radius of an obstacle.
pub const INSCRIBED: u8 = 253;
/// Unknown space that is not to be entered.
pub const UNKNOWN_COST: u8 = 255;
/// The highest cost a cell the robot may cross can have.
pub const MAX_TRAVERSABLE: u8 = 252;

/// How the costmap is made from the maps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inflation {
    /// The robot's radius, metres: cells this close to an obstacle are
    /// [`INSCRIBED`].
    pub robot_radius: f64,
    /// How far cost spreads from obstacles, metres.
    pub inflation_radius: f64,
    /// How fast the cost falls off beyond the robot radius, 1/m.
    pub cost_scaling_factor: f64,
    /// Grid cells above this occupancy (0..=100) are obstacles.
    pub occupied_threshold: i8,
    /// Unknown cells are not to be entered (else they count as free).
    pub unknown_is_obstacle: bool,
    /// Probability-map cells whose obstacle probability is above this are
    /// obstacles too.
    pub probability_threshold: f64,
}

impl Default for Inflation {
    fn default() -> Self {
        Self {
            robot_radius: 0.25,
            inflation_radius: 0.55,
            cost_scaling_factor: 10.0,
            occupied_threshold: 50,
            unknown_is_obstacle: true,
            probability_threshold: 0.65,
        }
    }
}

/// Nav2's inflation cost of a free cell `d` metres from the nearest
/// obstacle cell's edge, for a robot of radius `robot`, inflation radius
/// `infl` and cost scaling factor `k`.
fn inflated_cost(d: f64, robot: f64, infl: f64, k: f64) -> u8 {
    if d < robot {
        INSCRIBED
    } else if d <= infl {
        let v = f64::from(MAX_TRAVERSABLE) * (-k * (d - robot)).exp();
        v.round().clamp(0.0, f64::from(MAX_TRAVERSABLE)) as u8
    } else {
        0
    }
}

/// A costmap over a grid map's cells.
#[derive(Debug, Clone)]
pub struct Costmap {
    /// Cells per row, without the border.
    pub width: usize,
    /// Rows, without the border.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// Lower-left corner of cell (0, 0), as in the grid map.
    pub origin: interfaces::geometry::Pose2D,
    /// Costs with a one-cell [`LETHAL`] border: row-major, `(width + 2)`
    /// per row.
    pub(crate) cost: Vec<u8>,
}

impl Costmap {
    /// The costmap of `grid`, with the obstacles of `probability` (the
    /// Mapper's, of the same cells) added when given.
    pub fn build(
        grid: &GridMap,
        probability: Option<&ProbabilityMap>,
        inflation: &Inflation,
    ) -> Self {
        let (w, h) = (grid.width, grid.height);
        // A grid that is not one (fewer cells than its size, values outside
        // −1 and 0..=100) is read safely: a missing or invalid cell is an
        // obstacle. Such cells were free before: the planner drove through
        // what the map did not say.
        let mut obstacle = vec![true; w * h];
        let mut unknown = vec![false; w * h];
        for (i, &v) in grid.cells.iter().enumerate().take(w * h) {
            if v == UNKNOWN {
                unknown[i] = true;
                obstacle[i] = false;
            } else {
                obstacle[i] = !(0..=100).contains(&v) || v > inflation.occupied_threshold;
            }
        }
        if let Some(p) = probability.filter(|p| p.width == w && p.height == h) {
            for r in 0..h {
                for c in 0..w {
                    if p.p_occupied((c, r)) > inflation.probability_threshold {
                        obstacle[r * w + c] = true;
                        unknown[r * w + c] = false;
                    }
                }
            }
        }
        Self::from_masks(
            (w, h),
            grid.resolution,
            grid.origin,
            (&obstacle, &unknown),
            inflation,
            true,
        )
    }

    /// The costmap of a `w × h` grid whose obstacle and unknown cells are
    /// given, inflated, and with the map's edge inflated too if `edge`.
    fn from_masks(
        (w, h): (usize, usize),
        res: f64,
        origin: interfaces::geometry::Pose2D,
        (obstacle, unknown): (&[bool], &[bool]),
        inflation: &Inflation,
        edge: bool,
    ) -> Self {
        let dist = interfaces::maps::distance::distance_transform(obstacle, w, h);
        let (robot, infl, k) = (
            inflation.robot_radius,
            inflation.inflation_radius.max(inflation.robot_radius),
            inflation.cost_scaling_factor,
        );
        let stride = w + 2;
        let mut cost = vec![LETHAL; stride * (h + 2)];
        for r in 0..h {
            for c in 0..w {
                let i = r * w + c;
                // The map's edge is an obstacle too, as the stored border
                // is: the robot's footprint may no more leave the map than
                // enter a wall. Uninflated, a path ran along a Nav2 map's
                // open edge, half the robot off the map, where nothing
                // showed on the lidar (a warehouse world, seed
                // 10505953944502246143, drove into it).
                let border = if edge {
                    (c + 1).min(r + 1).min(w - c).min(h - r) as f64
                } else {
                    f64::INFINITY
                };
                // To the obstacle cell's edge: the cells are whole.
                let d = f64::from(dist[i]).min(border) * res - 0.5 * res;
                let v = if obstacle[i] {
                    LETHAL
                } else if unknown[i] && inflation.unknown_is_obstacle {
                    UNKNOWN_COST
                } else {
                    inflated_cost(d, robot, infl, k)
                };
                cost[(r + 1) * stride + c + 1] = v;
            }
        }
        Self {
            width: w,
            height: h,
            resolution: res,
            origin,
            cost,
        }
    }

    /// This costmap with obstacles added at `cells` (the Mapper's dynamic
    /// obstacles), inflated as [`Costmap::build`] would have. Nav2's
    /// inflation cost falls with the distance to the *nearest* obstacle, so
    /// stamping each new obstacle's disc and keeping the higher cost gives
    /// exactly the costmap built from scratch with those obstacles, in time
    /// proportional to the obstacles rather than the map.
    pub fn with_obstacles(&self, cells: &[Cell], inflation: &Inflation) -> Costmap {
        let mut out = self.clone();
        out.stamp(cells, inflation);
        out
    }

    /// [`Costmap::with_obstacles`] in place.
    pub fn stamp(&mut self, cells: &[Cell], inflation: &Inflation) {
        if cells.is_empty() {
            return;
        }
        // The stamped cell nearest any other cell is on the edge of what
        // is stamped (one of its four neighbours is not): the costs are
        // those of the edge's kernels alone, and the cells within are made
        // lethal. A person's disc of 0.3 m is a hundred cells, and forty
        // on its edge.
        let mut sorted: Vec<Cell> = cells
            .iter()
            .copied()
            .filter(|&(c, r)| c < self.width && r < self.height)
            .collect();
        sorted.sort_unstable();
        sorted.dedup();
        let has = |cell: Cell| sorted.binary_search(&cell).is_ok();
        let mut edge = Vec::with_capacity(sorted.len());
        for &(c, r) in &sorted {
            let within = c > 0
                && r > 0
                && has((c - 1, r))
                && has((c + 1, r))
                && has((c, r - 1))
                && has((c, r + 1));
            if within {
                let i = self.index((c, r));
                self.cost[i] = LETHAL;
            } else {
                edge.push((c, r));
            }
        }
        let cells = &edge[..];
        let robot = inflation.robot_radius;
        let infl = inflation.inflation_radius.max(robot);
        // A disc wider than the map reaches no further than the map does;
        // saturating, so a radius of kilometres or a cell of micrometres
        // cannot ask for a kernel bigger than the map.
        let reach =
            ((infl / self.resolution + 0.5).floor() as usize).min(self.width.max(self.height));
        // Stamping costs (2·reach + 1)² per obstacle; past what a pass
        // over the whole map costs (its distance transform, some twenty
        // steps a cell), make that pass instead (the same costmap).
        let kernel_cells = (2 * reach + 1).saturating_mul(2 * reach + 1);
        if kernel_cells.saturating_mul(cells.len()) > 20 * self.width * self.height {
            *self = self.rebuilt_with(cells, inflation);
            return;
        }
        let reach = reach as isize;
        let mut kernel = Vec::new();
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let d =
                    ((dr * dr + dc * dc) as f64).sqrt() * self.resolution - 0.5 * self.resolution;
                if d <= infl {
                    let v = if dr == 0 && dc == 0 {
                        LETHAL
                    } else {
                        inflated_cost(d, robot, infl, inflation.cost_scaling_factor)
                    };
                    kernel.push((dc, dr, v));
                }
            }
        }
        for &(c, r) in cells {
            if c >= self.width || r >= self.height {
                continue;
            }
            for &(dc, dr, v) in &kernel {
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0 || rr < 0 || cc as usize >= self.width || rr as usize >= self.height {
                    continue;
                }
                let i = self.index((cc as usize, rr as usize));
                let old = self.cost[i];
                // Unknown space stays unknown unless an obstacle is seen in it.
                if old == UNKNOWN_COST && v != LETHAL {
                    continue;
                }
                if old == UNKNOWN_COST || v > old {
                    self.cost[i] = v;
                }
            }
        }
    }

    /// [`Costmap::stamp`] by a full pass: `cells` inflated by `inflation`
    /// alone, as a layer over the whole map, and taken where it costs
    /// more, as the kernel's stamps are. Not a rebuild of every obstacle
    /// with `inflation`: the walls keep their own inflation when people,
    /// inflated more, are stamped.
    fn rebuilt_with(&self, cells: &[Cell], inflation: &Inflation) -> Costmap {
        let (w, h) = (self.width, self.height);
        let mut obstacle = vec![false; w * h];
        for &(c, r) in cells {
            if c < w && r < h {
                obstacle[r * w + c] = true;
            }
        }
        // The edge is the base's, inflated with the walls.
        let layer = Self::from_masks(
            (w, h),
            self.resolution,
            self.origin,
            (&obstacle, &vec![false; w * h]),
            inflation,
            false,
        );
        let mut out = self.clone();
        for r in 0..h {
            for c in 0..w {
                let i = out.index((c, r));
                let (old, v) = (out.cost[i], layer.cost[i]);
                // Unknown space stays unknown unless an obstacle is seen in it.
                if (old == UNKNOWN_COST && v == LETHAL) || (old != UNKNOWN_COST && v > old) {
                    out.cost[i] = v;
                }
            }
        }
        out
    }

    /// The cost of a cell, or `None` off the map.
    pub fn get(&self, (c, r): Cell) -> Option<u8> {
        (c < self.width && r < self.height).then(|| self.cost[self.index((c, r))])
    }

    /// True when the robot's centre may be in the cell.
    pub fn traversable(&self, cell: Cell) -> bool {
        self.get(cell).is_some_and(|v| v <= MAX_TRAVERSABLE)
    }

    /// The padded index of a cell on the map.
    #[inline]
    pub(crate) fn index(&self, (c, r): Cell) -> usize {
        (r + 1) * (self.width + 2) + c + 1
    }

    /// The cell of a padded index.
    #[inline]
    pub(crate) fn cell(&self, i: usize) -> Cell {
        let stride = self.width + 2;
        (i % stride - 1, i / stride - 1)
    }

    /// The cell containing the map-frame point, if on the map.
    pub fn world_to_cell(&self, x: f64, y: f64) -> Option<Cell> {
        let (lx, ly) = self.origin.inverse().transform_point(x, y);
        let (c, r) = (
            (lx / self.resolution).floor(),
            (ly / self.resolution).floor(),
        );
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// The map-frame centre of a cell.
    pub fn cell_to_world(&self, (c, r): Cell) -> (f64, f64) {
        self.origin.transform_point(
            (c as f64 + 0.5) * self.resolution,
            (r as f64 + 0.5) * self.resolution,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::geometry::Pose2D;
    use interfaces::maps::{FREE, OCCUPIED};

    #[test]
    fn inflation_is_lethal_inscribed_then_decays_with_distance() {
        let mut g = GridMap::unknown(81, 41, 0.05, Pose2D::default());
        g.cells.fill(FREE);
        g.set((40, 20), OCCUPIED);
        let cm = Costmap::build(&g, None, &Inflation::default());
        assert_eq!(cm.get((40, 20)), Some(LETHAL));
        // 0.25 m = 5 cells: inscribed up to there.
        assert_eq!(cm.get((45, 20)), Some(INSCRIBED));
        let near = cm.get((47, 20)).unwrap();
        let far = cm.get((50, 20)).unwrap();
        assert!(near > far && far > 0 && near < INSCRIBED, "{near} {far}");
        // Past the 0.55 m inflation radius: free.
        assert_eq!(cm.get((52, 20)), Some(0));
        assert_eq!(cm.get((81, 20)), None);
    }

    #[test]
    fn the_maps_edge_is_inflated_as_a_wall_is() {
        // A map open to its edge (Nav2's warehouse): the robot's footprint
        // stays on it, and the planner keeps its distance from the edge.
        let mut g = GridMap::unknown(81, 41, 0.05, Pose2D::default());
        g.cells.fill(FREE);
        let mut wall = g.clone();
        wall.set((0, 20), OCCUPIED);
        let open = Costmap::build(&g, None, &Inflation::default());
        let walled = Costmap::build(&wall, None, &Inflation::default());
        // Cell c of the open map is as far from the edge as cell c + 1 of
        // the walled one is from its wall cell.
        for c in 0..12 {
            assert_eq!(open.get((c, 20)), walled.get((c + 1, 20)), "column {c}");
        }
        assert_eq!(open.get((0, 20)), Some(INSCRIBED));
        assert_eq!(open.get((40, 0)), Some(INSCRIBED));
        assert_eq!(open.get((40, 20)), Some(0));
    }

    #[test]
    fn a_blob_stamped_by_its_edge_equals_one_stamped_cell_by_cell_and_in_one_pass() {
        // A disc of 0.3 m and a ring round a hole, stamped with people's
        // inflation: by the edge's kernels (with the inside made lethal),
        // and by a pass over the whole map, the costs are the same.
        let mut g = GridMap::unknown(80, 60, 0.05, Pose2D::default());
        g.cells.fill(FREE);
        g.set((5, 5), OCCUPIED);
        let wide = Inflation {
            robot_radius: 0.55,
            ..Inflation::default()
        };
        let base = Costmap::build(&g, None, &Inflation::default());
        let mut cells = Vec::new();
        for r in 0..60usize {
            for c in 0..80usize {
                let (x, y) = (c as f64 * 0.05, r as f64 * 0.05);
                let disc = (x - 1.0).hypot(y - 1.5) <= 0.3;
                let ring = ((x - 2.8).hypot(y - 1.5) - 0.4).abs() <= 0.1;
                if disc || ring {
                    cells.push((c, r));
                }
            }
        }
        let mut by_edge = base.clone();
        by_edge.stamp(&cells, &wide);
        let one_pass = base.rebuilt_with(&cells, &wide);
        assert_eq!(by_edge.cost, one_pass.cost);
    }

    #[test]
    fn stamping_obstacles_equals_building_with_them() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut g = GridMap::unknown(60, 40, 0.05, Pose2D::default());
        g.cells.fill(FREE);
        for _ in 0..30 {
            g.set((rng.gen_range(0..60), rng.gen_range(0..40)), OCCUPIED);
        }
        let inflation = Inflation::default();
        let base = Costmap::build(&g, None, &inflation);
        let extra: Vec<Cell> = (0..20)
            .map(|_| (rng.gen_range(0..60), rng.gen_range(0..40)))
            .collect();
        let mut with = g.clone();
        for &c in &extra {
            with.set(c, OCCUPIED);
        }
        let rebuilt = Costmap::build(&with, None, &inflation);
        let stamped = base.with_obstacles(&extra, &inflation);
        assert_eq!(stamped.cost, rebuilt.cost);
    }

    #[test]
    fn the_probability_map_adds_obstacles_and_unknown_blocks_by_choice() {
        let mut g = GridMap::unknown(10, 1, 0.05, Pose2D::default());
        for c in 0..8 {
            g.set((c, 0), FREE);
        }
        let mut p = ProbabilityMap::like(&g);
        for _ in 0..10 {
            p.observe((3, 0), true);
        }
        let tight = Inflation {
            robot_radius: 0.0,
            inflation_radius: 0.0,
            ..Inflation::default()
        };
        let cm = Costmap::build(&g, Some(&p), &tight);
        assert_eq!(cm.get((3, 0)), Some(LETHAL));
        assert_eq!(cm.get((9, 0)), Some(UNKNOWN_COST));
        let open = Costmap::build(
            &g,
            None,
            &Inflation {
                unknown_is_obstacle: false,
                ..tight
            },
        );
        assert!(open.traversable((9, 0)));
    }

    #[test]
    fn a_grid_with_missing_or_invalid_cells_is_read_with_them_as_obstacles() {
        let mut g = GridMap::unknown(20, 10, 0.05, Pose2D::default());
        g.cells.fill(FREE);
        g.cells[5] = -50;
        g.cells[6] = 120;
        // The last row is missing.
        g.cells.truncate(20 * 9);
        let tight = Inflation {
            robot_radius: 0.0,
            inflation_radius: 0.0,
            ..Inflation::default()
        };
        let cm = Costmap::build(&g, None, &tight);
        assert_eq!(cm.get((5, 0)), Some(LETHAL));
        assert_eq!(cm.get((6, 0)), Some(LETHAL));
        assert_eq!(cm.get((3, 9)), Some(LETHAL));
        assert_eq!(cm.get((3, 4)), Some(0));
    }
}
