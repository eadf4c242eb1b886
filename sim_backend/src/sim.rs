//! The simulator: one step per control tick, sensors on their own rates,
//! and runners for lockstep and real time.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use interfaces::geometry::{Pose2D, Twist};
use interfaces::maps::{Footprint, GridMap, MapObject, ObjectMap};
use interfaces::messages::{Detections, LaserScan, Odometry};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::kinematics::{arc, limited};
use crate::scenario::{pose3, EventSpec, Scenario, ScenarioError};
use crate::sensors::{camera_frame, lidar_scan, OdometryModel};
use crate::shapes::Shape;
use crate::world::{Behaviour, Person, SimObject, World};

/// Something that happened in the world, for the record and the plots.
#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    /// The robot touched something and was stopped.
    Collision {
        /// What: `wall`, `object <id>` or `person <id>`.
        with: String,
    },
    /// A scripted move of an object.
    ObjectMoved {
        /// The object.
        id: u32,
        /// Its new pose.
        pose: Pose2D,
    },
    /// A region was closed.
    RegionClosed(String),
    /// A region was opened.
    RegionOpened(String),
    /// A person walking into something (a wall, an object, the robot)
    /// stopped short of it.
    Contact {
        /// The person.
        person: u32,
        /// What they met: `wall`, `object <id>` or `robot`.
        with: String,
    },
    /// A scripted event is due but waits: it would put an object or a wall
    /// on the robot or a person (recorded once, when it starts waiting).
    Deferred(String),
    /// A velocity command was refused (not finite); the robot was told to
    /// stop instead.
    CommandRejected {
        /// Why.
        reason: String,
    },
}

/// The sensor frames due at one tick.
#[derive(Debug, Clone, Default)]
pub struct Frames {
    /// The tick's time.
    pub stamp: Duration,
    /// A lidar sweep, when due.
    pub scan: Option<LaserScan>,
    /// Camera detections, when due.
    pub detections: Option<Detections>,
    /// Odometry, when due.
    pub odometry: Option<Odometry>,
    /// The bumper: what the robot is pressed against, if anything (every
    /// tick; a collision stopped it and it has not moved off since).
    pub bumped: Option<String>,
}

/// A sensor's schedule in integer nanoseconds, so rates never drift.
#[derive(Debug, Clone)]
struct Schedule {
    period: u64,
    next: u64,
}

impl Schedule {
    fn new(hz: u32) -> Self {
        Self {
            period: if hz == 0 {
                u64::MAX
            } else {
                1_000_000_000 / u64::from(hz)
            },
            next: 0,
        }
    }

    fn due(&mut self, now: u64) -> bool {
        if now >= self.next {
            self.next = self.next.saturating_add(self.period);
            true
        } else {
            false
        }
    }
}

/// A running simulation.
pub struct Simulator {
    scenario: Scenario,
    world: World,
    pose: Pose2D,
    twist: Twist,
    now_ns: u64,
    step_ns: u64,
    events: Vec<EventSpec>,
    next_event: usize,
    lidar: Schedule,
    camera: Schedule,
    odom: Schedule,
    lidar_rng: ChaCha8Rng,
    camera_rng: ChaCha8Rng,
    /// One noise stream per object, aligned with `world.objects`.
    object_rngs: Vec<ChaCha8Rng>,
    odom_rng: ChaCha8Rng,
    odometry: OdometryModel,
    stopped_by: Option<String>,
    /// What the events at t = 0 did, before the first frame.
    startup: Vec<SimEvent>,
    /// Events that are due but wait for their spot to clear, and whether
    /// that was recorded.
    waiting: Vec<(EventSpec, bool)>,
}

fn invalid(path: &Path, key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        path: path.to_path_buf(),
        key: key.into(),
        message: message.into(),
    }
}

impl Simulator {
    /// Loads a scenario file and starts its run (or the named variant's).
    pub fn load(path: &Path, variant: Option<&str>) -> Result<Self, ScenarioError> {
        Self::new(Scenario::read(path)?, path, variant)
    }

