//! The static part of the world as a grid: which cells are walls, how far
//! every cell is from the nearest wall, and rays cast through it.
//!
//! Rays use grid traversal (Amanatides & Woo's DDA), so a hit is exactly
//! the first wall cell the ray enters. Far from walls the ray jumps ahead
//! by the cell's distance to the nearest wall, from an exact Euclidean
//! distance transform, so a 12 m beam down an empty corridor costs a few
//! jumps instead of 240 cell steps, and never skips a wall.

use interfaces::maps::GridMap;

/// Cells with occupancy above this are walls.
const WALL: i8 = 50;

/// A wall grid with its distance transform.
#[derive(Debug, Clone)]
pub struct Occupancy {
    width: usize,
    height: usize,
    resolution: f64,
    /// The map frame's origin and heading, as (x, y, cos, sin), so that a
    /// transform costs no trigonometry.
    frame: (f64, f64, f64, f64),
    walls: Vec<bool>,
    /// Distance from each cell centre to the nearest wall cell centre, in cells.
    dist: Vec<f32>,
}

/// A rectangle of cells, inclusive: (col0, row0, col1, row1).
pub type CellRect = (usize, usize, usize, usize);

impl Occupancy {
    /// The walls of `grid`, plus the extra wall rectangles `closed`.
    pub fn new(grid: &GridMap, closed: &[CellRect]) -> Self {
        let mut walls: Vec<bool> = grid.cells.iter().map(|&v| v > WALL).collect();
        for &(c0, r0, c1, r1) in closed {
            for r in r0..=r1.min(grid.height.saturating_sub(1)) {
                for c in c0..=c1.min(grid.width.saturating_sub(1)) {
                    walls[r * grid.width + c] = true;
                }
            }
        }
        let dist = distance_transform(&walls, grid.width, grid.height);
        Self {
            width: grid.width,
            height: grid.height,
            resolution: grid.resolution,
            frame: (
                grid.origin.x,
                grid.origin.y,
                grid.origin.theta.cos(),
                grid.origin.theta.sin(),
            ),
            walls,
            dist,
        }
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
            && self.walls[r as usize * self.width + c as usize]
    }

