//! Randomized differential test: Embree and the pure-Rust BVH must agree on hit/miss, t (to a
//! relative 1e-4), the triangle hit and occlusion, over a procedural scene with a closed noisy
//! sphere, slivers and grazing configurations, for rays from inside and outside.
//!
//! Disagreements are tolerated only where the answer is decided within float tolerance of a
//! triangle edge (the two backends run the same Möller–Trumbore variant, but Embree's SIMD code
//! rounds differently — FMA, `rcp` — and neither test is watertight, so a ray through a shared
//! edge can slip between the two triangles on one backend only) or at the very end of a shadow
//! segment. Those are counted and bounded; any other disagreement fails the test. The sphere's
//! noise takes its phases from a seed, and the test runs on several ([`PHASE_SEEDS`], or those
//! `LIGHTDEPTH_SEEDS` lists), so that neither the edge tolerance ([`edge_distance`]) nor the
//! bounds ([`BOUNDS`]) fit one scene only.

mod accel_common;
mod common;

use accel_common::{Mesh, Rng, inputs};
use common::seeds;
use glam::{DVec3, Vec3};
use lightdepth::accel::{BvhEngine, EmbreeEngine, EmbreeIsa, EmbreeOptions, OcclusionMode, RayEngine};
use lightdepth::core::ray::{Hit, Ray};
use lightdepth::core::visibility::PrimClass;

/// Closed UV sphere of radius ~1 with smooth-ish radial noise, `rings` × `segs` quads, the
/// noise's phases drawn from `phase_seed`.
fn noisy_sphere(rings: u32, segs: u32, phase_seed: u64) -> Mesh {
    let mut m = Mesh::new("noisy sphere", PrimClass::Synthetic);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ phase_seed.wrapping_mul(0xA076_1D64_78BD_642F));
    let phases: Vec<f32> = (0..6).map(|_| rng.range(0.0, std::f32::consts::TAU)).collect();
    let radius = |d: Vec3| {
        1.0 + 0.03 * (7.0 * d.x + phases[0]).sin() * (5.0 * d.y + phases[1]).cos()
            + 0.02 * (13.0 * d.z + phases[2]).sin()
            + 0.01 * (29.0 * d.x + 31.0 * d.y + phases[3]).sin()
    };
    m.positions.push(Vec3::Z * radius(Vec3::Z));
    for r in 1..rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segs {
            let ph = std::f32::consts::TAU * s as f32 / segs as f32;
            let d = Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            m.positions.push(d * radius(d));
        }
    }
    m.positions.push(-Vec3::Z * radius(-Vec3::Z));
    let south = m.positions.len() as u32 - 1;
    let at = |r: u32, s: u32| 1 + (r - 1) * segs + (s % segs);
    for s in 0..segs {
        m.indices.push([0, at(1, s), at(1, s + 1)]);
        m.indices.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segs {
            m.indices.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            m.indices.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    m
}

/// Long thin triangles (width 1e-5..1e-3 of their length) scattered through the scene.
fn slivers(n: usize, rng: &mut Rng) -> Mesh {
    let mut m = Mesh::new("slivers", PrimClass::Support);
    for _ in 0..n {
        let c = rng.in_ball(1.6);
        let a = rng.unit();
        let mut b = rng.unit().cross(a).normalize_or_zero();
        if b == Vec3::ZERO {
            b = a.any_orthonormal_vector();
        }
        let len = rng.range(0.05, 0.6);
        let w = len * 10f32.powf(rng.range(-5.0, -3.0));
        m.tri(c - a * len * 0.5, c + a * len * 0.5, c + b * w);
    }
    m
}

/// An environment box around everything plus a fan of nearly coplanar large triangles.
fn environment(rng: &mut Rng) -> Mesh {
    let mut m = Mesh::new("environment", PrimClass::Environment);
    let h = 4.0;
    let corners: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(if i & 1 == 0 { -h } else { h }, if i & 2 == 0 { -h } else { h }, if i & 4 == 0 { -h } else { h })
        })
        .collect();
    m.positions.extend(&corners);
    for q in [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]] {
        m.indices.push([q[0], q[1], q[2]]);
        m.indices.push([q[0], q[2], q[3]]);
    }
    // Nearly coplanar fan at z ~ -2 (heights jittered by 1e-4): grazing rays skim it.
    let c = Vec3::new(0.0, 0.0, -2.0);
    for k in 0..64 {
        let a0 = std::f32::consts::TAU * k as f32 / 64.0;
        let a1 = std::f32::consts::TAU * (k + 1) as f32 / 64.0;
        let p0 = c + Vec3::new(3.0 * a0.cos(), 3.0 * a0.sin(), rng.range(-1e-4, 1e-4));
        let p1 = c + Vec3::new(3.0 * a1.cos(), 3.0 * a1.sin(), rng.range(-1e-4, 1e-4));
        m.tri(c, p0, p1);
    }
    m
}

