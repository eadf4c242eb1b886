//! The ErrorRecoverer (ER) of Fig. 3: the Fig. 4 GSPN as the live control
//! logic (DESIGN.md §1.3), with no actor in it.
//!
//! - **The live marking.** Events fire the transitions the configured
//!   table maps them to ([`RecoveryConfig::events`]); an event whose
//!   transitions are none of them enabled is logged and ignored.
//! - **Decisions.** Where transitions that the table names as decisions
//!   ([`RecoveryConfig::decisions`]: t1, t2, t3 at P0) are enabled, the
//!   policy picks one: `max-rate` (the paper's reading) or `race` (seeded
//!   sampling with probability λᵢ/Σλ).
//! - **Learning (eqs. 1–2).** The marking trajectory of each task is kept;
//!   when a goal-reaching transition fires, λ1–λ5 are learned from it and
//!   put into the net, and the indices (eqs. 8–9) are recomputed by the
//!   gspn engine. After t10 (AutoMapping done) λ1, λ3, λ4 and λ5 go back to
//!   their initial values.
//! - **Beyond the paper.** t12/t13's weights follow the observed replan
//!   outcomes (a Laplace estimate: found + 1 against failed + 1).
//! - **Persistence.** [`ErrorRecoverer::state`] is what a state file keeps
//!   ([`PersistedState`]); the next run starts from it.

use std::collections::BTreeMap;

use gspn::firing::FiringRule;
use gspn::learning::{learn_error_recoverer_rates, Trajectory};
use gspn::model::{Net, Timing};
use interfaces::messages::ComponentEvent;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How a decision among enabled decision transitions is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
pub enum Decision {
    /// The highest rate wins (the paper: "t1 fires because λ1 = 1000 ≫
    /// 0.001"); ties go to the first declared.
    #[default]
    #[serde(rename = "max-rate")]
    MaxRate,
    /// An exponential race: probability λᵢ/Σλ, seeded.
    #[serde(rename = "race")]
    Race,
}

/// The ER's part of the config: `[recovery]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryConfig {
    /// How decisions are made.
    pub decision: Decision,
    /// Event kind → the transitions it may fire (the first enabled one
    /// fires). Kinds: `auto_move_started`, `pose_changed`,
    /// `pose_unchanged`, `no_path`, `path_found`, `replan_failed`,
    /// `path_clear`, `goal_reached`, `goal_unreachable`,
    /// `auto_mapping_done`.
    pub events: BTreeMap<String, Vec<String>>,
    /// The transitions that are the ER's own decisions.
    pub decisions: Vec<String>,
    /// Transitions after which a task has ended: learning runs.
    pub goal_transitions: Vec<String>,
    /// The transition that ends a map update (λ1, λ3–λ5 reset after it).
    pub map_updated: String,
    /// The transitions learned by eqs. (1)–(2), in the order λ1..λ5.
    pub learned: Vec<String>,
    /// The immediate transitions for "replan found a path" and "switch to
    /// ContourTracking", whose weights follow the replans' outcomes.
    pub replan_outcomes: [String; 2],
    /// A replan that has not answered in this long (simulated) is taken
    /// to have failed, seconds.
    pub replan_timeout_s: f64,
    /// A switch to ContourTracking or a start of AutoMapping that the
    /// component has not accepted in this long (simulated) is taken as
    /// failed: the goal unreachable, the map update done, seconds.
    pub command_timeout_s: f64,
    /// Beyond the paper: while ContourTracking drives, AutoMove is asked
    /// this often whether the planner has a path again (`path_clear`,
    /// t14 in `nets/error_recoverer_handback.toml`), seconds; 0: never.
    /// A person who blocked the corridor for a while walks off, or
    /// ContourTracking has taken the robot past them, and the planner
    /// goes the rest of the way by the map instead of Bug2 along walls.
    pub handback_period_s: f64,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        let ev = |pairs: &[(&str, &[&str])]| {
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.iter().map(|s| s.to_string()).collect()))
                .collect()
        };
        Self {
            decision: Decision::MaxRate,
            events: ev(&[
                ("auto_move_started", &["t1"]),
                ("pose_changed", &["t4"]),
                ("pose_unchanged", &["t5"]),
                ("no_path", &["t11"]),
                ("path_blocked", &["t11"]),
                ("path_found", &["t12"]),
                ("replan_failed", &["t13"]),
                ("goal_reached", &["t6", "t7", "t8", "t9"]),
                ("auto_mapping_done", &["t10"]),
            ]),
            decisions: ["t1", "t2", "t3"].map(String::from).to_vec(),
            goal_transitions: ["t6", "t7", "t8", "t9"].map(String::from).to_vec(),
            map_updated: "t10".into(),
            learned: ["t1", "t2", "t3", "t4", "t5"].map(String::from).to_vec(),
            replan_outcomes: ["t12".into(), "t13".into()],
            replan_timeout_s: 5.0,
            command_timeout_s: 5.0,
            handback_period_s: 0.0,
        }
    }
}

/// What the state file keeps between runs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersistedState {
    /// Format version.
    pub version: u32,
    /// Learned rates, by transition.
    pub rates: BTreeMap<String, f64>,
    /// Tasks learned from so far.
    pub tasks: u64,
    /// Replans that found a path.
    pub replans_found: u64,
    /// Replans that did not.
    pub replans_failed: u64,
}

