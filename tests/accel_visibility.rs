//! The visibility table, cell by cell, on every backend; closest hits see every class.

mod accel_common;

use accel_common::{Mesh, engines};
use glam::Vec3;
use lightdepth::core::ray::Ray;
use lightdepth::core::visibility::{PrimClass, blocks};

/// Scene of one cell: the origin's own surface at z = 0 (class `origin`), a blocker square at
/// z = 1 (class `hit`), and an environment square at z = 2 on which the light point lies.
fn cell_scene(origin: PrimClass, hit: PrimClass) -> Vec<Mesh> {
    let mut own = Mesh::new("origin surface", origin);
    own.square_z(0.0, 0.0, 0.0, 1.0);
    let mut blocker = Mesh::new("blocker", hit);
    blocker.square_z(0.0, 0.0, 1.0, 0.5);
    let mut env = Mesh::new("environment", PrimClass::Environment);
    env.square_z(0.0, 0.0, 2.0, 3.0);
    vec![own, blocker, env]
}

const ORIGINS: [PrimClass; 2] = [PrimClass::Synthetic, PrimClass::Support];

#[test]
fn every_cell_of_the_table() {
    for origin in ORIGINS {
        for hit in PrimClass::ALL {
            let scene = cell_scene(origin, hit);
            for (name, engine) in engines(&scene) {
                let from = Vec3::new(0.1, -0.05, 1e-3);
                let light = Vec3::new(0.15, 0.1, 2.0);
                // Through the blocker, to the light on the environment square, stopped short.
                let through = Ray::segment(from, light, 1e-3);
                assert_eq!(
                    engine.occluded(&through, origin),
                    blocks(origin, hit),
                    "{name}: origin {origin}, blocker {hit}"
                );
                // Missing the blocker (it is 0.5 wide): only the environment square lies ahead,
                // and environment passes.
                let beside = Ray::segment(from, Vec3::new(1.9, 0.0, 2.0), 1e-3);
                assert!(!engine.occluded(&beside, origin), "{name}: origin {origin}, beside the {hit} blocker");
                // The segment stops short of the blocker: never blocked.
                let short = Ray::segment(from, Vec3::new(0.15, 0.1, 0.9), 1e-3);
                assert!(!engine.occluded(&short, origin), "{name}: origin {origin}, short of the {hit} blocker");
                // Closest hit sees every class: the blocker, at the right t.
                let h = engine.intersect(&Ray::new(from, Vec3::Z)).unwrap_or_else(|| panic!("{name}: no hit"));
                assert_eq!(h.geom_id, 1, "{name}: closest hit on class {hit}");
                assert!((h.t - (1.0 - 1e-3)).abs() < 1e-6, "{name}: t = {}", h.t);
            }
        }
    }
}

#[test]
fn environment_never_blocks_even_across_the_whole_segment() {
    // A segment crossing an environment wall and ending on another: passes from both origins.
    let mut wall = Mesh::new("env wall", PrimClass::Environment);
    wall.square_z(0.0, 0.0, 1.0, 5.0);
    let mut far = Mesh::new("env far", PrimClass::Environment);
    far.square_z(0.0, 0.0, 3.0, 5.0);
    let scene = vec![wall, far];
    for (name, engine) in engines(&scene) {
        for origin in PrimClass::ALL {
            let r = Ray::segment(Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), 0.0);
            assert!(!engine.occluded(&r, origin), "{name}: {origin}");
            assert!(engine.intersect(&Ray::new(Vec3::ZERO, Vec3::Z)).is_some(), "{name}");
        }
    }
}

