//! The pure-Rust backend: an 8-wide compressed BVH (obvhs' CWBVH builder) with our own node and
//! triangle tests.
//!
//! The structure comes from `obvhs` (PLOC build, reinsertion, CWBVH conversion). We decode its
//! 8-bit quantized child boxes once, at build time, into float boxes (rounded outward by one
//! ulp, so they stay conservative) laid out four children to a SIMD vector, and traverse with
//! obvhs' `traverse!` macro and three pieces of our own: a branch-free node test over the float
//! boxes that honours the ray's `tnear` and survives zero direction components (obvhs clamps at
//! a fixed t = 1e-4 and mishandles `-0.0`); Embree's variant of the Möller–Trumbore triangle test
//! over triangles stored in BVH order in Embree's precomputed layout (`v0`, `v0 - v1`, `v2 - v0`,
//! `Ng`), so both backends agree to rounding; and the class of each triangle stored with it.
//! Occlusion is an any-hit traversal that skips triangles whose class passes for the ray's origin
//! and stops at the first blocking hit.

#![deny(unsafe_code)]

use std::time::{Duration, Instant};

use glam::{UVec2, Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::cwbvh::{CwBvh, Traversal};
use obvhs::traverse;
use obvhs::triangle::Triangle;

use super::{AccelError, BuildStats, MeshInput, RayEngine, prepare, ray_is_valid, triangle_normal};
use crate::ray::{Hit, Ray};
use crate::visibility::{PrimClass, blocking_mask};

/// A triangle in Embree's layout minus the normal (40 bytes: traversal is bound by memory
/// latency, so fewer cache lines beat a precomputed `Ng`). [`PackedTri::ng`] is
/// [`triangle_normal`] bit for bit: `(v2 - v0) × (v0 - v1)` rounds exactly like
/// `(v1 - v0) × (v2 - v0)`, since negation and the order of a product's factors are exact.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct PackedTri {
    v0: Vec3,
    /// `v0 - v1`
    e1: Vec3,
    /// `v2 - v0`
    e2: Vec3,
    /// `1 << class`
    class_bit: u32,
}

impl PackedTri {
    #[inline(always)]
    fn ng(&self) -> Vec3A {
        Vec3A::from(self.e2).cross(Vec3A::from(self.e1))
    }
}

/// A CWBVH node with its children's boxes decoded to floats, structure of arrays, four children
/// per vector: `planes[half] = [lo_x, hi_x, lo_y, hi_y, lo_z, hi_z]` for children
/// `4·half .. 4·half + 4`. The field names the `traverse!` macro reads are obvhs' own.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct WideNode {
    planes: [[Vec4; 6]; 2],
    child_meta: [u8; 8],
    imask: u8,
    child_base_idx: u32,
    primitive_base_idx: u32,
}

/// The decoded tree. Named `nodes` for the `traverse!` macro.
struct WideBvh {
    nodes: Vec<WideNode>,
}

impl WideNode {
    fn decode(n: &CwBvhNode) -> WideNode {
        let e = n.compute_extent();
        let p = Vec3A::from(n.p);
        let mut planes = [[Vec4::ZERO; 6]; 2];
        for c in 0..8 {
            let (half, lane) = (c / 4, c % 4);
            let qlo = [n.child_min_x[c], n.child_min_y[c], n.child_min_z[c]];
            let qhi = [n.child_max_x[c], n.child_max_y[c], n.child_max_z[c]];
            for axis in 0..3 {
                // q·e is exact (e is a power of two); the add rounds to nearest, so step one ulp
                // outward to keep the box conservative.
                let lo = (p[axis] + qlo[axis] as f32 * e[axis]).next_down();
                let hi = (p[axis] + qhi[axis] as f32 * e[axis]).next_up();
                planes[half][2 * axis][lane] = lo;
                planes[half][2 * axis + 1][lane] = hi;
            }
        }
        WideNode {
            planes,
            child_meta: n.child_meta,
            imask: n.imask,
            child_base_idx: n.child_base_idx,
            primitive_base_idx: n.primitive_base_idx,
        }
    }

