//! PathPlanner, the primitive module that AutoMove plans with: a global
//! planner on a grid costmap, like Nav2's Smac 2D or NavFn.
//!
//! - [`costmap`]: the grid map plus the probability map's obstacles,
//!   inflated as Nav2's inflation layer does.
//! - [`search`]: A* (8-connected, octile heuristic) and Dijkstra, chosen in
//!   config (`kind = "astar"` or `"dijkstra"`), with the same integer costs.
//! - Smoothing by shortcuts that never enter a cell costlier than the
//!   stretch of plan they replace, so never an inflated cell the plan
//!   avoided.
//! - A goal tolerance, as NavFn's and Smac's: a goal the robot cannot
//!   stand on (a person beside it, a chair on it) is planned to the
//!   nearest cell within [`PlannerConfig::goal_tolerance_m`] where it can.
//! - A plan that cannot be made says why ([`NoPath`]): the start or the
//!   goal is in an obstacle, is off the map, or the goal is cut off. That is
//!   the event for t11, and for t13 after a replan.

pub mod costmap;
pub mod search;

use std::path::Path as FsPath;
use std::time::Instant;

use interfaces::geometry::Pose2D;
use interfaces::maps::Cell;
use interfaces::messages::Path;
use serde::Deserialize;

use crate::config::{count, within, Invalid};

pub use costmap::{Costmap, Inflation, INSCRIBED, LETHAL, MAX_TRAVERSABLE, UNKNOWN_COST};
pub use interfaces::tree::NoPath;
use search::Search;

/// Which search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// A* with the octile heuristic.
    Astar,
    /// Dijkstra (no heuristic): the same paths, more cells expanded.
    Dijkstra,
}

/// The `[mobile.path_planner]` section of a config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// The search.
    pub kind: PlannerKind,
    /// The robot's footprint, a disc of this radius, metres: only cells
    /// where it would touch an obstacle are out of bounds (Nav2's
    /// inscribed radius); the rest of the inflation is cost.
    pub robot_radius: f64,
    /// Added to `robot_radius` where the plan is bounded (Nav2's
    /// `footprint_padding`), metres: the controller keeps a contact margin
    /// of its own and tracks the path only to within the pose error, so a
    /// plan with no room to spare is one it cannot drive. With none, the
    /// planner led the robot into a 0.55 m gap between a person and a
    /// wall, where it found no safe command, instead of the 0.65 m one
    /// beside it (permanent_blocking office world 16336804377378364962).
    pub footprint_padding_m: f64,
    /// How far obstacle cost spreads, metres.
    pub inflation_radius: f64,
    /// How fast it falls off, 1/m.
    pub cost_scaling_factor: f64,
    /// How much a cell's cost adds to crossing it (Nav2's cost penalty):
    /// a move into a cell of cost 252 costs `1 + cost_weight` times its
    /// length.
    pub cost_weight: f64,
    /// Whether unknown cells are obstacles.
    pub unknown_is_obstacle: bool,
    /// Smooth the path by shortcuts.
    pub smooth: bool,
    /// Wall-clock time a plan may take before it is abandoned as timed
    /// out, ms.
    pub deadline_ms: u64,
    /// People (what the Mapper has seen moving) are inflated this much
    /// more than the map's obstacles: they move, the lidar sees only their
    /// near side, and the planner should not thread the robot past them at
    /// the last centimetre, metres.
    pub dynamic_margin_m: f64,
    /// A goal the robot cannot stand on is planned to the nearest cell it
    /// can stand on within this, metres (NavFn's `tolerance`); below the
    /// goal checker's tolerance, so that the end of such a path counts as
    /// the goal.
    pub goal_tolerance_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            kind: PlannerKind::Astar,
            robot_radius: 0.25,
            footprint_padding_m: 0.0,
            inflation_radius: 0.55,
            cost_scaling_factor: 10.0,
            cost_weight: 2.0,
            unknown_is_obstacle: true,
            smooth: true,
            deadline_ms: 2000,
            dynamic_margin_m: 0.0,
            goal_tolerance_m: 0.2,
        }
    }
}

