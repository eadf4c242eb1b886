//! An eval's `summary.json`: the runs, and per policy and family the
//! success rate with its 95% interval, times, path lengths, collisions,
//! timeouts and recoveries, recomputed from the runs alone, so that shards
//! merged give the summary one run would have.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::{EvalPolicy, RunRecord};

/// What an eval was asked to do: the same for every shard of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The eval's seed.
    pub seed: u64,
    /// Worlds in all (every shard's together).
    pub scenarios: usize,
    /// The families, in turn.
    pub families: Vec<String>,
    /// The maps.
    pub maps: Vec<String>,
    /// The policies.
    pub policies: Vec<EvalPolicy>,
    /// The base config.
    pub config: String,
}

/// `summary.json` as read back, for `eval merge`.
#[derive(Debug, Clone, Deserialize)]
pub struct SummaryFile {
    /// What was asked.
    pub header: Header,
    /// Which shard, `K/N`; none for a whole eval.
    pub shard: Option<String>,
    /// Every run.
    pub runs: Vec<RunRecord>,
}

/// The Wilson score interval for `k` successes in `n`, at 95%.
pub fn wilson95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n) = (k as f64, n as f64);
    let z = 1.959_963_984_540_054_f64;
    let p = k / n;
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    // At k = 0 (k = n) the bound is 0 (1) exactly; computed, it misses by
    // a rounding error, and the interval would not hold the rate.
    let lo = if k == 0.0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    [lo, hi]
}

/// The nearest-rank `q` quantile of `xs` (sorted here).
pub fn quantile(xs: &[f64], q: f64) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// One policy's results over `runs`.
fn cell(runs: &[&RunRecord]) -> Value {
    let n = runs.len();
    let ok: Vec<&&RunRecord> = runs.iter().filter(|r| r.success).collect();
    let times: Vec<f64> = ok.iter().map(|r| r.time_s).collect();
    let paths: Vec<f64> = ok.iter().map(|r| r.path_m).collect();
    let pose_errors: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.position_error_mean_m)
        .collect();
    json!({
        "runs": n,
        "successes": ok.len(),
        "success_rate": if n == 0 { 0.0 } else { ok.len() as f64 / n as f64 },
        "ci95": wilson95(ok.len(), n),
        "collisions": runs.iter().map(|r| r.collisions).sum::<usize>(),
        "timeouts": runs.iter().filter(|r| r.timeout).count(),
        "cycles": runs.iter().filter(|r| r.cycle.is_some()).count(),
        "ended_in_cycle": runs.iter().filter(|r| r.ended_in_cycle).count(),
        "errors": runs.iter().filter(|r| r.error.is_some()).count(),
        "time_to_goal_mean_s": mean(&times),
        "time_to_goal_p95_s": quantile(&times, 0.95),
        "path_length_mean_m": mean(&paths),
        "recoveries": runs.iter().map(|r| r.recoveries).sum::<usize>(),
        "position_error_mean_m": mean(&pose_errors),
        // Runs from a summary older than the field have none: the mean
        // is over this many.
        "position_error_runs": pose_errors.len(),
    })
}

/// The run again, from its seed, with its trajectory plot.
pub fn rerun_command(r: &RunRecord, config: &str) -> String {
    format!(
        "petrinav eval --config {config} --family {} --map {} --world-seed {} --recovery {} --out out/rerun",
        r.family,
        r.map,
        r.seed,
        r.policy.name()
    )
}

