//! Resumed renders (`lightdepth render --resume`): a render that goes on from the film an
//! earlier one left, stopped in the middle of a pass or finished with fewer samples per pixel,
//! gives the film a single render gives, bit for bit, with fixed and adaptive sampling and for
//! any thread count.

mod common;

use common::hard_cases::{camera, plain, room, room_map};
use common::*;
use glam::Vec3;
use lightdepth::image::film::{Film, Region};
use lightdepth::map::LightDepthMap;
use lightdepth::render::Start;
use lightdepth::scene::{AdaptiveSampling, Scene};

/// The hard-case room (support floor, white ball) near the ball: a map, E0, support shadows.
fn room_scene() -> (Scene, LightDepthMap) {
    let sc = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-0.6, -0.5, 0.8), Vec3::new(0.3, 0.2, 0.2))));
    let map = room_map(Vec3::new(0.0, 0.0, 1.2), Vec3::ZERO, plain);
    (sc, map)
}

const SIZE: (u32, u32) = (40, 24);

fn render(
    sc: &Scene,
    map: &LightDepthMap,
    spp: u32,
    adaptive: Option<AdaptiveSampling>,
    region: Option<Region>,
    start: Option<Start>,
    threads: usize,
) -> Rendered {
    let s = Setup { spp, adaptive, region, start, threads, size: SIZE, ..Setup::default() };
    let r = render_scene(sc, Some(map), &s);
    assert_all_finite(&r, "resume room");
    r
}

/// The two films hold the same sums, bit for bit (`Debug` prints every float exactly).
fn assert_same(a: &Film, b: &Film, what: &str) {
    assert_eq!(a.pixels.len(), b.pixels.len(), "{what}");
    for (i, (p, q)) in a.pixels.iter().zip(&b.pixels).enumerate() {
        assert_eq!(format!("{p:?}"), format!("{q:?}"), "{what}: pixel {i}");
    }
}

/// The film of a render stopped in the middle of the pass that ends at `high` samples: the rows
/// above `rows` have finished it, the others hold `low` samples (an interrupt is checked before
/// each row, so this is what one leaves). Made from a full render of `low` samples and a region
/// render of the first rows at `high`, which renders exactly the pixels it has in the full
/// frame.
fn stopped_mid_pass(
    sc: &Scene,
    map: &LightDepthMap,
    low: u32,
    high: u32,
    rows: u32,
    adaptive: Option<AdaptiveSampling>,
) -> Start {
    let mut full = render(sc, map, low, adaptive, None, None, 2);
    let top = render(sc, map, high, adaptive, Some(Region { x0: 0, y0: 0, x1: SIZE.0, y1: rows }), None, 2);
    let n = top.film.pixels.len();
    full.film.pixels[..n].copy_from_slice(&top.film.pixels);
    full.rays[..n].copy_from_slice(&top.rays);
    let (min, max) = full.film.sample_range();
    assert!(min < max, "the film should hold two sample counts: {min}..{max}");
    Start { film: full.film, rays: full.rays }
}

#[test]
fn a_render_stopped_in_a_pass_and_resumed_is_the_single_render() {
    let (sc, map) = room_scene();
    let single = render(&sc, &map, 48, None, None, None, 2);
    // Stopped in the pass from 16 to 32 samples, resumed to 48, on two threads and on one.
    let start = stopped_mid_pass(&sc, &map, 16, 32, 9, None);
    for threads in [2, 1] {
        let resumed = render(&sc, &map, 48, None, None, Some(start.clone()), threads);
        assert_same(&resumed.film, &single.film, &format!("resumed on {threads} threads"));
        assert!(
            resumed.counters.closest_rays < single.counters.closest_rays * 3 / 4,
            "the samples it had were taken again"
        );
    }
    // A region is resumed as its own film.
    let region = Region { x0: 5, y0: 3, x1: 30, y1: 20 };
    let single_region = render(&sc, &map, 48, None, Some(region), None, 2);
    let part = render(&sc, &map, 16, None, Some(region), None, 2);
    let resumed = render(&sc, &map, 48, None, Some(region), Some(Start { film: part.film, rays: part.rays }), 2);
    assert_same(&resumed.film, &single_region.film, "resumed region");
}

