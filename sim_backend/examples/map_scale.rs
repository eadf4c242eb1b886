//! How the world scales with the map: the time to build it from an N × N
//! map of rooms, and the time to close and open a region (a door).
//!
//! `cargo run --release -p sim_backend --example map_scale -- 8000`
//! (run it under `/usr/bin/time -v` for the peak memory).

use std::time::Instant;

use interfaces::geometry::Pose2D;
use interfaces::maps::{GridMap, FREE, OCCUPIED};
use sim_backend::world::World;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(4000);
    let mut g = GridMap::unknown(n, n, 0.05, Pose2D::new(0.0, 0.0, 0.0));
    // Rooms of 8 m with one-cell walls and a door in each.
    for r in 0..n {
        for c in 0..n {
            let wall = (r % 160 == 0 && c % 160 != 80) || (c % 160 == 0 && r % 160 != 80);
            g.set((c, r), if wall { OCCUPIED } else { FREE });
        }
    }
    let t0 = Instant::now();
    let mut world = World::new(g);
    let built = t0.elapsed();
    let t1 = Instant::now();
    let m = (n as f64) * 0.05 / 2.0;
    world.close_region("door", (m - 0.5, m - 0.5), (m + 0.5, m + 0.5));
    world.open_region("door");
    let toggled = t1.elapsed();
    let hit = world.occupancy.ray(1.0, 1.0, 0.3, 50.0);
    println!(
        "{n} × {n} cells: world built in {:.2} s; a region closed and opened in {:.1} µs (ray check {hit:?})",
        built.as_secs_f64(),
        toggled.as_secs_f64() * 1e6
    );
}
