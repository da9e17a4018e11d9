//! Bad and edge-case input: empty scenes, degenerate triangles, NaN/Inf vertices, indices out
//! of range, bad rays. Errors must name the mesh and the first bad element; nothing may panic.

mod accel_common;

use accel_common::{Mesh, engines, inputs};
use glam::Vec3;
use lightdepth::accel::{AccelError, AccelKind, BvhEngine, EmbreeEngine, MeshInput, build_engine};
use lightdepth::core::ray::Ray;
use lightdepth::core::visibility::PrimClass;

fn both_errors(meshes: &[MeshInput]) -> [String; 2] {
    let e = EmbreeEngine::new(meshes).err().expect("embree must reject this input");
    let b = BvhEngine::new(meshes).err().expect("bvh must reject this input");
    [e.to_string(), b.to_string()]
}

fn probe_rays() -> Vec<Ray> {
    let mut v = vec![
        Ray::new(Vec3::ZERO, Vec3::Z),
        Ray::new(Vec3::new(0.2, 0.1, -5.0), Vec3::Z),
        Ray::new(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z),
    ];
    for i in 0..50 {
        let a = i as f32 * 0.7;
        v.push(Ray::new(Vec3::new(a.cos(), a.sin(), -3.0), Vec3::new(-a.cos(), -a.sin(), 3.0)));
    }
    v
}

#[test]
fn empty_scenes_hit_nothing() {
    let no_tris = Mesh::new("empty", PrimClass::Synthetic);
    let mut only_degenerate = Mesh::new("only degenerate", PrimClass::Support);
    only_degenerate.tri(Vec3::ZERO, Vec3::X, Vec3::X * 2.0); // collinear
    only_degenerate.positions.push(Vec3::Y);
    only_degenerate.indices.push([3, 3, 0]); // repeated index
    for scene in [vec![], vec![no_tris.clone()], vec![no_tris, only_degenerate]] {
        for (name, engine) in engines(&scene) {
            for r in probe_rays() {
                assert!(engine.intersect(&r).is_none(), "{name}");
                for c in PrimClass::ALL {
                    assert!(!engine.occluded(&r, c), "{name}");
                }
            }
        }
        let inp = inputs(&scene);
        assert_eq!(EmbreeEngine::new(&inp).unwrap().build_stats().triangles, 0);
        assert_eq!(BvhEngine::new(&inp).unwrap().build_stats().triangles, 0);
    }
}

#[test]
fn degenerate_triangles_are_skipped_counted_and_ids_kept() {
    let mut m = Mesh::new("mixed", PrimClass::Synthetic);
    m.tri(Vec3::ZERO, Vec3::X, Vec3::X * 3.0); // 0: collinear, zero area
    m.tri(Vec3::new(-1.0, -1.0, 1.0), Vec3::new(1.0, -1.0, 1.0), Vec3::new(0.0, 1.0, 1.0)); // 1: good
    m.tri(Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.0, 0.0, 2.0), Vec3::new(1.0, 0.0, 2.0)); // 2: repeated point
    m.indices.push([4, 4, 5]); // 3: repeated index
    m.tri(Vec3::new(-1.0, -1.0, 3.0), Vec3::new(1.0, -1.0, 3.0), Vec3::new(0.0, 1.0, 3.0)); // 4: good
    let mut empty_first = Mesh::new("nothing", PrimClass::Support);
    empty_first.tri(Vec3::ONE, Vec3::ONE, Vec3::ONE);
    // Mesh 0 has no valid triangle at all: geometry ids must still be input indices.
    let scene = vec![empty_first, m];
    let inp = inputs(&scene);
    let es = EmbreeEngine::new(&inp).unwrap().build_stats();
    let bs = BvhEngine::new(&inp).unwrap().build_stats();
    assert_eq!((es.triangles, es.degenerate_skipped), (2, 4), "{es:?}");
    assert_eq!((bs.triangles, bs.degenerate_skipped), (2, 4), "{bs:?}");
    for (name, engine) in engines(&scene) {
        let h = engine.intersect(&Ray::new(Vec3::new(0.0, 0.0, 0.5), Vec3::Z)).expect(name);
        assert_eq!((h.geom_id, h.prim_id), (1, 1), "{name}");
        let mut r = Ray::new(Vec3::new(0.0, 0.0, 1.5), Vec3::Z);
        let h = engine.intersect(&r).expect(name);
        assert_eq!((h.geom_id, h.prim_id), (1, 4), "{name}");
        r.tfar = 2.0;
        assert!(engine.occluded(&r, PrimClass::Support), "{name}");
        r.tfar = 1.0;
        assert!(!engine.occluded(&r, PrimClass::Support), "{name}: the degenerate triangle at z = 2 blocks");
    }
}

