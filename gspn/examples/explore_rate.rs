//! Exploration rate: explores a reachability graph a few times and prints
//! the median markings per second, and the best. Only exploration is
//! timed.
//!
//! The net is Kanban with N cards per cell, or a net file with its
//! template constants:
//!
//! ```text
//! cargo run --release -p gspn --example explore_rate -- 4 5
//! cargo run --release -p gspn --example explore_rate -- ../shared/benchmarks/gspn/flexible-manufacturing.PNPRO 5 N=9
//! ```

use std::path::Path;
use std::time::Instant;

use gspn::reach::{explore, ExploreOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or_else(|| "4".into());
    let repeat: usize = args.next().as_deref().unwrap_or("5").parse()?;
    let (name, net) = match what.parse::<u32>() {
        Ok(n) => (format!("kanban N={n}"), gspn::models::kanban(n)?),
        Err(_) => {
            let mut consts: gspn::format::Constants = Vec::new();
            for kv in args {
                let (k, v) = kv.split_once('=').ok_or("constants are K=V")?;
                consts.push((k.to_string(), v.parse()?));
            }
            (
                what.clone(),
                gspn::format::read_file(Path::new(&what), &consts)?,
            )
        }
    };
    let mut times = Vec::new();
    let mut states = 0;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        let rg = explore(&net, ExploreOptions::default())?;
        times.push(t0.elapsed().as_secs_f64());
        states = rg.len();
    }
    times.sort_by(f64::total_cmp);
    let (median, best) = (times[times.len() / 2], times[0]);
    println!(
        "{name}: {states} markings, median {median:.3} s, {:.2} M markings/s (best {:.2})",
        states as f64 / median / 1e6,
        states as f64 / best / 1e6
    );
    Ok(())
}
