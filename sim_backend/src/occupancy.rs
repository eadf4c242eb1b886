//! The static part of the world as a grid: which cells are walls, how far
//! every cell is from the nearest wall, and rays cast through it.
//!
//! A ray's hit is exactly the first wall cell it enters, as grid traversal
//! (Amanatides & Woo's DDA) would find it, but the ray does not visit every
//! cell. Free space is covered by axis-aligned rectangles of free cells,
//! and every free cell knows two that contain it: one grown from its row's
//! free run, one from its column's. A ray leaves the current cell's
//! rectangle in one slab test, so a 12 m beam down a corridor costs one
//! step instead of 240. Where walls are irregular and rectangles small, the
//! ray instead jumps by the clearance of an exact Euclidean distance
//! transform, whichever goes further; neither can skip a wall.
//!
//! One case is not exact: a ray that runs along a cell boundary, its
//! direction within rounding (1e-16) of an axis, may be counted on either
//! side of that boundary, and so hit the wall face it grazes where plain
//! traversal passes beside it (54 of 40 000 such casts in
//! `tests/hostile_cases.rs`, ignored there as open). Every cast ends: cells
//! only advance along each axis, and a ray whose leaps make too little
//! progress finishes by plain traversal.

use interfaces::maps::GridMap;

/// Cells with occupancy above this are walls.
const WALL: i8 = 50;

/// The rectangle index of a wall cell.
const NO_RECT: u32 = u32::MAX;

/// The rectangle index of a free cell whose rectangle has fewer than
/// [`LEAP_CELLS`] cells, too few to be worth leaping: rays step through
/// such cells one at a time. It indexes [`NOWHERE`].
const SMALL_RECT: u32 = 0;
const LEAP_CELLS: usize = 16;

/// How far a free rectangle grows from its seed run, in lines: far enough
/// that corridors and rooms are one leap, bounded so building stays linear.
const MAX_GROWTH: usize = 512;

/// Bounds that every ray "leaves" far behind its start, so that the other
/// rectangle or the clearance always wins over a small rectangle.
const NOWHERE: [f32; 4] = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];

/// What a ray needs to know of one cell, together so that a step costs one
/// cache line.
#[derive(Debug, Clone, Copy)]
struct Cell {
    /// The free rectangle grown from this cell's row run, or [`NO_RECT`].
    row_rect: u32,
    /// The free rectangle grown from this cell's column run.
    col_rect: u32,
    /// Distance from the cell centre to the nearest wall cell centre, in cells.
    clearance: f32,
}

/// A wall grid with its free rectangles and distance transform.
#[derive(Debug, Clone)]
pub struct Occupancy {
    width: usize,
    height: usize,
    resolution: f64,
    /// The map frame's origin and heading, as (x, y, cos, sin), so that a
    /// transform costs no trigonometry.
    frame: (f64, f64, f64, f64),
    cells: Vec<Cell>,
    /// One bit per cell, set for walls: what a ray asks of the cell it
    /// enters, in an array small enough to stay in the first-level cache
    /// (30 KB for the office), while `cells` is 2.9 MB.
    wall_bits: Vec<u64>,
    /// Free rectangles as cell-boundary coordinates `[x0, y0, x1, y1]`: the
    /// cells `x0 ≤ c < x1`, `y0 ≤ r < y1`.
    rects: Vec<[f32; 4]>,
    /// Closed regions, as cell-boundary coordinates `[x0, y0, x1, y1]`.
    regions: Vec<[f64; 4]>,
}

/// Where a ray `p + t·d` is between the two lines `lo` and `hi` of one
/// axis: the parameter interval, or `None` when it never is. A ray along
/// the axis is between them when `lo ≤ p < hi` (cells are half-open).
fn slab(p: f64, d: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    if d == 0.0 {
        return (lo <= p && p < hi).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (a, b) = ((lo - p) / d, (hi - p) / d);
    Some((a.min(b), a.max(b)))
}

/// A rectangle of cells, inclusive: (col0, row0, col1, row1).
pub type CellRect = (usize, usize, usize, usize);

/// What the world makes of the map's unknown cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UnknownCells {
    /// Solid, as the unmapped surroundings of a real robot are: it can
    /// neither drive nor see into them. The default.
    #[default]
    Blocked,
    /// Open space.
    Free,
}

impl Occupancy {
    /// The walls of `grid` (its unknown cells blocked), plus the extra wall
    /// rectangles `closed`.
    pub fn new(grid: &GridMap, closed: &[CellRect]) -> Self {
        Self::with_unknown(grid, closed, UnknownCells::Blocked)
    }

    /// [`Occupancy::new`], with unknown cells as `unknown` says.
    ///
    /// Memory: 12 bytes per cell to keep (the rectangles and clearance of
    /// [`Cell`]) and one bit for the wall mask; building needs about 10
    /// bytes per cell more, briefly. Closed regions are not baked in but
    /// kept beside the grid (see [`Occupancy::set_regions`]), so closing
    /// and opening one costs nothing like a rebuild.
    pub fn with_unknown(grid: &GridMap, closed: &[CellRect], unknown: UnknownCells) -> Self {
        let (w, h) = (grid.width, grid.height);
        let blocked_unknown = unknown == UnknownCells::Blocked;
        let walls: Vec<bool> = grid
            .cells
            .iter()
            .map(|&v| v > WALL || (v < 0 && blocked_unknown))
            .collect();
        let mut cells = vec![
            Cell {
                row_rect: NO_RECT,
                col_rect: NO_RECT,
                clearance: 0.0,
            };
            w * h
        ];
        distance_transform_into(&walls, w, h, &mut cells);
        let mut rects = vec![NOWHERE];
        free_rectangles(&walls, w, h, false, &mut rects, &mut cells);
        free_rectangles(&walls, w, h, true, &mut rects, &mut cells);
        let mut wall_bits = vec![0u64; (w * h).div_ceil(64)];
        for (i, _) in walls.iter().enumerate().filter(|(_, &b)| b) {
            wall_bits[i / 64] |= 1 << (i % 64);
        }
        let mut occ = Self {
            width: w,
            height: h,
            resolution: grid.resolution,
            frame: (
                grid.origin.x,
                grid.origin.y,
                grid.origin.theta.cos(),
                grid.origin.theta.sin(),
            ),
            cells,
            wall_bits,
            rects,
            regions: Vec::new(),
        };
        occ.set_regions(closed);
        occ
    }