    /// Starts `scenario` (read from `path`, for errors), checking every
    /// value against the map.
    pub fn new(
        scenario: Scenario,
        path: &Path,
        variant: Option<&str>,
    ) -> Result<Self, ScenarioError> {
        let skip_events = match variant {
            None => false,
            Some(name) => {
                scenario
                    .variants
                    .iter()
                    .find(|v| v.name == name)
                    .ok_or_else(|| {
                        let known: Vec<&str> =
                            scenario.variants.iter().map(|v| v.name.as_str()).collect();
                        invalid(
                            path,
                            "variants",
                            format!("no variant `{name}`; the file has {known:?}"),
                        )
                    })?
                    .skip_events
            }
        };
        crate::validate::check_values(&scenario, path)?;
        let (map, _) =
            interfaces::map_server::load(&scenario.map).map_err(|cause| ScenarioError::Map {
                path: path.to_path_buf(),
                cause,
            })?;
        let mut world = World::with_unknown(map, scenario.unknown);
        let r = &scenario.rates;
        if r.control_hz == 0 || 1_000_000_000 % u64::from(r.control_hz) != 0 {
            return Err(invalid(
                path,
                "rates.control_hz",
                "must be a positive divisor of 1e9 (such as 10, 20, 50, 100)",
            ));
        }
        for (key, hz) in [
            ("rates.lidar_hz", r.lidar_hz),
            ("rates.camera_hz", r.camera_hz),
            ("rates.odometry_hz", r.odometry_hz),
        ] {
            if hz > r.control_hz || (hz > 0 && r.control_hz % hz != 0) {
                return Err(invalid(
                    path,
                    key,
                    format!("must divide the control rate {} Hz", r.control_hz),
                ));
            }
        }
        let on_map = |key: String, x: f64, y: f64| -> Result<(), ScenarioError> {
            if !(x.is_finite() && y.is_finite() && world.occupancy.on_map(x, y)) {
                let (w, h) = world.map.size_m();
                let o = world.map.origin;
                return Err(invalid(
                    path,
                    key,
                    format!(
                        "({x}, {y}) is off the map, which spans x {}..{}, y {}..{}",
                        o.x,
                        o.x + w,
                        o.y,
                        o.y + h
                    ),
                ));
            }
            Ok(())
        };
        let rb = &scenario.robot;
        on_map("robot.start".into(), rb.start[0], rb.start[1])?;
        if !(rb.radius > 0.0 && rb.radius.is_finite()) {
            return Err(invalid(
                path,
                "robot.radius",
                "must be a positive number of metres",
            ));
        }
        let l = &rb.limits;
        for (key, v) in [
            ("robot.limits.max_linear", l.max_linear),
            ("robot.limits.max_angular", l.max_angular),
            ("robot.limits.max_linear_accel", l.max_linear_accel),
            ("robot.limits.max_angular_accel", l.max_angular_accel),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(path, key, "must be positive"));
            }
        }
        for (i, o) in scenario.objects.iter().enumerate() {
            on_map(format!("objects[{i}].pose"), o.pose[0], o.pose[1])?;
            let footprint = match (o.disc, o.box_) {
                (Some(r), None) if r > 0.0 => Footprint::Disc { radius: r },
                (None, Some([l, w])) if l > 0.0 && w > 0.0 => Footprint::Box { length: l, width: w },
                _ => {
                    return Err(invalid(
                        path,
                        format!("objects[{i}]"),
                        "needs exactly one footprint: `disc = radius` or `box = [length, width]`, positive",
                    ))
                }
            };
            if world.objects.iter().any(|x| x.id == o.id) {
                return Err(invalid(
                    path,
                    format!("objects[{i}].id"),
                    format!("id {} is used twice", o.id),
                ));
            }
            let pose = pose3(o.pose);
            // An object may stand against a wall, not inside one: its
            // centre and the disc it surely covers must be clear.
            let inner = match footprint {
                Footprint::Disc { radius } => radius,
                Footprint::Box { length, width } => 0.5 * length.min(width),
            };
            if world.occupancy.disc_hits_wall(pose.x, pose.y, 0.5 * inner) {
                return Err(invalid(
                    path,
                    format!("objects[{i}].pose"),
                    format!(
                        "object {} at ({}, {}) is inside a wall",
                        o.id, pose.x, pose.y
                    ),
                ));
            }
            world.objects.push(SimObject {
                id: o.id,
                label: o.label.clone(),
                pose,
                footprint,
                shape: Shape::placed(footprint, pose),
            });
        }
        for (i, p) in scenario.people.iter().enumerate() {
            on_map(format!("people[{i}].start"), p.start[0], p.start[1])?;
            let behaviour = match (&p.waypoints, &p.random, &p.go_to) {
                (None, None, None) => Behaviour::Stand,
                (Some(w), None, None) => {
                    for (k, wp) in w.iter().enumerate() {
                        on_map(format!("people[{i}].waypoints[{k}]"), wp[0], wp[1])?;
                    }
                    Behaviour::Loop(w.iter().map(|p| (p[0], p[1])).collect(), 0)
                }
                (None, Some(rw), None) => {
                    let [x0, y0, x1, y1] = rw.area;
                    on_map(format!("people[{i}].random.area"), x0, y0)?;
                    on_map(format!("people[{i}].random.area"), x1, y1)?;
                    Behaviour::Random((x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)), (0.0, 0.0))
                }
                (None, None, Some(g)) => {
                    for (k, v) in g.via.iter().enumerate() {
                        on_map(format!("people[{i}].go_to.via[{k}]"), v[0], v[1])?;
                    }
                    on_map(
                        format!("people[{i}].go_to.target"),
                        g.target[0],
                        g.target[1],
                    )?;
                    let path = g
                        .via
                        .iter()
                        .chain([&g.target])
                        .map(|p| (p[0], p[1]))
                        .collect();
                    Behaviour::GoTo(g.at, path, 0)
                }
                _ => {
                    return Err(invalid(
                        path,
                        format!("people[{i}]"),
                        "give at most one of `waypoints`, `random`, `go_to`",
                    ))
                }
            };
            if !(p.radius > 0.0 && p.speed >= 0.0) {
                return Err(invalid(
                    path,
                    format!("people[{i}]"),
                    "`radius` must be positive and `speed` not negative",
                ));
            }
            // Walls and objects: people may start in a crowd.
            let (x, y) = (p.start[0], p.start[1]);
            let inside = if world.occupancy.disc_hits_wall(x, y, p.radius) {
                Some("wall".to_string())
            } else {
                world
                    .objects
                    .iter()
                    .find(|o| o.shape.overlaps_disc(x, y, p.radius))
                    .map(|o| format!("object {}", o.id))
            };
            if let Some(hit) = inside {
                return Err(invalid(
                    path,
                    format!("people[{i}].start"),
                    format!("person {} would start inside a {hit}", p.id),
                ));
            }
            let seed = scenario.seed ^ (u64::from(p.id) << 32) ^ 0x5EED;
            world.people.push(Person::new(
                p.id, p.start[0], p.start[1], p.radius, p.speed, behaviour, seed,
            ));
        }
        // After the objects and people, so that starting inside one is
        // caught too.
        if let Some(hit) = world.disc_collision(rb.start[0], rb.start[1], rb.radius) {
            return Err(invalid(
                path,
                "robot.start",
                format!("the robot would start inside a {hit}"),
            ));
        }
        for (i, g) in scenario.goals.iter().enumerate() {
            on_map(format!("goals[{i}].pose"), g.pose[0], g.pose[1])?;
        }
        let mut events = if skip_events {
            Vec::new()
        } else {
            scenario.events.clone()
        };
        for (i, e) in events.iter().enumerate() {
            if !(e.at >= 0.0 && e.at.is_finite()) {
                return Err(invalid(
                    path,
                    format!("events[{i}].at"),
                    "must be a time ≥ 0 in seconds",
                ));
            }
            let actions = usize::from(e.move_object.is_some())
                + usize::from(e.close_region.is_some())
                + usize::from(e.open_region.is_some());
            if actions != 1 {
                return Err(invalid(
                    path,
                    format!("events[{i}]"),
                    "needs exactly one of `move_object`, `close_region`, `open_region`",
                ));
            }
            if let Some(m) = &e.move_object {
                if !world.objects.iter().any(|o| o.id == m.id) {
                    return Err(invalid(
                        path,
                        format!("events[{i}].move_object.id"),
                        format!("no object with id {}", m.id),
                    ));
                }
                on_map(
                    format!("events[{i}].move_object.pose"),
                    m.pose[0],
                    m.pose[1],
                )?;
                if let Some(o) = world.objects.iter().find(|o| o.id == m.id) {
                    let inner = match o.footprint {
                        Footprint::Disc { radius } => radius,
                        Footprint::Box { length, width } => 0.5 * length.min(width),
                    };
                    if world
                        .occupancy
                        .disc_hits_wall(m.pose[0], m.pose[1], 0.5 * inner)
                    {
                        return Err(invalid(
                            path,
                            format!("events[{i}].move_object.pose"),
                            format!(
                                "moves object {} to ({}, {}), inside a wall",
                                m.id, m.pose[0], m.pose[1]
                            ),
                        ));
                    }
                }
            }
            if let Some(r) = &e.close_region {
                on_map(format!("events[{i}].close_region.min"), r.min[0], r.min[1])?;
                on_map(format!("events[{i}].close_region.max"), r.max[0], r.max[1])?;
            }
        }
        for (i, r) in scenario.stale_map_closed.iter().enumerate() {
            on_map(format!("stale_map_closed[{i}].min"), r.min[0], r.min[1])?;
            on_map(format!("stale_map_closed[{i}].max"), r.max[0], r.max[1])?;
        }
        events.sort_by(|a, b| a.at.total_cmp(&b.at));
        let seed = scenario.seed;
        let odom_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0D0);
        let odometry = OdometryModel::new(&scenario.odometry);
        let mut sim = Self {
            pose: pose3(rb.start),
            twist: Twist::default(),
            now_ns: 0,
            step_ns: 1_000_000_000 / u64::from(r.control_hz),
            events,
            next_event: 0,
            lidar: Schedule::new(r.lidar_hz),
            camera: Schedule::new(r.camera_hz),
            odom: Schedule::new(r.odometry_hz),
            lidar_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x11DA),
            camera_rng: ChaCha8Rng::seed_from_u64(seed ^ 0xCA3),
            object_rngs: world
                .objects
                .iter()
                .map(|o| ChaCha8Rng::seed_from_u64(seed ^ 0x0B7E_C700 ^ (u64::from(o.id) << 20)))
                .collect(),
            odom_rng,
            odometry,
            stopped_by: None,
            startup: Vec::new(),
            waiting: Vec::new(),
            world,
            scenario,
        };
        // Events at t = 0 shape the world before the first frame.
        sim.startup = sim.apply_events();
        Ok(sim)
    }

    /// Where the robot starts: the prior a localizer starts from.
    pub fn start_pose(&self) -> Pose2D {
        pose3(self.scenario.robot.start)
    }

    /// The object map the robot carries: the scenario's objects as the file
    /// lists them, before any scripted event (at t = 0 or later) moved one.
    /// This is what a stale map is made of; it never reads the live world.
    /// Each pose has the uncertainty of a surveyed map, 1 cm and 0.01 rad.
    pub fn prior_object_map(&self) -> ObjectMap {
        let mut map = ObjectMap::default();
        let sd: f64 = 0.01;
        for o in &self.scenario.objects {
            let footprint = match (o.disc, o.box_) {
                (Some(radius), _) => Some(Footprint::Disc { radius }),
                (None, Some([length, width])) => Some(Footprint::Box { length, width }),
                (None, None) => None,
            };
            map.upsert(MapObject {
                id: o.id,
                label: o.label.clone(),
                pose: pose3(o.pose),
                covariance: nalgebra::Matrix3::identity() * sd * sd,
                footprint,
            });
        }
        map
    }

    /// The grid map the robot is given: the map file, with the
    /// scenario's `stale_map_closed` regions filled in as walls.
    pub fn robot_grid_map(&self) -> GridMap {
        let mut map = self.world.map.clone();
        for r in &self.scenario.stale_map_closed {
            let (Some((c0, r0)), Some((c1, r1))) = (
                map.world_to_cell(r.min[0], r.min[1]),
                map.world_to_cell(r.max[0], r.max[1]),
            ) else {
                continue;
            };
            for row in r0..=r1 {
                for col in c0..=c1 {
                    map.set((col, row), interfaces::maps::OCCUPIED);
                }
            }
        }
        map
    }

    /// What the events at t = 0 did (once; later calls get nothing).
    pub fn take_startup_events(&mut self) -> Vec<SimEvent> {
        std::mem::take(&mut self.startup)
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The world, for evaluation and plots.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Simulated time.
    pub fn now(&self) -> Duration {
        Duration::from_nanos(self.now_ns)
    }

    /// Length of one step (one control tick).
    pub fn step(&self) -> Duration {
        Duration::from_nanos(self.step_ns)
    }

    /// The true pose: for evaluation and plots only, never for the robot's
    /// own decisions.
    pub fn ground_truth(&self) -> Pose2D {
        self.pose
    }

    /// The velocity the base is moving with.
    pub fn velocity(&self) -> Twist {
        self.twist
    }

    /// Applies the events that are due. A move or a closing that would put
    /// an object or a wall on the robot or a person waits until the spot is
    /// clear (someone holding a door), rather than trap them in it.
    fn apply_events(&mut self) -> Vec<SimEvent> {
        let now = self.now_ns as f64 * 1e-9;
        let mut out = Vec::new();
        while self.next_event < self.events.len() && self.events[self.next_event].at <= now + 1e-12
        {
            self.waiting
                .push((self.events[self.next_event].clone(), false));
            self.next_event += 1;
        }
        let waiting = std::mem::take(&mut self.waiting);
        for (e, told) in waiting {
            if self.would_trap(&e) {
                if !told {
                    out.push(SimEvent::Deferred(describe_event(&e)));
                }
                self.waiting.push((e, true));
                continue;
            }
            if let Some(m) = e.move_object {
                let pose = pose3(m.pose);
                self.world.move_object(m.id, pose);
                out.push(SimEvent::ObjectMoved { id: m.id, pose });
            }
            if let Some(r) = e.close_region {
                self.world
                    .close_region(&r.name, (r.min[0], r.min[1]), (r.max[0], r.max[1]));
                out.push(SimEvent::RegionClosed(r.name));
            }
            if let Some(name) = e.open_region {
                self.world.open_region(&name);
                out.push(SimEvent::RegionOpened(name));
            }
        }
        out
    }

    /// True if the event would put an object or a wall where the robot or a
    /// person is.
    fn would_trap(&self, e: &EventSpec) -> bool {
        let r = self.scenario.robot.radius;
        let bodies = std::iter::once((self.pose.x, self.pose.y, r))
            .chain(self.world.people.iter().map(|p| (p.x, p.y, p.radius)));
        let bodies: Vec<(f64, f64, f64)> = bodies.collect();
        if let Some(m) = &e.move_object {
            if let Some(o) = self.world.objects.iter().find(|o| o.id == m.id) {
                let shape = Shape::placed(o.footprint, pose3(m.pose));
                if bodies.iter().any(|&(x, y, r)| shape.overlaps_disc(x, y, r)) {
                    return true;
                }
            }
        }
        if let Some(reg) = &e.close_region {
            let (x0, x1) = (reg.min[0].min(reg.max[0]), reg.min[0].max(reg.max[0]));
            let (y0, y1) = (reg.min[1].min(reg.max[1]), reg.min[1].max(reg.max[1]));
            if bodies.iter().any(|&(x, y, r)| {
                let ex = (x0 - x).max(x - x1).max(0.0);
                let ey = (y0 - y).max(y - y1).max(0.0);
                ex.hypot(ey) < r
            }) {
                return true;
            }
        }
        false
    }

    /// The sensor frames for the current time.
    pub fn sense(&mut self) -> Frames {
        let stamp = self.now();
        let now = self.now_ns;
        let scan = self.lidar.due(now).then(|| {
            lidar_scan(
                &self.scenario.lidar,
                &self.world,
                &self.pose,
                stamp,
                &mut self.lidar_rng,
            )
        });
        let detections = self.camera.due(now).then(|| {
            camera_frame(
                &self.scenario.camera,
                &self.world,
                &self.pose,
                stamp,
                &mut self.object_rngs,
                &mut self.camera_rng,
            )
        });
        let odometry = self.odom.due(now).then(|| self.odometry.message(stamp));
        Frames {
            stamp,
            scan,
            detections,
            odometry,
            bumped: self.stopped_by.clone(),
        }
    }

    /// Applies `command` for one step: limits, exact motion, collision
    /// checks along the way, then people and scripted events. A command
    /// that is not finite is untrusted input: it is refused, the robot is
    /// commanded to stop instead, and the step records why.
    pub fn advance(&mut self, command: Twist) -> Vec<SimEvent> {
        let dt = self.step_ns as f64 * 1e-9;
        let before = self.pose;
        let mut events = Vec::new();
        let command = if command.linear.is_finite() && command.angular.is_finite() {
            command
        } else {
            events.push(SimEvent::CommandRejected {
                reason: format!(
                    "non-finite velocity command (linear {}, angular {}); stopping",
                    command.linear, command.angular
                ),
            });
            Twist::default()
        };
        self.twist = limited(self.twist, command, &self.scenario.robot.limits, dt);
        let radius = self.scenario.robot.radius;
        // Check the arc at points no further apart than a fifth of the
        // robot's radius or one cell, so nothing is tunnelled through.
        let spacing = (radius / 5.0).min(self.world.occupancy.resolution());
        // Radii are at least 1 cm (validated), so this stays small; the cap
        // holds whatever comes in.
        let n = ((self.twist.linear.abs() * dt) / spacing)
            .ceil()
            .clamp(1.0, 10_000.0) as usize;
        let mut hit = None;
        if self.twist.linear != 0.0 {
            for k in 1..=n {
                let p = arc(before, self.twist, dt * k as f64 / n as f64);
                if let Some(what) = self.world.disc_collision(p.x, p.y, radius) {
                    hit = Some(what);
                    break;
                }
                self.pose = p;
            }
        }
        match hit {
            Some(what) => {
                self.twist = Twist::default();
                if self.stopped_by.as_deref() != Some(what.as_str()) {
                    events.push(SimEvent::Collision { with: what.clone() });
                }
                self.stopped_by = Some(what);
            }
            None => {
                self.pose = arc(before, self.twist, dt);
                // Turning in place against an obstacle does not free the robot.
                if self.twist.linear != 0.0 {
                    self.stopped_by = None;
                }
            }
        }
        self.odometry
            .integrate(&before, &self.pose, dt, &mut self.odom_rng);
        self.now_ns += self.step_ns;
        let t = self.now_ns as f64 * 1e-9;
        let World {
            people,
            occupancy,
            objects,
            ..
        } = &mut self.world;
        let (robot, robot_r) = (self.pose, radius);
        for p in people.iter_mut() {
            // The room they leave the robot holds back only a step towards
            // it: one that takes them away from a robot that has come near
            // is always theirs, or they would stand by it for good.
            let here = (p.x - robot.x).hypot(p.y - robot.y);
            let met = p.update(t, dt, |x, y, r| {
                let d = (x - robot.x).hypot(y - robot.y);
                if occupancy.disc_hits_wall(x, y, r) {
                    Some("wall".to_string())
                } else if let Some(o) = objects.iter().find(|o| o.shape.overlaps_disc(x, y, r)) {
                    Some(format!("object {}", o.id))
                } else if d < r + robot_r || (d < r + robot_r + PERSONAL_SPACE_M && d < here) {
                    Some("robot".to_string())
                } else {
                    None
                }
            });
            if let Some(with) = met {
                events.push(SimEvent::Contact { person: p.id, with });
            }
        }
        events.extend(self.apply_events());
        events
    }
}

