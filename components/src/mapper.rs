//! Mapper, the primitive module that builds the probability map of Fig. 2d
//! during AutoMove, from the lidar and the estimated pose.
//!
//! - **Log-odds occupancy with ray tracing**: each beam lowers the log-odds
//!   of the cells it crosses (free space) and raises the one it ends in
//!   (a hit), as in *Probabilistic Robotics* §9.2; values are clamped so
//!   that the map can change its mind.
//! - **Static and dynamic**: a cell the grid map has as free but that the
//!   lidar sees occupied is a *dynamic* obstacle (a person, a moved
//!   object); one the grid map also has occupied is *static*.
//! - **Decay**: dynamic evidence fades with a half-life
//!   ([`MapperConfig::dynamic_half_life_s`], 2 s by default), so a person
//!   who walks away stops blocking the planner within a few half-lives even
//!   where the lidar no longer sees the cell. From a log-odds of at most
//!   [`MapperConfig::clamp`] it falls below the obstacle threshold after
//!   `half_life · log2(clamp / occupied_log_odds)` seconds: 4 s with the
//!   defaults.
//!
//! For the planner, [`Mapper::overlay`] gives the grid map with the
//! dynamic obstacles of now added.

use crate::config::{above_zero, within, Invalid};
use interfaces::geometry::Pose2D;
use interfaces::maps::{Cell, GridError, GridMap, FREE, OCCUPIED};
use interfaces::messages::LaserScan;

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
    /// Half-life of the evidence for a dynamic obstacle, seconds.
    pub dynamic_half_life_s: f64,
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
        above_zero("dynamic_half_life_s", self.dynamic_half_life_s, 1e6)
    }
}

/// The log-odds of cell `i` at time `t`, decayed if it is dynamic.
fn value(
    config: &MapperConfig,
    dynamic: &[bool],
    log_odds: &[f32],
    updated: &[f64],
    i: usize,
    t: f64,
) -> f32 {
    let l = log_odds[i];
    // Most cells a beam crosses are free (l ≤ 0): they are read once.
    if l > 0.0 && dynamic[i] && config.dynamic_half_life_s > 0.0 {
        let age = (t - updated[i]).max(0.0);
        l * (0.5f64).powf(age / config.dynamic_half_life_s) as f32
    } else {
        l
    }
}

