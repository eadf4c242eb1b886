//! Firing-rate learning, eqs. (1)–(2) of the paper.
//!
//! The ErrorRecoverer records when each marking of the Fig. 4 net was
//! entered during one navigation task. At the goal it turns the time spent in
//! combinations of places into rates:
//!
//! - (1) λ1 = t_{P1&P5}/t_goal, λ2 = t_{P2&P5}/t_goal,
//!   λ3 = (t_{P1&P6} + t_{P2&P6})/t_goal
//! - (2) λ4 = t_{P6}/t_goal, λ5 = t_{P5}/t_goal
//!
//! A rate that comes out 0 is floored at ε = 0.001 (the paper reports
//! λ2 = 0.001 after a run that never used ContourTracking), so the learned net
//! stays a valid GSPN.

use thiserror::Error;

use crate::expr::MarkingExpr;
use crate::model::Net;

/// The floor of a learned rate.
pub const EPSILON: f64 = 0.001;

/// Why a trajectory cannot be learned from.
#[derive(Debug, Error, PartialEq)]
pub enum LearnError {
    /// The trajectory has no samples.
    #[error("the trajectory is empty")]
    Empty,
    /// A sample's time is before the previous one, or not finite.
    #[error("sample {index}: time {time} is not finite or goes backwards")]
    TimeGoesBackwards {
        /// Sample index.
        index: usize,
        /// Its time.
        time: f64,
    },
    /// A sample has the wrong number of places.
    #[error("sample {index}: marking has {got} places, the net has {want}")]
    WrongLength {
        /// Sample index.
        index: usize,
        /// Places in the sample.
        got: usize,
        /// Places in the net.
        want: usize,
    },
    /// The task took no time.
    #[error("the task ends at {end}, not after it starts at {start}")]
    NoDuration {
        /// First sample time.
        start: f64,
        /// End of the task.
        end: f64,
    },
    /// The net lacks a place eqs. (1)–(2) need.
    #[error("the net has no place `{0}`, which eqs. (1)-(2) need")]
    MissingPlace(String),
}

/// A timestamped marking trajectory: each marking is entered at its time and
/// held until the next sample, the last one until `end`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// `(time entered, marking)`, in time order.
    pub samples: Vec<(f64, Vec<u32>)>,
    /// When the task ended (the goal was reached).
    pub end: f64,
}

impl Trajectory {
    fn check(&self, places: usize) -> Result<(), LearnError> {
        let Some(first) = self.samples.first() else {
            return Err(LearnError::Empty);
        };
        let mut prev = f64::NEG_INFINITY;
        for (index, (time, m)) in self.samples.iter().enumerate() {
            if !time.is_finite() || *time < prev {
                return Err(LearnError::TimeGoesBackwards { index, time: *time });
            }
            if m.len() != places {
                return Err(LearnError::WrongLength {
                    index,
                    got: m.len(),
                    want: places,
                });
            }
            prev = *time;
        }
        if !(self.end.is_finite() && self.end > first.0 && self.end >= prev) {
            return Err(LearnError::NoDuration {
                start: first.0,
                end: self.end,
            });
        }
        Ok(())
    }

    /// Total time spent in markings that satisfy `pred`.
    pub fn time_where(&self, pred: impl Fn(&[u32]) -> bool) -> f64 {
        let mut total = 0.0;
        for (k, (t, m)) in self.samples.iter().enumerate() {
            let until = self.samples.get(k + 1).map_or(self.end, |s| s.0);
            if pred(m) {
                total += until - t;
            }
        }
        total
    }

    /// Time from the first sample to the end: t_goal.
    pub fn duration(&self) -> f64 {
        self.samples.first().map_or(0.0, |s| self.end - s.0)
    }
}

/// Fraction of the task spent where `expr` holds.
pub fn occupancy(t: &Trajectory, expr: &MarkingExpr) -> f64 {
    t.time_where(|m| expr.holds(m)) / t.duration()
}

