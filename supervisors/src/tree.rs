//! The supervisor hierarchy of Fig. 3, built from config: the root starts
//! the four control components in order, each with its children, and each
//! router is the supervisor's part of the traffic.
//!
//! ```text
//! /root
//!   /localization   Localizer
//!   /vision         ObjectRecognizer
//!   /mobile         PathPlanner, Mapper, AutoMove, ContourTracking, AutoMapping, base
//!   /ers            ErrorRecoverer
//! ```
//!
//! | message | from | to |
//! |---|---|---|
//! | `Pose` | Localizer | Mapper, AutoMove, ContourTracking, AutoMapping, base; ObjectRecognizer |
//! | `Obstacles` | Mapper | PathPlanner, AutoMove |
//! | `PlanRequest` / `PlanReply` | AutoMove / PathPlanner | each other |
//! | `Velocity` | AutoMove, ContourTracking | base |
//! | `Event` | any component | ErrorRecoverer, through every router on the way |
//! | `Command` | ErrorRecoverer | the component it names |
//! | `MapsUpdated` | AutoMapping | Localizer, ObjectRecognizer, PathPlanner, Mapper |
//!
//! Every hop is a router, so every message travels in its sender's task
//! and a lockstep tick stays deterministic (see `components::actors`).

use std::sync::Arc;
use std::time::Duration;

use components::actors::{
    AutoMappingActor, AutoMoveActor, ContourTrackingActor, Filter, LocalizerActor, MapperActor,
    ObjectRecognizerActor, PathClearance, PathPlannerActor, Placement,
};
use components::auto_mapping::AutoMappingConfig;
use components::config::{ComponentsConfig, LocalizerKind};
use components::localizer::mcl::MclLocalizer;
use components::localizer::EkfLocalizer;
use components::mapper::{Mapper, MapperError};
use components::object_recognizer::ObjectRecognizer;
use components::path_planner::PathPlanner;
use interfaces::geometry::Pose2D;
use interfaces::maps::{GridMap, ObjectMap};
use interfaces::tree::{Component, Tick, TreeMsg};
use nalgebra::Matrix3;
use runtime::{ChildSpec, Restart, Route, RouteFrom, Strategy, SupervisorSpec};
use serde::Deserialize;

use crate::recoverer::RecovererActor;
use crate::supervised::{Ending, Fault, Supervised};

/// One supervisor's restart policy: `[supervisors.mobile]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// `one_for_one`, `one_for_all` or `rest_for_one`.
    pub strategy: StrategyName,
    /// At most this many restarts ...
    pub intensity: usize,
    /// ... within this many seconds (simulated in lockstep).
    pub period_s: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            strategy: StrategyName::OneForOne,
            intensity: 5,
            period_s: 10.0,
        }
    }
}

/// A restart strategy's config name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrategyName {
    /// OTP's one_for_one.
    OneForOne,
    /// OTP's one_for_all.
    OneForAll,
    /// OTP's rest_for_one.
    RestForOne,
}

/// `[supervisors]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionConfig {
    /// The root.
    pub root: SupervisorConfig,
    /// The LocalizationSupervisor.
    pub localization: SupervisorConfig,
    /// The VisionSupervisor.
    pub vision: SupervisorConfig,
    /// The MobileSupervisor.
    pub mobile: SupervisorConfig,
    /// The ErrorRecoverySupervisor.
    pub ers: SupervisorConfig,
}

impl SupervisionConfig {
    /// Checks the values.
    pub fn check(&self) -> Result<(), String> {
        for (name, s) in [
            ("root", self.root),
            ("localization", self.localization),
            ("vision", self.vision),
            ("mobile", self.mobile),
            ("ers", self.ers),
        ] {
            if !(s.period_s.is_finite() && s.period_s > 0.0 && s.period_s < 1e9) {
                return Err(format!(
                    "[supervisors.{name}]: `period_s` must be a positive number of seconds, got {}",
                    s.period_s
                ));
            }
        }
        Ok(())
    }
}

fn supervisor(name: &str, c: SupervisorConfig) -> SupervisorSpec<TreeMsg> {
    let strategy = match c.strategy {
        StrategyName::OneForOne => Strategy::OneForOne,
        StrategyName::OneForAll => Strategy::OneForAll,
        StrategyName::RestForOne => Strategy::RestForOne,
    };
    SupervisorSpec::new(name)
        .strategy(strategy)
        .intensity(c.intensity, Duration::from_secs_f64(c.period_s))
}

/// The lockstep sinks of the tick participants, by component (`None` in
/// real time).
#[derive(Debug, Clone, Default)]
pub struct Ticks {
    /// The Localizer's.
    pub localizer: Tick,
    /// The Mapper's.
    pub mapper: Tick,
    /// The ObjectRecognizer's.
    pub object_recognizer: Tick,
    /// AutoMove's.
    pub auto_move: Tick,
    /// ContourTracking's.
    pub contour_tracking: Tick,
    /// AutoMapping's.
    pub auto_mapping: Tick,
}

