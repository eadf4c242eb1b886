//! Grid search on a costmap: A* (8-connected, octile heuristic) and
//! Dijkstra, one routine with the heuristic on or off.
//!
//! Costs are integers, so results are exact and comparable with any other
//! implementation of the same costs: a move costs [`STRAIGHT`] or
//! [`DIAGONAL`] times `1 + weight·c/252` for the cost `c` of the cell it
//! enters (Nav2 Smac 2D's cost penalty). The octile distance in the same
//! units never overestimates, so A* returns optimal paths.
//!
//! One move fits 32 bits (at most 1414·1001 with the heaviest weight the
//! config allows), but a path's total does not: 3 000 moves through
//! inflated cells at `cost_weight = 1000`, or a million at the default,
//! pass `u32::MAX`. Totals are therefore 64-bit.
//!
//! The search keeps its arrays between plans: a per-cell generation stamp
//! says whether a cell's g-value belongs to this plan, so starting a plan
//! does not clear 4 M cells. The open list is a binary heap of packed
//! (f, index) words.
//!
//! A goal that cannot be reached costs A* every cell it can reach: on the
//! office map, with people shutting the goal's room off, 18 ms of the
//! whole floor to learn what the room's few thousand cells already say.
//! So a flood fill from the goal runs beside it, one cell for each cell A*
//! expands, by the same moves (they are symmetric). When the flood runs
//! out before touching anything A* has reached, the two are in different
//! components and the plan fails at the cost of the smaller one; as soon
//! as the two touch, the goal is known to be reachable and the flood stops.
//! Either way A*'s answer is the one it would have given alone, but for the
//! clock: a search that proves the goal unreachable before it next reads
//! its deadline (every 1024 expansions) answers that, where A* alone might
//! have run on past the deadline and answered "late". At worst (the two
//! components of equal size) a failed plan costs twice A*'s expansions,
//! the flood's being the cheaper.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

use super::costmap::{Costmap, MAX_TRAVERSABLE};

/// Cost of a straight move of one cell.
pub const STRAIGHT: u32 = 1000;
/// Cost of a diagonal move (√2, rounded down so the heuristic stays
/// admissible).
pub const DIAGONAL: u32 = 1414;

/// The integer cost of entering a cell of cost `c` by a move of `base`.
#[inline]
pub fn move_cost(base: u32, c: u8, weight_milli: u32) -> u32 {
    base + base * weight_milli / 1000 * u32::from(c) / u32::from(MAX_TRAVERSABLE)
}

/// The moves out of `cell` and their costs, by the same rules as the
/// search (8-connected, no squeezing diagonally between two blocked
/// cells): the successor function for a generic graph search, such as the
/// `pathfinding` crate's, over the same problem.
pub fn neighbours(
    map: &Costmap,
    (c, r): (usize, usize),
    weight_milli: u32,
) -> Vec<((usize, usize), u64)> {
    let ok = |c: i64, r: i64| {
        c >= 0
            && r >= 0
            && map
                .get((c as usize, r as usize))
                .is_some_and(|v| v <= MAX_TRAVERSABLE)
    };
    let (c, r) = (c as i64, r as i64);
    let mut out = Vec::with_capacity(8);
    for (dc, dr) in [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (-1, 1),
        (1, -1),
        (-1, -1),
    ] {
        let (nc, nr) = (c + dc, r + dr);
        if !ok(nc, nr) {
            continue;
        }
        let diagonal = dc != 0 && dr != 0;
        if diagonal && !(ok(c + dc, r) && ok(c, r + dr)) {
            continue;
        }
        let v = map.get((nc as usize, nr as usize)).unwrap_or(0);
        let base = if diagonal { DIAGONAL } else { STRAIGHT };
        out.push((
            (nc as usize, nr as usize),
            u64::from(move_cost(base, v, weight_milli)),
        ));
    }
    out
}

/// The search's heuristic between two cells: the octile distance in
/// move-cost units.
pub fn octile_between(a: (usize, usize), b: (usize, usize)) -> u64 {
    octile(a.0.abs_diff(b.0) as u64, a.1.abs_diff(b.1) as u64)
}

/// Octile distance in move-cost units.
#[inline]
fn octile(dx: u64, dy: u64) -> u64 {
    let (a, b) = if dx > dy { (dx, dy) } else { (dy, dx) };
    u64::from(STRAIGHT) * (a - b) + u64::from(DIAGONAL) * b
}

