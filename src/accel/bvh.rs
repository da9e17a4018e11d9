//! The pure-Rust backend: an 8-wide compressed BVH (obvhs' CWBVH builder) with our own node and
//! triangle tests.
//!
//! The structure comes from `obvhs` (PLOC build, reinsertion, CWBVH conversion); traversal uses
//! its `traverse!` macro with two pieces of our own: a node test that honours the ray's `tnear`
//! and survives zero direction components (obvhs clamps at a fixed 1e-4 and mishandles `-0.0`),
//! and Embree's variant of the Möller–Trumbore triangle test over triangles stored in BVH order
//! in Embree's precomputed layout (`v0`, `v0 - v1`, `v2 - v0`, `Ng`), so both backends agree to
//! rounding. Occlusion is an any-hit traversal that skips triangles whose class passes for the
//! ray's origin and stops at the first blocking hit.

#![deny(unsafe_code)]

use std::time::{Duration, Instant};

use glam::{UVec2, Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::node::{CwBvhNode, extract_byte64};
use obvhs::traverse;
use obvhs::triangle::Triangle;

use super::{AccelError, BuildStats, MeshInput, RayEngine, prepare, ray_is_valid, triangle_normal};
use crate::ray::{Hit, Ray};
use crate::visibility::{PrimClass, blocking_mask};

/// A triangle in Embree's precomputed layout. `ng` is [`triangle_normal`] exactly.
#[derive(Clone, Copy, Debug)]
struct PackedTri {
    v0: Vec3A,
    /// `v0 - v1`
    e1: Vec3A,
    /// `v2 - v0`
    e2: Vec3A,
    /// `(v1 - v0) × (v2 - v0)`
    ng: Vec3A,
}

/// Where a triangle came from.
#[derive(Clone, Copy, Debug)]
struct TriId {
    geom: u32,
    prim: u32,
}

/// A ray prepared for traversal.
struct TravRay {
    org: Vec3A,
    /// Direction with `-0.0` turned into `+0.0`, so its sign bits agree with `inv`'s.
    dir: Vec3A,
    /// `1/dir` clamped to ±1e18 (finite: no `0 × inf` NaNs in the slab test).
    inv: Vec3A,
    neg: [bool; 3],
    tnear: f32,
}

impl TravRay {
    #[inline(always)]
    fn new(ray: &Ray) -> TravRay {
        let dir = Vec3A::from(ray.dir) + Vec3A::ZERO;
        let inv = (Vec3A::ONE / dir).clamp(Vec3A::splat(-1e18), Vec3A::splat(1e18));
        TravRay {
            org: Vec3A::from(ray.org),
            dir,
            inv,
            neg: [dir.x < 0.0, dir.y < 0.0, dir.z < 0.0],
            tnear: ray.tnear,
        }
    }
}

/// Hit mask of a CWBVH node's children for the segment `[ray.tnear, tfar]`, in the bit layout
/// obvhs' `traverse!` expects.
#[inline(always)]
fn node_hits(node: &CwBvhNode, ray: &TravRay, tfar: f32, oct_inv4: u32) -> u32 {
    let adj_inv = node.compute_extent() * ray.inv;
    let adj_org = (Vec3A::from(node.p) - ray.org) * ray.inv;
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let lanes = |a: &[u8; 8], i: usize| {
        Vec4::new(a[i * 4] as f32, a[i * 4 + 1] as f32, a[i * 4 + 2] as f32, a[i * 4 + 3] as f32)
    };
    let near = Vec4::splat(ray.tnear);
    let far = Vec4::splat(tfar);
    let mut hit_mask = 0u32;
    for i in 0..2 {
        let (lo, hi) = (lanes(&node.child_min_x, i), lanes(&node.child_max_x, i));
        let (x0, x1) = if ray.neg[0] { (hi, lo) } else { (lo, hi) };
        let tmin_x = x0 * adj_inv.x + Vec4::splat(adj_org.x);
        let tmax_x = x1 * adj_inv.x + Vec4::splat(adj_org.x);
        let (lo, hi) = (lanes(&node.child_min_y, i), lanes(&node.child_max_y, i));
        let (y0, y1) = if ray.neg[1] { (hi, lo) } else { (lo, hi) };
        let tmin_y = y0 * adj_inv.y + Vec4::splat(adj_org.y);
        let tmax_y = y1 * adj_inv.y + Vec4::splat(adj_org.y);
        let (lo, hi) = (lanes(&node.child_min_z, i), lanes(&node.child_max_z, i));
        let (z0, z1) = if ray.neg[2] { (hi, lo) } else { (lo, hi) };
        let tmin_z = z0 * adj_inv.z + Vec4::splat(adj_org.z);
        let tmax_z = z1 * adj_inv.z + Vec4::splat(adj_org.z);
        let tmin = tmin_x.max(tmin_y).max(tmin_z).max(near);
        let tmax = tmax_x.min(tmax_y).min(tmax_z).min(far);
        let mask = tmin.cmple(tmax).bitmask();
        for j in 0..4 {
            if mask & (1 << j) != 0 {
                let child = i * 4 + j;
                hit_mask |= extract_byte64(child_bits8, child) << extract_byte64(bit_index8, child);
            }
        }
    }
    hit_mask
}

/// Embree's Möller–Trumbore variant: `Some(t)` for a hit with `tnear < t <= tfar`.
#[inline(always)]
fn tri_t(tri: &PackedTri, ray: &TravRay, tfar: f32) -> Option<f32> {
    let c = tri.v0 - ray.org;
    let r = c.cross(ray.dir);
    let den = tri.ng.dot(ray.dir);
    let abs_den = den.abs();
    let sgn = den.to_bits() & 0x8000_0000;
    let u = f32::from_bits(r.dot(tri.e2).to_bits() ^ sgn);
    let v = f32::from_bits(r.dot(tri.e1).to_bits() ^ sgn);
    if !(den != 0.0 && u >= 0.0 && v >= 0.0 && u + v <= abs_den) {
        return None;
    }
    let t = f32::from_bits(tri.ng.dot(c).to_bits() ^ sgn);
    if abs_den * ray.tnear < t && t <= abs_den * tfar { Some(t / abs_den) } else { None }
}

/// Barycentrics `(u, v)` of a hit already found by [`tri_t`].
#[inline]
fn tri_uv(tri: &PackedTri, ray: &TravRay) -> (f32, f32) {
    let c = tri.v0 - ray.org;
    let r = c.cross(ray.dir);
    let den = tri.ng.dot(ray.dir);
    (r.dot(tri.e2) / den, r.dot(tri.e1) / den)
}

/// Closest-hit and occlusion queries over one CWBVH.
pub struct BvhEngine {
    /// `None` for a scene without triangles.
    bvh: Option<CwBvh>,
    /// Triangles in BVH primitive order.
    tris: Vec<PackedTri>,
    ids: Vec<TriId>,
    /// `1 << class` per triangle, in BVH order.
    class_bits: Vec<u8>,
    stats: BuildStats,
}

impl BvhEngine {
    /// Build with obvhs' medium preset (single-threaded).
    pub fn new(meshes: &[MeshInput]) -> Result<BvhEngine, AccelError> {
        BvhEngine::with_params(meshes, BvhBuildParams::medium_build())
    }

    /// Build with explicit obvhs build parameters.
    pub fn with_params(meshes: &[MeshInput], params: BvhBuildParams) -> Result<BvhEngine, AccelError> {
        let start = Instant::now();
        let prepared = prepare(meshes)?;
        let n = prepared.triangles;
        let mut input = Vec::with_capacity(n);
        let mut packed = Vec::with_capacity(n);
        let mut ids = Vec::with_capacity(n);
        let mut classes = Vec::with_capacity(n);
        for (geom, (mesh, prep)) in meshes.iter().zip(&prepared.meshes).enumerate() {
            for &t in &prep.kept {
                let [a, b, c] = mesh.indices[t as usize].map(|i| mesh.positions[i as usize]);
                input.push(Triangle { v0: a.into(), v1: b.into(), v2: c.into() });
                packed.push(PackedTri {
                    v0: a.into(),
                    e1: (a - b).into(),
                    e2: (c - a).into(),
                    ng: triangle_normal(a, b, c).into(),
                });
                ids.push(TriId { geom: geom as u32, prim: t });
                classes.push(1u8 << (mesh.class as u32));
            }
        }
        let (bvh, tris, ids, class_bits) = if n == 0 {
            (None, Vec::new(), Vec::new(), Vec::new())
        } else {
            let bvh = build_cwbvh_from_tris(&input, params, &mut Duration::default());
            drop(input);
            let order = &bvh.primitive_indices;
            let tris: Vec<PackedTri> = order.iter().map(|&i| packed[i as usize]).collect();
            let ids2: Vec<TriId> = order.iter().map(|&i| ids[i as usize]).collect();
            let cls: Vec<u8> = order.iter().map(|&i| classes[i as usize]).collect();
            (Some(bvh), tris, ids2, cls)
        };
        let bytes = bvh.as_ref().map_or(0, |b: &CwBvh| {
            b.nodes.capacity() * size_of::<CwBvhNode>() + b.primitive_indices.capacity() * 4
        }) + tris.capacity() * size_of::<PackedTri>()
            + ids.capacity() * size_of::<TriId>()
            + class_bits.capacity();
        let stats = BuildStats {
            triangles: n,
            degenerate_skipped: prepared.degenerate,
            build_seconds: start.elapsed().as_secs_f64(),
            bytes,
        };
        Ok(BvhEngine { bvh, tris, ids, class_bits, stats })
    }

    /// What the build produced.
    pub fn build_stats(&self) -> BuildStats {
        self.stats
    }
}

impl RayEngine for BvhEngine {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        if !ray_is_valid(ray) {
            return None;
        }
        let r = TravRay::new(ray);
        let mut tfar = ray.tfar;
        let mut best = u32::MAX;
        let mut state = bvh.new_traversal(r.dir);
        let mut node;
        traverse!(bvh, node, state, node_hits(node, &r, tfar, state.oct_inv4), {
            let i = state.primitive_id;
            if let Some(t) = tri_t(&self.tris[i as usize], &r, tfar) {
                tfar = t;
                best = i;
            }
        });
        if best == u32::MAX {
            return None;
        }
        let tri = &self.tris[best as usize];
        let id = self.ids[best as usize];
        let (u, v) = tri_uv(tri, &r);
        Some(Hit { geom_id: id.geom, prim_id: id.prim, t: tfar, u, v, ng: Vec3::from(tri.ng) })
    }

    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool {
        let Some(bvh) = self.bvh.as_ref() else { return false };
        let blocking = blocking_mask(origin) as u8;
        if blocking == 0 || !ray_is_valid(ray) {
            return false;
        }
        let r = TravRay::new(ray);
        let tfar = ray.tfar;
        let mut state = bvh.new_traversal(r.dir);
        let mut node;
        let mut hit = false;
        'traversal: {
            traverse!(bvh, node, state, node_hits(node, &r, tfar, state.oct_inv4), {
                let i = state.primitive_id as usize;
                // Hits the table lets pass are skipped without a test: traversal goes on past them.
                if self.class_bits[i] & blocking != 0 && tri_t(&self.tris[i], &r, tfar).is_some() {
                    hit = true;
                    break 'traversal;
                }
            });
        }
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_zero_direction_is_normalised() {
        let r = TravRay::new(&Ray::new(Vec3::ZERO, Vec3::new(-0.0, 0.0, -1.0)));
        assert!(!r.neg[0] && r.inv.x > 0.0 && r.inv.x.is_finite());
        assert!(r.neg[2] && r.inv.z == -1.0);
    }
}
