//! BSDFs in a local shading frame (normal = +Z): evaluation, sampling and pdfs.
//!
//! Lambertian diffuse, smooth and GGX-rough conductors (complex Fresnel, visible-normal
//! sampling with spherical caps, height-correlated Smith masking), a tinted mirror (and its
//! GGX-rough version, which only [`Bsdf::regularized`] makes) and a smooth or GGX-rough
//! dielectric (Walter et al. 2007: reflection and refraction through sampled visible normals).
//! Delta lobes report `delta = true`; their `eval`/`pdf` are zero. Opaque lobes are one-sided:
//! the integrator flips the frame so that `wo.z > 0` for them; dielectrics see `wo` on either
//! side. Directions are unit vectors pointing away from the surface.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

use crate::core::sampling::concentric_disk;
use crate::core::trig::sin_cos_turns;

/// An orthonormal frame around a normal.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub t: Vec3,
    pub b: Vec3,
    pub n: Vec3,
}

impl Frame {
    /// A frame with `n` as its Z axis (Duff et al. 2017 branchless ONB). `n` must be unit.
    #[inline]
    pub fn from_normal(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bt = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { t, b: bt, n }
    }
    #[inline]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }
    #[inline]
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

/// The scattering model at a surface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    Lambert {
        albedo: Vec3,
    },
    SmoothConductor {
        eta: Vec3,
        k: Vec3,
    },
    RoughConductor {
        eta: Vec3,
        k: Vec3,
        alpha: f32,
    },
    Mirror {
        reflectance: Vec3,
    },
    /// A tinted mirror roughened to a GGX lobe of width `alpha` (constant Fresnel
    /// `reflectance`): what [`Bsdf::regularized`] turns a mirror into.
    RoughMirror {
        reflectance: Vec3,
        alpha: f32,
    },
    /// Smooth dielectric; `eta` is the interior IOR over the exterior one.
    SmoothDielectric {
        eta: f32,
    },
    /// Rough dielectric (frosted glass): GGX microfacets of width `alpha`, each a smooth
    /// interface; `eta` as for [`Bsdf::SmoothDielectric`].
    RoughDielectric {
        eta: f32,
        alpha: f32,
    },
}

/// A sampled direction with its throughput weight `f·|cos θi| / pdf`.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3,
    pub weight: Vec3,
    /// Solid-angle pdf; for delta lobes the discrete probability of the chosen lobe.
    pub pdf: f32,
    pub delta: bool,
}

/// Cosine-weighted hemisphere sample (Malley's method, concentric disk).
#[inline]
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Unpolarized Fresnel reflectance of a conductor with complex IOR `eta + i k`, per channel.
pub fn fresnel_conductor(cos_i: f32, eta: Vec3, k: Vec3) -> Vec3 {
    let f = |eta: f32, k: f32| -> f32 {
        let c = cos_i.clamp(0.0, 1.0);
        let c2 = c * c;
        let s2 = 1.0 - c2;
        let e2 = eta * eta;
        let k2 = k * k;
        let t0 = e2 - k2 - s2;
        let a2b2 = (t0 * t0 + 4.0 * e2 * k2).max(0.0).sqrt();
        let a = (0.5 * (a2b2 + t0)).max(0.0).sqrt();
        let t1 = a2b2 + c2;
        let t2 = 2.0 * c * a;
        let rs = (t1 - t2) / (t1 + t2).max(1e-12);
        let t3 = c2 * a2b2 + s2 * s2;
        let t4 = t2 * s2;
        let rp = rs * (t3 - t4) / (t3 + t4).max(1e-12);
        (0.5 * (rp + rs)).clamp(0.0, 1.0)
    };
    Vec3::new(f(eta.x, k.x), f(eta.y, k.y), f(eta.z, k.z))
}