    /// Per child, one byte each, eight at a time (SWAR): which bits to set in the traversal hit
    /// mask (`child_bits8`) and where (`bit_index8`) — the bit layout of obvhs'
    /// `CwBvhNode::get_child_and_index_bits`. Inner children (meta `001xxxxx`, slot + 24) get one
    /// bit at their octant-ordered slot in the top byte; leaves get their unary triangle count at
    /// their triangle offset in the low 24 bits.
    #[inline(always)]
    fn child_bits(&self, oct_inv4: u32) -> (u64, u64) {
        const BYTES: u64 = 0x0101_0101_0101_0101;
        let meta8 = u64::from_le_bytes(self.child_meta);
        let oct8 = (oct_inv4 & 0xff) as u64 * BYTES;
        // Inner metas are 24..=31: bits 4 and 3 both set.
        let inner8 = ((meta8 & (meta8 << 1)) & (0x10 * BYTES)) >> 4;
        let bit_index8 = (meta8 ^ (oct8 & (inner8 * 0xff))) & (0x1f * BYTES);
        let child_bits8 = (meta8 >> 5) & (0x07 * BYTES);
        (child_bits8, bit_index8)
    }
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

/// Hit mask of a node's children for the segment `[ray.tnear, tfar]`, in the bit layout obvhs'
/// `traverse!` expects. Branch-free over the eight children.
#[inline(always)]
fn node_hits(node: &WideNode, ray: &TravRay, tfar: f32, oct_inv4: u32) -> u32 {
    let near = Vec4::splat(ray.tnear);
    let far = Vec4::splat(tfar);
    let (ox, oy, oz) = (Vec4::splat(ray.org.x), Vec4::splat(ray.org.y), Vec4::splat(ray.org.z));
    let (ix, iy, iz) = (Vec4::splat(ray.inv.x), Vec4::splat(ray.inv.y), Vec4::splat(ray.inv.z));
    let (nx, ny, nz) = (ray.neg[0] as usize, ray.neg[1] as usize, ray.neg[2] as usize);
    let mut hits = 0u32;
    for (half, p) in node.planes.iter().enumerate() {
        let tx0 = (p[nx] - ox) * ix;
        let tx1 = (p[1 - nx] - ox) * ix;
        let ty0 = (p[2 + ny] - oy) * iy;
        let ty1 = (p[3 - ny] - oy) * iy;
        let tz0 = (p[4 + nz] - oz) * iz;
        let tz1 = (p[5 - nz] - oz) * iz;
        let tmin = tx0.max(ty0).max(tz0).max(near);
        let tmax = tx1.min(ty1).min(tz1).min(far);
        hits |= tmin.cmple(tmax).bitmask() << (4 * half);
    }
    if hits == 0 {
        return 0;
    }
    let (child_bits8, bit_index8) = node.child_bits(oct_inv4);
    let mut mask = 0u32;
    for c in 0..8 {
        let bits = ((child_bits8 >> (8 * c)) as u32 & 0xff) << ((bit_index8 >> (8 * c)) as u32 & 0xff);
        mask |= bits & 0u32.wrapping_sub((hits >> c) & 1);
    }
    mask
}

/// Embree's Möller–Trumbore variant: `Some(t)` for a hit with `tnear < t <= tfar`.
#[inline(always)]
fn tri_t(tri: &PackedTri, ray: &TravRay, tfar: f32) -> Option<f32> {
    let (e1, e2) = (Vec3A::from(tri.e1), Vec3A::from(tri.e2));
    let ng = e2.cross(e1);
    let c = Vec3A::from(tri.v0) - ray.org;
    let r = c.cross(ray.dir);
    let den = ng.dot(ray.dir);
    let abs_den = den.abs();
    let sgn = den.to_bits() & 0x8000_0000;
    let u = f32::from_bits(r.dot(e2).to_bits() ^ sgn);
    let v = f32::from_bits(r.dot(e1).to_bits() ^ sgn);
    if !(den != 0.0 && u >= 0.0 && v >= 0.0 && u + v <= abs_den) {
        return None;
    }
    let t = f32::from_bits(ng.dot(c).to_bits() ^ sgn);
    if abs_den * ray.tnear < t && t <= abs_den * tfar { Some(t / abs_den) } else { None }
}

/// Barycentrics `(u, v)` of a hit already found by [`tri_t`].
#[inline]
fn tri_uv(tri: &PackedTri, ray: &TravRay) -> (f32, f32) {
    let c = Vec3A::from(tri.v0) - ray.org;
    let r = c.cross(ray.dir);
    let den = tri.ng().dot(ray.dir);
    (r.dot(Vec3A::from(tri.e2)) / den, r.dot(Vec3A::from(tri.e1)) / den)
}

/// Closest-hit and occlusion queries over one CWBVH.
pub struct BvhEngine {
    /// `None` for a scene without triangles.
    bvh: Option<WideBvh>,
    /// Triangles in BVH primitive order.
    tris: Vec<PackedTri>,
    ids: Vec<TriId>,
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
        for (geom, (mesh, prep)) in meshes.iter().zip(&prepared.meshes).enumerate() {
            for &t in &prep.kept {
                let [a, b, c] = mesh.indices[t as usize].map(|i| mesh.positions[i as usize]);
                input.push(Triangle { v0: a.into(), v1: b.into(), v2: c.into() });
                let tri = PackedTri { v0: a, e1: a - b, e2: c - a, class_bit: 1 << (mesh.class as u32) };
                debug_assert_eq!(Vec3::from(tri.ng()), triangle_normal(a, b, c));
                packed.push(tri);
                ids.push(TriId { geom: geom as u32, prim: t });
            }
        }
        let (bvh, tris, ids) = if n == 0 {
            (None, Vec::new(), Vec::new())
        } else {
            let cw: CwBvh = build_cwbvh_from_tris(&input, params, &mut Duration::default());
            drop(input);
            let order = &cw.primitive_indices;
            let tris: Vec<PackedTri> = order.iter().map(|&i| packed[i as usize]).collect();
            let ids2: Vec<TriId> = order.iter().map(|&i| ids[i as usize]).collect();
            let nodes = cw.nodes.iter().map(WideNode::decode).collect();
            (Some(WideBvh { nodes }), tris, ids2)
        };
        let bytes = bvh.as_ref().map_or(0, |b| b.nodes.capacity() * size_of::<WideNode>())
            + tris.capacity() * size_of::<PackedTri>()
            + ids.capacity() * size_of::<TriId>();
        let stats = BuildStats {
            triangles: n,
            degenerate_skipped: prepared.degenerate,
            build_seconds: start.elapsed().as_secs_f64(),
            bytes,
        };
        Ok(BvhEngine { bvh, tris, ids, stats })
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
        let mut state = Traversal::default();
        state.reinit(r.dir);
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
        Some(Hit { geom_id: id.geom, prim_id: id.prim, t: tfar, u, v, ng: Vec3::from(tri.ng()) })
    }

    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool {
        let Some(bvh) = self.bvh.as_ref() else { return false };
        let blocking = blocking_mask(origin);
        if blocking == 0 || !ray_is_valid(ray) {
            return false;
        }
        let r = TravRay::new(ray);
        let tfar = ray.tfar;
        let mut state = Traversal::default();
        state.reinit(r.dir);
        let mut node;
        let mut hit = false;
        'traversal: {
            traverse!(bvh, node, state, node_hits(node, &r, tfar, state.oct_inv4), {
                let tri = &self.tris[state.primitive_id as usize];
                // Hits the table lets pass are skipped without a test: traversal goes on past them.
                if tri.class_bit & blocking != 0 && tri_t(tri, &r, tfar).is_some() {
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
