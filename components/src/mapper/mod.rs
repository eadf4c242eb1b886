//! Mapper, the primitive module that builds the probability map of Fig. 2d
//! during AutoMove, from the lidar and the estimated pose: the obstacle
//! layer of the planner's costmap, as Nav2's obstacle layer is, with the
//! paper's probability map of what moves in it.
//!
//! - **Log-odds occupancy with ray tracing**: each beam lowers the log-odds
//!   of the cells it crosses (free space, up to
//!   [`MapperConfig::raytrace_max_range_m`]) and raises the one it ends in
//!   (a hit, up to [`MapperConfig::obstacle_max_range_m`]), as in
//!   *Probabilistic Robotics* §9.2; values are clamped so that the map can
//!   change its mind.
//! - **Static and dynamic**: a cell the grid map has as free but that the
//!   lidar sees occupied is a *dynamic* obstacle (a person, a moved
//!   object, a shut door); one the grid map also has occupied is *static*.
//! - **What stands still stays until it is seen free**: a shut door, a
//!   cabinet, a person standing in a doorway keep their mark while the
//!   robot looks elsewhere, until a beam passes through their cells (Nav2's
//!   obstacle layer). Forgetting them out of sight made every replan
//!   succeed through the blockage seen a moment before.
//! - **What moves fades** ([`tracks`]): the hits are tracked, and the cells
//!   of a thing that was moving when last seen (a walker gone round a
//!   corner) fade with a half-life
//!   ([`MapperConfig::dynamic_half_life_s`], 2 s by default), below the
//!   obstacle threshold after `half_life · log2(clamp / occupied_log_odds)`
//!   seconds: 4 s with the defaults. A thing ever seen moving is a person:
//!   [`Obstacles::people`] lists its cells apart, for the room the planner
//!   gives people.
//!
//! For the planner, [`Mapper::overlay`] gives the grid map with the
//! dynamic obstacles of now added.

mod tracks;

use crate::config::{above_zero, within, Invalid};
use interfaces::geometry::Pose2D;
use interfaces::maps::{Cell, GridError, GridMap, FREE, OCCUPIED};
use interfaces::messages::LaserScan;
use tracks::{Hit, Tracker, TrackerConfig};

/// The Mapper's implementations, chosen in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapperKind {
    /// Log-odds occupancy with ray tracing.
    #[default]
    LogOdds,
}

/// How evidence adds up: the `[mobile.mapper]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// The implementation.
    pub kind: MapperKind,
    /// Cells this close to an obstacle of the grid map are not dynamic
    /// obstacles: a hit there is the wall seen from a slightly wrong pose
    /// estimate, not a person, metres.
    pub static_margin_m: f64,
    /// Log-odds added to the cell a beam ends in.
    pub hit: f32,
    /// Log-odds added to each cell a beam crosses.
    pub miss: f32,
    /// Log-odds stay within ±this.
    pub clamp: f32,
    /// Above this log-odds a cell is an obstacle.
    pub occupied_log_odds: f32,
    /// Half-life of the evidence of a thing that was moving when last
    /// seen, seconds; what stands still does not fade.
    pub dynamic_half_life_s: f64,
    /// Returns further than this mark nothing (Nav2's
    /// `obstacle_max_range`): a small heading error misplaces a far
    /// return, and a mark now stays until it is seen free, metres.
    pub obstacle_max_range_m: f64,
    /// Beams clear the cells they cross up to this far (Nav2's
    /// `raytrace_max_range`), metres; at least the marking range, so that
    /// whatever is marked can be cleared.
    pub raytrace_max_range_m: f64,
    /// A thing whose centre moves faster than this is moving, m/s: above
    /// the apparent motion of a still thing seen from a passing robot,
    /// below a walker's pace.
    pub mover_speed_mps: f64,
    /// Over this long, seconds.
    pub track_window_s: f64,
    /// Returns of neighbouring beams this much further apart than the
    /// beams' spacing are of different things, metres.
    pub segment_gap_m: f64,
    /// Returns further than this are not tracked (marked or not, they
    /// cannot make a person of what they fall on), metres: a wall seen at
    /// a glancing angle from afar puts returns off it that slide along it.
    pub track_max_range_m: f64,
    /// A sweep placed from an estimate less sure than this (the standard
    /// deviation of its position, metres, or of its heading,
    /// `max_heading_std_rad`) marks nothing for good: what it alone saw
    /// fades as a walker's does. A wall seen from a pose 0.3 m astray is
    /// a wall across the corridor, and it would stay there.
    pub max_position_std_m: f64,
    /// See `max_position_std_m`, radians.
    pub max_heading_std_rad: f64,
    /// A person (what was seen moving, or came where the beams saw
    /// nobody) is taken as a disc of this radius beyond their nearest
    /// return, metres: the lidar sees only their near side, and the
    /// planner, given only that, plans through the rest of them.
    pub person_radius_m: f64,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            kind: MapperKind::LogOdds,
            static_margin_m: 0.2,
            hit: 0.85,
            miss: -0.4,
            clamp: 4.0,
            occupied_log_odds: 1.0,
            dynamic_half_life_s: 2.0,
            obstacle_max_range_m: 8.0,
            raytrace_max_range_m: 12.0,
            mover_speed_mps: 0.3,
            track_window_s: 1.0,
            segment_gap_m: 0.15,
            track_max_range_m: 12.0,
            max_position_std_m: 0.07,
            max_heading_std_rad: 0.035,
            person_radius_m: 0.3,
        }
    }
}