/// A config that cannot be used, naming the file, the line and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    /// The file.
    pub path: String,
    /// What was wrong, with line and key.
    pub message: String,
}

impl PlannerConfig {
    /// Parses a `[mobile.path_planner]` table given as TOML text (the
    /// section's own keys), read from `path` for errors.
    pub fn from_toml(text: &str, path: &FsPath) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError {
            path: path.display().to_string(),
            message,
        };
        let c: PlannerConfig = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        c.check().map_err(|e| err(e.to_string()))?;
        Ok(c)
    }

    /// Checks the values: each within its range, so that no setting can
    /// make a costmap, a plan or its deadline unbounded.
    pub fn check(&self) -> Result<(), Invalid> {
        within("robot_radius", self.robot_radius, 0.0, 10.0)?;
        within("footprint_padding_m", self.footprint_padding_m, 0.0, 1.0)?;
        within("inflation_radius", self.inflation_radius, 0.0, 50.0)?;
        within("cost_scaling_factor", self.cost_scaling_factor, 0.0, 1000.0)?;
        within("cost_weight", self.cost_weight, 0.0, 1000.0)?;
        within("dynamic_margin_m", self.dynamic_margin_m, 0.0, 10.0)?;
        within("goal_tolerance_m", self.goal_tolerance_m, 0.0, 10.0)?;
        count("deadline_ms", self.deadline_ms, 1, 600_000)
    }

    /// The costmap settings for dynamic obstacles: the robot's radius and
    /// the inflation grown by [`PlannerConfig::dynamic_margin_m`].
    pub fn dynamic_inflation(&self) -> Inflation {
        let (m, base) = (self.dynamic_margin_m, self.inflation());
        Inflation {
            robot_radius: base.robot_radius + m,
            inflation_radius: base.inflation_radius + m,
            ..base
        }
    }

    /// The costmap settings: lethal within the padded footprint.
    pub fn inflation(&self) -> Inflation {
        Inflation {
            robot_radius: self.robot_radius + self.footprint_padding_m,
            inflation_radius: self.inflation_radius,
            cost_scaling_factor: self.cost_scaling_factor,
            unknown_is_obstacle: self.unknown_is_obstacle,
            ..Inflation::default()
        }
    }
}

/// A plan: the path, its cost in search units, and what it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Waypoints in the map frame, from start to goal; the last has the
    /// goal's heading.
    pub path: Path,
    /// The search's integer cost of the unsmoothed path.
    pub cost: u64,
    /// The cells of the unsmoothed path.
    pub cells: Vec<Cell>,
    /// Cells the search expanded.
    pub expanded: usize,
}

/// The traversable cell nearest `from` within `reach` cells, if any. The
/// square searched is cut to the map, so its cost is bounded by the map's
/// size whatever the reach (a robot radius of kilometres, a map of
/// millimetre cells).
fn nearest_traversable(map: &Costmap, from: Cell, reach: usize) -> Option<Cell> {
    let (c0, r0) = (from.0 as i64, from.1 as i64);
    let reach = reach.min(map.width.max(map.height)) as i64;
    let (w, h) = (map.width as i64, map.height as i64);
    let mut best: Option<(i64, Cell)> = None;
    for r in (r0 - reach).max(0)..=(r0 + reach).min(h - 1) {
        for c in (c0 - reach).max(0)..=(c0 + reach).min(w - 1) {
            let (dc, dr) = (c - c0, r - r0);
            let d2 = dc * dc + dr * dr;
            if d2 > reach * reach || best.is_some_and(|(b, _)| b <= d2) {
                continue;
            }
            let cell = (c as usize, r as usize);
            if map.traversable(cell) {
                best = Some((d2, cell));
            }
        }
    }
    best.map(|(_, c)| c)
}

