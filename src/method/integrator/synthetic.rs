//! Synthetic vertices (eq. 1): next-event estimation on the map's positioned lights and on
//! emissive triangles, combined with BSDF sampling by the power heuristic; the BSDF and
//! emission each material stands for.

use glam::Vec3;

use super::{Integrator, Surf};
use crate::accel::RayEngine;
use crate::core::color::luminance;
use crate::core::ray::{Ray, offset_origin_coarse};
use crate::scene::material::Material;
use crate::shading::bsdf::{Bsdf, Frame};
use crate::shading::sampler::Sampler;

/// Where a shadow ray to an emitter sample `ls` ends: the sample point lifted off its triangle
/// towards the receiver (by the coarse bound: the ray only ends a little early).
#[inline]
pub(super) fn shadow_end(ls: &crate::shading::emissive::TriangleLightSample) -> Vec3 {
    offset_origin_coarse(ls.position, if ls.normal.dot(ls.wi) > 0.0 { -ls.normal } else { ls.normal })
}

/// Power heuristic (β = 2) weight of a strategy with pdf `a` against one with pdf `b`. Where
/// the squares overflow (pdfs beyond ~1.8e19), the weight comes from the pdfs' ratio instead;
/// with no other strategy (b not > 0) it is 1.
#[inline]
pub(super) fn mis(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 && (a2 + b2).is_finite() {
        return a2 / (a2 + b2);
    }
    if !(b > 0.0) {
        return 1.0;
    }
    if !(a > 0.0) {
        return 0.0;
    }
    // Both positive and a square overflowed (or a pdf is +inf): a²/(a² + b²) = 1/(1 + (b/a)²),
    // which goes to 0 as (b/a)² overflows; two infinite pdfs weigh alike.
    let r = b / a;
    if r.is_nan() { 0.5 } else { 1.0 / (1.0 + r * r) }
}

/// Bsdf for a material.
pub fn bsdf_of(m: &Material) -> Bsdf {
    match *m {
        Material::Diffuse { albedo, .. } => Bsdf::Lambert { albedo },
        Material::Emissive { albedo, .. } => Bsdf::Lambert { albedo },
        Material::Mirror { reflectance } => Bsdf::Mirror { reflectance },
        Material::Dielectric { ior, roughness } => {
            let alpha = roughness * roughness;
            if alpha < Bsdf::MIN_ALPHA {
                Bsdf::SmoothDielectric { eta: ior }
            } else {
                Bsdf::RoughDielectric { eta: ior, alpha }
            }
        }
        Material::Conductor { eta, k, roughness } => {
            let alpha = roughness * roughness;
            if alpha < Bsdf::MIN_ALPHA {
                Bsdf::SmoothConductor { eta, k }
            } else {
                Bsdf::RoughConductor { eta, k, alpha }
            }
        }
    }
}

pub(super) fn emission_of(m: &Material) -> Option<(Vec3, bool)> {
    match *m {
        Material::Emissive { radiance, two_sided, .. } if luminance(radiance) > 0.0 => Some((radiance, two_sided)),
        _ => None,
    }
}

impl<E: RayEngine> Integrator<'_, E> {
    /// The emitter-cosine factor of a positioned map light of pixel `(x, y)` reached along unit
    /// `wi` (see [`crate::method::map_surfaces`]); 1 with facing patches or without surfaces.
    // Always: the path loop has a copy with and one without light passes, and one call site
    // each no longer gets the inliner's bonus for a function's only caller.
    #[inline(always)]
    pub(super) fn emitter_ratio(&self, x: u32, y: u32, wi: Vec3) -> f32 {
        match &self.surfaces {
            Some(s) if self.opts.emitter_cosines => s.ratio(x, y, wi),
            _ => 1.0,
        }
    }

    /// Next-event estimation at a scattering vertex: the shadow ray to a sampled light and the
    /// contribution it brings if nothing blocks it (`None` when the sample brings nothing).
    // Always: the path loop has a copy with and one without light passes, and one call site
    // each no longer gets the inliner's bonus for a function's only caller.
    #[inline(always)]
    pub(super) fn nee_sample(
        &self,
        s: &Surf,
        frame: &Frame,
        wo_l: Vec3,
        bsdf: &Bsdf,
        sampler: &mut Sampler,
    ) -> Option<(Ray, Vec3)> {
        let uc = sampler.next_1d();
        let u = sampler.next_2d();
        let (wi, le, pdf, end, margin) = if uc < self.map_select {
            let map = self.map?;
            let ls = map.sample(u, s.p)?;
            if self.texel_on_support(ls.pixel.0, ls.pixel.1) {
                return None;
            }
            let r = if ls.position.is_some() { self.emitter_ratio(ls.pixel.0, ls.pixel.1, ls.wi) } else { 1.0 };
            if !(r > 0.0) {
                return None;
            }
            (ls.wi, ls.radiance, ls.pdf * self.map_select / r, ls.position, self.opts.shadow_margin)
        } else {
            let uc = ((uc - self.map_select) / (1.0 - self.map_select)).min(1.0 - f32::EPSILON);
            let ls = self.tri_lights.sample(uc, u, s.p)?;
            let end = shadow_end(&ls);
            (ls.wi, ls.radiance, ls.pdf * (1.0 - self.map_select), Some(end), 1e-4)
        };
        let transmissive = bsdf.is_transmissive();
        if !transmissive && wi.dot(s.ng) <= 0.0 {
            return None;
        }
        let wi_l = frame.to_local(wi);
        let (f, pdf_b) = bsdf.eval(wo_l, wi_l);
        if f == Vec3::ZERO {
            return None;
        }
        let side = if wi.dot(s.ng) > 0.0 { s.ng } else { -s.ng };
        let ray = self.shadow_ray(s, side, wi, end, margin);
        Some((ray, f * le * (wi_l.z.abs() / pdf) * mis(pdf, pdf_b)))
    }
}
