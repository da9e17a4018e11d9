//! The ray engine: closest-hit and class-aware occlusion queries over triangle meshes.
//!
//! [`RayEngine`] is the one interface the integrator traces through. Two backends implement it
//! with identical semantics: Embree 3 or 4 over FFI (`embree`) and a pure-Rust BVH (`bvh`).
//! Occlusion applies the visibility table of [`crate::core::visibility`] keyed on the class of the
//! ray's origin and the class of each hit geometry. Geometry ids are indices into the slice of
//! [`MeshInput`] the engine was built from.
//!
//! Both builders validate their input the same way ([`AccelError`] names the mesh and the first
//! bad vertex or triangle) and skip zero-area triangles, so both see the same set of triangles;
//! [`thread_pool`] makes the rayon pool every ray query should run in (FTZ/DAZ set per worker).

#![deny(unsafe_code)]

pub mod bvh;
pub mod dispatch;
pub mod embree;

pub use bvh::BvhEngine;
pub use dispatch::{Engine, EngineFn, with_engine};
pub use embree::{BuildQuality, EmbreeEngine, EmbreeIsa, EmbreeOptions, OcclusionMode};

use std::collections::HashSet;

use glam::Vec3;

use crate::core::ray::{Hit, Ray};
use crate::core::visibility::PrimClass;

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
    /// Embree (3 or 4, whichever the build links) over FFI.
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

    /// Closest hits of a batch of rays that start close together and point almost the same way
    /// (the camera rays of one pixel), written to `hits[i]` for `rays[i]` (the slices have the
    /// same length). Each answer is the one [`RayEngine::intersect`] gives for that ray; a
    /// backend may trace the batch as packets.
    fn intersect_coherent(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
            *hit = self.intersect(ray);
        }
    }

    /// Is the segment `(tnear, tfar)` of `ray` blocked for a shadow ray leaving a point of class
    /// `origin`? Hits that the visibility table lets pass are ignored.
    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool;

    /// [`RayEngine::intersect`] among the primitives of the classes in `classes` (a
    /// [`class_bits`] set) only: the others are not there for this ray. The plate behind the
    /// synthetic objects is the closest hit among the real classes.
    fn intersect_among(&self, ray: &Ray, classes: u32) -> Option<Hit>;

    /// [`RayEngine::intersect_coherent`] among the classes in `classes`, each answer the one
    /// [`RayEngine::intersect_among`] gives.
    fn intersect_coherent_among(&self, rays: &[Ray], hits: &mut [Option<Hit>], classes: u32) {
        for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
            *hit = self.intersect_among(ray, classes);
        }
    }
}

/// The bit set of `classes` that [`RayEngine::intersect_among`] takes: bit `c as u32` for class
/// `c`, as in [`crate::core::visibility::blocking_mask`].
pub const fn class_bits(classes: &[PrimClass]) -> u32 {
    let mut m = 0;
    let mut i = 0;
    while i < classes.len() {
        m |= classes[i].bit();
        i += 1;
    }
    m
}

/// Every class: what [`RayEngine::intersect`] sees.
pub const ALL_CLASSES: u32 = class_bits(&PrimClass::ALL);

/// Why an engine could not be built (or a thread pool made).
#[derive(Debug, thiserror::Error)]
pub enum AccelError {
    /// A vertex position has a NaN or infinite coordinate.
    #[error("mesh '{mesh}': vertex {vertex} is not finite ({position:?}); every coordinate must be a finite number")]
    NonFiniteVertex { mesh: String, vertex: usize, position: [f32; 3] },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "mesh '{mesh}': triangle {triangle} refers to vertex {index}, but the mesh has only {vertex_count} vertices"
    )]
    IndexOutOfRange { mesh: String, triangle: usize, index: u32, vertex_count: usize },
    /// More meshes or triangles than 32-bit ids can address.
    #[error("{what}: {count} is more than the {max} a ray engine can address")]
    TooLarge { what: String, count: usize, max: usize },
    /// An environment variable that configures a ray engine holds a value it does not take.
    #[error("environment variable {name}: expected one of {expected}, got \"{value}\"")]
    BadSetting { name: &'static str, value: String, expected: String },
    /// Embree could not create a device with this configuration.
    #[error("could not create an Embree device (config \"{config}\"): {message}")]
    Device { config: String, message: String },
    /// An Embree call reported an error.
    #[error("Embree error {code} while {during}: {message}")]
    Embree { code: &'static str, during: String, message: String },
    /// The rayon pool could not be built.
    #[error("could not start the ray-tracing thread pool: {0}")]
    ThreadPool(String),
}

/// What a build produced, for build-time and memory reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BuildStats {
    /// Triangles in the acceleration structure (after skipping degenerate ones).
    pub triangles: usize,
    /// Zero-area (or non-representable-area) triangles skipped.
    pub degenerate_skipped: usize,
    /// Triangles skipped because an earlier one of the same mesh has the same three vertices in
    /// the same winding (they would be hit in its place).
    pub duplicates_skipped: usize,
    /// Wall-clock seconds spent building (validation, copies and the structure itself).
    pub build_seconds: f64,
    /// Bytes the engine holds after the build: acceleration structure plus its geometry copies.
    pub bytes: usize,
}