/// The furthest a start too close to an obstacle is escaped from, cells.
const ESCAPE_MAX_CELLS: usize = 40;

/// The cell a path from `from` (a robot too close to an obstacle) starts
/// at: the nearest traversable cell within `reach` that the robot gets to
/// by moving away from what is near it. Each point of the straight way
/// there is at least as far from the nearest obstacle cell as `from` is,
/// less a cell. The nearest free cell alone may lie across a gap the robot
/// has edged into, between a person and a pillar, which the planner would
/// never plan through: the path would start beyond it, AutoMove would
/// find no safe command in the gap, and the replan that follows would
/// give the same path again, for ever.
fn escape_start(map: &Costmap, from: Cell, reach: usize) -> Option<Cell> {
    // Bounded, so that a margin of metres on a grid of centimetres costs
    // milliseconds, not minutes: a start further from free floor than
    // this is taken as occupied.
    let reach = reach.min(ESCAPE_MAX_CELLS).min(map.width.max(map.height)) as i64;
    let (c0, r0) = (from.0 as i64, from.1 as i64);
    let lethal = |c: i64, r: i64| {
        c < 0
            || r < 0
            || map
                .get((c as usize, r as usize))
                .is_none_or(|v| v == LETHAL)
    };
    // The squared distance, in cells, from (c, r) to the nearest obstacle
    // cell within `reach` of it (beyond that, as good as none).
    let far = (reach + 1) * (reach + 1);
    let clearance = |c: i64, r: i64| {
        let mut best = far;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let d2 = dc * dc + dr * dr;
                if d2 < best && lethal(c + dc, r + dr) {
                    best = d2;
                }
            }
        }
        best
    };
    let here = (clearance(c0, r0) as f64).sqrt();
    let floor = (here - 1.0).max(0.0);
    let floor2 = floor * floor;
    let mut candidates = Vec::new();
    for r in (r0 - reach).max(0)..=(r0 + reach).min(map.height as i64 - 1) {
        for c in (c0 - reach).max(0)..=(c0 + reach).min(map.width as i64 - 1) {
            let d2 = (c - c0) * (c - c0) + (r - r0) * (r - r0);
            if d2 <= reach * reach && map.traversable((c as usize, r as usize)) {
                candidates.push((d2, c, r));
            }
        }
    }
    candidates.sort_unstable();
    let mut memo = std::collections::HashMap::new();
    candidates.into_iter().find_map(|(_, c, r)| {
        let steps = (c - c0).abs().max((r - r0).abs()).max(1);
        let away = (1..=steps).all(|k| {
            let f = k as f64 / steps as f64;
            let at = (
                (c0 as f64 + f * (c - c0) as f64).round() as i64,
                (r0 as f64 + f * (r - r0) as f64).round() as i64,
            );
            let d2 = *memo.entry(at).or_insert_with(|| clearance(at.0, at.1));
            d2 as f64 >= floor2
        });
        away.then_some((c as usize, r as usize))
    })
}

/// The planner: a search with its reusable state.
#[derive(Debug)]
pub struct PathPlanner {
    config: PlannerConfig,
    search: Search,
}

/// A clone has the settings and fresh scratch: a search's buffers are
/// sized by the map at its next `prepare`, not copied.
impl Clone for PathPlanner {
    fn clone(&self) -> Self {
        Self {
            config: self.config.clone(),
            search: Search::default(),
        }
    }
}

impl PathPlanner {
    /// A planner with these settings, checked by [`PlannerConfig::check`]:
    /// one out of its range (built in code: a config file's is checked as
    /// it is read) is refused, naming the key.
    pub fn new(config: PlannerConfig) -> Result<Self, Invalid> {
        config.check()?;
        Ok(Self {
            config,
            search: Search::default(),
        })
    }

    /// Its settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Readies the search's arrays for plans on `map`, ahead of the first
    /// plan (which would otherwise allocate them inside its deadline).
    pub fn prepare(&mut self, map: &Costmap) {
        self.search.prepare(map);
    }