/// Fresnel reflectance of a smooth dielectric interface; `cos_i` is signed (negative = the
/// ray arrives from inside), `eta` interior over exterior.
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let (cos_i, eta) = if cos_i < 0.0 { (-cos_i, 1.0 / eta) } else { (cos_i, eta) };
    let cos_i = cos_i.min(1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// GGX (Trowbridge–Reitz) isotropic microfacet distribution.
mod ggx {
    use super::*;

    #[inline]
    pub fn d(h: Vec3, alpha: f32) -> f32 {
        let a2 = alpha * alpha;
        let c2 = h.z * h.z;
        let t = c2 * (a2 - 1.0) + 1.0;
        a2 / (PI * t * t).max(1e-20)
    }

    #[inline]
    pub fn lambda(w: Vec3, alpha: f32) -> f32 {
        let c2 = w.z * w.z;
        if c2 <= 0.0 {
            return f32::INFINITY;
        }
        let tan2 = ((1.0 - c2) / c2).max(0.0);
        0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
    }

    #[inline]
    pub fn g1(w: Vec3, alpha: f32) -> f32 {
        1.0 / (1.0 + lambda(w, alpha))
    }

    /// Height-correlated masking-shadowing.
    #[inline]
    pub fn g2(wo: Vec3, wi: Vec3, alpha: f32) -> f32 {
        1.0 / (1.0 + lambda(wo, alpha) + lambda(wi, alpha))
    }

    /// Sample a visible normal for `wo` (upper hemisphere) by the spherical-cap method
    /// (Dupuy & Benyoub 2023).
    pub fn sample_visible(wo: Vec3, alpha: f32, u: Vec2) -> Vec3 {
        let ws = Vec3::new(wo.x * alpha, wo.y * alpha, wo.z).normalize_or(Vec3::Z);
        let (sp, cp) = sin_cos_turns(u.x);
        let z = (1.0 - u.y) * (1.0 + ws.z) - ws.z;
        let st = (1.0 - z * z).clamp(0.0, 1.0).sqrt();
        let c = Vec3::new(st * cp, st * sp, z);
        let h = c + ws;
        Vec3::new(h.x * alpha, h.y * alpha, h.z.max(0.0)).normalize_or(Vec3::Z)
    }

    /// Solid-angle pdf of `wi` under visible-normal sampling for `wo`.
    #[inline]
    pub fn pdf(wo: Vec3, wi: Vec3, alpha: f32) -> f32 {
        let h = (wo + wi).normalize_or_zero();
        if h.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let dwo = g1(wo, alpha) * wo.dot(h).max(0.0) * d(h, alpha) / wo.z;
        dwo / (4.0 * wo.dot(h).abs()).max(1e-20)
    }

    /// A GGX reflection lobe with Fresnel term `fresnel(cos θ_h)`: its value (without the
    /// cosine) and the visible-normal pdf of `wi`.
    #[inline(always)]
    pub fn eval(wo: Vec3, wi: Vec3, alpha: f32, fresnel: impl Fn(f32) -> Vec3) -> (Vec3, f32) {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        let h = (wo + wi).normalize_or_zero();
        if h == Vec3::ZERO {
            return (Vec3::ZERO, 0.0);
        }
        let f = fresnel(wi.dot(h)) * d(h, alpha) * g2(wo, wi, alpha) / (4.0 * wo.z * wi.z);
        (f, pdf(wo, wi, alpha))
    }

    /// Sample the lobe of [`eval`] by its visible normals.
    #[inline(always)]
    pub fn sample(wo: Vec3, alpha: f32, u: Vec2, fresnel: impl Fn(f32) -> Vec3) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        // With the visible-normal pdf D_wo(h)/(4 wo·h) = G1(wo)·D(h)/(4 wo.z), the weight
        // f·cos/pdf reduces to F·G2/G1(wo): no second evaluation of the lobe.
        let h = sample_visible(wo, alpha, u);
        let cos_oh = wo.dot(h);
        let wi = 2.0 * cos_oh * h - wo;
        if !(wi.z > 0.0 && cos_oh > 0.0 && wi.is_finite()) {
            return None;
        }
        let (lo, li) = (lambda(wo, alpha), lambda(wi, alpha));
        let pdf = d(h, alpha) / ((1.0 + lo) * 4.0 * wo.z);
        let weight = fresnel(cos_oh) * ((1.0 + lo) / (1.0 + lo + li));
        (pdf > 0.0 && pdf.is_finite() && weight.is_finite()).then_some(BsdfSample { wi, weight, pdf, delta: false })
    }
}

/// `wo` refracted through a surface of unit normal `n` on `wo`'s side, into a medium `etap` times
/// denser (Snell); `None` under total internal reflection.
#[inline]
fn refract(wo: Vec3, n: Vec3, etap: f32) -> Option<Vec3> {
    let cos_i = wo.dot(n);
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (etap * etap);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-wo / etap + n * (cos_i / etap - cos_t)).normalize_or_zero())
}