/// The room people leave between themselves and the robot, metres: a
/// pedestrian stops (or, walking at random, turns off) short of a robot
/// rather than walk into it. The robot's collisions are then what it
/// drove into itself, not a person who stepped up to touching it at a
/// walk while it crept along.
pub const PERSONAL_SPACE_M: f64 = 0.1;

/// One row of a recorded trajectory: one per control tick, plus one for
/// the state after the last step.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRow {
    /// Time of the tick.
    pub t: Duration,
    /// Ground truth at `t`.
    pub truth: Pose2D,
    /// The robot's own estimate at `t` (made from the frames of `t`), when
    /// one was supplied.
    pub estimate: Option<Pose2D>,
    /// Events that happened since the previous row, up to `t`.
    pub events: Vec<SimEvent>,
    /// Where each person is at `t`: id, x, y.
    pub people: Vec<(u32, f64, f64)>,
    /// Where each object is at `t`.
    pub objects: Vec<(u32, Pose2D)>,
}

impl TrajectoryRow {
    fn at(sim: &Simulator, estimate: Option<Pose2D>, events: Vec<SimEvent>) -> Self {
        let w = sim.world();
        Self {
            t: sim.now(),
            truth: sim.ground_truth(),
            estimate,
            events,
            people: w.people.iter().map(|p| (p.id, p.x, p.y)).collect(),
            objects: w.objects.iter().map(|o| (o.id, o.pose)).collect(),
        }
    }
}

