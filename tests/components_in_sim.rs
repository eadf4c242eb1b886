//! Each general component in the simulator, in lockstep, with its real
//! inputs: lidar, odometry and camera frames from the simulator, the
//! Localizer's estimate (never the ground truth), the Mapper's obstacles
//! and the PathPlanner's plans, all through a supervisor's router. A stand-in
//! supervisor (the `Director`) gives the goals and answers "no path" by
//! asking for a replan a little later, as the error recoverer would.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use components::actors::{
    AutoMappingActor, AutoMoveActor, ContourTrackingActor, Filter, LocalizerActor, MapperActor,
    PathClearance, PathPlannerActor, Placement,
};
use components::auto_mapping::AutoMappingConfig;
use components::auto_move::{AutoMoveConfig, OnBlocked};
use components::contour_tracking::ContourConfig;
use components::localizer::mcl::{MclConfig, MclLocalizer};
use components::localizer::{EkfConfig, EkfLocalizer};
use components::mapper::{Mapper, MapperConfig};
use components::path_planner::{Costmap, PathPlanner, PlannerConfig};
use interfaces::geometry::Pose2D;
use interfaces::maps::GridMap;
use interfaces::messages::{ComponentEvent, NavGoal};
use interfaces::tree::{Command, Component, PoseEstimate, Tick, TreeMsg};
use nalgebra::Matrix3;
use petrinav::bridge::{Base, Consumes, LockstepBridge};
use rand::{Rng, SeedableRng};
use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Route, RouteFrom, SupervisorSpec, System,
};
use sim_backend::{Pacing, SimEvent, Simulator, TrajectoryRow};

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/scenarios/{name}.toml"))
}

/// What the Director saw, in order.
#[derive(Debug, Default)]
struct Record {
    events: Vec<(Duration, ComponentEvent)>,
    poses: Vec<PoseEstimate>,
    /// The object maps AutoMapping published.
    maps: Vec<Arc<interfaces::maps::ObjectMap>>,
}

type Shared = Arc<Mutex<Record>>;

/// The stand-in supervisor: the next goal after each one reached; a replan
/// two seconds after "no path"; ContourTracking when asked to.
struct Director {
    goals: VecDeque<NavGoal>,
    driver: Component,
    record: Shared,
    finished: Arc<AtomicBool>,
    /// Map between the first and the second goal reached.
    mapping: bool,
    reached: usize,
    /// Replan at once when AutoMove reports its path blocked, as the
    /// GSPN's t11 then t12 do.
    replan_when_blocked: bool,
}

impl Director {
    async fn next(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        match self.goals.pop_front() {
            Some(g) => ctx
                .send(TreeMsg::Command(self.driver, Command::Go(g)))
                .await
                .map_err(Failure::new),
            None => {
                self.finished.store(true, Ordering::SeqCst);
                Ok(())
            }
        }
    }
}

