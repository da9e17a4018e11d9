//! The film: per-pixel accumulation of a render's samples and compositing passes.
//!
//! Pixels are independent: the pixel filter ([`crate::image::filter`]) is applied by
//! importance-sampling each camera sample's offset from the filter (weight 1, as pbrt-v4 does),
//! not by splatting into neighbours, so each pixel is the plain mean of its own samples,
//! accumulated in sample order. That makes the image independent of the thread count and lets
//! regions stitch exactly. Files are written by [`crate::output`].

use glam::Vec3;

use crate::scene::AdaptiveSampling;

/// What one camera sample tells the film.
#[derive(Clone, Copy, Debug)]
pub struct SampleValue {
    pub radiance: Vec3,
    /// 1 where the camera ray's first hit is synthetic (coverage of the inserted objects).
    pub alpha: f32,
    /// Distance to the first hit along the camera ray; infinity for a miss.
    pub depth: f32,
    /// World-space shading normal at the first hit (zero for a miss).
    pub normal: Vec3,
    pub albedo: Vec3,
    /// Fraction of the captured light that reaches a support first hit (1 elsewhere).
    pub shadow: f32,
    /// The captured radiance along the camera ray with the synthetic objects removed.
    pub plate: Vec3,
    /// 1 where the camera ray's first hit is a real surface the map holds no photograph of
    /// (the capture point never saw it: lightdepth drew it from its material or from the map
    /// along the ray), 0 elsewhere.
    pub unseen: f32,
}

impl SampleValue {
    /// A sample that saw nothing at all.
    pub const BLACK: SampleValue = SampleValue {
        radiance: Vec3::ZERO,
        alpha: 0.0,
        depth: f32::INFINITY,
        normal: Vec3::ZERO,
        albedo: Vec3::ZERO,
        shadow: 1.0,
        plate: Vec3::ZERO,
        unseen: 0.0,
    };
}

/// Running sums for one pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelSum {
    pub radiance: Vec3,
    pub alpha: f32,
    /// Nearest depth seen (the usual Z-pass convention); infinity if nothing was hit.
    pub depth: f32,
    pub normal: Vec3,
    pub albedo: Vec3,
    pub shadow: f32,
    pub plate: Vec3,
    pub unseen: f32,
    /// Sum of the squared luminance of the beauty samples (kept under adaptive sampling only,
    /// by [`Self::track`]).
    pub lum2: f32,
    pub samples: u32,
}

impl PixelSum {
    pub const EMPTY: PixelSum = PixelSum {
        radiance: Vec3::ZERO,
        alpha: 0.0,
        depth: f32::INFINITY,
        normal: Vec3::ZERO,
        albedo: Vec3::ZERO,
        shadow: 0.0,
        plate: Vec3::ZERO,
        unseen: 0.0,
        lum2: 0.0,
        samples: 0,
    };

    /// Sum the squared luminance of a sample, for adaptive sampling (after [`Self::add`] or
    /// [`Self::add_beauty`] of the same sample).
    #[inline]
    pub fn track(&mut self, s: &SampleValue) {
        self.lum2 += squared_luminance(s.radiance);
    }

    /// The relative noise that adaptive sampling tests: the standard error of the mean
    /// luminance over the square root of the mean (floored at 1e-4). `None` below two samples.
    fn noise(&self) -> Option<f64> {
        if self.samples < 2 {
            return None;
        }
        let n = self.samples as f64;
        let mean = crate::core::color::luminance(self.radiance) as f64 / n;
        // The sample variance of the luminance, then the standard error of its mean.
        let var = ((self.lum2 as f64 - n * mean * mean) / (n - 1.0)).max(0.0);
        Some((var / n).sqrt() / mean.max(1e-4).sqrt())
    }

    /// Has this pixel taken enough samples under `a` (see [`AdaptiveSampling`])?
    pub fn converged(&self, a: &AdaptiveSampling) -> bool {
        self.samples >= a.min_spp.max(2) && self.noise().is_some_and(|e| e < a.threshold as f64)
    }