/// The summary of `runs` (in any order; they are sorted here).
pub fn summarize(header: &Header, shard: Option<String>, runs: &[RunRecord]) -> Value {
    let mut runs = runs.to_vec();
    runs.sort_by_key(|r| (r.index, r.policy));
    let mut policies = serde_json::Map::new();
    for &p in &header.policies {
        let mine: Vec<&RunRecord> = runs.iter().filter(|r| r.policy == p).collect();
        let mut by_family = serde_json::Map::new();
        for f in &header.families {
            let these: Vec<&RunRecord> = mine.iter().copied().filter(|r| &r.family == f).collect();
            by_family.insert(f.clone(), cell(&these));
        }
        by_family.insert("all".into(), cell(&mine));
        policies.insert(p.name().into(), Value::Object(by_family));
    }
    // Paired: per world, each policy's time over the oracle's, where both
    // reached the goal; and which worlds one policy won and another lost.
    let by_world = |p: EvalPolicy| -> BTreeMap<usize, &RunRecord> {
        runs.iter()
            .filter(|r| r.policy == p)
            .map(|r| (r.index, r))
            .collect()
    };
    let mut paired = serde_json::Map::new();
    if header.policies.contains(&EvalPolicy::Oracle) {
        let oracle = by_world(EvalPolicy::Oracle);
        for &p in header.policies.iter().filter(|&&p| p != EvalPolicy::Oracle) {
            let ratios: Vec<f64> = by_world(p)
                .iter()
                .filter_map(|(i, r)| {
                    let o = oracle.get(i)?;
                    (r.success && o.success && o.time_s > 0.0).then(|| r.time_s / o.time_s)
                })
                .collect();
            paired.insert(
                format!("{}_time_over_oracle", p.name()),
                json!({
                    "worlds": ratios.len(),
                    "median": quantile(&ratios, 0.5),
                    "mean": mean(&ratios),
                    "p95": quantile(&ratios, 0.95),
                }),
            );
        }
    }
    if header.policies.contains(&EvalPolicy::Gspn) {
        let gspn = by_world(EvalPolicy::Gspn);
        for &p in header
            .policies
            .iter()
            .filter(|&&p| !matches!(p, EvalPolicy::Gspn | EvalPolicy::Oracle))
        {
            let other = by_world(p);
            let (mut won, mut lost) = (0, 0);
            for (i, g) in &gspn {
                if let Some(o) = other.get(i) {
                    won += usize::from(g.success && !o.success);
                    lost += usize::from(!g.success && o.success);
                }
            }
            paired.insert(
                format!("gspn_vs_{}", p.name()),
                json!({"gspn_only_succeeded": won, "only_it_succeeded": lost}),
            );
        }
    }
    let failures: Vec<Value> = runs
        .iter()
        .filter(|r| !r.success && r.policy != EvalPolicy::Oracle)
        .map(|r| {
            json!({
                "policy": r.policy.name(),
                "family": r.family,
                "map": r.map,
                "seed": r.seed,
                "why": if let Some(e) = &r.error { e.clone() } else if r.collisions > 0 { format!("{} collisions", r.collisions) } else if r.timeout { "time limit".into() } else { "gave up".into() },
                "cycle": r.cycle,
                "ended_in_cycle": r.ended_in_cycle,
                "rerun": rerun_command(r, &header.config),
            })
        })
        .collect();
    json!({
        "header": header,
        "shard": shard,
        "policies": policies,
        "paired": paired,
        "failures": failures,
        "runs": runs,
    })
}

/// Merges shards' summaries into the one a whole run would have written:
/// they must be shards of the same eval, each once, and all of them.
pub fn merge(files: &[(String, SummaryFile)]) -> Result<Value, String> {
    let Some((first_name, first)) = files.first() else {
        return Err("no summaries to merge".into());
    };
    let mut seen: Vec<(usize, usize)> = Vec::new();
    let mut runs = Vec::new();
    for (name, f) in files {
        if f.header != first.header {
            return Err(format!(
                "{name}: not a shard of the same eval as {first_name} (its header differs)"
            ));
        }
        let shard = match &f.shard {
            Some(s) => parse_shard(s).map_err(|e| format!("{name}: `shard`: {e}"))?,
            None => (1, 1),
        };
        if seen.contains(&shard) {
            return Err(format!("{name}: shard {}/{} given twice", shard.0, shard.1));
        }
        if let Some(&(_, n)) = seen.first() {
            if n != shard.1 {
                return Err(format!(
                    "{name}: shard {}/{} is not one of the {n} shards of the others",
                    shard.0, shard.1
                ));
            }
        }
        seen.push(shard);
        runs.extend(f.runs.iter().cloned());
    }
    let n = seen[0].1;
    if seen.len() != n {
        let missing: Vec<String> = (1..=n)
            .filter(|k| !seen.iter().any(|s| s.0 == *k))
            .map(|k| format!("{k}/{n}"))
            .collect();
        return Err(format!("shards missing: {}", missing.join(", ")));
    }
    Ok(summarize(&first.header, None, &runs))
}

/// `K/N`, 1 ≤ K ≤ N.
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("expected K/N (such as 2/8), got {s:?}"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("expected K/N with whole numbers, got {s:?}"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("expected K/N with whole numbers, got {s:?}"))?;
    if k == 0 || n == 0 || k > n {
        return Err(format!("expected K/N with 1 ≤ K ≤ N, got {s:?}"));
    }
    Ok((k, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_holds_the_rate_and_narrows_with_runs() {
        let [lo, hi] = wilson95(9, 10);
        assert!(lo < 0.9 && 0.9 < hi);
        let [lo2, hi2] = wilson95(900, 1000);
        assert!(hi2 - lo2 < hi - lo);
        assert_eq!(wilson95(0, 0), [0.0, 1.0]);
        let [lo, hi] = wilson95(10, 10);
        assert!(lo > 0.65 && hi == 1.0);
        // None of n: the interval starts at 0 itself, so it holds the rate.
        for n in [1, 6, 7, 500] {
            let [lo, hi] = wilson95(0, n);
            assert!(lo == 0.0 && hi > 0.0 && hi < 1.0, "{n}: {lo} {hi}");
        }
    }

    #[test]
    fn the_p95_is_the_nearest_rank() {
        let xs: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&xs, 0.95), Some(95.0));
        assert_eq!(quantile(&[3.0], 0.95), Some(3.0));
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn a_shard_is_k_of_n() {
        assert_eq!(parse_shard("2/8"), Ok((2, 8)));
        assert!(parse_shard("0/8").is_err());
        assert!(parse_shard("9/8").is_err());
        assert!(parse_shard("two").is_err());
    }
}
