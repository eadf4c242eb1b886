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
        };
        self.heap.push(key(0, h(sc, sr), start));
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
        while let Some(Reverse((_, _, top))) = self.heap.pop() {
            let i = top as usize;
            if nodes[i].closed == gen {
                continue;
            }
            nodes[i].closed = gen;
            self.expanded += 1;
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
                let j = (i as isize + off) as usize;
                let cj = cost[j];
                if cj > MAX_TRAVERSABLE {
                    continue;
                }
                // No squeezing diagonally between two blocked cells.
                if dc != 0
                    && dr != 0
                    && (cost[(i as isize + dc as isize) as usize] > MAX_TRAVERSABLE
                        || cost[(i as isize + dr as isize * s) as usize] > MAX_TRAVERSABLE)
                {
                    continue;
                }
                let node = &mut nodes[j];
                if node.closed == gen {
                    continue;
                }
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
