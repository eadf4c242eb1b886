//! `petrinav eval`: the dependability evaluation. Many worlds, drawn from
//! a seed ([`worlds`]), each run under every recovery policy in lockstep
//! (the same world for each, so the comparison is paired), and the
//! results gathered per policy and family ([`summary`]).
//!
//! The policies are the stack's (`gspn`, `bt`, `none`) and `oracle`: AutoMove
//! alone with a map of the true world (its closures and standing people
//! drawn in, no stale wall), the time-to-goal yardstick.
//!
//! A run's result depends only on its world and policy, never on which
//! thread ran it or how many ran at once, so `--jobs` and `--shard` change
//! how long an eval takes, not what it finds.

pub mod cycles;
pub mod summary;
pub mod worlds;

use std::path::PathBuf;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::stack::{self, PolicyName, RunConfig, RunOptions};
use worlds::{Family, Site, World};

/// A recovery policy under evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalPolicy {
    /// The GSPN ErrorRecoverer.
    Gspn,
    /// The Nav2-style behaviour tree.
    Bt,
    /// AutoMove alone.
    None,
    /// AutoMove alone, on a map of the true world.
    Oracle,
}

impl EvalPolicy {
    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            EvalPolicy::Gspn => "gspn",
            EvalPolicy::Bt => "bt",
            EvalPolicy::None => "none",
            EvalPolicy::Oracle => "oracle",
        }
    }

    /// The policy named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        [
            EvalPolicy::Gspn,
            EvalPolicy::Bt,
            EvalPolicy::None,
            EvalPolicy::Oracle,
        ]
        .into_iter()
        .find(|p| p.name() == s)
    }
}

/// One run: a world under a policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The world's place in the eval's list.
    pub index: usize,
    /// Its family.
    pub family: String,
    /// Its map.
    pub map: String,
    /// Its seed: `petrinav eval --family F --map M --world-seed S` runs it
    /// again.
    pub seed: u64,
    /// The scenario's digest, the same for every policy.
    pub world: String,
    /// The policy.
    pub policy: EvalPolicy,
    /// The goal was reached without a collision.
    pub success: bool,
    /// The goal was reached.
    pub reached: bool,
    /// Collisions.
    pub collisions: usize,
    /// The time limit ran out before the policy was done.
    pub timeout: bool,
    /// Simulated seconds to the end of the run (to the goal, if reached).
    pub time_s: f64,
    /// How far the robot really went, metres.
    pub path_m: f64,
    /// Recoveries the policy used.
    pub recoveries: usize,
    /// The mean distance from the robot's position estimate to the truth
    /// over the run's ticks, metres (none: no estimate was made).
    #[serde(default)]
    pub position_error_mean_m: Option<f64>,
    /// The planned route's length, metres.
    pub route_length_m: f64,
    /// For blocking and door worlds: whether the map had another way.
    pub alternative: Option<bool>,
    /// The run could not be carried out (a broken world): why.
    pub error: Option<String>,
    /// The first livelock in the run: recoveries repeated without getting
    /// nearer the goal ([`cycles`]).
    #[serde(default)]
    pub cycle: Option<String>,
    /// The run failed shuttling: it ended in a cycle ([`cycles::ending`]).
    #[serde(default)]
    pub ended_in_cycle: bool,
}

/// What an eval runs.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// The families, taken in turn.
    pub families: Vec<Family>,
    /// How many worlds in all.
    pub scenarios: usize,
    /// The eval's seed.
    pub seed: u64,
    /// The policies, each on every world.
    pub policies: Vec<EvalPolicy>,
    /// This shard of the worlds: (k, n), the k-th (from 1) of n; none: all.
    pub shard: Option<(usize, usize)>,
}

/// World `index` of the plan: its family, the map it is drawn on (an index
/// into the sites) and its seed. Families are taken in turn, and each
/// family's worlds go round the maps.
pub fn world_slot(plan: &EvalPlan, sites: usize, index: usize) -> (Family, usize, u64) {
    let k = plan.families.len().max(1);
    let family = plan.families[index % k];
    let nth = index / k;
    (
        family,
        nth % sites.max(1),
        worlds::world_seed(plan.seed, family, nth),
    )
}