#[test]
fn non_finite_vertices_are_rejected_with_mesh_and_index() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let good = Mesh {
            name: "ok".into(),
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            indices: vec![[0, 1, 2]],
            class: PrimClass::Support,
        };
        let mut m = Mesh::new("teapot lid", PrimClass::Synthetic);
        m.positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, bad, 0.0), Vec3::new(bad, 0.0, 0.0)];
        m.indices = vec![[0, 1, 2]]; // the bad vertices are not even referenced: still rejected
        let scene = vec![good, m];
        for msg in both_errors(&inputs(&scene)) {
            assert!(msg.contains("teapot lid") && msg.contains("vertex 3"), "{msg}");
        }
        let e = BvhEngine::new(&inputs(&scene)).err().unwrap();
        assert!(matches!(e, AccelError::NonFiniteVertex { vertex: 3, .. }), "{e:?}");
    }
}

#[test]
fn out_of_range_indices_are_rejected_with_mesh_and_triangle() {
    let mut m = Mesh::new("floor", PrimClass::Support);
    m.square_z(0.0, 0.0, 0.0, 1.0);
    m.indices.push([0, 1, 2]);
    m.indices.push([0, 4, 1]); // triangle 3: vertex 4 does not exist
    m.indices.push([0, u32::MAX, 1]);
    for msg in both_errors(&inputs(&[m])) {
        assert!(msg.contains("floor") && msg.contains("triangle 3") && msg.contains("vertex 4"), "{msg}");
    }
}

#[test]
fn bad_rays_do_not_panic() {
    let mut m = Mesh::new("quad", PrimClass::Synthetic);
    m.square_z(0.0, 0.0, 1.0, 1.0);
    let scene = vec![m];
    let nan = f32::NAN;
    let rays = [
        Ray::new(Vec3::new(nan, 0.0, 0.0), Vec3::Z),
        Ray::new(Vec3::ZERO, Vec3::new(nan, nan, nan)),
        Ray::new(Vec3::ZERO, Vec3::ZERO),
        Ray { org: Vec3::ZERO, dir: Vec3::Z, tnear: 2.0, tfar: 1.0 },
        Ray { org: Vec3::ZERO, dir: Vec3::Z, tnear: nan, tfar: nan },
        Ray::new(Vec3::splat(f32::INFINITY), -Vec3::Z),
        Ray::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 1e-30)),
    ];
    for (name, engine) in engines(&scene) {
        for r in &rays {
            let h = engine.intersect(r);
            let _ = engine.occluded(r, PrimClass::Synthetic);
            // A zero or NaN direction, an empty interval or a NaN interval hits nothing.
            if r.dir == Vec3::ZERO || r.dir.is_nan() || r.org.is_nan() || !(r.tnear <= r.tfar) {
                assert!(h.is_none(), "{name}: {r:?} -> {h:?}");
            }
        }
        // A tiny but valid direction still hits (t is in units of dir).
        let h = engine.intersect(&rays[6]).unwrap_or_else(|| panic!("{name}: tiny direction"));
        assert!((h.t - 1e30).abs() < 1e25, "{name}: {}", h.t);
    }
}

#[test]
fn axis_aligned_and_negative_zero_directions() {
    // Rays exactly along axes, with -0.0 components, skimming a box from inside.
    let mut m = Mesh::new("box", PrimClass::Synthetic);
    let h = 1.0;
    for z in [-h, h] {
        m.square_z(0.0, 0.0, z, h);
    }
    let scene = vec![m];
    for (name, engine) in engines(&scene) {
        for d in [Vec3::new(0.0, 0.0, 1.0), Vec3::new(-0.0, -0.0, 1.0), Vec3::new(-0.0, 0.0, -1.0)] {
            for o in [Vec3::ZERO, Vec3::new(0.999, -0.999, 0.0), Vec3::new(-0.5, 0.0, 0.99)] {
                let hit = engine.intersect(&Ray::new(o, d)).unwrap_or_else(|| panic!("{name}: {o} {d}"));
                assert!((o.z + hit.t * d.z).abs() > 0.999, "{name}");
            }
        }
    }
}

#[test]
fn build_engine_dispatches_on_kind() {
    let mut m = Mesh::new("quad", PrimClass::Synthetic);
    m.square_z(0.0, 0.0, 1.0, 1.0);
    for kind in [AccelKind::Embree, AccelKind::Bvh] {
        let e = build_engine(kind, &inputs(std::slice::from_ref(&m))).unwrap();
        assert!(e.intersect(&Ray::new(Vec3::ZERO, Vec3::Z)).is_some(), "{}", kind.name());
    }
}