impl MapperConfig {
    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        within("static_margin_m", self.static_margin_m, 0.0, 10.0)?;
        above_zero("hit", f64::from(self.hit), 100.0)?;
        within("miss", f64::from(self.miss), -100.0, 0.0)?;
        if self.miss == 0.0 {
            return Err(Invalid::new("miss", "must be below 0, got 0"));
        }
        above_zero("clamp", f64::from(self.clamp), 100.0)?;
        above_zero(
            "occupied_log_odds",
            f64::from(self.occupied_log_odds),
            100.0,
        )?;
        if self.occupied_log_odds >= self.clamp {
            return Err(Invalid::new(
                "occupied_log_odds",
                format!(
                    "({}) must be below `clamp` ({}), or no cell is ever an obstacle",
                    self.occupied_log_odds, self.clamp
                ),
            ));
        }
        above_zero("dynamic_half_life_s", self.dynamic_half_life_s, 1e6)?;
        above_zero("obstacle_max_range_m", self.obstacle_max_range_m, 1000.0)?;
        above_zero("raytrace_max_range_m", self.raytrace_max_range_m, 1000.0)?;
        if self.raytrace_max_range_m < self.obstacle_max_range_m {
            return Err(Invalid::new(
                "raytrace_max_range_m",
                format!(
                    "({}) must be at least `obstacle_max_range_m` ({}), or a mark out of clearing range stays for good",
                    self.raytrace_max_range_m, self.obstacle_max_range_m
                ),
            ));
        }
        above_zero("mover_speed_mps", self.mover_speed_mps, 100.0)?;
        above_zero("track_window_s", self.track_window_s, 60.0)?;
        within("segment_gap_m", self.segment_gap_m, 0.0, 10.0)?;
        above_zero("track_max_range_m", self.track_max_range_m, 1000.0)?;
        above_zero("max_position_std_m", self.max_position_std_m, 1000.0)?;
        above_zero("max_heading_std_rad", self.max_heading_std_rad, 10.0)?;
        within("person_radius_m", self.person_radius_m, 0.0, 2.0)
    }

    fn tracker(&self) -> TrackerConfig {
        TrackerConfig {
            mover_speed_mps: self.mover_speed_mps,
            window_s: self.track_window_s,
            segment_gap_m: self.segment_gap_m,
            max_range_m: self.track_max_range_m,
        }
    }
}

/// The grid map has the cell free: evidence there is dynamic.
const DYNAMIC: u8 = 1;
/// The cell has had a hit and may still be an obstacle (it is in
/// [`Mapper::candidates`]).
const CANDIDATE: u8 = 2;
/// Its evidence is of a thing that was moving when last seen: it decays.
const FADES: u8 = 4;
/// Its evidence is of a thing seen moving at some time: a person.
const PERSON: u8 = 8;
/// It was hit from an estimate sure enough to mark for good: without it,
/// its evidence fades as a walker's does.
const SURE: u8 = 16;
/// A dynamic cell just beyond the static margin, within [`OFF_WALL_M`] of
/// it: where a wall's returns land when the pose is a few decimetres off.
const OFF_WALL: u8 = 32;
/// How far beyond the static margin [`OFF_WALL`] reaches, metres.
const OFF_WALL_M: f64 = 0.3;
/// A sweep with more than this share of its returns [`OFF_WALL`] does not
/// fit the map: the pose it is placed from is astray, however sure its
/// estimate says it is (an EKF between landmarks drifts 0.3 m with a
/// standard deviation of 5 cm), and it marks nothing for good. A sweep
/// of a corridor from a pose 0.3 m across it has a third of its returns
/// there; one from the right pose, the faces of what stands by the walls,
/// a few in a hundred.
const OFF_WALL_SHARE: f64 = 0.2;

/// The log-odds of cell `i` at time `t`, decayed if it fades.
fn value(
    config: &MapperConfig,
    flags: &[u8],
    log_odds: &[f32],
    updated: &[f64],
    i: usize,
    t: f64,
) -> f32 {
    let l = log_odds[i];
    // Most cells a beam crosses are free (l ≤ 0): they are read once.
    if l > 0.0 && flags[i] & (FADES | SURE) != SURE {
        let age = (t - updated[i]).max(0.0);
        l * (0.5f64).powf(age / config.dynamic_half_life_s) as f32
    } else {
        l
    }
}

/// Adds `delta` to cell `i`'s log-odds at time `t`, within the clamp.
fn add(
    config: &MapperConfig,
    flags: &[u8],
    log_odds: &mut [f32],
    updated: &mut [f64],
    i: usize,
    delta: f32,
    t: f64,
) {
    let now = value(config, flags, log_odds, updated, i, t);
    let c = config.clamp;
    let l = (now + delta).clamp(-c, c);
    log_odds[i] = l;
    // Only evidence for an obstacle decays, from when it was last
    // updated: a cell at or below zero is read without its time, which
    // is set again when evidence makes it positive (a free cell, most of
    // a beam, is then not written twice).
    if l > 0.0 {
        updated[i] = t;
    }
}

/// A beam crossing cell `i` at time `t`: [`add`] of the miss, with the
/// case of nearly every crossed cell (evidence of free space, at or below
/// 0, which neither decays nor needs its time) taken first and alone.
#[inline(always)]
fn miss(
    config: &MapperConfig,
    flags: &[u8],
    log_odds: &mut [f32],
    updated: &mut [f64],
    i: usize,
    t: f64,
) {
    let l = log_odds[i];
    let sum = l + config.miss;
    if l <= 0.0 && sum <= 0.0 {
        // At or below 0 before and after (`miss` is below 0 in any checked
        // config): only the lower clamp can bind, and no time is kept.
        log_odds[i] = sum.max(-config.clamp);
    } else {
        add(config, flags, log_odds, updated, i, config.miss, t);
    }
}

/// Why a Mapper could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapperError {
    /// The grid map is malformed.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// A setting is out of its range.
    #[error("the Mapper's settings: {0}")]
    Config(Invalid),
}

/// The obstacles of now that the grid map does not have, in its cells.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Obstacles {
    /// Of things never seen moving (a shut door, furniture, someone who
    /// has stood there all along): the planner takes them as walls.
    pub still: Vec<Cell>,
    /// Of things seen moving: people, given more room.
    pub people: Vec<Cell>,
}

/// The Mapper: log-odds over the grid map's cells.
#[derive(Debug, Clone)]
pub struct Mapper {
    config: MapperConfig,
    grid: GridMap,
    log_odds: Vec<f32>,
    /// When each cell was last updated, seconds.
    updated: Vec<f64>,
    /// [`DYNAMIC`], [`OFF_WALL`], [`CANDIDATE`], [`FADES`], [`PERSON`] and
    /// [`SURE`] per cell.
    flags: Vec<u8>,
    /// The track whose hit last marked each dynamic cell (0: none).
    owner: Vec<u32>,
    /// Dynamic cells that have had a hit and may still be obstacles, so
    /// that listing them does not scan the whole map.
    candidates: Vec<usize>,
    tracker: Tracker,
    /// The sweep's hits on dynamic cells, reused.
    hits: Vec<Hit>,
    /// Each person's body as last seen, by track.
    discs: Vec<PersonDisc>,
}

