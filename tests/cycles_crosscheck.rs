//! The plain path tracer against an independent renderer: lightdepth's `full` mode captures the
//! Blender 5 fixture room (tests/fixtures/blender5/make_room.py, modelled identically below) as a
//! panorama, compared with the panorama Cycles rendered of it. Cycles used 32 samples and a
//! Principled BSDF at roughness 1 (not exactly Lambertian), so the check is on means over
//! regions, not on pixels.

mod common;

use common::*;
use glam::Vec3;
use lightdepth::image::film::Region;
use lightdepth::map::{LightDepthMap, MapSpec};
use lightdepth::method::integrator::Options;
use lightdepth::scene::Lighting;

const ROOM: &str = r#"
[materials.floor]
type = "diffuse"
albedo = [0.3, 0.35, 0.4]
[materials.ceil]
type = "diffuse"
albedo = 0.8
[materials.back]
type = "diffuse"
albedo = [0.2, 0.5, 0.25]
[materials.wall]
type = "diffuse"
albedo = [0.7, 0.7, 0.6]
[materials.lamp]
type = "emissive"
radiance = 20.0
albedo = 1.0

[[mesh]]
material = "floor"
shape = "quad"
corners = [[-2.0, -1.6, 0.0], [2.0, -1.6, 0.0], [2.0, 1.6, 0.0], [-2.0, 1.6, 0.0]]
[[mesh]]
material = "ceil"
shape = "quad"
corners = [[-2.0, -1.6, 2.4], [-2.0, 1.6, 2.4], [2.0, 1.6, 2.4], [2.0, -1.6, 2.4]]
[[mesh]]
material = "back"
shape = "quad"
corners = [[-2.0, 1.6, 0.0], [2.0, 1.6, 0.0], [2.0, 1.6, 2.4], [-2.0, 1.6, 2.4]]
[[mesh]]
material = "wall"
shape = "quad"
corners = [[2.0, -1.6, 0.0], [-2.0, -1.6, 0.0], [-2.0, -1.6, 2.4], [2.0, -1.6, 2.4]]
[[mesh]]
material = "wall"
shape = "quad"
corners = [[-2.0, -1.6, 0.0], [-2.0, 1.6, 0.0], [-2.0, 1.6, 2.4], [-2.0, -1.6, 2.4]]
[[mesh]]
material = "wall"
shape = "quad"
corners = [[2.0, 1.6, 0.0], [2.0, -1.6, 0.0], [2.0, -1.6, 2.4], [2.0, 1.6, 2.4]]
[[mesh]]
material = "lamp"
shape = "quad"
corners = [[0.3, -0.3, 2.39], [0.3, 0.3, 2.39], [0.9, 0.3, 2.39], [0.9, -0.3, 2.39]]

[[camera]]
type = "equirect"
position = [0.4, 0.2, 1.5]
"#;

#[test]
fn full_mode_matches_cycles_on_the_fixture_room() {
    let scene = scene(ROOM);
    let (w, h) = (256u32, 128u32);
    let s = Setup {
        spp: 64,
        size: (w, h),
        opts: Options { lighting: Lighting::Full, max_bounces: 12, ..Options::default() },
        // As `capture` does: each pixel integrates its own solid angle only.
        filter: Some(lightdepth::image::filter::FilterSampler::box_filter()),
        ..Setup::default()
    };
    let ours = render_scene(&scene, None, &s);
    assert_all_finite(&ours, "full-mode capture");
    let cycles = LightDepthMap::load(
        &MapSpec::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/blender5/room_rgba_depth_in_alpha.exr")),
        std::path::Path::new("."),
    )
    .unwrap();
    let means = ours.means();
    // Regions of the panorama: the floor (bottom rows), the walls (horizon band), the ceiling
    // (top rows without the lamp), and everything.
    let regions = [
        ("floor", Region { x0: 0, y0: 104, x1: w, y1: h }),
        ("walls", Region { x0: 0, y0: 52, x1: w, y1: 76 }),
        ("all", Region::full(w, h)),
    ];
    let mut results = Vec::new();
    for (name, r) in regions {
        let (mut a, mut b, mut n) = (Vec3::ZERO, Vec3::ZERO, 0.0f32);
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                a += means[(y * w + x) as usize].radiance;
                b += cycles.pixel_radiance(x as usize, y as usize);
                n += 1.0;
            }
        }
        let (a, b) = (a / n, b / n);
        let rel = ((a - b).abs() / b).max_element();
        eprintln!("{name}: lightdepth {a} vs Cycles {b} ({:.1}%)", rel * 100.0);
        results.push((name, rel));
    }
    // Measured: all 1.5%, floor 5.6%, walls 8.0% brighter than Cycles. Cycles' Principled BSDF
    // at roughness 1 is not Lambertian: its dielectric specular layer (F0 = 0.04) takes a few
    // percent of the energy from the diffuse base at every bounce, and the walls are lit mostly
    // by bounces. This is a coarse check (conventions, orientation, factors of π); the
    // pixel-level cross-check is against Mitsuba 3 (scripts/mitsuba_compare.py). Bounds: 10% per
    // region, 3% overall.
    for (name, rel) in results {
        let bound = if name == "all" { 0.03 } else { 0.10 };
        assert!(rel < bound, "{name}: {:.1}% apart", rel * 100.0);
    }
    // And depth: our radial depth (nearest sample in the pixel) against the file's. Depth varies
    // across a pixel (steeply on the floor near the horizon), so the check is on the median and
    // on most pixels. Measured: median 0.72%, 90th percentile 1.5% (the nearest sample sits about
    // half a pixel's depth gradient in front of a pixel average).
    let mut rel: Vec<f32> = (0..(w * h) as usize)
        .map(|i| {
            let zc = cycles.texel(i % w as usize, i / w as usize).depth;
            (means[i].depth - zc).abs() / zc
        })
        .collect();
    rel.sort_by(f32::total_cmp);
    let (median, p90) = (rel[rel.len() / 2], rel[rel.len() * 9 / 10]);
    eprintln!("depth relative difference: median {median:.2e}, 90th percentile {p90:.2e}");
    assert!(median < 1.5e-2 && p90 < 3e-2, "median {median}, p90 {p90}");
}
