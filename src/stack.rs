//! The whole stack in one process: the config file, the supervisor tree of
//! Fig. 3 with its ErrorRecoverer, and the simulated robot in lockstep.
//!
//! ```toml
//! scenario = "scenarios/path_blocking.toml"   # relative to this file
//! time_limit_s = 300
//!
//! [recovery]
//! policy = "gspn"          # or "none": AutoMove alone
//! net = "nets/error_recoverer.toml"
//!
//! [recovery.gspn]          # the ErrorRecoverer (supervisors::error_recoverer)
//! decision = "max-rate"    # or "race"
//!
//! [supervisors.mobile]
//! strategy = "one_for_one"
//!
//! [mobile.path_planner]    # and every other component (components::config)
//! kind = "astar"
//!
//! [[faults]]               # make a component panic once, to test recovery
//! actor = "/root/mobile/auto_move"
//! at_s = 20.0
//! ```
//!
//! Unknown keys and bad values are errors naming the file, the line and the
//! key.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use components::actors::Placement;
use components::config::{ComponentsConfig, LocalizationConfig, MobileConfig, VisionConfig};
use interfaces::messages::NavGoal;
use interfaces::tree::{Tick, TreeMsg};
use nalgebra::Matrix3;
use runtime::{ChildSpec, Clock, System};
use serde::Deserialize;
use sim_backend::{Pacing, SimEvent, Simulator, TrajectoryRow};
use supervisors::error_recoverer::{ErrorRecoverer, PersistedState, RecoveryConfig};
use supervisors::recoverer::{Policy, RecovererActor};
use supervisors::report::Report;
use supervisors::supervised::FaultSpec;
use supervisors::tree::{self, paths, Stack, SupervisionConfig, Ticks};

use crate::bridge::{Base, Consumes, LockstepBridge};

/// A config that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    /// The config file is unreadable or wrong.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong, with line and key.
        message: String,
    },
    /// Something the config names cannot be loaded.
    #[error("{0}")]
    Load(String),
    /// The tree did not start, or the run failed.
    #[error("{0}")]
    Run(String),
}

/// Which recovery.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyName {
    /// The GSPN ErrorRecoverer.
    #[default]
    Gspn,
    /// AutoMove alone.
    None,
    /// The Nav2-style baseline: a behaviour tree.
    Bt,
}

/// `[recovery.bt]`: the Nav2-style baseline.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BtSection {
    /// The behaviour tree (BehaviorTree.CPP XML), relative to the config
    /// file.
    pub tree: PathBuf,
}

impl Default for BtSection {
    fn default() -> Self {
        Self {
            tree: PathBuf::from("bt/navigate_w_replanning_and_recovery.xml"),
        }
    }
}

/// `[recovery]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoverySection {
    /// The policy.
    pub policy: PolicyName,
    /// The ErrorRecoverer's net, relative to the config file.
    pub net: PathBuf,
    /// Where the learned state is kept between runs (relative to the
    /// config file); none: not kept.
    pub state_file: Option<PathBuf>,
    /// The ErrorRecoverer.
    pub gspn: RecoveryConfig,
    /// The behaviour tree baseline.
    pub bt: BtSection,
}

impl Default for RecoverySection {
    fn default() -> Self {
        Self {
            policy: PolicyName::Gspn,
            net: PathBuf::from("nets/error_recoverer.toml"),
            state_file: None,
            gspn: RecoveryConfig::default(),
            bt: BtSection::default(),
        }
    }
}

/// The clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Simulated time, as fast as the computer goes; deterministic.
    #[default]
    Lockstep,
}