    /// The cheapest path from `start` to `goal` on `map`, or why there is
    /// none.
    pub fn plan(&mut self, map: &Costmap, start: Pose2D, goal: Pose2D) -> Result<Plan, NoPath> {
        self.plan_until(map, start, goal, None)
    }

    /// [`PathPlanner::plan`], given up as [`NoPath::TimedOut`] once
    /// `deadline` (wall time) passes.
    pub fn plan_until(
        &mut self,
        map: &Costmap,
        start: Pose2D,
        goal: Pose2D,
        deadline: Option<Instant>,
    ) -> Result<Plan, NoPath> {
        let s = map
            .world_to_cell(start.x, start.y)
            .ok_or(NoPath::StartOffMap)?;
        let g = map
            .world_to_cell(goal.x, goal.y)
            .ok_or(NoPath::GoalOffMap)?;
        let cost = |c| map.get(c).unwrap_or(LETHAL);
        // A robot a little too close to an obstacle (a person stepped up to
        // it) may still drive away: start from the nearest cell it may be in,
        // within its radius. In an obstacle or in unknown space, it may not.
        let s = if map.traversable(s) {
            s
        } else if cost(s) == INSCRIBED {
            // As far as a person's inscribed cost reaches (they are
            // inflated by the dynamic margin more than walls), and a cell
            // for the grid's steps. Saturating: a huge radius is cut to
            // the map below.
            let radius = self.config.dynamic_inflation().robot_radius;
            let reach = (radius / map.resolution).ceil() as usize + 1;
            escape_start(map, s, reach).ok_or(NoPath::StartOccupied(cost(s)))?
        } else {
            return Err(NoPath::StartOccupied(cost(s)));
        };
        // A goal the robot cannot stand on: the nearest cell within the
        // tolerance where it can (its heading kept).
        let exact = map.traversable(g);
        let g = if exact {
            g
        } else {
            // Cell centres within the tolerance less half a cell's
            // diagonal: the goal lies anywhere in its cell, and the path's
            // end must be within the tolerance of the goal itself, or a
            // goal checker as strict stops the robot short of it for good.
            let slack =
                self.config.goal_tolerance_m - 0.5 * std::f64::consts::SQRT_2 * map.resolution;
            let reach = (slack.max(0.0) / map.resolution).floor() as usize;
            match nearest_traversable(map, g, reach) {
                Some(near) if reach > 0 => near,
                _ => return Err(NoPath::GoalOccupied(cost(g))),
            }
        };
        // The config allows at most 1000; a planner built in code with more
        // must not overflow a move's cost.
        let weight = (self.config.cost_weight.clamp(0.0, 1000.0) * 1000.0).round() as u32;
        let astar = self.config.kind == PlannerKind::Astar;
        let (path, total) = self
            .search
            .run_until(map, map.index(s), map.index(g), weight, astar, deadline)
            .map_err(|_| NoPath::TimedOut)?
            .ok_or(NoPath::Disconnected)?;
        let cells: Vec<Cell> = path.iter().map(|&i| map.cell(i)).collect();
        let kept = if self.config.smooth {
            shortcut(map, &cells)
        } else {
            cells.clone()
        };
        let mut poses: Vec<Pose2D> = kept
            .iter()
            .map(|&c| {
                let (x, y) = map.cell_to_world(c);
                Pose2D::new(x, y, 0.0)
            })
            .collect();
        // Exact ends, and headings along the path.
        if let Some(first) = poses.first_mut() {
            *first = start;
        }
        if let Some(last) = poses.last_mut() {
            *last = if exact {
                goal
            } else {
                Pose2D::new(last.x, last.y, goal.theta)
            };
        }
        for k in 1..poses.len().saturating_sub(1) {
            let (a, b) = (poses[k], poses[k + 1]);
            poses[k].theta = (b.y - a.y).atan2(b.x - a.x);
        }
        Ok(Plan {
            path: Path { poses },
            cost: total,
            cells,
            expanded: self.search.expanded,
        })
    }
}

