//! Piecewise-constant 2D distribution over the pixels of a map, for importance sampling.
//!
//! The model is pbrt-v4's `PiecewiseConstant2D`: a marginal distribution over rows and, per
//! row, a conditional distribution over columns, both stored as CDFs. The probability of a
//! pixel is taken from the CDF differences themselves, so [`Distribution2D::prob`] is exactly
//! the probability with which [`Distribution2D::sample`] returns that pixel (a pixel whose
//! weight rounds to nothing is never sampled and reports probability 0 — consistent for MIS).
//! Conditional CDFs are `f32` (4 bytes per pixel), the marginal is `f64` (per row).
//!
//! Sampling inverts the CDFs through guide tables (the "cutpoint" method): for `G` equal
//! buckets of `u`, the first CDF index each bucket can land on, so the binary search runs over a
//! few entries instead of the whole row. The result is exactly the full search's.

use glam::Vec2;
use rayon::prelude::*;

/// Discrete 2D distribution over `width × height` cells with a continuous position in the cell.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    width: usize,
    height: usize,
    /// Per row, `width + 1` CDF values from 0 to 1.
    cond: Vec<f32>,
    /// `height + 1` CDF values from 0 to 1 (all 0 when the total is 0).
    marg: Vec<f64>,
    total: f64,
    /// Guide for the marginal: `marg_guide[k]` = number of `marg` entries ≤ k/G, `G + 1` entries.
    marg_guide: Vec<u32>,
    /// Buckets per row in `cond_guide` (a power of two).
    cond_buckets: usize,
    /// Per row, `cond_buckets + 1` entries: number of that row's CDF entries ≤ k/G.
    cond_guide: Vec<u32>,
}

/// Guide buckets for a CDF over `cells` cells: a power of two, about one bucket per four cells.
fn guide_buckets(cells: usize) -> usize {
    (cells / 4).max(1).next_power_of_two()
}

/// Fill `guide` (`G + 1` entries, G = `guide.len() - 1`, a power of two) for non-decreasing
/// `cdf`: `guide[k]` = number of entries ≤ k/G.
fn fill_guide<T: Copy + Into<f64>>(cdf: &[T], guide: &mut [u32]) {
    let g = guide.len() - 1;
    let mut i = 0usize;
    for (k, slot) in guide.iter_mut().enumerate() {
        let edge = k as f64 / g as f64;
        while i < cdf.len() && cdf[i].into() <= edge {
            i += 1;
        }
        *slot = i as u32;
    }
}

/// `cdf.partition_point(|c| c <= u)` through a guide table ([`fill_guide`]), for `u` in [0, 1).
#[inline]
fn guided_partition<T: Copy + PartialOrd>(cdf: &[T], guide: &[u32], u: T, u_f64: f64) -> usize {
    let g = guide.len() - 1;
    // k/G ≤ u < (k+1)/G exactly: G is a power of two, so u·G is exact.
    let k = ((u_f64 * g as f64) as usize).min(g - 1);
    let (lo, hi) = (guide[k] as usize, (guide[k + 1] as usize).min(cdf.len()));
    lo + cdf[lo..hi].partition_point(|&c| c <= u)
}

/// A cell drawn from a [`Distribution2D`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellSample {
    pub x: usize,
    pub y: usize,
    /// Where in the cell, uniform in `[0, 1)²` (`x` across the row, `y` down the column).
    pub frac: Vec2,
    /// Probability of this cell.
    pub prob: f64,
}

impl Distribution2D {
    /// Build from non-negative finite weights (`weight(x, y)`; others are treated as 0).
    pub fn build(width: usize, height: usize, weight: impl Fn(usize, usize) -> f64 + Sync) -> Distribution2D {
        Self::build_in(width, height, weight, true)
    }

    /// [`build`](Self::build) on the calling thread only: for tables built lazily from inside
    /// rayon work (a `OnceLock` initialised by a render thread must not wait on rayon jobs, or a
    /// stolen job could re-enter the same initialisation).
    pub fn build_serial(width: usize, height: usize, weight: impl Fn(usize, usize) -> f64 + Sync) -> Distribution2D {
        Self::build_in(width, height, weight, false)
    }

