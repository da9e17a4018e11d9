//! The pure-Rust backend: an 8-wide BVH that we collapse from obvhs' binary PLOC BVH, with our own
//! leaf choice, node layout, traversal and triangle tests.
//!
//! * **Build.** obvhs builds a binary BVH (PLOC, reinsertion) with one triangle per leaf. We pick
//!   the leaves bottom-up by a SAH cost (a subtree of at most 32 triangles becomes a leaf when
//!   testing it costs no more than descending: `area·⌈n/4⌉ ≤ area·2 + cost(left) + cost(right)`,
//!   in units of one 4-triangle block test), which gives Embree-like full leaves (10.7 triangles
//!   on average on the dragon, against 1.44 in obvhs' own CWBVH), then collapse the tree into
//!   8-wide nodes with quantized child boxes (128 bytes, rounded outward so they stay
//!   conservative).
//! * **Leaves** are 1 to 8 consecutive 4-triangle SoA blocks in Embree's precomputed layout
//!   (`v0`, `v0 - v1`, `v2 - v0`), padding lanes zero so they never hit, each triangle with its
//!   class bit; the triangle test is Embree's variant of Möller–Trumbore, so both backends agree
//!   to rounding.
//! * **Traversal.** The node test honours the ray's `tnear` and survives zero direction
//!   components, and is compiled for AVX2 by `multiversion` with a portable fallback. Closest
//!   hits visit children and leaves nearest first and cull by the shrinking `tfar`. Occlusion is
//!   an any-hit traversal that skips triangles whose class passes for the ray's origin and stops
//!   at the first blocking hit.
//!
//! * **Shots.** Built for a shot whose meshes move ([`BvhEngine::for_shot`]), the still meshes
//!   and the moving ones get a tree each; a closest hit searches the second only up to the
//!   first's hit, and [`BvhEngine::repose`] rebuilds the second alone.
//!
//! Traversal is bound by memory latency: fewer, fuller leaves mean fewer dependent loads per ray.

#![deny(unsafe_code)]

use std::time::{Duration, Instant};

use glam::{Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2_from_tris;
use obvhs::triangle::Triangle;

use super::{
    ALL_CLASSES, AccelError, BuildStats, MeshInput, Prepared, RayEngine, prepare, ray_is_valid, triangle_normal,
};
use crate::core::ray::{Hit, Ray};
use crate::core::visibility::{PrimClass, blocking_mask};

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

/// A CWBVH node, requantized by us so that the boxes decoded at traversal time are exactly
/// conservative. Children's boxes are 8-bit offsets on a grid with origin `p` and power-of-two
/// step `e` per axis, structure of arrays over the eight children: `q[2·axis]` lower and
/// `q[2·axis + 1]` upper bounds. A bound decodes to `p + q·e` in `f32`; `q·e` is exact, so the
/// one rounding is the add's, and the build picks each `q` with that very expression so that
/// the decoded box contains the child. The slab test then sees float boxes, as if stored.
/// 128 bytes, two cache lines (float boxes would take four: traversal is bound by memory).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node8 {
    p: [f32; 3],
    e: [f32; 3],
    q: [[u8; 8]; 6],
    /// Per child: an inner child's node index, or a leaf's first [`TriBlock`] times eight plus
    /// (its number of blocks - 1) (a leaf is 1 to 8 consecutive blocks); 0 for an empty slot.
    child: [u32; 8],
    /// Unused (padding).
    prim_base: u32,
    /// Which children are inner nodes.
    inner: u32,
    /// Which child slots are not empty.
    valid: u32,
}

/// An axis-aligned box in floats, `lo > hi` when empty.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: Vec3,
    hi: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb { lo: Vec3::splat(f32::INFINITY), hi: Vec3::splat(f32::NEG_INFINITY) };
    fn union(self, o: Aabb) -> Aabb {
        Aabb { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }
}