/// The world indices this plan's shard runs.
pub fn shard_indices(plan: &EvalPlan) -> Vec<usize> {
    (0..plan.scenarios)
        .filter(|i| plan.shard.is_none_or(|(k, n)| i % n == k - 1))
        .collect()
}

/// The run's config for `policy` on `world`, from the base config.
pub fn policy_config(base: &RunConfig, world: &World, policy: EvalPolicy) -> RunConfig {
    let mut c = base.clone();
    c.time_limit_s = world.time_limit_s;
    // Every world starts from the initial rates: nothing is learned from
    // one world for the next, so runs are independent and any order gives
    // the same results.
    c.recovery.state_file = None;
    c.faults.clear();
    c.seed = None;
    c.variant = None;
    c.recovery.policy = match policy {
        EvalPolicy::Gspn => PolicyName::Gspn,
        EvalPolicy::Bt => PolicyName::Bt,
        EvalPolicy::None | EvalPolicy::Oracle => PolicyName::None,
    };
    if world.family.localizes_on_landmarks() {
        c.localization.localizer.kind = components::config::LocalizerKind::Ekf;
    }
    // Every policy on the same stack: only the recovery differs.
    c
}

/// The scenario `policy` runs on `world`: the oracle's knows the true
/// world, every other policy's is the world's own.
pub fn policy_scenario(world: &World, policy: EvalPolicy) -> sim_backend::Scenario {
    match policy {
        EvalPolicy::Oracle => world.oracle_scenario(),
        _ => world.scenario.clone(),
    }
}

/// Runs `world` (index `index`) under `policy`, its actors on `workers`
/// worker threads (0: on the simulator's). The record is the same whatever
/// `workers` is: the run is in lockstep.
pub fn run_world(
    base: &RunConfig,
    index: usize,
    world: &World,
    policy: EvalPolicy,
    workers: usize,
) -> RunRecord {
    let config = policy_config(base, world, policy);
    let scenario = policy_scenario(world, policy);
    let mut record = RunRecord {
        index,
        family: world.family.name().to_string(),
        map: world.map.clone(),
        seed: world.seed,
        world: world.digest(),
        policy,
        success: false,
        reached: false,
        collisions: 0,
        timeout: false,
        time_s: 0.0,
        path_m: 0.0,
        recoveries: 0,
        position_error_mean_m: None,
        route_length_m: world.route_length_m,
        alternative: world.alternative,
        error: None,
        cycle: None,
        ended_in_cycle: false,
    };
    let options = RunOptions {
        scenario: Some(scenario),
        workers,
        ..RunOptions::default()
    };
    match stack::run_with(&config, &options) {
        Ok(out) => {
            let r = &out.report;
            record.reached = !r.goal_reached.is_empty() && r.goal_reached.iter().all(|g| g.1);
            record.collisions = out.collisions.len();
            record.success = record.reached && record.collisions == 0;
            record.timeout = !r.finished;
            record.time_s = out.sim_time.as_secs_f64();
            record.path_m = out
                .rows
                .windows(2)
                .map(|w| w[0].truth.distance(&w[1].truth))
                .sum();
            record.recoveries = r.recoveries.len();
            record.position_error_mean_m = position_error_mean(&out.rows);
            record.error = out.error.clone();
            if let Some((first, ending)) = cycles_in(&config, &out, world) {
                record.cycle = first.map(|c| c.to_string());
                record.ended_in_cycle = !record.reached && ending.is_some();
            }
        }
        Err(e) => record.error = Some(e.to_string()),
    }
    record
}