/// What the search knows of one cell, in one cache-friendly record.
#[derive(Debug, Clone, Copy, Default)]
struct Node {
    g: u64,
    parent: u32,
    /// The plan whose g-value this is.
    stamp: u32,
    /// The plan that closed this cell.
    closed: u32,
    /// The plan whose flood from the goal reached this cell.
    flooded: u32,
}

/// Reusable search state.
#[derive(Debug, Default)]
pub struct Search {
    nodes: Vec<Node>,
    generation: u32,
    /// Open list: f, then h, then the cell; ties on f go to the smaller h
    /// (nearer the goal), which expands far fewer cells across open space
    /// and leaves the cost optimal. h is kept to 32 bits for the tie only
    /// (saturated: ties that far from the goal are broken by the cell).
    heap: BinaryHeap<Reverse<(u64, u32, u32)>>,
    /// The flood from the goal: cells reached, and how many of them it has
    /// spread from.
    flood: Vec<u32>,
    /// Cells expanded by the last plan.
    pub expanded: usize,
}

impl Search {
    /// Sizes the per-cell arrays for `map` (96 MB for a 2000 × 2000 map),
    /// so that the first plan does not spend its deadline allocating.
    pub fn prepare(&mut self, map: &Costmap) {
        let n = map.cost.len();
        if self.nodes.len() != n {
            self.nodes = vec![Node::default(); n];
            self.generation = 0;
            // The flood may reach every cell: its list is sized here too,
            // not inside a plan's deadline.
            self.flood = Vec::with_capacity(n);
        }
    }

    /// The cheapest path from `start` to `goal` (padded indices) and its
    /// cost, or `None` if the goal cannot be reached. Both must be
    /// traversable. `astar` turns the heuristic on.
    pub fn run(
        &mut self,
        map: &Costmap,
        start: usize,
        goal: usize,
        weight_milli: u32,
        astar: bool,
    ) -> Option<(Vec<usize>, u64)> {
        self.run_until(map, start, goal, weight_milli, astar, None)
            .unwrap_or(None)
    }

    /// [`Search::run`], abandoned with `Err(Late)` once `deadline` (wall
    /// time) has passed: the clock is read every 1024 expansions, so a
    /// search past its deadline stops within a fraction of a millisecond
    /// and frees its thread, instead of running on to its end unseen.
    pub fn run_until(
        &mut self,
        map: &Costmap,
        start: usize,
        goal: usize,
        weight_milli: u32,
        astar: bool,
        deadline: Option<Instant>,
    ) -> Result<Option<(Vec<usize>, u64)>, Late> {
        self.prepare(map);
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.nodes.fill(Node::default());
            self.generation = 1;
        }
        let gen = self.generation;
        let stride = map.width + 2;
        let (gc, gr) = ((goal % stride) as i64, (goal / stride) as i64);
        let h = |c: i64, r: i64| -> u64 {
            if astar {
                octile(c.abs_diff(gc), r.abs_diff(gr))
            } else {
                0
            }
        };
        let key = |g: u64, h: u64, i: usize| {
            Reverse((
                g.saturating_add(h),
                u32::try_from(h).unwrap_or(u32::MAX),
                i as u32,
            ))
        };
        self.heap.clear();
        self.expanded = 0;
        let (sc, sr) = ((start % stride) as i64, (start / stride) as i64);
        self.nodes[start] = Node {
            g: 0,
            parent: u32::MAX,
            stamp: gen,
            closed: 0,
            flooded: 0,
        };
        self.heap.push(key(0, h(sc, sr), start));
        self.flood.clear();
        // Touching is known at once when the two ends are one cell.
        let mut touched = start == goal;
        if !touched {
            self.nodes[goal].flooded = gen;
            self.flood.push(goal as u32);
        }
        let mut flooded_from = 0;
        let s = stride as isize;
        // (index offset, column step, row step, base cost)
        let steps: [(isize, i64, i64, u32); 8] = [
            (1, 1, 0, STRAIGHT),
            (-1, -1, 0, STRAIGHT),
            (s, 0, 1, STRAIGHT),
            (-s, 0, -1, STRAIGHT),
            (s + 1, 1, 1, DIAGONAL),
            (s - 1, -1, 1, DIAGONAL),
            (-s + 1, 1, -1, DIAGONAL),
            (-s - 1, -1, -1, DIAGONAL),
        ];
        let cost = &map.cost;
        let nodes = &mut self.nodes;
        let flood = &mut self.flood;
        // The same moves as A*'s, both ends and (diagonally) both side
        // cells traversable: a move is allowed one way if it is the other.
        let open = |i: usize, off: isize, dc: i64, dr: i64| -> Option<usize> {
            let j = (i as isize + off) as usize;
            if cost[j] > MAX_TRAVERSABLE {
                return None;
            }
            if dc != 0
                && dr != 0
                && (cost[(i as isize + dc as isize) as usize] > MAX_TRAVERSABLE
                    || cost[(i as isize + dr as isize * s) as usize] > MAX_TRAVERSABLE)
            {
                return None;
            }
            Some(j)
        };
        while let Some(Reverse((_, _, top))) = self.heap.pop() {
            let i = top as usize;
            if nodes[i].closed == gen {
                continue;
            }
            nodes[i].closed = gen;
            self.expanded += 1;
            if !touched {
                match flood.get(flooded_from) {
                    None => return Ok(None),
                    Some(&f) => {
                        flooded_from += 1;
                        let f = f as usize;
                        for &(off, dc, dr, _) in &steps {
                            let Some(j) = open(f, off, dc, dr) else {
                                continue;
                            };
                            let node = &mut nodes[j];
                            if node.stamp == gen {
                                touched = true;
                                break;
                            }
                            if node.flooded != gen {
                                node.flooded = gen;
                                flood.push(j as u32);
                            }
                        }
                    }
                }
            }
            if self.expanded % 1024 == 0 && deadline.is_some_and(|d| Instant::now() >= d) {
                return Err(Late);
            }
            if i == goal {
                let mut path = vec![goal];
                let mut at = goal;
                while nodes[at].parent != u32::MAX {
                    at = nodes[at].parent as usize;
                    path.push(at);
                }
                path.reverse();
                return Ok(Some((path, nodes[goal].g)));
            }
            let gi = nodes[i].g;
            let (c, r) = ((i % stride) as i64, (i / stride) as i64);
            for &(off, dc, dr, base) in &steps {
                // No squeezing diagonally between two blocked cells.
                let Some(j) = open(i, off, dc, dr) else {
                    continue;
                };
                let cj = cost[j];
                let node = &mut nodes[j];
                if node.closed == gen {
                    continue;
                }
                touched |= node.flooded == gen;
                let ng = gi + u64::from(move_cost(base, cj, weight_milli));
                if node.stamp != gen || ng < node.g {
                    node.stamp = gen;
                    node.g = ng;
                    node.parent = i as u32;
                    self.heap.push(key(ng, h(c + dc, r + dr), j));
                }
            }
        }
        Ok(None)
    }
}