/// The decoded bound of grid step `q`: the expression traversal evaluates.
#[inline(always)]
fn dequant(p: f32, q: u8, e: f32) -> f32 {
    p + q as f32 * e
}

/// Grid origin and power-of-two step covering `[lo, hi]` with 255 steps, decoded in floats.
fn grid(lo: f32, hi: f32) -> (f32, f32) {
    let mut k = -100i32;
    if hi > lo {
        k = k.max(((hi - lo) / 255.0).log2().floor() as i32 - 1);
    }
    while dequant(lo, 255, 2f32.powi(k)) < hi || dequant(lo, 255, 2f32.powi(k)) <= lo {
        k += 1;
    }
    (lo, 2f32.powi(k))
}

/// The largest `q` whose decoded bound is `<= x`, and the smallest whose bound is `>= x`.
fn quant_lo(p: f32, e: f32, x: f32) -> u8 {
    let mut q = ((x - p) / e).floor().clamp(0.0, 255.0) as u8;
    while q > 0 && dequant(p, q, e) > x {
        q -= 1;
    }
    debug_assert!(dequant(p, q, e) <= x);
    q
}
fn quant_hi(p: f32, e: f32, x: f32) -> u8 {
    let mut q = ((x - p) / e).ceil().clamp(0.0, 255.0) as u8;
    while q < 255 && dequant(p, q, e) < x {
        q += 1;
    }
    debug_assert!(dequant(p, q, e) >= x);
    q
}

/// The decoded tree; node 0 is the root.
struct Bvh8 {
    nodes: Vec<Node8>,
    /// Traversal stack entries a ray can need: 8 per level (leaves are stacked too), plus one.
    stack_need: usize,
}

impl Bvh8 {
    /// Collapse a binary BVH (leaves of one triangle) into 8-wide nodes, with leaves chosen by
    /// [`sah_leaves`],
    /// opening the inner child of largest surface area until a node has eight children.
    /// Returns the tree and its triangle slots: `slots[k]` is the input triangle of slot `k`,
    /// `u32::MAX` for padding. Every leaf has 1 to 8 consecutive 4-slot blocks ([`TriBlock`]s) of
    /// its own (padding lanes zero: they never hit, and their class is none).
    fn new(b: &Bvh2) -> (Bvh8, Vec<u32>) {
        let as_leaf = sah_leaves(b);
        let is_leaf = |k: u32| as_leaf[k as usize];
        let mut slots: Vec<u32> = Vec::with_capacity(b.primitive_indices.len() * 3 / 2);
        let blank = Node8 { p: [0.0; 3], e: [1.0; 3], q: [[0; 8]; 6], child: [0; 8], prim_base: 0, inner: 0, valid: 0 };
        let mut nodes = vec![blank];
        let mut depth = 1;
        let mut todo = vec![(0u32, 0u32, 1usize)];
        while let Some((bi, ni, d)) = todo.pop() {
            depth = depth.max(d);
            let bn = &b.nodes[bi as usize];
            let mut kids: Vec<u32> = if is_leaf(bi) { vec![bi] } else { vec![bn.first_index, bn.first_index + 1] };
            while kids.len() < 8 {
                let open = kids
                    .iter()
                    .enumerate()
                    .filter(|(_, k)| !is_leaf(**k))
                    .max_by(|x, y| {
                        b.nodes[*x.1 as usize].aabb.half_area().total_cmp(&b.nodes[*y.1 as usize].aabb.half_area())
                    })
                    .map(|(i, _)| i);
                let Some(i) = open else { break };
                let first = b.nodes[kids[i] as usize].first_index;
                kids[i] = first;
                kids.push(first + 1);
            }
            let mut node = blank;
            let mut cb = [Aabb::EMPTY; 8];
            for (c, &k) in kids.iter().enumerate() {
                let kn = &b.nodes[k as usize];
                cb[c] = Aabb { lo: kn.aabb.min.into(), hi: kn.aabb.max.into() };
                node.valid |= 1 << c;
                if is_leaf(k) {
                    let start = slots.len();
                    subtree_prims(b, k, &mut slots);
                    let count = slots.len() - start;
                    assert!((1..=LEAF_MAX).contains(&count), "leaf of {count} triangles");
                    slots.resize(slots.len().next_multiple_of(4), u32::MAX);
                    node.child[c] = (start / 4 * 8 + (count - 1) / 4) as u32;
                } else {
                    node.child[c] = nodes.len() as u32;
                    node.inner |= 1 << c;
                    todo.push((k, nodes.len() as u32, d + 1));
                    nodes.push(blank);
                }
            }
            let all = cb.iter().fold(Aabb::EMPTY, |a, b| a.union(*b));
            for axis in 0..3 {
                let (p, e) = if all.lo[axis] <= all.hi[axis] { grid(all.lo[axis], all.hi[axis]) } else { (0.0, 1.0) };
                node.p[axis] = p;
                node.e[axis] = e;
                for (c, b) in cb.iter().enumerate() {
                    let (lo, hi) = (b.lo[axis], b.hi[axis]);
                    let (ql, qh) = if lo <= hi { (quant_lo(p, e, lo), quant_hi(p, e, hi)) } else { (255, 0) };
                    node.q[2 * axis][c] = ql;
                    node.q[2 * axis + 1][c] = qh;
                }
            }
            nodes[ni as usize] = node;
        }
        (Bvh8 { nodes, stack_need: 8 * depth + 1 }, slots)
    }
}