/// The GGX rough dielectric in the local frame (normal +Z; `wo` on either side).
mod rough_dielectric {
    use super::*;

    /// Relative IOR across the interface for light leaving toward `wo`: η(far side)/η(wo's side).
    #[inline]
    fn etap(wo_z: f32, eta: f32) -> f32 {
        if wo_z > 0.0 { eta } else { 1.0 / eta }
    }

    /// The visible-normal density of microfacet normal `h` (h.z > 0) seen from `wo` (either side).
    #[inline]
    fn d_visible(wo: Vec3, h: Vec3, alpha: f32) -> f32 {
        ggx::g1(wo, alpha) / wo.z.abs() * ggx::d(h, alpha) * wo.dot(h).abs()
    }

    /// Value (no cosine) and pdf of `wi` for `wo`, given the microfacet normal `h` (h.z > 0)
    /// that connects them and whether `wi` is a reflection.
    #[inline]
    fn lobe(wo: Vec3, wi: Vec3, h: Vec3, reflect: bool, eta: f32, alpha: f32) -> (Vec3, f32) {
        let (ci, co) = (wi.z, wo.z);
        // Microfacets seen from behind by either direction contribute nothing.
        if wi.dot(h) * ci <= 0.0 || wo.dot(h) * co <= 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        let f = fresnel_dielectric(wo.dot(h), eta);
        let (dh, g, dv) = (ggx::d(h, alpha), ggx::g2(wo, wi, alpha), d_visible(wo, h, alpha));
        if reflect {
            let value = f * dh * g / (4.0 * ci * co).abs();
            let pdf = dv / (4.0 * wo.dot(h).abs()) * f;
            return (Vec3::splat(value), pdf);
        }
        let e = etap(co, eta);
        // (wi·h + wo·h / e)², from the unnormalized half vector wo + e·wi, whose length is e times
        // that sum: the dot products' form cancels to a percent near grazing transmission.
        let denom2 = (wo + wi * e).length_squared() / (e * e);
        if !(denom2 > 0.0) {
            return (Vec3::ZERO, 0.0);
        }
        // Walter et al. (2007) eq. 21, with radiance compressed by 1/etap² (as the smooth
        // interface does).
        let value = (1.0 - f) * dh * g * (wi.dot(h) * wo.dot(h) / (denom2 * ci * co)).abs() / (e * e);
        let pdf = dv * wi.dot(h).abs() / denom2 * (1.0 - f);
        (Vec3::splat(value), pdf)
    }

    pub fn eval(wo: Vec3, wi: Vec3, eta: f32, alpha: f32) -> (Vec3, f32) {
        if wo.z == 0.0 || wi.z == 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        let reflect = wo.z * wi.z > 0.0;
        // The generalized half vector (Walter et al. eq. 16), turned to +Z.
        let h = if reflect { wo + wi } else { wo + wi * etap(wo.z, eta) };
        let h = h.normalize_or_zero();
        if h == Vec3::ZERO || !h.is_finite() {
            return (Vec3::ZERO, 0.0);
        }
        let h = if h.z < 0.0 { -h } else { h };
        lobe(wo, wi, h, reflect, eta, alpha)
    }

    pub fn sample(wo: Vec3, uc: f32, u: Vec2, eta: f32, alpha: f32) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        // Visible normals of the side `wo` is on (the distribution is symmetric in z).
        let up = if wo.z > 0.0 { wo } else { -wo };
        let h = ggx::sample_visible(up, alpha, u);
        let f = fresnel_dielectric(wo.dot(h), eta);
        let wi = if uc < f {
            let wi = 2.0 * wo.dot(h) * h - wo;
            if wi.z * wo.z <= 0.0 {
                return None;
            }
            wi
        } else {
            // Refraction through the microfacet, its normal turned to `wo`'s side (total internal
            // reflection has f = 1 and was taken above).
            let wi = refract(wo, if wo.dot(h) > 0.0 { h } else { -h }, etap(wo.z, eta))?;
            if wi.z * wo.z >= 0.0 {
                return None;
            }
            wi
        };
        let (value, pdf) = lobe(wo, wi, h, wi.z * wo.z > 0.0, eta, alpha);
        let weight = value * (wi.z.abs() / pdf);
        (pdf > 0.0 && pdf.is_finite() && weight.is_finite()).then_some(BsdfSample { wi, weight, pdf, delta: false })
    }
}

