//! `petrinav eval`: the dependability evaluation against the Nav2-style
//! baseline (the engine is `petrinav::eval`), `eval merge` for shards, and
//! a single world run again from its seed with its trajectory plot.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use petrinav::eval::summary::{self, Header, SummaryFile};
use petrinav::eval::worlds::{self, Family};
use petrinav::eval::{self, EvalPlan, EvalPolicy, RunRecord};
use petrinav::plot::{self, EvalPlot};
use petrinav::stack::{self, RunConfig, RunOptions};

/// Arguments of `petrinav eval`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct EvalArgs {
    #[command(subcommand)]
    command: Option<EvalCommand>,
    /// The base config: components, supervisors and recovery settings
    /// (the policy, time limit and scenario are the eval's).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// A family, or `all` (taken in turn).
    #[arg(long, default_value = "all")]
    family: String,
    /// How many worlds in all.
    #[arg(long, default_value_t = 12)]
    scenarios: usize,
    /// The eval's seed: the same seed, the same worlds.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The policies, each on every world: gspn, bt, none, oracle.
    #[arg(long, default_value = "gspn,bt,none", value_delimiter = ',')]
    recovery: Vec<String>,
    /// Where `summary.json` and `report.svg` go.
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
    /// Runs at once, 1 to 256 (default: the cores and half as many again:
    /// a run waiting for a plan from the planner's thread leaves its core
    /// to another; 300 mixed runs on two cores took 114 s on 3 jobs, 125 s
    /// on 2).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Runs only the K-th of N disjoint slices of the worlds: `K/N`.
    #[arg(long)]
    shard: Option<String>,
    /// The maps, in turn: `office` (the shipped one), and Nav2's by name.
    #[arg(long, default_value = "office,depot,warehouse", value_delimiter = ',')]
    maps: Vec<String>,
    /// Where Nav2's maps are.
    #[arg(long, default_value = "../shared/maps/nav2")]
    nav2_maps: PathBuf,
    /// Runs the one world of `--family` on `--map` drawn from this seed (a
    /// summary's `failures` give it), writing each policy's trajectory and
    /// the people's tracks (`people.csv`).
    #[arg(long, requires = "map")]
    world_seed: Option<u64>,
    /// The map of `--world-seed`'s world.
    #[arg(long, requires = "world_seed")]
    map: Option<String>,
}

#[derive(Debug, Subcommand)]
enum EvalCommand {
    /// Combines shards' summaries into the summary one run would give.
    Merge {
        /// The shards' output folders (or their summary.json files).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged summary.json and report.svg go.
        #[arg(long, default_value = "out/eval")]
        out: PathBuf,
    },
}

fn parse_policies(names: &[String]) -> Result<Vec<EvalPolicy>> {
    let mut out = Vec::new();
    for n in names {
        let p = EvalPolicy::parse(n.trim()).with_context(|| {
            format!("--recovery: unknown policy {n:?}; expected gspn, bt, none or oracle")
        })?;
        if !out.contains(&p) {
            out.push(p);
        }
    }
    if out.is_empty() {
        bail!("--recovery: name at least one policy");
    }
    Ok(out)
}

fn parse_families(name: &str) -> Result<Vec<Family>> {
    if name == "all" {
        return Ok(Family::ALL.to_vec());
    }
    let f = Family::parse(name).with_context(|| {
        let known: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
        format!("--family: unknown family {name:?}; expected all or one of {known:?}")
    })?;
    Ok(vec![f])
}

pub(crate) fn run(a: EvalArgs) -> Result<()> {
    if let Some(EvalCommand::Merge { dirs, out }) = a.command {
        return merge(&dirs, &out);
    }
    let config = RunConfig::load(&a.config)?;
    let policies = parse_policies(&a.recovery)?;
    let families = parse_families(&a.family)?;
    let office = config.base_dir.join("maps/office.yaml");
    if let (Some(seed), Some(map)) = (a.world_seed, &a.map) {
        return rerun(&a, &config, &families, &policies, &office, map, seed);
    }
    if a.scenarios == 0 {
        bail!("--scenarios: expected at least 1");
    }
    let shard = a
        .shard
        .as_deref()
        .map(summary::parse_shard)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--shard: {e}"))?;
    let sites =
        eval::load_sites(&a.maps, &office, &a.nav2_maps, &config).map_err(anyhow::Error::msg)?;
    let plan = EvalPlan {
        families: families.clone(),
        scenarios: a.scenarios,
        seed: a.seed,
        policies: policies.clone(),
        shard,
    };
    let jobs = a.jobs.map(usize::from).unwrap_or_else(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        cores + cores / 2
    });
    let total = eval::shard_indices(&plan).len() * policies.len();
    let bar = super::progress::count_bar(total as u64, "eval");
    let done = AtomicUsize::new(0);
    let tick = || {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(n as u64);
    };
    let started = std::time::Instant::now();
    let records =
        eval::run_plan(&config, &sites, &plan, jobs, &tick).map_err(anyhow::Error::msg)?;
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let header = Header {
        seed: a.seed,
        scenarios: a.scenarios,
        families: families.iter().map(|f| f.name().to_string()).collect(),
        maps: a.maps.clone(),
        policies,
        config: a.config.display().to_string(),
    };
    let shard_name = shard.map(|(k, n)| format!("{k}/{n}"));
    let value = summary::summarize(&header, shard_name, &records);
    write(&a.out, &header, &value, &records)?;
    print_table(&header, &value);
    println!(
        "{} runs in {wall:.1} s wall on {jobs} jobs; wrote {}: summary.json, report.svg",
        records.len(),
        a.out.display()
    );
    Ok(())
}

