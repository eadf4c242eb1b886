use serde::{Deserialize, Serialize};

use crate::geometry::Pose2D;

/// An unknown cell.
pub const UNKNOWN: i8 = -1;
/// A free cell.
pub const FREE: i8 = 0;
/// An occupied cell.
pub const OCCUPIED: i8 = 100;

/// A cell index: column, row (row 0 at the bottom, as in ROS).
pub type Cell = (usize, usize);

/// Why a [`GridMap`] is not a grid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The cells do not fill the grid.
    #[error("{cells} cells for a {width} × {height} grid, which has {expected}")]
    CellCount {
        /// Cells given.
        cells: usize,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// width × height.
        expected: usize,
    },
    /// A side is 0: the grid has no cells. A side of billions beside a 0
    /// would still cost its length in every per-row or per-column buffer.
    #[error("a {width} × {height} grid has no cells; both sides must be at least 1")]
    Empty {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// The resolution is not a positive number.
    #[error("resolution must be a positive number of metres per cell, got {0}")]
    Resolution(f64),
    /// The origin is not finite.
    #[error("origin must be finite, got ({0}, {1}, {2})")]
    Origin(f64, f64, f64),
    /// A cell holds a value outside −1 and 0..=100.
    #[error("cell {index} holds {value}; cells are −1 (unknown) or 0..=100")]
    Value {
        /// Its row-major index.
        index: usize,
        /// Its value.
        value: i8,
    },
}

/// An occupancy grid, laid out like ROS `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridMap {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// Pose of the lower-left corner of cell (0, 0) in the map frame.
    pub origin: Pose2D,
    /// Row-major from the bottom row: −1 unknown, 0..=100 occupancy.
    pub cells: Vec<i8>,
}