    /// The samples this pixel is likely to have taken when its noise test passes under `a`, of
    /// `spp` in all (its sample count if it has converged): the noise falls as 1/√n, so it
    /// reaches the threshold after n·(noise/threshold)² samples (at least `min_spp` and one more
    /// than it has, at most `spp`). Per sample: the render tests the noise only between passes,
    /// so the caller rounds this up to the end of a pass. For the time-left estimate only; with
    /// fewer than two samples, `spp`.
    pub fn samples_needed(&self, a: &AdaptiveSampling, spp: u32) -> u32 {
        if self.converged(a) {
            return self.samples;
        }
        let need = match self.noise() {
            Some(e) => {
                let t = (a.threshold as f64).max(f64::MIN_POSITIVE);
                (self.samples as f64 * (e / t).powi(2)).ceil().min(spp as f64) as u32
            }
            None => spp,
        };
        need.max(a.min_spp).max(self.samples.saturating_add(1)).min(spp)
    }

    /// Add one sample's beauty and alpha only (the [`crate::scene::Passes::Beauty`] film); the
    /// other sums stay at their empty values. Non-finite values are dropped as in [`Self::add`].
    #[inline]
    pub fn add_beauty(&mut self, s: &SampleValue) {
        self.radiance += if s.radiance.is_finite() { s.radiance } else { Vec3::ZERO };
        self.alpha += if s.alpha.is_finite() { s.alpha } else { 0.0 };
        self.samples += 1;
    }

    /// Add one sample. Non-finite components never reach the sums (they are replaced by zero
    /// and the caller is expected to have counted them).
    #[inline]
    pub fn add(&mut self, s: &SampleValue) {
        // The common case in one test: a sum of values that is finite has only finite terms.
        let all = s.radiance + s.normal + s.albedo + s.plate;
        if (all.x + all.y + all.z + s.alpha + s.shadow + s.unseen).is_finite() {
            self.radiance += s.radiance;
            self.alpha += s.alpha;
            self.depth = self.depth.min(s.depth);
            self.normal += s.normal;
            self.albedo += s.albedo;
            self.shadow += s.shadow;
            self.plate += s.plate;
            self.unseen += s.unseen;
            self.samples += 1;
            return;
        }
        let fin = |v: Vec3| if v.is_finite() { v } else { Vec3::ZERO };
        self.radiance += fin(s.radiance);
        self.alpha += if s.alpha.is_finite() { s.alpha } else { 0.0 };
        if s.depth < self.depth {
            self.depth = s.depth;
        }
        self.normal += fin(s.normal);
        self.albedo += fin(s.albedo);
        self.shadow += if s.shadow.is_finite() { s.shadow } else { 1.0 };
        self.plate += fin(s.plate);
        self.unseen += if s.unseen.is_finite() { s.unseen } else { 0.0 };
        self.samples += 1;
    }

    /// Mean values. Depth of a pixel that never hit anything is `MISS_DEPTH`. The beauty and
    /// the shadow ratio are clamped at 0: single samples of the support control variate may be
    /// negative (their mean is not), and a pixel in a deep shadow with few samples can average
    /// below 0.
    pub fn mean(&self) -> PixelMean {
        let inv = if self.samples > 0 { 1.0 / self.samples as f32 } else { 0.0 };
        PixelMean {
            radiance: (self.radiance * inv).max(Vec3::ZERO),
            alpha: self.alpha * inv,
            depth: if self.depth.is_finite() { self.depth } else { MISS_DEPTH },
            normal: (self.normal * inv).normalize_or_zero(),
            albedo: self.albedo * inv,
            shadow: if self.samples > 0 { (self.shadow * inv).max(0.0) } else { 1.0 },
            plate: self.plate * inv,
            unseen: self.unseen * inv,
        }
    }
}

/// Depth written for pixels whose camera rays hit nothing (finite, as Blender does).
pub const MISS_DEPTH: f32 = 1e10;

/// Per-pixel means, the values written to files.
#[derive(Clone, Copy, Debug)]
pub struct PixelMean {
    pub radiance: Vec3,
    pub alpha: f32,
    pub depth: f32,
    pub normal: Vec3,
    pub albedo: Vec3,
    pub shadow: f32,
    pub plate: Vec3,
    /// The share of the pixel's samples that saw a surface the capture point never saw.
    pub unseen: f32,
}

/// A rectangle of pixels `[x0, x1) × [y0, y1)` of a `width × height` frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Region {
    pub fn full(width: u32, height: u32) -> Region {
        Region { x0: 0, y0: 0, x1: width, y1: height }
    }
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }
    pub fn pixel_count(&self) -> usize {
        self.width() as usize * self.height() as usize
    }
}