/// The scene of sphere phases `phase_seed` (the slivers and the fan are the same for all).
fn scene(phase_seed: u64) -> Vec<Mesh> {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    vec![noisy_sphere(160, 320, phase_seed), slivers(3000, &mut rng), environment(&mut rng)]
}

/// Rays of the four families: inside, outside-in, grazing slivers/fan, aimed at sphere edges.
fn rays(scene: &[Mesh], n: usize) -> Vec<Ray> {
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let sphere = &scene[0];
    let sl = &scene[1];
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let r = match i % 5 {
            0 | 1 => Ray::new(rng.in_ball(0.9), rng.unit()),
            2 => {
                let o = rng.unit() * 3.5;
                Ray::new(o, rng.in_ball(1.3) - o)
            }
            3 => {
                // Grazing: start near a sliver's plane (or the fan's) and skim along it.
                if rng.f() < 0.5 {
                    let t = sl.indices[(rng.next_u64() % sl.indices.len() as u64) as usize];
                    let [a, b, c] = t.map(|k| sl.positions[k as usize]);
                    let n = (b - a).cross(c - a).normalize_or_zero();
                    let along = (b - a).normalize_or_zero();
                    let o = a - along * rng.range(0.01, 0.3) + n * rng.range(-1e-3, 1e-3);
                    let tilt = 10f32.powf(rng.range(-3.0, -1.0)) * if rng.f() < 0.5 { 1.0 } else { -1.0 };
                    Ray::new(o, along + n * tilt + n.cross(along) * rng.range(-0.05, 0.05))
                } else {
                    let o = Vec3::new(rng.range(-3.5, 3.5), rng.range(-3.5, 3.5), -2.0 + rng.range(0.001, 0.05));
                    let d = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), -10f32.powf(rng.range(-3.0, -1.0)));
                    Ray::new(o, d)
                }
            }
            _ => {
                // Aimed at a random point of a random sphere edge: the hard case for both tests.
                let t = sphere.indices[(rng.next_u64() % sphere.indices.len() as u64) as usize];
                let (a, b) = (sphere.positions[t[0] as usize], sphere.positions[t[1] as usize]);
                let target = a.lerp(b, rng.f());
                let o = if rng.f() < 0.5 { rng.in_ball(0.8) } else { rng.unit() * 3.0 };
                Ray::new(o, target - o)
            }
        };
        out.push(r);
    }
    out
}