    /// Replaces the closed regions: rectangles of cells that count as walls
    /// on top of the map's own. Rays and discs test them exactly, beside
    /// the grid, so this is as cheap as the list is short.
    pub fn set_regions(&mut self, closed: &[CellRect]) {
        self.regions = closed
            .iter()
            .map(|&(c0, r0, c1, r1)| {
                let (c1, r1) = (
                    c1.min(self.width.saturating_sub(1)),
                    r1.min(self.height.saturating_sub(1)),
                );
                [c0 as f64, r0 as f64, (c1 + 1) as f64, (r1 + 1) as f64]
            })
            .collect();
    }

    /// The first entry (in cells along the ray from grid point `o` along
    /// `d`) into a closed region, if one comes within `max_c`.
    fn region_hit(&self, ox: f64, oy: f64, dx: f64, dy: f64, max_c: f64) -> Option<f64> {
        let mut best: Option<f64> = None;
        for b in &self.regions {
            let Some((t0, t1)) = slab(ox, dx, b[0], b[2]).and_then(|(a0, a1)| {
                slab(oy, dy, b[1], b[3]).map(|(c0, c1)| (a0.max(c0), a1.min(c1)))
            }) else {
                continue;
            };
            let t = t0.max(0.0);
            if t < t1 && t <= max_c && best.is_none_or(|x| t < x) {
                best = Some(t);
            }
        }
        best
    }

    /// The nearer of a grid result and a closed region's.
    #[inline]
    /// Where a ray from the grid point `(ox, oy)` on the map, along the
    /// grid direction `(dx, dy)`, leaves the map, in cells, if within
    /// `max_c`. The world ends at the map's edge: a robot that reaches it
    /// collides ([`Occupancy::disc_hits_wall`]), so the lidar sees it too.
    /// A Nav2 map open to its edge (the warehouse's lower one) was an
    /// invisible wall: a robot 0.13 m off in its estimate drove into it
    /// with nothing on its lidar to stop it.
    fn edge_hit(&self, ox: f64, oy: f64, dx: f64, dy: f64, max_c: f64) -> Option<f64> {
        let (w, h) = (self.width as f64, self.height as f64);
        if !(ox >= 0.0 && oy >= 0.0 && ox < w && oy < h) {
            return None;
        }
        let exit = |o: f64, d: f64, side: f64| {
            if d > 0.0 {
                (side - o) / d
            } else if d < 0.0 {
                -o / d
            } else {
                f64::INFINITY
            }
        };
        let t = exit(ox, dx, w).min(exit(oy, dy, h));
        (t.is_finite() && t <= max_c).then_some(t)
    }

