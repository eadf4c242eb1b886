//! The Nav2-style baseline (`bt`) on the paper's scenarios, and a small
//! eval: its counts add up, its worlds are the same for every policy, and
//! two shards merged are the one run.

use std::path::{Path, PathBuf};

use petrinav::eval::summary::{self, Header, SummaryFile};
use petrinav::eval::worlds::Family;
use petrinav::eval::{self, EvalPlan, EvalPolicy, RunRecord};
use petrinav::stack::{self, PolicyName, RunConfig};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn config_for(scenario: &str) -> RunConfig {
    let mut c = RunConfig::load(&root().join("config/default.toml")).expect("the shipped config");
    c.scenario = PathBuf::from(format!("scenarios/{scenario}.toml"));
    c.recovery.policy = PolicyName::Bt;
    c
}

#[test]
fn the_bt_baseline_replans_round_a_blocked_corridor_to_the_goal() {
    let out = stack::run(&config_for("path_blocking_detour"), None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![]);
    // The tree decided, not the net.
    assert!(out.report.firings.is_empty(), "{:?}", out.report.firings);
}

#[test]
fn the_bt_baseline_gets_past_people_its_planner_cannot_plan_between_only_by_clearing_its_costmap() {
    // §5.3: no way round in the planner's map once both people are seen,
    // and gaps beside them the planner leaves to people (their margin) but
    // the robot fits through. Nav2's tree has no ContourTracking: its
    // planner fails, the global costmap is cleared (the context recovery),
    // a plan through the gap is found before the people are seen again,
    // and the controller takes the robot through.
    let mut c = config_for("path_blocking");
    c.time_limit_s = 200.0;
    let out = stack::run(&c, None).expect("the run");
    assert_eq!(out.error, None);
    assert_eq!(out.report.goal_reached, vec![(1, true)]);
    assert_eq!(out.collisions, vec![]);
    let used: Vec<&str> = out.report.recoveries.iter().map(|r| r.1.as_str()).collect();
    assert!(used.contains(&"ClearGlobalCostmap"), "{used:?}");
    assert!(!out.report.behaviors.iter().any(|b| b == "contour_tracking"));
}

fn small_plan(shard: Option<(usize, usize)>) -> EvalPlan {
    EvalPlan {
        families: Family::ALL.to_vec(),
        scenarios: 6,
        seed: 3,
        policies: vec![EvalPolicy::Gspn, EvalPolicy::Bt, EvalPolicy::None],
        shard,
    }
}

fn header(plan: &EvalPlan, maps: &[String]) -> Header {
    Header {
        seed: plan.seed,
        scenarios: plan.scenarios,
        families: plan.families.iter().map(|f| f.name().to_string()).collect(),
        maps: maps.to_vec(),
        policies: plan.policies.clone(),
        config: "config/default.toml".into(),
    }
}

fn as_file(v: &serde_json::Value) -> SummaryFile {
    serde_json::from_value(v.clone()).expect("a summary reads back")
}

#[test]
fn a_small_eval_is_paired_its_counts_add_up_and_two_shards_merge_into_it() {
    let config = RunConfig::load(&root().join("config/default.toml")).expect("the config");
    let maps = vec!["office".to_string(), "depot".to_string()];
    let nav2 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/maps/nav2");
    let sites = eval::load_sites(
        &maps,
        &root().join("config/maps/office.yaml"),
        &nav2,
        &config,
    )
    .expect("the maps");
    let plan = small_plan(None);
    let records: Vec<RunRecord> =
        eval::run_plan(&config, &sites, &plan, 2, &|| {}).expect("the eval");
    assert_eq!(records.len(), 6 * 3);
    assert!(records.iter().all(|r| r.error.is_none()), "{records:#?}");

    // Paired: every policy ran each world, and it was the same world.
    for i in 0..6 {
        let these: Vec<&RunRecord> = records.iter().filter(|r| r.index == i).collect();
        assert_eq!(these.len(), 3, "world {i}");
        assert!(
            these
                .windows(2)
                .all(|w| w[0].world == w[1].world && w[0].seed == w[1].seed),
            "world {i} differs between policies: {these:#?}"
        );
    }
    let mut digests: Vec<&str> = records.iter().map(|r| r.world.as_str()).collect();
    digests.sort_unstable();
    digests.dedup();
    assert_eq!(digests.len(), 6, "six different worlds");

    // The counts add up: per policy, the families sum to `all`, and
    // successes never exceed runs.
    let h = header(&plan, &maps);
    let whole = summary::summarize(&h, None, &records);
    for p in ["gspn", "bt", "none"] {
        let all = &whole["policies"][p]["all"];
        assert_eq!(all["runs"], 6);
        let sum = |k: &str| -> u64 {
            h.families
                .iter()
                .map(|f| whole["policies"][p][f.as_str()][k].as_u64().unwrap_or(0))
                .sum()
        };
        for k in ["runs", "successes", "collisions", "timeouts", "recoveries"] {
            assert_eq!(sum(k), all[k].as_u64().unwrap_or(0), "{p} {k}");
        }
        let (s, n) = (all["successes"].as_u64().unwrap(), 6);
        assert!(s <= n);
        let rate = all["success_rate"].as_f64().unwrap();
        assert!((rate - s as f64 / n as f64).abs() < 1e-12);
        let [lo, hi] = [
            all["ci95"][0].as_f64().unwrap(),
            all["ci95"][1].as_f64().unwrap(),
        ];
        assert!(lo <= rate && rate <= hi, "{p}: {rate} in [{lo}, {hi}]");
    }
    let fails = whole["failures"].as_array().map_or(0, Vec::len);
    let unsuccessful = records.iter().filter(|r| !r.success).count();
    assert_eq!(fails, unsuccessful);

    // Two shards, one job each, merged: the same summary as the whole.
    let shards: Vec<(String, SummaryFile)> = (1..=2)
        .map(|k| {
            let plan = small_plan(Some((k, 2)));
            let r = eval::run_plan(&config, &sites, &plan, 1, &|| {}).expect("a shard");
            let v = summary::summarize(&h, Some(format!("{k}/2")), &r);
            (format!("shard {k}"), as_file(&v))
        })
        .collect();
    let merged = summary::merge(&shards).expect("the shards merge");
    assert_eq!(merged, whole);
    // A shard missing, or given twice, is refused.
    assert!(summary::merge(&shards[..1]).is_err());
    let twice = vec![shards[0].clone(), shards[0].clone()];
    assert!(summary::merge(&twice).is_err());
}
