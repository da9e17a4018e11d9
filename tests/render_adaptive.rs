//! Adaptive sampling (`[render] noise_threshold`): a pixel that stops early holds exactly the
//! samples a fixed render of that many samples gives it; decisions depend on the pixel alone
//! (thread count and regions change nothing); the photographed floor, which the control variate
//! reproduces without noise, stops at the minimum; and for the same number of samples the image
//! is closer to the converged one than a uniform render.

mod common;

use common::hard_cases::{camera, plain, room, room_map};
use common::*;
use glam::Vec3;
use lightdepth::image::film::{PixelSum, Region};
use lightdepth::map::LightDepthMap;
use lightdepth::output::compare::metrics;
use lightdepth::scene::{AdaptiveSampling, Scene};

/// The hard-case room (support floor, white ball) seen from afar, so that most of the frame is
/// room the map reproduces, or from `near` the ball.
fn room_scene(near: bool) -> (Scene, LightDepthMap) {
    let at = if near { Vec3::new(-0.6, -0.5, 0.8) } else { Vec3::new(-1.6, -1.4, 1.3) };
    let sc = scene(&(room("", Vec3::ZERO) + &camera(at, Vec3::new(0.3, 0.2, 0.2))));
    let map = room_map(Vec3::new(0.0, 0.0, 1.2), Vec3::ZERO, plain);
    (sc, map)
}

fn render_with(
    sc: &Scene,
    map: &LightDepthMap,
    spp: u32,
    adaptive: Option<AdaptiveSampling>,
    threads: usize,
    region: Option<Region>,
) -> Vec<PixelSum> {
    let s = Setup { spp, adaptive, threads, region, ..Setup::default() };
    let r = render_scene(sc, Some(map), &s);
    assert_all_finite(&r, "adaptive room");
    assert_eq!(r.film.adaptive, adaptive.is_some());
    r.film.pixels
}

const ADAPTIVE: AdaptiveSampling = AdaptiveSampling { threshold: 0.02, min_spp: 16 };

#[test]
fn a_pixel_that_stops_early_holds_a_fixed_render_of_its_samples() {
    let (sc, map) = room_scene(false);
    let adaptive = render_with(&sc, &map, 64, Some(ADAPTIVE), 2, None);
    // The pass plan is 1, 1, 2, 4, 8, 16, 16, 16: with 16 as the minimum a pixel stops at 16,
    // 32, 48 or 64 samples, and the fixed renders of those counts share its first passes.
    let mut counts = std::collections::BTreeMap::new();
    for spp in [16u32, 32, 48, 64] {
        let fixed = render_with(&sc, &map, spp, None, 2, None);
        for (a, f) in adaptive.iter().zip(&fixed) {
            if a.samples == spp {
                assert_eq!(a.radiance, f.radiance, "{spp} samples");
                assert_eq!(
                    (a.alpha, a.depth, a.normal, a.albedo, a.shadow, a.plate),
                    (f.alpha, f.depth, f.normal, f.albedo, f.shadow, f.plate)
                );
                *counts.entry(spp).or_insert(0) += 1;
            }
        }
    }
    assert_eq!(counts.values().sum::<usize>(), adaptive.len(), "every pixel stopped at a pass boundary: {counts:?}");
    // The threshold splits the frame: some pixels stop at the minimum, some take everything.
    assert!(counts.get(&16).is_some_and(|&n| n > adaptive.len() / 4), "{counts:?}");
    assert!(counts.get(&64).is_some_and(|&n| n > 0), "{counts:?}");
}

#[test]
fn decisions_depend_on_the_pixel_only() {
    let (sc, map) = room_scene(false);
    let two = render_with(&sc, &map, 64, Some(ADAPTIVE), 2, None);
    let one = render_with(&sc, &map, 64, Some(ADAPTIVE), 1, None);
    assert!(one == two, "1 and 2 threads differ");
    let region = Region { x0: 10, y0: 6, x1: 30, y1: 20 };
    let part = render_with(&sc, &map, 64, Some(ADAPTIVE), 2, Some(region));
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let p = part[((y - region.y0) * region.width() + (x - region.x0)) as usize];
            assert!(p == two[(y * 48 + x) as usize], "region pixel ({x}, {y}) differs from the full frame's");
        }
    }
}

#[test]
fn the_unshadowed_floor_stops_at_the_minimum_and_the_ball_takes_more() {
    let (sc, map) = room_scene(true);
    let a = render_with(&sc, &map, 64, Some(ADAPTIVE), 2, None);
    let fixed = render_with(&sc, &map, 64, None, 2, None);
    let (mut floor, mut floor_min, mut ball, mut ball_more) = (0, 0, 0, 0);
    for (p, f) in a.iter().zip(&fixed) {
        let fm = f.mean();
        if fm.alpha == 0.0 && fm.shadow == 1.0 {
            // Nothing synthetic in the way: the control variate gives M exactly, no noise.
            floor += 1;
            floor_min += (p.samples == ADAPTIVE.min_spp) as u32;
        } else if fm.alpha == 1.0 {
            ball += 1;
            ball_more += (p.samples > ADAPTIVE.min_spp) as u32;
        }
    }
    // Nearly all of them: pixels on the floor's edges with the walls mix two surfaces within the
    // filter's footprint, which is noise the threshold rightly spends samples on.
    assert!(
        floor > 100 && floor_min * 100 >= floor * 95,
        "unshadowed room pixels at the minimum: {floor_min} of {floor}"
    );
    assert!(ball > 20 && ball_more * 2 > ball, "ball pixels past the minimum: {ball_more} of {ball}");
}

#[test]
fn for_the_same_samples_adaptive_is_closer_to_converged() {
    let (sc, map) = room_scene(false);
    let reference: Vec<Vec3> = render_with(&sc, &map, 1024, None, 2, None).iter().map(|p| p.mean().radiance).collect();
    let adaptive = render_with(&sc, &map, 256, Some(AdaptiveSampling { threshold: 0.01, min_spp: 16 }), 2, None);
    let total: u32 = adaptive.iter().map(|p| p.samples).sum();
    // A uniform render with at least as many samples in all.
    let uniform_spp = total.div_ceil(adaptive.len() as u32);
    let uniform: Vec<Vec3> =
        render_with(&sc, &map, uniform_spp, None, 2, None).iter().map(|p| p.mean().radiance).collect();
    let adaptive: Vec<Vec3> = adaptive.iter().map(|p| p.mean().radiance).collect();
    let all = vec![true; reference.len()];
    let (ea, eu) = (metrics(&adaptive, &reference, &all).rel_mse, metrics(&uniform, &reference, &all).rel_mse);
    eprintln!("{total} samples adaptive: relMSE {ea:.3e}; {uniform_spp} spp uniform: relMSE {eu:.3e}");
    assert!(ea < 0.8 * eu, "adaptive relMSE {ea} against uniform {eu} at {uniform_spp} spp");
}