/// A run's config file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// The scenario, relative to the config file.
    pub scenario: PathBuf,
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// The scenario's variant, if it has them.
    pub variant: Option<String>,
    /// The clock.
    pub clock: ClockMode,
    /// The run ends here (simulated seconds) if the goals are not done.
    pub time_limit_s: f64,
    /// Standard deviation of the initial pose estimate: metres, radians.
    pub start_std: [f64; 2],
    /// Recovery.
    pub recovery: RecoverySection,
    /// Restart strategies.
    pub supervisors: SupervisionConfig,
    /// The mobile framework's components.
    pub mobile: MobileConfig,
    /// The localization framework's.
    pub localization: LocalizationConfig,
    /// The vision framework's.
    pub vision: VisionConfig,
    /// Failures to inject: `[[faults]]` with `actor` and `at_s`.
    pub faults: Vec<FaultSpec>,
    /// Where the file was read from (not a key).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            scenario: PathBuf::from("scenarios/path_blocking.toml"),
            seed: None,
            variant: None,
            clock: ClockMode::Lockstep,
            time_limit_s: 300.0,
            start_std: [0.02, 0.02],
            recovery: RecoverySection::default(),
            supervisors: SupervisionConfig::default(),
            mobile: MobileConfig::default(),
            localization: LocalizationConfig::default(),
            vision: VisionConfig::default(),
            faults: Vec::new(),
            base_dir: PathBuf::from("."),
        }
    }
}

impl RunConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<Self, StackError> {
        let err = |message: String| StackError::Config {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let mut c: RunConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        c.base_dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        c.check().map_err(err)?;
        Ok(c)
    }

    /// Checks the values.
    pub fn check(&self) -> Result<(), String> {
        self.components().check()?;
        self.supervisors.check()?;
        for (i, f) in self.faults.iter().enumerate() {
            f.check()?;
            if !paths::COMPONENTS.contains(&f.actor.as_str()) {
                return Err(format!(
                    "[[faults]]: `actor` must be one of {:?}, got {:?}",
                    paths::COMPONENTS,
                    f.actor
                ));
            }
            supervisors::supervised::one_fault_each(&self.faults[..i], f)?;
        }
        for (key, t) in [
            ("replan_timeout_s", self.recovery.gspn.replan_timeout_s),
            ("command_timeout_s", self.recovery.gspn.command_timeout_s),
        ] {
            if !(t.is_finite() && t > 0.0 && t <= supervisors::error_recoverer::MAX_SECONDS) {
                return Err(format!(
                    "[recovery.gspn]: `{key}` must be a number of seconds in (0, 1e6], got {t:?}"
                ));
            }
        }
        let period = self.recovery.gspn.handback_period_s;
        if !(period.is_finite()
            && (0.0..=supervisors::error_recoverer::MAX_SECONDS).contains(&period))
        {
            return Err(format!(
                "[recovery.gspn]: `handback_period_s` must be a number of seconds in [0, 1e6] (0: never), got {period:?}"
            ));
        }
        let patience = self.mobile.auto_move.replan_patience_s;
        if self.recovery.policy == PolicyName::Gspn
            && patience >= self.recovery.gspn.replan_timeout_s
        {
            return Err(format!(
                "[mobile.auto_move]: `replan_patience_s` ({patience} s) must be below [recovery.gspn] `replan_timeout_s` ({} s), or the recoverer gives the replan up before AutoMove has tried it again",
                self.recovery.gspn.replan_timeout_s
            ));
        }
        if !(self.time_limit_s.is_finite() && self.time_limit_s > 0.0 && self.time_limit_s <= 1e6) {
            return Err(format!(
                "`time_limit_s` must be a number of seconds in (0, 1e6], got {:?}",
                self.time_limit_s
            ));
        }
        if !self
            .start_std
            .iter()
            .all(|v| v.is_finite() && *v > 0.0 && *v < 100.0)
        {
            return Err(format!(
                "`start_std` must be two positive numbers (m, rad), got {:?}",
                self.start_std
            ));
        }
        Ok(())
    }

    /// The components' part.
    pub fn components(&self) -> ComponentsConfig {
        ComponentsConfig {
            mobile: self.mobile.clone(),
            localization: self.localization.clone(),
            vision: self.vision.clone(),
        }
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }
}

/// How a run went.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The recoverer's account.
    pub report: Report,
    /// The trajectory, one row per tick.
    pub rows: Vec<TrajectoryRow>,
    /// Collisions: when, and with what.
    pub collisions: Vec<(Duration, String)>,
    /// Simulated time at the end.
    pub sim_time: Duration,
    /// Restarts of every actor.
    pub restarts: u64,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
    /// The grid map the robot was given.
    pub map: Arc<interfaces::maps::GridMap>,
    /// The scenario's goals.
    pub goals: Vec<NavGoal>,
    /// The object map the robot was given.
    pub prior_objects: Arc<interfaces::maps::ObjectMap>,
}

