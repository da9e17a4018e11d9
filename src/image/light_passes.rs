//! Light passes: the beauty split by how its light reached the camera, as Cycles' light passes
//! and Arnold's LPE AOVs split it, so that a compositor can grade each part and add them back up.
//!
//! A camera sample's light is routed by its path's first vertex and by the vertex that gathered
//! it ([`pass_for`]):
//! - the captured place seen directly (the camera ray leaves the model or meets an environment
//!   mesh: the plate) is `environment`; a synthetic emitter seen directly is `emission`;
//! - at a support first hit, the surface's photographed light with the synthetic objects'
//!   shadows (eq. 3 or the control variate) is `support`, and what the synthetic objects add to
//!   it (their emitters' light and the light they reflect onto it) is `support_cg`; a room point
//!   the map cannot see, which is shaded with its material, gives all its light to `support` or
//!   `environment`, by its class;
//! - at a synthetic first hit (or any first hit in full lighting), light gathered there (its
//!   light sample, or an emitter or the map met by its scattered ray) is the first scattering
//!   lobe's `*_direct`, and everything gathered further along is its `*_indirect`. The lobe is
//!   `diffuse` (Lambertian), `specular` (reflection off conductors, mirrors and glass) or
//!   `transmission` (refraction through glass); a light sample's lobe is that of its direction.
//!
//! Every contribution goes to exactly one pass after the same indirect clamp as the beauty's, so
//! the passes add up to the beauty (to rounding; the beauty is then clamped at 0, the passes are
//! not). They are kept as per-pixel sums beside the film's ([`LightSums`]), 120 bytes a pixel,
//! only when asked for.

use glam::Vec3;

/// How many light passes there are.
pub const COUNT: usize = 10;

/// One light pass; its index in [`LightSums`] is its discriminant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum LightPass {
    Environment,
    Emission,
    Support,
    SupportCg,
    DiffuseDirect,
    DiffuseIndirect,
    SpecularDirect,
    SpecularIndirect,
    TransmissionDirect,
    TransmissionIndirect,
}

/// The passes' EXR layer names, by index.
pub const NAMES: [&str; COUNT] = [
    "environment",
    "emission",
    "support",
    "support_cg",
    "diffuse_direct",
    "diffuse_indirect",
    "specular_direct",
    "specular_indirect",
    "transmission_direct",
    "transmission_indirect",
];

/// A scattering lobe at a path's first vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lobe {
    Diffuse,
    Specular,
    Transmission,
}

impl Lobe {
    /// The lobe of a scattering from `wo` to `wi` (world directions, both pointing away from
    /// the surface) at a surface of geometric normal `ng`, for a BSDF that is Lambertian or not
    /// and transmissive or not.
    #[inline]
    pub fn of(lambertian: bool, transmissive: bool, wo: Vec3, wi: Vec3, ng: Vec3) -> Lobe {
        if transmissive && wo.dot(ng) * wi.dot(ng) < 0.0 {
            Lobe::Transmission
        } else if lambertian {
            Lobe::Diffuse
        } else {
            Lobe::Specular
        }
    }

    fn direct(self) -> LightPass {
        match self {
            Lobe::Diffuse => LightPass::DiffuseDirect,
            Lobe::Specular => LightPass::SpecularDirect,
            Lobe::Transmission => LightPass::TransmissionDirect,
        }
    }

    fn indirect(self) -> LightPass {
        match self {
            Lobe::Diffuse => LightPass::DiffuseIndirect,
            Lobe::Specular => LightPass::SpecularIndirect,
            Lobe::Transmission => LightPass::TransmissionIndirect,
        }
    }
}

/// Where a path's light goes, decided at its first vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Route {
    /// Before the first vertex is shaded, or a path that ends at it (seen directly).
    Direct(LightPass),
    /// A support first hit: what comes after its own term is the synthetic objects' light.
    Support,
    /// A first vertex that scattered off `Lobe`.
    Scattered(Lobe),
}

/// The pass of light gathered at path vertex `vertex` (0 = the first hit) on a path routed by
/// `route`.
#[inline]
pub fn pass_for(route: Route, vertex: u32) -> LightPass {
    match route {
        Route::Direct(p) => p,
        Route::Support => LightPass::SupportCg,
        Route::Scattered(l) if vertex == 0 => l.direct(),
        Route::Scattered(l) => l.indirect(),
    }
}