/// A recorded run: ground truth, estimates and events, step by step.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// The rows, in time order.
    pub rows: Vec<TrajectoryRow>,
}

impl Trajectory {
    /// Writes CSV through a temporary file and a rename (see
    /// [`TrajectoryCsv`] for the columns).
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        let mut out = TrajectoryCsv::create(path)?;
        for r in &self.rows {
            out.push(r)?;
        }
        out.finish()
    }
}

/// A trajectory CSV written row by row, so that a long run needs no memory
/// for its rows: into a temporary file, renamed into place by
/// [`TrajectoryCsv::finish`] (a run that fails leaves any old file whole).
///
/// Columns: `t,x,y,theta,est_x,est_y,est_theta,events`, then
/// `p<id>_x,p<id>_y` for each person and `o<id>_x,o<id>_y,o<id>_theta` for
/// each object of the first row, for plots like the paper's Fig. 10.
pub struct TrajectoryCsv {
    path: PathBuf,
    tmp: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    columns: Option<(Vec<u32>, Vec<u32>)>,
}

impl TrajectoryCsv {
    /// Starts writing to `path`.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp~");
        let tmp = PathBuf::from(tmp);
        let out = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            out,
            columns: None,
        })
    }

    /// Appends a row (the first also fixes the people and object columns).
    pub fn push(&mut self, r: &TrajectoryRow) -> std::io::Result<()> {
        use std::fmt::Write as _;
        use std::io::Write as _;
        let mut s = String::new();
        if self.columns.is_none() {
            let people: Vec<u32> = r.people.iter().map(|p| p.0).collect();
            let objects: Vec<u32> = r.objects.iter().map(|o| o.0).collect();
            s.push_str("t,x,y,theta,est_x,est_y,est_theta,events");
            for id in &people {
                let _ = write!(s, ",p{id}_x,p{id}_y");
            }
            for id in &objects {
                let _ = write!(s, ",o{id}_x,o{id}_y,o{id}_theta");
            }
            s.push('\n');
            self.columns = Some((people, objects));
        }
        let (people, objects) = self
            .columns
            .as_ref()
            .map_or((&[][..], &[][..]), |(p, o)| (&p[..], &o[..]));
        let est = r.estimate.map_or(",,".to_string(), |e| {
            format!("{:.6},{:.6},{:.6}", e.x, e.y, e.theta)
        });
        let events: Vec<String> = r.events.iter().map(describe).collect();
        let _ = write!(
            s,
            "{:.3},{:.6},{:.6},{:.6},{est},{}",
            r.t.as_secs_f64(),
            r.truth.x,
            r.truth.y,
            r.truth.theta,
            csv_field(&events.join("; "))
        );
        for id in people {
            match r.people.iter().find(|p| p.0 == *id) {
                Some(p) => {
                    let _ = write!(s, ",{:.4},{:.4}", p.1, p.2);
                }
                None => s.push_str(",,"),
            }
        }
        for id in objects {
            match r.objects.iter().find(|o| o.0 == *id) {
                Some((_, p)) => {
                    let _ = write!(s, ",{:.4},{:.4},{:.4}", p.x, p.y, p.theta);
                }
                None => s.push_str(",,,"),
            }
        }
        s.push('\n');
        self.out.write_all(s.as_bytes())
    }

    /// Flushes and renames the file into place.
    pub fn finish(mut self) -> std::io::Result<()> {
        use std::io::Write as _;
        self.out.flush()?;
        std::fs::rename(&self.tmp, &self.path)
    }
}

