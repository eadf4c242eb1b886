//! PathPlanner against the `pathfinding` crate's A*, in one run, on Nav2's
//! planner benchmark map and with Nav2's protocol: 100 random start and goal
//! pairs (seed 33, here drawn with ChaCha8), on free cells at least 100
//! cells from the border and more than 3 m apart. Both search the same
//! costmap with the same integer costs; every pair must give the same cost.
//!
//! `cargo run --release -p components --example planner_bench -- [--json] [MAP.yaml]`

use std::path::PathBuf;
use std::time::Instant;

use components::path_planner::search::{neighbours, octile_between};
use components::path_planner::{Costmap, PathPlanner, PlannerConfig};
use interfaces::geometry::Pose2D;
use interfaces::maps::Cell;
use rand::{Rng, SeedableRng};

fn peer(map: &Costmap, from: Cell, to: Cell, weight_milli: u32) -> Option<u64> {
    pathfinding::prelude::astar(
        &from,
        |&c| neighbours(map, c, weight_milli),
        |&c| octile_between(c, to),
        |&c| c == to,
    )
    .map(|(_, cost)| cost)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json = args.iter().any(|a| a == "--json");
    let yaml = args
        .iter()
        .find(|a| a.ends_with(".yaml"))
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let shared = std::env::var_os("PETRINAV_SHARED")
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
            shared.join("maps/nav2/100by100_20.yaml")
        });
    let (grid, _) = interfaces::map_server::load(&yaml)?;
    let config = PlannerConfig {
        smooth: false,
        ..PlannerConfig::default()
    };
    let t0 = Instant::now();
    let map = Costmap::build(&grid, None, &config.inflation());
    let costmap_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(33);
    let border = 100;
    let mut free = || loop {
        let c = rng.gen_range(border..map.width - border);
        let r = rng.gen_range(border..map.height - border);
        if map.traversable((c, r)) {
            return (c, r);
        }
    };
    let mut pairs = Vec::new();
    while pairs.len() < 100 {
        let (a, b) = (free(), free());
        let (ax, ay) = map.cell_to_world(a);
        let (bx, by) = map.cell_to_world(b);
        if (ax - bx).hypot(ay - by) > 3.0 {
            pairs.push((a, b));
        }
    }
    let mut planner = PathPlanner::new(config)?;
    let weight = (planner.config().cost_weight * 1000.0).round() as u32;
    let (mut ours, mut theirs, mut lengths) = (Vec::new(), Vec::new(), Vec::new());
    let mut mismatches = 0;
    let mut failures = 0;
    for &(a, b) in &pairs {
        let (ax, ay) = map.cell_to_world(a);
        let (bx, by) = map.cell_to_world(b);
        let t = Instant::now();
        let plan = planner.plan(&map, Pose2D::new(ax, ay, 0.0), Pose2D::new(bx, by, 0.0));
        ours.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let peer_cost = peer(&map, a, b, weight);
        theirs.push(t.elapsed().as_secs_f64() * 1e3);
        match (&plan, peer_cost) {
            (Ok(p), Some(c)) => {
                lengths.push(p.path.length());
                if p.cost != c {
                    mismatches += 1;
                }
            }
            (Err(_), None) => failures += 1,
            _ => mismatches += 1,
        }
    }
    let mut sorted = ours.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[(sorted.len() * 95 / 100).min(sorted.len() - 1)];
    let (m_ours, m_peer) = (median(&mut ours), median(&mut theirs));
    let mean_len = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
    if json {
        println!(
            "{{\"map\": {:?}, \"cells\": [{}, {}], \"pairs\": {}, \"median_ms\": {m_ours:.3}, \"p95_ms\": {p95:.3}, \"peer\": \"pathfinding 4 astar\", \"peer_median_ms\": {m_peer:.3}, \"speedup\": {:.2}, \"cost_mismatches\": {mismatches}, \"no_path\": {failures}, \"mean_path_m\": {mean_len:.1}, \"costmap_ms\": {costmap_ms:.1}}}",
            yaml.display().to_string(),
            map.width,
            map.height,
            pairs.len(),
            m_peer / m_ours
        );
    } else {
        println!(
            "{} ({} × {} cells), {} pairs (seed 33, ≥ {border} cells from the border, > 3 m apart), mean path {mean_len:.1} m",
            yaml.display(),
            map.width,
            map.height,
            pairs.len()
        );
        println!("costmap built in {costmap_ms:.1} ms");
        println!("petrinav A*:      median {m_ours:.2} ms, p95 {p95:.2} ms");
        println!("pathfinding A*:   median {m_peer:.2} ms");
        println!(
            "speedup {:.2}× (goal ≥ 1.5×; median goal ≤ 20 ms); cost mismatches {mismatches}, no path {failures}",
            m_peer / m_ours
        );
    }
    if mismatches > 0 {
        return Err(format!("{mismatches} pairs gave different costs").into());
    }
    Ok(())
}