/// Adds `delta` to cell `i`'s log-odds at time `t`, within the clamp.
fn add(
    config: &MapperConfig,
    dynamic: &[bool],
    log_odds: &mut [f32],
    updated: &mut [f64],
    i: usize,
    delta: f32,
    t: f64,
) {
    let now = value(config, dynamic, log_odds, updated, i, t);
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
    dynamic: &[bool],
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
        add(config, dynamic, log_odds, updated, i, config.miss, t);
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

/// The Mapper: log-odds over the grid map's cells.
#[derive(Debug, Clone)]
pub struct Mapper {
    config: MapperConfig,
    grid: GridMap,
    log_odds: Vec<f32>,
    /// When each cell was last updated, seconds.
    updated: Vec<f64>,
    /// The grid map has the cell free: evidence there is dynamic.
    dynamic: Vec<bool>,
    /// Dynamic cells that have had a hit and may still be obstacles, so
    /// that listing them does not scan the whole map.
    candidates: Vec<usize>,
    is_candidate: Vec<bool>,
}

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
        Ok(Self {
            config,
            dynamic: dynamic_cells(grid, config.static_margin_m),
            grid: grid.clone(),
            log_odds: vec![0.0; n],
            updated: vec![0.0; n],
            candidates: Vec::new(),
            is_candidate: vec![false; n],
        })
    }

    /// Its settings.
    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    fn index(&self, (c, r): Cell) -> Option<usize> {
        (c < self.grid.width && r < self.grid.height).then(|| r * self.grid.width + c)
    }

    /// The log-odds of cell `i` at time `t`, decayed if it is dynamic.
    fn value(&self, i: usize, t: f64) -> f32 {
        value(
            &self.config,
            &self.dynamic,
            &self.log_odds,
            &self.updated,
            i,
            t,
        )
    }

    /// Forgets every observation: the probability map is the grid map's
    /// again (Nav2's `ClearEntireCostmap`), and what is really there is
    /// seen afresh.
    pub fn clear(&mut self) {
        self.log_odds.iter_mut().for_each(|l| *l = 0.0);
        self.updated.iter_mut().for_each(|u| *u = 0.0);
        for &i in &self.candidates {
            self.is_candidate[i] = false;
        }
        self.candidates.clear();
    }

    /// Adds a sweep taken at time `t` (seconds) from the robot at `pose`
    /// (map frame). Beams that returned nothing clear space to the range
    /// limit; dropouts (NaN) and ranges below the minimum add nothing. A
    /// sweep that is not [well formed](crate::sweep::well_formed) adds
    /// nothing, and one of more than [`crate::sweep::MAX_BEAMS`] beams is
    /// read decimated.
    pub fn integrate(&mut self, scan: &LaserScan, pose: Pose2D, t: f64) {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite() && t.is_finite()) {
            return;
        }
        if !crate::sweep::well_formed(scan) {
            return;
        }
        let grid = &self.grid;
        let (log_odds, updated) = (&mut self.log_odds, &mut self.updated);
        let (config, dynamic) = (&self.config, &self.dynamic);
        // In grid units: the pose once per sweep, and each beam's end.
        let o = grid.to_grid(pose.x, pose.y);
        let heading = pose.theta - grid.origin.theta;
        let cells_per_m = 1.0 / grid.resolution;
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let hit = range.is_finite() && range < scan.range_max;
            let reach = if hit { range } else { scan.range_max };
            let (uy, ux) = interfaces::geometry::sin_cos(heading + scan.bearing(k));
            let along = reach * cells_per_m;
            let end = (o.0 + along * ux, o.1 + along * uy);
            // A return is where the surface begins: the cell it hit lies
            // just beyond, so look half a cell further along the beam.
            let past = along + 0.5;
            let end_cell = grid.grid_cell((o.0 + past * ux, o.1 + past * uy));
            // The hit's cell by its index, which no crossed cell has when
            // there is none.
            let end_index = match end_cell {
                Some((c, r)) if hit => r * grid.width + c,
                _ => usize::MAX,
            };
            grid.walk_segment(o, end, |_, i| {
                if i != end_index {
                    miss(config, dynamic, log_odds, updated, i, t);
                }
            });
            if hit {
                if let Some((c, r)) = end_cell {
                    let i = r * grid.width + c;
                    add(config, dynamic, log_odds, updated, i, config.hit, t);
                    if dynamic[i] && !self.is_candidate[i] {
                        self.is_candidate[i] = true;
                        self.candidates.push(i);
                    }
                }
            }
        }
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
            .is_some_and(|i| self.dynamic[i] && self.value(i, t) > self.config.occupied_log_odds)
    }

    /// An obstacle the grid map has too.
    pub fn is_static_obstacle(&self, cell: Cell, t: f64) -> bool {
        self.index(cell)
            .is_some_and(|i| !self.dynamic[i] && self.value(i, t) > self.config.occupied_log_odds)
    }

    /// The obstacles at time `t` that the grid map does not have, for the
    /// planner's costmap and AutoMove's path check. Costs the number of
    /// cells that ever had dynamic evidence, not the map's size.
    pub fn dynamic_obstacles(&mut self, t: f64) -> Vec<Cell> {
        let mut out = Vec::new();
        let mut k = 0;
        while k < self.candidates.len() {
            let i = self.candidates[k];
            let v = self.value(i, t);
            if v > self.config.occupied_log_odds {
                out.push((i % self.grid.width, i / self.grid.width));
            }
            if v > 0.0 {
                k += 1;
            } else {
                // No evidence left: drop it until a new hit.
                self.is_candidate[i] = false;
                self.candidates.swap_remove(k);
            }
        }
        out.sort_unstable_by_key(|&(c, r)| (r, c));
        out
    }

    /// The grid map with the dynamic obstacles of time `t` added, for the
    /// planner's costmap.
    pub fn overlay(&self, t: f64) -> GridMap {
        let mut g = self.grid.clone();
        for i in 0..self.log_odds.len() {
            if self.dynamic[i] && self.value(i, t) > self.config.occupied_log_odds {
                g.cells[i] = OCCUPIED;
            }
        }
        g
    }
}