/// One camera sample's light, by pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSums(pub [Vec3; COUNT]);

impl LightSums {
    pub const EMPTY: LightSums = LightSums([Vec3::ZERO; COUNT]);

    #[inline]
    pub fn add_to(&mut self, pass: LightPass, v: Vec3) {
        self.0[pass as usize] += v;
    }

    /// Add one sample's passes to a pixel's sums. A pass that is not finite (an overflow) is
    /// dropped, as the film drops such a beauty.
    #[inline]
    pub fn add(&mut self, s: &LightSums) {
        for (a, b) in self.0.iter_mut().zip(&s.0) {
            if b.is_finite() {
                *a += *b;
            }
        }
    }

    /// The sum of all passes.
    pub fn total(&self) -> Vec3 {
        self.0.iter().copied().sum()
    }

    /// The per-sample means of `samples` samples' sums. They are not clamped, so that they add
    /// up to the beauty: a pass that carries the support control variate's estimate (`support`,
    /// or a lobe pass whose scattered ray met a support surface), whose single samples may be
    /// negative, can be slightly below 0 at few samples, where the beauty, clamped at 0 as a
    /// whole, is not.
    pub fn mean(&self, samples: u32) -> LightSums {
        let inv = if samples > 0 { 1.0 / samples as f32 } else { 0.0 };
        LightSums(self.0.map(|v| v * inv))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_passes_order() {
        assert_eq!(NAMES[LightPass::Environment as usize], "environment");
        assert_eq!(NAMES[LightPass::SupportCg as usize], "support_cg");
        assert_eq!(NAMES[LightPass::TransmissionIndirect as usize], "transmission_indirect");
        assert_eq!(LightPass::TransmissionIndirect as usize, COUNT - 1);
    }

    #[test]
    fn the_first_vertex_routes_direct_and_indirect_light() {
        let r = Route::Scattered(Lobe::Specular);
        assert_eq!(pass_for(r, 0), LightPass::SpecularDirect);
        assert_eq!(pass_for(r, 1), LightPass::SpecularIndirect);
        assert_eq!(pass_for(r, 5), LightPass::SpecularIndirect);
        assert_eq!(pass_for(Route::Support, 1), LightPass::SupportCg);
        assert_eq!(pass_for(Route::Direct(LightPass::Emission), 0), LightPass::Emission);
    }

    #[test]
    fn lobes_follow_the_side_of_the_scattered_direction() {
        let (n, up, down) = (Vec3::Z, Vec3::new(0.3, 0.0, 0.95), Vec3::new(0.0, 0.3, -0.95));
        assert_eq!(Lobe::of(true, false, up, up, n), Lobe::Diffuse);
        assert_eq!(Lobe::of(false, false, up, up, n), Lobe::Specular);
        assert_eq!(Lobe::of(false, true, up, up, n), Lobe::Specular);
        assert_eq!(Lobe::of(false, true, up, down, n), Lobe::Transmission);
        // From inside the glass (the normal facing away from the viewer) as well.
        assert_eq!(Lobe::of(false, true, down, up, n), Lobe::Transmission);
        assert_eq!(Lobe::of(false, true, down, down, -n), Lobe::Specular);
    }

    #[test]
    fn non_finite_passes_are_dropped_and_means_kept_signed() {
        let mut s = LightSums::EMPTY;
        let mut a = LightSums::EMPTY;
        a.add_to(LightPass::Support, Vec3::splat(-1.0));
        a.add_to(LightPass::DiffuseDirect, Vec3::splat(3.0));
        a.add_to(LightPass::Emission, Vec3::new(f32::INFINITY, 0.0, 0.0));
        s.add(&a);
        assert_eq!(s.0[LightPass::Emission as usize], Vec3::ZERO);
        assert_eq!(s.total(), Vec3::splat(2.0));
        let m = s.mean(2);
        assert_eq!(m.0[LightPass::Support as usize], Vec3::splat(-0.5));
        assert_eq!(m.0[LightPass::DiffuseDirect as usize], Vec3::splat(1.5));
        assert_eq!(LightSums::EMPTY.mean(0), LightSums::EMPTY);
    }
}
