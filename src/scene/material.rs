//! Material definitions: what a scene file can say about a surface, as plain data.
//!
//! The BSDFs that evaluate and sample these live with the integrator; this module only owns
//! the parameters, their validation, and named conductor presets (RGB complex index of
//! refraction at roughly 650 / 550 / 450 nm). Support and environment meshes ignore their
//! material for shading (eq. 3 and eq. 2 replace it); it is kept for the full-lighting mode.

use glam::Vec3;
use std::fmt;
use std::str::FromStr;

use crate::core::color::MAX_RADIANCE;

/// A surface material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// Lambertian reflector. With `texture` (an index into [`crate::scene::Scene::textures`])
    /// the reflectance at a point is `albedo` times the texture at the point's texture
    /// coordinates.
    Diffuse { albedo: Vec3, texture: Option<u32> },
    /// Metal with complex IOR `eta + i·k` per RGB channel; `roughness` 0 = smooth, GGX
    /// `alpha = roughness²`.
    Conductor { eta: Vec3, k: Vec3, roughness: f32 },
    /// Glass-like interface with index of refraction `ior` (outside is vacuum); `roughness` 0 =
    /// smooth, otherwise frosted with GGX `alpha = roughness²`.
    Dielectric { ior: f32, roughness: f32 },
    /// Perfect specular reflector with the given RGB reflectance.
    Mirror { reflectance: Vec3 },
    /// Area emitter that also reflects diffusely.
    /// `two_sided` (the default, as Cycles does) emits from both faces; otherwise only from the
    /// front, the side of the geometric normal `(v1 − v0) × (v2 − v0)`.
    Emissive { radiance: Vec3, albedo: Vec3, two_sided: bool },
}

impl Default for Material {
    /// Mid-grey Lambertian.
    fn default() -> Self {
        Material::Diffuse { albedo: Vec3::splat(0.8), texture: None }
    }
}

impl Material {
    /// The material type names a scene file accepts, in documentation order.
    pub const TYPES: [&'static str; 5] = ["diffuse", "conductor", "dielectric", "mirror", "emissive"];

    /// The scene-file name of this material's type.
    pub fn type_name(&self) -> &'static str {
        match self {
            Material::Diffuse { .. } => "diffuse",
            Material::Conductor { .. } => "conductor",
            Material::Dielectric { .. } => "dielectric",
            Material::Mirror { .. } => "mirror",
            Material::Emissive { .. } => "emissive",
        }
    }

    /// Does this material need glossy/specular sampling?
    pub fn is_specular_or_glossy(&self) -> bool {
        matches!(self, Material::Conductor { .. } | Material::Dielectric { .. } | Material::Mirror { .. })
    }

    /// Why these parameters are unusable, if they are.
    pub fn validate(&self) -> Result<(), String> {
        self.check().map_err(|(_, e)| e)
    }

    /// [`Self::validate`], with the parameter the problem is in (`"albedo"`, `"eta"`, `"k"`,
    /// `"roughness"`, `"ior"`, `"reflectance"` or `"radiance"`, as the scene file names them).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let rgb01 = |name: &'static str, v: Vec3| {
            if v.is_finite() && v.min_element() >= 0.0 && v.max_element() <= 1.0 {
                Ok(())
            } else {
                Err((name, format!("{name} = {v}: expected each component in [0, 1]")))
            }
        };
        let nonneg = |name: &'static str, v: Vec3| {
            if v.is_finite() && v.min_element() >= 0.0 {
                Ok(())
            } else {
                Err((name, format!("{name} = {v}: expected finite components >= 0")))
            }
        };
        match *self {
            Material::Diffuse { albedo, .. } => rgb01("albedo", albedo),
            Material::Conductor { eta, k, roughness } => {
                if !(eta.is_finite() && eta.min_element() > 0.0) {
                    return Err(("eta", format!("eta = {eta}: expected finite components > 0")));
                }
                nonneg("k", k)?;
                if !(0.0..=1.0).contains(&roughness) {
                    return Err(("roughness", format!("roughness = {roughness}: expected a value in [0, 1]")));
                }
                Ok(())
            }
            Material::Dielectric { ior, roughness } => {
                if !(ior.is_finite() && ior >= 1.0) {
                    return Err(("ior", format!("ior = {ior}: expected a finite value >= 1")));
                }
                if !(0.0..=1.0).contains(&roughness) {
                    return Err(("roughness", format!("roughness = {roughness}: expected a value in [0, 1]")));
                }
                Ok(())
            }
            Material::Mirror { reflectance } => rgb01("reflectance", reflectance),
            Material::Emissive { radiance, albedo, .. } => {
                if !(radiance.is_finite() && radiance.min_element() >= 0.0 && radiance.max_element() <= MAX_RADIANCE) {
                    return Err((
                        "radiance",
                        format!("radiance = {radiance}: expected components in [0, {MAX_RADIANCE:e}]"),
                    ));
                }
                rgb01("albedo", albedo)
            }
        }
    }
}