/// The state file's version.
pub const STATE_VERSION: u32 = 1;

/// The longest time a config may give, seconds (11.6 days): any more is
/// a typo, and `Duration::from_secs_f64` panics not far above.
pub const MAX_SECONDS: f64 = 1e6;

/// A config or net the ER cannot work with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecoveryError {
    /// A name in `[recovery]` is not a transition of the net.
    #[error("[recovery] names `{0}`, which is not a transition of the net")]
    UnknownTransition(String),
    /// A learned or decision transition is not timed.
    #[error("[recovery]: `{0}` must be a timed transition")]
    NotTimed(String),
    /// An event kind the components never send.
    #[error("[recovery.events]: unknown event kind `{0}` (expected one of {1})")]
    UnknownEvent(String, String),
    /// Eqs. (1)–(2) need five transitions.
    #[error("[recovery]: `learned` must name 5 transitions (λ1..λ5), got {0}")]
    LearnedCount(usize),
    /// The command timeout is not a positive number.
    #[error(
        "[recovery.gspn]: `command_timeout_s` must be a number of seconds in (0, 1e6], got {0:?}"
    )]
    CommandTimeout(f64),
    /// `path_clear` names a transition that is not a handback.
    #[error(
        "[recovery.gspn.events]: `path_clear` must name transitions from ContourTracking's place to AutoMove's ({0} and {1}: t14 in nets/error_recoverer_handback.toml) that are not decisions, goal transitions or replan outcomes, got `{2}`"
    )]
    PathClear(String, String, String),
    /// The handback's period is not a number of seconds.
    #[error(
        "[recovery.gspn]: `handback_period_s` must be a number of seconds in [0, 1e6] (0: never), got {0:?}"
    )]
    HandbackPeriod(f64),
    /// The timeout is not a positive number.
    #[error(
        "[recovery.gspn]: `replan_timeout_s` must be a number of seconds in (0, 1e6], got {0:?}"
    )]
    Timeout(f64),
    /// The net's initial marking enables an immediate transition.
    #[error("the net: {0}")]
    Net(String),
}

/// The event kinds, by their config names.
const EVENT_KINDS: [&str; 12] = [
    "auto_move_started",
    "pose_changed",
    "pose_unchanged",
    "no_path",
    "path_blocked",
    "path_found",
    "replan_failed",
    "path_clear",
    "progress",
    "goal_reached",
    "goal_unreachable",
    "auto_mapping_done",
];

/// The config name of an event.
pub fn event_kind(e: &ComponentEvent) -> Option<&'static str> {
    Some(match e {
        ComponentEvent::AutoMoveStarted { .. } => "auto_move_started",
        ComponentEvent::PoseChanged { .. } => "pose_changed",
        ComponentEvent::PoseUnchanged { .. } => "pose_unchanged",
        ComponentEvent::NoPath { .. } => "no_path",
        ComponentEvent::PathBlocked { .. } => "path_blocked",
        ComponentEvent::PathFound { .. } => "path_found",
        ComponentEvent::ReplanFailed { .. } => "replan_failed",
        ComponentEvent::PathClear { .. } => "path_clear",
        ComponentEvent::Progress { .. } => "progress",
        ComponentEvent::GoalReached { .. } => "goal_reached",
        ComponentEvent::GoalUnreachable { .. } => "goal_unreachable",
        ComponentEvent::AutoMappingDone => "auto_mapping_done",
        ComponentEvent::Fault { .. }
        | ComponentEvent::Restarted { .. }
        | ComponentEvent::Accepted { .. }
        | ComponentEvent::BehaviorDone { .. } => return None,
    })
}

/// One firing.
#[derive(Debug, Clone, PartialEq)]
pub struct Fired {
    /// The transition's name.
    pub transition: String,
    /// When, seconds.
    pub at: f64,
    /// The marking after it, as marked place names.
    pub marked: Vec<String>,
    /// Learned rates, when this firing ended a task.
    pub learned: Option<BTreeMap<String, f64>>,
    /// The net's own immediate transitions that fired after it, in order
    /// ([`ErrorRecoverer::automatic`]): `marked` is the marking after them.
    pub then: Vec<String>,
}

/// The most automatic firings one firing may bring on: a net whose
/// immediate transitions loop for ever (a vanishing loop) stops here
/// rather than hanging the recoverer.
const MAX_AUTOMATIC: usize = 1000;

/// The ErrorRecoverer.
#[derive(Debug, Clone)]
pub struct ErrorRecoverer {
    net: Net,
    rule: FiringRule,
    config: RecoveryConfig,
    marking: Vec<u32>,
    rng: ChaCha8Rng,
    initial_rates: BTreeMap<String, f64>,
    decisions: Vec<usize>,
    automatic: Vec<usize>,
    trajectory: Trajectory,
    state: PersistedState,
    firings: Vec<String>,
}

