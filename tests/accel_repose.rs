//! A shot's engine, reposed frame after frame, answers exactly as one built afresh at the frame
//! (on both backends, in both Embree occlusion modes), and as a still engine of the same meshes
//! up to ties: what `render --frames` relies on for a frame rendered alone to be byte-identical
//! to the same frame inside a range.

mod accel_common;

use accel_common::{Mesh, Rng, inputs};
use glam::{Quat, Vec3};
use lightdepth::accel::{BvhEngine, EmbreeEngine, EmbreeOptions, MeshInput, OcclusionMode, RayEngine};
use lightdepth::core::ray::{Hit, Ray};
use lightdepth::core::visibility::PrimClass;

/// A closed UV sphere of radius `r` at `c`. With `slivers`, the south pole is the tiny ring that
/// `sin(π)` in f32 makes: triangles whose area rounds to zero in some poses and not in others.
fn sphere(name: &str, class: PrimClass, c: Vec3, r: f32, (rings, segs): (u32, u32), slivers: bool) -> Mesh {
    let mut m = Mesh::new(name, class);
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        let th = if i == rings && !slivers { 0.0 } else { th };
        for j in 0..segs {
            let ph = std::f32::consts::TAU * j as f32 / segs as f32;
            let z = if i == rings && !slivers { -1.0 } else { th.cos() };
            m.positions.push(c + r * Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), z));
        }
    }
    for i in 0..rings {
        for j in 0..segs {
            let (a, b) = (i * segs + j, i * segs + (j + 1) % segs);
            let (c, d) = (a + segs, b + segs);
            m.indices.push([a, c, b]);
            m.indices.push([b, c, d]);
        }
    }
    m
}

/// The still room (a support floor, an environment ceiling, a synthetic pillar) and, last, the
/// two meshes that move: a ball that keeps its triangles (moved in place) and a lamp shade
/// whose slivers come and go (replaced).
fn scene() -> Vec<Mesh> {
    let mut floor = Mesh::new("floor", PrimClass::Support);
    for x in -4..4 {
        for y in -4..4 {
            floor.square_z(x as f32 + 0.5, y as f32 + 0.5, 0.0, 0.5);
        }
    }
    let mut walls = Mesh::new("ceiling", PrimClass::Environment);
    walls.square_z(0.0, 0.0, 3.0, 4.0);
    vec![
        floor,
        walls,
        sphere("pillar", PrimClass::Synthetic, Vec3::new(1.5, -1.0, 1.0), 0.6, (12, 16), true),
        sphere("ball", PrimClass::Synthetic, Vec3::new(0.0, 0.0, 0.5), 0.5, (10, 14), false),
        sphere("lamp shade", PrimClass::Environment, Vec3::new(-1.0, 1.0, 2.5), 0.3, (6, 8), true),
    ]
}

const MOVING: [usize; 2] = [3, 4];

/// `scene()` with the moving meshes turned and carried to frame `f`.
fn posed(base: &[Mesh], f: u32) -> Vec<Mesh> {
    let mut meshes = base.to_vec();
    let t = f as f32;
    for &i in &MOVING {
        let centre = base[i].positions.iter().copied().sum::<Vec3>() / base[i].positions.len() as f32;
        let turn = Quat::from_axis_angle(Vec3::new(0.3, -0.5, 0.8).normalize(), 0.4 * t);
        let carry = Vec3::new(0.37 * t, -0.21 * t, 0.05 * t);
        for p in &mut meshes[i].positions {
            *p = centre + carry + turn * (*p - centre);
        }
    }
    meshes
}

/// Rays from all over the room, half of them at `target`, a third of them segments.
fn rays(rng: &mut Rng, n: usize, target: Vec3) -> Vec<Ray> {
    (0..n)
        .map(|k| {
            let org = Vec3::new(rng.range(-3.5, 3.5), rng.range(-3.5, 3.5), rng.range(0.1, 2.9));
            let dir = if k % 2 == 0 { rng.unit() } else { (target + rng.in_ball(0.6) - org).normalize() };
            let mut ray = Ray::new(org, dir);
            ray.tfar = if k % 3 == 0 { rng.range(0.5, 4.0) } else { f32::INFINITY };
            ray
        })
        .collect()
}

