//! Support vertices (eq. 3): a real surface's photographed radiance M scaled by the share of
//! its irradiance E0 that synthetic objects leave unblocked (eq. 3 as written, the shared-sample
//! ratio or the control variate), its light from synthetic emitters, and the bounce that
//! carries colour bleeding towards the synthetic objects.

use std::f32::consts::PI;

use glam::Vec3;

use super::synthetic::{mis, shadow_end};
use super::{Counters, Integrator, SUPPORT_DIMS, Surf};
use crate::accel::RayEngine;
use crate::core::color::luminance;
use crate::core::visibility::PrimClass;
use crate::method::irradiance::support_sample_weight;
use crate::scene::SupportEstimator;
use crate::shading::bsdf::{Frame, cosine_hemisphere};
use crate::shading::sampler::Sampler;

impl<E: RayEngine> Integrator<'_, E> {
    /// Does map pixel `(x, y)` lie on a support mesh? Such lights are the support surface
    /// itself: from a synthetic point they are reached by BSDF rays that hit the support mesh,
    /// whose radiance includes the synthetic objects' shadows on it, and never by NEE (which
    /// could only see the unshadowed M, and whose shadow ray would be blocked by the very surface
    /// that emits the light at shallow angles — sampled points keep their pixel's depth and lie up
    /// to half a footprint off the surface).
    #[inline]
    pub(super) fn texel_on_support(&self, x: u32, y: u32) -> bool {
        self.surfaces.as_ref().is_some_and(|s| s.on_support(x, y))
    }

    /// Radiance a support point sends towards `wo` (eq. 3 or a variant), with its shadow ratio
    /// the Lambertian albedo π·ES that continues the path, and the captured radiance M(p̂).
    pub(super) fn support(
        &self,
        s: &Surf,
        wo: Vec3,
        depth: u32,
        sampler: &mut Sampler,
        c: &mut Counters,
    ) -> (Vec3, f32, Vec3, Vec3) {
        let Some(map) = self.map else { return (Vec3::ZERO, 1.0, Vec3::ZERO, Vec3::ZERO) };
        let m = self.m_of(map, s);
        let Some(cache) = self.e0.as_ref().filter(|_| self.has_synthetic) else {
            return (m, 1.0, Vec3::ZERO, m);
        };
        let Some(side) = cache.plane_side(s.mesh, s.prim, wo) else { return (m, 1.0, Vec3::ZERO, m) };
        let (e0, n) = cache.e0_on(side, s.p);
        let n_samples = self.opts.support_samples.clamp(1, 32);
        let emitter_normals = self.surfaces.as_deref().filter(|_| self.opts.emitter_cosines);
        let (mut sum_w, mut sum_vw) = (Vec3::ZERO, Vec3::ZERO);
        for j in 0..n_samples {
            sampler.set_dimension(SUPPORT_DIMS + depth * 64 + 2 * j);
            let u = sampler.next_2d();
            let uc = sampler.next_1d();
            let sampled = match &self.support_lights {
                Some(lights) => lights.sample(cache, map, emitter_normals, side, uc, u, s.p),
                None => map.sample(u, s.p),
            };
            let Some(ls) = sampled else { continue };
            let r = if ls.position.is_some() { self.emitter_ratio(ls.pixel.0, ls.pixel.1, ls.wi) } else { 1.0 };
            let w = support_sample_weight(map, s.p, n, &ls) * r;
            if w == Vec3::ZERO {
                continue;
            }
            sum_w += w;
            let ray = self.shadow_ray(s, n, ls.wi, ls.position, self.opts.shadow_margin);
            c.shadow_rays += 1;
            if !self.engine.occluded(&ray, PrimClass::Support) {
                sum_vw += w;
            }
        }
        let nf = n_samples as f32;
        let safe_div = |a: Vec3, b: Vec3, fallback: Vec3| {
            Vec3::select(b.cmpgt(Vec3::ZERO), a / b.max(Vec3::splat(f32::MIN_POSITIVE)), fallback)
        };
        let lo = match self.opts.support_estimator {
            SupportEstimator::Eq3 => m * safe_div(sum_vw / nf, e0, Vec3::ZERO),
            SupportEstimator::Ratio => m * safe_div(sum_vw, sum_w, Vec3::ONE),
            // Not clamped at 0: a blocked sample may weigh more than E0 (light sampling follows
            // the plane's averaged weights and the map's luminance, not this receiver's
            // weights), and clamping each such sample
            // would make shadows too light. The pixel's mean is clamped instead (`PixelSum::mean`).
            SupportEstimator::ControlVariate => m * (Vec3::ONE - safe_div(sum_w - sum_vw, e0 * nf, Vec3::ZERO)),
        };
        let lm = luminance(m);
        let shadow = match luminance(lo) / lm {
            r if lm > 0.0 && r.is_finite() => r.min(4.0),
            _ => 1.0,
        };
        let rho = safe_div(m * PI, e0, Vec3::ZERO).clamp(Vec3::ZERO, Vec3::ONE);
        (lo, shadow, rho, m)
    }

    /// NEE from a support point towards synthetic emitters (their light on the real surface),
    /// MIS-weighted against the bounce drawn from `org`, the bounce ray's origin.
    pub(super) fn support_emitters(
        &self,
        s: &Surf,
        n: Vec3,
        org: Vec3,
        rho: Vec3,
        sampler: &mut Sampler,
        c: &mut Counters,
    ) -> Vec3 {
        if self.tri_lights.is_empty() {
            return Vec3::ZERO;
        }
        let uc = sampler.next_1d();
        let u = sampler.next_2d();
        let Some(ls) = self.tri_lights.sample(uc, u, s.p) else { return Vec3::ZERO };
        let cos = n.dot(ls.wi);
        if cos <= 0.0 {
            return Vec3::ZERO;
        }
        let end = shadow_end(&ls);
        c.shadow_rays += 1;
        if self.engine.occluded(&self.shadow_ray(s, n, ls.wi, Some(end), 1e-4), PrimClass::Support) {
            return Vec3::ZERO;
        }
        let pdf_b = self.support_bounce_pdf(org, n, ls.wi);
        rho / PI * ls.radiance * (cos / ls.pdf) * mis(ls.pdf, pdf_b)
    }

    /// A support vertex's bounce from `p` (unit normal `n`): direction, solid-angle pdf, and the
    /// Lambertian's cos/(π·pdf), which multiplies the albedo π·ES (exactly 1 for cosine sampling).
    /// The direction takes the sampler's next pair; a guided bounce picks its sphere from
    /// dimension `pick_dim`.
    // Always: the path loop has a copy with and one without light passes, and one call site
    // each no longer gets the inliner's bonus for a function's only caller.
    #[inline(always)]
    pub(super) fn support_bounce(
        &self,
        p: Vec3,
        n: Vec3,
        sampler: &mut Sampler,
        pick_dim: u32,
    ) -> Option<(Vec3, f32, f32)> {
        match &self.support_bounce {
            Some(b) => {
                let u = sampler.next_2d();
                sampler.set_dimension(pick_dim);
                let (wi, pdf) = b.sample(p, n, sampler.next_1d(), u)?;
                let cos = n.dot(wi);
                (cos > 0.0).then(|| (wi, pdf, cos / (PI * pdf)))
            }
            None => {
                let wi_l = cosine_hemisphere(sampler.next_2d());
                (wi_l.z > 0.0).then(|| (Frame::from_normal(n).to_world(wi_l), wi_l.z / PI, 1.0))
            }
        }
    }

    /// The pdf with which [`Self::support_bounce`] at `p` draws unit `wi`.
    #[inline]
    pub(super) fn support_bounce_pdf(&self, p: Vec3, n: Vec3, wi: Vec3) -> f32 {
        match &self.support_bounce {
            Some(b) => b.pdf(p, n, wi),
            None => n.dot(wi).max(0.0) / PI,
        }
    }
}