#[test]
fn synthetic_point_lit_by_a_patch_of_its_support_floor() {
    // A light reconstructed on the floor lies on the floor mesh. The shadow ray from a
    // synthetic sphere point to it must stop short, or the emitting floor itself blocks it.
    let mut floor = Mesh::new("floor", PrimClass::Support);
    floor.square_z(0.0, 0.0, 0.0, 10.0);
    let mut sphere = Mesh::new("ball", PrimClass::Synthetic);
    // A small closed octahedron at height 1 standing in for the sphere.
    let c = Vec3::new(0.0, 0.0, 1.0);
    let [px, nx, py, ny, pz, nz] = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z].map(|d| c + d * 0.3);
    for (a, b) in [(px, py), (py, nx), (nx, ny), (ny, px)] {
        sphere.tri(a, b, pz);
        sphere.tri(b, a, nz);
    }
    let scene = vec![floor, sphere];
    // A point on the lower part of the ball, facing down and sideways.
    let p = c + Vec3::new(0.2, 0.0, -0.1 - 1e-3);
    // Light points on the floor, the kind a half-float depth puts a hair above or below it.
    for (name, engine) in engines(&scene) {
        for (i, dz) in [0.0f32, 1e-4, -1e-4].into_iter().enumerate() {
            let light = Vec3::new(2.0 + i as f32, 0.5, dz);
            let shortened = Ray::segment(p, light, 1e-3);
            assert!(!engine.occluded(&shortened, PrimClass::Synthetic), "{name}: light {light}");
        }
        // A light point under the floor (depth too long) is blocked by the floor for a synthetic
        // origin (support blocks synthetic points) but not for a support origin.
        let below = Ray::segment(p, Vec3::new(2.0, 0.5, -0.05), 1e-3);
        assert!(engine.occluded(&below, PrimClass::Synthetic), "{name}");
        assert!(!engine.occluded(&below, PrimClass::Support), "{name}");
        // A floor point under the ball is in its shadow for a light straight above.
        let floor_pt = Vec3::new(0.0, 0.0, 1e-4);
        let up = Ray::segment(floor_pt, Vec3::new(0.0, 0.0, 5.0), 1e-3);
        assert!(engine.occluded(&up, PrimClass::Support), "{name}");
    }
}

#[test]
fn hit_convention_barycentrics_and_normal() {
    let mut m = Mesh::new("tri", PrimClass::Synthetic);
    let (v0, v1, v2) = (Vec3::new(-1.0, -1.0, 2.0), Vec3::new(2.0, -0.5, 2.5), Vec3::new(0.0, 1.5, 1.5));
    m.tri(v0, v1, v2);
    let scene = vec![m];
    for (name, engine) in engines(&scene) {
        let target = v0 * 0.2 + v1 * 0.5 + v2 * 0.3;
        let org = Vec3::new(0.1, 0.2, -1.0);
        let h = engine.intersect(&Ray::new(org, target - org)).unwrap_or_else(|| panic!("{name}"));
        assert_eq!((h.geom_id, h.prim_id), (0, 0), "{name}");
        assert!((h.u - 0.5).abs() < 1e-5 && (h.v - 0.3).abs() < 1e-5, "{name}: u {} v {}", h.u, h.v);
        assert!((h.t - 1.0).abs() < 1e-5, "{name}: t {}", h.t);
        // ng = (v1 - v0) × (v2 - v0), unnormalized: exact on the BVH, to rounding on Embree.
        let want = (v1 - v0).cross(v2 - v0);
        assert!((h.ng - want).length() <= 1e-6 * want.length(), "{name}: ng {} vs {want}", h.ng);
        // Back side: same normal (geometric, not flipped), no culling.
        let back = Ray::new(target * 2.0 - org, org - target);
        let hb = engine.intersect(&back).unwrap_or_else(|| panic!("{name}: back face"));
        assert_eq!(hb.ng, h.ng, "{name}");
        // tnear/tfar bound the hit.
        let mut r = Ray::new(org, target - org);
        r.tfar = 0.99;
        assert!(engine.intersect(&r).is_none(), "{name}: tfar");
        assert!(!engine.occluded(&r, PrimClass::Support), "{name}: tfar occlusion");
        r.tfar = f32::INFINITY;
        r.tnear = 1.01;
        assert!(engine.intersect(&r).is_none(), "{name}: tnear");
        assert!(!engine.occluded(&r, PrimClass::Support), "{name}: tnear occlusion");
    }
}

#[test]
fn occlusion_looks_past_passing_hits_to_a_blocker_behind() {
    // From a support point: a support sheet (passes) in front of a synthetic blocker (blocks).
    let mut sheet = Mesh::new("support sheet", PrimClass::Support);
    for k in 0..20 {
        sheet.square_z(0.0, 0.0, 0.5 + k as f32 * 0.01, 2.0);
    }
    let mut env = Mesh::new("env", PrimClass::Environment);
    env.square_z(0.0, 0.0, 0.4, 2.0);
    let mut blocker = Mesh::new("synthetic", PrimClass::Synthetic);
    blocker.square_z(0.0, 0.0, 1.5, 0.5);
    let scene = vec![env, sheet, blocker];
    for (name, engine) in engines(&scene) {
        let r = Ray::segment(Vec3::ZERO, Vec3::new(0.0, 0.1, 3.0), 1e-3);
        assert!(engine.occluded(&r, PrimClass::Support), "{name}");
        let r2 = Ray::segment(Vec3::ZERO, Vec3::new(1.9, 0.1, 3.0), 1e-3);
        assert!(!engine.occluded(&r2, PrimClass::Support), "{name}: beside the blocker");
        assert!(engine.occluded(&r2, PrimClass::Synthetic), "{name}: support blocks synthetic");
    }
}
