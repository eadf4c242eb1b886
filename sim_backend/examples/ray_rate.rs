//! Lidar ray cost on real maps: 360-beam sweeps, 12 m range, from 2 000
//! poses along a seeded random walk of 0.1 m steps (a robot moving between
//! scans), three times over. Prints nanoseconds per ray and a checksum of
//! the ranges, so that two builds can be checked to cast the same rays.
//!
//! ```text
//! cargo run --release -p sim_backend --example ray_rate -- config/maps/office.yaml ../shared/maps/nav2/*.yaml
//! ```

use std::f64::consts::TAU;
use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use sim_backend::occupancy::Occupancy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for file in std::env::args().skip(1) {
        let (map, _) = interfaces::map_server::load(Path::new(&file))?;
        let occ = Occupancy::new(&map, &[]);
        let dirs: Vec<(f64, f64)> = (0..360)
            .map(|i| {
                let a = f64::from(i) * TAU / 360.0;
                (a.cos(), a.sin())
            })
            .collect();
        let (w, h) = (
            map.width as f64 * map.resolution,
            map.height as f64 * map.resolution,
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut poses: Vec<(f64, f64)> = Vec::new();
        let mut tries = 0;
        while poses.len() < 2000 && tries < 1_000_000 {
            tries += 1;
            let (x, y) = match poses.last() {
                Some(&(px, py)) => {
                    let a: f64 = rng.gen_range(0.0..TAU);
                    (px + 0.1 * a.cos(), py + 0.1 * a.sin())
                }
                None => (
                    map.origin.x + rng.gen_range(0.0..w),
                    map.origin.y + rng.gen_range(0.0..h),
                ),
            };
            if !occ.disc_hits_wall(x, y, 0.2) {
                poses.push((x, y));
            }
        }
        if poses.is_empty() {
            println!("{file}: no free pose found");
            continue;
        }
        let mut out = Vec::new();
        let mut checksum = 0.0;
        let t0 = Instant::now();
        for _ in 0..3 {
            for &(x, y) in &poses {
                occ.rays_from(x, y, &dirs, 12.0, &mut out);
                checksum += out.iter().flatten().sum::<f64>();
            }
        }
        let ns = t0.elapsed().as_secs_f64() * 1e9 / (3 * poses.len() * dirs.len()) as f64;
        println!(
            "{file}: {}x{} cells, {ns:.1} ns per ray (checksum {checksum:.3})",
            map.width, map.height
        );
    }
    Ok(())
}