/// The Lambertian BSDF's value and pdf (local frame).
#[inline(always)]
fn lambert_eval(albedo: Vec3, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return (Vec3::ZERO, 0.0);
    }
    (albedo * FRAC_1_PI, wi.z * FRAC_1_PI)
}

/// A cosine-weighted sample of the Lambertian BSDF (local frame).
#[inline(always)]
fn lambert_sample(albedo: Vec3, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
    if wo.z <= 0.0 {
        return None;
    }
    let wi = cosine_hemisphere(u);
    if wi.z <= 0.0 {
        return None;
    }
    Some(BsdfSample { wi, weight: albedo, pdf: wi.z * FRAC_1_PI, delta: false })
}

#[inline]
fn reflect_z(w: Vec3) -> Vec3 {
    Vec3::new(-w.x, -w.y, w.z)
}

impl Bsdf {
    /// This model on a path that has already scattered diffusely, regularized to GGX width at
    /// least `alpha` (≥ [`Bsdf::MIN_ALPHA`]): mirrors and smooth conductors become rough
    /// reflectors, smooth glass becomes rough glass, rough lobes narrower than `alpha` widen to
    /// it, and diffuse models stay as they are. A reflective caustic (a lamp seen in a mirror ball,
    /// on the table under it) then blurs slightly and can be reached by light sampling, instead
    /// of only by BSDF rays that happen to hit the lamp's reflection (fireflies).
    pub fn regularized(self, alpha: f32) -> Bsdf {
        let alpha = alpha.max(Bsdf::MIN_ALPHA);
        match self {
            Bsdf::Mirror { reflectance } => Bsdf::RoughMirror { reflectance, alpha },
            Bsdf::RoughMirror { reflectance, alpha: a } => Bsdf::RoughMirror { reflectance, alpha: a.max(alpha) },
            Bsdf::SmoothConductor { eta, k } => Bsdf::RoughConductor { eta, k, alpha },
            Bsdf::RoughConductor { eta, k, alpha: a } => Bsdf::RoughConductor { eta, k, alpha: a.max(alpha) },
            Bsdf::SmoothDielectric { eta } => Bsdf::RoughDielectric { eta, alpha },
            Bsdf::RoughDielectric { eta, alpha: a } => Bsdf::RoughDielectric { eta, alpha: a.max(alpha) },
            Bsdf::Lambert { .. } => self,
        }
    }

    /// True if every lobe is a delta distribution (no point in light sampling).
    pub fn is_delta(&self) -> bool {
        matches!(self, Bsdf::SmoothConductor { .. } | Bsdf::Mirror { .. } | Bsdf::SmoothDielectric { .. })
    }

    /// True for the Lambertian model (the light passes' diffuse lobe).
    pub fn is_lambertian(&self) -> bool {
        matches!(self, Bsdf::Lambert { .. })
    }

    /// True for materials that let light through (two-sided interaction).
    pub fn is_transmissive(&self) -> bool {
        matches!(self, Bsdf::SmoothDielectric { .. } | Bsdf::RoughDielectric { .. })
    }

    /// Does [`Bsdf::sample`] use its lobe-choice number `uc`? (Only the dielectric, which picks
    /// reflection or refraction; every other model has one lobe.)
    pub fn uses_lobe_choice(&self) -> bool {
        matches!(self, Bsdf::SmoothDielectric { .. } | Bsdf::RoughDielectric { .. })
    }

    /// Rough-conductor alphas below this are treated as smooth (their GGX lobe is numerically
    /// a delta and importance sampling with a finite pdf would fail).
    pub const MIN_ALPHA: f32 = 1e-3;