impl ErrorRecoverer {
    /// The ER on `net` (the Fig. 4 net, or one like it), starting from
    /// `state` (a previous run's) when given. The marking starts at the
    /// net's initial marking.
    pub fn new(
        mut net: Net,
        config: RecoveryConfig,
        state: Option<PersistedState>,
        seed: u64,
    ) -> Result<Self, RecoveryError> {
        let tindex = |n: &str| {
            net.transition_index(n)
                .ok_or_else(|| RecoveryError::UnknownTransition(n.to_string()))
        };
        for (kind, ts) in &config.events {
            if !EVENT_KINDS.contains(&kind.as_str()) {
                return Err(RecoveryError::UnknownEvent(
                    kind.clone(),
                    EVENT_KINDS.join(", "),
                ));
            }
            for t in ts {
                tindex(t)?;
            }
        }
        if config.learned.len() != 5 {
            return Err(RecoveryError::LearnedCount(config.learned.len()));
        }
        for t in config.learned.iter().chain(&config.decisions) {
            if net.transitions[tindex(t)?].is_immediate() {
                return Err(RecoveryError::NotTimed(t.clone()));
            }
        }
        for t in config
            .goal_transitions
            .iter()
            .chain(&config.replan_outcomes)
            .chain(std::iter::once(&config.map_updated))
        {
            tindex(t)?;
        }
        if !(config.replan_timeout_s.is_finite()
            && config.replan_timeout_s > 0.0
            && config.replan_timeout_s <= MAX_SECONDS)
        {
            return Err(RecoveryError::Timeout(config.replan_timeout_s));
        }
        if !(config.handback_period_s.is_finite()
            && (0.0..=MAX_SECONDS).contains(&config.handback_period_s))
        {
            return Err(RecoveryError::HandbackPeriod(config.handback_period_s));
        }
        if !(config.command_timeout_s.is_finite()
            && config.command_timeout_s > 0.0
            && config.command_timeout_s <= MAX_SECONDS)
        {
            return Err(RecoveryError::CommandTimeout(config.command_timeout_s));
        }
        let decisions = config
            .decisions
            .iter()
            .map(|t| tindex(t))
            .collect::<Result<Vec<_>, _>>()?;
        // The handback takes the robot from ContourTracking back to
        // AutoMove, and nothing else: a goal transition or a decision
        // named here would end a task, or start one, without its commands.
        let place_of = |d: usize| {
            decisions
                .get(d)
                .and_then(|&t| net.transitions[t].outputs.first())
                .map(|a| a.place)
        };
        let (auto_move, contour) = (place_of(0), place_of(1));
        for t in config.events.get("path_clear").into_iter().flatten() {
            let tr = &net.transitions[tindex(t)?];
            let from_contour = contour.is_some_and(|p| tr.inputs.iter().any(|a| a.place == p));
            let to_auto_move = auto_move.is_some_and(|p| tr.outputs.iter().any(|a| a.place == p));
            let taken = config
                .decisions
                .iter()
                .chain(&config.goal_transitions)
                .chain(&config.replan_outcomes)
                .any(|x| x == t);
            if !from_contour || !to_auto_move || taken {
                let name =
                    |p: Option<usize>| p.map_or("-".to_string(), |p| net.places[p].name.clone());
                return Err(RecoveryError::PathClear(
                    name(contour),
                    name(auto_move),
                    t.clone(),
                ));
            }
        }
        let initial_rates: BTreeMap<String, f64> = net
            .transitions
            .iter()
            .filter_map(|t| match t.timing {
                Timing::Timed { rate, .. } => Some((t.name.clone(), rate)),
                Timing::Immediate { .. } => None,
            })
            .collect();
        let state = state.unwrap_or(PersistedState {
            version: STATE_VERSION,
            ..PersistedState::default()
        });
        for (name, &rate) in &state.rates {
            if let Some(i) = net.transition_index(name) {
                if rate.is_finite() && rate > 0.0 {
                    set_rate(&mut net, i, rate);
                }
            }
        }
        // Immediate transitions that no event names are the net's own
        // (t16 empties the escalation counter when a task ends): they fire
        // as soon as they are enabled, as in the net's analysis.
        let automatic: Vec<usize> = (0..net.transitions.len())
            .filter(|&t| net.transitions[t].is_immediate())
            .filter(|&t| {
                let name = &net.transitions[t].name;
                !config.events.values().flatten().any(|n| n == name)
                    && !config.replan_outcomes.contains(name)
            })
            .collect();
        let marking: Vec<u32> = net.places.iter().map(|p| p.initial).collect();
        let rule = FiringRule::new(&net);
        let mut er = Self {
            net,
            rule,
            config,
            marking,
            rng: ChaCha8Rng::seed_from_u64(seed),
            initial_rates,
            decisions,
            automatic,
            trajectory: Trajectory::default(),
            state,
            firings: Vec::new(),
        };
        er.set_replan_weights();
        Ok(er)
    }

    /// The live marking.
    pub fn marking(&self) -> &[u32] {
        &self.marking
    }

    /// The marked places' names.
    pub fn marked(&self) -> Vec<String> {
        self.net
            .places
            .iter()
            .zip(&self.marking)
            .filter(|(_, &m)| m > 0)
            .map(|(p, _)| p.name.clone())
            .collect()
    }