    fn build_in(
        width: usize,
        height: usize,
        weight: impl Fn(usize, usize) -> f64 + Sync,
        parallel: bool,
    ) -> Distribution2D {
        let w = |x, y| {
            let v = weight(x, y);
            if v.is_finite() && v > 0.0 { v } else { 0.0 }
        };
        let mut cond = vec![0f32; height * (width + 1)];
        let fill_row = |(y, row): (usize, &mut [f32])| {
            // One pass: the running sum in f64, stored as f32 (the same relative precision
            // the normalised value would have), then scaled by 1/sum while in cache.
            let mut acc = 0.0f64;
            row[0] = 0.0;
            for x in 0..width {
                acc += w(x, y);
                row[x + 1] = acc as f32;
            }
            let sum = acc;
            if sum > 0.0 && sum.is_finite() {
                let inv = 1.0 / sum;
                for c in row.iter_mut() {
                    *c = (*c as f64 * inv) as f32;
                }
            } else {
                for (x, c) in row.iter_mut().enumerate() {
                    *c = x as f32 / width as f32;
                }
            }
            row[0] = 0.0;
            row[width] = 1.0;
            if sum.is_finite() { sum } else { 0.0 }
        };
        let row_sums: Vec<f64> = if parallel {
            cond.par_chunks_mut(width + 1).enumerate().map(fill_row).collect()
        } else {
            cond.chunks_mut(width + 1).enumerate().map(fill_row).collect()
        };
        let mut marg = vec![0f64; height + 1];
        for y in 0..height {
            marg[y + 1] = marg[y] + row_sums[y];
        }
        let total = marg[height];
        if total > 0.0 {
            for m in marg.iter_mut() {
                *m /= total;
            }
            marg[height] = 1.0;
        }
        let mut marg_guide = vec![0u32; guide_buckets(height) + 1];
        fill_guide(&marg, &mut marg_guide);
        let cond_buckets = guide_buckets(width);
        let mut cond_guide = vec![0u32; height * (cond_buckets + 1)];
        if parallel {
            cond_guide.par_chunks_mut(cond_buckets + 1).zip(cond.par_chunks(width + 1)).for_each(|(g, row)| {
                fill_guide(row, g);
            });
        } else {
            cond_guide.chunks_mut(cond_buckets + 1).zip(cond.chunks(width + 1)).for_each(|(g, row)| fill_guide(row, g));
        }
        Distribution2D { width, height, cond, marg, total, marg_guide, cond_buckets, cond_guide }
    }

