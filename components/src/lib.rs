//! The paper's primitive modules and general components (Fig. 1 and
//! Fig. 3): what moves the robot, maps, recognises and localises.
//!
//! # Where this sits
//!
//! Each component is an actor under a control component (a supervisor of
//! Fig. 3, in the `supervisors` crate), built on `runtime`; what components
//! share (messages, maps, geometry) lives in `interfaces`. This crate
//! depends on `runtime`, `interfaces` and `nalgebra` only: never on
//! `sim_backend` (a real robot must be able to replace the simulator), and
//! no component module imports another.
//!
//! In every component the algorithm is a plain library type with no actor
//! in it, tested on its own; the actor is a thin shell around it.
//!
//! Built so far: the [`path_planner`] (grid A* and Dijkstra on a Nav2-style
//! inflated costmap, with smoothing and the reasons a plan fails) and the
//! [`mapper`] (log-odds occupancy from the lidar, with dynamic obstacles
//! that fade), the [`object_recognizer`] (detections in the map frame,
//! Mahalanobis gating and a sequential test per object), the
//! [`localizer`] in two implementations (the EKF: odometry prediction,
//! landmark corrections with an innovation gate; and Monte Carlo
//! localisation, [`localizer::mcl`]: a particle filter on a likelihood
//! field of the grid map, with low-variance resampling and optional random
//! injection), [`auto_move`]'s controller (regulated pure pursuit with path
//! and lidar checks), and [`auto_mapping`] (EKF-SLAM over the object
//! landmarks with the robot's pose, landmarks that moved re-estimated,
//! log-odds grid mapping from the corrected poses, and the maps saved and
//! loaded as map_server YAML + PGM and object-map JSON), and
//! [`contour_tracking`] (Bug2 on the lidar alone). [`actors`] wraps each
//! as an actor of the tree; [`config`] chooses and tunes them.

pub mod actors;
pub mod auto_mapping;
pub mod auto_move;
pub mod config;
pub mod contour_tracking;
pub mod goal_checker;
pub mod local_costmap;
pub mod localizer;
pub mod mapper;
pub mod object_recognizer;
pub mod path_planner;
pub mod sweep;