    fn with_regions(
        &self,
        grid: Option<f64>,
        ox: f64,
        oy: f64,
        dx: f64,
        dy: f64,
        max_c: f64,
    ) -> Option<f64> {
        if self.regions.is_empty() {
            return grid;
        }
        match (grid, self.region_hit(ox, oy, dx, dy, max_c)) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn in_region(&self, c: i64, r: i64) -> bool {
        let (x, y) = (c as f64 + 0.5, r as f64 + 0.5);
        self.regions
            .iter()
            .any(|b| x > b[0] && x < b[2] && y > b[1] && y < b[3])
    }

    /// True when the cell at index `i` (row-major) is a wall.
    #[inline(always)]
    fn is_wall(&self, i: usize) -> bool {
        self.wall_bits[i / 64] & (1 << (i % 64)) != 0
    }

    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The map-frame point in cell units of the grid frame.
    #[inline]
    fn to_grid(&self, x: f64, y: f64) -> (f64, f64) {
        let (ox, oy, c, s) = self.frame;
        let (dx, dy) = (x - ox, y - oy);
        (
            (c * dx + s * dy) / self.resolution,
            (-s * dx + c * dy) / self.resolution,
        )
    }

    /// True when the map-frame point lies on the map.
    pub fn on_map(&self, x: f64, y: f64) -> bool {
        let (gx, gy) = self.to_grid(x, y);
        gx >= 0.0 && gy >= 0.0 && gx < self.width as f64 && gy < self.height as f64
    }

    #[inline]
    fn wall(&self, c: i64, r: i64) -> bool {
        c >= 0
            && r >= 0
            && (c as usize) < self.width
            && (r as usize) < self.height
            && (self.is_wall(r as usize * self.width + c as usize) || self.in_region(c, r))
    }

    /// The cell rectangle covering the map-frame axis-aligned box, clipped
    /// to the map; `None` when it misses the map entirely. On a map whose
    /// origin is turned, all four corners are taken into the grid frame, so
    /// the rectangle covers the box (exactly, for quarter turns).
    pub fn cell_rect(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<CellRect> {
        let corners = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)].map(|(x, y)| self.to_grid(x, y));
        let a = corners.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
        let b = corners.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
        let c = corners
            .iter()
            .map(|c| c.0)
            .fold(f64::NEG_INFINITY, f64::max);
        let d = corners
            .iter()
            .map(|c| c.1)
            .fold(f64::NEG_INFINITY, f64::max);
        // Rounding a quarter turn's corner by 1e-15 must not add a cell.
        let eps = 1e-9;
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64 - 1.0) as usize;
        if !(a.is_finite() && b.is_finite() && c.is_finite() && d.is_finite())
            || c < 0.0
            || d < 0.0
            || a >= self.width as f64
            || b >= self.height as f64
        {
            return None;
        }
        Some((
            clamp(a + eps, self.width),
            clamp(b + eps, self.height),
            clamp(c - eps, self.width),
            clamp(d - eps, self.height),
        ))
    }

    /// True when a disc of radius `r` at the map-frame point overlaps a wall
    /// cell or leaves the map.
    pub fn disc_hits_wall(&self, x: f64, y: f64, r: f64) -> bool {
        let (gx, gy) = self.to_grid(x, y);
        let rc = r / self.resolution;
        if gx - rc < 0.0
            || gy - rc < 0.0
            || gx + rc > self.width as f64
            || gy + rc > self.height as f64
        {
            return true;
        }
        // A closed region: the distance from the centre to its rectangle.
        for b in &self.regions {
            let ex = (b[0] - gx).max(gx - b[2]).max(0.0);
            let ey = (b[1] - gy).max(gy - b[3]).max(0.0);
            if ex.hypot(ey) < rc {
                return true;
            }
        }
        let (c, row) = (gx.floor() as usize, gy.floor() as usize);
        // Every wall cell is at least clearance − √2 cells from any point of this cell.
        if f64::from(self.cells[row * self.width + c].clearance) - std::f64::consts::SQRT_2 > rc {
            return false;
        }
        let (c0, c1) = ((gx - rc).floor() as i64, (gx + rc).floor() as i64);
        let (r0, r1) = ((gy - rc).floor() as i64, (gy + rc).floor() as i64);
        for rr in r0..=r1 {
            for cc in c0..=c1 {
                if self.wall(cc, rr) {
                    let ex = (gx - (cc as f64 + 0.5)).abs() - 0.5;
                    let ey = (gy - (rr as f64 + 0.5)).abs() - 0.5;
                    if ex.max(0.0).hypot(ey.max(0.0)) < rc {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Distance in metres along the ray from the map-frame point `(x, y)` at
    /// heading `theta` to the first wall cell, if one lies within `max`.
    pub fn ray(&self, x: f64, y: f64, theta: f64, max: f64) -> Option<f64> {
        let (s, c) = theta.sin_cos();
        self.ray_dir(x, y, c, s, max)
    }

    /// [`Occupancy::ray`] along the unit map-frame direction `(ux, uy)`.
    pub fn ray_dir(&self, x: f64, y: f64, ux: f64, uy: f64, max: f64) -> Option<f64> {
        let (ox, oy) = self.to_grid(x, y);
        let (_, _, c, s) = self.frame;
        let max_c = max / self.resolution;
        let (dx, dy) = (c * ux + s * uy, -s * ux + c * uy);
        let grid = match self.start_lane(dx, dy, ox, oy) {
            Ok(mut lane) => loop {
                if let Some(hit) = self.lane_step(&mut lane, ox, oy, max_c) {
                    break hit;
                }
            },
            Err(done) => done,
        };
        let grid = grid.or_else(|| self.edge_hit(ox, oy, dx, dy, max_c));
        self.with_regions(grid, ox, oy, dx, dy, max_c)
            .map(|t| t * self.resolution)
    }

    /// [`Occupancy::ray_dir`] for many directions from one point at once,
    /// with the same results. The rays advance together, one step each in
    /// turn: a ray's steps depend on each other through memory loads, but
    /// different rays' do not, so the processor overlaps them.
    pub fn rays_from(
        &self,
        x: f64,
        y: f64,
        dirs: &[(f64, f64)],
        max: f64,
        out: &mut Vec<Option<f64>>,
    ) {
        const LANES: usize = 8;
        out.clear();
        out.resize(dirs.len(), None);
        let (ox, oy) = self.to_grid(x, y);
        let (_, _, c, s) = self.frame;
        let max_c = max / self.resolution;
        for (chunk_no, chunk) in dirs.chunks(LANES).enumerate() {
            let mut lanes = [Lane::default(); LANES];
            let mut active = 0usize;
            for (k, &(ux, uy)) in chunk.iter().enumerate() {
                match self.start_lane(c * ux + s * uy, -s * ux + c * uy, ox, oy) {
                    Ok(lane) => {
                        lanes[k] = lane;
                        active |= 1 << k;
                    }
                    Err(done) => out[chunk_no * LANES + k] = done,
                }
            }
            while active != 0 {
                let mut bits = active;
                while bits != 0 {
                    let k = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    if let Some(result) = self.lane_step(&mut lanes[k], ox, oy, max_c) {
                        out[chunk_no * LANES + k] = result;
                        active &= !(1 << k);
                    }
                }
            }
        }
        // Results are in cells so far; closed regions, then metres.
        for (k, &(ux, uy)) in dirs.iter().enumerate() {
            let (dx, dy) = (c * ux + s * uy, -s * ux + c * uy);
            let grid = out[k].or_else(|| self.edge_hit(ox, oy, dx, dy, max_c));
            out[k] = self
                .with_regions(grid, ox, oy, dx, dy, max_c)
                .map(|t| t * self.resolution);
        }
    }

    /// A ray from the grid point `(ox, oy)` along the grid direction
    /// `(dx, dy)`, or its result when it ends where it starts: off the map,
    /// or inside a wall.
    #[inline(always)]
    fn start_lane(&self, dx: f64, dy: f64, ox: f64, oy: f64) -> Result<Lane, Option<f64>> {
        if !(ox >= 0.0 && oy >= 0.0 && ox < self.width as f64 && oy < self.height as f64) {
            return Err(None);
        }
        let (c, r) = (ox as i64, oy as i64);
        if self.is_wall(r as usize * self.width + c as usize) {
            return Err(Some(0.0));
        }
        // With no x motion the exit through an x face must never come; the
        // far face is strictly ahead of `ox` in its own cell, and a positive
        // distance times +∞ is +∞.
        let reciprocal = |d: f64| if d == 0.0 { f64::INFINITY } else { 1.0 / d };
        Ok(Lane {
            dx,
            dy,
            inv_dx: reciprocal(dx),
            inv_dy: reciprocal(dy),
            x_face: if dx < 0.0 { 0 } else { 2 },
            y_face: if dy < 0.0 { 1 } else { 3 },
            t: 0.0,
            c,
            r,
            dda: false,
            sx: if dx > 0.0 { 1 } else { -1 },
            sy: if dy > 0.0 { 1 } else { -1 },
            tdx: 1.0 / dx.abs(),
            tdy: 1.0 / dy.abs(),
            tmx: 0.0,
            tmy: 0.0,
            leaps: 0,
            walk_only: false,
        })
    }

    /// The ray parameter at which the ray leaves rectangle `k`, and whether
    /// it leaves through an x face.
    #[inline(always)]
    fn exit(&self, l: &Lane, k: u32, ox: f64, oy: f64) -> (f64, bool) {
        let b = self.rects[k as usize];
        let tx = (f64::from(b[l.x_face]) - ox) * l.inv_dx;
        let ty = (f64::from(b[l.y_face]) - oy) * l.inv_dy;
        if tx < ty {
            (tx, true)
        } else {
            (ty, false)
        }
    }

    /// One step of a ray; `Some` when the ray is finished, with its hit
    /// distance in cells.
    ///
    /// A leaping ray takes whichever goes further: leaving the larger of
    /// its cell's rectangles, or jumping by the cell's clearance. Where
    /// neither goes beyond the cell (next to irregular walls) it steps cell
    /// by cell instead, which is cheaper there, and leaps again from the
    /// first cell that offers a worthwhile rectangle or clearance.
    #[inline(always)]
    fn lane_step(&self, l: &mut Lane, ox: f64, oy: f64, max_c: f64) -> Option<Option<f64>> {
        if l.dda {
            return self.dda_step(l, max_c);
        }
        l.leaps += 1;
        if l.leaps > self.leap_budget() {
            // Leaps that make too little progress (rounding at cell
            // boundaries can cancel one leap with the next): finish by plain
            // traversal, which enters a new cell on every step.
            self.walk_from_here(l, ox, oy, true);
            return self.dda_step(l, max_c);
        }
        let cell = self.cells[l.r as usize * self.width + l.c as usize];
        let (ta, xa) = self.exit(l, cell.row_rect, ox, oy);
        let (tb, xb) = self.exit(l, cell.col_rect, ox, oy);
        let (t_rect, through_x, k) = if ta >= tb {
            (ta, xa, cell.row_rect)
        } else {
            (tb, xb, cell.col_rect)
        };
        // Every wall cell is at least clearance − √2 cells from any point
        // of this cell, so a jump of clearance − 1.5 cannot reach one.
        let t_jump = l.t + f64::from(cell.clearance) - 1.5;
        if t_jump > t_rect && t_jump > l.t {
            if t_jump > max_c {
                return Some(None);
            }
            l.t = t_jump;
            let (px, py) = (ox + l.dx * t_jump, oy + l.dy * t_jump);
            if !(px >= 0.0 && py >= 0.0 && px < self.width as f64 && py < self.height as f64) {
                return Some(None);
            }
            (l.c, l.r) = l.forward(px as i64, py as i64);
            return None;
        }
        if k == SMALL_RECT {
            // Nothing here leaps beyond this cell: walk from the current point.
            self.walk_from_here(l, ox, oy, false);
            return self.dda_step(l, max_c);
        }
        let t = t_rect.max(l.t);
        if t > max_c {
            return Some(None);
        }
        let b = self.rects[k as usize];
        // The cell just across the exit face, at the exit point, clamped to
        // the face so that rounding cannot pick a cell beside it.
        let (c, r) = if through_x {
            let c = if l.x_face == 0 {
                b[0] as i64 - 1
            } else {
                b[2] as i64
            };
            (c, truncate_into(oy + l.dy * t, b[1], b[3]))
        } else {
            let r = if l.y_face == 1 {
                b[1] as i64 - 1
            } else {
                b[3] as i64
            };
            (truncate_into(ox + l.dx * t, b[0], b[2]), r)
        };
        let (c, r) = l.forward(c, r);
        if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
            return Some(None);
        }
        if self.is_wall(r as usize * self.width + c as usize) {
            return Some(Some(t));
        }
        l.t = t;
        l.c = c;
        l.r = r;
        None
    }

    /// How many leaps a ray may take before it walks instead: far more than
    /// any ray needs (each honest leap enters a new rectangle or jumps at
    /// least a fraction of a cell), few enough to bound a cast.
    #[inline(always)]
    fn leap_budget(&self) -> u32 {
        u32::try_from(4 * (self.width + self.height) + 64).unwrap_or(u32::MAX)
    }

    /// Switches the ray to cell-by-cell traversal from its current point;
    /// `for_good` keeps it there to the end.
    #[inline(always)]
    fn walk_from_here(&self, l: &mut Lane, ox: f64, oy: f64, for_good: bool) {
        let (px, py) = (ox + l.dx * l.t, oy + l.dy * l.t);
        // Never behind the current point, even where rounding puts the
        // point a hair outside its cell.
        l.tmx = first_crossing(px, l.c, l.dx, l.tdx).max(0.0);
        l.tmy = first_crossing(py, l.r, l.dy, l.tdy).max(0.0);
        l.dda = true;
        l.walk_only |= for_good;
    }

    /// One cell of grid traversal: `l.tmx` and `l.tmy` are the distances
    /// from `l.t` to the next x and y cell boundaries.
    #[inline(always)]
    fn dda_step(&self, l: &mut Lane, max_c: f64) -> Option<Option<f64>> {
        let t_enter = if l.tmx < l.tmy {
            l.c += l.sx;
            let e = l.tmx;
            l.tmx += l.tdx;
            e
        } else {
            l.r += l.sy;
            let e = l.tmy;
            l.tmy += l.tdy;
            e
        };
        if l.t + t_enter > max_c
            || l.c < 0
            || l.r < 0
            || l.c >= self.width as i64
            || l.r >= self.height as i64
        {
            return Some(None);
        }
        let i = l.r as usize * self.width + l.c as usize;
        if self.is_wall(i) {
            return Some(Some(l.t + t_enter));
        }
        let cell = self.cells[i];
        if !l.walk_only
            && (cell.row_rect != SMALL_RECT || cell.col_rect != SMALL_RECT || cell.clearance > 4.0)
        {
            // The ray stands on this cell's boundary, so in it: leap again.
            l.t += t_enter;
            l.dda = false;
        }
        None
    }
}

/// Distance along the ray from coordinate `p` (in cell `cell`) to the first
/// cell boundary it crosses on that axis, given the direction component `d`
/// and `td = 1/|d|`.
#[inline(always)]
fn first_crossing(p: f64, cell: i64, d: f64, td: f64) -> f64 {
    if d > 0.0 {
        (cell as f64 + 1.0 - p) * td
    } else if d < 0.0 {
        (p - cell as f64) * td
    } else {
        f64::INFINITY
    }
}

/// The cell index of coordinate `v`, clamped to the cells `lo ≤ i < hi`.
/// Truncation stands in for `floor`, which is a library call without
/// SSE 4.1: they differ only below zero, and `lo` is never below zero.
#[inline(always)]
fn truncate_into(v: f64, lo: f32, hi: f32) -> i64 {
    (v as i64).clamp(lo as i64, hi as i64 - 1)
}

/// The state of one ray in [`Occupancy::rays_from`], in grid cells.
#[derive(Debug, Clone, Copy, Default)]
struct Lane {
    dx: f64,
    dy: f64,
    /// `1/dx`, or +∞ when `dx` is zero.
    inv_dx: f64,
    inv_dy: f64,
    /// Which rectangle bound the ray leaves through on each axis: 0 or 2
    /// (the low or high x), 1 or 3 (y).
    x_face: usize,
    y_face: usize,
    /// How far along the ray it has come: the point `o + t·d` lies in the
    /// free cell `(c, r)`.
    t: f64,
    c: i64,
    r: i64,
    /// Walking cell by cell, with the grid traversal state below.
    dda: bool,
    sx: i64,
    sy: i64,
    /// `1/|dx|` and `1/|dy|`: the ray length per cell on each axis.
    tdx: f64,
    tdy: f64,
    tmx: f64,
    tmy: f64,
    /// Leaps taken, against [`Occupancy::leap_budget`].
    leaps: u32,
    /// Walking to the end: the leaps ran out.
    walk_only: bool,
}

impl Lane {
    /// The cell `(c, r)`, but never behind the current cell on either axis.
    /// A ray's cells advance monotonically along each axis (by the signs
    /// of its direction); a point computed on a cell boundary can round to
    /// the cell behind it, and stepping back there could undo the step just
    /// made, for ever.
    #[inline(always)]
    fn forward(&self, c: i64, r: i64) -> (i64, i64) {
        let c = if self.dx > 0.0 {
            c.max(self.c)
        } else if self.dx < 0.0 {
            c.min(self.c)
        } else {
            self.c
        };
        let r = if self.dy > 0.0 {
            r.max(self.r)
        } else if self.dy < 0.0 {
            r.min(self.r)
        } else {
            self.r
        };
        (c, r)
    }
}

/// Covers the free cells with rectangles and appends them to `rects`: each
/// maximal free run of a row (of a column, when `by_column`) grown across
/// neighbouring rows (columns) as far as they are free along the whole
/// run. Returns each cell's rectangle index: [`NO_RECT`] for walls,
/// [`SMALL_RECT`] where the rectangle would be small.
fn free_rectangles(
    walls: &[bool],
    w: usize,
    h: usize,
    by_column: bool,
    rects: &mut Vec<[f32; 4]>,
    cells: &mut [Cell],
) {
    // Lines are rows, or columns when `by_column`; `at(line, pos)` reads a cell.
    let (lines, len) = if by_column { (w, h) } else { (h, w) };
    let at = |line: usize, pos: usize| {
        if by_column {
            walls[pos * w + line]
        } else {
            walls[line * w + pos]
        }
    };
    // Walls per line, as prefix sums, so that a span is tested in O(1).
    let mut prefix = vec![0u32; lines * (len + 1)];
    for line in 0..lines {
        let row = &mut prefix[line * (len + 1)..(line + 1) * (len + 1)];
        for pos in 0..len {
            row[pos + 1] = row[pos] + u32::from(at(line, pos));
        }
    }
    let span_free = |line: usize, a: usize, b: usize| {
        let row = &prefix[line * (len + 1)..(line + 1) * (len + 1)];
        row[b + 1] == row[a]
    };
    for line in 0..lines {
        let mut pos = 0;
        while pos < len {
            if at(line, pos) {
                pos += 1;
                continue;
            }
            let a = pos;
            while pos < len && !at(line, pos) {
                pos += 1;
            }
            let b = pos - 1;
            // Grown at most MAX_GROWTH lines each way: on a long narrow
            // map every short run could otherwise grow across all the
            // others, quadratic in the long side.
            let mut lo = line;
            while lo > 0 && line - lo < MAX_GROWTH && span_free(lo - 1, a, b) {
                lo -= 1;
            }
            let mut hi = line;
            while hi + 1 < lines && hi - line < MAX_GROWTH && span_free(hi + 1, a, b) {
                hi += 1;
            }
            let k = if (b + 1 - a) * (hi + 1 - lo) < LEAP_CELLS {
                SMALL_RECT
            } else {
                rects.len() as u32
            };
            if k != SMALL_RECT {
                rects.push(if by_column {
                    [lo as f32, a as f32, (hi + 1) as f32, (b + 1) as f32]
                } else {
                    [a as f32, lo as f32, (b + 1) as f32, (hi + 1) as f32]
                });
            }
            for p in a..=b {
                let cell = &mut cells[if by_column {
                    p * w + line
                } else {
                    line * w + p
                }];
                if by_column {
                    cell.col_rect = k;
                } else {
                    cell.row_rect = k;
                }
            }
        }
    }
}

/// The cells' clearance: the exact Euclidean distance transform, written
/// straight into the cells (the squared distances wait in the same fields
/// between its passes).
fn distance_transform_into(walls: &[bool], w: usize, h: usize, cells: &mut [Cell]) {
    interfaces::maps::distance::distance_transform_in(
        walls,
        w,
        h,
        cells,
        |c| c.clearance,
        |c, d| c.clearance = d,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::geometry::Pose2D;
    use interfaces::maps::{FREE, OCCUPIED};

    fn room() -> GridMap {
        // 10 m × 6 m at 5 cm with a one-cell wall all round.
        let mut g = GridMap::unknown(200, 120, 0.05, Pose2D::new(-1.0, -2.0, 0.0));
        for r in 0..120 {
            for c in 0..200 {
                let edge = r == 0 || c == 0 || r == 119 || c == 199;
                g.set((c, r), if edge { OCCUPIED } else { FREE });
            }
        }
        g
    }

    #[test]
    fn rays_stop_at_the_first_wall_cell() {
        let occ = Occupancy::new(&room(), &[]);
        // From (0, 0): the right wall's cell 199 starts at x = -1 + 199·0.05 = 8.95.
        let t = occ.ray(0.0, 0.0, 0.0, 20.0).unwrap();
        assert!((t - 8.95).abs() < 1e-9, "{t}");
        // Up: the top wall cell 119 starts at y = -2 + 119·0.05 = 3.95.
        let t = occ
            .ray(0.0, 0.0, std::f64::consts::FRAC_PI_2, 20.0)
            .unwrap();
        assert!((t - 3.95).abs() < 1e-9, "{t}");
        // Out of range.
        assert_eq!(occ.ray(0.0, 0.0, 0.0, 5.0), None);
        // A diagonal, against brute-force marching in tiny steps.
        for k in 0..50 {
            let theta = 0.1 + k as f64 * 0.12;
            let t = occ.ray(0.3, 0.2, theta, 30.0).unwrap();
            let mut s = 0.0;
            while !occ.wall(
                ((0.3 + 1.0 + s * theta.cos()) / 0.05).floor() as i64,
                ((0.2 + 2.0 + s * theta.sin()) / 0.05).floor() as i64,
            ) {
                s += 1e-4;
            }
            assert!((t - s).abs() < 2e-4, "theta {theta}: {t} vs {s}");
        }
    }

    #[test]
    fn rays_cast_together_equal_rays_cast_alone() {
        let occ = Occupancy::new(&room(), &[]);
        let dirs: Vec<(f64, f64)> = (0..100)
            .map(|k| {
                let a = k as f64 * 0.0631;
                (a.cos(), a.sin())
            })
            .collect();
        let mut out = Vec::new();
        for max in [2.0, 30.0] {
            occ.rays_from(0.3, 0.2, &dirs, max, &mut out);
            for (k, &(ux, uy)) in dirs.iter().enumerate() {
                assert_eq!(
                    out[k],
                    occ.ray_dir(0.3, 0.2, ux, uy, max),
                    "ray {k}, max {max}"
                );
            }
        }
    }

    #[test]
    fn the_lidar_sees_the_maps_open_edge_as_the_wall_a_robot_collides_with() {
        // 4 m × 3 m of free floor, no wall round it (a Nav2 map open to
        // its edge): the robot cannot leave it, and the lidar sees where.
        let mut g = GridMap::unknown(80, 60, 0.05, Pose2D::new(-1.0, -2.0, 0.0));
        g.cells.fill(FREE);
        let occ = Occupancy::new(&g, &[]);
        assert!(occ.disc_hits_wall(-0.9, 0.0, 0.25));
        let west = occ.ray_dir(0.0, 0.0, -1.0, 0.0, 12.0).expect("a return");
        assert!((west - 1.0).abs() < 1e-9, "{west}");
        let mut out = Vec::new();
        occ.rays_from(0.0, 0.0, &[(0.0, 1.0), (0.6, -0.8)], 12.0, &mut out);
        assert!((out[0].expect("north") - 1.0).abs() < 1e-9, "{out:?}");
        assert!((out[1].expect("south-east") - 2.5).abs() < 1e-9, "{out:?}");
        // Beyond the range, nothing.
        assert_eq!(occ.ray_dir(0.0, 0.0, -1.0, 0.0, 0.9), None);
    }

    /// Plain Amanatides & Woo grid traversal, one cell at a time: the
    /// definition the fast casts must reproduce.
    fn dda(occ: &Occupancy, ox: f64, oy: f64, dx: f64, dy: f64, max_c: f64) -> Option<f64> {
        let (mut c, mut r) = (ox.floor() as i64, oy.floor() as i64);
        if occ.wall(c, r) {
            return Some(0.0);
        }
        let (sx, sy) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
        let (tdx, tdy) = (1.0 / dx.abs(), 1.0 / dy.abs());
        let mut tmx = first_crossing(ox, c, dx, tdx);
        let mut tmy = first_crossing(oy, r, dy, tdy);
        loop {
            let t = if tmx < tmy {
                c += sx;
                tmx += tdx;
                tmx - tdx
            } else {
                r += sy;
                tmy += tdy;
                tmy - tdy
            };
            if t > max_c {
                return None;
            }
            // The world ends at the map's edge.
            if c < 0 || r < 0 || c >= occ.width as i64 || r >= occ.height as i64 {
                return Some(t);
            }
            if occ.wall(c, r) {
                return Some(t);
            }
        }
    }

    #[test]
    fn rectangle_and_clearance_jumps_find_the_cell_grid_traversal_finds() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for density in [0.002, 0.02, 0.2] {
            let (w, h) = (150, 90);
            let mut g = GridMap::unknown(w, h, 0.05, Pose2D::new(0.0, 0.0, 0.0));
            for r in 0..h {
                for c in 0..w {
                    let wall = rng.gen_bool(density);
                    g.set((c, r), if wall { OCCUPIED } else { FREE });
                }
            }
            // Some long axis-aligned walls too, as in buildings.
            for k in 0..6 {
                let r = rng.gen_range(0..h);
                for c in rng.gen_range(0..w / 2)..w {
                    g.set((c, r), OCCUPIED);
                }
                let c = rng.gen_range(0..w);
                for r in 0..rng.gen_range(h / 3..h) {
                    g.set((c, (r + k) % h), OCCUPIED);
                }
            }
            let occ = Occupancy::new(&g, &[]);
            for _ in 0..3000 {
                let (x, y) = (rng.gen_range(0.0..7.5), rng.gen_range(0.0..4.5));
                let a: f64 = match rng.gen_range(0..4) {
                    // Exactly along an axis.
                    0 => f64::from(rng.gen_range(0..4)) * std::f64::consts::FRAC_PI_2,
                    _ => rng.gen_range(-3.2..3.2),
                };
                let (ux, uy) = (a.cos(), a.sin());
                let max = rng.gen_range(0.5..12.0);
                let want = dda(&occ, x / 0.05, y / 0.05, ux, uy, max / 0.05).map(|t| t * 0.05);
                let got = occ.ray_dir(x, y, ux, uy, max);
                match (want, got) {
                    (None, None) => {}
                    (Some(a), Some(b)) if (a - b).abs() < 1e-9 => {}
                    _ => {
                        panic!("density {density}, from ({x}, {y}) at {a}: {got:?}, want {want:?}")
                    }
                }
            }
        }
    }

    /// The maps this project ships or tests on: the office, and Nav2's.
    fn shipped_maps() -> Vec<(String, GridMap)> {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let shared = std::env::var_os("PETRINAV_SHARED")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| root.join("../shared"));
        let mut yamls = vec![root.join("config/maps/office.yaml")];
        for name in [
            "tb3_sandbox",
            "depot",
            "warehouse",
            "map_circular",
            "100by100_10",
        ] {
            yamls.push(shared.join("maps/nav2").join(format!("{name}.yaml")));
        }
        yamls
            .into_iter()
            .map(|y| {
                let (g, _) = interfaces::map_server::load(&y)
                    .unwrap_or_else(|e| panic!("{e} (set PETRINAV_SHARED)"));
                (y.display().to_string(), g)
            })
            .collect()
    }

    /// Directions that start rays exactly along, or a rounding error off,
    /// the grid's axes, as a yaw-0 lidar sweep's first beam does.
    fn awkward_directions() -> Vec<(f64, f64)> {
        let mut dirs = Vec::new();
        for (ux, uy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            for e in [0.0, 1.2e-16, -1.2e-16, 1e-12, -1e-12, 1e-6, -1e-6] {
                let (x, y): (f64, f64) = (ux + uy * e, uy - ux * e);
                let n = x.hypot(y);
                dirs.push((x / n, y / n));
            }
        }
        // Every beam of 360- and 720-beam sweeps at yaw 0.
        for beams in [360, 720] {
            for k in 0..beams {
                let a = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / beams as f64;
                dirs.push((a.cos(), a.sin()));
            }
        }
        dirs
    }

    #[test]
    fn every_cast_ends_from_round_poses_on_every_shipped_map() {
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        let worker = std::thread::spawn(move || {
            let dirs = awkward_directions();
            let mut out = Vec::new();
            let mut casts = 0u64;
            for (name, grid) in shipped_maps() {
                let occ = Occupancy::new(&grid, &[]);
                let (w, h) = (
                    grid.width as f64 * grid.resolution,
                    grid.height as f64 * grid.resolution,
                );
                // A 0.1 m grid of poses, thinned to about 1500 per map.
                let step = (((w * h) / 0.01 / 1500.0).sqrt().ceil()).max(1.0) * 0.1;
                let (x0, y0) = (grid.origin.x, grid.origin.y);
                let mut y = (y0 / 0.1).ceil() * 0.1;
                while y < y0 + h {
                    let mut x = (x0 / 0.1).ceil() * 0.1;
                    while x < x0 + w {
                        let (px, py) = ((x * 10.0).round() / 10.0, (y * 10.0).round() / 10.0);
                        occ.rays_from(px, py, &dirs, 30.0, &mut out);
                        for (k, &(ux, uy)) in dirs.iter().enumerate() {
                            casts += 1;
                            if let Some(t) = out[k] {
                                let (ex, ey) = occ.to_grid(px + ux * t, py + uy * t);
                                let on_edge =
                                    [ex, ey, grid.width as f64 - ex, grid.height as f64 - ey]
                                        .iter()
                                        .any(|v| v.abs() < 1e-6);
                                if on_edge {
                                    continue;
                                }
                                // The hit is on a wall cell: a point just past
                                // it (or on it) lies in one.
                                let near_wall = [0.0, 1e-7, -1e-7].iter().any(|e| {
                                    let (gx, gy) =
                                        occ.to_grid(px + ux * (t + e), py + uy * (t + e));
                                    // On a face or a corner of a wall cell.
                                    let e = [0.0, 1e-7, -1e-7];
                                    e.iter().any(|a| {
                                        e.iter().any(|b| {
                                            occ.wall(
                                                (gx + a).floor() as i64,
                                                (gy + b).floor() as i64,
                                            )
                                        })
                                    })
                                });
                                assert!(
                                    near_wall,
                                    "{name}: from ({px}, {py}) along ({ux}, {uy}): {t} is no wall"
                                );
                            }
                        }
                        x += step;
                    }
                    y += step;
                }
            }
            let _ = done_tx.send(casts);
        });
        match done_rx.recv_timeout(std::time::Duration::from_secs(60)) {
            Ok(casts) => assert!(casts > 100_000, "{casts}"),
            Err(_) => panic!("a ray cast never ended"),
        }
        worker.join().unwrap();
    }

    #[test]
    fn casts_off_the_cell_boundaries_agree_with_grid_traversal_on_shipped_maps() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let dirs = awkward_directions();
        for (name, grid) in shipped_maps() {
            let occ = Occupancy::new(&grid, &[]);
            let res = grid.resolution;
            for _ in 0..300 {
                let c = rng.gen_range(0.0..grid.width as f64);
                let r = rng.gen_range(0.0..grid.height as f64);
                let (x, y) = (grid.origin.x + c * res, grid.origin.y + r * res);
                for &(ux, uy) in dirs.iter().step_by(7) {
                    let (gx, gy) = occ.to_grid(x, y);
                    let want = dda(&occ, gx, gy, ux, uy, 30.0 / res).map(|t| t * res);
                    let got = occ.ray_dir(x, y, ux, uy, 30.0);
                    match (want, got) {
                        (None, None) => {}
                        (Some(a), Some(b)) if (a - b).abs() < 1e-9 => {}
                        _ => panic!(
                            "{name}: from ({x}, {y}) along ({ux}, {uy}): {got:?}, want {want:?}"
                        ),
                    }
                }
            }
        }
    }

    #[test]
    fn a_closed_region_beside_the_grid_acts_as_the_same_cells_baked_in() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let g = room();
        for _ in 0..20 {
            let (c0, r0) = (rng.gen_range(1..150), rng.gen_range(1..100));
            let rect = (c0, r0, c0 + rng.gen_range(0..40), r0 + rng.gen_range(0..15));
            let overlay = Occupancy::new(&g, &[rect]);
            let mut baked_grid = g.clone();
            for r in rect.1..=rect.3.min(119) {
                for c in rect.0..=rect.2.min(199) {
                    baked_grid.set((c, r), OCCUPIED);
                }
            }
            let baked = Occupancy::new(&baked_grid, &[]);
            let dirs: Vec<(f64, f64)> = (0..64)
                .map(|k| {
                    let a = k as f64 * 0.0982 + rng.gen_range(0.0..0.01);
                    (a.cos(), a.sin())
                })
                .chain([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)])
                .collect();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for _ in 0..30 {
                let (x, y) = (rng.gen_range(-0.9..8.9), rng.gen_range(-1.9..3.9));
                overlay.rays_from(x, y, &dirs, 15.0, &mut a);
                baked.rays_from(x, y, &dirs, 15.0, &mut b);
                for k in 0..dirs.len() {
                    match (a[k], b[k]) {
                        (None, None) => {}
                        (Some(p), Some(q)) if (p - q).abs() < 1e-9 => {}
                        other => {
                            panic!("rect {rect:?} from ({x}, {y}) dir {:?}: {other:?}", dirs[k])
                        }
                    }
                    assert_eq!(a[k], overlay.ray_dir(x, y, dirs[k].0, dirs[k].1, 15.0));
                }
                let r = rng.gen_range(0.05..0.5);
                assert_eq!(
                    overlay.disc_hits_wall(x, y, r),
                    baked.disc_hits_wall(x, y, r),
                    "disc at ({x}, {y}) r {r}"
                );
            }
        }
    }

    #[test]
    fn closing_a_region_adds_a_wall() {
        let g = room();
        let open = Occupancy::new(&g, &[]);
        let rect = open.cell_rect(2.0, -2.0, 2.1, 4.0).unwrap();
        let closed = Occupancy::new(&g, &[rect]);
        let t = closed.ray(0.0, 0.0, 0.0, 20.0).unwrap();
        assert!((t - 2.0).abs() < 0.051, "{t}");
        assert!(!open.disc_hits_wall(2.0, 0.0, 0.2));
        assert!(closed.disc_hits_wall(1.85, 0.0, 0.2));
        assert!(!closed.disc_hits_wall(1.7, 0.0, 0.2));
    }
}
