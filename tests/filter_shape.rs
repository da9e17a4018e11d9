//! The pixel filters' sampled offsets follow their analytic shapes: a histogram of many offsets
//! against the filter's integral over each bin, with the profiles written out here from their
//! definitions (the Gaussian of σ = radius/3 cut at the radius, Blackman–Harris over the
//! filter's width as Cycles defines it, the box), not from the sampler's table. A filter that
//! sampled another shape (a box for a Gaussian, a Gaussian twice as wide) misses by far more.
//!
//! Bound: 1.5× the largest bin error measured, printed by
//! `cargo test --release --test filter_shape -- --nocapture`.

use glam::Vec2;
use lightdepth::image::filter::FilterSampler;
use lightdepth::scene::PixelFilter;

const BINS: usize = 40;
const N: usize = 400_000;
/// The largest difference between a bin's share of the samples and its share of the filter.
const BOUND: f64 = 4.5e-4;

/// The analytic 1-D profile of `f` at offset `x` (not normalised).
fn profile(f: &PixelFilter, x: f64) -> f64 {
    match *f {
        PixelFilter::Box => 1.0,
        PixelFilter::Gaussian { radius } => {
            let sigma = radius as f64 / 3.0;
            (-x * x / (2.0 * sigma * sigma)).exp()
        }
        PixelFilter::BlackmanHarris { radius } => {
            let t = x / (2.0 * radius as f64) + 0.5;
            let w = std::f64::consts::TAU * t;
            0.35875 - 0.48829 * w.cos() + 0.14128 * (2.0 * w).cos() - 0.01168 * (3.0 * w).cos()
        }
    }
}

fn radius(f: &PixelFilter) -> f64 {
    match *f {
        PixelFilter::Box => 0.5,
        PixelFilter::Gaussian { radius } | PixelFilter::BlackmanHarris { radius } => radius as f64,
    }
}

/// Each bin's share of the filter over [-r, r], by the midpoint rule on a fine grid.
fn expected(f: &PixelFilter) -> Vec<f64> {
    let r = radius(f);
    let fine = 400;
    let mut bins = vec![0.0; BINS];
    for (b, v) in bins.iter_mut().enumerate() {
        for k in 0..fine {
            let x = -r + 2.0 * r * (b as f64 + (k as f64 + 0.5) / fine as f64) / BINS as f64;
            *v += profile(f, x);
        }
    }
    let total: f64 = bins.iter().sum();
    bins.iter().map(|v| v / total).collect()
}

/// Each bin's share of `sampler`'s x offsets over a stratified `u`, against a radius `r`.
fn sampled(sampler: &FilterSampler, r: f64) -> Vec<f64> {
    let mut bins = vec![0usize; BINS];
    for i in 0..N {
        let u = Vec2::new((i as f32 + 0.5) / N as f32, 0.5);
        let x = sampler.sample(u).x as f64;
        let b = (((x + r) / (2.0 * r)) * BINS as f64).floor().clamp(0.0, BINS as f64 - 1.0) as usize;
        bins[b] += 1;
    }
    bins.iter().map(|&c| c as f64 / N as f64).collect()
}

fn worst(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn sampled_offsets_follow_each_filters_shape() {
    let filters = [
        PixelFilter::Box,
        PixelFilter::Gaussian { radius: 1.5 },
        PixelFilter::Gaussian { radius: 2.0 },
        PixelFilter::BlackmanHarris { radius: 0.75 },
        PixelFilter::BlackmanHarris { radius: 2.0 },
    ];
    for f in &filters {
        let sampler = FilterSampler::for_filter(f);
        assert_eq!(sampler.radius() as f64, radius(f), "{f:?}: radius");
        let err = worst(&sampled(&sampler, radius(f)), &expected(f));
        println!("{f:?}: largest bin error {err:.2e}");
        assert!(err < BOUND, "{f:?}: a bin's share of the samples is {err:.2e} off the filter's");
    }
}

/// The check tells the shapes apart: each filter's samples against another filter of the same
/// radius miss by far more than the bound.
#[test]
fn another_shape_fails_the_check() {
    let pairs = [
        (PixelFilter::Gaussian { radius: 1.5 }, PixelFilter::BlackmanHarris { radius: 1.5 }),
        (PixelFilter::BlackmanHarris { radius: 2.0 }, PixelFilter::Gaussian { radius: 2.0 }),
    ];
    for (sampled_as, checked_as) in pairs {
        let err = worst(&sampled(&FilterSampler::for_filter(&sampled_as), radius(&checked_as)), &expected(&checked_as));
        println!("{sampled_as:?} checked as {checked_as:?}: {err:.2e}");
        assert!(err > 5.0 * BOUND, "{sampled_as:?} passes for {checked_as:?} ({err:.2e})");
    }
    // A box of the Gaussian's radius.
    let boxed = FilterSampler::new(1.5, |_| 1.0);
    let g = PixelFilter::Gaussian { radius: 1.5 };
    assert!(worst(&sampled(&boxed, 1.5), &expected(&g)) > 5.0 * BOUND);
}