/// Most triangles in a leaf: eight [`TriBlock`]s (the most `Node8::child` encodes). Measured
/// on the dragon (incoherent closest hits, BVH ÷ Embree, quick bench, single runs): 8 → 0.56–0.58,
/// 12 → 0.59, 16 → 0.59–0.64, 24 → 0.63, 32 → 0.62–0.65; the SAH keeps most leaves far smaller
/// (~10.7 triangles on average on the dragon with 16–32).
const LEAF_MAX: usize = 32;

/// SAH cost of a binary node of the tree being collapsed, relative to one 4-triangle block test
/// (an 8-wide node stands for about three levels of them). Measured with 16-triangle leaves:
/// 1.0 → 0.56, 1.5 → 0.62, 2.0 → 0.63, 3.0 → 0.60, 4.0 → 0.61.
const SAH_NODE_COST: f32 = 2.0;

/// Which nodes of `b` become leaves of the 8-wide tree: bottom up, a subtree of at most
/// [`LEAF_MAX`] triangles becomes one leaf when `area · blocks` is no more than the SAH cost of
/// keeping it split (`area · C_node` plus its children's costs). `b` must be built without
/// leaf collapse (leaves of one triangle).
fn sah_leaves(b: &Bvh2) -> Vec<bool> {
    let cn = SAH_NODE_COST;
    let n = b.nodes.len();
    let mut count = vec![0u32; n];
    let mut cost = vec![0f32; n];
    let mut leaf = vec![false; n];
    // Pre-order from the root; reversed, it is bottom up.
    let mut order = Vec::with_capacity(n);
    let mut todo = vec![0u32];
    while let Some(i) = todo.pop() {
        order.push(i);
        let nd = &b.nodes[i as usize];
        if !nd.is_leaf() {
            todo.extend([nd.first_index, nd.first_index + 1]);
        }
    }
    for &i in order.iter().rev() {
        let i = i as usize;
        let nd = &b.nodes[i];
        let area = nd.aabb.half_area();
        if nd.is_leaf() {
            count[i] = nd.prim_count;
            cost[i] = area * (nd.prim_count as f32 / 4.0).ceil();
            leaf[i] = true;
            continue;
        }
        let (l, r) = (nd.first_index as usize, nd.first_index as usize + 1);
        count[i] = count[l] + count[r];
        let split = area * cn + cost[l] + cost[r];
        let as_leaf = area * (count[i] as f32 / 4.0).ceil();
        if count[i] as usize <= LEAF_MAX && as_leaf <= split {
            cost[i] = as_leaf;
            leaf[i] = true;
        } else {
            cost[i] = split;
        }
    }
    leaf
}