/// Everything the tree is built from.
pub struct Stack {
    /// The components' kinds and parameters.
    pub components: ComponentsConfig,
    /// Restart strategies and limits.
    pub supervision: SupervisionConfig,
    /// The grid map the robot has.
    pub grid: Arc<GridMap>,
    /// The object map the robot has.
    pub objects: Arc<ObjectMap>,
    /// Where the robot starts, and how sure that is.
    pub start: Pose2D,
    /// The start's covariance.
    pub start_covariance: Matrix3<f64>,
    /// The seed of every sampling component.
    pub seed: u64,
    /// Where AutoMapping saves the maps.
    pub map_dir: Option<std::path::PathBuf>,
    /// The lockstep sinks.
    pub ticks: Ticks,
    /// The base (the robot's wheels: a simulator's or a driver's), a child
    /// of the mobile supervisor.
    pub base: ChildSpec<TreeMsg>,
    /// The ErrorRecoverer, built fresh for each start of its actor.
    pub recoverer: Box<dyn Fn() -> RecovererActor + Send + Sync>,
    /// Failures to inject (`[[faults]]`), by actor path.
    pub faults: Vec<crate::supervised::FaultSpec>,
}

/// Paths of the actors, for the launcher.
pub mod paths {
    /// The Localizer.
    pub const LOCALIZER: &str = "/root/localization/localizer";
    /// The ObjectRecognizer.
    pub const OBJECT_RECOGNIZER: &str = "/root/vision/object_recognizer";
    /// The Mapper.
    pub const MAPPER: &str = "/root/mobile/mapper";
    /// The PathPlanner.
    pub const PATH_PLANNER: &str = "/root/mobile/path_planner";
    /// AutoMove.
    pub const AUTO_MOVE: &str = "/root/mobile/auto_move";
    /// ContourTracking.
    pub const CONTOUR_TRACKING: &str = "/root/mobile/contour_tracking";
    /// AutoMapping.
    pub const AUTO_MAPPING: &str = "/root/mobile/auto_mapping";
    /// The base.
    pub const BASE: &str = "/root/mobile/base";
    /// The ErrorRecoverer.
    pub const RECOVERER: &str = "/root/ers/error_recoverer";
    /// The control components, which `[[faults]]` may name.
    pub const COMPONENTS: [&str; 7] = [
        LOCALIZER,
        OBJECT_RECOGNIZER,
        PATH_PLANNER,
        MAPPER,
        AUTO_MOVE,
        CONTOUR_TRACKING,
        AUTO_MAPPING,
    ];
}