impl Outcome {
    /// The mean position and heading standard deviations of the estimates
    /// made while the robot was (truly) within `radius` of one of `near`
    /// (map frame), or none if there were none.
    pub fn mean_pose_std_near(&self, near: &[(f64, f64)], radius: f64) -> Option<(f64, f64)> {
        let within = |t: f64| {
            let k = self
                .rows
                .partition_point(|r| r.t.as_secs_f64() < t)
                .min(self.rows.len().saturating_sub(1));
            self.rows.get(k).is_some_and(|r| {
                near.iter()
                    .any(|&(x, y)| (r.truth.x - x).hypot(r.truth.y - y) <= radius)
            })
        };
        let these: Vec<&(f64, f64, f64)> = self
            .report
            .pose_std
            .iter()
            .filter(|p| within(p.0))
            .collect();
        let n = these.len() as f64;
        (n > 0.0).then(|| {
            (
                these.iter().map(|p| p.1).sum::<f64>() / n,
                these.iter().map(|p| p.2).sum::<f64>() / n,
            )
        })
    }
}

/// Loads the recoverer's state file: a missing file is a first run; a
/// corrupt one is a warning, the initial rates, and the file kept as it is
/// (the returned flag says not to overwrite it).
fn load_state(path: &Path) -> (Option<PersistedState>, bool) {
    match std::fs::read_to_string(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => (None, true),
        Err(e) => {
            tracing::warn!(file = %path.display(), error = %e, "cannot read the recoverer's state: starting from the initial rates");
            (None, false)
        }
        Ok(text) => match serde_json::from_str::<PersistedState>(&text) {
            Ok(s) if s.version == supervisors::error_recoverer::STATE_VERSION => (Some(s), true),
            Ok(s) => {
                tracing::warn!(file = %path.display(), version = s.version, "the recoverer's state has another version: starting from the initial rates, the file is kept");
                (None, false)
            }
            Err(e) => {
                tracing::warn!(file = %path.display(), error = %e, "the recoverer's state is corrupt: starting from the initial rates, the file is kept");
                (None, false)
            }
        },
    }
}

/// Reads the `bt` policy's tree, refusing leaves the baseline does not have.
fn load_tree(path: &Path) -> Result<supervisors::behavior_tree::BehaviorTree, StackError> {
    let tree = supervisors::behavior_tree::BehaviorTree::load(path)
        .map_err(|e| StackError::Load(e.to_string()))?;
    let known = supervisors::nav_leaves::KNOWN;
    if let Some(leaf) = tree
        .leaf_names()
        .into_iter()
        .find(|n| !known.contains(&n.as_str()))
    {
        return Err(StackError::Load(format!(
            "{}: leaf `{leaf}` is not an action the baseline has; expected one of {known:?}",
            path.display()
        )));
    }
    Ok(tree)
}

/// The most worker threads a run may ask for: more than any machine it
/// runs on has cores, and few enough that asking is never an accident
/// that spawns a million threads.
pub const MAX_WORKERS: usize = 256;

/// How [`run_with`] runs: besides the config.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Overrides the config's and the scenario's seed.
    pub seed: Option<u64>,
    /// Paces the lockstep run to the wall clock at this many times real
    /// time (1.0: real time, for watching); none: as fast as it goes.
    pub realtime: Option<f64>,
    /// Called with the simulated time after every tick (a progress bar).
    pub on_tick: Option<&'a (dyn Fn(Duration) + Sync)>,
    /// Runs this scenario instead of the config's file (an eval's
    /// generated world); its map path must be absolute or relative to the
    /// working folder.
    pub scenario: Option<sim_backend::Scenario>,
    /// The actors' worker threads; 0: none, the simulator's own thread
    /// runs them (a current-thread runtime) while it waits for each tick.
    ///
    /// One thread is the fastest: a tick is a chain of stages, each waiting
    /// for the last, so worker threads mostly hand the tick to each other
    /// (measured on the default run, two cores: two workers spent a quarter
    /// of the time in the kernel waking one another). With workers, an
    /// actor that blocks its thread stalls only its worker, and the tick's
    /// deadline reports it; on one thread it stalls the run.
    ///
    /// Runs repeat message for message on one thread. On workers they
    /// repeat too, but for a fault in an actor outside the tick handshake
    /// (the PathPlanner): its restart lands on whichever tick a worker gets
    /// to first.
    pub workers: usize,
}