fn key(h: Option<Hit>) -> Option<(u32, u32, u32, u32, u32)> {
    h.map(|h| (h.geom_id, h.prim_id, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
}

/// Every answer of `a` and `b` over `rays`: closest hits, hits among the real classes, and
/// occlusion from each class. Returns the count of rays whose answers differ.
fn differences(a: &dyn RayEngine, b: &dyn RayEngine, rays: &[Ray]) -> usize {
    let real = lightdepth::accel::class_bits(&[PrimClass::Support, PrimClass::Environment]);
    let classes = [PrimClass::Support, PrimClass::Environment, PrimClass::Synthetic];
    rays.iter()
        .filter(|r| {
            key(a.intersect(r)) != key(b.intersect(r))
                || key(a.intersect_among(r, real)) != key(b.intersect_among(r, real))
                || classes.iter().any(|&c| a.occluded(r, c) != b.occluded(r, c))
        })
        .count()
}

type Build = fn(&[MeshInput], &[usize]) -> Box<dyn Reposable>;

/// The backends' shot engines behind one face.
trait Reposable: RayEngine {
    fn repose(&mut self, meshes: &[MeshInput]) -> f64;
    fn engine(&self) -> &dyn RayEngine;
}

impl Reposable for EmbreeEngine {
    fn repose(&mut self, meshes: &[MeshInput]) -> f64 {
        EmbreeEngine::repose(self, meshes).expect("embree repose")
    }
    fn engine(&self) -> &dyn RayEngine {
        self
    }
}

impl Reposable for BvhEngine {
    fn repose(&mut self, meshes: &[MeshInput]) -> f64 {
        BvhEngine::repose(self, meshes).expect("bvh repose")
    }
    fn engine(&self) -> &dyn RayEngine {
        self
    }
}

fn backends() -> Vec<(&'static str, Build, Build)> {
    fn embree(m: &[MeshInput], moving: &[usize]) -> Box<dyn Reposable> {
        Box::new(EmbreeEngine::for_shot(m, EmbreeOptions::default(), moving).unwrap())
    }
    fn embree_mask(m: &[MeshInput], moving: &[usize]) -> Box<dyn Reposable> {
        let o = EmbreeOptions { occlusion: OcclusionMode::Mask, ..Default::default() };
        Box::new(EmbreeEngine::for_shot(m, o, moving).unwrap())
    }
    fn bvh(m: &[MeshInput], moving: &[usize]) -> Box<dyn Reposable> {
        Box::new(BvhEngine::for_shot(m, obvhs::BvhBuildParams::medium_build(), moving).unwrap())
    }
    vec![("embree-filter", embree, embree), ("embree-mask", embree_mask, embree_mask), ("bvh", bvh, bvh)]
}

#[test]
fn a_reposed_engine_answers_as_one_built_at_the_frame() {
    let base = scene();
    let mut rng = Rng(0x5eed_f00d);
    for (name, build, _) in backends() {
        let mut shot = build(&inputs(&base), &MOVING);
        for f in 1..=6 {
            let now = posed(&base, f);
            shot.repose(&inputs(&now));
            let fresh = build(&inputs(&now), &MOVING);
            let still = build(&inputs(&now), &[]);
            let ball = &now[MOVING[0]].positions;
            let rays = rays(&mut rng, 20_000, ball.iter().copied().sum::<Vec3>() / ball.len() as f32);
            let hits = rays
                .iter()
                .filter(|r| shot.engine().intersect(r).is_some_and(|h| MOVING.contains(&(h.geom_id as usize))))
                .count();
            assert!(hits > 1_000, "{name}, frame {f}: only {hits} rays hit the moving meshes");
            assert_eq!(differences(shot.engine(), fresh.engine(), &rays), 0, "{name}, frame {f}: reposed ≠ fresh");
            // A still engine's single tree may break a tie (a ray through a shared edge) the
            // other way; nothing else differs.
            let d = differences(shot.engine(), still.engine(), &rays);
            assert!(d <= rays.len() / 1000, "{name}, frame {f}: {d} rays differ from a still engine");
        }
    }
}

/// A moving mesh whose triangles change (shrunk to nothing, grown back, re-indexed) is rebuilt in
/// full, and still answers as a fresh build.
#[test]
fn a_mesh_that_changes_shape_is_rebuilt() {
    let base = scene();
    let mut rng = Rng(0xbad_5eed);
    for (name, build, _) in backends() {
        let mut shot = build(&inputs(&base), &MOVING);
        let mut gone = posed(&base, 2);
        for p in &mut gone[3].positions {
            *p = Vec3::new(0.1, 0.2, 0.3);
        }
        let mut fewer = posed(&base, 3);
        fewer[4].indices.truncate(20);
        for frame in [gone, posed(&base, 1), fewer, posed(&base, 4)] {
            shot.repose(&inputs(&frame));
            let fresh = build(&inputs(&frame), &MOVING);
            assert_eq!(
                differences(shot.engine(), fresh.engine(), &rays(&mut rng, 5_000, Vec3::new(0.5, 0.0, 0.5))),
                0,
                "{name}"
            );
        }
    }
}