/// The first cycle of recoveries without progress in a run's outcome, and
/// the one it ended in, if it did.
fn cycles_in(
    config: &RunConfig,
    out: &stack::Outcome,
    world: &World,
) -> Option<(Option<cycles::Cycle>, Option<cycles::Cycle>)> {
    let goal = world.scenario.goals.first()?.pose;
    let steps: Vec<(f64, String)> = if out.report.firings.is_empty() {
        out.report.recoveries.clone()
    } else {
        // The ObjectRecognizer's firings and AutoMove's progress
        // interleave with anything.
        let events = &config.recovery.gspn.events;
        let sighting = |t: &str| {
            ["pose_changed", "pose_unchanged", "progress"]
                .iter()
                .any(|e| events.get(*e).is_some_and(|ts| ts.iter().any(|x| x == t)))
        };
        out.report
            .fired_at
            .iter()
            .zip(&out.report.firings)
            .filter(|(_, t)| !sighting(t))
            .map(|(&at, t)| (at, t.clone()))
            .collect()
    };
    let distance = cycles::distances(&out.rows, (goal[0], goal[1]));
    Some((
        cycles::find(&steps, &distance),
        cycles::ending(&steps, &distance),
    ))
}

/// The mean distance from the estimate to the truth over the rows that
/// have an estimate.
fn position_error_mean(rows: &[sim_backend::TrajectoryRow]) -> Option<f64> {
    let errors: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.estimate.map(|e| e.distance(&r.truth)))
        .filter(|e| e.is_finite())
        .collect();
    (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64)
}

/// Draws every world of the plan's shard and runs it under every policy,
/// on `jobs` threads; `progress` is called after each run. The records come
/// back in (world, policy) order, whatever `jobs` is.
pub fn run_plan(
    base: &RunConfig,
    sites: &[Site],
    plan: &EvalPlan,
    jobs: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<RunRecord>, String> {
    let indices = shard_indices(plan);
    let worlds: Vec<(usize, World)> = indices
        .iter()
        .map(|&i| {
            let (family, site, seed) = world_slot(plan, sites.len(), i);
            worlds::draw(&sites[site], family, seed)
                .map(|w| (i, w))
                .map_err(|e| e.to_string())
        })
        .collect::<Result<_, _>>()?;
    let runs: Vec<(usize, EvalPolicy)> = (0..worlds.len())
        .flat_map(|w| plan.policies.iter().map(move |&p| (w, p)))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| e.to_string())?;
    // Each run on one thread, its simulator's: runs side by side keep the
    // cores busy, and more threads than cores only switch among themselves.
    let workers = 0;
    let records = pool.install(|| {
        runs.par_iter()
            .map(|&(w, policy)| {
                let (index, world) = &worlds[w];
                let r = run_world(base, *index, world, policy, workers);
                progress();
                r
            })
            .collect::<Vec<_>>()
    });
    Ok(records)
}

/// The sites named `names`: `office` is the shipped office map beside the
/// config; any other name is `NAME.yaml` in `nav2_dir`.
pub fn load_sites(
    names: &[String],
    office: &std::path::Path,
    nav2_dir: &std::path::Path,
    base: &RunConfig,
) -> Result<Vec<Site>, String> {
    names
        .iter()
        .map(|n| {
            let yaml: PathBuf = if n == "office" {
                office.to_path_buf()
            } else {
                nav2_dir.join(format!("{n}.yaml"))
            };
            Site::load(n, &yaml, &base.mobile.path_planner).map_err(|e| e.to_string())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use components::config::LocalizerKind;
    use std::path::Path;

    #[test]
    fn moved_landmark_worlds_localize_on_the_landmarks_and_the_rest_as_configured() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let base = RunConfig::load(&root.join("config/default.toml")).expect("the shipped config");
        assert_eq!(base.localization.localizer.kind, LocalizerKind::Mcl);
        let site = Site::load(
            "office",
            &root.join("config/maps/office.yaml"),
            &components::path_planner::PlannerConfig::default(),
        )
        .expect("the office map");
        for family in Family::ALL {
            let world = worlds::draw(&site, family, 3).expect("a world");
            for policy in [EvalPolicy::Gspn, EvalPolicy::Bt, EvalPolicy::Oracle] {
                let want = if family == Family::MovedObjects {
                    LocalizerKind::Ekf
                } else {
                    LocalizerKind::Mcl
                };
                let c = policy_config(&base, &world, policy);
                assert_eq!(c.localization.localizer.kind, want, "{family} {policy:?}");
            }
        }
    }
}