impl Actor for Director {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Event(e) => {
                self.record
                    .lock()
                    .unwrap()
                    .events
                    .push((ctx.now(), e.clone()));
                match e {
                    ComponentEvent::GoalReached { .. } => {
                        self.reached += 1;
                        let mapping = match (self.mapping, self.reached) {
                            (true, 1) => Some(Command::StartMapping),
                            (true, 2) => Some(Command::FinishMapping),
                            _ => None,
                        };
                        if let Some(c) = mapping.clone() {
                            ctx.send(TreeMsg::Command(Component::AutoMapping, c))
                                .await
                                .map_err(Failure::new)?;
                        }
                        if mapping != Some(Command::FinishMapping) {
                            self.next(ctx).await?;
                        }
                    }
                    ComponentEvent::AutoMappingDone => self.finished.store(true, Ordering::SeqCst),
                    ComponentEvent::NoPath { .. } | ComponentEvent::ReplanFailed { .. } => {
                        ctx.send_after(
                            Duration::from_secs(2),
                            TreeMsg::Command(Component::AutoMove, Command::Replan),
                        );
                    }
                    ComponentEvent::GoalUnreachable { .. } => {
                        self.finished.store(true, Ordering::SeqCst)
                    }
                    ComponentEvent::PathBlocked { .. } if self.replan_when_blocked => ctx
                        .send(TreeMsg::Command(Component::AutoMove, Command::Replan))
                        .await
                        .map_err(Failure::new)?,
                    _ => {}
                }
            }
            // The first goal, and timed decisions: carried out through the
            // router.
            TreeMsg::Command(Component::AutoMove, Command::Replan) => ctx
                .send(TreeMsg::Command(Component::AutoMove, Command::Replan))
                .await
                .map_err(Failure::new)?,
            TreeMsg::Command(_, Command::Resume) => self.next(ctx).await?,
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// Keeps every pose estimate, for the consistency check.
struct Recorder(Shared);

impl Actor for Recorder {
    type Routed = TreeMsg;
    type Msg = TreeMsg;
    async fn handle(&mut self, msg: TreeMsg, _: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Pose(p) => self.0.lock().unwrap().poses.push(p),
            TreeMsg::MapsUpdated(m) => self.0.lock().unwrap().maps.push(m.objects),
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// How a run ended.
struct Outcome {
    rows: Vec<TrajectoryRow>,
    record: Record,
    error: Option<String>,
}

impl Outcome {
    fn collisions(&self) -> Vec<(Duration, String)> {
        self.rows
            .iter()
            .flat_map(|r| {
                r.events.iter().filter_map(move |e| match e {
                    SimEvent::Collision { with } => Some((r.t, with.clone())),
                    _ => None,
                })
            })
            .collect()
    }

    fn reached(&self) -> usize {
        self.record
            .events
            .iter()
            .filter(|(_, e)| matches!(e, ComponentEvent::GoalReached { .. }))
            .count()
    }
}

/// Runs `goals` on `sim` with the given driver (AutoMove or
/// ContourTracking), for at most `limit` of simulated time.
/// Which localizer.
#[derive(Clone, Copy, PartialEq)]
enum Localizer {
    /// The EKF on the camera's landmarks.
    Ekf,
    /// MCL on the lidar.
    Mcl,
}

/// How the stand-in tree is wired besides its components.
#[derive(Clone, Copy)]
struct Wiring {
    /// The planner is given the Mapper's obstacles (else it plans on the
    /// map alone, and only AutoMove's path check sees them).
    planner_sees_obstacles: bool,
    /// AutoMove asks the tree when its path is blocked (the shipped
    /// config's `on_blocked`), and the tree replans at once
    /// ([`Director::replan_when_blocked`]).
    replan_when_blocked: bool,
}

impl Default for Wiring {
    fn default() -> Self {
        Self {
            planner_sees_obstacles: true,
            replan_when_blocked: false,
        }
    }
}

fn run(
    sim: Simulator,
    grid: GridMap,
    goals: Vec<NavGoal>,
    driver: Component,
    localizer: Localizer,
    mapping: bool,
    limit: f64,
) -> Outcome {
    run_wired(
        sim,
        grid,
        (goals, driver),
        localizer,
        mapping,
        limit,
        Wiring::default(),
    )
}

fn run_wired(
    mut sim: Simulator,
    grid: GridMap,
    (goals, driver): (Vec<NavGoal>, Component),
    localizer: Localizer,
    mapping: bool,
    limit: f64,
    wiring: Wiring,
) -> Outcome {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let (clock, lockstep) = Clock::lockstep();
    let mut bridge = LockstepBridge::<TreeMsg>::new(lockstep, Duration::from_secs(30));
    let port = |name: &str| -> Tick { Some(Arc::new(bridge.port_for(&format!("/root/{name}")))) };
    let p_amap = port("auto_mapping");
    let (p_loc, p_map, p_am, p_ct) = (
        port("localizer"),
        port("mapper"),
        port("auto_move"),
        port("contour_tracking"),
    );
    let base_port = bridge.port_for("/root/base");
    let grid = Arc::new(grid);
    let start = sim.start_pose();
    let objects = sim.prior_object_map();
    let record: Shared = Arc::default();
    let finished = Arc::new(AtomicBool::new(false));
    let mut goals: VecDeque<NavGoal> = goals.into();
    let first = goals.pop_front().expect("a goal");
    let (g0, g1, g2, g3, g4) = (
        grid.clone(),
        grid.clone(),
        grid.clone(),
        grid.clone(),
        grid.clone(),
    );
    let objects2 = objects.clone();
    let (r1, r2, f1) = (record.clone(), record.clone(), finished.clone());
    let root = SupervisorSpec::new("root")
        .control(64, move || Director {
            goals: goals.clone(),
            driver,
            record: r1.clone(),
            finished: f1.clone(),
            mapping,
            reached: 0,
            replan_when_blocked: wiring.replan_when_blocked,
        })
        .child(ChildSpec::worker("localizer", 64, move || {
            let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-4, 1e-4, 1e-4));
            let filter = match localizer {
                Localizer::Ekf => Filter::Ekf(Box::new(
                    EkfLocalizer::new(start, cov, objects.clone(), EkfConfig::default())
                        .expect("valid settings"),
                )),
                Localizer::Mcl => Filter::Mcl(Box::new(
                    MclLocalizer::new(&g0, start, cov, MclConfig::default(), 3)
                        .expect("MCL on the map"),
                )),
            };
            LocalizerActor::new(filter, p_loc.clone())
        }))
        .child(ChildSpec::worker("mapper", 64, move || {
            MapperActor::new(
                Mapper::new(&g1, MapperConfig::default()).expect("the scenario's map is a grid"),
                Placement::TickEstimate,
                p_map.clone(),
            )
        }))
        .child(ChildSpec::worker("path_planner", 64, move || {
            PathPlannerActor::new(
                PathPlanner::new(planner_config()).expect("valid settings"),
                g2.clone(),
            )
        }))
        .child(ChildSpec::worker("auto_move", 64, move || {
            // Its path blocked where the planner would not plan, as the
            // shipped tree has it.
            let p = planner_config();
            let config = AutoMoveConfig {
                on_blocked: if wiring.replan_when_blocked {
                    OnBlocked::AskRecoverer
                } else {
                    OnBlocked::Replan
                },
                ..AutoMoveConfig::default()
            };
            AutoMoveActor::new(config, g3.clone(), p_am.clone()).with_path_clearance(
                PathClearance {
                    still_m: p.robot_radius,
                    people_m: p.dynamic_inflation().robot_radius,
                },
            )
        }))
        .child(ChildSpec::worker("contour_tracking", 64, move || {
            ContourTrackingActor::new(ContourConfig::default(), p_ct.clone())
        }))
        .child(ChildSpec::worker("auto_mapping", 64, move || {
            AutoMappingActor::new(
                AutoMappingConfig::default(),
                g4.clone(),
                Arc::new(objects2.clone()),
                None,
                p_amap.clone(),
            )
        }))
        .child(ChildSpec::worker("base", 64, move || {
            Base::new(base_port.clone())
        }))
        .child(ChildSpec::worker("recorder", 4096, move || {
            Recorder(r2.clone())
        }))
        .routes(move |n| {
            let pose = n.children(&[
                "mapper",
                "auto_move",
                "contour_tracking",
                "auto_mapping",
                "base",
                "recorder",
            ])?;
            let maps = n.children(&["localizer", "mapper", "path_planner", "recorder"])?;
            let auto_mapping = n.child("auto_mapping")?;
            let obstacles = if wiring.planner_sees_obstacles {
                n.children(&["path_planner", "auto_move"])?
            } else {
                n.children(&["auto_move"])?
            };
            let (planner, auto_move, ct, base) = (
                n.child("path_planner")?,
                n.child("auto_move")?,
                n.child("contour_tracking")?,
                n.child("base")?,
            );
            Ok(move |m: &TreeMsg, _from: RouteFrom| match m {
                TreeMsg::Pose(_) => pose,
                TreeMsg::Obstacles(_) => obstacles,
                TreeMsg::PlanRequest(_) => planner,
                TreeMsg::PlanReply(_) => auto_move,
                TreeMsg::Velocity(_) => base,
                TreeMsg::Command(Component::AutoMove, _) => auto_move,
                TreeMsg::Command(Component::ContourTracking, _) => ct,
                TreeMsg::Command(Component::AutoMapping, _) => auto_mapping,
                TreeMsg::MapsUpdated(_) => maps,
                TreeMsg::Event(_) => Route::Control,
                _ => Route::Drop,
            })
        });
    let sys = rt
        .block_on(System::start(root, clock))
        .expect("the tree starts");
    let addr = |p: &str| sys.addr(p).unwrap_or_else(|| panic!("{p}"));
    let odometry_and_camera = Consumes {
        odometry: true,
        detections: true,
        scan: localizer == Localizer::Mcl,
        ..Consumes::default()
    };
    let scan = Consumes {
        scan: true,
        ..Consumes::default()
    };
    bridge.participant_in_stage(addr("/root/localizer"), odometry_and_camera, 0);
    bridge.participant_in_stage(addr("/root/mapper"), scan, 1);
    bridge.participant_in_stage(addr("/root/auto_move"), scan, 2);
    bridge.participant_in_stage(addr("/root/contour_tracking"), scan, 2);
    bridge.participant_in_stage(
        addr("/root/auto_mapping"),
        Consumes {
            odometry: true,
            detections: true,
            scan: true,
            bumper: false,
        },
        0,
    );
    bridge.participant_in_stage(addr("/root/base"), Consumes::default(), 3);
    rt.block_on(
        addr(&format!(
            "/root/{}",
            match driver {
                Component::ContourTracking => "contour_tracking",
                _ => "auto_move",
            }
        ))
        .tell(TreeMsg::Command(driver, Command::Go(first))),
    )
    .expect("the first goal");
    let mut rows = Vec::new();
    let mut error = None;
    let sim_thread = std::thread::scope(|s| {
        s.spawn(|| {
            sim_backend::run_with(
                &mut sim,
                Pacing::Lockstep,
                Duration::from_secs_f64(limit),
                |frames| {
                    if finished.load(Ordering::SeqCst) {
                        return None;
                    }
                    match rt.block_on(bridge.step(frames)) {
                        Ok(c) => Some(c),
                        Err(e) => {
                            error = Some(e.to_string());
                            None
                        }
                    }
                },
                |row| rows.push(row),
            )
        })
        .join()
    });
    sim_thread.expect("the simulator thread");
    rt.block_on(sys.shutdown()).expect("a clean shutdown");
    let record = std::mem::take(&mut *record.lock().unwrap());
    Outcome {
        rows,
        record,
        error,
    }
}

/// The shipped planner: the 0.25 m robot's footprint, the inflation as
/// cost, and people given 0.3 m more room (so that it sees no way
/// through the 0.75 m gaps beside the people of `path_blocking`).
fn planner_config() -> PlannerConfig {
    PlannerConfig {
        robot_radius: 0.25,
        inflation_radius: 0.7,
        cost_scaling_factor: 4.0,
        dynamic_margin_m: 0.2,
        ..PlannerConfig::default()
    }
}

/// The costmap's cost 0.55 m from a wall, and less further off.
const CLEAR_COST: u8 = 80;

/// `n` seeded goals at least 0.55 m from any wall, reachable on the map
/// from `start` and from each other.
fn random_goals(sim: &Simulator, n: usize, seed: u64) -> Vec<NavGoal> {
    let grid = &sim.world().map;
    let start = sim.start_pose();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut planner = PathPlanner::new(planner_config()).expect("valid settings");
    // The landmarks are obstacles the grid map does not have.
    let mut objects = Vec::new();
    for o in &sim.prior_object_map().objects {
        for r in 0..grid.height {
            for c in 0..grid.width {
                let (x, y) = grid.cell_to_world((c, r));
                if (x - o.pose.x).hypot(y - o.pose.y) < 0.5 {
                    objects.push((c, r));
                }
            }
        }
    }
    let inflation = planner.config().inflation();
    let costmap = Costmap::build(grid, None, &inflation).with_obstacles(&objects, &inflation);
    let mut goals = Vec::new();
    let mut from = start;
    let mut tries = 0;
    while goals.len() < n {
        tries += 1;
        assert!(
            tries < 10_000_000,
            "no {n} goals clear of the walls on the map"
        );
        let cell = (rng.gen_range(0..grid.width), rng.gen_range(0..grid.height));
        if costmap.get(cell).is_none_or(|c| c > CLEAR_COST) {
            continue;
        }
        let (x, y) = grid.cell_to_world(cell);
        let pose = Pose2D::new(x, y, 0.0);
        if pose.distance(&from) < 3.0 || planner.plan(&costmap, from, pose).is_err() {
            continue;
        }
        goals.push(NavGoal {
            id: goals.len() as u32 + 1,
            pose,
            tolerance: 0.3,
        });
        from = pose;
    }
    goals
}

#[test]
fn auto_move_reaches_twenty_random_goals_among_walkers_without_a_collision() {
    let sim = Simulator::load(&scenario("office_walkers"), None).unwrap();
    let grid = sim.world().map.clone();
    let goals = random_goals(&sim, 20, 7);
    let out = run(
        sim,
        grid,
        goals,
        Component::AutoMove,
        Localizer::Mcl,
        false,
        3000.0,
    );
    assert_eq!(out.error, None);
    assert_eq!(out.collisions(), vec![], "collisions");
    let last = out.rows.last().map(|r| r.t.as_secs_f64()).unwrap_or(0.0);
    assert_eq!(
        out.reached(),
        20,
        "goals reached by {last:.0} s: {:?}",
        out.record.events
    );
}

#[test]
fn the_localizer_stays_within_three_sigma_of_the_truth_along_the_route() {
    let sim = Simulator::load(&scenario("office_walkers"), None).unwrap();
    let grid = sim.world().map.clone();
    let goals = random_goals(&sim, 4, 11);
    let out = run(
        sim,
        grid,
        goals,
        Component::AutoMove,
        Localizer::Ekf,
        false,
        600.0,
    );
    assert_eq!(out.error, None);
    // Where the robot ended, for a run that stalls: under a loaded
    // machine (an eval on both cores) it has failed to reach goal 4 in
    // 2 of 9 runs, not yet traced.
    let last = out.rows.last().map(|r| (r.t, r.truth));
    assert_eq!(
        out.reached(),
        4,
        "{:?}; the last tick and true pose: {last:?}",
        out.record.events
    );
    // The estimate of each tick against the truth of the same tick.
    let truth: std::collections::HashMap<Duration, Pose2D> =
        out.rows.iter().map(|r| (r.t, r.truth)).collect();
    let (mut inside, mut total) = (0usize, 0usize);
    for p in &out.record.poses {
        let Some(t) = truth.get(&p.stamp) else {
            continue;
        };
        let e = nalgebra::Vector2::new(p.pose.x - t.x, p.pose.y - t.y);
        let s = p.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        let d2 = s.try_inverse().map(|i| (e.transpose() * i * e)[(0, 0)]);
        total += 1;
        // Within 3σ in position: χ²₂ below 11.8 (the 3σ ellipse).
        if d2.is_some_and(|d| d < 11.8) {
            inside += 1;
        }
    }
    assert!(total > 1000, "{total} estimates");
    let share = inside as f64 / total as f64;
    assert!(
        share > 0.97,
        "only {:.1}% of {total} estimates within 3σ",
        100.0 * share
    );
}

/// The simulator on `path_blocking`, its map, and its one goal.
fn path_blocking() -> (Simulator, GridMap, Vec<NavGoal>) {
    let sim = Simulator::load(&scenario("path_blocking"), None).unwrap();
    let grid = sim.world().map.clone();
    let goal = sim.scenario().goals[0].clone();
    let goals = vec![NavGoal {
        id: 1,
        pose: sim_backend::scenario::pose3(goal.pose),
        tolerance: goal.tolerance,
    }];
    (sim, grid, goals)
}

#[test]
fn replans_that_lead_nowhere_run_out_the_progress_checker_and_escalate() {
    // The people of `path_blocking` stand in the corridor; the planner,
    // blind to them, plans through them every time, AutoMove finds each
    // path blocked and stops short, and the stand-in tree replans at once
    // (t11, t12), about once a second. The progress checker's clock runs
    // on through the replans: no progress for 10 s is a stall, and after
    // two a replan is refused as a path the robot cannot make progress
    // on (the escalation to t13). Reset at every replan, it never ran out.
    let (sim, grid, goals) = path_blocking();
    let out = run_wired(
        sim,
        grid,
        (goals, Component::AutoMove),
        Localizer::Mcl,
        false,
        60.0,
        Wiring {
            planner_sees_obstacles: false,
            replan_when_blocked: true,
        },
    );
    assert_eq!(out.error, None);
    assert_eq!(out.collisions(), vec![], "collisions");
    let ev = &out.record.events;
    let blocked = ev
        .iter()
        .filter(|(_, e)| matches!(e, ComponentEvent::PathBlocked { .. }))
        .count();
    assert!(blocked >= 5, "the replan loop: {ev:?}");
    let gave_up = ev.iter().find(|(_, e)| {
        matches!(
            e,
            ComponentEvent::ReplanFailed { .. } | ComponentEvent::NoPath { .. }
        )
    });
    assert!(gave_up.is_some(), "no escalation in 60 s: {ev:?}");
}

#[test]
fn contour_tracking_reaches_the_goal_past_the_people_where_the_planner_has_no_path() {
    let (sim, grid, goals) = path_blocking();
    // Start ContourTracking once the people stand in the corridor.
    let out = run(
        sim,
        grid,
        goals,
        Component::ContourTracking,
        Localizer::Ekf,
        false,
        300.0,
    );
    assert_eq!(out.error, None);
    assert_eq!(out.collisions(), vec![], "collisions");
    assert_eq!(out.reached(), 1, "{:?}", out.record.events);
}

#[test]
fn auto_mapping_places_a_moved_object_within_fifteen_centimetres_of_its_new_pose() {
    let sim = Simulator::load(&scenario("map_update"), None).unwrap();
    let grid = sim.world().map.clone();
    // South-east corner, then north past the plant moved before the run
    // from (25.7, 10.0) to (25.6, 12.0); mapping between the two.
    let goals: Vec<NavGoal> = sim
        .scenario()
        .goals
        .iter()
        .take(2)
        .enumerate()
        .map(|(i, g)| NavGoal {
            id: i as u32 + 1,
            pose: sim_backend::scenario::pose3(g.pose),
            tolerance: 0.3,
        })
        .collect();
    let truth = Pose2D::new(25.6, 12.0, 0.0);
    let out = run(
        sim,
        grid,
        goals,
        Component::AutoMove,
        Localizer::Mcl,
        true,
        300.0,
    );
    assert_eq!(out.error, None);
    assert_eq!(out.collisions(), vec![], "collisions");
    let map = out
        .record
        .maps
        .last()
        .unwrap_or_else(|| panic!("no maps published: {:?}", out.record.events));
    let plant = map.get(3).expect("the plant is in the map");
    let off = (plant.pose.x - truth.x).hypot(plant.pose.y - truth.y);
    println!("the moved plant is mapped {off:.3} m from its true pose");
    assert!(
        off < 0.15,
        "the plant is mapped at {:?}, {off:.3} m from {truth:?}",
        plant.pose
    );
    assert!(plant.covariance[(0, 0)] < 0.05 && plant.covariance[(1, 1)] < 0.05);
}

/// A scenario on a Nav2 map: the robot at a seeded clear spot, no people,
/// no landmarks (MCL localises on the walls).
fn nav2_scenario(map: &str, seed: u64, dir: &Path) -> Simulator {
    let yaml = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/maps/nav2")
        .join(format!("{map}.yaml"));
    let (grid, _) = interfaces::map_server::load(&yaml).expect("the Nav2 map");
    let inflation = planner_config().inflation();
    let costmap = Costmap::build(&grid, None, &inflation);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let start = loop {
        let cell = (rng.gen_range(0..grid.width), rng.gen_range(0..grid.height));
        if costmap.get(cell).is_some_and(|c| c <= CLEAR_COST) {
            break grid.cell_to_world(cell);
        }
    };
    let text = format!(
        "name = \"nav2_{map}\"\nmap = {:?}\nseed = {seed}\n\n[robot]\nstart = [{}, {}, 0.0]\nradius = 0.25\n\n[lidar]\nbeams = 360\nrange_max = 12.0\nnoise_std = 0.01\n",
        yaml.display().to_string(),
        start.0,
        start.1
    );
    let path = dir.join(format!("{map}.toml"));
    std::fs::write(&path, text).unwrap();
    Simulator::load(&path, None).expect("the scenario")
}

#[test]
fn auto_move_reaches_goals_on_two_nav2_maps() {
    let dir = std::env::temp_dir().join(format!("petrinav-nav2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (map, seed) in [("depot", 5), ("tb3_sandbox", 6)] {
        let sim = nav2_scenario(map, seed, &dir);
        let grid = sim.world().map.clone();
        let goals = random_goals(&sim, 3, seed);
        let out = run(
            sim,
            grid,
            goals,
            Component::AutoMove,
            Localizer::Mcl,
            false,
            900.0,
        );
        assert_eq!(out.error, None, "{map}");
        assert_eq!(out.collisions(), vec![], "{map}: collisions");
        assert_eq!(out.reached(), 3, "{map}: {:?}", out.record.events);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