/// A person's body: a disc beyond their nearest return, listed as long as
/// the returns it was placed from are still obstacles.
#[derive(Debug, Clone)]
struct PersonDisc {
    track: u32,
    /// Its centre, grid frame, metres.
    centre: (f64, f64),
    /// The cells of the returns it was placed from.
    seen: Vec<usize>,
}

/// How far past a return the cell that tells whether the thing came there
/// lies, metres: inside a person (0.25 m and up) and a landmark (0.12 m
/// and up) seen head on, two cells past the one the return is on.
const ARRIVAL_DEPTH_M: f64 = 0.1;

/// The most people's bodies the Mapper keeps.
const DISCS_KEPT: usize = 64;

impl Mapper {
    /// A mapper over `grid`'s cells, with no evidence yet; a grid that is
    /// not one ([`GridMap::validate`]: too few cells for its size, say) is
    /// an error, not an index out of bounds, and so is a config out of
    /// range, built in code as it may be (a negative `clamp` would panic
    /// in the first beam's arithmetic).
    pub fn new(grid: &GridMap, config: MapperConfig) -> Result<Self, MapperError> {
        config.check().map_err(MapperError::Config)?;
        grid.validate()?;
        let n = grid.width * grid.height;
        let flags = dynamic_cells(grid, config.static_margin_m);
        Ok(Self {
            config,
            flags,
            grid: grid.clone(),
            log_odds: vec![0.0; n],
            updated: vec![0.0; n],
            owner: vec![0; n],
            candidates: Vec::new(),
            tracker: Tracker::new(config.tracker()),
            hits: Vec::new(),
            discs: Vec::new(),
        })
    }

    /// Its settings.
    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    fn index(&self, (c, r): Cell) -> Option<usize> {
        (c < self.grid.width && r < self.grid.height).then(|| r * self.grid.width + c)
    }

    /// The log-odds of cell `i` at time `t`, decayed if it fades.
    fn value(&self, i: usize, t: f64) -> f32 {
        value(
            &self.config,
            &self.flags,
            &self.log_odds,
            &self.updated,
            i,
            t,
        )
    }

    fn is_dynamic(&self, i: usize) -> bool {
        self.flags[i] & DYNAMIC != 0
    }

    /// Forgets every observation: the probability map is the grid map's
    /// again (Nav2's `ClearEntireCostmap`), and what is really there is
    /// seen afresh.
    pub fn clear(&mut self) {
        self.log_odds.iter_mut().for_each(|l| *l = 0.0);
        self.updated.iter_mut().for_each(|u| *u = 0.0);
        for &i in &self.candidates {
            self.flags[i] &= DYNAMIC | OFF_WALL;
            self.owner[i] = 0;
        }
        self.candidates.clear();
        self.tracker.clear();
        self.discs.clear();
    }

    /// Adds a sweep taken at time `t` (seconds) from the robot at `pose`
    /// (map frame). Beams clear the cells they cross up to the clearing
    /// range, and mark the cell they end in within the marking range;
    /// beams that returned nothing clear space to the range limit;
    /// dropouts (NaN) and ranges below the minimum add nothing. A sweep
    /// that is not [well formed](crate::sweep::well_formed) adds nothing,
    /// and one of more than [`crate::sweep::MAX_BEAMS`] beams is read
    /// decimated. The hits on dynamic cells are then tracked, and their
    /// cells flagged as fading or a person's as [`tracks`] says.
    pub fn integrate(&mut self, scan: &LaserScan, pose: Pose2D, t: f64) {
        self.integrate_from(scan, pose, (0.0, 0.0), t);
    }