/// Writes `summary.json` and `report.svg` into `dir`.
fn write(
    dir: &std::path::Path,
    header: &Header,
    value: &serde_json::Value,
    records: &[RunRecord],
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    super::write_atomic(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(value)?,
    )?;
    let names: Vec<&str> = header.policies.iter().map(|p| p.name()).collect();
    let mut success = Vec::new();
    let mut times = Vec::new();
    for &p in &header.policies {
        let mut s = Vec::new();
        let mut t = Vec::new();
        for f in &header.families {
            let cell = &value["policies"][p.name()][f.as_str()];
            let rate = cell["success_rate"].as_f64().unwrap_or(0.0);
            let ci = [
                cell["ci95"][0].as_f64().unwrap_or(0.0),
                cell["ci95"][1].as_f64().unwrap_or(1.0),
            ];
            s.push((rate, ci));
            t.push(
                records
                    .iter()
                    .filter(|r| r.policy == p && &r.family == f && r.success)
                    .map(|r| r.time_s)
                    .collect(),
            );
        }
        success.push(s);
        times.push(t);
    }
    let svg = plot::eval_svg(&EvalPlot {
        families: &header.families,
        policies: &names,
        success: &success,
        times: &times,
    })?;
    super::write_atomic(&dir.join("report.svg"), &svg)
}

/// The headline table: policy × family, success rate with its interval,
/// collisions, mean time to goal and the mean error of the position
/// estimate.
fn print_table(header: &Header, value: &serde_json::Value) {
    println!("| policy | family | success | 95% CI | collisions | timeouts | cycles (ended in one) | time to goal (mean / p95) | position error |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for p in &header.policies {
        let mut families = header.families.clone();
        if families.len() > 1 {
            families.push("all".into());
        }
        for f in &families {
            let c = &value["policies"][p.name()][f.as_str()];
            let secs = |k: &str| c[k].as_f64().map_or("–".into(), |v| format!("{v:.1} s"));
            let metres = c["position_error_mean_m"]
                .as_f64()
                .map_or("–".into(), |v| format!("{v:.2} m"));
            println!(
                "| {} | {} | {}/{} ({:.1}%) | {:.1}–{:.1}% | {} | {} | {} ({}) | {} / {} | {metres} |",
                p.name(),
                f,
                c["successes"],
                c["runs"],
                100.0 * c["success_rate"].as_f64().unwrap_or(0.0),
                100.0 * c["ci95"][0].as_f64().unwrap_or(0.0),
                100.0 * c["ci95"][1].as_f64().unwrap_or(1.0),
                c["collisions"],
                c["timeouts"],
                c["cycles"].as_u64().unwrap_or(0),
                c["ended_in_cycle"].as_u64().unwrap_or(0),
                secs("time_to_goal_mean_s"),
                secs("time_to_goal_p95_s"),
            );
        }
    }
}

fn merge(dirs: &[PathBuf], out: &std::path::Path) -> Result<()> {
    let mut files = Vec::new();
    for d in dirs {
        let path = if d.is_dir() {
            d.join("summary.json")
        } else {
            d.clone()
        };
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let f: SummaryFile = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not an eval summary.json (its header and runs)",
                path.display()
            )
        })?;
        files.push((path.display().to_string(), f));
    }
    let value = summary::merge(&files).map_err(anyhow::Error::msg)?;
    let header = files[0].1.header.clone();
    let runs: Vec<RunRecord> = files.into_iter().flat_map(|(_, f)| f.runs).collect();
    write(out, &header, &value, &runs)?;
    print_table(&header, &value);
    println!(
        "merged {} runs; wrote {}: summary.json, report.svg",
        runs.len(),
        out.display()
    );
    Ok(())
}

/// One world again, from its seed, under each policy: its summary and
/// trajectory in `DIR/POLICY/`.
fn rerun(
    a: &EvalArgs,
    config: &RunConfig,
    families: &[Family],
    policies: &[EvalPolicy],
    office: &std::path::Path,
    map: &str,
    seed: u64,
) -> Result<()> {
    let [family] = families else {
        bail!("--world-seed: name the world's one family with --family");
    };
    let sites = eval::load_sites(&[map.to_string()], office, &a.nav2_maps, config)
        .map_err(anyhow::Error::msg)?;
    let world = worlds::draw(&sites[0], *family, seed)?;
    println!(
        "{}: route {:.1} m, limit {:.0} s, alternative {:?}, world {}",
        world.scenario.name,
        world.route_length_m,
        world.time_limit_s,
        world.alternative,
        world.digest()
    );
    for &p in policies {
        let c = eval::policy_config(config, &world, p);
        let scenario = eval::policy_scenario(&world, p);
        let out = stack::run_with(
            &c,
            &RunOptions {
                scenario: Some(scenario),
                ..RunOptions::default()
            },
        )?;
        let dir = a.out.join(p.name());
        super::run::write_outputs(
            &dir,
            &out,
            &format!("{} under {}", world.scenario.name, p.name()),
        )?;
        let mut people = String::from("t_s,id,x,y\n");
        for row in &out.rows {
            for (id, x, y) in &row.people {
                people.push_str(&format!("{:.3},{id},{x:.4},{y:.4}\n", row.t.as_secs_f64()));
            }
        }
        super::write_atomic(&dir.join("people.csv"), &people)?;
        let reached = out.report.goal_reached.iter().all(|g| g.1);
        println!(
            "  {:6} reached {reached}, {:.1} s, {} collisions, {} recoveries; wrote {}",
            p.name(),
            out.sim_time.as_secs_f64(),
            out.collisions.len(),
            out.report.recoveries.len(),
            dir.display()
        );
        for (t, with) in &out.collisions {
            println!("         collision at {:.2} s with {with}", t.as_secs_f64());
        }
    }
    Ok(())
}