/// A CSV field: quoted when it holds a comma, a quote or a line break (RFC
/// 4180), with quotes doubled, so that any name keeps its row whole.
fn csv_field(s: &str) -> String {
    // Line breaks and other control characters would split a row for
    // tools that read line by line: they become spaces.
    let s: String = s
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if s.contains([',', '"']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// A scripted event, for the record.
fn describe_event(e: &EventSpec) -> String {
    if let Some(m) = &e.move_object {
        format!("moving object {}", m.id)
    } else if let Some(r) = &e.close_region {
        format!("closing region {}", r.name)
    } else if let Some(n) = &e.open_region {
        format!("opening region {n}")
    } else {
        "an event".to_string()
    }
}

fn describe(e: &SimEvent) -> String {
    match e {
        SimEvent::Collision { with } => format!("collision with {with}"),
        SimEvent::ObjectMoved { id, pose } => format!(
            "object {id} moved to ({:.2} {:.2} {:.2})",
            pose.x, pose.y, pose.theta
        ),
        SimEvent::RegionClosed(n) => format!("region {n} closed"),
        SimEvent::RegionOpened(n) => format!("region {n} opened"),
        SimEvent::CommandRejected { reason } => format!("command rejected: {reason}"),
        SimEvent::Deferred(what) => format!("{what} waits: someone is in the way"),
        SimEvent::Contact { person, with } => format!("person {person} stopped at {with}"),
    }
}

/// How a run is paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// As fast as the controller answers: each step publishes the frames for
    /// t, waits for the command for that tick, then integrates.
    Lockstep,
    /// Paced to the wall clock, `speed` times real time, for watching.
    Realtime {
        /// 1.0 is real time.
        speed: f64,
    },
}

/// What the controller returns for a tick: the command, and optionally the
/// robot's own pose estimate for the record.
#[derive(Debug, Clone, Copy, Default)]
pub struct Command {
    /// The velocity command.
    pub twist: Twist,
    /// The robot's estimate, recorded beside the truth.
    pub estimate: Option<Pose2D>,
}

/// Runs `sim` until `until` (simulated) or until `control` returns `None`,
/// calling it with each tick's frames. `control` is where a caller hands
/// the frames to the actors and waits for their command (the runtime's tick
/// handshake); the simulator itself never looks at the robot's decisions
/// beyond that command. Meant to be called on the simulator's own thread.
pub fn run(
    sim: &mut Simulator,
    pacing: Pacing,
    until: Duration,
    control: impl FnMut(&Frames) -> Option<Command>,
) -> Trajectory {
    let mut traj = Trajectory::default();
    run_with(sim, pacing, until, control, |row| traj.rows.push(row));
    traj
}

/// [`run`], handing each row to `on_row` instead of keeping it: a long run
/// then needs no memory for its trajectory.
pub fn run_with(
    sim: &mut Simulator,
    pacing: Pacing,
    until: Duration,
    mut control: impl FnMut(&Frames) -> Option<Command>,
    mut on_row: impl FnMut(TrajectoryRow),
) {
    let start = Instant::now();
    // Events belong to the row of the time they happened at: those of a
    // step to the row after it.
    let mut happened = sim.take_startup_events();
    while sim.now() < until {
        if let Pacing::Realtime { speed } = pacing {
            let due = sim.now().as_secs_f64() / speed.max(1e-6);
            let wait = due - start.elapsed().as_secs_f64();
            if wait > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(wait));
            }
        }
        let frames = sim.sense();
        let Some(cmd) = control(&frames) else { break };
        // The truth at the frames' time, beside the estimate made from them.
        let events = std::mem::take(&mut happened);
        on_row(TrajectoryRow::at(sim, cmd.estimate, events));
        happened = sim.advance(cmd.twist);
    }
    // Where the last step left the robot.
    on_row(TrajectoryRow::at(sim, None, happened));
}
