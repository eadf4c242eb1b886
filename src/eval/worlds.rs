//! The evaluation's worlds: scenarios drawn from a seed, one family of
//! trouble each, on the office map and on Nav2's maps.
//!
//! Every world starts from a route: a start and a goal drawn on free
//! floor, at least 6 m apart, that the robot's own planner joins on the
//! map. The trouble is then put on that route:
//!
//! 1. `permanent_blocking`: a person stands on the route at its narrowest
//!    point (between 30% and 70% of the way), a little off its middle, and
//!    never moves. Whether the planner's map has another way round is
//!    recorded (`alternative`).
//! 2. `temporary_blocking`: the same, but the person walks off the route
//!    5–60 s after the robot would have got there.
//! 3. `moved_objects`: 1–3 of the landmarks along the route have moved
//!    0.8 m or more since the object map was made, before the run or
//!    during it. These worlds are run with the Localizer on the landmarks
//!    (`ekf`, the paper's localization, [`Family::localizes_on_landmarks`]):
//!    a lidar on the grid map (`mcl`) never reads the object map, so a
//!    moved landmark could not degrade its estimate, and the family would
//!    test nothing.
//! 4. `stale_grid_map`: at the route's narrowest point (a door, on the
//!    office map), the grid map shows a wall that the world does not have,
//!    or the world has one the map does not show.
//! 5. `crowds`: 5–15 people walking at random about the route.
//! 6. `mix`: some of each.
//!
//! Every world has 6–10 landmarks (one every 3 m of a longer route, 16 at
//! most) against the walls all along the route, or standing free where no
//! wall is near (as many of them as there is room for), a
//! time limit that grows with the route, and is one in which the goal can
//! be reached: a world whose true floor (walls, closures, standing people)
//! leaves no way for the robot, with 5 cm to spare, is drawn again. A
//! world is a function of its family, its map and its seed alone.

use std::fmt;
use std::path::{Path, PathBuf};

use components::path_planner::{Costmap, PathPlanner, PlannerConfig};
use interfaces::geometry::Pose2D;
use interfaces::maps::{GridMap, UNKNOWN};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_backend::scenario::{
    CameraSpec, EventSpec, GoTo, GoalSpec, LidarSpec, MoveObject, ObjectSpec, OdometrySpec,
    PersonSpec, RandomWalk, Rates, Region, RobotSpec, Scenario,
};

/// A family of scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// A person stands on the route for good.
    PermanentBlocking,
    /// A person stands on the route for a while.
    TemporaryBlocking,
    /// Landmarks have moved since the object map was made.
    MovedObjects,
    /// The grid map is wrong about a door.
    StaleGridMap,
    /// People walk about.
    Crowds,
    /// Some of each.
    Mix,
}

impl Family {
    /// Every family, in the order.
    pub const ALL: [Family; 6] = [
        Family::PermanentBlocking,
        Family::TemporaryBlocking,
        Family::MovedObjects,
        Family::StaleGridMap,
        Family::Crowds,
        Family::Mix,
    ];

