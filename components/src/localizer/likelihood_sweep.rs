//! The inner loop of the likelihood-field model: every used beam's end
//! point, seen from every particle, looked up in the field's table and
//! summed per particle. It is a third of a whole stack run, beams ×
//! particles look-ups a sweep (60 × 2000 by default), so it has two
//! implementations that give the same bits:
//!
//! - a portable one, one particle at a time;
//! - on x86-64 with AVX2, eight particles at a time with one gathered
//!   load of the table per eight look-ups.
//!
//! Both do the same `f32` operations in the same order (no fused
//! multiply-add, which Rust never contracts to either), so which one runs
//! changes no estimate; the tests below hold them to it bit for bit. The
//! one exception is a NaN's payload, which neither Rust nor LLVM keeps
//! (a table of NaNs with different payloads sums to NaNs that may differ;
//! MCL's table has none).

/// Each particle's frame in grid cells: position, and the rotation scaled
/// by cells per metre, one vector per coordinate so that eight particles'
/// values load at once.
#[derive(Debug, Clone, Default)]
pub(super) struct Frames {
    pub(super) gx: Vec<f32>,
    pub(super) gy: Vec<f32>,
    pub(super) cos: Vec<f32>,
    pub(super) sin: Vec<f32>,
}

impl Frames {
    pub(super) fn clear(&mut self) {
        for v in [&mut self.gx, &mut self.gy, &mut self.cos, &mut self.sin] {
            v.clear();
        }
    }

    pub(super) fn push(&mut self, gx: f32, gy: f32, cos: f32, sin: f32) {
        self.gx.push(gx);
        self.gy.push(gy);
        self.cos.push(cos);
        self.sin.push(sin);
    }

    fn len(&self) -> usize {
        self.gx.len()
    }
}

/// A likelihood table over a `width` × `height` grid, padded by one cell
/// all round: a point clamped into `[-1, width] × [-1, height]` lands in
/// it, the border holding the value off the map.
#[derive(Debug, Clone, Copy)]
pub(super) struct Padded<'a> {
    pub(super) values: &'a [f32],
    pub(super) width: usize,
    pub(super) height: usize,
}

/// Adds to `sums[i]`, beam by beam in order, the table's value at each
/// beam end point `(ex, ey)` (robot frame, metres) seen from particle
/// `i`'s frame. Frames and sums must be as long as each other; a table of
/// the wrong size for its grid takes the portable path, whose indexing is
/// checked.
pub(super) fn accumulate(
    table: Padded<'_>,
    frames: &Frames,
    beams: &[(f32, f32)],
    sums: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && avx2::fits(table, frames, sums) {
            // SAFETY: AVX2 is present, and `fits` checked the lengths the
            // gather's indices rely on.
            unsafe { avx2::accumulate(table, frames, beams, sums) };
            return;
        }
    }
    portable(table, frames, beams, sums, 0);
}

/// Whether a `width` × `height` grid's padded sides are whole numbers an
/// f32 counts exactly (below 2²⁴), so that a point clamped to them in f32
/// stays within its row and column.
pub(super) fn counted_exactly(width: usize, height: usize) -> bool {
    width.saturating_add(2) < 1 << 24 && height.saturating_add(2) < 1 << 24
}