/// Appends the triangles under node `k` of `b`.
fn subtree_prims(b: &Bvh2, k: u32, out: &mut Vec<u32>) {
    let nd = &b.nodes[k as usize];
    if nd.is_leaf() {
        let first = nd.first_index as usize;
        out.extend_from_slice(&b.primitive_indices[first..first + nd.prim_count as usize]);
    } else {
        subtree_prims(b, nd.first_index, out);
        subtree_prims(b, nd.first_index + 1, out);
    }
}

/// A traversal stack entry: a node and the distance at which the ray enters its box.
#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    node: u32,
    t: f32,
}

/// Stack entries kept on the call stack; deeper trees use a heap stack.
const INLINE_STACK: usize = 160;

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
    tnear: f32,
}

/// `a > b ? a : b` and `a < b ? a : b`, the semantics of SSE's `maxps`/`minps` (which the loops
/// below compile to).
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

impl TravRay {
    #[inline(always)]
    fn new(ray: &Ray) -> TravRay {
        let dir = Vec3A::from(ray.dir) + Vec3A::ZERO;
        let inv = (Vec3A::ONE / dir).clamp(Vec3A::splat(-1e18), Vec3A::splat(1e18));
        TravRay { org: Vec3A::from(ray.org), dir, inv, tnear: ray.tnear }
    }
}

/// The slab test of a node's eight children for the segment `[ray.tnear, tfar]`: the hit mask
/// and each child's entry distance. Plain arrays, so that it compiles to one 8-wide vector per
/// plane where AVX is enabled (two 4-wide ones otherwise).
#[inline(always)]
fn node_hits(node: &Node8, ray: &TravRay, tfar: f32) -> (u32, [f32; 8]) {
    // Distances to all six planes, one plane at a time over the eight children, then near and
    // far per axis by min/max (no data-dependent plane choice: the loops vectorize cleanly).
    #[inline(always)]
    fn plane(q: &[u8; 8], s: f32, b: f32) -> [f32; 8] {
        let mut t = [0f32; 8];
        for c in 0..8 {
            t[c] = q[c] as f32 * s + b;
        }
        t
    }
    // The ray in the node's grid: t = (p + q·e - o)·inv = q·(e·inv) + (p - o)·inv. This rounds
    // differently from the decoded box's slab test, by about an ulp of the distance from the ray
    // origin to the node (the same order as the rounding of `lo - o` in a float-box test).
    let (q, p, e) = (&node.q, node.p, node.e);
    let (o, inv) = (ray.org, ray.inv);
    let (sx, sy, sz) = (e[0] * inv.x, e[1] * inv.y, e[2] * inv.z);
    let (bx, by, bz) = ((p[0] - o.x) * inv.x, (p[1] - o.y) * inv.y, (p[2] - o.z) * inv.z);
    let xl = plane(&q[0], sx, bx);
    let xh = plane(&q[1], sx, bx);
    let yl = plane(&q[2], sy, by);
    let yh = plane(&q[3], sy, by);
    let zl = plane(&q[4], sz, bz);
    let zh = plane(&q[5], sz, bz);
    let mut tmin = [0f32; 8];
    let mut tmax = [0f32; 8];
    for c in 0..8 {
        let near = fmax(fmax(fmin(xl[c], xh[c]), fmin(yl[c], yh[c])), fmin(zl[c], zh[c]));
        let far = fmin(fmin(fmax(xl[c], xh[c]), fmax(yl[c], yh[c])), fmax(zl[c], zh[c]));
        tmin[c] = fmax(near, ray.tnear);
        tmax[c] = fmin(far, tfar);
    }
    let mut mask = 0u32;
    for c in 0..8 {
        mask |= ((tmin[c] <= tmax[c]) as u32) << c;
    }
    (mask & node.valid, tmin)
}