    /// Its name in commands and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Family::PermanentBlocking => "permanent_blocking",
            Family::TemporaryBlocking => "temporary_blocking",
            Family::MovedObjects => "moved_objects",
            Family::StaleGridMap => "stale_grid_map",
            Family::Crowds => "crowds",
            Family::Mix => "mix",
        }
    }

    /// The family named `s`.
    pub fn parse(s: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == s)
    }

    /// Its worlds are run with the Localizer on the landmarks, whatever
    /// the base config's: the family is about a stale object map.
    pub fn localizes_on_landmarks(self) -> bool {
        self == Family::MovedObjects
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why worlds cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The planner's settings are out of range.
    #[error("[mobile.path_planner]: {0}")]
    Planner(components::config::Invalid),
    /// A map cannot be loaded.
    #[error("{path}: {message}")]
    Map {
        /// The map's YAML.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No world of the family fits on the map.
    #[error("map `{map}`: no {family} world could be drawn from seed {seed} in {tries} tries (the map has too little free floor for a route)")]
    NoWorld {
        /// The map.
        map: String,
        /// The family.
        family: Family,
        /// The seed.
        seed: u64,
        /// How many were tried.
        tries: usize,
    },
}

/// A map worlds are drawn on, with what drawing needs precomputed.
#[derive(Debug, Clone)]
pub struct Site {
    /// Its name (`office`, `depot`, …).
    pub name: String,
    /// Its YAML, absolute.
    pub yaml: PathBuf,
    grid: GridMap,
    /// Metres from each cell's centre to the nearest wall or unknown cell.
    clearance: Vec<f32>,
    /// Free cells with room for the robot and some: where starts, goals
    /// and walkers may be put.
    floor: Vec<(usize, usize)>,
    costmap: Costmap,
    planner: PlannerConfig,
    /// A planner with those settings, cloned (with fresh scratch) for
    /// each route.
    router: PathPlanner,
    /// The diagonal of the free floor's bounding box, metres.
    floor_extent_m: f64,
}

/// The robot's radius in every world (the office scenarios' and a
/// TurtleBot-sized base).
const ROBOT_RADIUS: f64 = 0.25;
/// A standing person's radius.
const PERSON_RADIUS: f64 = 0.3;

impl Site {
    /// Loads `yaml` as the map named `name`; routes are planned with
    /// `planner`, the robot's own planner settings.
    pub fn load(name: &str, yaml: &Path, planner: &PlannerConfig) -> Result<Self, WorldError> {
        let yaml = std::path::absolute(yaml).unwrap_or_else(|_| yaml.to_path_buf());
        let (grid, _) = interfaces::map_server::load(&yaml).map_err(|e| WorldError::Map {
            path: yaml.clone(),
            message: e.to_string(),
        })?;
        // The map's edge is a wall too: the simulator has nothing beyond it
        // (Nav2's warehouse has free floor right up to its edge).
        let (w, h) = (grid.width, grid.height);
        let walls: Vec<bool> = grid
            .cells
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let (c, r) = (i % w, i / w);
                v == UNKNOWN || v > 50 || c == 0 || r == 0 || c + 1 == w || r + 1 == h
            })
            .collect();
        let clearance: Vec<f32> =
            interfaces::maps::distance::distance_transform(&walls, grid.width, grid.height)
                .into_iter()
                .map(|d| d * grid.resolution as f32)
                .collect();
        // Every other cell is enough to draw from, and half the memory.
        let step = ((0.1 / grid.resolution).round() as usize).max(1);
        let mut floor = Vec::new();
        for r in (0..grid.height).step_by(step) {
            for c in (0..grid.width).step_by(step) {
                if clearance[r * grid.width + c] >= 0.7 {
                    floor.push((c, r));
                }
            }
        }
        let costmap = Costmap::build(&grid, None, &planner.inflation());
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for &(c, r) in &floor {
            (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
        }
        let floor_extent_m = if floor.is_empty() {
            0.0
        } else {
            ((c1 - c0) as f64).hypot((r1 - r0) as f64) * grid.resolution
        };
        Ok(Self {
            name: name.to_string(),
            yaml,
            grid,
            clearance,
            floor,
            costmap,
            planner: planner.clone(),
            router: PathPlanner::new(planner.clone()).map_err(WorldError::Planner)?,
            floor_extent_m,
        })
    }

    fn clearance_at(&self, x: f64, y: f64) -> f64 {
        self.grid.world_to_cell(x, y).map_or(0.0, |(c, r)| {
            f64::from(self.clearance[r * self.grid.width + c])
        })
    }

    /// True if a disc of radius `r` at `(x, y)` is clear of walls, with a
    /// cell to spare (the clearance is measured between cell centres; the
    /// simulator's walls are whole cells).
    fn fits(&self, x: f64, y: f64, r: f64) -> bool {
        self.clearance_at(x, y) >= r + self.grid.resolution + 0.02
    }

    fn random_floor(&self, rng: &mut ChaCha8Rng) -> (f64, f64) {
        let (c, r) = self.floor[rng.gen_range(0..self.floor.len())];
        self.grid.cell_to_world((c, r))
    }

    /// The route the robot's planner takes on `costmap`, as the centres of
    /// its cells, or none.
    fn route(
        &self,
        costmap: &Costmap,
        from: (f64, f64),
        to: (f64, f64),
    ) -> Option<Vec<(f64, f64)>> {
        let mut planner = self.router.clone();
        let plan = planner
            .plan(
                costmap,
                Pose2D::new(from.0, from.1, 0.0),
                Pose2D::new(to.0, to.1, 0.0),
            )
            .ok()?;
        Some(
            plan.cells
                .iter()
                .map(|&c| costmap.cell_to_world(c))
                .collect(),
        )
    }

    /// `costmap` with these discs and boxes as obstacles, inflated with
    /// `inflation`.
    fn with_shapes(
        &self,
        discs: &[(f64, f64, f64)],
        boxes: &[Region],
        inflation: &components::path_planner::Inflation,
    ) -> Costmap {
        let mut cells = Vec::new();
        let res = self.grid.resolution;
        for &(x, y, rad) in discs {
            let n = (rad / res).ceil() as i64;
            if let Some((c, r)) = self.grid.world_to_cell(x, y) {
                for dr in -n..=n {
                    for dc in -n..=n {
                        let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                        if cc < 0 || rr < 0 {
                            continue;
                        }
                        let (cc, rr) = (cc as usize, rr as usize);
                        let (wx, wy) = self.grid.cell_to_world((cc, rr));
                        if (wx - x).hypot(wy - y) <= rad
                            && cc < self.grid.width
                            && rr < self.grid.height
                        {
                            cells.push((cc, rr));
                        }
                    }
                }
            }
        }
        for b in boxes {
            if let (Some((c0, r0)), Some((c1, r1))) = (
                self.grid.world_to_cell(b.min[0], b.min[1]),
                self.grid.world_to_cell(b.max[0], b.max[1]),
            ) {
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        cells.push((c, r));
                    }
                }
            }
        }
        if cells.is_empty() {
            return self.costmap.clone();
        }
        // Shapes wall-like for the planner: rebuilt from the grid with the
        // cells added, so the inflation is the one asked for.
        let mut grid = self.grid.clone();
        for c in cells {
            grid.set(c, interfaces::maps::OCCUPIED);
        }
        Costmap::build(&grid, None, inflation)
    }
}