/// The squared luminance of a sample's beauty, zero where the film drops it as non-finite.
#[inline]
fn squared_luminance(c: Vec3) -> f32 {
    let y = crate::core::color::luminance(c);
    if y.is_finite() { y * y } else { 0.0 }
}

/// The accumulated image of a region of the frame.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub region: Region,
    pub pixels: Vec<PixelSum>,
    /// Rendered with adaptive sampling: the EXR then also holds each pixel's sample count.
    pub adaptive: bool,
    /// Each pixel's samples per mesh for the ID mattes, beside `pixels`; empty without them.
    pub ids: Vec<crate::image::cryptomatte::IdCounts>,
    /// Each pixel's sums per light pass, beside `pixels`; empty without them.
    pub lights: Vec<crate::image::light_passes::LightSums>,
}

impl Film {
    pub fn new(width: u32, height: u32, region: Region) -> Film {
        Film {
            width,
            height,
            region,
            pixels: vec![PixelSum::EMPTY; region.pixel_count()],
            adaptive: false,
            ids: Vec::new(),
            lights: Vec::new(),
        }
    }

    /// Mean values of every pixel, row-major over the region.
    pub fn means(&self) -> Vec<PixelMean> {
        self.pixels.iter().map(PixelSum::mean).collect()
    }

    /// Whether the film keeps ID counts for the ID mattes, one per pixel.
    pub fn has_ids(&self) -> bool {
        !self.ids.is_empty() && self.ids.len() == self.pixels.len()
    }

    /// Whether the film keeps light-pass sums, one per pixel.
    pub fn has_lights(&self) -> bool {
        !self.lights.is_empty() && self.lights.len() == self.pixels.len()
    }

    /// Smallest and largest per-pixel sample counts.
    pub fn sample_range(&self) -> (u32, u32) {
        let min = self.pixels.iter().map(|p| p.samples).min().unwrap_or(0);
        let max = self.pixels.iter().map(|p| p.samples).max().unwrap_or(0);
        (min, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_samples_never_reach_the_sums() {
        let mut p = PixelSum::EMPTY;
        let mut s = SampleValue::BLACK;
        s.radiance = Vec3::new(f32::NAN, 1.0, f32::INFINITY);
        p.add(&s);
        let m = p.mean();
        assert!(m.radiance.is_finite() && m.depth.is_finite());
        assert_eq!(m.depth, MISS_DEPTH);
    }

    #[test]
    fn samples_needed_predicts_where_the_noise_test_passes() {
        let a = AdaptiveSampling { threshold: 0.05, min_spp: 16 };
        let mut p = PixelSum::EMPTY;
        let mut s = SampleValue::BLACK;
        let mut add = |p: &mut PixelSum, i: u32| {
            // Luminance alternating 0.5 and 1.5 (grey, so luminance = the value).
            s.radiance = Vec3::splat(if i.is_multiple_of(2) { 0.5 } else { 1.5 });
            p.add(&s);
            p.track(&s);
        };
        add(&mut p, 0);
        assert_eq!(p.samples_needed(&a, 1000), 1000);
        for i in 1..16 {
            add(&mut p, i);
        }
        let predicted = p.samples_needed(&a, 1000);
        assert!(predicted > 16, "{predicted}");
        assert_eq!(p.samples_needed(&a, 40), 40);
        let mut i = 16;
        while !p.converged(&a) {
            add(&mut p, i);
            i += 1;
        }
        // The two-valued stream's variance estimate settles, so the prediction from 16 samples
        // (107) lands within a few samples of where the test passes (102).
        assert!(p.samples.abs_diff(predicted) <= predicted / 10, "{} against {predicted}", p.samples);
        assert_eq!(p.samples_needed(&a, 1000), p.samples);
        // At the threshold exactly the test (noise < threshold) has not passed: one more at least.
        let mut q = PixelSum::EMPTY;
        for i in 0..16 {
            add(&mut q, i);
        }
        let at = AdaptiveSampling { threshold: q.noise().unwrap() as f32, min_spp: 16 };
        if !q.converged(&at) {
            assert!(q.samples_needed(&at, 1000) > 16);
        }
    }
}