/// Named metals with measured RGB complex indices of refraction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConductorPreset {
    Gold,
    Silver,
    Copper,
    Aluminium,
}

impl ConductorPreset {
    pub const ALL: [ConductorPreset; 4] =
        [ConductorPreset::Gold, ConductorPreset::Silver, ConductorPreset::Copper, ConductorPreset::Aluminium];

    pub fn name(self) -> &'static str {
        match self {
            ConductorPreset::Gold => "gold",
            ConductorPreset::Silver => "silver",
            ConductorPreset::Copper => "copper",
            ConductorPreset::Aluminium => "aluminium",
        }
    }

    /// `(eta, k)` per RGB channel.
    pub fn eta_k(self) -> (Vec3, Vec3) {
        match self {
            ConductorPreset::Gold => (Vec3::new(0.18299, 0.42108, 1.37340), Vec3::new(3.42420, 2.34590, 1.77040)),
            ConductorPreset::Silver => (Vec3::new(0.15943, 0.14512, 0.13547), Vec3::new(3.92910, 3.19000, 2.38080)),
            ConductorPreset::Copper => (Vec3::new(0.27105, 0.67693, 1.31640), Vec3::new(3.60920, 2.62480, 2.29210)),
            ConductorPreset::Aluminium => (Vec3::new(1.65740, 0.88036, 0.52123), Vec3::new(9.22390, 6.26950, 4.83700)),
        }
    }

    /// A conductor material of this metal with the given roughness.
    pub fn material(self, roughness: f32) -> Material {
        let (eta, k) = self.eta_k();
        Material::Conductor { eta, k, roughness }
    }
}

impl fmt::Display for ConductorPreset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ConductorPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s2 = if s == "aluminum" { "aluminium" } else { s };
        ConductorPreset::ALL
            .into_iter()
            .find(|p| p.name() == s2)
            .ok_or_else(|| format!("unknown conductor preset '{s}': expected one of gold, silver, copper, aluminium"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Normal-incidence reflectance of a conductor.
    fn f0(eta: Vec3, k: Vec3) -> Vec3 {
        let one = Vec3::ONE;
        ((eta - one) * (eta - one) + k * k) / ((eta + one) * (eta + one) + k * k)
    }

    #[test]
    fn presets_look_like_their_metals() {
        let g = f0(ConductorPreset::Gold.eta_k().0, ConductorPreset::Gold.eta_k().1);
        assert!(g.x > 0.9 && g.z < 0.45 && g.x > g.y && g.y > g.z, "gold {g}");
        let s = f0(ConductorPreset::Silver.eta_k().0, ConductorPreset::Silver.eta_k().1);
        assert!(s.min_element() > 0.85, "silver {s}");
        let c = f0(ConductorPreset::Copper.eta_k().0, ConductorPreset::Copper.eta_k().1);
        assert!(c.x > 0.9 && c.z < 0.65 && c.x > c.y, "copper {c}");
        let a = f0(ConductorPreset::Aluminium.eta_k().0, ConductorPreset::Aluminium.eta_k().1);
        assert!(a.min_element() > 0.85, "aluminium {a}");
        for p in ConductorPreset::ALL {
            assert_eq!(p.name().parse::<ConductorPreset>().unwrap(), p);
            p.material(0.3).validate().unwrap();
        }
        assert!("brass".parse::<ConductorPreset>().unwrap_err().contains("gold, silver"));
    }

    #[test]
    fn validation() {
        assert!(Material::Diffuse { albedo: Vec3::splat(1.5), texture: None }.validate().is_err());
        assert!(Material::Dielectric { ior: 0.5, roughness: 0.0 }.validate().is_err());
        assert!(Material::Dielectric { ior: 1.5, roughness: 1.5 }.validate().is_err());
        assert!(Material::Dielectric { ior: 1.5, roughness: f32::NAN }.validate().is_err());
        assert!(Material::Dielectric { ior: 1.5, roughness: 0.3 }.validate().is_ok());
        assert!(Material::Conductor { eta: Vec3::ONE, k: Vec3::ONE, roughness: f32::NAN }.validate().is_err());
        assert!(
            Material::Emissive { radiance: Vec3::splat(10.0), albedo: Vec3::ZERO, two_sided: true }.validate().is_ok()
        );
        let e = |r: f32| {
            Material::Emissive { radiance: Vec3::new(1.0, r, 1.0), albedo: Vec3::ZERO, two_sided: true }.validate()
        };
        assert!(e(MAX_RADIANCE).is_ok());
        // Finite, but its samples' sums overflow the film (Inf pixels).
        for bad in [3e38, 1e17, f32::INFINITY, f32::NAN, -1.0] {
            let err = e(bad).unwrap_err();
            assert!(err.contains("radiance") && err.contains("[0, 1e16]"), "{bad}: {err}");
        }
    }
}