/// One world of the evaluation.
#[derive(Debug, Clone)]
pub struct World {
    /// Its family.
    pub family: Family,
    /// The map's name.
    pub map: String,
    /// The seed it was drawn from (and that seeds its run).
    pub seed: u64,
    /// The scenario every policy runs.
    pub scenario: Scenario,
    /// The run's time limit, seconds.
    pub time_limit_s: f64,
    /// The planned route's length on the map, metres.
    pub route_length_m: f64,
    /// For a blocked route or a wrong door: whether the robot's map has
    /// another way to the goal once it knows of the trouble.
    pub alternative: Option<bool>,
    /// What a robot that knew the true world would have on its map: the
    /// world's closures and its standing people.
    pub truth_closed: Vec<Region>,
}

impl World {
    /// The scenario as an oracle sees it: the robot's maps are the true
    /// world at the start (no stale wall; the world's closures, the people
    /// who stand for good and the landmarks drawn in; the landmarks moved
    /// before the run where they now stand). A landmark moved during the
    /// run moves under the oracle's eyes too: nobody knows that in advance.
    pub fn oracle_scenario(&self) -> Scenario {
        let mut s = self.scenario.clone();
        s.stale_map_closed = self.truth_closed.clone();
        // The object map is made from the scenario's objects before any
        // event: moving them there, and dropping the move at t = 0, puts
        // each where the world has it from the first tick.
        let (before, later): (Vec<EventSpec>, Vec<EventSpec>) =
            s.events.into_iter().partition(|e| {
                e.at <= 0.0
                    && e.move_object.is_some()
                    && e.close_region.is_none()
                    && e.open_region.is_none()
            });
        for m in before.iter().filter_map(|e| e.move_object.as_ref()) {
            if let Some(o) = s.objects.iter_mut().find(|o| o.id == m.id) {
                o.pose = m.pose;
            }
        }
        s.events = later;
        // Landmarks are furniture the grid map was made without: the
        // oracle's map has each where it stands at the start.
        for o in &s.objects {
            let [x, y, theta] = o.pose;
            let (hx, hy) = match (o.disc, o.box_) {
                (Some(r), _) => (r, r),
                (None, Some([l, w])) => (
                    (0.5 * l * theta.cos()).abs() + (0.5 * w * theta.sin()).abs(),
                    (0.5 * l * theta.sin()).abs() + (0.5 * w * theta.cos()).abs(),
                ),
                (None, None) => continue,
            };
            s.stale_map_closed.push(Region {
                name: format!("landmark_{}", o.id),
                min: [x - hx, y - hy],
                max: [x + hx, y + hy],
            });
        }
        s
    }