    /// [`Mapper::integrate`] from an estimate of these standard deviations
    /// (position, metres; heading, radians): from one less sure than the
    /// config's bounds, what the sweep marks on cells that had no
    /// evidence fades, as a walker's does.
    pub fn integrate_from(&mut self, scan: &LaserScan, pose: Pose2D, std: (f64, f64), t: f64) {
        let shaky =
            !(std.0 <= self.config.max_position_std_m && std.1 <= self.config.max_heading_std_rad);
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite() && t.is_finite()) {
            return;
        }
        if !crate::sweep::well_formed(scan) {
            return;
        }
        let grid = &self.grid;
        let (log_odds, updated) = (&mut self.log_odds, &mut self.updated);
        let (config, flags) = (&self.config, &self.flags);
        let hits = &mut self.hits;
        hits.clear();
        let mut sure_hits = Vec::new();
        let (mut marked, mut off_wall) = (0usize, 0usize);
        // In grid units: the pose once per sweep, and each beam's end.
        let o = grid.to_grid(pose.x, pose.y);
        let heading = pose.theta - grid.origin.theta;
        let cells_per_m = 1.0 / grid.resolution;
        let stride = crate::sweep::stride(scan.ranges.len());
        let spread = (scan.angle_increment * stride as f64).abs();
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let returned = range.is_finite() && range < scan.range_max;
            let hit = returned && range <= config.obstacle_max_range_m;
            let reach = if returned { range } else { scan.range_max };
            let cleared = reach.min(config.raytrace_max_range_m);
            let (uy, ux) = interfaces::geometry::sin_cos(heading + scan.bearing(k));
            let along = cleared * cells_per_m;
            let end = (o.0 + along * ux, o.1 + along * uy);
            // A return is where the surface begins: the cell it hit lies
            // just beyond, so look half a cell further along the beam.
            let past = reach * cells_per_m + 0.5;
            let end_cell = grid
                .grid_cell((o.0 + past * ux, o.1 + past * uy))
                .filter(|_| returned)
                .map(|(c, r)| r * grid.width + c);
            // The hit's cell by its index, which no crossed cell has when
            // there is none.
            let end_index = end_cell.filter(|_| hit).unwrap_or(usize::MAX);
            grid.walk_segment(o, end, |_, i| {
                if i != end_index {
                    miss(config, flags, log_odds, updated, i, t);
                }
            });
            let Some(i) = end_cell else { continue };
            // Inside what the beam hit, a body's depth past its surface: a
            // cell no beam crosses while the thing stands there, whatever
            // side it is seen from. The surface cell itself will not do: a
            // landmark's outline is crossed by the beams grazing it, and a
            // still disc seen at 4 m had three of its five returns on cells
            // "seen free" (every landmark of a temporary_blocking office
            // world became a person, seed 14592490038077130239).
            let deep = reach * cells_per_m + 0.5 + ARRIVAL_DEPTH_M * cells_per_m;
            let inside = grid
                .grid_cell((o.0 + deep * ux, o.1 + deep * uy))
                .map(|(c, r)| r * grid.width + c);
            let arrived = inside.is_some_and(|j| log_odds[j] <= 5.0 * config.miss);
            if hit {
                add(config, flags, log_odds, updated, i, config.hit, t);
                marked += 1;
                off_wall += usize::from(flags[i] & OFF_WALL != 0);
                sure_hits.push(i);
            }
            // Every return on a dynamic cell is tracked, marked or not: a
            // walker seen far off is known to walk when they come near.
            if flags[i] & DYNAMIC != 0 {
                let along = reach * cells_per_m;
                hits.push(Hit {
                    beam: k,
                    at: (
                        (o.0 + along * ux) * grid.resolution,
                        (o.1 + along * uy) * grid.resolution,
                    ),
                    range: reach,
                    spacing: spread * reach,
                    cell: i,
                    // Seen through by five beams more than ended there:
                    // not the inside of a thing that was there.
                    arrived,
                });
            }
        }
        let astray = off_wall as f64 > OFF_WALL_SHARE * marked.max(20) as f64;
        if !(shaky || astray) {
            for i in sure_hits {
                self.flags[i] |= SURE;
            }
        }
        let robot = (o.0 * grid.resolution, o.1 * grid.resolution);
        self.track(t, scan.ranges.len(), stride, robot);
    }

    /// Tracks the sweep's hits on dynamic cells (the robot at `robot`,
    /// grid frame, metres), flags their cells, and places the people's
    /// bodies.
    fn track(&mut self, t: f64, beams: usize, stride: usize, robot: (f64, f64)) {
        let seen = self.tracker.update(t, &self.hits, beams, stride);
        for s in seen {
            let tr = &self.tracker.tracks[s.track];
            if tr.person && s.hits.len() >= 3 && self.config.person_radius_m > 0.0 {
                self.place_person(tr.id, &s.hits, robot);
            }
            let tr = &self.tracker.tracks[s.track];
            let mut mark = FADES * u8::from(tr.moving);
            if tr.person {
                mark |= PERSON;
            }
            for &h in &s.hits {
                let i = self.hits[h].cell;
                self.flags[i] = (self.flags[i] & (DYNAMIC | OFF_WALL | CANDIDATE | SURE)) | mark;
                self.owner[i] = tr.id;
                if self.flags[i] & CANDIDATE == 0 && self.log_odds[i] > 0.0 {
                    self.flags[i] |= CANDIDATE;
                    self.candidates.push(i);
                }
            }
            if s.became_person {
                // What it marked before it turned out a person was a
                // person's too, and fades as theirs if they walk.
                for &i in &tr.cells {
                    if self.owner[i] == tr.id {
                        self.flags[i] |= mark | PERSON;
                    }
                }
            }
        }
    }

    /// Places the body of the person of track `id` from the sweep's hits
    /// `of` them: a disc of the person's radius beyond the nearest return,
    /// away from the robot.
    fn place_person(&mut self, id: u32, of: &[usize], robot: (f64, f64)) {
        let Some(near) = of
            .iter()
            .map(|&h| self.hits[h])
            .min_by(|a, b| a.range.total_cmp(&b.range))
        else {
            return;
        };
        let (dx, dy) = (near.at.0 - robot.0, near.at.1 - robot.1);
        let d = dx.hypot(dy);
        if !(d.is_finite() && d > 0.0) {
            return;
        }
        let r = self.config.person_radius_m;
        let centre = (near.at.0 + r * dx / d, near.at.1 + r * dy / d);
        let seen = of.iter().map(|&h| self.hits[h].cell).collect();
        self.discs.retain(|p| p.track != id);
        if self.discs.len() == DISCS_KEPT {
            self.discs.remove(0);
        }
        self.discs.push(PersonDisc {
            track: id,
            centre,
            seen,
        });
    }

    /// The dynamic cells of the people's bodies whose returns are still
    /// obstacles at time `t`; the others are let go.
    fn bodies(&mut self, t: f64) -> Vec<usize> {
        let occupied = self.config.occupied_log_odds;
        let mut keep = Vec::with_capacity(self.discs.len());
        for d in std::mem::take(&mut self.discs) {
            if d.seen
                .iter()
                .any(|&i| self.flags[i] & SURE != 0 && self.value(i, t) > occupied)
            {
                keep.push(d);
            }
        }
        self.discs = keep;
        let (w, h, res) = (self.grid.width, self.grid.height, self.grid.resolution);
        let r = self.config.person_radius_m;
        let n = (r / res).ceil() as i64;
        let mut out = Vec::new();
        for d in &self.discs {
            let (c0, r0) = (
                (d.centre.0 / res).floor() as i64,
                (d.centre.1 / res).floor() as i64,
            );
            // Only the square's cells on the grid: a radius of metres on
            // a grid of millimetres is walked over the grid, not beyond.
            let (wi, hi) = (w as i64, h as i64);
            for row in (r0.saturating_sub(n)).max(0)..=(r0.saturating_add(n)).min(hi - 1) {
                for c in (c0.saturating_sub(n)).max(0)..=(c0.saturating_add(n)).min(wi - 1) {
                    let (x, y) = ((c as f64 + 0.5) * res, (row as f64 + 0.5) * res);
                    let i = row as usize * w + c as usize;
                    if (x - d.centre.0).hypot(y - d.centre.1) <= r && self.flags[i] & DYNAMIC != 0 {
                        out.push(i);
                    }
                }
            }
        }
        out
    }

    /// Probability that the cell is occupied at time `t` (0.5: no
    /// evidence).
    pub fn p_occupied(&self, cell: Cell, t: f64) -> f64 {
        self.index(cell).map_or(0.5, |i| {
            let l = f64::from(self.value(i, t));
            1.0 - 1.0 / (1.0 + l.exp())
        })
    }

    /// An obstacle the grid map does not have, at time `t`.
    pub fn is_dynamic_obstacle(&self, cell: Cell, t: f64) -> bool {
        self.index(cell)
            .is_some_and(|i| self.is_dynamic(i) && self.value(i, t) > self.config.occupied_log_odds)
    }

    /// An obstacle the grid map does not have, of a thing seen moving, at
    /// time `t`.
    pub fn is_person(&self, cell: Cell, t: f64) -> bool {
        self.is_dynamic_obstacle(cell, t)
            && self
                .index(cell)
                .is_some_and(|i| self.flags[i] & PERSON != 0)
    }

    /// An obstacle the grid map has too.
    pub fn is_static_obstacle(&self, cell: Cell, t: f64) -> bool {
        self.index(cell).is_some_and(|i| {
            !self.is_dynamic(i) && self.value(i, t) > self.config.occupied_log_odds
        })
    }

    /// The obstacles at time `t` that the grid map does not have, for the
    /// planner's costmap and AutoMove's path check. Costs the number of
    /// cells that ever had dynamic evidence, not the map's size.
    pub fn dynamic_obstacles(&mut self, t: f64) -> Obstacles {
        let mut out = Obstacles::default();
        let mut k = 0;
        while k < self.candidates.len() {
            let i = self.candidates[k];
            let v = self.value(i, t);
            // What only an unsure or astray estimate saw is not for the
            // planner: seen from the wrong place, a wall is a wall across
            // the corridor, and a doorway beside it shut, and the robot,
            // lost by a few decimetres, would stay in the room for good.
            // The controller's own lidar check still keeps it off
            // whatever is really there.
            let sure = self.flags[i] & SURE != 0;
            if v > self.config.occupied_log_odds && sure {
                let cell = (i % self.grid.width, i / self.grid.width);
                if self.flags[i] & PERSON != 0 {
                    out.people.push(cell);
                } else {
                    out.still.push(cell);
                }
            }
            if v > 0.0 {
                k += 1;
            } else {
                // No evidence left: drop it until a new hit.
                self.flags[i] &= DYNAMIC | OFF_WALL;
                self.owner[i] = 0;
                self.candidates.swap_remove(k);
            }
        }
        // The people's bodies, beyond what the lidar sees of them.
        for i in self.bodies(t) {
            out.people.push((i % self.grid.width, i / self.grid.width));
        }
        out.still.sort_unstable_by_key(|&(c, r)| (r, c));
        out.people.sort_unstable_by_key(|&(c, r)| (r, c));
        out.people.dedup();
        out
    }

    /// The grid map with the dynamic obstacles of time `t` added, for the
    /// planner's costmap.
    pub fn overlay(&self, t: f64) -> GridMap {
        let mut g = self.grid.clone();
        for i in 0..self.log_odds.len() {
            if self.is_dynamic(i) && self.value(i, t) > self.config.occupied_log_odds {
                g.cells[i] = OCCUPIED;
            }
        }
        g
    }
}