/// How far the ray `r` passes from the nearest edge of the triangle `h` names, and how far two
/// f32 Möller–Trumbore tests may round that: `(distance, tolerance)`, world units. The distance
/// is the ray's crossing of the triangle's plane to the nearest point of an edge, computed in f64
/// from the ray and the vertices alone (not from either backend's barycentrics, nor from f32
/// projections, which round by more than an edge slip near long edges). The tolerance is what
/// the f32 edge tests' rounding amounts to in the plane: [`EDGE_ULPS`] ulps of the query's reach
/// (the coordinates' magnitude, plus the origin-to-vertex distance and the triangle's longest
/// edge: `(v0 − org) × dir · e` rounds relative to those), over the cosine of incidence (the
/// tests weigh the distance in the plane by it), so a grazing hit is allowed its larger slip
/// and a head-on one is held to a few ulps, whatever the triangle's size or the ray's t.
fn edge_distance(scene: &[Mesh], r: &Ray, h: &Hit) -> (f64, f64) {
    let m = &scene[h.geom_id as usize];
    let [a, b, c] = m.indices[h.prim_id as usize].map(|k| m.positions[k as usize].as_dvec3());
    let (o, d) = (r.org.as_dvec3(), r.dir.as_dvec3());
    let n = (b - a).cross(c - a);
    let den = n.dot(d);
    // The plane's crossing; for a ray in the plane (the backends only hit it by rounding), the
    // point at the reported t.
    let p = if den != 0.0 { o + d * (n.dot(a - o) / den) } else { o + d * h.t as f64 };
    let seg = |x: DVec3, y: DVec3| {
        let e = y - x;
        let s = ((p - x).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        (p - (x + e * s)).length()
    };
    let dist = seg(a, b).min(seg(b, c)).min(seg(c, a));
    let longest = (b - a).length().max((c - b).length()).max((a - c).length());
    let reach = o.abs().max_element().max(p.abs().max_element()) + (a - o).length() + longest;
    let cos = den.abs() / (n.length() * d.length());
    (dist, EDGE_ULPS * f32::EPSILON as f64 * reach / cos)
}

/// Ulps of the query's reach that an edge slip may be (see [`edge_distance`]): about twice the
/// farthest slip of phase seeds 1 to 8 (1.03 ulps, a grazing ray on a sliver, the same on every
/// seed; slips on the sphere reach 0.24). The command in [`BOUNDS`]' comment prints it, as a
/// fraction of this tolerance.
const EDGE_ULPS: f64 = 2.0;

/// Did the ray pass within float tolerance of an edge of the triangle it hit?
fn near_edge(scene: &[Mesh], r: &Ray, h: &Hit) -> bool {
    let (d, tol) = edge_distance(scene, r, h);
    d <= tol
}

/// t agrees to a relative 1e-4 — or, for hits so close to the origin that the relative test asks
/// for more than the coordinates hold, the two hit points are within 16 ulps of the coordinates.
/// Returns (agrees, agrees only by the absolute test).
fn t_agrees(r: &Ray, a: f32, b: f32) -> (bool, bool) {
    let rel = (a - b).abs() <= 1e-4 * a.abs().max(b.abs());
    let scale = r.org.abs().max_element().max(r.at(a).abs().max_element()).max(1.0);
    let abs = (a - b).abs() * r.dir.length() <= 16.0 * f32::EPSILON * scale;
    (rel || abs, abs && !rel)
}

/// The hit point that `h`'s barycentrics name, and its triangle's longest edge.
fn bary_point(scene: &[Mesh], h: &Hit) -> (Vec3, f32) {
    let m = &scene[h.geom_id as usize];
    let [a, b, c] = m.indices[h.prim_id as usize].map(|k| m.positions[k as usize]);
    let longest = (b - a).length().max((c - b).length()).max((a - c).length());
    (a * (1.0 - h.u - h.v) + b * h.u + c * h.v, longest)
}

/// Every hit along `seg` up to `tfar` (stepping `tnear` past each), at most 32.
fn hits_along(engine: &dyn RayEngine, seg: &Ray) -> Vec<Hit> {
    let mut out = Vec::new();
    let mut r = *seg;
    while out.len() < 32 {
        match engine.intersect(&r) {
            Some(h) => {
                r.tnear = h.t;
                out.push(h);
            }
            None => break,
        }
    }
    out
}

#[test]
fn embree_and_bvh_agree_on_120k_rays() {
    for seed in seeds(&PHASE_SEEDS) {
        agree_on_120k_rays(seed);
    }
}

/// The default phase seeds of the sphere.
const PHASE_SEEDS: [u64; 3] = [1, 2, 3];

/// How many excused disagreements of each kind one scene of [`agree_on_120k_rays`] may have.
struct Bounds {
    generic_edge: usize,
    generic_occl: usize,
    targeted_edge: usize,
    targeted_occl: usize,
    t_abs_only: usize,
}

/// 1.5× the worst of phase seeds 1 to 8, rounded up, and at least 2 (a count of 0 or 1 is no
/// basis for a ratio). Re-measure with `LIGHTDEPTH_SEEDS=1,2,3,4,5,6,7,8 cargo test --release
/// --test accel_differential -- --nocapture` (each scene prints its counts).
const BOUNDS: Bounds =
    Bounds { generic_edge: 2, generic_occl: 2, targeted_edge: 1206, targeted_occl: 419, t_abs_only: 2 };

fn agree_on_120k_rays(seed: u64) {
    let scene = scene(seed);
    let inp = inputs(&scene);
    let embree = EmbreeEngine::new(&inp).expect("embree");
    let embree_mask =
        EmbreeEngine::with_options(&inp, EmbreeOptions { occlusion: OcclusionMode::Mask, ..Default::default() })
            .expect("embree mask");
    let bvh = BvhEngine::new(&inp).expect("bvh");
    assert_eq!(embree.build_stats().triangles, bvh.build_stats().triangles);
    let n = 120_000;
    let rays = rays(&scene, n);
    let targeted = (0..n).filter(|i| i % 5 == 4).count();

    let (mut hits, mut edge_excused, mut other_tri) = (0usize, 0usize, 0usize);
    let (mut edge_excused_targeted, mut max_edge_ratio) = (0usize, 0f64);
    let (mut t_abs_only, mut max_bary_dev) = (0usize, 0f32);
    let (mut bvh_slipped, mut embree_slipped) = (0usize, 0usize);
    let mut failures = Vec::new();
    for (i, r) in rays.iter().enumerate() {
        let a = embree.intersect(r);
        let b = bvh.intersect(r);
        let agree = match (&a, &b) {
            (None, None) => true,
            (Some(x), Some(y)) => {
                let (ok, by_abs) = t_agrees(r, x.t, y.t);
                t_abs_only += by_abs as usize;
                if ok {
                    if (x.geom_id, x.prim_id) != (y.geom_id, y.prim_id) {
                        // Same t on two triangles: a ray through a shared edge, or one that
                        // slipped through the nearer triangle's edge and met its neighbour just
                        // behind it (a ray skimming the surface at a crease): either way the
                        // nearer hit is at an edge.
                        other_tri += 1;
                        let nearer = if x.t <= y.t { x } else { y };
                        let (d, tol) = edge_distance(&scene, r, nearer);
                        max_edge_ratio = max_edge_ratio.max(d / tol);
                        if d > tol {
                            failures.push(format!(
                                "ray {i}: same t, different triangles, the nearer not at an edge ({d:e} from it, \
                                 tolerance {tol:e}): {x:?} vs {y:?}"
                            ));
                        }
                    } else {
                        // Same triangle: barycentrics and normal must agree too.
                        // Same triangle: the normals agree to rounding (same cross product), and
                        // the barycentrics name the same point. Barycentrics of slivers are
                        // ill-conditioned (error ~ ulp × length / width), and on grazing rays the
                        // point moves along the ray with t, so compare the points they name,
                        // relative to the triangle's longest edge, allowing twice the t spread
                        // along the ray plus 16 ulps times the condition number of the
                        // barycentric numerators, |C|·|D|·len / |Ng·D| (|C| the origin-to-vertex
                        // distance), or of the sliver's aspect ratio, at least 1e-4.
                        let ((pa, len), (pb, _)) = (bary_point(&scene, x), bary_point(&scene, y));
                        let dev = (pa - pb).length() / len;
                        let aspect = len * len / x.ng.length();
                        let along = 2.0 * (x.t - y.t).abs() * r.dir.length() / len;
                        let dl = r.dir.length();
                        let cond = (x.t * dl + len) * dl * len / x.ng.dot(r.dir).abs();
                        let tol = along + (16.0 * f32::EPSILON * aspect.max(cond)).max(1e-4);
                        max_bary_dev = max_bary_dev.max(dev / tol);
                        // ng: the cross product's rounding error is ~ulps of |e1|·|e2| (large relative to |ng|
                        // on slivers, where the product cancels).
                        if (x.ng - y.ng).length() > 8.0 * f32::EPSILON * len * len || dev > tol {
                            failures.push(format!("ray {i}: same triangle, u/v/ng differ ({dev:e}): {x:?} vs {y:?}"));
                        }
                    }
                    true
                } else {
                    false
                }
            }
            _ => false,
        };
        if a.is_some() {
            hits += 1;
        }
        if !agree {
            // The nearer of the two answers must be an edge hit the other backend slipped past.
            let (nearer, embree_nearer) = match (&a, &b) {
                (Some(x), Some(y)) => {
                    if x.t < y.t {
                        (x, true)
                    } else {
                        (y, false)
                    }
                }
                (Some(x), None) => (x, true),
                (None, Some(y)) => (y, false),
                (None, None) => unreachable!(),
            };
            // The other backend slipped through the edge.
            if embree_nearer {
                bvh_slipped += 1
            } else {
                embree_slipped += 1
            }
            let (d, tol) = edge_distance(&scene, r, nearer);
            max_edge_ratio = max_edge_ratio.max(d / tol);
            if d <= tol {
                edge_excused += 1;
                if i % 5 == 4 {
                    edge_excused_targeted += 1;
                }
            } else {
                failures.push(format!(
                    "ray {i} {r:?}: embree {a:?} vs bvh {b:?} (the nearer {d:e} from an edge, tolerance {tol:e})"
                ));
            }
        }
    }

    // Occlusion: segments ending before, at a random fraction of, or beyond the closest hit,
    // from both shading classes, on the filter engine, the mask engine and the BVH.
    let mut rng = Rng(77);
    let (mut occl_disagree, mut occl_excused, mut occluded_count) = (0usize, 0usize, 0usize);
    let mut occl_excused_targeted = 0usize;
    for (i, r) in rays.iter().enumerate().step_by(2) {
        let mut seg = *r;
        let closest = embree.intersect(r).map_or(10.0, |h| h.t);
        seg.tfar = closest * rng.range(0.2, 3.0);
        let origin = if rng.f() < 0.5 { PrimClass::Synthetic } else { PrimClass::Support };
        let f = embree.occluded(&seg, origin);
        let m = embree_mask.occluded(&seg, origin);
        let b = bvh.occluded(&seg, origin);
        occluded_count += f as usize;
        if f != m {
            // Filter and mask run on two builds of the same scene with the same intersector:
            // they must agree except at ties decided by traversal order (none expected).
            failures.push(format!("ray {i}: embree filter {f} vs embree mask {m} ({origin})"));
        }
        if f != b {
            occl_disagree += 1;
            // Excused when a small change of the segment end or of the ray flips one backend
            // (the blocker sits at the end of the segment or on a triangle edge).
            let mut lo = seg;
            lo.tfar *= 1.0 - 1e-4;
            let mut hi = seg;
            hi.tfar *= 1.0 + 1e-4;
            let flips = [lo, hi].iter().any(|s| embree.occluded(s, origin) != f || bvh.occluded(s, origin) != b);
            let mut long = seg;
            long.tfar *= 1.0 + 1e-4;
            let edge =
                hits_along(&embree, &long).iter().chain(&hits_along(&bvh, &long)).any(|h| near_edge(&scene, &long, h));
            if flips || edge {
                occl_excused += 1;
                if i % 5 == 4 {
                    occl_excused_targeted += 1;
                }
            } else {
                failures.push(format!("ray {i}: occlusion embree {f} vs bvh {b} ({origin}) {seg:?}"));
            }
        }
    }

    eprintln!(
        "differential, phase seed {seed}: {n} rays ({targeted} aimed at edges), {hits} hits; closest hit: {edge_excused} \
         disagreements at edges ({edge_excused_targeted} from the edge-aimed rays; farthest \
         {max_edge_ratio:.3} of its tolerance from an edge; Embree slipped through {embree_slipped}, the BVH through \
         {bvh_slipped}), {other_tri} same-t hits on different triangles, \
         {t_abs_only} t agreements by the 16-ulp absolute test only, max barycentric-point \
         deviation {max_bary_dev:.3} of its tolerance; occlusion: {} segments, {occluded_count} \
         occluded, {occl_disagree} disagreements ({occl_excused} excused, {occl_excused_targeted} \
         from the edge-aimed rays)",
        n / 2
    );
    assert!(
        failures.is_empty(),
        "{} unexplained disagreements:\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
    // Sanity: the scene is actually exercised.
    assert!(hits > n * 9 / 10, "only {hits} hits");
    assert!(occluded_count > n / 20 && occluded_count < n / 2 - n / 20, "{occluded_count} occluded");
    // Tolerated disagreements, of the 96k generic rays (inside, outside-in, grazing) and of the
    // 24k rays deliberately aimed at a point of an edge (neither backend's Möller–Trumbore test
    // is watertight; each slips between the two triangles of an exactly hit edge a few percent of
    // the time, at different rays): see [`BOUNDS`].
    let generic_edge = edge_excused - edge_excused_targeted;
    let generic_occl = occl_excused - occl_excused_targeted;
    let b = BOUNDS;
    assert!(generic_edge <= b.generic_edge, "{generic_edge} closest-hit disagreements on generic rays");
    assert!(generic_occl <= b.generic_occl, "{generic_occl} occlusion disagreements on generic segments");
    assert!(edge_excused_targeted <= b.targeted_edge, "{edge_excused_targeted} of {targeted} edge-aimed rays");
    assert!(occl_excused_targeted <= b.targeted_occl, "{occl_excused_targeted} edge-aimed segments");
    assert!(t_abs_only <= b.t_abs_only, "{t_abs_only} t agreements needed the absolute test");
}

/// Every instruction-set cap builds a working Embree device whose hits are the BVH's, with the
/// same edge allowance as above: a cap only changes which of Embree's kernels run.
#[test]
fn every_embree_isa_cap_agrees_with_the_bvh() {
    let scene = scene(PHASE_SEEDS[0]);
    let inp = inputs(&scene);
    let bvh = BvhEngine::new(&inp).expect("bvh");
    let n = 20_000;
    // The generic rays only (every fifth ray is aimed at an edge).
    let rays: Vec<Ray> = rays(&scene, n).into_iter().enumerate().filter(|(i, _)| i % 5 != 4).map(|(_, r)| r).collect();
    let want: Vec<Option<Hit>> = rays.iter().map(|r| bvh.intersect(r)).collect();
    for isa in [EmbreeIsa::Sse2, EmbreeIsa::Sse42, EmbreeIsa::Avx, EmbreeIsa::Avx2, EmbreeIsa::Avx512] {
        let embree = EmbreeEngine::with_options(&inp, EmbreeOptions { max_isa: Some(isa), ..Default::default() })
            .unwrap_or_else(|e| panic!("{}: {e}", isa.name()));
        let (mut hits, mut excused) = (0usize, 0usize);
        for (r, b) in rays.iter().zip(&want) {
            let a = embree.intersect(r);
            hits += a.is_some() as usize;
            let agree = match (&a, b) {
                (None, None) => true,
                (Some(x), Some(y)) => {
                    t_agrees(r, x.t, y.t).0
                        && ((x.geom_id, x.prim_id) == (y.geom_id, y.prim_id)
                            || near_edge(&scene, r, if x.t <= y.t { x } else { y }))
                }
                _ => false,
            };
            if !agree {
                let nearer = match (&a, b) {
                    (Some(x), Some(y)) => {
                        if x.t < y.t {
                            x
                        } else {
                            y
                        }
                    }
                    (Some(x), None) | (None, Some(x)) => x,
                    (None, None) => unreachable!(),
                };
                assert!(near_edge(&scene, r, nearer), "{}: {r:?}: embree {a:?} vs bvh {b:?}", isa.name());
                excused += 1;
            }
        }
        assert!(hits > rays.len() * 9 / 10, "{}: only {hits} hits", isa.name());
        assert!(excused * 10_000 < rays.len() * 2, "{}: {excused} edge disagreements", isa.name());
        // Occlusion through the filter callback, from both shading classes, on segments ending
        // before and beyond the closest hit (ends near a surface may flip: bounded).
        let mut rng = Rng(91);
        let mut flipped = 0usize;
        for (r, b) in rays.iter().zip(&want).step_by(4) {
            let mut seg = *r;
            seg.tfar = b.map_or(10.0, |h| h.t) * rng.range(0.2, 3.0);
            for origin in [PrimClass::Synthetic, PrimClass::Support] {
                flipped += (embree.occluded(&seg, origin) != bvh.occluded(&seg, origin)) as usize;
            }
        }
        assert!(flipped * 1000 < rays.len() / 2, "{}: {flipped} occlusion disagreements", isa.name());
        // Coherent batches (packets as wide as the cap's kernels, partial packets, invalid rays
        // in masked lanes, which Debian's Embree aborts on if it traces them) answer as single
        // rays do, but where a packet kernel breaks an edge tie the other way.
        let mut pool: Vec<Ray> = rays[..300].to_vec();
        for (k, i) in [5usize, 40, 41, 99, 160, 250].into_iter().enumerate() {
            pool[i] = match k % 3 {
                0 => Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Z),
                1 => Ray::new(Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 1.0)),
                _ => Ray { tnear: f32::NAN, ..pool[i] },
            };
        }
        let (mut start, mut sizes) = (0usize, [13usize, 16, 37, 8, 4, 29].into_iter().cycle());
        while start < pool.len() {
            let end = (start + sizes.next().unwrap()).min(pool.len());
            let mut batch = vec![None; end - start];
            embree.intersect_coherent(&pool[start..end], &mut batch);
            for (r, h) in pool[start..end].iter().zip(&batch) {
                let single = embree.intersect(r);
                let same = match (h, &single) {
                    (None, None) => true,
                    (Some(a), Some(b)) => (a.geom_id, a.prim_id) == (b.geom_id, b.prim_id) && t_agrees(r, a.t, b.t).0,
                    _ => false,
                };
                let at_edge = || h.iter().chain(&single).any(|x| near_edge(&scene, r, x));
                assert!(
                    same || at_edge(),
                    "{}: batch {start}..{end}: {r:?}: packet {h:?} vs single {single:?}",
                    isa.name()
                );
            }
            start = end;
        }
    }
}