    /// BSDF value `f(wo, wi)` (without the cosine) and the pdf of sampling `wi`, both local.
    ///
    /// The Lambertian case, the common one and a few instructions, is inlined at the call
    /// site, where its result stays in registers; the other lobes are one call away.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        match *self {
            Bsdf::Lambert { albedo } => lambert_eval(albedo, wo, wi),
            _ => self.eval_lobes(wo, wi),
        }
    }

    /// [`Self::eval`] of the models other than Lambert.
    #[inline(never)]
    fn eval_lobes(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        match *self {
            Bsdf::Lambert { albedo } => lambert_eval(albedo, wo, wi),
            Bsdf::RoughConductor { eta, k, alpha } => ggx::eval(wo, wi, alpha, |c| fresnel_conductor(c, eta, k)),
            Bsdf::RoughMirror { reflectance, alpha } => ggx::eval(wo, wi, alpha, |_| reflectance),
            Bsdf::RoughDielectric { eta, alpha } => rough_dielectric::eval(wo, wi, eta, alpha),
            Bsdf::SmoothConductor { .. } | Bsdf::Mirror { .. } | Bsdf::SmoothDielectric { .. } => (Vec3::ZERO, 0.0),
        }
    }

    /// Sample an incident direction for `wo`. `uc` picks a lobe, `u` the direction. Inlined
    /// for Lambert as [`Self::eval`] is.
    #[inline]
    pub fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        match *self {
            Bsdf::Lambert { albedo } => lambert_sample(albedo, wo, u),
            _ => self.sample_lobes(wo, uc, u),
        }
    }

    /// [`Self::sample`] of the models other than Lambert.
    #[inline(never)]
    fn sample_lobes(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        match *self {
            Bsdf::Lambert { albedo } => lambert_sample(albedo, wo, u),
            Bsdf::SmoothConductor { eta, k } => {
                if wo.z <= 0.0 {
                    return None;
                }
                let wi = reflect_z(wo);
                Some(BsdfSample { wi, weight: fresnel_conductor(wo.z, eta, k), pdf: 1.0, delta: true })
            }
            Bsdf::Mirror { reflectance } => {
                if wo.z <= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi: reflect_z(wo), weight: reflectance, pdf: 1.0, delta: true })
            }
            Bsdf::RoughConductor { eta, k, alpha } => ggx::sample(wo, alpha, u, |c| fresnel_conductor(c, eta, k)),
            Bsdf::RoughMirror { reflectance, alpha } => ggx::sample(wo, alpha, u, |_| reflectance),
            Bsdf::SmoothDielectric { eta } => {
                let r = fresnel_dielectric(wo.z, eta);
                if uc < r {
                    return Some(BsdfSample { wi: reflect_z(wo), weight: Vec3::ONE, pdf: r, delta: true });
                }
                // Refraction through the interface; `etap` is the IOR ratio across it (total
                // internal reflection has r = 1 and was taken above).
                let (n, etap) = if wo.z > 0.0 { (Vec3::Z, eta) } else { (-Vec3::Z, 1.0 / eta) };
                let wi = refract(wo, n, etap)?;
                // Radiance is compressed by 1/etap² crossing into the denser medium.
                let weight = Vec3::splat(1.0 / (etap * etap));
                Some(BsdfSample { wi, weight, pdf: 1.0 - r, delta: true })
            }
            Bsdf::RoughDielectric { eta, alpha } => rough_dielectric::sample(wo, uc, u, eta, alpha),
        }
    }

    /// The hemispherical albedo used for the albedo pass and Russian roulette hints.
    /// This BSDF with its diffuse reflectance multiplied by `texel` (a texture's value at the
    /// shading point); the other lobes are not textured.
    #[inline]
    pub fn textured(self, texel: Vec3) -> Bsdf {
        match self {
            Bsdf::Lambert { albedo } => Bsdf::Lambert { albedo: albedo * texel },
            other => other,
        }
    }

    #[inline]
    pub fn albedo(&self) -> Vec3 {
        match *self {
            Bsdf::Lambert { albedo } => albedo,
            Bsdf::SmoothConductor { eta, k } | Bsdf::RoughConductor { eta, k, .. } => fresnel_conductor(1.0, eta, k),
            Bsdf::Mirror { reflectance } | Bsdf::RoughMirror { reflectance, .. } => reflectance,
            Bsdf::SmoothDielectric { .. } | Bsdf::RoughDielectric { .. } => Vec3::ONE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform_sphere(u: Vec2) -> Vec3 {
        let z = 1.0 - 2.0 * u.x;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = 2.0 * PI * u.y;
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    fn hash_u(i: u32, k: u32) -> f32 {
        let h = crate::core::hash::mix64(((i as u64) << 32) | k as u64);
        (h >> 40) as f32 / (1u64 << 24) as f32
    }

    /// ∫ pdf dω = 1 (for rough lobes, within the visible hemisphere) and the sample weights
    /// agree with eval·cos/pdf.
    #[test]
    fn rough_conductor_pdf_integrates_and_sampling_matches_eval() {
        let lobes = [0.05f32, 0.3, 0.8].into_iter().flat_map(|alpha| {
            [
                Bsdf::RoughConductor { eta: Vec3::splat(0.2), k: Vec3::splat(3.0), alpha },
                Bsdf::RoughMirror { reflectance: Vec3::splat(0.9), alpha },
            ]
        });
        for b in lobes {
            let (Bsdf::RoughConductor { alpha, .. } | Bsdf::RoughMirror { alpha, .. }) = b else { unreachable!() };
            let wo = Vec3::new(0.5, 0.1, 0.8).normalize();
            let n = 400_000;
            let mut integral = 0.0f64;
            let mut albedo_eval = 0.0f64;
            for i in 0..n {
                let w = uniform_sphere(Vec2::new(hash_u(i, 1), hash_u(i, 2)));
                let (f, pdf) = b.eval(wo, w);
                integral += pdf as f64 * 4.0 * PI as f64;
                albedo_eval += (f.x * w.z.max(0.0)) as f64 * 4.0 * PI as f64;
            }
            let mut albedo_sampled = 0.0f64;
            let mut accepted = 0u32;
            for i in 0..n {
                if let Some(s) = b.sample(wo, 0.5, Vec2::new(hash_u(i, 3), hash_u(i, 4))) {
                    albedo_sampled += s.weight.x as f64;
                    accepted += 1;
                }
            }
            let integral = integral / n as f64;
            let (ae, asamp) = (albedo_eval / n as f64, albedo_sampled / n as f64);
            // Some visible-normal samples reflect below the horizon and are rejected: the pdf
            // mass above it must equal the fraction of samples that succeed.
            let frac = accepted as f64 / n as f64;
            // A uniform-sphere estimate of a sharp lobe is noisy: looser for alpha 0.05.
            let itol = if alpha < 0.1 { 0.05 } else { 0.015 };
            assert!((integral - frac).abs() < itol, "alpha {alpha}: ∫pdf = {integral}, accepted {frac}");
            let tol = if alpha < 0.1 { 0.08 } else { 0.02 };
            assert!((ae - asamp).abs() < tol * asamp.max(1e-3), "alpha {alpha}: eval {ae} vs sampled {asamp}");
            // Each sample's pdf and weight are what eval gives for its direction.
            for i in 0..2000 {
                let Some(s) = b.sample(wo, 0.5, Vec2::new(hash_u(i, 5), hash_u(i, 6))) else { continue };
                let (f, pdf) = b.eval(wo, s.wi);
                assert!((s.pdf - pdf).abs() <= 2e-3 * pdf, "alpha {alpha}: pdf {} vs eval {pdf}", s.pdf);
                let w = f * s.wi.z / pdf;
                assert!(
                    (s.weight - w).abs().max_element() <= 2e-3 * w.max_element().max(1e-6),
                    "alpha {alpha}: weight {} vs {w}",
                    s.weight
                );
            }
        }
    }

    /// Rough glass from both sides: ∫ pdf over the sphere is the fraction of samples that
    /// succeed, each sample's pdf and weight are what `eval` gives for its direction, the lobe
    /// loses energy only to single-scattering (with the 1/η² radiance compression undone), and a
    /// narrow lobe reflects the smooth interface's Fresnel fraction.
    #[test]
    fn rough_dielectric_pdf_integrates_sampling_matches_eval_and_conserves_energy() {
        let eta = 1.5f32;
        for &alpha in &[0.05f32, 0.3, 0.8] {
            let b = Bsdf::RoughDielectric { eta, alpha };
            for wo in [Vec3::new(0.5, 0.1, 0.8).normalize(), Vec3::new(0.3, -0.2, -0.9).normalize()] {
                let n = 400_000;
                let mut integral = 0.0f64;
                for i in 0..n {
                    let w = uniform_sphere(Vec2::new(hash_u(i, 1), hash_u(i, 2)));
                    integral += b.eval(wo, w).1 as f64 * 4.0 * PI as f64;
                }
                let integral = integral / n as f64;
                let etap = if wo.z > 0.0 { eta } else { 1.0 / eta };
                let (mut accepted, mut energy) = (0u32, 0.0f64);
                for i in 0..n {
                    let Some(s) = b.sample(wo, hash_u(i, 7), Vec2::new(hash_u(i, 3), hash_u(i, 4))) else { continue };
                    accepted += 1;
                    let undo = if s.wi.z * wo.z < 0.0 { etap * etap } else { 1.0 };
                    energy += (s.weight.x * undo) as f64;
                    if i < 4000 {
                        let (f, pdf) = b.eval(wo, s.wi);
                        assert!(
                            (s.pdf - pdf).abs() <= 2e-3 * pdf,
                            "alpha {alpha} wo {wo}: pdf {} vs eval {pdf}",
                            s.pdf
                        );
                        let w = f.x * s.wi.z.abs() / pdf;
                        assert!(
                            (s.weight.x - w).abs() <= 2e-3 * w.max(1e-6),
                            "alpha {alpha} wo {wo}: weight {} vs {w}",
                            s.weight.x
                        );
                        assert!(!s.delta && s.weight.is_finite() && s.wi.is_finite());
                    }
                }
                let frac = accepted as f64 / n as f64;
                let energy = energy / n as f64;
                let itol = if alpha < 0.1 { 0.05 } else { 0.015 };
                assert!((integral - frac).abs() < itol, "alpha {alpha} wo {wo}: ∫pdf = {integral}, accepted {frac}");
                eprintln!("alpha {alpha} wo.z {:.2}: energy {energy:.4}, accepted {frac:.4}", wo.z);
                // Single scattering loses what would need a second bounce between microfacets,
                // more from inside (microfacet total internal reflection) and at large alpha.
                let low = if alpha < 0.1 {
                    0.97
                } else if alpha < 0.5 {
                    0.85
                } else {
                    0.5
                };
                assert!(energy <= 1.005 && energy >= low, "alpha {alpha} wo {wo}: energy {energy}");
            }
        }
        // Generalized reciprocity of the radiance-scaled lobe: f(wo, wi)·η(wi)² = f(wi, wo)·η(wo)².
        let b = Bsdf::RoughDielectric { eta, alpha: 0.3 };
        let (mut checked, mut worst) = (0, 0.0f32);
        for i in 0..20_000 {
            let wo = uniform_sphere(Vec2::new(hash_u(i, 11), hash_u(i, 12)));
            let wi = uniform_sphere(Vec2::new(hash_u(i, 13), hash_u(i, 14)));
            let side = |w: Vec3| if w.z > 0.0 { 1.0 } else { eta };
            let (a, b2) = (b.eval(wo, wi).0.x * side(wi).powi(2), b.eval(wi, wo).0.x * side(wo).powi(2));
            // Exact up to float rounding (double precision agrees to 1e-12 on the worst pairs). In
            // f32 the side inside the glass evaluates 1 − F close to its critical angle, where a
            // cosine's rounding moves it by a percent; and values of 1e-7 sit on the back-facing
            // boundary of one side's microfacet.
            assert!((a - b2).abs() <= 2e-2 * a.max(b2) + 1e-6, "{wo} {wi}: {a} vs {b2}");
            if a.max(b2) > 1e-4 {
                worst = worst.max((a - b2).abs() / a.max(b2));
            }
            checked += (a > 0.0 && wo.z * wi.z < 0.0) as u32;
        }
        eprintln!("reciprocity: {checked} transmission pairs, worst relative difference {worst:e}");
        assert!(checked > 1000, "{checked} transmission pairs checked");
        // A narrow lobe reflects what the smooth interface would.
        let b = Bsdf::RoughDielectric { eta, alpha: 0.002 };
        let wo = Vec3::new(0.6, 0.0, 0.8);
        let n = 100_000;
        let reflected = (0..n)
            .filter_map(|i| b.sample(wo, hash_u(i, 8), Vec2::new(hash_u(i, 9), hash_u(i, 10))))
            .filter(|s| s.wi.z > 0.0)
            .map(|s| s.weight.x as f64)
            .sum::<f64>()
            / n as f64;
        let smooth = fresnel_dielectric(0.8, eta) as f64;
        assert!((reflected - smooth).abs() < 0.01, "narrow rough glass reflects {reflected}, smooth {smooth}");
    }

    #[test]
    fn regularized_roughens_specular_lobes_only() {
        let mirror = Bsdf::Mirror { reflectance: Vec3::splat(0.9) };
        assert_eq!(mirror.regularized(0.1), Bsdf::RoughMirror { reflectance: Vec3::splat(0.9), alpha: 0.1 });
        let (eta, k) = (Vec3::splat(0.2), Vec3::splat(3.0));
        assert_eq!(Bsdf::SmoothConductor { eta, k }.regularized(0.1), Bsdf::RoughConductor { eta, k, alpha: 0.1 });
        // Rough lobes widen to the regularization width, never narrow.
        assert_eq!(
            Bsdf::RoughConductor { eta, k, alpha: 0.05 }.regularized(0.1),
            Bsdf::RoughConductor { eta, k, alpha: 0.1 }
        );
        assert_eq!(
            Bsdf::RoughConductor { eta, k, alpha: 0.5 }.regularized(0.1),
            Bsdf::RoughConductor { eta, k, alpha: 0.5 }
        );
        let lambert = Bsdf::Lambert { albedo: Vec3::splat(0.5) };
        assert_eq!(lambert.regularized(0.1), lambert);
        let glass = Bsdf::SmoothDielectric { eta: 1.5 };
        assert_eq!(glass.regularized(0.1), Bsdf::RoughDielectric { eta: 1.5, alpha: 0.1 });
        assert_eq!(
            Bsdf::RoughDielectric { eta: 1.5, alpha: 0.3 }.regularized(0.1),
            Bsdf::RoughDielectric { eta: 1.5, alpha: 0.3 }
        );
        // A width below the smallest usable one is raised to it (a finite-pdf lobe).
        assert_eq!(
            mirror.regularized(0.0),
            Bsdf::RoughMirror { reflectance: Vec3::splat(0.9), alpha: Bsdf::MIN_ALPHA }
        );
        let r = mirror.regularized(0.1);
        assert!(!r.is_delta() && !r.is_transmissive() && r.albedo() == Vec3::splat(0.9));
    }

    #[test]
    fn lambert_is_energy_conserving() {
        let b = Bsdf::Lambert { albedo: Vec3::ONE };
        let wo = Vec3::Z;
        let mut sum = 0.0;
        let n = 100_000;
        for i in 0..n {
            let w = uniform_sphere(Vec2::new(hash_u(i, 5), hash_u(i, 6)));
            sum += b.eval(wo, w).0.x * w.z.max(0.0) * 4.0 * PI;
        }
        let a = sum / n as f32;
        assert!((a - 1.0).abs() < 0.01, "{a}");
    }

    #[test]
    fn dielectric_conserves_energy_and_refracts_by_snell() {
        let b = Bsdf::SmoothDielectric { eta: 1.5 };
        let wo = Vec3::new(0.6, 0.0, 0.8);
        for uc in [0.01f32, 0.99] {
            let s = b.sample(wo, uc, Vec2::ZERO).unwrap();
            assert!(s.delta);
            if s.wi.z < 0.0 {
                // sin θt = sin θi / 1.5
                let st = (1.0 - s.wi.z * s.wi.z).sqrt();
                assert!((st - 0.6 / 1.5).abs() < 1e-5, "{st}");
            }
        }
        // Fresnel at normal incidence for 1.5 is 4%.
        assert!((fresnel_dielectric(1.0, 1.5) - 0.04).abs() < 1e-4);
        // Total internal reflection from inside beyond the critical angle.
        assert_eq!(fresnel_dielectric(-0.3, 1.5), 1.0);
    }

    #[test]
    fn conductor_fresnel_limits() {
        let f = fresnel_conductor(1.0, Vec3::splat(1.5), Vec3::ZERO);
        assert!((f.x - 0.04).abs() < 1e-3, "{f}");
        let g = fresnel_conductor(0.0, Vec3::splat(0.2), Vec3::splat(3.0));
        assert!((g.x - 1.0).abs() < 1e-3, "grazing reflectance {g}");
    }

    #[test]
    fn frame_is_orthonormal() {
        for n in [Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(0.3, -0.5, 0.81).normalize()] {
            let f = Frame::from_normal(n);
            assert!(f.t.dot(f.b).abs() < 1e-5 && f.t.dot(f.n).abs() < 1e-5 && f.b.dot(f.n).abs() < 1e-5);
            let v = Vec3::new(0.2, 0.4, -0.7);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }
}