/// Each cell's [`DYNAMIC`] and [`OFF_WALL`] flags: dynamic where the grid
/// map has it free and further than `margin` metres from its obstacles;
/// off a wall where, besides, it is within [`OFF_WALL_M`] more of them.
fn dynamic_cells(grid: &GridMap, margin: f64) -> Vec<u8> {
    let free = |v: i8| v == FREE || (0..=19).contains(&v);
    let margin = if margin.is_nan() {
        0.0
    } else {
        margin.max(0.0)
    };
    let walls: Vec<bool> = grid.cells.iter().map(|&v| v > 50).collect();
    let dist = interfaces::maps::distance::distance_transform(&walls, grid.width, grid.height);
    let (near, band) = (
        margin / grid.resolution,
        (margin + OFF_WALL_M) / grid.resolution,
    );
    grid.cells
        .iter()
        .zip(&dist)
        .map(|(&v, &d)| {
            let d = f64::from(d);
            if !free(v) || (margin > 0.0 && d <= near) {
                0
            } else if d <= band {
                DYNAMIC | OFF_WALL
            } else {
                DYNAMIC
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A 10 m × 6 m room of 5 cm cells with walls all round.
    fn room() -> GridMap {
        let mut g = GridMap::unknown(200, 120, 0.05, Pose2D::default());
        for r in 0..120 {
            for c in 0..200 {
                let edge = r == 0 || c == 0 || r == 119 || c == 199;
                g.set((c, r), if edge { OCCUPIED } else { FREE });
            }
        }
        g
    }

    /// A noise-free sweep of `world` from `pose`, 360 beams, 8 m range,
    /// with discs `(x, y, r)` standing in it.
    fn sweep(world: &GridMap, pose: Pose2D, discs: &[(f64, f64, f64)]) -> LaserScan {
        let n = 360;
        let inc = std::f64::consts::TAU / n as f64;
        let ranges = (0..n)
            .map(|k| {
                let a = pose.theta - std::f64::consts::PI + inc * k as f64;
                let wall = world
                    .raycast(pose.x, pose.y, a, 8.0, 50)
                    .unwrap_or(f64::INFINITY);
                let disc = discs
                    .iter()
                    .filter_map(|&(x, y, r)| {
                        // Ray-disc intersection.
                        let (dx, dy) = (pose.x - x, pose.y - y);
                        let (ux, uy) = (a.cos(), a.sin());
                        let b = dx * ux + dy * uy;
                        let c = dx * dx + dy * dy - r * r;
                        let disc = b * b - c;
                        (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|t| *t > 0.0)
                    })
                    .fold(f64::INFINITY, f64::min);
                wall.min(disc)
            })
            .collect();
        LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: inc,
            range_min: 0.05,
            range_max: 8.0,
            ranges,
        }
    }

    /// Every crossed cell through [`add`], as the Mapper did before
    /// [`miss`] took free space alone (with the cells' flags as they are:
    /// the tracking is not repeated).
    fn integrate_by_add(m: &mut Mapper, scan: &LaserScan, pose: Pose2D, t: f64) {
        let grid = m.grid.clone();
        let o = grid.to_grid(pose.x, pose.y);
        let heading = pose.theta - grid.origin.theta;
        let c = m.config;
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let returned = range.is_finite() && range < scan.range_max;
            let hit = returned && range <= c.obstacle_max_range_m;
            let reach = if returned { range } else { scan.range_max };
            let (uy, ux) = interfaces::geometry::sin_cos(heading + scan.bearing(k));
            let along = reach.min(c.raytrace_max_range_m) * (1.0 / grid.resolution);
            let end = (o.0 + along * ux, o.1 + along * uy);
            let past = reach * (1.0 / grid.resolution) + 0.5;
            let end_cell = grid.grid_cell((o.0 + past * ux, o.1 + past * uy));
            grid.walk_segment(o, end, |cell, i| {
                if !(hit && Some(cell) == end_cell) {
                    add(&c, &m.flags, &mut m.log_odds, &mut m.updated, i, c.miss, t);
                }
            });
            if let (true, Some((col, row))) = (hit, end_cell) {
                let i = row * grid.width + col;
                add(&c, &m.flags, &mut m.log_odds, &mut m.updated, i, c.hit, t);
            }
        }
    }

    #[test]
    fn free_space_taken_alone_leaves_the_map_as_adding_every_miss_does() {
        let world = room();
        let mut fast = Mapper::new(&world, MapperConfig::default()).expect("a grid");
        let mut slow = fast.clone();
        // People walking through, and standing, swept from a moving robot:
        // cells go up, decay, and are cleared again.
        for k in 0..120 {
            let t = k as f64 * 0.1;
            let pose = Pose2D::new(1.0 + 0.06 * k as f64, 3.0 + 0.4 * (t * 0.7).sin(), 0.3 * t);
            let walker = (8.0 - 0.05 * k as f64, 2.0 + 0.02 * k as f64, 0.25);
            let stander = (5.0, 4.5, 0.2);
            let discs = if k < 60 {
                vec![walker, stander]
            } else {
                vec![walker]
            };
            let scan = sweep(&world, pose, &discs);
            let flags = fast.flags.clone();
            fast.integrate(&scan, pose, t);
            slow.flags = flags;
            integrate_by_add(&mut slow, &scan, pose, t);
            slow.flags.clone_from(&fast.flags);
        }
        assert!(fast.log_odds.iter().any(|&l| l > 1.0));
        assert!(fast.log_odds.iter().any(|&l| l == -4.0));
        let bits = |m: &Mapper| -> Vec<(u32, u64)> {
            m.log_odds
                .iter()
                .zip(&m.updated)
                .map(|(l, u)| (l.to_bits(), u.to_bits()))
                .collect()
        };
        let (a, b) = (bits(&fast), bits(&slow));
        let diff: Vec<_> = (0..a.len())
            .filter(|&i| a[i] != b[i])
            .map(|i| {
                (
                    i,
                    fast.log_odds[i],
                    slow.log_odds[i],
                    fast.updated[i],
                    slow.updated[i],
                )
            })
            .take(5)
            .collect();
        assert!(diff.is_empty(), "{diff:?}");
    }

    #[test]
    fn a_config_built_in_code_out_of_range_is_refused_by_key_not_panicked_on() {
        let world = room();
        for (config, key) in [
            (
                MapperConfig {
                    clamp: -1.0,
                    ..MapperConfig::default()
                },
                "clamp",
            ),
            (
                MapperConfig {
                    hit: f32::NAN,
                    ..MapperConfig::default()
                },
                "hit",
            ),
            (
                MapperConfig {
                    miss: 0.4,
                    ..MapperConfig::default()
                },
                "miss",
            ),
            (
                MapperConfig {
                    dynamic_half_life_s: -2.0,
                    ..MapperConfig::default()
                },
                "dynamic_half_life_s",
            ),
        ] {
            match Mapper::new(&world, config) {
                Err(MapperError::Config(e)) => assert_eq!(e.key, key),
                other => panic!("{key}: {other:?}"),
            }
        }
    }

    #[test]
    fn scans_of_a_known_world_converge_to_its_occupancy() {
        let world = room();
        // The mapper starts from an empty (all-free) map, as when mapping.
        let mut blank = room();
        for v in blank.cells.iter_mut() {
            *v = FREE;
        }
        let mut m = Mapper::new(&blank, MapperConfig::default()).unwrap();
        // Sweeps from a loop round the room.
        for k in 0..12 {
            let a = f64::from(k) * std::f64::consts::TAU / 12.0;
            let pose = Pose2D::new(5.0 + 3.0 * a.cos(), 3.0 + 1.8 * a.sin(), 0.3 * f64::from(k));
            m.integrate(&sweep(&world, pose, &[]), pose, 0.0);
        }
        // Every wall cell seen is occupied; free cells seen are free.
        let (mut walls, mut right) = (0, 0);
        for r in 1..119 {
            for c in [0usize, 199] {
                walls += 1;
                if m.p_occupied((c, r), 0.0) > 0.6 {
                    right += 1;
                }
            }
        }
        assert!(right as f64 / walls as f64 > 0.95, "{right} of {walls}");
        for (c, r) in [(40, 40), (100, 60), (160, 80)] {
            assert!(m.p_occupied((c, r), 0.0) < 0.2, "({c}, {r})");
        }
    }

    #[test]
    fn a_person_who_stands_and_leaves_is_marked_then_cleared() {
        let world = room();
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let pose = Pose2D::new(2.0, 3.0, 0.0);
        let person = (5.0, 3.0, 0.25);
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[person]), pose, 0.1 * f64::from(k));
        }
        let cell = world.world_to_cell(4.76, 3.0).unwrap();
        assert!(m.is_dynamic_obstacle(cell, 1.0), "the person is marked");
        assert!(!m.is_static_obstacle(cell, 1.0));
        assert_eq!(m.overlay(1.0).get(cell), Some(OCCUPIED));
        let listed = m.dynamic_obstacles(1.0);
        assert!(listed.still.contains(&cell), "listed for the planner");
        assert!(listed.people.is_empty(), "never seen moving: {listed:?}");
        assert!(
            listed.still.iter().all(|&c| world.get(c) == Some(FREE)),
            "only cells free in the map"
        );
        // The person leaves; the robot keeps looking: cleared by the beams.
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[]), pose, 1.0 + 0.1 * f64::from(k));
        }
        assert!(!m.is_dynamic_obstacle(cell, 2.0), "seen free again");
        assert_eq!(
            m.dynamic_obstacles(2.0),
            Obstacles::default(),
            "and no longer listed"
        );
        // The walls are static (the west wall: the person stands between
        // the robot and the east one).
        assert!(m.is_static_obstacle((0, 60), 100.0));
    }

    #[test]
    fn small_still_things_driven_past_are_never_taken_for_people_who_came() {
        // Landmarks of 0.15–0.2 m radius, driven past at 0.85–4 m: the
        // beams grazing their outlines cross the cells of their surface,
        // and, through the estimate's wobble, some of their insides. Taken
        // for people who came there, they were given a person's room and
        // closed the corridor beside them (temporary_blocking office world
        // 14592490038077130239: the robot went back 35 m the way it had
        // come).
        let world = room();
        let passes = [
            // The landmark's y and radius; the robot's y and pace a tick.
            (3.45, 0.15, 2.6, 0.05),
            (4.5, 0.15, 1.0, 0.05),
            (3.0, 0.12, 1.5, 0.03),
            (5.0, 0.2, 1.0, 0.04),
            (3.3, 0.18, 2.0, 0.025),
        ];
        for (ly, r, y0, step) in passes {
            let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
            let landmark = (7.0, ly, r);
            for k in 0..(8.0 / step) as i32 {
                let t = 0.1 * f64::from(k);
                let truth = Pose2D::new(0.5 + step * f64::from(k), y0, 0.0);
                // An estimate as good as the localizer's: a centimetre and
                // a hundredth of a radian off, a different way each sweep;
                // and a centimetre of range noise.
                let wobble = (0.7 * f64::from(k)).sin();
                let pose = Pose2D::new(
                    truth.x + 0.01 * wobble,
                    truth.y - 0.01 * wobble,
                    0.01 * wobble,
                );
                let mut scan = sweep(&world, truth, &[landmark]);
                for (b, range) in scan.ranges.iter_mut().enumerate() {
                    let u =
                        ((b as f64 * 12.9898 + f64::from(k) * 78.233).sin() * 43758.5453).fract();
                    *range += 0.02 * (u - 0.5);
                }
                m.integrate(&scan, pose, t);
                let seen = m.dynamic_obstacles(t);
                assert!(
                    seen.people.is_empty(),
                    "{landmark:?} from y {y0}, at {t:.1} s: {seen:?}"
                );
            }
            assert!(
                !m.dynamic_obstacles(60.0).still.is_empty(),
                "{landmark:?} stays"
            );
        }
    }

    #[test]
    fn one_standing_where_the_beams_had_seen_free_is_a_person_who_came() {
        let world = room();
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let pose = Pose2D::new(1.0, 3.0, 0.0);
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[]), pose, 0.1 * f64::from(k));
        }
        // Stepped in between two sweeps, 5 m ahead.
        let person = (6.0, 3.0, 0.25);
        for k in 10..20 {
            m.integrate(&sweep(&world, pose, &[person]), pose, 0.1 * f64::from(k));
        }
        let seen = m.dynamic_obstacles(2.0);
        assert!(!seen.people.is_empty(), "a person: {seen:?}");
    }

    #[test]
    fn what_stands_still_stays_out_of_sight_until_it_is_seen_free() {
        let world = room();
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let pose = Pose2D::new(2.0, 3.0, 0.0);
        // A shut door, a cabinet: never seen moving.
        let still = (5.0, 3.0, 0.25);
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[still]), pose, 0.1 * f64::from(k));
        }
        let cell = world.world_to_cell(4.76, 3.0).unwrap();
        // Not looked at again for minutes: it is still there for the
        // planner (it faded within 4 s before, and every replan went
        // through it).
        assert!(m.is_dynamic_obstacle(cell, 600.0), "kept out of sight");
        assert!(m.dynamic_obstacles(600.0).still.contains(&cell));
        // Seen again, and free: cleared by the beams.
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[]), pose, 600.0 + 0.1 * f64::from(k));
        }
        assert!(!m.is_dynamic_obstacle(cell, 601.0));
    }

    #[test]
    fn what_an_unsure_estimate_alone_saw_fades_and_what_a_sure_one_saw_stays() {
        let world = room();
        let pose = Pose2D::new(2.0, 3.0, 0.0);
        let still = (5.0, 3.0, 0.25);
        let cell = world.world_to_cell(4.76, 3.0).unwrap();
        for (std, kept) in [
            ((0.02, 0.01), true),
            ((0.3, 0.01), false),
            ((0.02, 0.1), false),
        ] {
            let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
            for k in 0..10 {
                m.integrate_from(
                    &sweep(&world, pose, &[still]),
                    pose,
                    std,
                    0.1 * f64::from(k),
                );
            }
            assert!(m.is_dynamic_obstacle(cell, 1.0), "{std:?}: seen");
            assert_eq!(
                m.is_dynamic_obstacle(cell, 60.0),
                kept,
                "{std:?}: out of sight"
            );
        }
        // Seen for good first, then again from an unsure estimate: kept.
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        for k in 0..10 {
            let std = if k < 5 { (0.02, 0.01) } else { (0.3, 0.2) };
            m.integrate_from(
                &sweep(&world, pose, &[still]),
                pose,
                std,
                0.1 * f64::from(k),
            );
        }
        assert!(m.is_dynamic_obstacle(cell, 60.0));
    }

    #[test]
    fn a_sweep_that_does_not_fit_the_map_marks_nothing_for_good() {
        let world = room();
        let truth = Pose2D::new(2.0, 3.0, 0.0);
        // The estimate 0.3 m astray, and sure of itself: the room's west
        // and south walls land 0.3 m inside it, a person with them.
        let astray = Pose2D::new(2.3, 3.3, 0.0);
        let person = (5.0, 3.0, 0.25);
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        for k in 0..10 {
            m.integrate_from(
                &sweep(&world, truth, &[person]),
                astray,
                (0.02, 0.01),
                0.1 * f64::from(k),
            );
        }
        let ghost = world.world_to_cell(0.33, 3.3).unwrap();
        assert!(
            m.is_dynamic_obstacle(ghost, 1.0),
            "the wall seen from astray"
        );
        // Not for the planner, which would take the doorways beside it as
        // shut.
        let listed = m.dynamic_obstacles(1.0);
        assert!(!listed.still.contains(&ghost) && !listed.people.contains(&ghost));
        assert!(!m.is_dynamic_obstacle(ghost, 60.0), "gone out of sight");
        let seen = world.world_to_cell(5.06, 3.3).unwrap();
        assert!(!m.is_dynamic_obstacle(seen, 60.0));
    }

    #[test]
    fn a_walker_gone_out_of_sight_fades_and_is_listed_as_a_person() {
        let world = room();
        // A slow walker: one walking at a pace crosses cells seen free
        // (at the lower clamp) too fast for hits to mark them at all.
        let slow = MapperConfig {
            mover_speed_mps: 0.1,
            ..MapperConfig::default()
        };
        let mut m = Mapper::new(&world, slow).unwrap();
        let pose = Pose2D::new(2.0, 1.0, 0.0);
        // Walking north at 0.2 m/s, 3 m east of the robot.
        let at = |t: f64| (5.0, 1.5 + 0.2 * t, 0.25);
        for k in 0..20 {
            let t = 0.1 * f64::from(k);
            m.integrate(&sweep(&world, pose, &[at(t)]), pose, t);
        }
        let seen = m.dynamic_obstacles(1.9);
        assert!(
            seen.still.is_empty(),
            "a walker is no still thing: {seen:?}"
        );
        assert!(!seen.people.is_empty(), "a walker is a person");
        // Gone out of sight (no more sweeps of that side): faded in 4 s.
        let cell = seen.people[0];
        assert!(m.is_person(cell, 1.95));
        assert!(!m.is_dynamic_obstacle(cell, 1.9 + 4.01), "faded");
        assert_eq!(m.dynamic_obstacles(1.9 + 4.01), Obstacles::default());
    }

    #[test]
    fn a_walker_who_stops_stays_until_seen_free_and_keeps_a_persons_room() {
        let world = room();
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let pose = Pose2D::new(2.0, 1.0, 0.0);
        // Walks north at 0.8 m/s for 1.5 s, then stands.
        let at = |t: f64| (5.0, 1.5 + 0.8 * t.min(1.5), 0.25);
        for k in 0..40 {
            let t = 0.1 * f64::from(k);
            m.integrate(&sweep(&world, pose, &[at(t)]), pose, t);
        }
        let stand = at(4.0);
        let cell = world.world_to_cell(stand.0 - 0.24, stand.1).unwrap();
        assert!(m.is_person(cell, 3.9));
        // Standing when last seen: it does not fade.
        assert!(m.is_person(cell, 100.0), "kept, with a person's room");
    }

    #[test]
    fn returns_beyond_the_marking_range_mark_nothing_and_beams_clear_only_to_the_clearing_range() {
        let world = room();
        let config = MapperConfig {
            obstacle_max_range_m: 2.0,
            raytrace_max_range_m: 3.0,
            ..MapperConfig::default()
        };
        let mut m = Mapper::new(&world, config).unwrap();
        let pose = Pose2D::new(1.0, 3.0, 0.0);
        // A thing 4 m away: beyond the marking range.
        for k in 0..10 {
            m.integrate(
                &sweep(&world, pose, &[(5.25, 3.0, 0.25)]),
                pose,
                0.1 * f64::from(k),
            );
        }
        let far = world.world_to_cell(5.02, 3.0).unwrap();
        assert_eq!(m.p_occupied(far, 1.0), 0.5, "neither marked nor cleared");
        let cleared = world.world_to_cell(3.5, 3.0).unwrap();
        assert!(m.p_occupied(cleared, 1.0) < 0.5, "cleared within 3 m");
        let beyond = world.world_to_cell(4.5, 3.0).unwrap();
        assert_eq!(m.p_occupied(beyond, 1.0), 0.5, "not cleared past 3 m");
        // The clearing range may not fall short of the marking range.
        let bad = MapperConfig {
            raytrace_max_range_m: 1.0,
            ..config
        };
        match Mapper::new(&world, bad) {
            Err(MapperError::Config(e)) => assert_eq!(e.key, "raytrace_max_range_m"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_sweep_of_a_million_beams_is_read_decimated_and_negative_ranges_add_nothing() {
        let world = room();
        let pose = Pose2D::new(5.0, 3.0, 0.0);
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let mut huge = sweep(&world, pose, &[]);
        let n = 1_000_000;
        huge.angle_increment = std::f64::consts::TAU / n as f64;
        huge.ranges = vec![2.0; n];
        let t = std::time::Instant::now();
        m.integrate(&huge, pose, 0.0);
        // 1.7 s on a worker thread before sweeps were decimated.
        assert!(
            t.elapsed() < Duration::from_millis(300),
            "{:?}",
            t.elapsed()
        );
        // The ring of hits at 2 m is there all round.
        let cell = world.world_to_cell(5.0, 5.02).unwrap();
        assert!(m.p_occupied(cell, 0.0) > 0.6);
        // Negative ranges (with a negative minimum): the sweep is not
        // well formed and adds nothing.
        let mut n = Mapper::new(&world, MapperConfig::default()).unwrap();
        let before = n.overlay(0.0);
        let mut neg = sweep(&world, pose, &[]);
        neg.range_min = -10.0;
        neg.ranges.iter_mut().for_each(|r| *r = -1.0);
        n.integrate(&neg, pose, 0.0);
        assert_eq!(n.overlay(0.0), before);
        assert_eq!(
            n.p_occupied(world.world_to_cell(4.0, 3.0).unwrap(), 0.0),
            0.5
        );
    }

    #[test]
    fn hostile_scans_and_poses_change_nothing_and_never_panic() {
        let world = room();
        let mut m = Mapper::new(&world, MapperConfig::default()).unwrap();
        let mut s = sweep(&world, Pose2D::new(2.0, 3.0, 0.0), &[]);
        s.ranges.iter_mut().for_each(|r| *r = f64::NAN);
        m.integrate(&s, Pose2D::new(2.0, 3.0, 0.0), 0.0);
        let before = m.overlay(0.0);
        m.integrate(
            &sweep(&world, Pose2D::new(2.0, 3.0, 0.0), &[]),
            Pose2D::new(f64::NAN, 3.0, 0.0),
            0.0,
        );
        m.integrate(
            &sweep(&world, Pose2D::new(2.0, 3.0, 0.0), &[]),
            Pose2D::new(500.0, -300.0, 0.0),
            f64::INFINITY,
        );
        assert_eq!(m.overlay(0.0), before);
        assert_eq!(m.p_occupied((1000, 1000), 0.0), 0.5);
    }
}
