//! Livelocks: a run that repeats the same recoveries without getting any
//! nearer its goal.
//!
//! A run's recovery steps are its GSPN firings (the recovery ones: every
//! transition but the ObjectRecognizer's t4 and t5, which interleave with
//! anything) or, for the behaviour tree, the recovery leaves it ran. A
//! **cycle** is a pattern of one to three steps that comes round at least
//! [`MIN_REPEATS`] times in a row (`t11 t12 t11 t12 t11 t12`, `t11 t13
//! t14` three times), from the first step of the first round to the last
//! of the last, during which the robot never came [`PROGRESS_M`] nearer
//! the goal than it was at the start (by the true pose, straight-line
//! distance, so a detour that brings it round to the goal is progress
//! once it gets there). A replan at every doorway of a long route is not
//! a cycle; the same replan at one shut door, over and over, is.
//!
//! A run **ends in a cycle** if it did not reach its goal and its last
//! cycle brought it no [`PROGRESS_M`] nearer the goal from the cycle's
//! first step to the end of the run: it was shuttling when time ran out.
//! A run that cycled a while (replanning round walkers) and then reached
//! its goal does not.

use std::time::Duration;

/// The fewest rounds of a pattern that make a cycle.
pub const MIN_REPEATS: usize = 3;
/// How much nearer the goal (metres) the robot must come during the
/// rounds for them to be progress.
pub const PROGRESS_M: f64 = 1.0;

/// A cycle found in a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The steps that come round.
    pub pattern: Vec<String>,
    /// How many times in a row.
    pub repeats: usize,
    /// From and to, simulated seconds.
    pub from_s: f64,
    /// To.
    pub to_s: f64,
    /// How much nearer the goal the robot came at best meanwhile, metres.
    pub progress_m: f64,
}

impl std::fmt::Display for Cycle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ×{} from {:.1} s to {:.1} s, at best {:.2} m nearer the goal",
            self.pattern.join(" "),
            self.repeats,
            self.from_s,
            self.to_s,
            self.progress_m
        )
    }
}

/// The first cycle in `steps` (time, name; in order), given the robot's
/// distance to the goal over time (`distance`: time, metres; in order),
/// or none.
pub fn find(steps: &[(f64, String)], distance: &[(f64, f64)]) -> Option<Cycle> {
    all(steps, distance).into_iter().next()
}

/// The last cycle in `steps` if the robot got no [`PROGRESS_M`] nearer the
/// goal from its first step to the end of `distance` (the run's end).
pub fn ending(steps: &[(f64, String)], distance: &[(f64, f64)]) -> Option<Cycle> {
    let last = all(steps, distance).pop()?;
    let start = distance.iter().find(|d| d.0 >= last.from_s)?.1;
    let best = distance
        .iter()
        .filter(|d| d.0 >= last.from_s)
        .map(|d| d.1)
        .min_by(f64::total_cmp)?;
    (start - best < PROGRESS_M).then_some(last)
}

/// Every cycle in `steps`, in order, none overlapping the one before.
fn all(steps: &[(f64, String)], distance: &[(f64, f64)]) -> Vec<Cycle> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some((c, next)) = first_from(steps, distance, from) {
        out.push(c);
        from = next;
    }
    out
}