/// The geometric normal of the project convention, `(v1 - v0) × (v2 - v0)` (unnormalized).
/// The BVH backend returns exactly this as [`Hit::ng`]; Embree returns its own evaluation of the
/// same cross product (precomputed in its leaves), equal up to a few ulps of rounding.
#[inline]
pub fn triangle_normal(v0: Vec3, v1: Vec3, v2: Vec3) -> Vec3 {
    (v1 - v0).cross(v2 - v0)
}

/// Can this ray be traced? Origin and direction components must be finite with magnitude at most
/// 1.844e18 and `tnear`/`tfar` must not be NaN (Embree's own `RayK::valid()`; Debian's Embree is
/// built with assertions and aborts the process on such rays). Both backends answer "no hit" and
/// "not occluded" for rays that fail this, without tracing them.
#[inline]
pub fn ray_is_valid(ray: &Ray) -> bool {
    // On the bits of |x| the float order is the integer order, and NaN lies above +Inf: one
    // branch-free maximum over the six magnitudes tests them all.
    const LARGE: u32 = 1.844e18f32.to_bits();
    const INF: u32 = f32::INFINITY.to_bits();
    let mag = |x: f32| x.to_bits() & 0x7fff_ffff;
    let m = mag(ray.org.x).max(mag(ray.org.y)).max(mag(ray.org.z));
    let m = m.max(mag(ray.dir.x)).max(mag(ray.dir.y)).max(mag(ray.dir.z));
    (m <= LARGE) & (mag(ray.tnear).max(mag(ray.tfar)) <= INF)
}

/// Is this triangle skipped as degenerate? (Repeated vertex index, or an area that is zero or
/// not representable in f32.) Both backends call this, so they skip exactly the same triangles.
#[inline]
pub fn is_degenerate(positions: &[Vec3], tri: [u32; 3]) -> bool {
    if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
        return true;
    }
    let [a, b, c] = tri.map(|i| positions[i as usize]);
    let n = triangle_normal(a, b, c);
    n == Vec3::ZERO || !n.is_finite()
}

/// One mesh after validation: the original indices of the triangles that are kept.
pub(crate) struct PreparedMesh {
    pub kept: Vec<u32>,
}

/// The validated input of a build, shared by both backends.
pub(crate) struct Prepared {
    pub meshes: Vec<PreparedMesh>,
    pub triangles: usize,
    pub degenerate: usize,
    pub duplicates: usize,
}

/// Validate meshes (finite vertices, indices in range, 32-bit ids) and list the triangles of
/// each that are neither degenerate nor a repeat of an earlier one. Repeats (the same vertices
/// in the same winding) come from a polygon fanned over and over its few corners, which makes
/// thousands of them, and a BVH builder that merges equal boxes pair by pair slows down with
/// their square. They are looked for only in a mesh of more than three triangles per vertex: a
/// closed surface has about two, so ordinary meshes pay nothing for the check.
pub(crate) fn prepare(meshes: &[MeshInput]) -> Result<Prepared, AccelError> {
    // Geometry ids are u32 and u32::MAX is Embree's "invalid id".
    let max_ids = (u32::MAX - 1) as usize;
    if meshes.len() > max_ids {
        return Err(AccelError::TooLarge { what: "meshes".into(), count: meshes.len(), max: max_ids });
    }
    let mut out = Vec::with_capacity(meshes.len());
    let (mut triangles, mut degenerate, mut duplicates) = (0usize, 0usize, 0usize);
    for m in meshes {
        if m.indices.len() > max_ids {
            return Err(AccelError::TooLarge {
                what: format!("triangles of mesh '{}'", m.name),
                count: m.indices.len(),
                max: max_ids,
            });
        }
        if let Some(i) = m.positions.iter().position(|p| !p.is_finite()) {
            let p = m.positions[i];
            return Err(AccelError::NonFiniteVertex { mesh: m.name.to_string(), vertex: i, position: p.to_array() });
        }
        let n = m.positions.len();
        let mut kept = Vec::with_capacity(m.indices.len());
        let mut seen: Option<HashSet<[u32; 3]>> = (m.indices.len() > 3 * n).then(HashSet::new);
        for (t, tri) in m.indices.iter().enumerate() {
            if let Some(&bad) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(AccelError::IndexOutOfRange {
                    mesh: m.name.to_string(),
                    triangle: t,
                    index: bad,
                    vertex_count: n,
                });
            }
            if is_degenerate(m.positions, *tri) {
                degenerate += 1;
            } else if seen.as_mut().is_some_and(|s| !s.insert(rotated(*tri))) {
                duplicates += 1;
            } else {
                kept.push(t as u32);
            }
        }
        triangles += kept.len();
        out.push(PreparedMesh { kept });
    }
    Ok(Prepared { meshes: out, triangles, degenerate, duplicates })
}