    /// Sum of all weights.
    pub fn total(&self) -> f64 {
        self.total
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Bytes held on the heap.
    pub fn heap_bytes(&self) -> usize {
        self.cond.capacity() * 4
            + self.marg.capacity() * 8
            + (self.marg_guide.capacity() + self.cond_guide.capacity()) * 4
    }

    #[inline]
    fn row(&self, y: usize) -> &[f32] {
        &self.cond[y * (self.width + 1)..(y + 1) * (self.width + 1)]
    }

    /// Probability that [`sample`](Self::sample) returns cell `(x, y)` (0 outside the grid).
    #[inline]
    pub fn prob(&self, x: usize, y: usize) -> f64 {
        if self.total <= 0.0 || x >= self.width || y >= self.height {
            return 0.0;
        }
        let row = self.row(y);
        (self.marg[y + 1] - self.marg[y]) * (row[x + 1] as f64 - row[x] as f64)
    }

    /// Draw a cell from two uniform numbers in `[0, 1)` (others are clamped). `None` when every
    /// weight is zero.
    pub fn sample(&self, u: Vec2) -> Option<CellSample> {
        if self.total <= 0.0 {
            return None;
        }
        let clamp01 = |v: f32| if v.is_finite() { v.clamp(0.0, 1.0 - f32::EPSILON / 2.0) } else { 0.0 };
        let (u0, u1) = (clamp01(u.x) as f64, clamp01(u.y));
        // Row: marg[y] <= u0 < marg[y + 1].
        let y = guided_partition(&self.marg, &self.marg_guide, u0, u0).saturating_sub(1).min(self.height - 1);
        let (m0, m1) = (self.marg[y], self.marg[y + 1]);
        if m1 <= m0 {
            return None;
        }
        let fy = (((u0 - m0) / (m1 - m0)) as f32).clamp(0.0, 1.0 - f32::EPSILON / 2.0);
        let row = self.row(y);
        let guide = &self.cond_guide[y * (self.cond_buckets + 1)..(y + 1) * (self.cond_buckets + 1)];
        let x = guided_partition(row, guide, u1, u1 as f64).saturating_sub(1).min(self.width - 1);
        let (c0, c1) = (row[x], row[x + 1]);
        if c1 <= c0 {
            return None;
        }
        let fx = ((u1 - c0) / (c1 - c0)).clamp(0.0, 1.0 - f32::EPSILON / 2.0);
        let prob = (m1 - m0) * (c1 as f64 - c0 as f64);
        Some(CellSample { x, y, frac: Vec2::new(fx, fy), prob })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn probabilities_match_weights_and_sum_to_one() {
        let wts = [[1.0, 0.0, 3.0], [0.0, 0.0, 0.0], [2.0, 2.0, 2.0]];
        let d = Distribution2D::build(3, 3, |x, y| wts[y][x]);
        assert!((d.total() - 10.0).abs() < 1e-12, "{}", d.total());
        let mut s = 0.0;
        for y in 0..3 {
            for x in 0..3 {
                let p = d.prob(x, y);
                assert!((p - wts[y][x] / 10.0).abs() < 1e-6, "{x},{y}: {p}");
                s += p;
            }
        }
        assert!((s - 1.0).abs() < 1e-6);
        // Zero-weight cells are never drawn, also at the extremes of u.
        for u in [Vec2::ZERO, Vec2::splat(0.999_999_9), Vec2::new(0.0834, 0.25), Vec2::new(0.5, 0.0)] {
            let c = d.sample(u).unwrap();
            assert!(wts[c.y][c.x] > 0.0, "{u} -> {c:?}");
            assert!((c.prob - d.prob(c.x, c.y)).abs() < 1e-12);
        }
    }

    #[test]
    fn guided_search_equals_the_full_search() {
        // A peaked, gappy distribution (zero runs, one dominant cell) on an awkward size.
        let (w, h) = (37, 23);
        let wt = |x: usize, y: usize| -> f64 {
            if (x * 7 + y * 3).is_multiple_of(5) {
                0.0
            } else if (x, y) == (11, 7) {
                1e4
            } else {
                ((x * y) % 13) as f64
            }
        };
        let d = Distribution2D::build(w, h, wt);
        let mut rng = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let edges = [0.0f32, 0.5, 0.25, 1.0 - f32::EPSILON / 2.0];
        let us: Vec<Vec2> = (0..20_000)
            .map(|_| Vec2::new(next(), next()))
            .chain(edges.iter().flat_map(|&a| edges.iter().map(move |&b| Vec2::new(a, b))))
            .collect();
        for u in us {
            let got = d.sample(u);
            let (u0, u1) = (u.x as f64, u.y);
            let y = d.marg.partition_point(|&c| c <= u0).saturating_sub(1).min(h - 1);
            let x = d.row(y).partition_point(|&c| c <= u1).saturating_sub(1).min(w - 1);
            if let Some(c) = got {
                assert_eq!((c.x, c.y), (x, y), "u = {u}");
            }
        }
    }

    #[test]
    fn all_zero_gives_none() {
        let d = Distribution2D::build(4, 2, |_, _| 0.0);
        assert!(d.sample(Vec2::splat(0.5)).is_none());
        assert_eq!(d.prob(1, 1), 0.0);
    }
}