    /// True when the place called `name` holds a token.
    pub fn is_marked(&self, name: &str) -> bool {
        self.net
            .place_index(name)
            .is_some_and(|i| self.marking[i] > 0)
    }

    /// Every firing so far, in order.
    pub fn firings(&self) -> &[String] {
        &self.firings
    }

    /// The net with the rates as learned so far.
    pub fn net(&self) -> &Net {
        &self.net
    }

    /// The config.
    pub fn config(&self) -> &RecoveryConfig {
        &self.config
    }

    /// Current rate of every timed transition.
    pub fn rates(&self) -> BTreeMap<String, f64> {
        self.net
            .transitions
            .iter()
            .filter_map(|t| match t.timing {
                Timing::Timed { rate, .. } => Some((t.name.clone(), rate)),
                Timing::Immediate { .. } => None,
            })
            .collect()
    }

    /// What a state file should keep now.
    pub fn state(&self) -> PersistedState {
        let mut s = self.state.clone();
        s.rates = self
            .config
            .learned
            .iter()
            .filter_map(|t| self.rates().get(t).map(|&r| (t.clone(), r)))
            .collect();
        s
    }

    fn enabled(&self, t: usize) -> bool {
        let tr = &self.net.transitions[t];
        tr.inputs
            .iter()
            .all(|a| self.marking[a.place] >= a.multiplicity)
            && tr
                .inhibitors
                .iter()
                .all(|a| self.marking[a.place] < a.multiplicity)
    }

    /// Takes `event` at time `at` (seconds): fires the first enabled
    /// transition it maps to. `None` when none is enabled (the event does
    /// not apply in this marking) or the event has no transitions.
    pub fn on_event(&mut self, event: &ComponentEvent, at: f64) -> Option<Fired> {
        let kind = event_kind(event)?;
        let names = self.config.events.get(kind)?.clone();
        let t = names
            .iter()
            .filter_map(|n| self.net.transition_index(n))
            .find(|&t| self.enabled(t))?;
        if self.config.replan_outcomes[0] == self.net.transitions[t].name {
            self.state.replans_found += 1;
        } else if self.config.replan_outcomes[1] == self.net.transitions[t].name {
            self.state.replans_failed += 1;
        }
        self.fire(t, at)
    }

    /// Fires the named transition if it is enabled (a replan timing out is
    /// t13 without an event).
    pub fn fire_named(&mut self, name: &str, at: f64) -> Option<Fired> {
        let t = self.net.transition_index(name)?;
        if !self.enabled(t) {
            return None;
        }
        if self.config.replan_outcomes[1] == name {
            self.state.replans_failed += 1;
        }
        self.fire(t, at)
    }

    /// Where decision transitions are enabled, the policy picks one and it
    /// fires.
    pub fn decide(&mut self, at: f64) -> Option<Fired> {
        let enabled: Vec<(usize, f64)> = self
            .decisions
            .iter()
            .filter(|&&t| self.enabled(t))
            .map(|&t| (t, rate_of(&self.net, t)))
            .collect();
        let (first, _) = *enabled.first()?;
        let pick = match self.config.decision {
            Decision::MaxRate => {
                enabled
                    .iter()
                    .fold((first, f64::NEG_INFINITY), |best, &(t, r)| {
                        if r > best.1 {
                            (t, r)
                        } else {
                            best
                        }
                    })
                    .0
            }
            Decision::Race => {
                let total: f64 = enabled.iter().map(|e| e.1).sum();
                let mut u = self.rng.gen::<f64>() * total;
                let mut pick = first;
                for &(t, r) in &enabled {
                    pick = t;
                    if u < r {
                        break;
                    }
                    u -= r;
                }
                pick
            }
        };
        self.fire(pick, at)
    }

    /// Gives the current task up (its goal was refused, or found
    /// unreachable, which the net has no transition for): the task's
    /// places are emptied and the net is back at its decision place (P0),
    /// ready for the next goal; the environment places (P5, P6) keep what
    /// the task learnt. Nothing is learned from a task given up. Returns
    /// the marked places after.
    pub fn abandon_task(&mut self) -> Vec<String> {
        let mut task = std::collections::BTreeSet::new();
        let mut ready = std::collections::BTreeSet::new();
        let first_out = |t: usize| self.net.transitions[t].outputs.first().map(|a| a.place);
        for &d in &self.decisions {
            for a in &self.net.transitions[d].inputs {
                // An input the decision gives back is context (the
                // environment), not the ready place.
                let kept = self.net.transitions[d]
                    .outputs
                    .iter()
                    .any(|o| o.place == a.place);
                if !kept {
                    ready.insert(a.place);
                }
            }
            task.extend(first_out(d));
        }
        let replans = ["no_path", "path_blocked"]
            .into_iter()
            .filter_map(|e| self.config.events.get(e))
            .flatten();
        for name in replans {
            if let Some(t) = self.net.transition_index(name) {
                // The replan's place and what it counts (the escalation
                // counter, P7): a task given up leaves no recoveries owed.
                task.extend(self.net.transitions[t].outputs.iter().map(|a| a.place));
            }
        }
        for p in task.iter().chain(&ready) {
            self.marking[*p] = 0;
        }
        for p in &ready {
            self.marking[*p] = 1;
        }
        self.trajectory = Trajectory::default();
        self.marked()
    }