/// Runs the stack on the config's scenario in lockstep, to the end of its
/// goals or its time limit.
pub fn run(config: &RunConfig, seed: Option<u64>) -> Result<Outcome, StackError> {
    run_with(
        config,
        &RunOptions {
            seed,
            ..RunOptions::default()
        },
    )
}

/// [`run`], with the options.
pub fn run_with(config: &RunConfig, options: &RunOptions<'_>) -> Result<Outcome, StackError> {
    let seed = options.seed;
    let mut scenario_path = config.resolve(&config.scenario);
    let mut scenario = match &options.scenario {
        Some(s) => {
            // Errors name the generated world, not the config's file.
            scenario_path = PathBuf::from(format!("<world {}>", s.name));
            s.clone()
        }
        None => sim_backend::Scenario::read(&scenario_path)
            .map_err(|e| StackError::Load(e.to_string()))?,
    };
    if let Some(s) = seed.or(config.seed) {
        scenario.seed = s;
    }
    let seed = scenario.seed;
    let mut sim = Simulator::new(scenario, &scenario_path, config.variant.as_deref())
        .map_err(|e| StackError::Load(e.to_string()))?;
    let net_path = config.resolve(&config.recovery.net);
    let net = gspn::format::read_file(&net_path, &Default::default())
        .map_err(|e| StackError::Load(e.to_string()))?;
    let (state, may_save) = match &config.recovery.state_file {
        Some(p) => load_state(&config.resolve(p)),
        None => (None, false),
    };
    let state_file = config
        .recovery
        .state_file
        .as_ref()
        .filter(|_| may_save)
        .map(|p| config.resolve(p));
    let er = ErrorRecoverer::new(net, config.recovery.gspn.clone(), state, seed)
        .map_err(|e| StackError::Load(format!("{}: {e}", net_path.display())))?;
    let policy = match config.recovery.policy {
        PolicyName::Gspn => Policy::Gspn,
        PolicyName::None | PolicyName::Bt => Policy::None,
    };
    let bt = match config.recovery.policy {
        PolicyName::Bt => Some(load_tree(&config.resolve(&config.recovery.bt.tree))?),
        _ => None,
    };
    let goals: Vec<NavGoal> = sim
        .scenario()
        .goals
        .iter()
        .enumerate()
        .map(|(i, g)| NavGoal {
            id: i as u32 + 1,
            pose: sim_backend::scenario::pose3(g.pose),
            tolerance: g.tolerance,
        })
        .collect();

    let map = Arc::new(sim.robot_grid_map());
    let prior_objects = Arc::new(sim.prior_object_map());
    let all_goals = goals.clone();
    if options.workers > MAX_WORKERS {
        return Err(StackError::Run(format!(
            "{} worker threads asked for; at most {MAX_WORKERS}",
            options.workers
        )));
    }
    let rt = match options.workers {
        0 => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build(),
        n => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(n)
            .enable_all()
            .build(),
    }
    .map_err(|e| StackError::Run(e.to_string()))?;
    let (clock, driver) = Clock::lockstep();
    let mut bridge = LockstepBridge::<TreeMsg>::new(driver, Duration::from_secs(30));
    let sink = |p: &str| -> Tick { Some(Arc::new(bridge.port_for(p))) };
    let ticks = Ticks {
        localizer: sink(paths::LOCALIZER),
        mapper: sink(paths::MAPPER),
        object_recognizer: sink(paths::OBJECT_RECOGNIZER),
        auto_move: sink(paths::AUTO_MOVE),
        contour_tracking: sink(paths::CONTOUR_TRACKING),
        auto_mapping: sink(paths::AUTO_MAPPING),
    };
    let recoverer_tick = sink(paths::RECOVERER);
    let base_port = bridge.port_for(paths::BASE);
    let report = Arc::new(Mutex::new(Report::default()));
    let recoverer_report = Arc::clone(&report);
    let [sd_xy, sd_th] = config.start_std;
    let stack = Stack {
        components: config.components(),
        supervision: config.supervisors,
        grid: Arc::clone(&map),
        objects: Arc::clone(&prior_objects),
        start: sim.start_pose(),
        start_covariance: Matrix3::from_diagonal(&nalgebra::Vector3::new(
            sd_xy * sd_xy,
            sd_xy * sd_xy,
            sd_th * sd_th,
        )),
        seed,
        map_dir: None,
        ticks,
        base: ChildSpec::worker("base", 256, move || Base::new(base_port.clone())),
        faults: config.faults.clone(),
        recoverer: Box::new(move || {
            let actor = RecovererActor::new(
                er.clone(),
                policy,
                goals.clone(),
                state_file.clone(),
                Arc::clone(&recoverer_report),
                recoverer_tick.clone(),
            );
            match &bt {
                Some(tree) => actor.with_tree(tree.clone()),
                None => actor,
            }
        }),
    };
    let spec = tree::build(stack).map_err(StackError::Load)?;
    let sys = rt
        .block_on(System::start(spec, clock))
        .map_err(|e| StackError::Run(format!("the supervisor tree did not start: {e}")))?;
    let addr = |p: &str| {
        sys.addr(p)
            .ok_or_else(|| StackError::Run(format!("no actor at {p}")))
    };
    let mcl = config.localization.localizer.kind == components::config::LocalizerKind::Mcl;
    let consumes = |scan, odometry, detections| Consumes {
        scan,
        odometry,
        detections,
        bumper: false,
    };
    bridge.participant_in_stage(addr(paths::LOCALIZER)?, consumes(mcl, true, !mcl), 0);
    bridge.participant_in_stage(addr(paths::AUTO_MAPPING)?, consumes(true, true, true), 0);
    let mapper_stage = Placement::behind(config.localization.localizer.kind).stage();
    bridge.participant_in_stage(
        addr(paths::MAPPER)?,
        consumes(true, true, false),
        mapper_stage,
    );
    bridge.participant_in_stage(
        addr(paths::OBJECT_RECOGNIZER)?,
        consumes(false, false, true),
        1,
    );
    bridge.participant_in_stage(addr(paths::AUTO_MOVE)?, consumes(true, false, false), 2);
    bridge.participant_in_stage(
        addr(paths::CONTOUR_TRACKING)?,
        consumes(true, false, false),
        2,
    );
    bridge.participant_in_stage(addr(paths::BASE)?, Consumes::default(), 3);
    bridge.participant_in_stage(addr(paths::RECOVERER)?, Consumes::default(), 3);

    let finished = AtomicBool::new(false);
    let mut rows = Vec::new();
    let mut error = None;
    let limit = Duration::from_secs_f64(config.time_limit_s);
    std::thread::scope(|s| {
        s.spawn(|| {
            let pacing = match options.realtime {
                Some(speed) => Pacing::Realtime { speed },
                None => Pacing::Lockstep,
            };
            sim_backend::run_with(
                &mut sim,
                pacing,
                limit,
                |frames| {
                    if let Some(f) = options.on_tick {
                        f(frames.stamp);
                    }
                    if finished.load(Ordering::SeqCst) {
                        return None;
                    }
                    let c = match rt.block_on(bridge.step(frames)) {
                        Ok(c) => c,
                        Err(e) => {
                            error = Some(e.to_string());
                            return None;
                        }
                    };
                    if report.lock().map(|r| r.finished).unwrap_or(false) {
                        finished.store(true, Ordering::SeqCst);
                    }
                    Some(c)
                },
                |row| rows.push(row),
            )
        });
    });
    let restarts = sys.stats().iter().map(|s| s.restarts()).sum();
    rt.block_on(sys.shutdown())
        .map_err(|e| StackError::Run(format!("shutdown: {e}")))?;
    let mut report = report.lock().map(|r| r.clone()).unwrap_or_default();
    // A goal the run never got to counts as not reached.
    for g in &all_goals {
        if !report.goal_reached.iter().any(|r| r.0 == g.id) {
            report.goal_reached.push((g.id, false));
        }
    }
    let collisions = rows
        .iter()
        .flat_map(|r| {
            r.events.iter().filter_map(move |e| match e {
                SimEvent::Collision { with } => Some((r.t, with.clone())),
                _ => None,
            })
        })
        .collect();
    let sim_time = rows.last().map_or(Duration::ZERO, |r| r.t);
    Ok(Outcome {
        report,
        rows,
        collisions,
        sim_time,
        restarts,
        error,
        map,
        goals: all_goals,
        prior_objects,
    })
}
