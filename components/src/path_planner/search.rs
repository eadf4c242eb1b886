//! Grid search on a costmap: A* (8-connected, octile heuristic) and
//! Dijkstra, one routine with the heuristic on or off.
//!
//! Costs are integers, so results are exact and comparable with any other
//! implementation of the same costs: a move costs [`STRAIGHT`] or
//! [`DIAGONAL`] times `1 + weight·c/252` for the cost `c` of the cell it
//! enters (Nav2 Smac 2D's cost penalty). The octile distance in the same
//! units never overestimates, so A* returns optimal paths.
//!
//! The search keeps its arrays between plans: a per-cell generation stamp
//! says whether a cell's g-value belongs to this plan, so starting a plan
//! does not clear 4 M cells. The open list is a binary heap of packed
//! (f, index) words.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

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
) -> Vec<((usize, usize), u32)> {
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
        out.push(((nc as usize, nr as usize), move_cost(base, v, weight_milli)));
    }
    out
}

/// The search's heuristic between two cells: the octile distance in
/// move-cost units.
pub fn octile_between(a: (usize, usize), b: (usize, usize)) -> u32 {
    octile(a.0.abs_diff(b.0) as u32, a.1.abs_diff(b.1) as u32)
}

/// Octile distance in move-cost units.
#[inline]
fn octile(dx: u32, dy: u32) -> u32 {
    let (a, b) = if dx > dy { (dx, dy) } else { (dy, dx) };
    STRAIGHT * (a - b) + DIAGONAL * b
}

/// Reusable search state.
#[derive(Debug, Default)]
pub struct Search {
    g: Vec<u32>,
    parent: Vec<u32>,
    stamp: Vec<u32>,
    closed: Vec<u32>,
    generation: u32,
    heap: BinaryHeap<Reverse<u64>>,
    /// Cells expanded by the last plan.
    pub expanded: usize,
}

impl Search {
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
    ) -> Option<(Vec<usize>, u32)> {
        let n = map.cost.len();
        if self.g.len() != n {
            self.g = vec![u32::MAX; n];
            self.parent = vec![u32::MAX; n];
            self.stamp = vec![0; n];
            self.closed = vec![0; n];
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.closed.fill(0);
            self.generation = 1;
        }
        let gen = self.generation;
        let stride = map.width + 2;
        let (gc, gr) = ((goal % stride) as u32, (goal / stride) as u32);
        let h = |i: usize| -> u32 {
            if !astar {
                return 0;
            }
            let (c, r) = ((i % stride) as u32, (i / stride) as u32);
            octile(c.abs_diff(gc), r.abs_diff(gr))
        };
        self.heap.clear();
        self.expanded = 0;
        self.g[start] = 0;
        self.stamp[start] = gen;
        self.parent[start] = u32::MAX;
        self.heap
            .push(Reverse((u64::from(h(start)) << 32) | start as u64));
        let s = stride as isize;
        let steps: [(isize, u32); 8] = [
            (1, STRAIGHT),
            (-1, STRAIGHT),
            (s, STRAIGHT),
            (-s, STRAIGHT),
            (s + 1, DIAGONAL),
            (s - 1, DIAGONAL),
            (-s + 1, DIAGONAL),
            (-s - 1, DIAGONAL),
        ];
        let cost = &map.cost;
        while let Some(Reverse(top)) = self.heap.pop() {
            let i = (top & 0xFFFF_FFFF) as usize;
            if self.closed[i] == gen {
                continue;
            }
            self.closed[i] = gen;
            self.expanded += 1;
            if i == goal {
                let mut path = vec![goal];
                let mut at = goal;
                while self.parent[at] != u32::MAX {
                    at = self.parent[at] as usize;
                    path.push(at);
                }
                path.reverse();
                return Some((path, self.g[goal]));
            }
            let gi = self.g[i];
            for (k, &(off, base)) in steps.iter().enumerate() {
                let j = (i as isize + off) as usize;
                let cj = cost[j];
                if cj > MAX_TRAVERSABLE || self.closed[j] == gen {
                    continue;
                }
                if k >= 4 {
                    // No squeezing diagonally between two blocked cells.
                    let dx = if off == s + 1 || off == -s + 1 { 1 } else { -1 };
                    let dy = if off > 0 { s } else { -s };
                    if cost[(i as isize + dx) as usize] > MAX_TRAVERSABLE
                        || cost[(i as isize + dy) as usize] > MAX_TRAVERSABLE
                    {
                        continue;
                    }
                }
                let ng = gi + move_cost(base, cj, weight_milli);
                if self.stamp[j] != gen || ng < self.g[j] {
                    self.stamp[j] = gen;
                    self.g[j] = ng;
                    self.parent[j] = i as u32;
                    let f = ng.saturating_add(h(j));
                    self.heap.push(Reverse((u64::from(f) << 32) | j as u64));
                }
            }
        }
        None
    }
}