/// Depth-first traversal, nearest child first (children sorted by entry distance), leaves of a
/// node tested before its inner children. `leaves(block, extra, tfar)` tests the triangles of one
/// hit leaf (blocks `block ..= block + extra`, padding lanes zero) and may shrink `tfar`; it returns true to end the
/// traversal.
/// Stack entries farther than `tfar` are skipped when popped.
#[inline(always)]
fn walk(
    nodes: &[Node8],
    ray: &TravRay,
    tfar: &mut f32,
    stack: &mut [Entry],
    mut leaves: impl FnMut(u32, u32, &mut f32) -> bool,
) {
    let mut sp = 0usize;
    let mut cur = 0u32;
    loop {
        let n = &nodes[cur as usize];
        let (hits, tmin) = node_hits(n, ray, *tfar);
        let leaf_hits = hits & !n.inner;
        let mut m = leaf_hits;
        while m != 0 {
            let c = n.child[m.trailing_zeros() as usize];
            m &= m - 1;
            if leaves(c >> 3, c & 7, tfar) {
                return;
            }
        }
        // Inner children still in reach (tfar may have shrunk), onto the stack.
        let mut m = hits & n.inner;
        let base = sp;
        while m != 0 {
            let c = m.trailing_zeros() as usize;
            m &= m - 1;
            if tmin[c] <= *tfar {
                stack[sp] = Entry { node: n.child[c], t: tmin[c] };
                sp += 1;
            }
        }
        sort_far_first(&mut stack[base..sp]);
        match pop_within(stack, &mut sp, *tfar) {
            Some(node) => cur = node,
            None => return,
        }
    }
}

/// Insertion-sort the entries one node just pushed, farthest first, so the nearest is popped next.
#[inline(always)]
fn sort_far_first(pushed: &mut [Entry]) {
    for i in 1..pushed.len() {
        let e = pushed[i];
        let mut j = i;
        while j > 0 && pushed[j - 1].t < e.t {
            pushed[j] = pushed[j - 1];
            j -= 1;
        }
        pushed[j] = e;
    }
}

/// Pop entries until one starts within `tfar`; `None` when the stack runs out.
#[inline(always)]
fn pop_within(stack: &[Entry], sp: &mut usize, tfar: f32) -> Option<u32> {
    while *sp > 0 {
        *sp -= 1;
        let e = stack[*sp];
        if e.t <= tfar {
            return Some(e.node);
        }
    }
    None
}

/// Stack-entry flag of a leaf (its `child` value in the low bits).
const LEAF_FLAG: u32 = 1 << 31;

/// Like [`walk`], but leaves go through the distance-sorted stack with the inner children, so a
/// node's hit children, leaves included, are visited nearest first and far ones are culled once
/// `tfar` shrinks (closest hit; occlusion tests a node's leaves first).
#[inline(always)]
fn walk_sorted(
    nodes: &[Node8],
    ray: &TravRay,
    tfar: &mut f32,
    stack: &mut [Entry],
    mut leaves: impl FnMut(u32, u32, &mut f32),
) {
    let mut sp = 0usize;
    let mut cur = 0u32;
    loop {
        if cur & LEAF_FLAG != 0 {
            let c = cur & !LEAF_FLAG;
            leaves(c >> 3, c & 7, tfar);
        } else {
            let n = &nodes[cur as usize];
            let (hits, tmin) = node_hits(n, ray, *tfar);
            let mut m = hits;
            let base = sp;
            while m != 0 {
                let c = m.trailing_zeros() as usize;
                m &= m - 1;
                let flag = if n.inner >> c & 1 != 0 { 0 } else { LEAF_FLAG };
                stack[sp] = Entry { node: n.child[c] | flag, t: tmin[c] };
                sp += 1;
            }
            sort_far_first(&mut stack[base..sp]);
        }
        match pop_within(stack, &mut sp, *tfar) {
            Some(node) => cur = node,
            None => return,
        }
    }
}