/// One particle at a time, from particle `from` on.
fn portable(
    table: Padded<'_>,
    frames: &Frames,
    beams: &[(f32, f32)],
    sums: &mut [f32],
    from: usize,
) {
    let (w, h, pw) = (
        table.width as f32,
        table.height as f32,
        (table.width + 2) as i32,
    );
    let n = sums.len().min(frames.len());
    for &(ex, ey) in beams {
        for i in from..n {
            let (gx, gy, c, s) = (frames.gx[i], frames.gy[i], frames.cos[i], frames.sin[i]);
            // Clamped into the padded table: −1 and the far side are its
            // border, off the map; NaN becomes 0, a border cell.
            let px = (gx + c * ex - s * ey).clamp(-1.0, w) + 1.0;
            let py = (gy + s * ex + c * ey).clamp(-1.0, h) + 1.0;
            // `MclLocalizer`'s field checked that the padded index fits an
            // i32, whose conversion from f32 is cheaper than usize's.
            sums[i] += table.values[(py as i32 * pw + px as i32) as usize];
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Frames, Padded};
    use std::arch::x86_64::{
        __m256, _mm256_add_epi32, _mm256_add_ps, _mm256_cvttps_epi32, _mm256_i32gather_ps,
        _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps, _mm256_mul_ps, _mm256_mullo_epi32,
        _mm256_set1_epi32, _mm256_set1_ps, _mm256_storeu_ps, _mm256_sub_ps,
    };

    /// Whether the gather may run: the table has exactly its padded size,
    /// whose every index fits an i32, its sides are counted exactly in f32
    /// (below 2²⁴, or a clamp bound could round up past its row), and
    /// every per-particle vector is as long as `sums`.
    pub(super) fn fits(table: Padded<'_>, frames: &Frames, sums: &[f32]) -> bool {
        let side = |n: usize| n.checked_add(2);
        let padded = side(table.width)
            .zip(side(table.height))
            .and_then(|(w, h)| w.checked_mul(h));
        let n = sums.len();
        super::counted_exactly(table.width, table.height)
            && padded == Some(table.values.len())
            && table.values.len() <= i32::MAX as usize
            && [&frames.gx, &frames.gy, &frames.cos, &frames.sin]
                .iter()
                .all(|v| v.len() == n)
    }

    /// Eight particles at a time, the rest by the portable loop.
    ///
    /// # Safety
    ///
    /// The CPU has AVX2, and [`fits`] holds. Then every lane's clamped
    /// point is in `[0, width + 1] × [0, height + 1]` (the bounds are exact
    /// in f32 below 2²⁴; NaN is sent to the
    /// lower bound: `max` returns its second operand when the first is
    /// NaN), so its index is below `(width + 2)(height + 2)`, the table's
    /// length, and the unaligned loads and stores stay below `sums.len()`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn accumulate(
        table: Padded<'_>,
        frames: &Frames,
        beams: &[(f32, f32)],
        sums: &mut [f32],
    ) {
        let n = sums.len();
        let whole = n - n % 8;
        let (lo, one) = (_mm256_set1_ps(-1.0), _mm256_set1_ps(1.0));
        let (w, h) = (
            _mm256_set1_ps(table.width as f32),
            _mm256_set1_ps(table.height as f32),
        );
        let pw = _mm256_set1_epi32((table.width + 2) as i32);
        let base = table.values.as_ptr();
        let mut i = 0;
        while i < whole {
            // SAFETY: i + 8 <= whole <= the length of each (`fits`).
            let (gx, gy, c, s, mut sum): (__m256, __m256, __m256, __m256, __m256) = unsafe {
                (
                    _mm256_loadu_ps(frames.gx.as_ptr().add(i)),
                    _mm256_loadu_ps(frames.gy.as_ptr().add(i)),
                    _mm256_loadu_ps(frames.cos.as_ptr().add(i)),
                    _mm256_loadu_ps(frames.sin.as_ptr().add(i)),
                    _mm256_loadu_ps(sums.as_ptr().add(i)),
                )
            };
            for &(ex, ey) in beams {
                let (ex, ey) = (_mm256_set1_ps(ex), _mm256_set1_ps(ey));
                // (gx + c·ex) − s·ey and (gy + s·ex) + c·ey, as the
                // portable loop rounds them.
                let x = _mm256_sub_ps(
                    _mm256_add_ps(gx, _mm256_mul_ps(c, ex)),
                    _mm256_mul_ps(s, ey),
                );
                let y = _mm256_add_ps(
                    _mm256_add_ps(gy, _mm256_mul_ps(s, ex)),
                    _mm256_mul_ps(c, ey),
                );
                let px = _mm256_add_ps(_mm256_min_ps(_mm256_max_ps(x, lo), w), one);
                let py = _mm256_add_ps(_mm256_min_ps(_mm256_max_ps(y, lo), h), one);
                let index = _mm256_add_epi32(
                    _mm256_mullo_epi32(_mm256_cvttps_epi32(py), pw),
                    _mm256_cvttps_epi32(px),
                );
                // SAFETY: every index is below the table's length (above).
                let v = unsafe { _mm256_i32gather_ps::<4>(base, index) };
                sum = _mm256_add_ps(sum, v);
            }
            // SAFETY: i + 8 <= whole <= sums.len().
            unsafe { _mm256_storeu_ps(sums.as_mut_ptr().add(i), sum) };
            i += 8;
        }
        super::portable(table, frames, beams, sums, whole);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn table(width: usize, height: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        (0..(width + 2) * (height + 2))
            .map(|_| -rng.gen::<f32>() * 9.0)
            .collect()
    }

    /// Frames around the grid and well off it, with the odd NaN and
    /// infinity a broken estimate could hand over.
    fn frames(n: usize, width: usize, height: usize, rng: &mut ChaCha8Rng) -> Frames {
        let mut f = Frames::default();
        for k in 0..n {
            let theta = rng.gen_range(-3.2f32..3.2);
            let k_res = 20.0;
            let gx = rng.gen_range(-0.3..1.3) * width as f32;
            let gy = rng.gen_range(-0.3..1.3) * height as f32;
            let (gx, gy) = match k % 97 {
                3 => (f32::NAN, gy),
                5 => (gx, f32::INFINITY),
                7 => (f32::NEG_INFINITY, f32::NAN),
                11 => (1e30, -1e30),
                _ => (gx, gy),
            };
            f.push(gx, gy, theta.cos() * k_res, theta.sin() * k_res);
        }
        f
    }

    fn beams(m: usize, rng: &mut ChaCha8Rng) -> Vec<(f32, f32)> {
        (0..m)
            .map(|_| {
                let (b, r) = (rng.gen_range(-3.2f32..3.2), rng.gen_range(0.1f32..12.0));
                (r * b.cos(), r * b.sin())
            })
            .collect()
    }

    #[test]
    fn eight_particles_at_a_time_sum_to_the_same_bits_as_one_at_a_time() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (width, height, n, m) in [
            (1, 1, 9, 3),
            (37, 53, 1000, 60),
            (400, 300, 2003, 61),
            (5, 900, 15, 7),
        ] {
            let values = table(width, height, &mut rng);
            let t = Padded {
                values: &values,
                width,
                height,
            };
            let f = frames(n, width, height, &mut rng);
            let b = beams(m, &mut rng);
            let start: Vec<f32> = (0..n).map(|i| i as f32 * 0.25).collect();
            let mut one = start.clone();
            portable(t, &f, &b, &mut one, 0);
            let mut fast = start.clone();
            accumulate(t, &f, &b, &mut fast);
            for i in 0..n {
                assert_eq!(
                    one[i].to_bits(),
                    fast[i].to_bits(),
                    "{width}x{height}, particle {i}"
                );
            }
            assert_ne!(one, start, "the sweep added nothing");
        }
    }

    #[test]
    fn a_table_of_the_wrong_size_is_not_gathered_from() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (width, height) = (20, 20);
        // A table one row short: the portable path's checked indexing
        // catches a point in the missing row; the gather would have read
        // past the end.
        let values = table(width, height - 1, &mut rng);
        let t = Padded {
            values: &values,
            width,
            height,
        };
        let mut f = Frames::default();
        f.push(19.0, 20.5, 1.0, 0.0);
        let caught = std::panic::catch_unwind(|| {
            let mut sums = vec![0.0; 1];
            accumulate(t, &f, &[(0.0, 0.0)], &mut sums);
        });
        assert!(caught.is_err());
        #[cfg(target_arch = "x86_64")]
        assert!(!avx2::fits(t, &f, &[0.0]));
    }

    #[test]
    fn a_side_past_what_f32_counts_exactly_is_refused() {
        // Past 2²⁴ an f32 skips whole numbers, and a side's clamp bound can
        // round up beyond its row: 2²⁴ + 3 becomes 2²⁴ + 4.
        let side = (1usize << 24) + 3;
        assert_eq!(side as f32 as usize, side + 1);
        assert!(counted_exactly((1 << 24) - 3, 5));
        assert!(!counted_exactly(side, 1));
        assert!(!counted_exactly(1, (1 << 24) - 2));
        #[cfg(target_arch = "x86_64")]
        {
            // A table of the right length for a 1-row grid of that side
            // would be 200 MB; the check on the sides comes first.
            let values = [0.0f32; 9];
            let t = Padded {
                values: &values,
                width: side,
                height: 1,
            };
            assert!(!avx2::fits(t, &Frames::default(), &[]));
            // Sides whose padding would wrap to a table of 5 or 0 cells.
            for (width, height, n) in [(usize::MAX, 3, 5), (usize::MAX - 1, 1, 0)] {
                let t = Padded {
                    values: &values[..n],
                    width,
                    height,
                };
                assert!(
                    !avx2::fits(t, &Frames::default(), &[]),
                    "{width} x {height}"
                );
            }
        }
    }
}
