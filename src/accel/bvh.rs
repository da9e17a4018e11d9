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

/// Embree's Möller–Trumbore variant: `Some(t)` for a hit with `tnear < t <= tfar`. The scalar
/// reference of [`block_hits`] (which traversal uses), kept for the test that they agree.
#[cfg(test)]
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

/// Four triangles (BVH order `4b .. 4b + 4`) as a structure of arrays: the same data as
/// [`PackedTri`], 40 bytes per triangle, tested four at a time by [`block_hits`]. Lanes past the
/// last triangle are zero (a zero normal never hits) and are never referenced by the tree.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(16))]
struct TriBlock {
    v0: [Vec4; 3],
    e1: [Vec4; 3],
    e2: [Vec4; 3],
    class_bits: [u32; 4],
}

impl TriBlock {
    fn set(&mut self, lane: usize, t: &PackedTri) {
        for k in 0..3 {
            self.v0[k][lane] = t.v0[k];
            self.e1[k][lane] = t.e1[k];
            self.e2[k][lane] = t.e2[k];
        }
        self.class_bits[lane] = t.class_bit;
    }
    fn get(&self, lane: usize) -> PackedTri {
        let v = |a: &[Vec4; 3]| Vec3::new(a[0][lane], a[1][lane], a[2][lane]);
        PackedTri { v0: v(&self.v0), e1: v(&self.e1), e2: v(&self.e2), class_bit: self.class_bits[lane] }
    }
    /// Lanes whose class is in `blocking`.
    #[inline(always)]
    fn class_lanes(&self, blocking: u32) -> u32 {
        let mut m = 0;
        for (l, c) in self.class_bits.iter().enumerate() {
            m |= ((c & blocking != 0) as u32) << l;
        }
        m
    }
}

/// A ray splatted across four lanes.
struct Ray4 {
    o: [Vec4; 3],
    d: [Vec4; 3],
    tnear: Vec4,
}

impl Ray4 {
    fn new(r: &TravRay) -> Ray4 {
        Ray4 {
            o: [Vec4::splat(r.org.x), Vec4::splat(r.org.y), Vec4::splat(r.org.z)],
            d: [Vec4::splat(r.dir.x), Vec4::splat(r.dir.y), Vec4::splat(r.dir.z)],
            tnear: Vec4::splat(r.tnear),
        }
    }
}

/// [`tri_t`] on four triangles at once, lane for lane the same arithmetic (so the same bits):
/// hit distances and the mask of `lanes` that hit with `tnear < t <= tfar`.
#[inline(always)]
fn block_hits(b: &TriBlock, r: &Ray4, tfar: f32, lanes: u32) -> (Vec4, u32) {
    let [dx, dy, dz] = r.d;
    let (cx, cy, cz) = (b.v0[0] - r.o[0], b.v0[1] - r.o[1], b.v0[2] - r.o[2]);
    // R = C × D, Ng = e2 × e1
    let (rx, ry, rz) = (cy * dz - cz * dy, cz * dx - cx * dz, cx * dy - cy * dx);
    let [e1x, e1y, e1z] = b.e1;
    let [e2x, e2y, e2z] = b.e2;
    let (nx, ny, nz) = (e2y * e1z - e2z * e1y, e2z * e1x - e2x * e1z, e2x * e1y - e2y * e1x);
    let den = nx * dx + ny * dy + nz * dz;
    let abs_den = den.abs();
    // ±1: multiplying by it is exact, like flipping the sign bit.
    let sgn = Vec4::ONE.copysign(den);
    let u = (rx * e2x + ry * e2y + rz * e2z) * sgn;
    let v = (rx * e1x + ry * e1y + rz * e1z) * sgn;
    let t = (nx * cx + ny * cy + nz * cz) * sgn;
    let valid = den.cmpne(Vec4::ZERO)
        & u.cmpge(Vec4::ZERO)
        & v.cmpge(Vec4::ZERO)
        & (u + v).cmple(abs_den)
        & (abs_den * r.tnear).cmplt(t)
        & t.cmple(abs_den * tfar);
    (t / abs_den, valid.bitmask() & lanes)
}