/// The whole tree.
pub fn build(stack: Stack) -> Result<SupervisorSpec<TreeMsg>, String> {
    let Stack {
        components: cfg,
        supervision: sup,
        grid,
        objects,
        start,
        start_covariance,
        seed,
        map_dir,
        ticks,
        base,
        recoverer,
        faults,
    } = stack;
    for (i, f) in faults.iter().enumerate() {
        f.check()?;
        if !paths::COMPONENTS.contains(&f.actor.as_str()) {
            return Err(format!(
                "[[faults]]: `actor` must be one of the components {:?}, got {:?}",
                paths::COMPONENTS,
                f.actor
            ));
        }
        crate::supervised::one_fault_each(&faults[..i], f)?;
    }
    let fault = |path: &str| {
        faults
            .iter()
            .filter(|f| f.actor == path)
            .min_by(|a, b| a.at_s.total_cmp(&b.at_s))
            .map(Fault::new)
    };
    // The likelihood field is built once, here, and cloned for each start.
    let filter: Filter = match cfg.localization.localizer.kind {
        LocalizerKind::Ekf => Filter::Ekf(Box::new(
            EkfLocalizer::new(
                start,
                start_covariance,
                (*objects).clone(),
                cfg.localization.localizer.ekf,
            )
            .map_err(|e| format!("[localization.localizer.ekf]: {e}"))?,
        )),
        LocalizerKind::Mcl => Filter::Mcl(Box::new(
            MclLocalizer::new(
                &grid,
                start,
                start_covariance,
                cfg.localization.localizer.mcl,
                cfg.localization.localizer.seed ^ seed,
            )
            .map_err(|e| format!("[localization.localizer.mcl]: {e}"))?,
        )),
    };
    let localizer_tick = ticks.localizer.clone();
    let localizer_fault = fault(paths::LOCALIZER);
    let localizer_ending = Ending::default();
    let localization = supervisor("localization", sup.localization)
        .child(ChildSpec::worker("localizer", 256, move || {
            Supervised::new(
                LocalizerActor::new(filter.clone(), localizer_tick.clone()),
                localizer_fault.clone(),
                localizer_tick.clone(),
                localizer_ending.clone(),
            )
        }))
        .routes(|n| {
            let localizer = n.child("localizer")?;
            Ok(move |m: &TreeMsg, from: RouteFrom| match (from, m) {
                (RouteFrom::Child(_), _) => Route::Parent,
                (_, TreeMsg::MapsUpdated(_) | TreeMsg::Command(Component::Localizer, _)) => {
                    localizer
                }
                _ => Route::Drop,
            })
        });

    // Built once, here, and cloned for each start.
    let recognizer = ObjectRecognizer::new((*objects).clone(), cfg.vision.object_recognizer)
        .map_err(|e| format!("[vision.object_recognizer]: {e}"))?;
    let vision_tick = ticks.object_recognizer.clone();
    let recognizer_fault = fault(paths::OBJECT_RECOGNIZER);
    let object_recognizer_ending = Ending::default();
    let vision = supervisor("vision", sup.vision)
        .child(ChildSpec::worker("object_recognizer", 256, move || {
            Supervised::new(
                ObjectRecognizerActor::new(recognizer.clone(), vision_tick.clone()),
                recognizer_fault.clone(),
                vision_tick.clone(),
                object_recognizer_ending.clone(),
            )
        }))
        .routes(|n| {
            let recognizer = n.child("object_recognizer")?;
            Ok(move |m: &TreeMsg, from: RouteFrom| match (from, m) {
                (RouteFrom::Child(_), _) => Route::Parent,
                (_, TreeMsg::Pose(_) | TreeMsg::MapsUpdated(_)) => recognizer,
                (_, TreeMsg::Command(Component::ObjectRecognizer, _)) => recognizer,
                _ => Route::Drop,
            })
        });

    let mobile = mobile_supervisor(&cfg, sup, (&grid, &objects), map_dir, &ticks, base, &fault)?;

    let ers = supervisor("ers", sup.ers)
        .child(ChildSpec::worker("error_recoverer", 256, recoverer))
        .routes(|n| {
            let er = n.child("error_recoverer")?;
            Ok(move |m: &TreeMsg, from: RouteFrom| match (from, m) {
                (RouteFrom::Child(_), _) => Route::Parent,
                (_, TreeMsg::Event(_) | TreeMsg::MapsUpdated(_) | TreeMsg::Pose(_)) => er,
                _ => Route::Drop,
            })
        });

    Ok(supervisor("root", sup.root)
        .child(ChildSpec::supervisor(localization))
        .child(ChildSpec::supervisor(vision))
        .child(ChildSpec::supervisor(mobile))
        .child(ChildSpec::supervisor(ers))
        .routes(|n| {
            let (localization, vision, mobile, ers) = (
                n.child("localization")?,
                n.child("vision")?,
                n.child("mobile")?,
                n.child("ers")?,
            );
            let pose = n.children(&["mobile", "vision", "ers"])?;
            let maps = n.children(&["localization", "vision", "mobile", "ers"])?;
            Ok(move |m: &TreeMsg, _from: RouteFrom| match m {
                TreeMsg::Pose(_) => pose,
                TreeMsg::Event(_) => ers,
                TreeMsg::MapsUpdated(_) => maps,
                TreeMsg::Command(Component::Localizer, _) => localization,
                TreeMsg::Command(Component::ObjectRecognizer, _) => vision,
                TreeMsg::Command(..) | TreeMsg::Velocity(_) => mobile,
                _ => Route::Drop,
            })
        }))
}