#[test]
fn a_finished_render_goes_on_to_more_samples() {
    let (sc, map) = room_scene();
    let single = render(&sc, &map, 64, None, None, None, 2);
    // 20 and 37 are not pass ends: the pass they stop in is finished in smaller packets.
    for had in [1u32, 8, 16, 20, 37, 48] {
        let first = render(&sc, &map, had, None, None, None, 2);
        let traced = first.counters.closest_rays;
        let more = render(&sc, &map, 64, None, None, Some(Start { film: first.film, rays: first.rays }), 2);
        assert_same(&more.film, &single.film, &format!("{had} then 64 samples per pixel"));
        // The samples it had were not taken again: the two renders traced the single one's rays.
        assert_eq!(traced + more.counters.closest_rays, single.counters.closest_rays, "{had} then 64");
    }
    // The same film resumed by a render that has nothing left to do is unchanged.
    let again =
        render(&sc, &map, 64, None, None, Some(Start { film: single.film.clone(), rays: single.rays.clone() }), 2);
    assert_same(&again.film, &single.film, "64 then 64");
    assert_eq!(again.counters.closest_rays + again.counters.shadow_rays, 0);
}

#[test]
fn an_adaptive_render_resumes_to_the_same_decisions() {
    let (sc, map) = room_scene();
    let a = Some(AdaptiveSampling { threshold: 0.02, min_spp: 16 });
    let single = render(&sc, &map, 128, a, None, None, 2);
    let (min, max) = single.film.sample_range();
    assert!(min < max, "some pixels should stop early: {min}..{max}");
    let start = stopped_mid_pass(&sc, &map, 48, 64, 13, a);
    let resumed = render(&sc, &map, 128, a, None, Some(start), 2);
    assert_same(&resumed.film, &single.film, "adaptive, stopped in a pass");
    // 40 ends inside the pass from 32 to 48: the noise is tested at 48 next, as in the single
    // render, not at 40.
    for had in [32, 40] {
        let first = render(&sc, &map, had, a, None, None, 2);
        let more = render(&sc, &map, 128, a, None, Some(Start { film: first.film, rays: first.rays }), 2);
        assert_same(&more.film, &single.film, &format!("adaptive, {had} then 128"));
    }
    // A stricter rule goes on to the single render of that rule: a lower threshold, a higher
    // minimum, or none.
    let strict = Some(AdaptiveSampling { threshold: 0.01, min_spp: 32 });
    for (rule, what) in [(strict, "stricter"), (None, "none")] {
        let single = render(&sc, &map, 128, rule, None, None, 2);
        let first = render(&sc, &map, 64, a, None, None, 2);
        let mut more = render(&sc, &map, 128, rule, None, Some(Start { film: first.film, rays: first.rays }), 2);
        if rule.is_none() {
            // The squared luminances are summed under adaptive sampling only (for its noise
            // test; they are not written): the earlier render's stay in the film.
            more.film.pixels.iter_mut().for_each(|p| p.lum2 = 0.0);
        }
        assert_same(&more.film, &single.film, &format!("adaptive 0.02 then {what}"));
    }
}

/// The ID mattes' per-mesh sample counts go on with the sums.
#[test]
fn id_counts_resume_with_the_sums() {
    let (sc, map) = room_scene();
    let setup = |spp: u32, region: Option<Region>, start: Option<Start>| Setup {
        spp,
        region,
        start,
        size: SIZE,
        cryptomatte: true,
        ..Setup::default()
    };
    let single = render_scene(&sc, Some(&map), &setup(32, None, None));
    assert_eq!(single.film.ids.len(), single.film.pixels.len());
    assert!(single.film.ids.iter().any(|c| c.ids[1] != 0), "some pixel should see two meshes");
    let mut low = render_scene(&sc, Some(&map), &setup(16, None, None));
    let top = render_scene(&sc, Some(&map), &setup(32, Some(Region { x0: 0, y0: 0, x1: SIZE.0, y1: 7 }), None));
    let n = top.film.pixels.len();
    low.film.pixels[..n].copy_from_slice(&top.film.pixels);
    low.film.ids[..n].copy_from_slice(&top.film.ids);
    low.rays[..n].copy_from_slice(&top.rays);
    let resumed = render_scene(&sc, Some(&map), &setup(32, None, Some(Start { film: low.film, rays: low.rays })));
    assert_same(&resumed.film, &single.film, "with ID counts");
    assert_eq!(resumed.film.ids, single.film.ids);
    // Without the mattes the film keeps no counts.
    let plain = render(&sc, &map, 4, None, None, None, 2);
    assert!(plain.film.ids.is_empty());
}