impl PathPlanner {
    /// The cheapest path from `start` to `goal` on `base` with the
    /// Mapper's obstacles stamped on it: `still` (never seen moving) as
    /// walls, `people` with [`PlannerConfig::dynamic_margin_m`] more room;
    /// or why there is none. A goal they cover is planned to within the
    /// goal tolerance, and no nearer: the controller checks the path
    /// against the same obstacles, and a plan through a person at the goal
    /// would be found blocked at once.
    pub fn plan_among(
        &mut self,
        base: &Costmap,
        still: &[Cell],
        people: &[Cell],
        start: Pose2D,
        goal: Pose2D,
        deadline: Option<Instant>,
    ) -> Result<Plan, NoPath> {
        self.plan_stamped(base, still, people, start, goal, deadline)
    }

    /// A plan on `base` with `still` and `people` stamped on it (no copy
    /// of the costmap when there are none).
    fn plan_stamped(
        &mut self,
        base: &Costmap,
        still: &[Cell],
        people: &[Cell],
        start: Pose2D,
        goal: Pose2D,
        deadline: Option<Instant>,
    ) -> Result<Plan, NoPath> {
        if still.is_empty() && people.is_empty() {
            return self.plan_until(base, start, goal, deadline);
        }
        let mut stamped = base.clone();
        stamped.stamp(still, &self.config.inflation());
        stamped.stamp(people, &self.config.dynamic_inflation());
        self.plan_until(&stamped, start, goal, deadline)
    }
}