fn mobile_supervisor(
    cfg: &ComponentsConfig,
    sup: SupervisionConfig,
    (grid, objects): (&Arc<GridMap>, &Arc<ObjectMap>),
    map_dir: Option<std::path::PathBuf>,
    ticks: &Ticks,
    base: ChildSpec<TreeMsg>,
    fault: &dyn Fn(&str) -> Option<Fault>,
) -> Result<SupervisorSpec<TreeMsg>, String> {
    let (planner_fault, mapper_fault, am_fault, ct_fault, amap_fault) = (
        fault(paths::PATH_PLANNER),
        fault(paths::MAPPER),
        fault(paths::AUTO_MOVE),
        fault(paths::CONTOUR_TRACKING),
        fault(paths::AUTO_MAPPING),
    );
    let m = &cfg.mobile;
    let planner = PathPlanner::new(m.path_planner.clone())
        .map_err(|e| format!("[mobile.path_planner]: {e}"))?;
    let planner_grid = Arc::clone(grid);
    // The Mapper's distance transform, like MCL's field, is made once here
    // (not on every start, on a worker) and refused if the grid is not one.
    let mapper = Mapper::new(grid, m.mapper).map_err(|e| match e {
        MapperError::Config(_) => format!("[mobile.mapper]: {e}"),
        MapperError::Grid(_) => format!("the grid map: {e}"),
    })?;
    let mapper_tick = ticks.mapper.clone();
    let placement = Placement::behind(cfg.localization.localizer.kind);
    let (am_cfg, am_grid, am_tick) = (m.auto_move, Arc::clone(grid), ticks.auto_move.clone());
    let am_objects = Arc::clone(objects);
    // AutoMove finds its path blocked where the planner would not plan.
    let am_clearance = PathClearance {
        still_m: m.path_planner.inflation().robot_radius,
        people_m: m.path_planner.dynamic_inflation().robot_radius,
    };
    let (ct_cfg, ct_tick) = (m.contour_tracking, ticks.contour_tracking.clone());
    let (amap_cfg, amap_grid, amap_objects, amap_tick): (AutoMappingConfig, _, _, _) = (
        m.auto_mapping,
        Arc::clone(grid),
        Arc::clone(objects),
        ticks.auto_mapping.clone(),
    );
    let path_planner_ending = Ending::default();
    let mapper_ending = Ending::default();
    let auto_move_ending = Ending::default();
    let contour_tracking_ending = Ending::default();
    let auto_mapping_ending = Ending::default();
    Ok(supervisor("mobile", sup.mobile)
        .child(ChildSpec::worker("path_planner", 64, move || {
            Supervised::new(
                PathPlannerActor::new(planner.clone(), Arc::clone(&planner_grid)),
                planner_fault.clone(),
                None,
                path_planner_ending.clone(),
            )
        }))
        .child(ChildSpec::worker("mapper", 256, move || {
            Supervised::new(
                MapperActor::new(mapper.clone(), placement, mapper_tick.clone()),
                mapper_fault.clone(),
                mapper_tick.clone(),
                mapper_ending.clone(),
            )
        }))
        .child(ChildSpec::worker("auto_move", 256, move || {
            Supervised::new(
                AutoMoveActor::new(am_cfg, Arc::clone(&am_grid), am_tick.clone())
                    .with_path_clearance(am_clearance)
                    .with_known_objects(&am_objects),
                am_fault.clone(),
                am_tick.clone(),
                auto_move_ending.clone(),
            )
        }))
        .child(ChildSpec::worker("contour_tracking", 256, move || {
            Supervised::new(
                ContourTrackingActor::new(ct_cfg, ct_tick.clone()),
                ct_fault.clone(),
                ct_tick.clone(),
                contour_tracking_ending.clone(),
            )
        }))
        .child(
            ChildSpec::worker("auto_mapping", 256, move || {
                Supervised::new(
                    AutoMappingActor::new(
                        amap_cfg,
                        Arc::clone(&amap_grid),
                        Arc::clone(&amap_objects),
                        map_dir.clone(),
                        amap_tick.clone(),
                    ),
                    amap_fault.clone(),
                    amap_tick.clone(),
                    auto_mapping_ending.clone(),
                )
            })
            .restart(Restart::Permanent),
        )
        .child(base)
        .routes(|n| {
            let pose = n.children(&[
                "mapper",
                "auto_move",
                "contour_tracking",
                "auto_mapping",
                "base",
            ])?;
            let obstacles = n.children(&["path_planner", "auto_move"])?;
            let maps_in = n.children(&["path_planner", "mapper"])?;
            let (planner, mapper, auto_move, ct, auto_mapping, base) = (
                n.child("path_planner")?,
                n.child("mapper")?,
                n.child("auto_move")?,
                n.child("contour_tracking")?,
                n.child("auto_mapping")?,
                n.child("base")?,
            );
            let from_auto_mapping = n.from_child("auto_mapping")?;
            Ok(move |msg: &TreeMsg, from: RouteFrom| match msg {
                TreeMsg::Pose(_) => pose,
                TreeMsg::Obstacles(_) => obstacles,
                TreeMsg::PlanRequest(_) => planner,
                TreeMsg::PlanReply(_) => auto_move,
                TreeMsg::Velocity(_) => base,
                TreeMsg::Command(Component::AutoMove, _) => auto_move,
                TreeMsg::Command(Component::ContourTracking, _) => ct,
                TreeMsg::Command(Component::AutoMapping, _) => auto_mapping,
                TreeMsg::Command(Component::PathPlanner, _) => planner,
                TreeMsg::Command(Component::Mapper, _) => mapper,
                // AutoMapping's maps go up for the other frameworks, and
                // come back down to the planner and the Mapper.
                TreeMsg::MapsUpdated(_) if from == from_auto_mapping => Route::Parent,
                TreeMsg::MapsUpdated(_) => maps_in,
                TreeMsg::Event(_) => Route::Parent,
                _ => Route::Drop,
            })
        }))
}