/// A search abandoned at its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Late;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path_planner::costmap::Inflation;
    use interfaces::geometry::Pose2D;
    use interfaces::maps::GridMap;

    /// A 400 × 400 floor with a shut 10 × 10-cell room in one corner.
    fn floor_with_a_shut_room() -> (Costmap, usize, usize) {
        let n = 400;
        let mut cells = vec![0; n * n];
        for k in 0..12 {
            for (c, r) in [(k, 11), (11, k)] {
                cells[r * n + c] = 100;
            }
        }
        let grid = GridMap::new(n, n, 0.05, Pose2D::default(), cells).expect("a valid grid");
        let map = Costmap::build(
            &grid,
            None,
            &Inflation {
                robot_radius: 0.0,
                inflation_radius: 0.0,
                ..Inflation::default()
            },
        );
        let (room, floor) = (map.index((5, 5)), map.index((300, 300)));
        (map, room, floor)
    }

    #[test]
    fn a_goal_in_a_shut_room_fails_at_the_cost_of_the_room_not_the_floor() {
        let (map, room, floor) = floor_with_a_shut_room();
        let mut search = Search::default();
        for astar in [true, false] {
            assert_eq!(search.run(&map, floor, room, 0, astar), None);
            // The room is 100 cells, the floor 160 000: the flood from the
            // goal runs out after the room's cells, A* beside it as many.
            assert!(search.expanded <= 200, "{}", search.expanded);
            // And the other way round A* itself runs out in the room.
            assert_eq!(search.run(&map, room, floor, 0, astar), None);
            assert!(search.expanded <= 200, "{}", search.expanded);
        }
    }

    #[test]
    fn the_flood_from_the_goal_leaves_reachable_plans_as_a_star_finds_them() {
        let (map, _, floor) = floor_with_a_shut_room();
        let mut search = Search::default();
        let (path, cost) = search
            .run(&map, map.index((20, 20)), floor, 0, true)
            .expect("a path across the floor");
        assert_eq!(path.first(), Some(&map.index((20, 20))));
        assert_eq!(path.last(), Some(&floor));
        assert_eq!(cost, u64::from(DIAGONAL) * 280);
        assert_eq!(
            search.run(&map, floor, floor, 0, true),
            Some((vec![floor], 0))
        );
    }
}