    /// A digest of the scenario, the same for every policy's run of it.
    pub fn digest(&self) -> String {
        // FNV-1a over the scenario's full debug form: every field, in order.
        let text = format!("{:?}", self.scenario);
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

/// The seed of world `index` of `family` in an eval seeded with `seed`
/// (splitmix64 of the three).
pub fn world_seed(seed: u64, family: Family, index: usize) -> u64 {
    let mut z = seed
        .wrapping_add((family as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add((index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// How a route runs: its points and the distance along it at each.
struct Route {
    points: Vec<(f64, f64)>,
    along: Vec<f64>,
}

impl Route {
    fn new(points: Vec<(f64, f64)>) -> Self {
        let mut along = Vec::with_capacity(points.len());
        let mut d = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                let q = points[i - 1];
                d += (p.0 - q.0).hypot(p.1 - q.1);
            }
            along.push(d);
        }
        Self { points, along }
    }

    fn length(&self) -> f64 {
        self.along.last().copied().unwrap_or(0.0)
    }

    /// The unit direction of travel at point `i`.
    fn tangent(&self, i: usize) -> (f64, f64) {
        let n = self.points.len();
        let (a, b) = (
            self.points[i.saturating_sub(4)],
            self.points[(i + 4).min(n - 1)],
        );
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l = dx.hypot(dy).max(1e-9);
        (dx / l, dy / l)
    }

    /// Indices between fractions `lo` and `hi` of the way.
    fn window(&self, lo: f64, hi: f64) -> Vec<usize> {
        let l = self.length();
        (0..self.points.len())
            .filter(|&i| self.along[i] >= lo * l && self.along[i] <= hi * l)
            .collect()
    }

    fn distance_to(&self, x: f64, y: f64) -> f64 {
        self.points
            .iter()
            .map(|p| (p.0 - x).hypot(p.1 - y))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Draws world `seed` of `family` on `site`.
pub fn draw(site: &Site, family: Family, seed: u64) -> Result<World, WorldError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    const TRIES: usize = 400;
    if site.floor.is_empty() {
        return Err(WorldError::NoWorld {
            map: site.name.clone(),
            family,
            seed,
            tries: 0,
        });
    }
    for _ in 0..TRIES {
        if let Some(w) = try_draw(site, family, seed, &mut rng) {
            return Ok(w);
        }
    }
    Err(WorldError::NoWorld {
        map: site.name.clone(),
        family,
        seed,
        tries: TRIES,
    })
}

/// What a family puts in the world.
#[derive(Default)]
struct Trouble {
    people: Vec<PersonSpec>,
    events: Vec<EventSpec>,
    stale_map_closed: Vec<Region>,
    /// Regions the world closes at the start.
    world_closed: Vec<Region>,
    /// People who stand for good: (x, y, radius).
    standing: Vec<(f64, f64, f64)>,
    alternative: Option<bool>,
}

fn try_draw(site: &Site, family: Family, seed: u64, rng: &mut ChaCha8Rng) -> Option<World> {
    // 6 m, or half the floor's extent on a small map (the TurtleBot
    // sandbox is 5 m across).
    let min_length = 6.0f64.min(0.5 * site.floor_extent_m);
    let start = site.random_floor(rng);
    let goal = site.random_floor(rng);
    let direct = (goal.0 - start.0).hypot(goal.1 - start.1);
    if direct < min_length || direct > 30.0 {
        return None;
    }
    let route = Route::new(site.route(&site.costmap, start, goal)?);
    if route.length() > 45.0 || route.points.len() < 8 {
        return None;
    }
    let mut objects = landmarks(site, &route, start, goal, rng);
    let mut trouble = Trouble::default();
    match family {
        Family::PermanentBlocking => block(site, &route, false, rng, &mut trouble)?,
        Family::TemporaryBlocking => block(site, &route, true, rng, &mut trouble)?,
        Family::MovedObjects => {
            move_objects(site, &route, &mut objects, start, goal, rng, &mut trouble)?
        }
        Family::StaleGridMap => stale_door(site, &route, rng, &mut trouble)?,
        Family::Crowds => {
            let n = rng.gen_range(5..=15);
            crowd(site, &route, start, goal, n, rng, &mut trouble);
        }
        Family::Mix => {
            let mut any = false;
            if rng.gen_bool(0.6) {
                let temporary = rng.gen_bool(0.5);
                any |= block(site, &route, temporary, rng, &mut trouble).is_some();
            }
            if rng.gen_bool(0.5) {
                any |= move_objects(site, &route, &mut objects, start, goal, rng, &mut trouble)
                    .is_some();
            }
            if rng.gen_bool(0.4) {
                // A door and a blocker at the same narrowest point would
                // be one trouble on another: the door only without one.
                if trouble.standing.is_empty() && trouble.people.is_empty() {
                    any |= stale_door(site, &route, rng, &mut trouble).is_some();
                }
            }
            let walkers = rng.gen_range(0..=6);
            if walkers > 0 || !any {
                crowd(site, &route, start, goal, walkers.max(5), rng, &mut trouble);
            }
        }
    }
    // The goal must be within the planner's reach in the true world:
    // walls, the world's closures, standing people and landmarks, with the
    // clearance the planner needs (its padded footprint) and the robot's
    // radius with 5 cm to spare, so that no world asks for a squeeze the
    // planner refuses or the controller cannot thread.
    let clearance = site
        .planner
        .inflation()
        .robot_radius
        .max(site.planner.robot_radius.max(ROBOT_RADIUS) + 0.05);
    let truth_inflation = components::path_planner::Inflation {
        robot_radius: clearance,
        inflation_radius: clearance,
        ..site.planner.inflation()
    };
    let mut discs = trouble.standing.clone();
    for o in &objects {
        let p = moved_pose(o, &trouble.events);
        discs.push((p[0], p[1], o.disc.unwrap_or(0.2)));
    }
    let truth = site.with_shapes(&discs, &trouble.world_closed, &truth_inflation);
    site.route(&truth, start, goal)?;
    // One person, one spot: nobody starts on the robot, the goal, or a
    // landmark.
    for p in &trouble.people {
        let (x, y) = (p.start[0], p.start[1]);
        if trouble
            .world_closed
            .iter()
            .any(|r| overlaps(r, x, y, p.radius + 0.05))
        {
            return None;
        }
        if (x - start.0).hypot(y - start.1) < 1.2 || (x - goal.0).hypot(y - goal.1) < 1.0 {
            return None;
        }
        // Where a landmark stands at the start, and where it is moved to.
        if objects.iter().any(|o| {
            [o.pose, moved_pose(o, &trouble.events)]
                .iter()
                .any(|q| (q[0] - x).hypot(q[1] - y) < p.radius + o.disc.unwrap_or(0.2) + 0.1)
        }) {
            return None;
        }
    }
    let mut truth_closed = trouble.world_closed.clone();
    for &(x, y, r) in &trouble.standing {
        truth_closed.push(Region {
            name: format!("person_{x:.2}_{y:.2}"),
            min: [x - r, y - r],
            max: [x + r, y + r],
        });
    }
    let length = route.length();
    let heading = |rng: &mut ChaCha8Rng| rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let scenario = Scenario {
        name: format!("{family}-{}-{seed:016x}", site.name),
        map: site.yaml.clone(),
        seed,
        unknown: Default::default(),
        rates: Rates::default(),
        robot: RobotSpec {
            start: [start.0, start.1, heading(rng)],
            radius: ROBOT_RADIUS,
            limits: Default::default(),
        },
        lidar: LidarSpec::default(),
        camera: CameraSpec::default(),
        odometry: OdometrySpec::default(),
        objects,
        people: trouble.people,
        events: trouble.events,
        // Nav2's goal checker: 0.25 m (and 0.25 rad, AutoMove's).
        goals: vec![GoalSpec {
            pose: [goal.0, goal.1, heading(rng)],
            tolerance: 0.25,
        }],
        variants: Vec::new(),
        stale_map_closed: trouble.stale_map_closed,
    };
    Some(World {
        family,
        map: site.name.clone(),
        seed,
        scenario,
        // Time for the route at a walk, a detour of the same again, and
        // recoveries.
        time_limit_s: (60.0 + 3.0 * length).round(),
        route_length_m: length,
        alternative: trouble.alternative,
        truth_closed,
    })
}

/// True if a disc at `(x, y)` of radius `r` reaches into region `b`.
fn overlaps(b: &Region, x: f64, y: f64, r: f64) -> bool {
    let dx = (b.min[0] - x).max(x - b.max[0]).max(0.0);
    let dy = (b.min[1] - y).max(y - b.max[1]).max(0.0);
    dx.hypot(dy) < r
}

/// Where object `o` is at the end of the scripted events.
fn moved_pose(o: &ObjectSpec, events: &[EventSpec]) -> [f64; 3] {
    events
        .iter()
        .filter_map(|e| e.move_object.as_ref())
        .rfind(|m| m.id == o.id)
        .map_or(o.pose, |m| m.pose)
}

/// A spot for a landmark against a wall beside route point `i`, or, with
/// no wall within 3 m on that side (a warehouse's open floor), one
/// standing free 1.2 m off the route, as a bin or a pallet would; or none.
fn wall_spot(site: &Site, route: &Route, i: usize, side: f64, radius: f64) -> Option<(f64, f64)> {
    let (tx, ty) = route.tangent(i);
    let (nx, ny) = (-ty * side, tx * side);
    let (px, py) = route.points[i];
    let step = site.grid.resolution;
    let mut d = 0.0;
    while d < 3.0 {
        d += step;
        if site.clearance_at(px + nx * d, py + ny * d) < step {
            // The wall: the landmark stands just clear of it.
            let at = d - radius - 0.12;
            if at < OFF_ROUTE_M + radius {
                return None;
            }
            let (x, y) = (px + nx * at, py + ny * at);
            return site.fits(x, y, radius).then_some((x, y));
        }
    }
    let at = 1.2 + radius;
    let (x, y) = (px + nx * at, py + ny * at);
    site.fits(x, y, radius).then_some((x, y))
}

const LABELS: [&str; 5] = ["extinguisher", "bin", "plant", "printer", "bench"];

/// How far a landmark's outline stays from the route's line: the robot's
/// radius and a margin, so that it passes a landmark in a corridor 2 m
/// wide without a detour.
const OFF_ROUTE_M: f64 = 0.55;

/// 6–10 landmarks, and one every 3 m of a longer route (16 at most),
/// against the walls along the route and clear of it (fewer where the
/// walls have no room).
///
/// The route is cut into as many stretches as landmarks wanted, and each
/// stretch is tried first, so that they stand all along it, as a landmark
/// map for a camera has to: drawn anywhere on the route, they gathered in
/// the rooms at its ends, where the walls have room, and an EKF on them
/// dead-reckoned the corridors between (one office world, seed
/// 8622559922104569284 of `moved_objects`, saw no landmark in 150 s and
/// drifted 1.5 m). What is left unfilled is then drawn anywhere.
fn landmarks(
    site: &Site,
    route: &Route,
    start: (f64, f64),
    goal: (f64, f64),
    rng: &mut ChaCha8Rng,
) -> Vec<ObjectSpec> {
    // One every 3 m of the route at least: a camera that sees 6 m ahead
    // then has one in view along most of it.
    let want = rng
        .gen_range(6..=10usize)
        .max((route.length() / 3.0).ceil() as usize)
        .min(16);
    let mut out: Vec<ObjectSpec> = Vec::new();
    let stretches: Vec<Vec<usize>> = (0..want)
        .map(|k| route.window(k as f64 / want as f64, (k + 1) as f64 / want as f64))
        .filter(|w| !w.is_empty())
        .collect();
    let place = |i: usize, out: &mut Vec<ObjectSpec>, rng: &mut ChaCha8Rng| -> bool {
        let side = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let radius = rng.gen_range(0.12..0.2);
        let Some((x, y)) = wall_spot(site, route, i, side, radius) else {
            return false;
        };
        let clear = route.distance_to(x, y) >= OFF_ROUTE_M + radius
            && (x - start.0).hypot(y - start.1) > 1.0
            && (x - goal.0).hypot(y - goal.1) > 1.0
            && out
                .iter()
                .all(|o| (o.pose[0] - x).hypot(o.pose[1] - y) > 1.0);
        if clear {
            let id = out.len() as u32 + 1;
            out.push(ObjectSpec {
                id,
                label: LABELS[rng.gen_range(0..LABELS.len())].to_string(),
                pose: [x, y, 0.0],
                disc: Some(radius),
                box_: None,
            });
        }
        clear
    };
    for w in &stretches {
        for _ in 0..20 {
            if place(w[rng.gen_range(0..w.len())], &mut out, rng) {
                break;
            }
        }
    }
    for _ in 0..want * 20 {
        if out.len() >= want {
            break;
        }
        place(rng.gen_range(0..route.points.len()), &mut out, rng);
    }
    out
}

/// The route's narrowest point between fractions `lo` and `hi` of the way.
fn narrowest(site: &Site, route: &Route, lo: f64, hi: f64) -> Option<usize> {
    narrowest_of(site, route, route.window(lo, hi))
}

/// Of the route points `candidates`, the one with the least clearance.
fn narrowest_of(
    site: &Site,
    route: &Route,
    candidates: impl IntoIterator<Item = usize>,
) -> Option<usize> {
    candidates.into_iter().min_by(|&a, &b| {
        let (pa, pb) = (route.points[a], route.points[b]);
        site.clearance_at(pa.0, pa.1)
            .total_cmp(&site.clearance_at(pb.0, pb.1))
    })
}

/// A person standing on the route (and, `temporary`, leaving later).
fn block(
    site: &Site,
    route: &Route,
    temporary: bool,
    rng: &mut ChaCha8Rng,
    t: &mut Trouble,
) -> Option<()> {
    // Of a handful of points in the middle of the route, the narrowest.
    let window = route.window(0.3, 0.7);
    if window.is_empty() {
        return None;
    }
    let picks: Vec<usize> = (0..6)
        .map(|_| window[rng.gen_range(0..window.len())])
        .collect();
    let i = narrowest_of(site, route, picks)?;
    let (px, py) = route.points[i];
    let (tx, ty) = route.tangent(i);
    let off = rng.gen_range(-0.25..0.25);
    let (mut x, mut y) = (px - ty * off, py + tx * off);
    if !site.fits(x, y, PERSON_RADIUS) {
        (x, y) = (px, py);
    }
    if !site.fits(x, y, PERSON_RADIUS) {
        return None;
    }
    let id = t.people.len() as u32 + 1;
    let mut person = PersonSpec {
        id,
        start: [x, y],
        radius: PERSON_RADIUS,
        speed: 1.0,
        waypoints: None,
        random: None,
        go_to: None,
    };
    // Standing there from the start, never seen moving: to the planner a
    // thing like any other.
    let blocked = site.with_shapes(&[(x, y, PERSON_RADIUS)], &[], &site.planner.inflation());
    let start = route.points[0];
    let goal = *route.points.last()?;
    t.alternative = Some(site.route(&blocked, start, goal).is_some());
    if temporary {
        // Off the route, 3–8 m away (less on a small map), in a straight
        // walk clear of walls.
        let near = 3.0f64.min(0.3 * site.floor_extent_m);
        let mut away = None;
        for _ in 0..300 {
            let (ax, ay) = site.random_floor(rng);
            let d = (ax - x).hypot(ay - y);
            if !(near..=8.0).contains(&d) || route.distance_to(ax, ay) < 1.2 {
                continue;
            }
            let n = (d / 0.1).ceil() as usize;
            let clear = (0..=n).all(|k| {
                let f = k as f64 / n as f64;
                site.fits(x + (ax - x) * f, y + (ay - y) * f, PERSON_RADIUS)
            });
            if clear {
                away = Some((ax, ay));
                break;
            }
        }
        let (ax, ay) = away?;
        // When the robot would be there at a walk, and then 5–60 s more.
        let arrive = route.along[i] / 0.8;
        person.go_to = Some(GoTo {
            at: (arrive + rng.gen_range(5.0..60.0)).round(),
            target: [ax, ay],
            via: Vec::new(),
        });
    } else {
        t.standing.push((x, y, PERSON_RADIUS));
    }
    t.people.push(person);
    Some(())
}

/// 1–3 landmarks moved, before the run or during it.
fn move_objects(
    site: &Site,
    route: &Route,
    objects: &mut [ObjectSpec],
    start: (f64, f64),
    goal: (f64, f64),
    rng: &mut ChaCha8Rng,
    t: &mut Trouble,
) -> Option<()> {
    if objects.is_empty() {
        return None;
    }
    let n = rng.gen_range(1..=3).min(objects.len());
    let mut moved = 0;
    let mut ids: Vec<usize> = (0..objects.len()).collect();
    for k in 0..n {
        let j = rng.gen_range(k..ids.len());
        ids.swap(k, j);
    }
    let during = rng.gen_bool(0.5);
    for &k in ids.iter().take(n) {
        let o = &objects[k];
        let radius = o.disc.unwrap_or(0.2);
        for _ in 0..60 {
            let i = rng.gen_range(0..route.points.len());
            let side = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            let Some((x, y)) = wall_spot(site, route, i, side, radius) else {
                continue;
            };
            let d = (x - o.pose[0]).hypot(y - o.pose[1]);
            let clear = (0.8..=4.0).contains(&d)
                && route.distance_to(x, y) >= OFF_ROUTE_M + radius
                && (x - start.0).hypot(y - start.1) > 1.0
                && (x - goal.0).hypot(y - goal.1) > 1.0
                && objects
                    .iter()
                    .enumerate()
                    .all(|(m, q)| m == k || (q.pose[0] - x).hypot(q.pose[1] - y) > 1.0);
            if clear {
                let at = if during {
                    rng.gen_range(2.0..(2.0 + route.length() / 2.0)).round()
                } else {
                    0.0
                };
                t.events.push(EventSpec {
                    at,
                    move_object: Some(MoveObject {
                        id: o.id,
                        pose: [x, y, 0.0],
                    }),
                    close_region: None,
                    open_region: None,
                });
                moved += 1;
                break;
            }
        }
    }
    t.events.sort_by(|a, b| a.at.total_cmp(&b.at));
    (moved > 0).then_some(())
}

/// A wall across the route's narrowest point: on the robot's map only, or
/// in the world only.
fn stale_door(site: &Site, route: &Route, rng: &mut ChaCha8Rng, t: &mut Trouble) -> Option<()> {
    let i = narrowest(site, route, 0.2, 0.8)?;
    let (px, py) = route.points[i];
    let (tx, ty) = route.tangent(i);
    // Across the way, to the walls each side (at most 1.5 m).
    let reach = |dx: f64, dy: f64| {
        let step = site.grid.resolution;
        let mut d = 0.0;
        while d < 1.5 && site.clearance_at(px + dx * d, py + dy * d) >= step {
            d += step;
        }
        d + 0.1
    };
    let region = if tx.abs() >= ty.abs() {
        let (down, up) = (reach(0.0, -1.0), reach(0.0, 1.0));
        Region {
            name: "door".into(),
            min: [px - 0.1, py - down],
            max: [px + 0.1, py + up],
        }
    } else {
        let (left, right) = (reach(-1.0, 0.0), reach(1.0, 0.0));
        Region {
            name: "door".into(),
            min: [px - left, py - 0.1],
            max: [px + right, py + 0.1],
        }
    };
    let (w, h) = site.grid.size_m();
    let o = site.grid.origin;
    let inside = |x: f64, y: f64| x > o.x && y > o.y && x < o.x + w && y < o.y + h;
    if !(inside(region.min[0], region.min[1]) && inside(region.max[0], region.max[1])) {
        return None;
    }
    let closed = site.with_shapes(
        &[],
        std::slice::from_ref(&region),
        &site.planner.inflation(),
    );
    let start = route.points[0];
    let goal = *route.points.last()?;
    t.alternative = Some(site.route(&closed, start, goal).is_some());
    if rng.gen_bool(0.5) {
        // The map shows the door closed; it stands open.
        t.stale_map_closed.push(region);
    } else {
        // The map shows it open; it is shut.
        t.events.push(EventSpec {
            at: 0.0,
            move_object: None,
            close_region: Some(region.clone()),
            open_region: None,
        });
        t.world_closed.push(region);
    }
    Some(())
}

/// `n` people walking at random about the route.
fn crowd(
    site: &Site,
    route: &Route,
    start: (f64, f64),
    goal: (f64, f64),
    n: usize,
    rng: &mut ChaCha8Rng,
    t: &mut Trouble,
) {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &route.points {
        x0 = x0.min(p.0);
        y0 = y0.min(p.1);
        x1 = x1.max(p.0);
        y1 = y1.max(p.1);
    }
    let (w, h) = site.grid.size_m();
    let o = site.grid.origin;
    // Within the map, a cell's width in from its edges.
    let inset = 2.0 * site.grid.resolution;
    let area = [
        (x0 - 3.0).max(o.x + inset),
        (y0 - 3.0).max(o.y + inset),
        (x1 + 3.0).min(o.x + w - inset),
        (y1 + 3.0).min(o.y + h - inset),
    ];
    let mut placed = 0;
    for _ in 0..n * 40 {
        if placed >= n {
            break;
        }
        let (x, y) = site.random_floor(rng);
        let inside = x > area[0] && x < area[2] && y > area[1] && y < area[3];
        let clear = inside
            && !t
                .world_closed
                .iter()
                .any(|r| overlaps(r, x, y, 0.25 + 0.05))
            && (x - start.0).hypot(y - start.1) > 2.0
            && (x - goal.0).hypot(y - goal.1) > 1.5
            && t.people
                .iter()
                .all(|p| (p.start[0] - x).hypot(p.start[1] - y) > 1.0);
        if clear {
            let id = t.people.len() as u32 + 1;
            t.people.push(PersonSpec {
                id,
                start: [x, y],
                radius: 0.25,
                speed: rng.gen_range(0.5..1.2),
                waypoints: None,
                random: Some(RandomWalk { area }),
                go_to: None,
            });
            placed += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn office() -> Site {
        let yaml = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/maps/office.yaml");
        Site::load("office", &yaml, &PlannerConfig::default()).expect("the office map loads")
    }

    #[test]
    fn a_world_is_a_function_of_its_family_map_and_seed() {
        let site = office();
        for family in Family::ALL {
            let a = draw(&site, family, 11).expect("a world");
            let b = draw(&site, family, 11).expect("a world");
            assert_eq!(a.scenario, b.scenario, "{family}");
            assert_eq!(a.digest(), b.digest());
            let c = draw(&site, family, 12).expect("a world");
            assert_ne!(
                a.digest(),
                c.digest(),
                "{family}: another seed, another world"
            );
        }
    }

    #[test]
    fn every_family_puts_its_trouble_in_the_world() {
        let site = office();
        for seed in 0..4 {
            let s = |f| draw(&site, f, seed).expect("a world").scenario;
            let p = s(Family::PermanentBlocking);
            assert_eq!(p.people.len(), 1);
            assert!(p.people[0].go_to.is_none());
            let t = s(Family::TemporaryBlocking);
            let leave = t.people[0].go_to.as_ref().expect("the person leaves");
            assert!(leave.at >= 5.0);
            let m = s(Family::MovedObjects);
            let moved = m.events.iter().filter(|e| e.move_object.is_some()).count();
            assert!((1..=3).contains(&moved), "{moved} moved");
            let d = s(Family::StaleGridMap);
            let closures = d.stale_map_closed.len()
                + d.events.iter().filter(|e| e.close_region.is_some()).count();
            assert_eq!(closures, 1);
            let c = s(Family::Crowds);
            assert!((5..=15).contains(&c.people.len()));
            assert!(c.people.iter().all(|p| p.random.is_some()));
            for sc in [p, t, m, d, c] {
                assert!(sc.objects.len() >= 4, "{} landmarks", sc.objects.len());
                assert_eq!(sc.goals.len(), 1);
            }
        }
    }

    #[test]
    fn the_oracle_has_the_landmarks_moved_before_the_run_where_they_now_stand() {
        let site = office();
        let mut checked = 0;
        for seed in 0..12 {
            let w = draw(&site, Family::MovedObjects, seed).expect("a world");
            let o = w.oracle_scenario();
            let at_start: Vec<&MoveObject> = w
                .scenario
                .events
                .iter()
                .filter(|e| e.at <= 0.0)
                .filter_map(|e| e.move_object.as_ref())
                .collect();
            for m in &at_start {
                let obj = o.objects.iter().find(|x| x.id == m.id).expect("the object");
                assert_eq!(obj.pose, m.pose, "seed {seed}");
                checked += 1;
            }
            // Moves during the run stay events: the oracle cannot know them.
            let later = |s: &Scenario| s.events.iter().filter(|e| e.at > 0.0).count();
            assert_eq!(later(&o), later(&w.scenario));
            assert!(o
                .events
                .iter()
                .all(|e| e.at > 0.0 || e.move_object.is_none()));
        }
        assert!(checked > 0, "no world moved a landmark before the run");
    }

    #[test]
    fn the_oracle_map_has_every_landmark_where_it_stands_at_the_start() {
        let site = office();
        let w = draw(&site, Family::Crowds, 5).expect("a world");
        let o = w.oracle_scenario();
        assert!(!o.objects.is_empty());
        for obj in &o.objects {
            let r = o
                .stale_map_closed
                .iter()
                .find(|r| r.name == format!("landmark_{}", obj.id))
                .expect("the landmark on the oracle's map");
            let [x, y, _] = obj.pose;
            assert!(r.min[0] < x && x < r.max[0] && r.min[1] < y && y < r.max[1]);
        }
        // The robot's own map has none of them.
        assert!(w
            .scenario
            .stale_map_closed
            .iter()
            .all(|r| !r.name.starts_with("landmark_")));
    }

    #[test]
    fn every_drawn_world_is_one_the_simulator_accepts() {
        // The generator's checks and the simulator's must agree: a world
        // the simulator refuses (a walker inside a door that the world
        // closes, say) would be a lost run in every policy.
        let mut sites = vec![(office(), 16)];
        let nav2 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/maps/nav2");
        for name in ["depot", "warehouse"] {
            let site = Site::load(
                name,
                &nav2.join(format!("{name}.yaml")),
                &PlannerConfig::default(),
            )
            .expect("a Nav2 map loads");
            sites.push((site, if name == "depot" { 6 } else { 2 }));
        }
        // A walker drawn beside the warehouse's open lower edge, which the
        // simulator counts as a wall (found by a 500-world eval).
        let edge = (Family::Mix, 15_888_332_111_873_158_633);
        for (site, seeds) in &sites {
            for family in Family::ALL {
                let mut worlds: Vec<u64> = (0..*seeds).map(|k| world_seed(5, family, k)).collect();
                if site.name == "warehouse" && family == edge.0 {
                    worlds.push(edge.1);
                }
                for seed in worlds {
                    let w = draw(site, family, seed).expect("a world");
                    let name = PathBuf::from(&w.scenario.name);
                    if let Err(e) = sim_backend::Simulator::new(w.scenario.clone(), &name, None) {
                        panic!("{}: {e}", w.scenario.name);
                    }
                    sim_backend::Simulator::new(w.oracle_scenario(), &name, None)
                        .expect("the oracle's world too");
                }
            }
        }
    }

    #[test]
    fn landmarks_stand_all_along_the_route_not_only_in_the_rooms_at_its_ends() {
        use std::f64::consts::FRAC_1_SQRT_2;
        // The camera sees 6 m ahead, 45° either side: a route point with
        // no landmark in that view is one the EKF on landmarks
        // dead-reckons through. Drawn anywhere on the route, they left 41%
        // of it so (24 worlds); spread over its stretches, one every 3 m,
        // 22%.
        let site = office();
        let (mut covered, mut points) = (0usize, 0usize);
        for k in 0..24 {
            let w = draw(
                &site,
                Family::MovedObjects,
                world_seed(7, Family::MovedObjects, k),
            )
            .expect("a world");
            let start = (w.scenario.robot.start[0], w.scenario.robot.start[1]);
            let goal = (w.scenario.goals[0].pose[0], w.scenario.goals[0].pose[1]);
            let route = Route::new(site.route(&site.costmap, start, goal).expect("the route"));
            for (i, p) in route.points.iter().enumerate() {
                points += 1;
                let (tx, ty) = route.tangent(i);
                let in_view = w.scenario.objects.iter().any(|o| {
                    let (dx, dy) = (o.pose[0] - p.0, o.pose[1] - p.1);
                    let range = dx.hypot(dy);
                    range < 6.0 && (dx * tx + dy * ty) > range * FRAC_1_SQRT_2
                });
                covered += usize::from(in_view);
            }
        }
        let share = covered as f64 / points as f64;
        assert!(
            share > 0.75,
            "only {share:.2} of the route has a landmark in view"
        );
    }

    #[test]
    fn world_seeds_differ_by_family_and_index() {
        let a = world_seed(1, Family::Crowds, 0);
        assert_ne!(a, world_seed(1, Family::Crowds, 1));
        assert_ne!(a, world_seed(1, Family::Mix, 0));
        assert_ne!(a, world_seed(2, Family::Crowds, 0));
        assert_eq!(a, world_seed(1, Family::Crowds, 0));
    }
}