/// A triangle's vertex indices from its least one on, in winding order: equal for two
/// triangles exactly when they have the same vertices and orientation.
fn rotated([a, b, c]: [u32; 3]) -> [u32; 3] {
    if a <= b && a <= c {
        [a, b, c]
    } else if b <= c {
        [b, c, a]
    } else {
        [c, a, b]
    }
}

/// A rayon pool for ray work: `threads` workers (0 = one per core), each with flush-to-zero and
/// denormals-are-zero set in its start handler, as Embree asks of every thread that traces.
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool, AccelError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("lightdepth-ray-{i}"))
        .start_handler(|_| embree::set_flush_denormals())
        .build()
        .map_err(|e| AccelError::ThreadPool(e.to_string()))
}

/// Are flush-to-zero and denormals-are-zero set in the calling thread? (Always true off x86.)
pub fn flush_denormals_enabled() -> bool {
    embree::flush_denormals_enabled()
}

/// Build the engine `kind` names, boxed behind the trait.
pub fn build_engine(kind: AccelKind, meshes: &[MeshInput]) -> Result<Box<dyn RayEngine>, AccelError> {
    Ok(match kind {
        AccelKind::Embree => Box::new(EmbreeEngine::new(meshes)?),
        AccelKind::Bvh => Box::new(BvhEngine::new(meshes)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Repeated triangles (same vertices, same winding, any rotation) are skipped in a mesh of
    /// more than three triangles per vertex; the opposite winding is another triangle; a mesh
    /// of fewer triangles is not searched.
    #[test]
    fn repeats_are_skipped_where_a_mesh_reuses_its_vertices() {
        assert_eq!(rotated([2, 0, 1]), [0, 1, 2]);
        assert_eq!(rotated([1, 2, 0]), [0, 1, 2]);
        assert_ne!(rotated([0, 2, 1]), [0, 1, 2]);
        let positions = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let mut fan: Vec<[u32; 3]> = [[0, 1, 2], [1, 2, 0], [0, 2, 1], [0, 1, 3]].repeat(4);
        fan.push([2, 0, 1]);
        let input = |indices: &[[u32; 3]]| {
            prepare(&[MeshInput { name: "m", positions: &positions, indices, class: PrimClass::Synthetic }]).unwrap()
        };
        let p = input(&fan);
        assert_eq!((p.triangles, p.duplicates), (3, 14));
        assert_eq!(p.meshes[0].kept, [0, 2, 3]);
        let few = input(&fan[..4]);
        assert_eq!((few.triangles, few.duplicates), (4, 0));
    }

    #[test]
    fn ray_validity_is_embrees() {
        let ok = Ray::new(Vec3::new(1.0, -2.0, 3.0), Vec3::Z);
        assert!(ray_is_valid(&ok));
        assert!(ray_is_valid(&Ray { tnear: 0.0, tfar: f32::INFINITY, ..ok }));
        assert!(ray_is_valid(&Ray { org: Vec3::splat(-1.8e18), ..ok }));
        for bad in [
            Ray { org: Vec3::new(f32::NAN, 0.0, 0.0), ..ok },
            Ray { org: Vec3::new(0.0, 0.0, -f32::INFINITY), ..ok },
            Ray { org: Vec3::new(0.0, 2e18, 0.0), ..ok },
            Ray { dir: Vec3::new(0.0, f32::NAN, 1.0), ..ok },
            Ray { dir: Vec3::new(f32::INFINITY, 0.0, 1.0), ..ok },
            Ray { tnear: f32::NAN, ..ok },
            Ray { tfar: f32::NAN, ..ok },
            Ray { tfar: -f32::NAN, ..ok },
        ] {
            assert!(!ray_is_valid(&bad), "{bad:?}");
        }
    }
}
