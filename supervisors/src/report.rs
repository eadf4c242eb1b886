//! What a run reports: shared between the recoverer and the launcher.
#![allow(clippy::derive_partial_eq_without_eq)]

use std::collections::BTreeMap;

/// The run's account, filled in as it goes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// Every GSPN firing, in order.
    pub firings: Vec<String>,
    /// When each of them fired, simulated seconds.
    pub fired_at: Vec<f64>,
    /// The behaviours used, in order (a run of one is one entry).
    pub behaviors: Vec<String>,
    /// Each goal's id and whether it was reached.
    pub goal_reached: Vec<(u32, bool)>,
    /// Rates at the start.
    pub rates_before: BTreeMap<String, f64>,
    /// Rates now.
    pub rates_after: BTreeMap<String, f64>,
    /// The rates after each task's learning (eqs. 1–2): when (simulated
    /// seconds), at which firing, and the rates then.
    pub learned: Vec<(f64, String, BTreeMap<String, f64>)>,
    /// The performance indices after the last task (eqs. 8–9).
    pub indices: Vec<(String, f64)>,
    /// The marked places now.
    pub marking: Vec<String>,
    /// Every goal has been dealt with.
    pub finished: bool,
    /// Wall time from an event's arrival at the recoverer to its last
    /// command sent, for each event that led to commands, microseconds.
    pub decision_latency_us: Vec<f64>,
    /// Sums over the Localizer's estimates: position standard deviation
    /// (√ of the mean of the x and y variances), heading standard deviation,
    /// and how many estimates.
    pub pose_std_sums: (f64, f64, u64),
    /// Each Localizer estimate's time (simulated seconds), position and
    /// heading standard deviations, as in `pose_std_sums`.
    pub pose_std: Vec<(f64, f64, f64)>,
    /// When (simulated seconds) each behaviour took over, in order.
    pub behavior_switches: Vec<(f64, String)>,
    /// Each restarted component the recoverer re-commanded: when
    /// (simulated seconds), its path, and the commands it was sent (none:
    /// the marking had nothing for it to do).
    pub resumed: Vec<(f64, String, Vec<String>)>,
    /// Each recovery the policy used: when (simulated seconds), and
    /// which (`replan`, `contour_tracking`, `auto_mapping` for the GSPN;
    /// the tree's recovery leaves for `bt`).
    pub recoveries: Vec<(f64, String)>,
    /// The object map AutoMapping published last.
    pub object_map: Option<std::sync::Arc<interfaces::maps::ObjectMap>>,
}

impl Report {
    /// When the first task ended (its goal reached and learned from), in
    /// simulated seconds.
    pub fn first_task_end(&self) -> Option<f64> {
        self.learned.first().map(|l| l.0)
    }

    /// The mean position and heading standard deviations of the estimates
    /// up to `until` (simulated seconds), or none if there were none.
    pub fn mean_pose_std(&self, until: f64) -> Option<(f64, f64)> {
        let these: Vec<&(f64, f64, f64)> = self.pose_std.iter().filter(|p| p.0 <= until).collect();
        let n = these.len() as f64;
        (n > 0.0).then(|| {
            (
                these.iter().map(|p| p.1).sum::<f64>() / n,
                these.iter().map(|p| p.2).sum::<f64>() / n,
            )
        })
    }
}