/// λ1..λ5 by eqs. (1)–(2), floored at [`EPSILON`]. The net must have places
/// named `P1`, `P2`, `P5` and `P6` as in Fig. 4.
pub fn learn_error_recoverer_rates(net: &Net, t: &Trajectory) -> Result<[f64; 5], LearnError> {
    t.check(net.places.len())?;
    let idx = |n: &str| {
        net.place_index(n)
            .ok_or_else(|| LearnError::MissingPlace(n.to_string()))
    };
    let (p1, p2, p5, p6) = (idx("P1")?, idx("P2")?, idx("P5")?, idx("P6")?);
    let goal = t.duration();
    let frac = |f: &dyn Fn(&[u32]) -> bool| t.time_where(f) / goal;
    let raw = [
        frac(&|m| m[p1] > 0 && m[p5] > 0),
        frac(&|m| m[p2] > 0 && m[p5] > 0),
        frac(&|m| (m[p1] > 0 || m[p2] > 0) && m[p6] > 0),
        frac(&|m| m[p6] > 0),
        frac(&|m| m[p5] > 0),
    ];
    Ok(raw.map(|r| if r > 0.0 { r } else { EPSILON }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NetBuilder;

    fn fig4_places() -> Net {
        let mut b = NetBuilder::new("places");
        for p in ["P0", "P1", "P2", "P3", "P4", "P5", "P6"] {
            b.place(p, 0);
        }
        b.build().unwrap()
    }

    fn m(marked: &[usize]) -> Vec<u32> {
        let mut v = vec![0; 7];
        for &p in marked {
            v[p] = 1;
        }
        v
    }

    #[test]
    fn learned_rates_are_time_fractions_of_the_task() {
        // 2 s ready, 30 s AutoMove with a matching map, then an object moves:
        // 68 s AutoMove with a changed environment; goal at t = 100.
        let t = Trajectory {
            samples: vec![(0.0, m(&[0, 5])), (2.0, m(&[1, 5])), (32.0, m(&[1, 6]))],
            end: 100.0,
        };
        let l = learn_error_recoverer_rates(&fig4_places(), &t).unwrap();
        assert!((l[0] - 0.30).abs() < 1e-15);
        assert_eq!(l[1], EPSILON, "ContourTracking never ran: floored");
        assert!((l[2] - 0.68).abs() < 1e-15);
        assert!((l[3] - 0.68).abs() < 1e-15);
        assert!((l[4] - 0.32).abs() < 1e-15);
        assert!(
            l[2] > l[0],
            "a changed environment makes AutoMapping the choice"
        );
    }

    #[test]
    fn contour_tracking_with_changed_map_counts_toward_lambda3() {
        let t = Trajectory {
            samples: vec![(10.0, m(&[2, 6])), (14.0, m(&[2, 5]))],
            end: 20.0,
        };
        let l = learn_error_recoverer_rates(&fig4_places(), &t).unwrap();
        assert!((l[2] - 0.4).abs() < 1e-15);
        assert!((l[1] - 0.6).abs() < 1e-15);
        assert_eq!(l[0], EPSILON);
    }

    #[test]
    fn bad_trajectories_are_rejected() {
        let net = fig4_places();
        let empty = Trajectory::default();
        assert_eq!(
            learn_error_recoverer_rates(&net, &empty),
            Err(LearnError::Empty)
        );
        let back = Trajectory {
            samples: vec![(5.0, m(&[0])), (4.0, m(&[1]))],
            end: 9.0,
        };
        assert!(matches!(
            learn_error_recoverer_rates(&net, &back),
            Err(LearnError::TimeGoesBackwards { index: 1, .. })
        ));
        let short = Trajectory {
            samples: vec![(0.0, vec![1, 0])],
            end: 1.0,
        };
        assert!(matches!(
            learn_error_recoverer_rates(&net, &short),
            Err(LearnError::WrongLength { .. })
        ));
        let instant = Trajectory {
            samples: vec![(3.0, m(&[0]))],
            end: 3.0,
        };
        assert!(matches!(
            learn_error_recoverer_rates(&net, &instant),
            Err(LearnError::NoDuration { .. })
        ));
    }
}