/// Closest hit among the triangles whose class is in `classes` (all of them for
/// [`ALL_CLASSES`]): the BVH-order index of the nearest triangle hit in `(tnear, tfar]` and its
/// distance (`u32::MAX` if none).
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn closest(
    nodes: &[Node8],
    blocks: &[TriBlock],
    r: &TravRay,
    tfar: f32,
    classes: u32,
    stack: &mut [Entry],
) -> (u32, f32) {
    let r4 = Ray4::new(r);
    let mut best = u32::MAX;
    let mut tfar = tfar;
    let every = classes & ALL_CLASSES == ALL_CLASSES;
    walk_sorted(nodes, r, &mut tfar, stack, |first, extra, tfar| {
        let first = first as usize;
        for (k, b) in blocks[first..=first + extra as usize].iter().enumerate() {
            let blk = first + k;
            let lanes = if every { 0xf } else { b.class_lanes(classes) };
            let (t, mut m) = block_hits(b, &r4, *tfar, lanes);
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if t[l] <= *tfar {
                    *tfar = t[l];
                    best = (blk * 4 + l) as u32;
                }
            }
        }
    });
    (best, tfar)
}

/// Any hit by a triangle whose class is in `blocking`, in `(tnear, tfar]`.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn any_hit(nodes: &[Node8], blocks: &[TriBlock], r: &TravRay, tfar: f32, blocking: u32, stack: &mut [Entry]) -> bool {
    let r4 = Ray4::new(r);
    let mut hit = false;
    let mut tfar = tfar;
    walk(nodes, r, &mut tfar, stack, |first, extra, tfar| {
        for b in &blocks[first as usize..=(first + extra) as usize] {
            // Triangles the table lets pass are not even tested (padding lanes have class 0).
            let lanes = b.class_lanes(blocking);
            if lanes != 0 && block_hits(b, &r4, *tfar, lanes).1 != 0 {
                hit = true;
                return true;
            }
        }
        false
    });
    hit
}

