use serde::{Deserialize, Serialize};

use super::{GridMap, ObjectMap};

/// The hybrid map of Fig. 2c: the occupancy grid and the object map over
/// the same frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HybridMap {
    /// Occupancy.
    pub grid: GridMap,
    /// Landmarks.
    pub objects: ObjectMap,
}
