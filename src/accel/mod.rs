//! The ray engine: closest-hit and class-aware occlusion queries over triangle meshes.
//!
//! [`RayEngine`] is the one interface the integrator traces through. Two backends implement it
//! with identical semantics: Debian's Embree 3 over FFI (`embree`) and a pure-Rust BVH (`bvh`).
//! Occlusion applies the visibility table of [`crate::visibility`] keyed on the class of the
//! ray's origin and the class of each hit geometry. Geometry ids are indices into the slice of
//! [`MeshInput`] the engine was built from.

use glam::Vec3;

use crate::ray::{Hit, Ray};
use crate::visibility::PrimClass;

/// One triangle mesh handed to an engine builder, borrowed for the duration of the build.
#[derive(Clone, Copy, Debug)]
pub struct MeshInput<'a> {
    /// Name used in error messages.
    pub name: &'a str,
    pub positions: &'a [Vec3],
    pub indices: &'a [[u32; 3]],
    pub class: PrimClass,
}

/// Which backend answers ray queries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AccelKind {
    /// Debian's Embree 3 over FFI.
    #[default]
    Embree,
    /// The pure-Rust BVH.
    Bvh,
}

impl AccelKind {
    pub fn name(self) -> &'static str {
        match self {
            AccelKind::Embree => "embree",
            AccelKind::Bvh => "bvh",
        }
    }
}

impl std::str::FromStr for AccelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "embree" => Ok(AccelKind::Embree),
            "bvh" => Ok(AccelKind::Bvh),
            _ => Err(format!("unknown accelerator '{s}': expected embree or bvh")),
        }
    }
}

/// Queries every backend answers. Implementations are immutable after build and safe to call
/// from many threads at once.
pub trait RayEngine: Send + Sync {
    /// Closest hit of `ray` in `(tnear, tfar)` over every class, or `None`.
    fn intersect(&self, ray: &Ray) -> Option<Hit>;

    /// Is the segment `(tnear, tfar)` of `ray` blocked for a shadow ray leaving a point of class
    /// `origin`? Hits that the visibility table lets pass are ignored.
    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool;
}