/// Embree's Möller–Trumbore variant: `Some(t)` for a hit with `tnear < t <= tfar`. The scalar
/// reference of [`block_hits`] (which traversal uses), kept for the test that they agree.
#[cfg(test)]
fn tri_t(tri: &PackedTri, ray: &TravRay, tfar: f32) -> Option<f32> {
    // Scalar `Vec3`: glam fuses `Vec3A`'s cross product where the target has FMA, and
    // `block_hits` does not fuse.
    let (e1, e2, dir) = (tri.e1, tri.e2, Vec3::from(ray.dir));
    let ng = e2.cross(e1);
    let c = tri.v0 - Vec3::from(ray.org);
    let r = c.cross(dir);
    let den = ng.dot(dir);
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

/// Barycentrics `(u, v)` of a hit already found by [`tri_t`].
#[inline]
fn tri_uv(tri: &PackedTri, ray: &TravRay) -> (f32, f32) {
    let c = Vec3A::from(tri.v0) - ray.org;
    let r = c.cross(ray.dir);
    let den = tri.ng().dot(ray.dir);
    (r.dot(Vec3A::from(tri.e2)) / den, r.dot(Vec3A::from(tri.e1)) / den)
}

/// One tree and the triangles it holds.
struct Part {
    bvh: Bvh8,
    /// Triangles in BVH primitive order, four to a block.
    blocks: Vec<TriBlock>,
    ids: Vec<TriId>,
}

impl Part {
    /// The tree over the kept triangles of `meshes` (ids are their indices); `None` without any.
    fn build(meshes: &[MeshInput], prepared: &Prepared, params: BvhBuildParams) -> Option<Part> {
        let n = prepared.triangles;
        if n == 0 {
            return None;
        }
        let mut input = Vec::with_capacity(n);
        let mut packed = Vec::with_capacity(n);
        let mut ids = Vec::with_capacity(n);
        for (geom, (mesh, prep)) in meshes.iter().zip(&prepared.meshes).enumerate() {
            for &t in &prep.kept {
                let [a, b, c] = mesh.indices[t as usize].map(|i| mesh.positions[i as usize]);
                input.push(Triangle { v0: a.into(), v1: b.into(), v2: c.into() });
                let tri = PackedTri { v0: a, e1: a - b, e2: c - a, class_bit: mesh.class.bit() };
                debug_assert_eq!(Vec3::from(tri.ng()), triangle_normal(a, b, c));
                packed.push(tri);
                ids.push(TriId { geom: geom as u32, prim: t });
            }
        }
        // Leaves of one triangle: our collapse decides leaves by its own SAH (see `sah_leaves`).
        let params = BvhBuildParams { max_prims_per_leaf: 1, ..params };
        let bvh2 = build_bvh2_from_tris(&input, params, &mut Duration::default());
        let (bvh, slots) = Bvh8::new(&bvh2);
        let mut blocks = vec![TriBlock::default(); slots.len() / 4];
        let mut ids2 = vec![TriId { geom: 0, prim: 0 }; slots.len()];
        for (k, &i) in slots.iter().enumerate() {
            if i != u32::MAX {
                let tri = i as usize;
                blocks[k / 4].set(k % 4, &packed[tri]);
                ids2[k] = ids[tri];
            }
        }
        Some(Part { bvh, blocks, ids: ids2 })
    }

    fn bytes(&self) -> usize {
        self.bvh.nodes.capacity() * size_of::<Node8>()
            + self.blocks.capacity() * size_of::<TriBlock>()
            + self.ids.capacity() * size_of::<TriId>()
    }

    /// Runs `f` with a traversal stack deep enough for this tree.
    #[inline(always)]
    fn with_stack<T>(&self, f: impl FnOnce(&mut [Entry]) -> T) -> T {
        if self.bvh.stack_need <= INLINE_STACK {
            f(&mut [Entry::default(); INLINE_STACK])
        } else {
            f(&mut vec![Entry::default(); self.bvh.stack_need])
        }
    }
}

/// `meshes` with the ones `keep` refuses left empty (their ids kept).
fn only<'a>(meshes: &[MeshInput<'a>], keep: impl Fn(usize) -> bool) -> Vec<MeshInput<'a>> {
    let mut out = meshes.to_vec();
    for (i, m) in out.iter_mut().enumerate() {
        if !keep(i) {
            m.positions = &[];
            m.indices = &[];
        }
    }
    out
}

/// Closest-hit and occlusion queries over a CWBVH, or, for a shot whose meshes move, over two:
/// one of the still meshes, built once, and one of the moving meshes, rebuilt by
/// [`BvhEngine::repose`].
pub struct BvhEngine {
    /// The still meshes' tree (every mesh's, when none moves), then the moving meshes' tree;
    /// `None` for a part without triangles.
    parts: [Option<Part>; 2],
    /// The ids of the meshes in the second part.
    moving: Vec<usize>,
    params: BvhBuildParams,
    stats: BuildStats,
}

impl BvhEngine {
    /// Build with obvhs' medium preset (single-threaded).
    pub fn new(meshes: &[MeshInput]) -> Result<BvhEngine, AccelError> {
        BvhEngine::with_params(meshes, BvhBuildParams::medium_build())
    }

    /// Build with explicit obvhs build parameters.
    pub fn with_params(meshes: &[MeshInput], params: BvhBuildParams) -> Result<BvhEngine, AccelError> {
        BvhEngine::for_shot(meshes, params, &[])
    }

