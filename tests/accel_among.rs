//! Closest hits among some classes only (`intersect_among`, `intersect_coherent_among`): every
//! engine must give the hit that an engine built from only those classes' meshes gives, also
//! where a synthetic surface lies on a real one (a carpet on the floor: the plate behind the
//! carpet is the floor, not whatever lies beyond it).

mod accel_common;

use accel_common::{Mesh, Rng, inputs};
use glam::Vec3;
use lightdepth::accel::{ALL_CLASSES, BvhEngine, EmbreeEngine, EmbreeOptions, OcclusionMode, RayEngine, class_bits};
use lightdepth::core::ray::{Hit, Ray};
use lightdepth::core::visibility::PrimClass;

/// A room-like scene: a support floor with a synthetic carpet lying on it, synthetic
/// boxes standing on it, environment walls and ceiling, a support table top.
fn scene() -> Vec<Mesh> {
    let mut floor = Mesh::new("floor", PrimClass::Support);
    floor.square_z(0.0, 0.0, 0.0, 4.0);
    let mut carpet = Mesh::new("carpet", PrimClass::Synthetic);
    // 20 µm above the floor: closer than any step past a hit that is safe from self-hits.
    carpet.square_z(0.5, -0.5, 2e-5, 1.0);
    let mut boxes = Mesh::new("boxes", PrimClass::Synthetic);
    for (cx, cy, h) in [(-1.5, 1.0, 0.6), (1.2, 1.4, 0.3)] {
        // Horizontal slices from just above the floor (only the carpet coincides with it).
        for k in 1..6 {
            boxes.square_z(cx, cy, h * (k as f32 / 5.0), h);
        }
    }
    let mut table = Mesh::new("table", PrimClass::Support);
    table.square_z(-1.0, -1.5, 0.8, 0.7);
    let mut walls = Mesh::new("walls", PrimClass::Environment);
    walls.square_z(0.0, 0.0, 2.5, 4.0);
    for s in [-1.0f32, 1.0] {
        for axis in 0..2 {
            // Vertical walls at ±4 from two triangles each.
            let p = |u: f32, v: f32| if axis == 0 { Vec3::new(4.0 * s, u, v) } else { Vec3::new(u, 4.0 * s, v) };
            walls.tri(p(-4.0, 0.0), p(4.0, 0.0), p(4.0, 2.5));
            walls.tri(p(-4.0, 0.0), p(4.0, 2.5), p(-4.0, 2.5));
        }
    }
    vec![floor, carpet, boxes, table, walls]
}

/// Camera-like rays from above and inside the room, many of them aimed at the carpet.
fn rays(n: usize) -> Vec<Ray> {
    let mut rng = Rng(0x05EE_D0FC_A4E7);
    (0..n)
        .map(|i| {
            let o = Vec3::new(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0), rng.range(0.2, 2.3));
            let target =
                if i % 2 == 0 { Vec3::new(rng.range(-0.5, 1.5), rng.range(-1.5, 0.5), 0.0) } else { o + rng.unit() };
            Ray::new(o, target - o)
        })
        .collect()
}

const SUBSETS: [u32; 7] = [0b001, 0b010, 0b100, 0b011, 0b101, 0b110, 0b111];

/// The meshes of `classes` only, and the original index of each.
fn only(meshes: &[Mesh], classes: u32) -> (Vec<Mesh>, Vec<u32>) {
    meshes
        .iter()
        .enumerate()
        .filter(|(_, m)| classes & (1 << m.class as u32) != 0)
        .map(|(i, m)| (m.clone(), i as u32))
        .unzip()
}

/// `got` is `want`, or (where surfaces coincide) another triangle at the same distance of a
/// class in `classes`.
fn same(got: Option<Hit>, want: Option<Hit>, meshes: &[Mesh], classes: u32) -> bool {
    match (got, want) {
        (None, None) => true,
        (Some(x), Some(y)) => {
            let tie = (x.t - y.t).abs() <= 1e-5 * y.t.abs().max(1.0);
            tie && ((x.geom_id, x.prim_id) == (y.geom_id, y.prim_id)
                || classes & (1 << meshes[x.geom_id as usize].class as u32) != 0)
        }
        _ => false,
    }
}

fn check(name: &str, engine: &dyn RayEngine, meshes: &[Mesh], rays: &[Ray]) {
    for classes in SUBSETS {
        let (sub, ids) = only(meshes, classes);
        let reference = BvhEngine::new(&inputs(&sub)).expect("reference build");
        let mut coherent = vec![None; rays.len()];
        // Batches of 16 as the render traces them, and a ragged tail.
        for (rs, hs) in rays.chunks(16).zip(coherent.chunks_mut(16)) {
            engine.intersect_coherent_among(rs, hs, classes);
        }
        let mut bad = Vec::new();
        for (i, r) in rays.iter().enumerate() {
            let want = reference.intersect(r).map(|h| Hit { geom_id: ids[h.geom_id as usize], ..h });
            let got = engine.intersect_among(r, classes);
            if !same(got, want, meshes, classes) || !same(coherent[i], want, meshes, classes) {
                bad.push(format!("ray {i}: single {got:?}, coherent {:?}, want {want:?}", coherent[i]));
            }
        }
        assert!(
            bad.is_empty(),
            "{name}, classes {classes:03b}: {} of {} rays differ, e.g. {}",
            bad.len(),
            rays.len(),
            bad[0]
        );
    }
}

#[test]
fn among_matches_an_engine_of_only_those_classes() {
    let meshes = scene();
    let inp = inputs(&meshes);
    let rays = rays(4000);
    let mask = EmbreeOptions { occlusion: OcclusionMode::Mask, ..Default::default() };
    check("embree", &EmbreeEngine::new(&inp).unwrap(), &meshes, &rays);
    check("embree-mask", &EmbreeEngine::with_options(&inp, mask).unwrap(), &meshes, &rays);
    check("bvh", &BvhEngine::new(&inp).unwrap(), &meshes, &rays);
    // The carpet really is in the way of these rays: among all classes they hit it.
    let engine = BvhEngine::new(&inp).unwrap();
    let on_carpet =
        rays.iter().filter(|r| engine.intersect_among(r, ALL_CLASSES).is_some_and(|h| h.geom_id == 1)).count();
    assert!(on_carpet > 500, "only {on_carpet} rays hit the carpet");
}

/// An Embree without ray masks steps past the hits of other classes: the same answers wherever
/// no two surfaces of different classes (nearly) coincide (here: the scene without the carpet).
#[test]
fn embree_without_ray_masks_steps_to_the_same_hits() {
    let meshes: Vec<Mesh> = scene().into_iter().filter(|m| m.name != "carpet").collect();
    let opts = EmbreeOptions { no_ray_masks: true, ..Default::default() };
    check("embree-stepping", &EmbreeEngine::with_options(&inputs(&meshes), opts).unwrap(), &meshes, &rays(4000));
}

#[test]
fn class_bits_are_one_bit_per_class() {
    assert_eq!(class_bits(&[]), 0);
    assert_eq!(class_bits(&[PrimClass::Synthetic]), 0b001);
    assert_eq!(class_bits(&[PrimClass::Support, PrimClass::Environment]), 0b110);
    assert_eq!(class_bits(&PrimClass::ALL), ALL_CLASSES);
    assert_eq!(class_bits(&[PrimClass::Support, PrimClass::Support]), 0b010);
}