/// The first cycle starting at or after step `from`, and the step after it.
fn first_from(
    steps: &[(f64, String)],
    distance: &[(f64, f64)],
    from: usize,
) -> Option<(Cycle, usize)> {
    let at = |t: f64| -> Option<f64> {
        let k = distance.partition_point(|d| d.0 < t);
        distance
            .get(k.min(distance.len().saturating_sub(1)))
            .map(|d| d.1)
    };
    let best_between = |a: f64, b: f64| -> Option<f64> {
        distance
            .iter()
            .filter(|d| d.0 >= a && d.0 <= b)
            .map(|d| d.1)
            .min_by(f64::total_cmp)
    };
    let names: Vec<&str> = steps.iter().map(|s| s.1.as_str()).collect();
    for i in from..names.len() {
        for len in 1..=3 {
            if i + len > names.len() {
                break;
            }
            let pattern = &names[i..i + len];
            // A pattern that is itself a repeat (`t11 t11`) is the shorter one's.
            if len > 1 && pattern.iter().all(|n| *n == pattern[0]) {
                continue;
            }
            let mut repeats = 1;
            while names.get(i + repeats * len..i + (repeats + 1) * len) == Some(pattern) {
                repeats += 1;
            }
            if repeats < MIN_REPEATS {
                continue;
            }
            let (from_s, to_s) = (steps[i].0, steps[i + repeats * len - 1].0);
            let (Some(start), Some(best)) = (at(from_s), best_between(from_s, to_s)) else {
                continue;
            };
            let progress_m = start - best;
            if progress_m < PROGRESS_M {
                let cycle = Cycle {
                    pattern: pattern.iter().map(|s| s.to_string()).collect(),
                    repeats,
                    from_s,
                    to_s,
                    progress_m,
                };
                return Some((cycle, i + repeats * len));
            }
        }
    }
    None
}

/// The distance from the true pose to `goal` at each row's time.
pub fn distances(rows: &[sim_backend::TrajectoryRow], goal: (f64, f64)) -> Vec<(f64, f64)> {
    rows.iter()
        .map(|r| {
            (
                Duration::as_secs_f64(&r.t),
                (r.truth.x - goal.0).hypot(r.truth.y - goal.1),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(names: &[&str]) -> Vec<(f64, String)> {
        names
            .iter()
            .enumerate()
            .map(|(i, n)| (i as f64, n.to_string()))
            .collect()
    }

    fn standing(at: f64) -> Vec<(f64, f64)> {
        (0..100).map(|k| (f64::from(k), at)).collect()
    }

    #[test]
    fn the_same_replan_over_and_over_in_one_place_is_a_cycle() {
        let s = steps(&["t11", "t12", "t11", "t12", "t11", "t12", "t7"]);
        let c = find(&s, &standing(5.0)).expect("a cycle");
        assert_eq!(c.pattern, ["t11", "t12"]);
        assert_eq!(c.repeats, 3);
        assert_eq!((c.from_s, c.to_s), (0.0, 5.0));
    }

    #[test]
    fn replans_on_the_way_to_the_goal_are_no_cycle() {
        let s = steps(&["t11", "t12", "t11", "t12", "t11", "t12"]);
        let closing: Vec<(f64, f64)> = (0..100)
            .map(|k| (f64::from(k), 20.0 - 0.5 * f64::from(k)))
            .collect();
        assert_eq!(find(&s, &closing), None);
    }

    #[test]
    fn a_run_ends_in_a_cycle_only_if_the_last_one_went_on_without_progress() {
        let s = steps(&["t11", "t12", "t11", "t12", "t11", "t12"]);
        // Shuttling to the end.
        assert!(ending(&s, &standing(5.0)).is_some());
        // Cycled a while, then drove on to the goal.
        let then_on: Vec<(f64, f64)> = (0..100)
            .map(|k| {
                (
                    f64::from(k),
                    if k < 10 { 20.0 } else { 30.0 - f64::from(k) },
                )
            })
            .collect();
        assert!(find(&s, &then_on).is_some());
        assert_eq!(ending(&s, &then_on), None);
    }

    #[test]
    fn twice_is_not_a_cycle_and_a_long_pattern_is_found() {
        assert_eq!(
            find(&steps(&["t11", "t12", "t11", "t12"]), &standing(3.0)),
            None
        );
        let s = steps(&[
            "t11", "t13", "t14", "t11", "t13", "t14", "t11", "t13", "t14",
        ]);
        let c = find(&s, &standing(3.0)).expect("a cycle");
        assert_eq!(c.pattern, ["t11", "t13", "t14"]);
        assert_eq!(c.repeats, 3);
    }
}
