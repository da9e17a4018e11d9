//! Engines are immutable after build and queried from many threads; dropping one engine while
//! another is in use elsewhere must not disturb it; the ray thread pool sets FTZ/DAZ everywhere.

mod accel_common;

use std::sync::atomic::{AtomicBool, Ordering};

use accel_common::{Mesh, Rng, inputs};
use glam::Vec3;
use lightdepth::accel::{BvhEngine, EmbreeEngine, RayEngine, flush_denormals_enabled, thread_pool};
use lightdepth::core::ray::{Hit, Ray};
use lightdepth::core::visibility::PrimClass;
use rayon::prelude::*;

fn blob(seed: u64, n: usize) -> Vec<Mesh> {
    let mut rng = Rng(seed);
    let mut syn = Mesh::new("blob", PrimClass::Synthetic);
    let mut sup = Mesh::new("floor", PrimClass::Support);
    sup.square_z(0.0, 0.0, -1.5, 5.0);
    for _ in 0..n {
        let c = rng.in_ball(1.0);
        syn.tri(c, c + rng.unit() * 0.1, c + rng.unit() * 0.1);
    }
    vec![syn, sup]
}

fn rays(n: usize) -> Vec<Ray> {
    let mut rng = Rng(5);
    (0..n)
        .map(|_| {
            let o = rng.unit() * 3.0;
            let mut r = Ray::new(o, rng.in_ball(1.2) - o);
            r.tfar = rng.range(0.5, 2.0);
            r
        })
        .collect()
}

type Answer = (Option<Hit>, bool, bool);

fn answers(engine: &dyn RayEngine, rays: &[Ray]) -> Vec<Answer> {
    rays.iter()
        .map(|r| {
            let mut unbounded = *r;
            unbounded.tfar = f32::INFINITY;
            (
                engine.intersect(&unbounded),
                engine.occluded(r, PrimClass::Synthetic),
                engine.occluded(r, PrimClass::Support),
            )
        })
        .collect()
}

#[test]
fn many_threads_get_the_single_thread_answers() {
    let scene = blob(1, 20_000);
    let inp = inputs(&scene);
    let engines: Vec<Box<dyn RayEngine>> =
        vec![Box::new(EmbreeEngine::new(&inp).unwrap()), Box::new(BvhEngine::new(&inp).unwrap())];
    let rays = rays(20_000);
    for engine in &engines {
        let reference = answers(engine.as_ref(), &rays);
        assert!(reference.iter().filter(|a| a.0.is_some()).count() > 1000);
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|k| {
                    let engine = engine.as_ref();
                    let rays = &rays;
                    s.spawn(move || {
                        // Each thread walks the rays in its own order.
                        let mut out = vec![None; rays.len()];
                        for j in 0..rays.len() {
                            let i = (j * 7919 + k * 104_729) % rays.len();
                            out[i] = Some(answers(engine, &rays[i..i + 1])[0]);
                        }
                        out
                    })
                })
                .collect();
            for h in handles {
                let got = h.join().expect("query thread panicked");
                for (i, g) in got.into_iter().enumerate() {
                    assert_eq!(g.as_ref(), Some(&reference[i]), "ray {i}");
                }
            }
        });
    }
}

#[test]
fn dropping_one_engine_while_another_is_in_use() {
    let scene = blob(2, 10_000);
    let inp = inputs(&scene);
    let kept_embree = EmbreeEngine::new(&inp).unwrap();
    let kept_bvh = BvhEngine::new(&inp).unwrap();
    let rays = rays(5_000);
    let ref_e = answers(&kept_embree, &rays);
    let ref_b = answers(&kept_bvh, &rays);
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..4)
            .map(|k| {
                let (ke, kb, rays, ref_e, ref_b, done) = (&kept_embree, &kept_bvh, &rays, &ref_e, &ref_b, &done);
                s.spawn(move || {
                    let mut rounds = 0;
                    while !done.load(Ordering::Relaxed) || rounds < 2 {
                        let (engine, reference): (&dyn RayEngine, _) =
                            if (k + rounds) % 2 == 0 { (ke, ref_e) } else { (kb, ref_b) };
                        assert_eq!(&answers(engine, rays), reference, "worker {k} round {rounds}");
                        rounds += 1;
                    }
                    rounds
                })
            })
            .collect();
        // Meanwhile: build, use and drop other engines (other devices, other scenes) over and over.
        for i in 0..12 {
            let other = blob(100 + i, 3_000);
            let oi = inputs(&other);
            let e = EmbreeEngine::new(&oi).unwrap();
            let b = BvhEngine::new(&oi).unwrap();
            let mut n = 0;
            for r in &rays[..500] {
                n += e.intersect(r).is_some() as usize + b.intersect(r).is_some() as usize;
            }
            assert!(n > 0);
            drop(e);
            drop(b);
        }
        done.store(true, Ordering::Relaxed);
        for w in workers {
            assert!(w.join().expect("worker panicked") >= 2);
        }
    });
}

#[test]
fn thread_pool_sets_ftz_daz_on_every_worker_and_traces() {
    let pool = thread_pool(3).unwrap();
    assert_eq!(pool.current_num_threads(), 3);
    let flags = pool.broadcast(|_| flush_denormals_enabled());
    assert_eq!(flags, vec![true; 3]);
    // Denormals really are flushed inside the pool.
    let tiny = pool.install(|| std::hint::black_box(1e-30f32) * std::hint::black_box(1e-10f32));
    assert_eq!(tiny, 0.0);
    let all = thread_pool(0).unwrap();
    assert!(all.broadcast(|_| flush_denormals_enabled()).into_iter().all(|f| f));

    let scene = blob(3, 5_000);
    let inp = inputs(&scene);
    let engine = EmbreeEngine::new(&inp).unwrap();
    let bvh = BvhEngine::new(&inp).unwrap();
    let rays = rays(4_000);
    let reference = answers(&engine, &rays);
    let got: Vec<Answer> =
        pool.install(|| rays.par_iter().map(|r| answers(&engine, std::slice::from_ref(r))[0]).collect());
    assert_eq!(got, reference);
    // Hit/miss agree with the BVH inside the pool too (the FTZ mode changes nothing here).
    let b: Vec<bool> = pool.install(|| {
        rays.par_iter()
            .map(|r| {
                let mut u = *r;
                u.tfar = f32::INFINITY;
                bvh.intersect(&u).is_some()
            })
            .collect()
    });
    let mismatches = b.iter().zip(&reference).filter(|(x, y)| **x != y.0.is_some()).count();
    assert!(mismatches * 1000 < rays.len(), "{mismatches}");
    let _ = Vec3::ZERO;
}