/// The cells where evidence is dynamic: free in the grid map, and further
/// than `margin` metres from its obstacles.
fn dynamic_cells(grid: &GridMap, margin: f64) -> Vec<bool> {
    let free: Vec<bool> = grid
        .cells
        .iter()
        .map(|&v| v == FREE || (0..=19).contains(&v))
        .collect();
    if margin.is_nan() || margin <= 0.0 {
        return free;
    }
    let walls: Vec<bool> = grid.cells.iter().map(|&v| v > 50).collect();
    let dist = interfaces::maps::distance::distance_transform(&walls, grid.width, grid.height);
    let cells = margin / grid.resolution;
    free.iter()
        .zip(&dist)
        .map(|(&f, &d)| f && f64::from(d) > cells)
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
    /// [`miss`] took free space alone.
    fn integrate_by_add(m: &mut Mapper, scan: &LaserScan, pose: Pose2D, t: f64) {
        let grid = m.grid.clone();
        let o = grid.to_grid(pose.x, pose.y);
        let heading = pose.theta - grid.origin.theta;
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let hit = range.is_finite() && range < scan.range_max;
            let reach = if hit { range } else { scan.range_max };
            let (uy, ux) = interfaces::geometry::sin_cos(heading + scan.bearing(k));
            let along = reach * (1.0 / grid.resolution);
            let end = (o.0 + along * ux, o.1 + along * uy);
            let past = along + 0.5;
            let end_cell = grid.grid_cell((o.0 + past * ux, o.1 + past * uy));
            let c = m.config;
            grid.walk_segment(o, end, |cell, i| {
                if !(hit && Some(cell) == end_cell) {
                    add(
                        &c,
                        &m.dynamic,
                        &mut m.log_odds,
                        &mut m.updated,
                        i,
                        c.miss,
                        t,
                    );
                }
            });
            if let (true, Some((col, row))) = (hit, end_cell) {
                let i = row * grid.width + col;
                add(&c, &m.dynamic, &mut m.log_odds, &mut m.updated, i, c.hit, t);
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
            fast.integrate(&scan, pose, t);
            integrate_by_add(&mut slow, &scan, pose, t);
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
        assert!(listed.contains(&cell), "listed for the planner");
        assert!(
            listed.iter().all(|&c| world.get(c) == Some(FREE)),
            "only cells free in the map"
        );
        // The person leaves; the robot keeps looking: cleared by the beams.
        for k in 0..10 {
            m.integrate(&sweep(&world, pose, &[]), pose, 1.0 + 0.1 * f64::from(k));
        }
        assert!(!m.is_dynamic_obstacle(cell, 2.0), "seen free again");
        assert!(m.dynamic_obstacles(2.0).is_empty(), "and no longer listed");
        // Not looked at again: the evidence fades within the documented 4 s.
        let mut n = Mapper::new(&world, MapperConfig::default()).unwrap();
        for k in 0..10 {
            n.integrate(&sweep(&world, pose, &[person]), pose, 0.1 * f64::from(k));
        }
        assert!(n.is_dynamic_obstacle(cell, 1.0));
        assert!(!n.is_dynamic_obstacle(cell, 1.0 + 4.01), "faded");
        assert!(
            n.dynamic_obstacles(1.0 + 4.01).is_empty(),
            "faded from the list"
        );
        // The walls are static and do not fade (the west wall: the person
        // stands between the robot and the east one).
        let wall = (0, 60);
        assert!(n.is_static_obstacle(wall, 100.0));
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
