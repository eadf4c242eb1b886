//! The exact Euclidean distance transform of a grid (Felzenszwalb &
//! Huttenlocher, "Distance Transforms of Sampled Functions", 2012): for every
//! cell, the distance between its centre and the nearest wall cell's, in
//! cells. The simulator leaps rays by it and the planner inflates obstacles
//! by it.

/// Distances (cells) to the nearest `walls` cell of a `w × h` row-major
/// grid; without walls every distance is effectively infinite (1e10).
pub fn distance_transform(walls: &[bool], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0f32; w * h];
    distance_transform_in(walls, w, h, &mut out, |v| *v, |v, d| *v = d);
    out
}

/// [`distance_transform`] into a field of any cell records: `get` and `set`
/// read and write each record's `f32`. Between the two passes the squared
/// distances live in those same fields, so no second grid is needed.
pub fn distance_transform_in<T>(
    walls: &[bool],
    w: usize,
    h: usize,
    field: &mut [T],
    get: impl Fn(&T) -> f32,
    set: impl Fn(&mut T, f32),
) {
    const INF: f64 = 1e20;
    let n = w.max(h);
    let (mut inp, mut out, mut v, mut z) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0usize; n],
        vec![0.0; n + 1],
    );
    // Columns, then rows. A column's input is 0 or "infinite", so its
    // envelope is the squared distance to the column's nearest wall: a
    // scan down and a scan up find it, without the parabolas, and both
    // run along the rows for every column at once, in memory order. A
    // column without walls gets INF, which the envelope would have given
    // to within (h − 1)², far below the f32 spacing at 1e20; and rounding
    // to f32 keeps order, so the minimum of the two rounded scans is the
    // rounded minimum. The stored values are the envelope's.
    let to_f32 = |d: f64| d.min(f64::from(f32::MAX)) as f32;
    let mut nearest: Vec<Option<usize>> = vec![None; w];
    for r in 0..h {
        for c in 0..w {
            if walls[r * w + c] {
                nearest[c] = Some(r);
            }
            let d = nearest[c].map_or(INF, |p| ((r - p) * (r - p)) as f64);
            set(&mut field[r * w + c], to_f32(d));
        }
    }
    nearest.fill(None);
    for r in (0..h).rev() {
        for c in 0..w {
            if walls[r * w + c] {
                nearest[c] = Some(r);
            }
            if let Some(p) = nearest[c] {
                let d = to_f32(((p - r) * (p - r)) as f64);
                let i = r * w + c;
                if d < get(&field[i]) {
                    set(&mut field[i], d);
                }
            }
        }
    }
    for r in 0..h {
        for c in 0..w {
            inp[c] = f64::from(get(&field[r * w + c]));
        }
        lower_envelope(&inp[..w], &mut out[..w], &mut v, &mut z);
        for c in 0..w {
            set(&mut field[r * w + c], out[c].sqrt() as f32);
        }
    }
}

/// Lower envelope of parabolas: `out[q] = min_p (q − p)² + f[p]`.
fn lower_envelope(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s =
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            // z[0] is −∞ and s is finite, so this never steps below 0.
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *o = (q as f64 - p as f64).powi(2) + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transform as it was, with the parabolas in both passes.
    fn by_envelopes(walls: &[bool], w: usize, h: usize) -> Vec<f32> {
        const INF: f64 = 1e20;
        let n = w.max(h);
        let (mut inp, mut out, mut v, mut z) = (
            vec![0.0; n],
            vec![0.0; n],
            vec![0usize; n],
            vec![0.0; n + 1],
        );
        let mut field = vec![0f32; w * h];
        for c in 0..w {
            for r in 0..h {
                inp[r] = if walls[r * w + c] { 0.0 } else { INF };
            }
            lower_envelope(&inp[..h], &mut out[..h], &mut v, &mut z);
            for r in 0..h {
                field[r * w + c] = out[r].min(f64::from(f32::MAX)) as f32;
            }
        }
        for r in 0..h {
            for c in 0..w {
                inp[c] = f64::from(field[r * w + c]);
            }
            lower_envelope(&inp[..w], &mut out[..w], &mut v, &mut z);
            for c in 0..w {
                field[r * w + c] = out[c].sqrt() as f32;
            }
        }
        field
    }

    #[test]
    fn scanning_the_columns_gives_the_bits_the_parabolas_gave() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for (w, h, per_mille) in [
            (1, 1, 500),
            (1, 40, 100),
            (40, 1, 100),
            (60, 45, 0),
            (60, 45, 3),
            (97, 61, 50),
            (128, 300, 600),
            (600, 400, 8),
            // One wall at the top: squares up to 5999², above 2²⁴, rounded
            // to f32.
            (3, 6000, 0),
        ] {
            let mut walls: Vec<bool> = (0..w * h).map(|_| next() % 1000 < per_mille).collect();
            if h > 4096 {
                walls[0] = true;
            }
            let fast = distance_transform(&walls, w, h);
            let slow = by_envelopes(&walls, w, h);
            assert!(
                fast.iter()
                    .zip(&slow)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{w}x{h} at {per_mille}‰"
            );
        }
    }

    #[test]
    fn distances_match_brute_force() {
        let (w, h) = (23, 17);
        let mut walls = vec![false; w * h];
        for &(c, r) in &[(3, 4), (20, 1), (11, 15), (11, 14), (0, 0)] {
            walls[r * w + c] = true;
        }
        let d = distance_transform(&walls, w, h);
        for r in 0..h {
            for c in 0..w {
                let best = walls
                    .iter()
                    .enumerate()
                    .filter(|(_, &b)| b)
                    .map(|(i, _)| (c as f64 - (i % w) as f64).hypot(r as f64 - (i / w) as f64))
                    .fold(f64::INFINITY, f64::min);
                assert!((f64::from(d[r * w + c]) - best).abs() < 1e-4, "({c}, {r})");
            }
        }
    }
}
