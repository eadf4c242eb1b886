//! The vocabulary every part of petrinav shares, and nothing else.
//!
//! # Where this sits
//!
//! At the bottom of the architecture (Fig. 3 of the paper): the components,
//! the supervisors and the simulated backend all speak these types, and none
//! of them may depend on another for a type. This crate depends on no crate
//! of ours (with the `tree` feature, on `runtime` for its `Message` trait
//! alone, so that [`tree::TreeMsg`] can travel through an actor tree); it uses nalgebra for covariances and `image` for map images.
//!
//! - [`geometry`]: poses and velocities in SI units, REP-103 frames.
//! - [`messages`]: odometry, laser scans, object detections, paths,
//!   navigation goals and results, and the component events the error
//!   recovery supervisor turns into GSPN transitions.
//! - [`maps`]: the four maps of Fig. 2 ([`GridMap`], [`ObjectMap`],
//!   [`HybridMap`], [`ProbabilityMap`]).
//! - [`tree`]: the actor tree's one message type, the requests and replies
//!   between components, and the lockstep tick sink.
//! - [`map_server`]: ROS `map_server` YAML + image loading and saving, so
//!   Nav2 users' maps work unchanged.

pub mod geometry;
pub mod map_server;
pub mod maps;
pub mod messages;
pub mod tree;

/// Tests' uniform draws: a xorshift stream from `seed` (not zero), enough
/// to sweep inputs reproducibly without a dependency.
#[cfg(test)]
pub(crate) fn uniform_source(mut seed: u64) -> impl FnMut(f64, f64) -> f64 {
    move |lo, hi| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub use geometry::{Pose2D, Twist};
pub use maps::{GridMap, HybridMap, MapObject, ObjectMap, ProbabilityMap};
pub use messages::{
    ComponentEvent, Detections, LaserScan, NavGoal, NavResult, ObjectDetection, Odometry, Path,
};