    fn fire(&mut self, t: usize, at: f64) -> Option<Fired> {
        let decision = self.decisions.contains(&t);
        let name = self.net.transitions[t].name.clone();
        if decision {
            // A task starts with a decision: its trajectory starts here.
            self.trajectory = Trajectory::default();
        }
        self.rule
            .fire(&self.net, t as u32, &mut self.marking)
            .ok()?;
        self.firings.push(name.clone());
        self.trajectory.samples.push((at, self.marking.clone()));
        let mut learned = None;
        if self.config.goal_transitions.contains(&name) {
            learned = self.learn(at);
        }
        if name == self.config.map_updated {
            // The environment coincides with the map again.
            for n in [0usize, 2, 3, 4] {
                if let Some(l) = self.config.learned.get(n).cloned() {
                    if let (Some(i), Some(&r)) =
                        (self.net.transition_index(&l), self.initial_rates.get(&l))
                    {
                        set_rate(&mut self.net, i, r);
                    }
                }
            }
        }
        if self.config.replan_outcomes.contains(&name) {
            self.set_replan_weights();
        }
        let then = self.settle(at);
        Some(Fired {
            transition: name,
            at,
            marked: self.marked(),
            learned,
            then,
        })
    }

    /// Fires the net's own immediate transitions while any is enabled (the
    /// highest priority first, ties to the first declared), at most
    /// [`MAX_AUTOMATIC`]; their names, in order.
    fn settle(&mut self, at: f64) -> Vec<String> {
        let mut then = Vec::new();
        while then.len() < MAX_AUTOMATIC {
            let next = self
                .automatic
                .iter()
                .copied()
                .filter(|&t| self.enabled(t))
                .max_by_key(|&t| {
                    let priority = match self.net.transitions[t].timing {
                        Timing::Immediate { priority, .. } => priority,
                        Timing::Timed { .. } => 0,
                    };
                    (priority, std::cmp::Reverse(t))
                });
            let Some(t) = next else { break };
            if self
                .rule
                .fire(&self.net, t as u32, &mut self.marking)
                .is_err()
            {
                break;
            }
            let name = self.net.transitions[t].name.clone();
            self.firings.push(name.clone());
            self.trajectory.samples.push((at, self.marking.clone()));
            then.push(name);
        }
        then
    }

    /// The immediate transitions that fire of themselves, by index.
    pub fn automatic(&self) -> Vec<String> {
        self.automatic
            .iter()
            .map(|&t| self.net.transitions[t].name.clone())
            .collect()
    }

    /// Eqs. (1)–(2) over the task that just ended at `end`.
    fn learn(&mut self, end: f64) -> Option<BTreeMap<String, f64>> {
        let mut t = std::mem::take(&mut self.trajectory);
        // The goal firing's own sample is the end, not a marking held.
        t.samples.pop();
        t.end = end;
        let rates = learn_error_recoverer_rates(&self.net, &t).ok()?;
        let mut out = BTreeMap::new();
        for (name, rate) in self.config.learned.clone().iter().zip(rates) {
            if let Some(i) = self.net.transition_index(name) {
                set_rate(&mut self.net, i, rate);
                out.insert(name.clone(), rate);
            }
        }
        self.state.tasks += 1;
        Some(out)
    }

    fn set_replan_weights(&mut self) {
        let (found, failed) = (
            self.state.replans_found as f64 + 1.0,
            self.state.replans_failed as f64 + 1.0,
        );
        for (name, w) in self
            .config
            .replan_outcomes
            .clone()
            .iter()
            .zip([found, failed])
        {
            if let Some(i) = self.net.transition_index(name) {
                if let Timing::Immediate { weight, .. } = &mut self.net.transitions[i].timing {
                    *weight = w;
                }
            }
        }
    }

    /// The performance indices (eqs. 8–9): the net's declared measures at
    /// steady state, with the current rates.
    pub fn indices(&self) -> Result<Vec<(String, f64)>, String> {
        gspn::analysis::analyze(&self.net, &gspn::analysis::AnalysisOptions::default())
            .map(|a| a.measures)
            .map_err(|e| e.to_string())
    }
}

fn rate_of(net: &Net, t: usize) -> f64 {
    match net.transitions[t].timing {
        Timing::Timed { rate, .. } => rate,
        Timing::Immediate { weight, .. } => weight,
    }
}

