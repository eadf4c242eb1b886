use serde::{Deserialize, Serialize};

use super::grid::{Cell, GridMap};
use crate::geometry::Pose2D;

/// The probability map of Fig. 2d: for every cell, how likely a static and
/// how likely a dynamic obstacle is there.
///
/// A cell seen occupied again and again across passes is static; one that
/// is occupied in some passes and free in others is dynamic (people, a door
/// that opens). The Mapper feeds it with [`ProbabilityMap::observe`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbabilityMap {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// Lower-left corner of cell (0, 0).
    pub origin: Pose2D,
    hits: Vec<u32>,
    seen: Vec<u32>,
    /// Times the cell changed between occupied and free.
    flips: Vec<u32>,
    last: Vec<i8>,
}

impl ProbabilityMap {
    /// An empty map over the same cells as `grid`.
    pub fn like(grid: &GridMap) -> Self {
        let n = grid.width * grid.height;
        Self {
            width: grid.width,
            height: grid.height,
            resolution: grid.resolution,
            origin: grid.origin,
            hits: vec![0; n],
            seen: vec![0; n],
            flips: vec![0; n],
            last: vec![-1; n],
        }
    }

    fn index(&self, (c, r): Cell) -> Option<usize> {
        (c < self.width && r < self.height).then(|| r * self.width + c)
    }

    /// Records one observation of `cell`: occupied or free.
    pub fn observe(&mut self, cell: Cell, occupied: bool) {
        let Some(i) = self.index(cell) else { return };
        self.seen[i] += 1;
        if occupied {
            self.hits[i] += 1;
        }
        let now = i8::from(occupied);
        if self.last[i] >= 0 && self.last[i] != now {
            self.flips[i] += 1;
        }
        self.last[i] = now;
    }

    /// Probability that the cell holds an obstacle at all (Laplace-smoothed
    /// frequency of occupied observations).
    pub fn p_occupied(&self, cell: Cell) -> f64 {
        self.index(cell).map_or(0.5, |i| {
            (f64::from(self.hits[i]) + 1.0) / (f64::from(self.seen[i]) + 2.0)
        })
    }

    /// Probability that the obstacle at the cell is dynamic: the share of
    /// observations that changed the cell's state.
    pub fn p_dynamic(&self, cell: Cell) -> f64 {
        self.index(cell).map_or(0.0, |i| {
            if self.seen[i] < 2 {
                0.0
            } else {
                f64::from(self.flips[i]) / f64::from(self.seen[i] - 1)
            }
        })
    }

    /// Probability of a static obstacle: occupied, and not dynamic.
    pub fn p_static(&self, cell: Cell) -> f64 {
        self.p_occupied(cell) * (1.0 - self.p_dynamic(cell))
    }

    /// The map as an occupancy grid over the same cells, for a planner's
    /// costmap or for saving with map_server: each cell's probability of an
    /// obstacle as 0..=100, or of a static one when `static_only`; cells
    /// never observed are unknown.
    pub fn to_grid(&self, static_only: bool) -> GridMap {
        let mut g = GridMap::unknown(self.width, self.height, self.resolution, self.origin);
        for r in 0..self.height {
            for c in 0..self.width {
                let i = r * self.width + c;
                if self.seen[i] == 0 {
                    continue;
                }
                let p = if static_only {
                    self.p_static((c, r))
                } else {
                    self.p_occupied((c, r))
                };
                g.cells[i] = (p * 100.0).round().clamp(0.0, 100.0) as i8;
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_is_static_and_a_passer_by_is_dynamic() {
        let grid = GridMap::unknown(2, 1, 0.05, Pose2D::default());
        let mut p = ProbabilityMap::like(&grid);
        for k in 0..20 {
            p.observe((0, 0), true);
            p.observe((1, 0), k % 4 == 0);
        }
        assert!(p.p_static((0, 0)) > 0.9);
        assert!(p.p_dynamic((0, 0)) < 1e-12);
        assert!(p.p_dynamic((1, 0)) > 0.3);
        assert!(p.p_static((1, 0)) < 0.3);
    }

    #[test]
    fn exported_as_a_grid_it_keeps_the_probabilities_and_the_unknown() {
        let grid = GridMap::unknown(3, 1, 0.05, Pose2D::new(1.0, 2.0, 0.0));
        let mut p = ProbabilityMap::like(&grid);
        for k in 0..20 {
            p.observe((0, 0), true);
            p.observe((1, 0), k % 2 == 0);
        }
        let all = p.to_grid(false);
        assert_eq!((all.width, all.height, all.origin), (3, 1, grid.origin));
        assert_eq!(all.cells[0], (p.p_occupied((0, 0)) * 100.0).round() as i8);
        assert_eq!(all.cells[2], crate::maps::UNKNOWN);
        // The flickering cell is occupied half the time, but not static.
        let statics = p.to_grid(true);
        assert!(
            statics.cells[1] < 10 && all.cells[1] >= 45,
            "{:?} {:?}",
            statics.cells,
            all.cells
        );
        assert!(all.validate().is_ok());
    }
}