impl GridMap {
    /// A grid from its parts, checked ([`GridMap::validate`]).
    pub fn new(
        width: usize,
        height: usize,
        resolution: f64,
        origin: Pose2D,
        cells: Vec<i8>,
    ) -> Result<Self, GridError> {
        let g = Self {
            width,
            height,
            resolution,
            origin,
            cells,
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks what the public fields allow to go wrong: the cell count, the
    /// resolution, the origin and the cell values.
    pub fn validate(&self) -> Result<(), GridError> {
        let expected = self.width.saturating_mul(self.height);
        if self.cells.len() != expected {
            return Err(GridError::CellCount {
                cells: self.cells.len(),
                width: self.width,
                height: self.height,
                expected,
            });
        }
        if self.width == 0 || self.height == 0 {
            return Err(GridError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        if !(self.resolution > 0.0 && self.resolution.is_finite()) {
            return Err(GridError::Resolution(self.resolution));
        }
        let o = self.origin;
        if !(o.x.is_finite() && o.y.is_finite() && o.theta.is_finite()) {
            return Err(GridError::Origin(o.x, o.y, o.theta));
        }
        if let Some((index, &value)) = self
            .cells
            .iter()
            .enumerate()
            .find(|(_, &v)| !(v == UNKNOWN || (0..=100).contains(&v)))
        {
            return Err(GridError::Value { index, value });
        }
        Ok(())
    }

    /// The map-frame point in cell units of the grid (fractional): cell
    /// `(c, r)` spans `[c, c + 1) × [r, r + 1)`.
    pub fn to_grid(&self, x: f64, y: f64) -> (f64, f64) {
        let (lx, ly) = self.origin.inverse().transform_point(x, y);
        (lx / self.resolution, ly / self.resolution)
    }

    /// The cell a point in grid units ([`GridMap::to_grid`]) lies in, if
    /// on the map.
    pub fn grid_cell(&self, (gx, gy): (f64, f64)) -> Option<Cell> {
        let (c, r) = (gx.floor(), gy.floor());
        (c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64)
            .then_some((c as usize, r as usize))
    }

    /// Calls `visit(cell, index)` for the cells of the segment from `o` to
    /// `e` (grid units, [`GridMap::to_grid`]) that are on the map, in order
    /// from its start; `index` is the cell's in [`GridMap::cells`]. The
    /// cells are [`GridMap::cells_on_segment`]'s (a segment that only
    /// touches a cell's edge or corner, or runs along the map's border,
    /// aside: either walk may take that cell or its neighbour), without a
    /// buffer and without a bounds check
    /// per step: the segment is clipped to the map, and the walk takes as
    /// many steps across columns and rows as lie between its end cells.
    /// The Mapper and AutoMapping trace every beam of every sweep with it.
    ///
    /// On a map whose sides are below 2²⁴ cells the walk is in fixed
    /// point ([`walk_fixed`]): the clipped ends are rounded down to
    /// 2⁻¹⁸ of a cell or finer, and every step after is exact integer
    /// arithmetic. It parts from the floating-point walk only where the
    /// segment passes within that of a cell's corner.
    pub fn walk_segment(&self, o: (f64, f64), e: (f64, f64), visit: impl FnMut(Cell, usize)) {
        if !(o.0.is_finite() && o.1.is_finite() && e.0.is_finite() && e.1.is_finite()) {
            return;
        }
        if self.width == 0 || self.height == 0 {
            return;
        }
        let (dx, dy) = (e.0 - o.0, e.1 - o.1);
        let (w, h) = (self.width as f64, self.height as f64);
        let Some((t0, t1)) = clip(o.0, o.1, dx, dy, w, h) else {
            return;
        };
        let a = (o.0 + t0 * dx, o.1 + t0 * dy);
        let b = (o.0 + t1 * dx, o.1 + t1 * dy);
        // Clipped to the map's edge, an end may sit on its far border:
        // the last cell in is the one.
        let cell = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        let start = (cell(a.0, self.width), cell(a.1, self.height));
        let end = (cell(b.0, self.width), cell(b.1, self.height));
        match fraction_bits(self.width.max(self.height)) {
            Some(bits) => self.walk_fixed(a, b, start, end, bits, visit),
            None => self.walk_float(a, b, start, end, visit),
        }
    }

    /// [`GridMap::walk_segment`] between the clipped ends `a` and `b`, in
    /// cells `start` and `end`, in fixed point of `bits` fractional bits.
    ///
    /// Which boundary the segment crosses next is the sign of
    /// `fy·|Δx| − fx·|Δy|`, with `fx` and `fy` the distances to the next
    /// column and row boundary: one integer comparison, addition and
    /// select per step, against a floating-point walk's dependent
    /// addition, comparison and select, at half the time per cell.
    ///
    /// Clamping both ends to the map's closed rectangle and rounding them
    /// down keeps their cells (⌊⌊v·2ᵏ⌋/2ᵏ⌋ = ⌊v⌋, and the cells are
    /// clamped alike), and
    /// the exact walk of the rounded segment then crosses, before its end,
    /// only boundaries between `start` and `end`: the steps are those
    /// counted between the two cells, and no bound is checked on the way.
    /// The one crossing that may fall outside them lies on the end point
    /// itself (an end on a boundary it does not pass into), where a tie
    /// could put it before the last counted one; the last step is
    /// therefore not decided, but is the end cell.
    ///
    /// `bits` (from [`fraction_bits`]) bounds every quantity: the clamped
    /// ends are within [0, 2^(side bits + `bits`)], and the decision term stays within
    /// `2·2^bits·max(|Δx|, |Δy|)` < 2⁶², since the next crossings in x and
    /// in y are each at most one cell ahead.
    fn walk_fixed(
        &self,
        a: (f64, f64),
        b: (f64, f64),
        (mut c, mut r): Cell,
        (c1, r1): Cell,
        bits: u32,
        mut visit: impl FnMut(Cell, usize),
    ) {
        let one = 1i64 << bits;
        let scale = one as f64;
        // Clipping leaves the ends on the map only to within its rounding:
        // 1e-20 below row 0 rounds down to a whole fixed unit below it, a
        // crossing the walk would take, and from far-off ends the rounding
        // is whole cells (and past the bound on the arithmetic). On the
        // map's closed rectangle the ends keep their cells, which were
        // taken clamped too.
        let (w, h) = (self.width as f64, self.height as f64);
        let fixed = |v: f64, side: f64| (v.clamp(0.0, side) * scale).floor() as i64;
        let (x0, y0) = (fixed(a.0, w), fixed(a.1, h));
        let (x1, y1) = (fixed(b.0, w), fixed(b.1, h));
        let (adx, ady) = ((x1 - x0).abs(), (y1 - y0).abs());
        let to_next = |p: i64, at: usize, up: bool| {
            if up {
                (at as i64 + 1) * one - p
            } else {
                p - at as i64 * one
            }
        };
        // Toward the rounded end: a segment within one row may still rise
        // or fall in it. Along an axis it does not move on, the boundary
        // ahead is never reached (a positive distance, however far).
        let fx = to_next(x0, c, x1 > x0);
        let fy = if ady == 0 {
            one
        } else {
            to_next(y0, r, y1 > y0)
        };
        let mut ahead = fy * adx - fx * ady;
        let (after_x, after_y) = (one * ady, one * adx);
        let mut index = r * self.width + c;
        visit((c, r), index);
        let steps = c.abs_diff(c1) + r.abs_diff(r1);
        if steps == 0 {
            return;
        }
        let (step_c, step_r, step_down) = self.steps((c, r), (c1, r1));
        for _ in 1..steps {
            // A tie (through a corner) steps in y first, as the
            // floating-point walk does.
            let across = ahead > 0;
            index = index.wrapping_add(if across { step_c } else { step_down });
            c = c.wrapping_add(if across { step_c } else { 0 });
            r = r.wrapping_add(if across { 0 } else { step_r });
            ahead += if across { -after_x } else { after_y };
            visit((c, r), index);
        }
        visit((c1, r1), r1 * self.width + c1);
    }

    /// A walk's steps from `(c, r)` towards `(c1, r1)`: to the next column,
    /// to the next row, and to the next row as an index. Steps of −1 are
    /// wrapping additions of `usize::MAX`.
    fn steps(&self, (c, r): Cell, (c1, r1): Cell) -> (usize, usize, usize) {
        let step_c = if c1 > c { 1 } else { usize::MAX };
        let step_r = if r1 > r { 1 } else { usize::MAX };
        let step_down = if r1 > r {
            self.width
        } else {
            self.width.wrapping_neg()
        };
        (step_c, step_r, step_down)
    }

    /// [`GridMap::walk_segment`] in floating point, for maps too large for
    /// [`GridMap::walk_fixed`].
    fn walk_float(
        &self,
        (ax, ay): (f64, f64),
        (bx, by): (f64, f64),
        (mut c, mut r): Cell,
        (c1, r1): Cell,
        mut visit: impl FnMut(Cell, usize),
    ) {
        let (dx, dy) = (bx - ax, by - ay);
        let (mut left_x, mut left_y) = (c.abs_diff(c1), r.abs_diff(r1));
        let first = |p: f64, at: usize, d: f64| {
            if d > 0.0 {
                (at as f64 + 1.0 - p) / d
            } else if d < 0.0 {
                (p - at as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let (tdx, tdy) = (1.0 / dx.abs(), 1.0 / dy.abs());
        let (mut tmx, mut tmy) = (first(ax, c, dx), first(ay, r, dy));
        let mut index = r * self.width + c;
        visit((c, r), index);
        // The directions are the segment's, fixed; which axis each step
        // takes is not, and for a slanted beam a branch on it is
        // mispredicted about one step in four. Each step is therefore
        // taken by selecting, not branching: the cells visited are the
        // same.
        let (step_c, step_r, step_down) = self.steps((c, r), (c1, r1));
        while left_x + left_y > 0 {
            let across = (left_y == 0) | ((left_x > 0) & (tmx < tmy));
            let (x, y) = (usize::from(across), usize::from(!across));
            c = c.wrapping_add(step_c & x.wrapping_neg());
            r = r.wrapping_add(step_r & y.wrapping_neg());
            index = index.wrapping_add(if across { step_c } else { step_down });
            left_x -= x;
            left_y -= y;
            tmx += if across { tdx } else { 0.0 };
            tmy += if across { 0.0 } else { tdy };
            visit((c, r), index);
        }
    }

    /// The cells the segment from `from` to `to` (map frame) passes
    /// through, in order from its start, on the map: grid traversal
    /// (Amanatides & Woo). The Mapper traces free space along a beam with
    /// it. It takes at most `width + height + 2` steps, whatever the input.
    pub fn cells_on_segment(&self, from: (f64, f64), to: (f64, f64)) -> Vec<Cell> {
        let mut out = Vec::new();
        self.cells_on_segment_into(from, to, &mut out);
        out
    }

    /// [`GridMap::cells_on_segment`] into `out` (cleared first), so that a
    /// caller tracing a sweep's beams reuses one buffer.
    pub fn cells_on_segment_into(&self, from: (f64, f64), to: (f64, f64), out: &mut Vec<Cell>) {
        out.clear();
        let (ox, oy) = self.to_grid(from.0, from.1);
        let (ex, ey) = self.to_grid(to.0, to.1);
        if !(ox.is_finite() && oy.is_finite() && ex.is_finite() && ey.is_finite()) {
            return;
        }
        let (dx, dy) = (ex - ox, ey - oy);
        // Clip to the map first (Liang–Barsky), so that the steps the
        // traversal may take are all spent on the map.
        let Some((t0, t1)) = clip(ox, oy, dx, dy, self.width as f64, self.height as f64) else {
            return;
        };
        let (sx, sy) = (ox + t0 * dx, oy + t0 * dy);
        let len = (t1 - t0) * dx.hypot(dy);
        self.traverse(sx, sy, dx, dy, len, |cell, _| {
            out.push(cell);
            false
        });
    }

    /// How far (metres) from the map-frame point `(x, y)` along heading
    /// `theta` the first blocked cell ([`GridMap::is_blocked`] at
    /// `threshold`) begins, if within `max`: a ray cast on the map, as a
    /// Localizer's likelihood model or a collision check needs. Starting in
    /// a blocked cell is distance 0; leaving the map is a hit (it blocks).
    pub fn raycast(&self, x: f64, y: f64, theta: f64, max: f64, threshold: i8) -> Option<f64> {
        let (ox, oy) = self.to_grid(x, y);
        if !(ox.is_finite() && oy.is_finite() && theta.is_finite() && max >= 0.0) {
            return None;
        }
        let (s, c) = (theta - self.origin.theta).sin_cos();
        let mut hit = None;
        self.traverse(ox, oy, c, s, max / self.resolution, |cell, t| {
            if self.is_blocked(cell, threshold) {
                hit = Some(t * self.resolution);
                true
            } else {
                false
            }
        });
        if hit.is_none() {
            // Past the map's edge within range: the edge blocks.
            let (lx, ly) = (
                ox + c * max / self.resolution,
                oy + s * max / self.resolution,
            );
            if !(lx >= 0.0 && ly >= 0.0 && lx < self.width as f64 && ly < self.height as f64) {
                let t_edge = edge_distance(ox, oy, c, s, self.width as f64, self.height as f64);
                if t_edge * self.resolution <= max {
                    hit = Some(t_edge * self.resolution);
                }
            }
        }
        hit
    }

    /// Walks the cells of the ray `o + t·d` (grid units, `d` of any length,
    /// `t` in cells along the unit direction) for `len` cells, calling
    /// `visit(cell, t_enter)` for each on the map until it returns true.
    fn traverse(
        &self,
        ox: f64,
        oy: f64,
        dx: f64,
        dy: f64,
        len: f64,
        mut visit: impl FnMut(Cell, f64) -> bool,
    ) {
        let norm = dx.hypot(dy);
        let (ux, uy) = if norm > 0.0 {
            (dx / norm, dy / norm)
        } else {
            (0.0, 0.0)
        };
        let (mut c, mut r) = (ox.floor(), oy.floor());
        let on = |c: f64, r: f64| {
            c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64
        };
        if on(c, r) && visit((c as usize, r as usize), 0.0) {
            return;
        }
        if norm == 0.0 {
            return;
        }
        let step = |u: f64| if u > 0.0 { 1.0 } else { -1.0 };
        let (sx, sy) = (step(ux), step(uy));
        let inv = |u: f64| {
            if u == 0.0 {
                f64::INFINITY
            } else {
                1.0 / u.abs()
            }
        };
        let (tdx, tdy) = (inv(ux), inv(uy));
        let first = |p: f64, cell: f64, u: f64, td: f64| {
            if u > 0.0 {
                (cell + 1.0 - p) * td
            } else if u < 0.0 {
                (p - cell) * td
            } else {
                f64::INFINITY
            }
        };
        let (mut tmx, mut tmy) = (first(ox, c, ux, tdx), first(oy, r, uy, tdy));
        // Every step enters a new cell, and a segment crosses at most
        // width + height cell boundaries while on the map.
        for _ in 0..self.width + self.height + 2 {
            let t = if tmx < tmy {
                c += sx;
                tmx += tdx;
                tmx - tdx
            } else {
                r += sy;
                tmy += tdy;
                tmy - tdy
            };
            if t > len {
                return;
            }
            if on(c, r) {
                if visit((c as usize, r as usize), t) {
                    return;
                }
            } else if (sx > 0.0 && c >= self.width as f64)
                || (sx < 0.0 && c < 0.0)
                || (sy > 0.0 && r >= self.height as f64)
                || (sy < 0.0 && r < 0.0)
            {
                return;
            }
        }
    }

    /// A map of unknown cells.
    pub fn unknown(width: usize, height: usize, resolution: f64, origin: Pose2D) -> Self {
        Self {
            width,
            height,
            resolution,
            origin,
            cells: vec![UNKNOWN; width * height],
        }
    }

    /// The value of a cell, or `None` off the map.
    pub fn get(&self, (col, row): Cell) -> Option<i8> {
        (col < self.width && row < self.height).then(|| self.cells[row * self.width + col])
    }

    /// Sets a cell; off the map it is ignored.
    pub fn set(&mut self, (col, row): Cell, v: i8) {
        if col < self.width && row < self.height {
            self.cells[row * self.width + col] = v;
        }
    }

    /// The cell containing the map-frame point, or `None` off the map.
    pub fn world_to_cell(&self, x: f64, y: f64) -> Option<Cell> {
        let local = self.origin.inverse().transform_point(x, y);
        let c = (local.0 / self.resolution).floor();
        let r = (local.1 / self.resolution).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// The map-frame centre of a cell.
    pub fn cell_to_world(&self, (col, row): Cell) -> (f64, f64) {
        self.origin.transform_point(
            (col as f64 + 0.5) * self.resolution,
            (row as f64 + 0.5) * self.resolution,
        )
    }

    /// True when the cell's occupancy exceeds `threshold` (0..=100).
    /// Unknown cells and cells off the map count as occupied: a planner must
    /// not drive into what it has not seen.
    pub fn is_blocked(&self, cell: Cell, threshold: i8) -> bool {
        match self.get(cell) {
            Some(v) => v == UNKNOWN || v > threshold,
            None => true,
        }
    }

    /// Width and height in metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution,
            self.height as f64 * self.resolution,
        )
    }

    /// Counts of (free, occupied, unknown) cells, where occupied is > 50.
    pub fn census(&self) -> (usize, usize, usize) {
        let mut n = (0, 0, 0);
        for &v in &self.cells {
            match v {
                UNKNOWN => n.2 += 1,
                v if v > 50 => n.1 += 1,
                _ => n.0 += 1,
            }
        }
        n
    }
}

/// The part `t0..t1` (within 0..1) of the segment `o + t·d` inside the
/// rectangle `[0, w] × [0, h]`, if any.
/// The fractional bits of [`GridMap::walk_fixed`] on a map whose longer
/// side is `side` cells, as many as keep its arithmetic within 62 bits;
/// none (the floating-point walk) from 2²⁴ cells, where fewer than 18
/// would be left.
fn fraction_bits(side: usize) -> Option<u32> {
    const MAX_SIDE: usize = 1 << 24;
    if side >= MAX_SIDE {
        return None;
    }
    // Ends lie within [0, side] (a rounding's breadth beyond), below
    // 2^(side_bits + bits); the decision term's bound needs
    // 1 + side_bits + 2·bits ≤ 62.
    let side_bits = usize::BITS - (side + 1).leading_zeros();
    Some((61 - side_bits) / 2)
}

fn clip(ox: f64, oy: f64, dx: f64, dy: f64, w: f64, h: f64) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, ox), (dx, w - ox), (-dy, oy), (dy, h - oy)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Where the ray `o + t·(c, s)` from inside the `w × h` grid leaves it.
fn edge_distance(ox: f64, oy: f64, c: f64, s: f64, w: f64, h: f64) -> f64 {
    let along = |p: f64, u: f64, hi: f64| {
        if u > 0.0 {
            (hi - p) / u
        } else if u < 0.0 {
            -p / u
        } else {
            f64::INFINITY
        }
    };
    along(ox, c, w).min(along(oy, s, h)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corridor() -> GridMap {
        // 10 × 5 cells of 0.5 m: free, with a wall column at c = 7.
        let mut g = GridMap::unknown(10, 5, 0.5, Pose2D::new(-1.0, 0.0, 0.0));
        for r in 0..5 {
            for c in 0..10 {
                g.set((c, r), if c == 7 { OCCUPIED } else { FREE });
            }
        }
        g
    }

    /// The cells of the fixed-point and the floating-point walk of one
    /// segment, each checked to be a walk: on the map, from neighbour to
    /// neighbour, indices matching cells.
    fn both_walks(g: &GridMap, o: (f64, f64), e: (f64, f64)) -> (Vec<Cell>, Vec<Cell>) {
        let mut fixed = Vec::new();
        g.walk_segment(o, e, |c, i| {
            assert!(
                c.0 < g.width && c.1 < g.height,
                "{c:?} off the map: {o:?} -> {e:?}"
            );
            assert_eq!(i, c.1 * g.width + c.0);
            fixed.push(c);
        });
        let mut float = Vec::new();
        let clipped = clip(
            o.0,
            o.1,
            e.0 - o.0,
            e.1 - o.1,
            g.width as f64,
            g.height as f64,
        );
        if let (true, Some((t0, t1))) = (o.0.is_finite() && o.1.is_finite(), clipped) {
            let (dx, dy) = (e.0 - o.0, e.1 - o.1);
            let a = (o.0 + t0 * dx, o.1 + t0 * dy);
            let b = (o.0 + t1 * dx, o.1 + t1 * dy);
            let cell = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
            let start = (cell(a.0, g.width), cell(a.1, g.height));
            let end = (cell(b.0, g.width), cell(b.1, g.height));
            g.walk_float(a, b, start, end, |c, _| float.push(c));
        }
        for w in fixed.windows(2) {
            let d = w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1);
            assert_eq!(d, 1, "{o:?} -> {e:?}: {fixed:?}");
        }
        (fixed, float)
    }

    /// The segment passes through (or within 10⁻⁶ of) the closed cell.
    fn touches(o: (f64, f64), e: (f64, f64), (c, r): Cell) -> bool {
        let (lo, hi) = (
            (c as f64 - 1e-6, r as f64 - 1e-6),
            (c as f64 + 1.0 + 1e-6, r as f64 + 1.0 + 1e-6),
        );
        clip(
            o.0 - lo.0,
            o.1 - lo.1,
            e.0 - o.0,
            e.1 - o.1,
            hi.0 - lo.0,
            hi.1 - lo.1,
        )
        .is_some()
    }

    #[test]
    fn the_fixed_point_walk_is_the_floating_point_walk_but_at_a_corner() {
        let mut uniform = crate::uniform_source(0x2545_f491_4f6c_dd1du64);
        for (w, h) in [(1, 1), (1, 7), (9, 1), (37, 23), (600, 400), (4000, 3)] {
            let g = GridMap::unknown(w, h, 0.05, Pose2D::default());
            let (fw, fh) = (w as f64, h as f64);
            let mut differ = 0;
            let n = 20_000;
            for k in 0..n {
                // Random ends, on and off the map; then ends on cell
                // boundaries and corners, on the border, and a hair off
                // them, where ties are decided.
                let mut p = || (uniform(-2.0, fw + 2.0), uniform(-2.0, fh + 2.0));
                let (mut o, mut e) = (p(), p());
                match k % 4 {
                    1 => {
                        o = (o.0.round(), o.1.round());
                        e = (e.0.round(), e.1.round());
                    }
                    2 => {
                        o = (o.0.round() + 1e-12, o.1.round());
                        e = (e.0.round(), e.1.round() - 1e-12);
                    }
                    3 => {
                        o = (o.0.clamp(0.0, fw), o.1.round().clamp(0.0, fh));
                        e = (fw, e.1.clamp(0.0, fh));
                    }
                    _ => {}
                }
                let (fixed, float) = both_walks(&g, o, e);
                assert_eq!(fixed.len(), float.len(), "{o:?} -> {e:?}");
                assert_eq!(fixed.first(), float.first(), "{o:?} -> {e:?}");
                assert_eq!(fixed.last(), float.last(), "{o:?} -> {e:?}");
                for &c in &fixed {
                    assert!(touches(o, e, c), "{c:?} is off {o:?} -> {e:?}");
                }
                // Through a corner, either walk may take either cell
                // beside it: only segments with no tie must agree.
                if k % 4 == 0 {
                    differ += usize::from(fixed != float);
                }
            }
            assert!(
                differ * 1000 <= n,
                "{differ} of {n} walks differ on {w} x {h}"
            );
        }
        // Long random segments across an office-sized map: a walk parts
        // from the other only where the segment passes within 2⁻²⁵ of a
        // cell's corner (about one step in 10⁷).
        let g = GridMap::unknown(600, 400, 0.05, Pose2D::default());
        let (mut differ, mut steps) = (0, 0);
        for _ in 0..100_000 {
            let o = (uniform(-5.0, 605.0), uniform(-5.0, 405.0));
            let e = (uniform(-5.0, 605.0), uniform(-5.0, 405.0));
            let (fixed, float) = both_walks(&g, o, e);
            assert_eq!(fixed.len(), float.len(), "{o:?} -> {e:?}");
            steps += fixed.len();
            differ += usize::from(fixed != float);
        }
        assert!(steps > 10_000_000, "{steps}");
        assert!(differ <= 20, "{differ} walks of 100000 differ");
    }

    #[test]
    fn ends_clipped_a_rounding_off_the_map_or_from_far_away_stay_on_it() {
        // From the review: a start 3.5e-9 cells above row 0 leaving through
        // it at a shallow angle clipped to an end 1e-20 below, whose fixed
        // point was a unit below row 0; ends from 1e17 cells away clipped
        // whole cells past the border, and overflowed in debug builds.
        let g = GridMap::unknown(600, 400, 0.05, Pose2D::default());
        let cases = [
            (
                (259.763_977_329_068_27, 3.498_011_821_003_166e-9),
                (428.434_392_836_363_7, -1.823_352_145_355_240_3e-8),
            ),
            (
                (3.498_011_821_003_166e-9, 173.175_984_886_045_5),
                (-1.823_352_145_355_240_3e-8, 285.769_338_350_767_27),
            ),
            (
                (-9.959_609_960_758_264e17, 8.978_693_833_541_094e16),
                (9.959_609_960_758_272e17, -8.978_693_833_541_069e16),
            ),
            (
                (6.892_869_147_171_718e17, 7.244_884_741_662_1e17),
                (436.760_178_086_964_7, 112.205_453_614_442_96),
            ),
            (
                (-9_405_451_283_133_458.0, -3_396_687_527_665_783.0),
                (9_405_451_283_133_518.0, 3_396_687_527_666_472.0),
            ),
        ];
        for (o, e) in cases {
            let (fixed, float) = both_walks(&g, o, e);
            assert_eq!(fixed.len(), float.len(), "{o:?} -> {e:?}");
            assert_eq!(fixed.first(), float.first(), "{o:?} -> {e:?}");
            assert_eq!(fixed.last(), float.last(), "{o:?} -> {e:?}");
        }
        // Many of the kind: starts within 1e-7 of the bottom and left
        // borders leaving through them, and crossings from far away.
        let mut uniform = crate::uniform_source(0x6a09_e667_f3bc_c909u64);
        let tall = GridMap::unknown((1 << 24) - 1, 3, 1.0, Pose2D::default());
        for _ in 0..50_000 {
            let (x, d) = (uniform(0.0, 600.0), uniform(0.0, 1e-7));
            let (run, drop) = (uniform(-300.0, 300.0), uniform(1e-9, 1e-6));
            both_walks(&g, (x, d), (x + run, -drop));
            both_walks(&g, (d, x * 0.6), (-drop, x * 0.6 + run));
            let scale = 10f64.powf(uniform(6.0, 19.0));
            let angle = uniform(0.0, std::f64::consts::TAU);
            let (c, s) = (angle.cos() * scale, angle.sin() * scale);
            let mid = (uniform(0.0, 600.0), uniform(0.0, 400.0));
            both_walks(&g, (mid.0 - c, mid.1 - s), (mid.0 + c, mid.1 + s));
        }
        // A map 2²⁴ − 1 cells long, crossed from far off: few, each walk
        // is the whole map.
        for _ in 0..6 {
            let scale = 10f64.powf(uniform(8.0, 19.0));
            let (c, s) = (scale, uniform(-1.0, 1.0) * scale * 1e-7);
            let mid = (uniform(0.0, 16_777_215.0), uniform(0.0, 3.0));
            both_walks(&tall, (mid.0 - c, mid.1 - s), (mid.0 + c, mid.1 + s));
        }
    }

    #[test]
    fn a_map_too_large_for_fixed_point_is_walked_in_floating_point() {
        assert_eq!(fraction_bits(600), Some(25));
        assert_eq!(fraction_bits((1 << 24) - 1), Some(18));
        assert_eq!(fraction_bits(1 << 24), None);
        let g = GridMap::unknown(1 << 24, 1, 1.0, Pose2D::default());
        let mut walked = Vec::new();
        g.walk_segment((3.5, 0.5), (0.2, 0.7), |c, _| walked.push(c));
        assert_eq!(walked, [(3, 0), (2, 0), (1, 0), (0, 0)]);
    }

    #[test]
    fn walking_a_segment_visits_the_cells_on_it_in_order() {
        // A rotated, offset map; segments from on and off it, some
        // crossing it, some missing it.
        let g = GridMap::unknown(37, 23, 0.05, Pose2D::new(-1.3, 2.1, 0.4));
        let mut uniform = crate::uniform_source(0x9e37_79b9_7f4a_7c15u64);
        let mut crossing = 0;
        for _ in 0..20_000 {
            let from = (uniform(-3.0, 2.0), uniform(0.5, 5.0));
            let to = (uniform(-3.0, 2.0), uniform(0.5, 5.0));
            let expected = g.cells_on_segment(from, to);
            let mut walked = Vec::new();
            g.walk_segment(g.to_grid(from.0, from.1), g.to_grid(to.0, to.1), |c, i| {
                assert_eq!(i, c.1 * g.width + c.0);
                walked.push(c);
            });
            assert_eq!(walked, expected, "{from:?} -> {to:?}");
            crossing += usize::from(!walked.is_empty());
        }
        assert!(crossing > 5_000, "{crossing} segments touched the map");
        // Along a row and a column, and a point.
        let o = (3.5, 4.5);
        let mut along = Vec::new();
        g.walk_segment(o, (9.5, 4.5), |c, _| along.push(c));
        assert_eq!(along, (3..=9).map(|c| (c, 4)).collect::<Vec<_>>());
        along.clear();
        g.walk_segment(o, (3.5, 0.2), |c, _| along.push(c));
        assert_eq!(along, [(3, 4), (3, 3), (3, 2), (3, 1), (3, 0)]);
        along.clear();
        g.walk_segment(o, o, |c, _| along.push(c));
        assert_eq!(along, [(3, 4)]);
        g.walk_segment((f64::NAN, 1.0), o, |_, _| panic!("not a segment"));
    }

    #[test]
    fn a_ray_cast_on_the_map_stops_at_the_first_blocked_cell() {
        let g = corridor();
        // From x = 0 (cell 2) east: the wall cell 7 begins at x = -1 + 3.5.
        let t = g.raycast(0.0, 1.2, 0.0, 20.0, 50).unwrap();
        assert!((t - 2.5).abs() < 1e-12, "{t}");
        assert_eq!(g.raycast(0.0, 1.2, 0.0, 2.0, 50), None);
        // West: the map's edge at x = -1 blocks.
        let t = g.raycast(0.0, 1.2, std::f64::consts::PI, 20.0, 50).unwrap();
        assert!((t - 1.0).abs() < 1e-9, "{t}");
        // Inside the wall: 0. NaN: nothing, never a panic.
        assert_eq!(g.raycast(2.7, 1.2, 0.0, 5.0, 50), Some(0.0));
        assert_eq!(g.raycast(f64::NAN, 1.2, 0.0, 5.0, 50), None);
    }

    #[test]
    fn a_segment_visits_the_cells_it_crosses_in_order() {
        let g = corridor();
        let cells = g.cells_on_segment((-0.9, 0.1), (0.4, 0.1));
        assert_eq!(cells, [(0, 0), (1, 0), (2, 0)]);
        let diag = g.cells_on_segment((-0.9, 0.1), (0.9, 1.9));
        assert_eq!(diag.first(), Some(&(0, 0)));
        assert_eq!(diag.last(), Some(&(3, 3)));
        // Consecutive cells are neighbours.
        for w in diag.windows(2) {
            let d = (w[0].0 as i64 - w[1].0 as i64).abs() + (w[0].1 as i64 - w[1].1 as i64).abs();
            assert_eq!(d, 1, "{diag:?}");
        }
        // Off the map entirely: nothing.
        assert!(g.cells_on_segment((50.0, 50.0), (60.0, 60.0)).is_empty());
    }

    #[test]
    fn a_grid_that_is_not_one_is_refused() {
        let o = Pose2D::default();
        assert!(matches!(
            GridMap::new(3, 2, 0.05, o, vec![0; 5]),
            Err(GridError::CellCount { expected: 6, .. })
        ));
        assert!(matches!(
            GridMap::new(1, 1, -0.05, o, vec![0]),
            Err(GridError::Resolution(_))
        ));
        assert!(matches!(
            GridMap::new(1, 1, f64::NAN, o, vec![0]),
            Err(GridError::Resolution(_))
        ));
        let nan = Pose2D {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        };
        assert!(matches!(
            GridMap::new(1, 1, 0.05, nan, vec![0]),
            Err(GridError::Origin(..))
        ));
        assert!(matches!(
            GridMap::new(1, 1, 0.05, o, vec![101]),
            Err(GridError::Value {
                index: 0,
                value: 101
            })
        ));
        // No cells, but a side of billions: every per-row buffer of a
        // distance transform would be that long.
        for (w, h) in [(usize::MAX, 0), (0, 4_000_000_000), (0, 0)] {
            assert!(
                matches!(
                    GridMap::new(w, h, 0.05, o, vec![]),
                    Err(GridError::Empty { .. })
                ),
                "{w} x {h}"
            );
        }
        assert!(GridMap::new(2, 1, 0.05, o, vec![UNKNOWN, 100]).is_ok());
    }

    #[test]
    fn world_and_cell_coordinates_round_trip() {
        let m = GridMap::unknown(40, 20, 0.05, Pose2D::new(-1.0, -0.5, 0.0));
        let cell = m.world_to_cell(0.03, 0.26).unwrap();
        assert_eq!(cell, (20, 15));
        let (x, y) = m.cell_to_world(cell);
        assert!((x - 0.025).abs() < 1e-12 && (y - 0.275).abs() < 1e-12);
        assert_eq!(m.world_to_cell(-1.01, 0.0), None);
        assert_eq!(m.world_to_cell(1.0, 0.0), None);
    }

    #[test]
    fn unknown_and_off_map_cells_block() {
        let mut m = GridMap::unknown(2, 1, 1.0, Pose2D::default());
        m.set((0, 0), FREE);
        assert!(!m.is_blocked((0, 0), 50));
        assert!(m.is_blocked((1, 0), 50));
        assert!(m.is_blocked((5, 0), 50));
    }
}