/// Split the primitive bits of one node visit (`bits`, relative to primitive index `base`) into
/// 4-triangle blocks: calls `f(block, lane_mask)` for each block that holds a set bit.
#[inline(always)]
fn for_each_block(base: u32, mut bits: u64, mut f: impl FnMut(usize, u32) -> bool) {
    while bits != 0 {
        let blk = (base + bits.trailing_zeros()) >> 2;
        let shift = (blk << 2) as i64 - base as i64;
        let (lanes, covered) = if shift >= 0 {
            ((bits >> shift) & 0xf, 0xfu64 << shift)
        } else {
            ((bits << -shift) & 0xf, 0xfu64 >> -shift)
        };
        bits &= !covered;
        if f(blk as usize, lanes as u32) {
            return;
        }
    }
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
    /// Triangles in BVH primitive order, four to a block.
    blocks: Vec<TriBlock>,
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
        let (bvh, blocks, ids) = if n == 0 {
            (None, Vec::new(), Vec::new())
        } else {
            let cw: CwBvh = build_cwbvh_from_tris(&input, params, &mut Duration::default());
            drop(input);
            let order = &cw.primitive_indices;
            let mut blocks = vec![TriBlock::default(); order.len().div_ceil(4)];
            for (k, &i) in order.iter().enumerate() {
                blocks[k / 4].set(k % 4, &packed[i as usize]);
            }
            let ids2: Vec<TriId> = order.iter().map(|&i| ids[i as usize]).collect();
            let nodes = cw.nodes.iter().map(WideNode::decode).collect();
            (Some(WideBvh { nodes }), blocks, ids2)
        };
        let bytes = bvh.as_ref().map_or(0, |b| b.nodes.capacity() * size_of::<WideNode>())
            + blocks.capacity() * size_of::<TriBlock>()
            + ids.capacity() * size_of::<TriId>();
        let stats = BuildStats {
            triangles: n,
            degenerate_skipped: prepared.degenerate,
            build_seconds: start.elapsed().as_secs_f64(),
            bytes,
        };
        Ok(BvhEngine { bvh, blocks, ids, stats })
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
        let r4 = Ray4::new(&r);
        traverse!(bvh, node, state, node_hits(node, &r, tfar, state.oct_inv4), {
            // Test all the triangles of the leaves this node visit hit, four at a time.
            let base = state.primitive_group.x;
            let bits = state.primitive_group.y | (1u32 << (state.primitive_id - base));
            state.primitive_group.y = 0;
            for_each_block(base, bits as u64, |blk, lanes| {
                let (t, mut m) = block_hits(&self.blocks[blk], &r4, tfar, lanes);
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if t[l] <= tfar {
                        tfar = t[l];
                        best = (blk * 4 + l) as u32;
                    }
                }
                false
            });
        });
        if best == u32::MAX {
            return None;
        }
        let tri = &self.blocks[best as usize / 4].get(best as usize % 4);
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
        let r4 = Ray4::new(&r);
        let mut node;
        let mut hit = false;
        'traversal: {
            traverse!(bvh, node, state, node_hits(node, &r, tfar, state.oct_inv4), {
                let base = state.primitive_group.x;
                let bits = state.primitive_group.y | (1u32 << (state.primitive_id - base));
                state.primitive_group.y = 0;
                for_each_block(base, bits as u64, |blk, lanes| {
                    let b = &self.blocks[blk];
                    // Triangles the table lets pass are not even tested: traversal goes on.
                    let lanes = lanes & b.class_lanes(blocking);
                    hit = lanes != 0 && block_hits(b, &r4, tfar, lanes).1 != 0;
                    hit
                });
                if hit {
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
    fn block_test_matches_the_scalar_test_bit_for_bit() {
        let mut seed = 0x1234_5678_9abc_def0u64;
        let mut f = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let (mut hits, mut tested) = (0, 0);
        for _ in 0..2000 {
            let mut b = TriBlock::default();
            let mut tris = Vec::new();
            for lane in 0..4 {
                let a = Vec3::new(f(), f(), f());
                let t = PackedTri {
                    v0: a,
                    e1: Vec3::new(f(), f(), f()) * 0.5,
                    e2: Vec3::new(f(), f(), f()) * 0.5,
                    class_bit: 1 << (lane % 3),
                };
                b.set(lane, &t);
                assert_eq!(b.get(lane).v0, t.v0);
                tris.push(t);
            }
            for k in 0..8 {
                // Aim near the centroid of one of the four (v1 = v0 - e1, v2 = v0 + e2).
                let t = &tris[k % 4];
                let target = t.v0 + (-t.e1 + t.e2) / 3.0 + Vec3::new(f(), f(), f()) * 0.1;
                let org = Vec3::new(f(), f(), f()) * 2.0;
                let ray = Ray { org, dir: target - org, tnear: 0.01, tfar: 10.0 };
                let r = TravRay::new(&ray);
                let tfar = 0.5 + f().abs();
                let (t4, m) = block_hits(&b, &Ray4::new(&r), tfar, 0b1111);
                for (lane, tri) in tris.iter().enumerate() {
                    tested += 1;
                    let scalar = tri_t(tri, &r, tfar);
                    assert_eq!(scalar.is_some(), m >> lane & 1 == 1);
                    if let Some(t) = scalar {
                        hits += 1;
                        assert_eq!(t.to_bits(), t4[lane].to_bits());
                    }
                }
            }
        }
        assert!(hits > tested / 50, "{hits} of {tested}");
    }

    #[test]
    fn negative_zero_direction_is_normalised() {
        let r = TravRay::new(&Ray::new(Vec3::ZERO, Vec3::new(-0.0, 0.0, -1.0)));
        assert!(!r.neg[0] && r.inv.x > 0.0 && r.inv.x.is_finite());
        assert!(r.neg[2] && r.inv.z == -1.0);
    }
}