    /// Build for a shot in which the meshes `moving` (ids into `meshes`) move between frames:
    /// their triangles go in a tree of their own, which [`BvhEngine::repose`] rebuilds while
    /// the still meshes' tree stays. With none moving this is [`BvhEngine::with_params`]. The
    /// layout depends only on `moving`, so a frame rendered alone and the same frame reposed
    /// inside a range trace the same trees.
    pub fn for_shot(meshes: &[MeshInput], params: BvhBuildParams, moving: &[usize]) -> Result<BvhEngine, AccelError> {
        let start = Instant::now();
        let prepared = prepare(meshes)?;
        let parts = if moving.is_empty() {
            [Part::build(meshes, &prepared, params), None]
        } else {
            let still = only(meshes, |i| !moving.contains(&i));
            let moved = only(meshes, |i| moving.contains(&i));
            [Part::build(&still, &prepare(&still)?, params), Part::build(&moved, &prepare(&moved)?, params)]
        };
        let stats = BuildStats {
            triangles: prepared.triangles,
            degenerate_skipped: prepared.degenerate,
            duplicates_skipped: prepared.duplicates,
            build_seconds: start.elapsed().as_secs_f64(),
            bytes: parts.iter().flatten().map(Part::bytes).sum(),
        };
        Ok(BvhEngine { parts, moving: moving.to_vec(), params, stats })
    }

    /// Pose the moving meshes (those [`BvhEngine::for_shot`] named) as `meshes` holds them now
    /// (`meshes` is the build's list, the others unchanged): their tree is built again, the
    /// still meshes' tree kept. Returns the seconds it took.
    pub fn repose(&mut self, meshes: &[MeshInput]) -> Result<f64, AccelError> {
        let start = Instant::now();
        if self.moving.is_empty() {
            return Ok(0.0);
        }
        let moved = only(meshes, |i| self.moving.contains(&i));
        let prepared = prepare(&moved)?;
        self.parts[1] = Part::build(&moved, &prepared, self.params);
        self.stats.bytes = self.parts.iter().flatten().map(Part::bytes).sum();
        Ok(start.elapsed().as_secs_f64())
    }

    /// What the build produced.
    pub fn build_stats(&self) -> BuildStats {
        self.stats
    }
}

impl RayEngine for BvhEngine {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_among(ray, ALL_CLASSES)
    }

    fn intersect_among(&self, ray: &Ray, classes: u32) -> Option<Hit> {
        if classes & ALL_CLASSES == 0 || !ray_is_valid(ray) || self.parts.iter().all(Option::is_none) {
            return None;
        }
        let r = TravRay::new(ray);
        let mut tfar = ray.tfar;
        let mut found: Option<(&Part, u32)> = None;
        // The moving part searches only up to the still part's hit; a tie goes to the moving part.
        for part in self.parts.iter().flatten() {
            let (best, t) = part.with_stack(|stack| closest(&part.bvh.nodes, &part.blocks, &r, tfar, classes, stack));
            if best != u32::MAX {
                (found, tfar) = (Some((part, best)), t);
            }
        }
        let (part, best) = found?;
        let tri = &part.blocks[best as usize / 4].get(best as usize % 4);
        let id = part.ids[best as usize];
        let (u, v) = tri_uv(tri, &r);
        Some(Hit { geom_id: id.geom, prim_id: id.prim, t: tfar, u, v, ng: Vec3::from(tri.ng()) })
    }

    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool {
        let blocking = blocking_mask(origin);
        if blocking == 0 || !ray_is_valid(ray) {
            return false;
        }
        let r = TravRay::new(ray);
        self.parts
            .iter()
            .flatten()
            .any(|part| part.with_stack(|stack| any_hit(&part.bvh.nodes, &part.blocks, &r, ray.tfar, blocking, stack)))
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
        assert!(r.dir.x.is_sign_positive() && r.inv.x > 0.0 && r.inv.x.is_finite());
        assert!(r.inv.z == -1.0);
    }
}