fn set_rate(net: &mut Net, t: usize, r: f64) {
    if let Timing::Timed { rate, .. } = &mut net.transitions[t].timing {
        *rate = r;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net() -> Net {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/nets/error_recoverer.toml");
        gspn::format::read_file(&path, &Default::default()).expect("the Fig. 4 net")
    }

    fn er() -> ErrorRecoverer {
        ErrorRecoverer::new(net(), RecoveryConfig::default(), None, 1).unwrap()
    }

    #[test]
    fn path_clear_hands_contour_tracking_back_to_auto_move_on_the_handback_net() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/nets/error_recoverer_handback.toml");
        let net = gspn::format::read_file(&path, &Default::default()).expect("the handback net");
        let mut config = RecoveryConfig {
            handback_period_s: 2.0,
            ..RecoveryConfig::default()
        };
        config
            .events
            .insert("path_clear".into(), vec!["t14".into()]);
        let mut er = ErrorRecoverer::new(net, config, None, 1).unwrap();
        er.decide(0.0).unwrap();
        // In P1 there is nothing to hand back.
        assert_eq!(
            fired(&mut er, ComponentEvent::PathClear { goal: 1 }, 0.5),
            None
        );
        assert_eq!(
            fired(&mut er, ComponentEvent::NoPath { goal: 1 }, 1.0).as_deref(),
            Some("t11")
        );
        assert_eq!(
            fired(&mut er, ComponentEvent::ReplanFailed { goal: 1 }, 2.0).as_deref(),
            Some("t13")
        );
        assert_eq!(
            fired(&mut er, ComponentEvent::PathClear { goal: 1 }, 6.0).as_deref(),
            Some("t14")
        );
        assert_eq!(er.marked(), ["P1", "P5"]);
        assert_eq!(
            fired(&mut er, ComponentEvent::GoalReached { goal: 1 }, 9.0).as_deref(),
            Some("t7")
        );
        // t14 joins markings the paper's net has: still 8, 2 vanishing.
        let g = gspn::reach::explore(er.net(), Default::default()).expect("the graph");
        assert_eq!((g.len(), g.vanishing_count()), (8, 2));
    }

    /// The shipped net with escalation, and the events `config/default.toml`
    /// maps to it.
    fn escalating() -> ErrorRecoverer {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/nets/error_recoverer_escalation.toml");
        let net = gspn::format::read_file(&path, &Default::default()).expect("the net");
        let mut config = RecoveryConfig {
            handback_period_s: 2.0,
            ..RecoveryConfig::default()
        };
        for (kind, ts) in [
            ("no_path", &["t11", "t17"][..]),
            ("path_blocked", &["t11", "t17"]),
            ("path_found", &["t12", "t13"]),
            ("path_clear", &["t14"]),
            ("progress", &["t15", "t18"]),
        ] {
            config
                .events
                .insert(kind.into(), ts.iter().map(|t| t.to_string()).collect());
        }
        ErrorRecoverer::new(net, config, None, 1).unwrap()
    }

    fn fired(er: &mut ErrorRecoverer, e: ComponentEvent, at: f64) -> Option<String> {
        er.on_event(&e, at).map(|f| f.transition)
    }

    #[test]
    fn three_replans_without_progress_escalate_to_contour_tracking_whatever_the_planner_finds() {
        let mut er = escalating();
        er.decide(0.0).unwrap();
        let (blocked, found) = (
            ComponentEvent::PathBlocked { goal: 1 },
            ComponentEvent::PathFound { goal: 1 },
        );
        for k in 0..2 {
            assert_eq!(
                fired(&mut er, blocked.clone(), k as f64).as_deref(),
                Some("t11")
            );
            assert_eq!(
                fired(&mut er, found.clone(), k as f64).as_deref(),
                Some("t12")
            );
        }
        // The third: the planner finds the same way again, and the net
        // takes ContourTracking.
        assert_eq!(fired(&mut er, blocked.clone(), 2.0).as_deref(), Some("t11"));
        assert_eq!(fired(&mut er, found.clone(), 2.0).as_deref(), Some("t13"));
        assert_eq!(er.marked(), ["P2", "P5", "P7"]);
        // Handed back with nothing gained, the next block escalates at once.
        let clear = ComponentEvent::PathClear { goal: 1 };
        assert_eq!(fired(&mut er, clear.clone(), 4.0).as_deref(), Some("t14"));
        assert_eq!(fired(&mut er, blocked.clone(), 5.0).as_deref(), Some("t17"));
        assert_eq!(fired(&mut er, found.clone(), 5.0).as_deref(), Some("t13"));
        // ContourTracking's progress counts as AutoMove's does.
        assert_eq!(
            fired(&mut er, ComponentEvent::Progress { goal: 1 }, 6.0).as_deref(),
            Some("t18")
        );
        assert_eq!(fired(&mut er, clear, 7.0).as_deref(), Some("t14"));
        assert_eq!(fired(&mut er, blocked.clone(), 8.0).as_deref(), Some("t11"));
        assert_eq!(fired(&mut er, found.clone(), 8.0).as_deref(), Some("t13"));
        // The counter never passes K.
        let p7 = er.net().place_index("P7").unwrap();
        assert_eq!(er.marking()[p7], 3);
    }

    #[test]
    fn progress_forgets_a_recovery_a_step_and_the_end_of_a_task_forgets_them_all() {
        let mut er = escalating();
        er.decide(0.0).unwrap();
        let p7 = er.net().place_index("P7").unwrap();
        for k in 0..2 {
            fired(&mut er, ComponentEvent::NoPath { goal: 1 }, k as f64);
            fired(&mut er, ComponentEvent::PathFound { goal: 1 }, k as f64);
        }
        assert_eq!(er.marking()[p7], 2);
        assert_eq!(
            fired(&mut er, ComponentEvent::Progress { goal: 1 }, 3.0).as_deref(),
            Some("t15")
        );
        assert_eq!(er.marking()[p7], 1);
        // A block now is the second since progress, not the third: a replan.
        fired(&mut er, ComponentEvent::NoPath { goal: 1 }, 4.0);
        assert_eq!(
            fired(&mut er, ComponentEvent::PathFound { goal: 1 }, 4.0).as_deref(),
            Some("t12")
        );
        let end = er
            .on_event(&ComponentEvent::GoalReached { goal: 1 }, 9.0)
            .expect("the goal");
        assert_eq!(end.transition, "t7");
        assert_eq!(end.then, ["t16", "t16"]);
        assert_eq!(er.marked(), ["P0", "P5"]);
        // A task given up leaves none owed either.
        er.decide(10.0).unwrap();
        fired(&mut er, ComponentEvent::NoPath { goal: 2 }, 11.0);
        er.abandon_task();
        assert_eq!(er.marking()[p7], 0);
    }

    #[test]
    fn the_escalation_net_is_a_bounded_gspn_whose_counter_stops_at_k() {
        let er = escalating();
        let g = gspn::reach::explore(er.net(), Default::default()).expect("the graph");
        let p7 = er.net().place_index("P7").unwrap();
        let most = (0..g.len()).map(|m| g.store.get(m)[p7]).max();
        assert_eq!(most, Some(3));
        // Fig. 4's 8 markings (with t14's arcs), each tangible one at
        // every count the task can reach it with.
        let a = gspn::analysis::analyze(er.net(), &Default::default()).expect("analysis");
        let escalated = a
            .measures
            .iter()
            .find(|m| m.0 == "p_escalated")
            .map(|m| m.1);
        assert!(
            escalated.is_some_and(|p| p > 0.0 && p < 1.0),
            "{escalated:?}"
        );
    }

    #[test]
    fn path_clear_naming_anything_but_a_handback_is_refused() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/nets/error_recoverer_handback.toml");
        let net = gspn::format::read_file(&path, &Default::default()).expect("the handback net");
        for bad in ["t9", "t1", "t7", "t12", "t11"] {
            let mut config = RecoveryConfig::default();
            config
                .events
                .insert("path_clear".into(), vec!["t14".into(), bad.into()]);
            let e = ErrorRecoverer::new(net.clone(), config, None, 1).unwrap_err();
            assert!(
                e.to_string().contains("path_clear") && e.to_string().contains(bad),
                "{e}"
            );
        }
        let mut config = RecoveryConfig::default();
        config
            .events
            .insert("path_clear".into(), vec!["t14".into()]);
        assert!(ErrorRecoverer::new(net, config, None, 1).is_ok());
    }

    #[test]
    fn a_handback_period_that_is_not_a_number_of_seconds_is_refused() {
        for bad in [-1.0, f64::NAN, f64::INFINITY, 1e300] {
            let config = RecoveryConfig {
                handback_period_s: bad,
                ..RecoveryConfig::default()
            };
            let e = ErrorRecoverer::new(net(), config, None, 1).unwrap_err();
            assert!(e.to_string().contains("handback_period_s"), "{e}");
        }
    }

    #[test]
    fn max_rate_starts_auto_move_from_the_initial_rates() {
        let mut er = er();
        assert_eq!(er.marked(), ["P0", "P5"]);
        let f = er.decide(0.0).unwrap();
        assert_eq!(f.transition, "t1");
        assert_eq!(er.marked(), ["P1", "P5"]);
        // Nothing more to decide in P1.
        assert_eq!(er.decide(0.0), None);
    }

    #[test]
    fn the_path_blocking_sequence_fires_t11_t13_then_a_contour_goal() {
        let mut er = er();
        er.decide(0.0);
        let e = |e| (e, 0.0);
        let (no_path, _) = e(ComponentEvent::NoPath { goal: 1 });
        assert_eq!(er.on_event(&no_path, 10.0).unwrap().transition, "t11");
        assert_eq!(er.marked(), ["P4", "P5"]);
        let failed = ComponentEvent::ReplanFailed { goal: 1 };
        assert_eq!(er.on_event(&failed, 11.0).unwrap().transition, "t13");
        assert_eq!(er.marked(), ["P2", "P5"]);
        let reached = ComponentEvent::GoalReached { goal: 1 };
        let f = er.on_event(&reached, 40.0).unwrap();
        assert_eq!(f.transition, "t9");
        assert_eq!(er.firings(), ["t1", "t11", "t13", "t9"]);
        // Learned: 10 s of 40 in P1&P5, 29 in P2&P5 (P4 held 1 s).
        let l = f.learned.unwrap();
        assert!(
            (l["t1"] - 0.25).abs() < 1e-9 && (l["t2"] - 29.0 / 40.0).abs() < 1e-9,
            "{l:?}"
        );
        assert_eq!(l["t3"], gspn::learning::EPSILON);
        // A failed replan raises t13's weight over t12's.
        let w = |n: &str| match er.net().transitions[er.net().transition_index(n).unwrap()].timing {
            Timing::Immediate { weight, .. } => weight,
            _ => 0.0,
        };
        assert!(w("t13") > w("t12"));
    }

    #[test]
    fn a_task_given_up_returns_the_net_to_p0_keeping_what_it_learnt_of_the_map() {
        let mut er = er();
        er.decide(0.0);
        // The map turned out stale (t4), then the goal was unreachable by
        // ContourTracking: no transition of the net says so.
        let changed = ComponentEvent::PoseChanged {
            object: 3,
            observed: interfaces::geometry::Pose2D::new(1.0, 2.0, 0.0),
        };
        er.on_event(&changed, 1.0);
        er.on_event(&ComponentEvent::NoPath { goal: 1 }, 2.0);
        er.on_event(&ComponentEvent::ReplanFailed { goal: 1 }, 3.0);
        assert_eq!(er.marked(), ["P2", "P6"]);
        assert_eq!(er.abandon_task(), ["P0", "P6"]);
        // The next goal is decided on as usual.
        assert!(er.decide(4.0).is_some());
        let mut again = er_waiting_for_a_replan();
        assert_eq!(again.abandon_task(), ["P0", "P5"]);
    }

    fn er_waiting_for_a_replan() -> ErrorRecoverer {
        let mut er = er();
        er.decide(0.0);
        er.on_event(&ComponentEvent::NoPath { goal: 1 }, 1.0);
        assert_eq!(er.marked(), ["P4", "P5"]);
        er
    }

    #[test]
    fn a_changed_environment_teaches_lambda3_over_lambda1_and_t3_fires_next() {
        let mut er = er();
        er.decide(0.0);
        er.on_event(
            &ComponentEvent::PoseChanged {
                object: 3,
                observed: Default::default(),
            },
            3.0,
        )
        .unwrap();
        let f = er
            .on_event(&ComponentEvent::GoalReached { goal: 1 }, 10.0)
            .unwrap();
        assert_eq!(f.transition, "t6");
        let r = er.rates();
        assert!(r["t3"] > r["t1"], "{r:?}");
        assert_eq!(er.decide(10.0).unwrap().transition, "t3");
        let done = er.on_event(&ComponentEvent::AutoMappingDone, 30.0).unwrap();
        assert_eq!(done.transition, "t10");
        // Back to the initial rates after the map update.
        let r = er.rates();
        assert_eq!((r["t1"], r["t3"]), (1000.0, 0.001));
        assert_eq!(er.decide(30.0).unwrap().transition, "t1");
    }

    #[test]
    fn an_event_that_does_not_apply_is_ignored_and_changes_nothing() {
        let mut er = er();
        let before = er.marking().to_vec();
        assert_eq!(
            er.on_event(&ComponentEvent::PathFound { goal: 1 }, 1.0),
            None
        );
        assert_eq!(
            er.on_event(&ComponentEvent::GoalReached { goal: 1 }, 1.0),
            None
        );
        assert_eq!(er.marking(), before);
    }

    #[test]
    fn race_sampling_is_seeded_and_follows_the_rates() {
        let mut picks = BTreeMap::<String, usize>::new();
        for seed in 0..200 {
            let config = RecoveryConfig {
                decision: Decision::Race,
                ..RecoveryConfig::default()
            };
            let mut state = PersistedState::default();
            for (t, r) in [("t1", 1.0), ("t2", 1.0), ("t3", 2.0)] {
                state.rates.insert(t.into(), r);
            }
            let mut er = ErrorRecoverer::new(net(), config, Some(state), seed).unwrap();
            *picks.entry(er.decide(0.0).unwrap().transition).or_default() += 1;
        }
        assert!(
            picks["t3"] > picks["t1"] && picks["t3"] > picks["t2"],
            "{picks:?}"
        );
        assert!(picks["t1"] > 20 && picks["t2"] > 20, "{picks:?}");
    }

    #[test]
    fn a_config_naming_what_the_net_lacks_is_refused() {
        let mut c = RecoveryConfig::default();
        c.events.insert("no_path".into(), vec!["t99".into()]);
        assert_eq!(
            ErrorRecoverer::new(net(), c, None, 1).unwrap_err(),
            RecoveryError::UnknownTransition("t99".into())
        );
        let mut c = RecoveryConfig::default();
        c.events.insert("nopath".into(), vec!["t11".into()]);
        assert!(matches!(
            ErrorRecoverer::new(net(), c, None, 1),
            Err(RecoveryError::UnknownEvent(..))
        ));
        let mut c = RecoveryConfig::default();
        c.decisions.push("t12".into());
        assert_eq!(
            ErrorRecoverer::new(net(), c, None, 1).unwrap_err(),
            RecoveryError::NotTimed("t12".into())
        );
    }

    #[test]
    fn a_saved_state_starts_the_next_run_from_the_learned_rates() {
        let mut er = er();
        er.decide(0.0);
        er.on_event(
            &ComponentEvent::PoseChanged {
                object: 3,
                observed: Default::default(),
            },
            3.0,
        );
        er.on_event(&ComponentEvent::GoalReached { goal: 1 }, 10.0);
        let saved = er.state();
        let json = serde_json::to_string(&saved).unwrap();
        let back: PersistedState = serde_json::from_str(&json).unwrap();
        let next = ErrorRecoverer::new(net(), RecoveryConfig::default(), Some(back), 2).unwrap();
        assert_eq!(next.rates()["t3"], er.rates()["t3"]);
        assert_eq!(next.state().tasks, 1);
    }
}
