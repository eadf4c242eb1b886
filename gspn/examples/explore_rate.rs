//! Exploration rate on Kanban N: explores the reachability graph a few times
//! and prints the median markings per second. Only exploration is timed.
//!
//! ```text
//! cargo run --release -p gspn --example explore_rate -- 4 5
//! ```

use std::time::Instant;

use gspn::reach::{explore, ExploreOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: u32 = args.next().as_deref().unwrap_or("4").parse()?;
    let repeat: usize = args.next().as_deref().unwrap_or("5").parse()?;
    let net = gspn::models::kanban(n)?;
    let mut times = Vec::new();
    let mut states = 0;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        let rg = explore(&net, ExploreOptions::default())?;
        times.push(t0.elapsed().as_secs_f64());
        states = rg.len();
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "kanban N={n}: {states} markings, median {median:.3} s, {:.2} M markings/s",
        states as f64 / median / 1e6
    );
    Ok(())
}
