//! The four maps of the paper's Fig. 2.
//!
//! - [`GridMap`]: occupancy from range sensors, in ROS `OccupancyGrid`
//!   values (−1 unknown, 0 free … 100 occupied), row 0 at the bottom.
//! - [`ObjectMap`]: recognised objects with their poses and covariances.
//! - [`HybridMap`]: the two together, as the paper's navigation uses them.
//! - [`ProbabilityMap`]: per-cell probability of a static and of a dynamic
//!   obstacle, which the Mapper builds during AutoMove.

pub mod distance;
mod grid;
mod hybrid;
mod object;
mod probability;

pub use grid::{Cell, GridError, GridMap, FREE, OCCUPIED, UNKNOWN};
pub use hybrid::HybridMap;
pub use object::{Footprint, JointCovariance, MapObject, ObjectMap, ObjectMapError};
pub use probability::ProbabilityMap;
