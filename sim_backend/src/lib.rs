//! The simulated kinematic backend: the world the robot drives in, and the
//! sensors that see it.
//!
//! # Where this sits
//!
//! Fig. 3's robot hardware, replaced by a simulator. It runs on its own OS
//! thread and speaks only the `interfaces` vocabulary: sensor frames out
//! ([`Frames`]: [`LaserScan`](interfaces::LaserScan),
//! [`Detections`](interfaces::Detections), [`Odometry`](interfaces::Odometry)),
//! a [`Twist`](interfaces::Twist) command in. It depends on no other crate of
//! ours, and nothing depends on it but the launcher, so a real robot driver
//! can take its place without touching a component.
//!
//! - [`scenario`]: the TOML scenario format.
//! - [`office`]: the generator of the shipped office map.
//! - [`world`]: the map with closable regions, objects and people.
//! - [`occupancy`]: the wall grid, its free rectangles and distance
//!   transform, and ray casts through it.
//! - [`shapes`]: exact ray and overlap tests for discs and boxes.
//! - [`kinematics`]: differential drive with limits, integrated exactly.
//! - [`sensors`]: lidar, camera detections, Stage-like odometry.
//! - [`sim`]: the step loop, the lockstep and real-time runners, recording.
//!
//! # Running beside the actors
//!
//! The launcher calls [`run`] on a thread of its own. Its `control` closure
//! is the tick handshake of the runtime (`runtime::clock::SimSide`): it
//! advances the lockstep clock to the tick, puts the tick's frames into the
//! consuming actors' mailboxes, and waits until their command for that tick
//! comes back (on a current-thread runtime, running the actors itself while
//! it waits); only then does the simulator integrate. `tests/sim_in_lockstep.rs`
//! at the workspace root does exactly this and checks that two runs agree
//! bit for bit. With [`Pacing::Realtime`] the same loop is paced to the wall
//! clock, for watching.
//!
//! A run is a pure function of the scenario and its seed: every random
//! stream (lidar, camera, odometry, each person) is its own ChaCha8 stream
//! seeded from the scenario's seed, so the same seed gives bit-identical runs.

pub mod kinematics;
pub mod occupancy;
pub mod office;
pub mod scenario;
pub mod sensors;
pub mod shapes;
pub mod sim;
pub mod validate;
pub mod world;

pub use scenario::{Scenario, ScenarioError};
pub use sim::{
    run, run_with, Command, Frames, Pacing, SimEvent, Simulator, Trajectory, TrajectoryCsv,
    TrajectoryRow,
};