/// The cells a straight segment between two cell centres crosses
/// (supercover: every cell the segment touches).
fn segment_cells(a: Cell, b: Cell) -> Vec<Cell> {
    let (x0, y0, x1, y1) = (a.0 as i64, a.1 as i64, b.0 as i64, b.1 as i64);
    let (dx, dy) = ((x1 - x0).abs(), (y1 - y0).abs());
    let (sx, sy) = ((x1 - x0).signum(), (y1 - y0).signum());
    let (mut x, mut y) = (x0, y0);
    let mut out = vec![a];
    // Walk in units of the doubled grid so that corner crossings visit both
    // neighbours.
    let (mut ix, mut iy) = (0, 0);
    while ix < dx || iy < dy {
        let decision = (1 + 2 * ix) * dy - (1 + 2 * iy) * dx;
        if decision == 0 {
            // Through a corner: both side cells are touched.
            out.push(((x + sx) as usize, y as usize));
            out.push((x as usize, (y + sy) as usize));
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if decision < 0 {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        out.push((x as usize, y as usize));
    }
    out
}

/// Shortcuts the path: from each kept cell, jumps to the farthest later
/// cell whose straight segment enters no cell costlier than the costliest
/// cell of the stretch it replaces. A smoothed path never crosses an
/// inflated cell the plan kept away from, and never a lethal one.
fn shortcut(map: &Costmap, cells: &[Cell]) -> Vec<Cell> {
    if cells.len() <= 2 {
        return cells.to_vec();
    }
    let cost = |c: Cell| map.get(c).unwrap_or(LETHAL);
    let mut out = vec![cells[0]];
    let mut i = 0;
    while i + 1 < cells.len() {
        let mut best = i + 1;
        let mut worst_on_path = cost(cells[i]).max(cost(cells[i + 1]));
        // Try farther and farther, a bounded window so smoothing stays
        // linear in the path length.
        let mut j = i + 2;
        while j < cells.len() && j <= i + 200 {
            worst_on_path = worst_on_path.max(cost(cells[j]));
            let ok = segment_cells(cells[i], cells[j])
                .into_iter()
                .all(|c| cost(c) <= worst_on_path);
            if ok {
                best = j;
            }
            j += 1;
        }
        out.push(cells[best]);
        i = best;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_floor() -> Costmap {
        let grid = interfaces::maps::GridMap::new(
            60,
            40,
            0.05,
            interfaces::geometry::Pose2D::new(0.0, 0.0, 0.0),
            vec![0; 60 * 40],
        )
        .expect("a valid grid");
        Costmap::build(&grid, None, &PlannerConfig::default().inflation())
    }

    /// The cells of a person of radius 0.25 m standing at `(x, y)`.
    fn person(map: &Costmap, x: f64, y: f64) -> Vec<Cell> {
        let mut cells = Vec::new();
        for r in 0..map.height {
            for c in 0..map.width {
                let (cx, cy) = map.cell_to_world((c, r));
                if (cx - x).hypot(cy - y) <= 0.25 {
                    cells.push((c, r));
                }
            }
        }
        cells
    }

    #[test]
    fn a_goal_beside_a_person_is_planned_to_within_the_tolerance_and_one_on_it_is_refused() {
        let base = open_floor();
        let mut planner = PathPlanner::new(PlannerConfig::default()).expect("valid settings");
        let (start, goal) = (Pose2D::new(0.5, 1.0, 0.0), Pose2D::new(2.5, 1.0, 0.3));
        // A person just past the goal: the robot cannot stand on it, but
        // can within the 0.2 m tolerance.
        let beside = person(&base, 2.9, 1.0);
        let plan = planner
            .plan_among(&base, &[], &beside, start, goal, None)
            .expect("a path to beside the goal");
        let end = plan.path.poses.last().expect("a path has an end");
        let off = (end.x - goal.x).hypot(end.y - goal.y);
        assert!(off > 0.0 && off <= 0.2, "{end:?}");
        assert_eq!(end.theta, goal.theta, "the goal's heading is kept");
        // One standing on the goal: no cell within the tolerance is free,
        // and the goal is not planned to as if they were not there.
        let on = person(&base, 2.5, 1.0);
        assert!(matches!(
            planner.plan_among(&base, &on, &[], start, goal, None),
            Err(NoPath::GoalOccupied(_))
        ));
        // Nor does a person who stepped up to the robot hold it in place,
        // however wide the margin people are given.
        let at_start = person(&base, 0.9, 1.0);
        let mut wary = PathPlanner::new(PlannerConfig {
            dynamic_margin_m: 0.2,
            ..PlannerConfig::default()
        })
        .expect("valid settings");
        wary.plan_among(&base, &[], &at_start, start, goal, None)
            .expect("a path from beside a person");
        // A person in the middle of the way is planned round.
        let between = person(&base, 1.5, 1.0);
        let round = planner
            .plan_among(&base, &[], &between, start, goal, None)
            .expect("a way round");
        assert!(
            round
                .path
                .poses
                .iter()
                .all(|p| (p.x - 1.5).hypot(p.y - 1.0) > 0.3),
            "{:?}",
            round.path
        );
    }

    #[test]
    fn people_stamped_in_one_pass_over_the_map_leave_the_walls_their_own_inflation() {
        // A wall with a 0.7 m gap, which a 0.25 m robot fits through, and
        // a person far from it: on a map this small, stamping the person's
        // kernel costs more than a pass over the map, which is taken.
        let mut cells = vec![0i8; 60 * 40];
        for r in 0..40 {
            let y = (r as f64 + 0.5) * 0.05;
            if !(0.65..1.35).contains(&y) {
                for c in 29..31 {
                    cells[r * 60 + c] = 100;
                }
            }
        }
        let grid = interfaces::maps::GridMap::new(60, 40, 0.05, Pose2D::default(), cells)
            .expect("a valid grid");
        let config = PlannerConfig {
            dynamic_margin_m: 0.3,
            ..PlannerConfig::default()
        };
        let base = Costmap::build(&grid, None, &config.inflation());
        let mut planner = PathPlanner::new(config).expect("valid settings");
        let (start, goal) = (Pose2D::new(0.5, 1.0, 0.0), Pose2D::new(2.5, 1.0, 0.0));
        let far = person(&base, 0.3, 0.3);
        planner
            .plan_among(&base, &[], &far, start, goal, None)
            .expect("through the gap, the person far from it");
    }

    #[test]
    fn a_robot_edged_into_a_slot_escapes_back_the_way_it_came_not_through_the_slot() {
        // A wall across the floor at x 1.45..1.55 with a 0.1 m slot at y
        // 0.95..1.05, and a post of 0.25 m radius at (0.9, 1.0): the robot
        // at (1.35, 1.0) is too close to both. The nearest free cell is
        // past the slot (0.45 m east), through a neck no footprint fits;
        // the way back out, away from the wall and the post, is longer.
        let mut cells = vec![0i8; 60 * 40];
        for r in 0..40 {
            for c in 0..60 {
                let (x, y) = ((c as f64 + 0.5) * 0.05, (r as f64 + 0.5) * 0.05);
                let wall = (1.45..1.55).contains(&x) && !(0.95..1.05).contains(&y);
                let post = (x - 0.9).hypot(y - 1.0) <= 0.25;
                if wall || post {
                    cells[r * 60 + c] = 100;
                }
            }
        }
        let grid = interfaces::maps::GridMap::new(60, 40, 0.05, Pose2D::default(), cells)
            .expect("a valid grid");
        let map = Costmap::build(&grid, None, &PlannerConfig::default().inflation());
        let from = map.world_to_cell(1.35, 1.0).expect("on the map");
        assert!(!map.traversable(from), "the robot is too close");
        let nearest = nearest_traversable(&map, from, 14).expect("a free cell");
        assert!(
            map.cell_to_world(nearest).0 > 1.55,
            "the nearest is past the slot"
        );
        let out = escape_start(&map, from, 14).expect("a way out");
        let (x, y) = map.cell_to_world(out);
        assert!(x < 1.45, "escaped through the slot to ({x}, {y})");
        // With nowhere to go but through the slot, there is no start.
        assert_eq!(escape_start(&map, from, 9), None);
    }

    #[test]
    fn a_gap_the_footprint_fits_is_planned_through_and_a_narrower_one_is_not() {
        // Two walls across the floor with a gap between them: 0.6 m fits
        // a 0.25 m robot (with the cells' half width each side to spare),
        // 0.5 m does not.
        for (gap, fits) in [(0.6, true), (0.5, false)] {
            let mut cells = vec![0i8; 60 * 40];
            let (lo, hi) = (1.0 - gap / 2.0, 1.0 + gap / 2.0);
            for r in 0..40 {
                let y = (r as f64 + 0.5) * 0.05;
                if y < lo || y > hi {
                    for c in 29..31 {
                        cells[r * 60 + c] = 100;
                    }
                }
            }
            let grid = interfaces::maps::GridMap::new(60, 40, 0.05, Pose2D::default(), cells)
                .expect("a valid grid");
            let map = Costmap::build(&grid, None, &PlannerConfig::default().inflation());
            let mut planner = PathPlanner::new(PlannerConfig::default()).expect("valid settings");
            let plan = planner.plan(&map, Pose2D::new(0.5, 1.0, 0.0), Pose2D::new(2.5, 1.0, 0.0));
            assert_eq!(plan.is_ok(), fits, "a gap of {gap} m: {plan:?}");
        }
    }

    #[test]
    fn the_footprint_padding_closes_a_gap_with_no_room_to_spare_and_leaves_a_wider_one() {
        // A wall across the floor with a 0.55 m gap (y 0.6–1.15) and a
        // 0.65 m one (y 1.3–1.95): unpadded, the path takes the narrow gap,
        // straight ahead; padded by 3 cm, only the wider one is open.
        let open = |y: f64| (0.6..1.15).contains(&y) || (1.3..1.95).contains(&y);
        let mut cells = vec![0i8; 60 * 40];
        for r in 0..40 {
            if !open(r as f64 * 0.05 + 0.025) {
                for c in 29..31 {
                    cells[r * 60 + c] = 100;
                }
            }
        }
        let grid = interfaces::maps::GridMap::new(60, 40, 0.05, Pose2D::default(), cells)
            .expect("a valid grid");
        let crossing = |padding: f64| {
            let config = PlannerConfig {
                footprint_padding_m: padding,
                ..PlannerConfig::default()
            };
            let map = Costmap::build(&grid, None, &config.inflation());
            let mut planner = PathPlanner::new(config).expect("valid settings");
            let plan = planner
                .plan(&map, Pose2D::new(0.5, 0.9, 0.0), Pose2D::new(2.5, 0.9, 0.0))
                .expect("a way through");
            // Where the path crosses the wall (x = 1.5).
            let w = plan
                .path
                .poses
                .windows(2)
                .find(|w| w[0].x <= 1.5 && w[1].x >= 1.5)
                .expect("the wall crossed");
            let f = (1.5 - w[0].x) / (w[1].x - w[0].x).max(1e-9);
            w[0].y + f * (w[1].y - w[0].y)
        };
        let narrow = crossing(0.0);
        assert!((0.6..1.15).contains(&narrow), "{narrow}");
        let wide = crossing(0.03);
        assert!((1.3..1.95).contains(&wide), "{wide}");
        assert!(PlannerConfig {
            footprint_padding_m: -0.01,
            ..PlannerConfig::default()
        }
        .check()
        .is_err());
    }

    #[test]
    fn a_goal_in_a_wall_stays_occupied_whoever_stands_by_it() {
        let mut grid_cells = vec![0i8; 60 * 40];
        for r in 0..40 {
            for c in 48..52 {
                grid_cells[r * 60 + c] = 100;
            }
        }
        let grid = interfaces::maps::GridMap::new(
            60,
            40,
            0.05,
            interfaces::geometry::Pose2D::new(0.0, 0.0, 0.0),
            grid_cells,
        )
        .expect("a valid grid");
        let base = Costmap::build(&grid, None, &PlannerConfig::default().inflation());
        let mut planner = PathPlanner::new(PlannerConfig::default()).expect("valid settings");
        let goal = Pose2D::new(2.5, 1.0, 0.0);
        let near = person(&base, 2.2, 1.0);
        assert!(matches!(
            planner.plan_among(&base, &[], &near, Pose2D::new(0.5, 1.0, 0.0), goal, None),
            Err(NoPath::GoalOccupied(_))
        ));
    }

    #[test]
    fn a_segment_touches_both_cells_beside_a_corner_it_passes_through() {
        let cells = segment_cells((0, 0), (2, 2));
        for c in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)] {
            assert!(cells.contains(&c), "{c:?} missing from {cells:?}");
        }
        assert_eq!(
            segment_cells((3, 1), (0, 1)),
            [(3, 1), (2, 1), (1, 1), (0, 1)]
        );
    }

    #[test]
    fn a_config_with_an_unknown_kind_or_key_is_an_error_naming_file_and_key() {
        let p = FsPath::new("config/default.toml");
        let e = PlannerConfig::from_toml("kind = \"rrt\"\n", p).unwrap_err();
        assert!(
            e.to_string().contains("config/default.toml")
                && e.to_string().contains("unknown variant `rrt`"),
            "{e}"
        );
        let e = PlannerConfig::from_toml("kind = \"astar\"\nradius = 0.3\n", p).unwrap_err();
        assert!(
            e.to_string().contains("unknown field `radius`") && e.to_string().contains("line 2"),
            "{e}"
        );
        let e = PlannerConfig::from_toml("cost_weight = -1.0\n", p).unwrap_err();
        assert!(e.to_string().contains("`cost_weight`"), "{e}");
        let c = PlannerConfig::from_toml("kind = \"dijkstra\"\nsmooth = false\n", p).unwrap();
        assert_eq!((c.kind, c.smooth), (PlannerKind::Dijkstra, false));
    }
}
