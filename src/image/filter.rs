//! Separable pixel filters (box, Gaussian, Blackman–Harris), importance-sampled per camera
//! sample by inverting a tabulated CDF of their 1-D profile.

use glam::Vec2;

/// Separable pixel filters, sampled by inverting a tabulated CDF of their 1-D profile.
#[derive(Clone, Debug)]
pub struct FilterSampler {
    radius: f32,
    /// CDF over [-radius, radius] at `cdf.len()` evenly spaced points, from 0 to 1.
    cdf: Vec<f32>,
    /// The inverse CDF tabulated at `INVERSE + 1` evenly spaced probabilities (O(1) sampling).
    inverse: Vec<f32>,
    /// A constant profile (the box): offsets are uniform, no table needed.
    uniform: bool,
}

impl FilterSampler {
    const BINS: usize = 256;
    const INVERSE: usize = 1024;

    /// A filter with the given 1-D profile over `[-radius, radius]` (non-negative). A radius
    /// of 0.5 with a constant profile is the box filter.
    pub fn new(radius: f32, profile: impl Fn(f32) -> f32) -> FilterSampler {
        let radius = if radius.is_finite() && radius > 0.0 { radius } else { 0.5 };
        let mut cdf = Vec::with_capacity(Self::BINS + 1);
        cdf.push(0.0f32);
        let mut acc = 0.0f64;
        for i in 0..Self::BINS {
            let x = -radius + (i as f32 + 0.5) / Self::BINS as f32 * 2.0 * radius;
            acc += profile(x).max(0.0) as f64;
            cdf.push(acc as f32);
        }
        let total = *cdf.last().unwrap_or(&0.0);
        if total > 0.0 {
            cdf.iter_mut().for_each(|c| *c /= total);
        } else {
            // A profile that is zero everywhere degrades to the box filter.
            cdf = (0..=Self::BINS).map(|i| i as f32 / Self::BINS as f32).collect();
        }
        let mut f = FilterSampler { radius, cdf, inverse: Vec::new(), uniform: false };
        f.inverse = (0..=Self::INVERSE).map(|i| f.invert(i as f32 / Self::INVERSE as f32)).collect();
        f
    }

    /// The sampler for a scene file's pixel filter.
    pub fn for_filter(f: &crate::scene::PixelFilter) -> FilterSampler {
        use crate::scene::PixelFilter;
        match *f {
            PixelFilter::Box => FilterSampler::box_filter(),
            PixelFilter::Gaussian { radius } => FilterSampler::gaussian(radius),
            PixelFilter::BlackmanHarris { radius } => FilterSampler::blackman_harris(radius),
        }
    }

    pub fn box_filter() -> FilterSampler {
        FilterSampler { uniform: true, ..FilterSampler::new(0.5, |_| 1.0) }
    }

    pub fn gaussian(radius: f32) -> FilterSampler {
        let sigma = radius / 3.0;
        FilterSampler::new(radius, move |x| (-(x * x) / (2.0 * sigma * sigma)).exp())
    }

    pub fn blackman_harris(radius: f32) -> FilterSampler {
        FilterSampler::new(radius, move |x| {
            let t = (x / (2.0 * radius) + 0.5).clamp(0.0, 1.0);
            let w = 2.0 * std::f32::consts::PI * t;
            0.35875 - 0.48829 * w.cos() + 0.14128 * (2.0 * w).cos() - 0.01168 * (3.0 * w).cos()
        })
    }

    pub fn radius(&self) -> f32 {
        self.radius
    }

    #[inline]
    fn sample_1d(&self, u: f32) -> f32 {
        if self.uniform {
            return (u.clamp(0.0, 1.0) - 0.5) * (2.0 * self.radius);
        }
        let t = u.clamp(0.0, 1.0) * Self::INVERSE as f32;
        let i = (t as usize).min(Self::INVERSE - 1);
        let f = t - i as f32;
        self.inverse[i] * (1.0 - f) + self.inverse[i + 1] * f
    }

    /// Exact inversion of the piecewise-linear CDF (binary search), used to build the table.
    fn invert(&self, u: f32) -> f32 {
        let i = self.cdf.partition_point(|&c| c <= u).clamp(1, Self::BINS) - 1;
        let (c0, c1) = (self.cdf[i], self.cdf[i + 1]);
        let t = if c1 > c0 { (u - c0) / (c1 - c0) } else { 0.5 };
        -self.radius + (i as f32 + t.clamp(0.0, 1.0)) / Self::BINS as f32 * 2.0 * self.radius
    }

    /// Offset from the pixel centre, in pixels, distributed as the filter.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Vec2 {
        Vec2::new(self.sample_1d(u.x), self.sample_1d(u.y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_samples_stay_in_radius_and_are_centred() {
        for f in [FilterSampler::box_filter(), FilterSampler::gaussian(1.5), FilterSampler::blackman_harris(2.0)] {
            let n = 10_000;
            let mut mean = Vec2::ZERO;
            for i in 0..n {
                let u = Vec2::new((i as f32 + 0.5) / n as f32, ((i * 7919) % n) as f32 / n as f32);
                let o = f.sample(u);
                assert!(o.x.abs() <= f.radius() + 1e-5 && o.y.abs() <= f.radius() + 1e-5);
                mean += o;
            }
            assert!((mean / n as f32).length() < 0.02);
        }
        // The box filter is uniform over the pixel.
        let b = FilterSampler::box_filter();
        assert!((b.sample(Vec2::splat(0.25)).x + 0.25).abs() < 1e-3);
    }
}