    /// The cell rectangle covering the map-frame axis-aligned box, clipped
    /// to the map; `None` when it misses the map entirely.
    pub fn cell_rect(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<CellRect> {
        let (a, b) = self.to_grid(x0.min(x1), y0.min(y1));
        let (c, d) = self.to_grid(x0.max(x1), y0.max(y1));
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64 - 1.0) as usize;
        if c < 0.0 || d < 0.0 || a >= self.width as f64 || b >= self.height as f64 {
            return None;
        }
        Some((
            clamp(a, self.width),
            clamp(b, self.height),
            clamp(c, self.width),
            clamp(d, self.height),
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
        let (c, row) = (gx.floor() as usize, gy.floor() as usize);
        // Every wall cell is at least dist − √2 cells from any point of this cell.
        if f64::from(self.dist[row * self.width + c]) - std::f64::consts::SQRT_2 > rc {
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
    ///
    /// Far from walls the ray jumps by the clearance the distance transform
    /// guarantees; near walls it steps cell by cell (DDA) until it hits a
    /// wall cell or is clear of walls again.
    pub fn ray_dir(&self, x: f64, y: f64, ux: f64, uy: f64, max: f64) -> Option<f64> {
        let (ox, oy) = self.to_grid(x, y);
        let (_, _, c, s) = self.frame;
        let mut lane = Lane::new(c * ux + s * uy, -s * ux + c * uy);
        let max_c = max / self.resolution;
        loop {
            if let Some(hit) = self.lane_step(&mut lane, ox, oy, max_c) {
                return hit.map(|t| t * self.resolution);
            }
        }
    }
}

impl Occupancy {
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
                let (dx, dy) = (c * ux + s * uy, -s * ux + c * uy);
                lanes[k] = Lane::new(dx, dy);
                active |= 1 << k;
            }
            while active != 0 {
                let mut bits = active;
                while bits != 0 {
                    let k = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    if let Some(result) = self.lane_step(&mut lanes[k], ox, oy, max_c) {
                        out[chunk_no * LANES + k] = result.map(|t| t * self.resolution);
                        active &= !(1 << k);
                    }
                }
            }
        }
    }

    /// One jump or one cell of a ray; `Some` when the ray is finished, with
    /// its hit distance in cells.
    #[inline(always)]
    fn lane_step(&self, l: &mut Lane, ox: f64, oy: f64, max_c: f64) -> Option<Option<f64>> {
        if !l.dda {
            if l.t > max_c {
                return Some(None);
            }
            let (px, py) = (ox + l.dx * l.t, oy + l.dy * l.t);
            if px < 0.0 || py < 0.0 || px >= self.width as f64 || py >= self.height as f64 {
                return Some(None);
            }
            let (c, r) = (px as i64, py as i64);
            let d = self.dist[r as usize * self.width + c as usize];
            if d == 0.0 {
                return Some(Some(l.t));
            }
            if d > 2.5 {
                l.t += f64::from(d) - 1.5;
                return None;
            }
            l.c = c;
            l.r = r;
            l.tmx = first_crossing(px, c, l.dx, l.tdx);
            l.tmy = first_crossing(py, r, l.dy, l.tdy);
            l.dda = true;
            return None;
        }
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
        let d = self.dist[l.r as usize * self.width + l.c as usize];
        if d == 0.0 {
            return Some(Some(l.t + t_enter));
        }
        if d > 4.0 {
            l.t += t_enter + 1e-9;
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

/// The state of one ray in [`Occupancy::rays_from`].
#[derive(Debug, Clone, Copy, Default)]
struct Lane {
    dx: f64,
    dy: f64,
    sx: i64,
    sy: i64,
    tdx: f64,
    tdy: f64,
    t: f64,
    dda: bool,
    c: i64,
    r: i64,
    tmx: f64,
    tmy: f64,
}

impl Lane {
    fn new(dx: f64, dy: f64) -> Self {
        Self {
            dx,
            dy,
            sx: if dx > 0.0 { 1 } else { -1 },
            sy: if dy > 0.0 { 1 } else { -1 },
            tdx: if dx != 0.0 {
                1.0 / dx.abs()
            } else {
                f64::INFINITY
            },
            tdy: if dy != 0.0 {
                1.0 / dy.abs()
            } else {
                f64::INFINITY
            },
            ..Self::default()
        }
    }
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher): for
/// every cell, the distance between its centre and the nearest wall cell's,
/// in cells. Without walls every distance is effectively infinite.
fn distance_transform(walls: &[bool], w: usize, h: usize) -> Vec<f32> {
    const INF: f64 = 1e20;
    let mut f: Vec<f64> = walls.iter().map(|&b| if b { 0.0 } else { INF }).collect();
    let mut buf_in = vec![0.0; w.max(h)];
    let mut buf_out = vec![0.0; w.max(h)];
    let mut v = vec![0usize; w.max(h)];
    let mut z = vec![0.0f64; w.max(h) + 1];
    // Columns, then rows.
    for c in 0..w {
        for r in 0..h {
            buf_in[r] = f[r * w + c];
        }
        edt_1d(&buf_in[..h], &mut buf_out[..h], &mut v, &mut z);
        for r in 0..h {
            f[r * w + c] = buf_out[r];
        }
    }
    for r in 0..h {
        buf_in[..w].copy_from_slice(&f[r * w..(r + 1) * w]);
        edt_1d(&buf_in[..w], &mut buf_out[..w], &mut v, &mut z);
        f[r * w..(r + 1) * w].copy_from_slice(&buf_out[..w]);
    }
    f.iter().map(|&d| d.sqrt() as f32).collect()
}

/// Lower envelope of parabolas: `out[q] = min_p (q − p)² + f[p]`.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s =
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates everywhere.
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        out[q] = (q as f64 - p as f64).powi(2) + f[p];
    }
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
    fn distance_transform_matches_brute_force() {
        let (w, h) = (23, 17);
        let mut walls = vec![false; w * h];
        for &(c, r) in &[(3, 4), (20, 1), (11, 15), (11, 14), (0, 0)] {
            walls[r * w + c] = true;
        }
        let d = distance_transform(&walls, w, h);
        for r in 0..h {
            for c in 0..w {
                let mut best = f64::INFINITY;
                for rr in 0..h {
                    for cc in 0..w {
                        if walls[rr * w + cc] {
                            best = best.min(
                                ((c as f64 - cc as f64).powi(2) + (r as f64 - rr as f64).powi(2))
                                    .sqrt(),
                            );
                        }
                    }
                }
                assert!((f64::from(d[r * w + c]) - best).abs() < 1e-4, "({c}, {r})");
            }
        }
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
