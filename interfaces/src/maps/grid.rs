use serde::{Deserialize, Serialize};

use crate::geometry::Pose2D;

/// An unknown cell.
pub const UNKNOWN: i8 = -1;
/// A free cell.
pub const FREE: i8 = 0;
/// An occupied cell.
pub const OCCUPIED: i8 = 100;

/// A cell index: column, row (row 0 at the bottom, as in ROS).
pub type Cell = (usize, usize);

/// An occupancy grid, laid out like ROS `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridMap {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// Pose of the lower-left corner of cell (0, 0) in the map frame.
    pub origin: Pose2D,
    /// Row-major from the bottom row: −1 unknown, 0..=100 occupancy.
    pub cells: Vec<i8>,
}

impl GridMap {
    /// A map of unknown cells.
    pub fn unknown(width: usize, height: usize, resolution: f64, origin: Pose2D) -> Self {
        Self {
            width,
            height,
            resolution,
            origin,
            cells: vec![UNKNOWN; width * height],
        }
    }

    /// The value of a cell, or `None` off the map.
    pub fn get(&self, (col, row): Cell) -> Option<i8> {
        (col < self.width && row < self.height).then(|| self.cells[row * self.width + col])
    }

    /// Sets a cell; off the map it is ignored.
    pub fn set(&mut self, (col, row): Cell, v: i8) {
        if col < self.width && row < self.height {
            self.cells[row * self.width + col] = v;
        }
    }

    /// The cell containing the map-frame point, or `None` off the map.
    pub fn world_to_cell(&self, x: f64, y: f64) -> Option<Cell> {
        let local = self.origin.inverse().transform_point(x, y);
        let c = (local.0 / self.resolution).floor();
        let r = (local.1 / self.resolution).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// The map-frame centre of a cell.
    pub fn cell_to_world(&self, (col, row): Cell) -> (f64, f64) {
        self.origin.transform_point(
            (col as f64 + 0.5) * self.resolution,
            (row as f64 + 0.5) * self.resolution,
        )
    }

    /// True when the cell's occupancy exceeds `threshold` (0..=100).
    /// Unknown cells and cells off the map count as occupied: a planner must
    /// not drive into what it has not seen.
    pub fn is_blocked(&self, cell: Cell, threshold: i8) -> bool {
        match self.get(cell) {
            Some(v) => v == UNKNOWN || v > threshold,
            None => true,
        }
    }

    /// Width and height in metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution,
            self.height as f64 * self.resolution,
        )
    }

    /// Counts of (free, occupied, unknown) cells, where occupied is > 50.
    pub fn census(&self) -> (usize, usize, usize) {
        let mut n = (0, 0, 0);
        for &v in &self.cells {
            match v {
                UNKNOWN => n.2 += 1,
                v if v > 50 => n.1 += 1,
                _ => n.0 += 1,
            }
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_coordinates_round_trip() {
        let m = GridMap::unknown(40, 20, 0.05, Pose2D::new(-1.0, -0.5, 0.0));
        let cell = m.world_to_cell(0.03, 0.26).unwrap();
        assert_eq!(cell, (20, 15));
        let (x, y) = m.cell_to_world(cell);
        assert!((x - 0.025).abs() < 1e-12 && (y - 0.275).abs() < 1e-12);
        assert_eq!(m.world_to_cell(-1.01, 0.0), None);
        assert_eq!(m.world_to_cell(1.0, 0.0), None);
    }

    #[test]
    fn unknown_and_off_map_cells_block() {
        let mut m = GridMap::unknown(2, 1, 1.0, Pose2D::default());
        m.set((0, 0), FREE);
        assert!(!m.is_blocked((0, 0), 50));
        assert!(m.is_blocked((1, 0), 50));
        assert!(m.is_blocked((5, 0), 50));
    }
}
