//! Correctness of the light-depth path tracer (not speed): white furnace, support surfaces that
//! reproduce the capture, shadows on the side away from the light, backend and thread-count
//! invariance, and stitching of regions.

mod common;

use common::hard_cases::box_depth;
use common::*;
use glam::Vec3;
use lightdepth::accel::AccelKind;
use lightdepth::image::film::Region;
use lightdepth::method::integrator::Options;
use lightdepth::scene::{Lighting, SupportEstimator};

const SPHERE_CAMERA: &str = r#"
[[camera]]
type = "perspective"
position = [0.0, -4.0, 0.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
fov = 30.0
"#;

fn furnace_scene(albedo: f32) -> String {
    format!(
        r#"
[materials.white]
type = "diffuse"
albedo = {albedo}

[[mesh]]
name = "ball"
class = "synthetic"
material = "white"
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 1.0
segments = 96
rings = 48
{SPHERE_CAMERA}"#
    )
}

/// A diffuse sphere in a constant map of infinite depth: each sphere pixel is albedo × map value
/// (convex object, no interreflection); with albedo 1 it vanishes into the background.
#[test]
fn white_furnace() {
    use lightdepth::shading::sampler::SamplerKind;
    for (albedo, sampler) in [(1.0f32, SamplerKind::Sobol), (0.5, SamplerKind::Sobol), (0.5, SamplerKind::Independent)]
    {
        let scene = scene(&furnace_scene(albedo));
        let map = map_from_fn(64, 32, Vec3::ZERO, |_| (Vec3::splat(1.0), f32::INFINITY));
        let mut s = Setup { spp: 64, size: (40, 40), sampler, ..Setup::default() };
        s.opts.max_bounces = 16;
        let r = render_scene(&scene, Some(&map), &s);
        assert_all_finite(&r, "furnace");
        let means = r.means();
        let on: Vec<_> = means.iter().filter(|p| p.alpha > 0.999).collect();
        assert!(on.len() > 300, "sphere covers {} pixels", on.len());
        let mean = on.iter().map(|p| p.radiance.x as f64).sum::<f64>() / on.len() as f64;
        assert!((mean - albedo as f64).abs() < 0.01 * albedo as f64, "albedo {albedo}: sphere mean {mean}");
        let bg: Vec<_> = means.iter().filter(|p| p.alpha < 1e-3).collect();
        assert!(bg.iter().all(|p| (p.radiance.x - 1.0).abs() < 1e-4), "background is the map");
    }
}

/// A glass sphere in the same furnace: refraction in and out compresses and restores radiance by
/// η², so smooth glass vanishes into the background (within 1%; the bounce limit and Russian
/// roulette are unbiased or lose only paths trapped inside). Frosted glass (roughness 0.3) loses
/// only what single-scattering microfacets lose (a few percent) and never gains.
#[test]
fn glass_furnace() {
    for (roughness, low) in [(0.0f32, 0.99f64), (0.3, 0.93)] {
        let text = furnace_scene(1.0).replace(
            "type = \"diffuse\"\nalbedo = 1",
            &format!("type = \"dielectric\"\nior = 1.5\nroughness = {roughness}"),
        );
        assert!(text.contains("dielectric"));
        let scene = scene(&text);
        let map = map_from_fn(64, 32, Vec3::ZERO, |_| (Vec3::splat(1.0), f32::INFINITY));
        let mut s = Setup { spp: 64, size: (40, 40), ..Setup::default() };
        s.opts.max_bounces = 32;
        let r = render_scene(&scene, Some(&map), &s);
        assert_all_finite(&r, "glass furnace");
        let on: Vec<_> = r.means().into_iter().filter(|p| p.alpha > 0.999).collect();
        assert!(on.len() > 300, "sphere covers {} pixels", on.len());
        let mean = on.iter().map(|p| p.radiance.x as f64).sum::<f64>() / on.len() as f64;
        eprintln!("glass furnace, roughness {roughness}: sphere mean {mean:.4}");
        assert!(mean > low && mean < 1.01, "roughness {roughness}: sphere mean {mean}");
    }
}

/// The modelled room for the support tests ([`GREY_ROOM`]), lit by a map whose pixels are a grey
/// room with a bright window patch, depth = distance to the room's box.
const ROOM: &str = GREY_ROOM;

/// Map origin at (0, 0, 1.5); the room is grey 0.3 with a bright patch (the "window") on the +X
/// wall around height 2, and a dimmer floor.
fn room_map(bright: f32) -> (lightdepth::map::LightDepthMap, Vec3) {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let map = map_from_fn(128, 64, o, |d| {
        let z = box_depth(o, d);
        let x = o + d * z;
        let c = if x.x > 1.99 && (x.z - 2.0).abs() < 0.4 && x.y.abs() < 0.5 {
            Vec3::splat(bright)
        } else if x.z < 0.01 {
            Vec3::new(0.2, 0.25, 0.3)
        } else {
            Vec3::splat(0.3)
        };
        (c, z)
    });
    (map, o)
}

const FLOOR_CAMERA: &str = r#"
[[camera]]
type = "perspective"
position = [-1.2, -1.2, 1.2]
look_at = [0.2, 0.2, 0.0]
up = [0.0, 0.0, 1.0]
fov = 55.0
"#;

/// A support floor with a small synthetic object far from the measured pixels: every estimator
/// reproduces the captured radiance M(p̂) without bias (within 1% over the frame); eq. 3 with the
/// per-pixel noise of 64 samples (under 5%), ratio and control variate all but exactly.
#[test]
fn support_plane_reproduces_the_capture() {
    // A small ball high up in a corner, casting its shadow far from the frame's floor pixels.
    let text = format!(
        "{ROOM}{FLOOR_CAMERA}
[[mesh]]
name = \"ball\"
class = \"synthetic\"
material = \"grey\"
shape = \"sphere\"
center = [-1.8, 1.8, 2.8]
radius = 0.05
"
    );
    let scene = scene(&text);
    let (map, _) = room_map(30.0);
    for est in [SupportEstimator::Eq3, SupportEstimator::Ratio, SupportEstimator::ControlVariate] {
        let mut s = Setup { spp: 64, size: (48, 32), ..Setup::default() };
        s.opts.support_estimator = est;
        let r = render_scene(&scene, Some(&map), &s);
        assert_all_finite(&r, "support plane");
        let mut rel_sum = 0.0f64;
        let mut bias = 0.0f64;
        let mut n = 0;
        for p in r.means() {
            // Support pixels: the floor (shadow pass written, no synthetic coverage).
            if p.alpha > 0.0 || p.normal.z < 0.99 || p.plate.x <= 0.0 {
                continue;
            }
            let ratio = p.radiance.x as f64 / p.plate.x as f64;
            rel_sum += (ratio - 1.0).abs();
            bias += ratio - 1.0;
            n += 1;
        }
        assert!(n > 400, "{est:?}: {n} floor pixels");
        let (rel, bias) = (rel_sum / n as f64, bias / n as f64);
        eprintln!("{est:?}: mean |L/M - 1| = {rel:.4}, mean L/M - 1 = {bias:+.4} over {n} pixels");
        assert!(bias.abs() < 0.01, "{est:?}: bias {bias}");
        // Ratio and control variate are exactly M wherever every shadow ray passes; the small
        // ball does block a sliver of the light of some floor points, hence not exactly zero.
        match est {
            SupportEstimator::Eq3 => assert!(rel < 0.05, "{est:?}: per-pixel error {rel}"),
            _ => assert!(rel < 1e-3, "{est:?}: {rel}"),
        }
    }
}

/// A ball over the support floor in a room lit by one bright window on the +X wall: the floor
/// darkens on the side of the ball away from the window (−X), and only there.
#[test]
fn shadow_falls_away_from_the_light_and_only_there() {
    let text = format!(
        "{ROOM}
[[mesh]]
name = \"ball\"
class = \"synthetic\"
material = \"grey\"
shape = \"sphere\"
center = [0.0, 0.0, 0.5]
radius = 0.3

[[camera]]
type = \"perspective\"
position = [0.0, 0.0, 2.9]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov = 90.0
"
    );
    let scene = scene(&text);
    let (map, _) = room_map(400.0);
    let s = Setup { spp: 64, size: (48, 48), ..Setup::default() };
    let r = render_scene(&scene, Some(&map), &s);
    assert_all_finite(&r, "shadow");
    let means = r.means();
    let (w, h) = (48u32, 48u32);
    let camera = &scene.camera(None).unwrap().camera;
    // Classify floor pixels by geometry: in the umbra if the segments to the window's centre and
    // its four corners all pass through the ball; fully lit if none comes within 1.3 radii.
    let (c, radius) = (Vec3::new(0.0, 0.0, 0.5), 0.3f32);
    let window: Vec<Vec3> = [(0.0, 2.0), (-0.5, 1.6), (0.5, 1.6), (-0.5, 2.4), (0.5, 2.4)]
        .iter()
        .map(|&(y, z)| Vec3::new(2.0, y, z))
        .collect();
    let seg_dist = |a: Vec3, b: Vec3| {
        let t = ((c - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
        (a + (b - a) * t - c).length()
    };
    let (mut umbra, mut lit) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let p = means[(y * w + x) as usize];
            if p.alpha != 0.0 || p.normal.z < 0.99 {
                continue;
            }
            let film = glam::Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
            let ray = camera.generate_ray(film, 1.0).unwrap();
            let q = ray.org + ray.dir * (-ray.org.z / ray.dir.z);
            let d: Vec<f32> = window.iter().map(|&l| seg_dist(q, l)).collect();
            if d.iter().all(|&v| v < radius * 0.95) {
                umbra.push((p.shadow as f64, q));
            } else if d.iter().all(|&v| v > radius * 1.3) {
                lit.push(p.shadow as f64);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let um = mean(&umbra.iter().map(|u| u.0).collect::<Vec<_>>());
    let lm = mean(&lit);
    eprintln!("shadow ratio: umbra {um:.3} over {} pixels, lit {lm:.3} over {} pixels", umbra.len(), lit.len());
    assert!(
        umbra.len() >= 8 && lit.len() > 500,
        "classification found {} umbra and {} lit pixels",
        umbra.len(),
        lit.len()
    );
    // The umbra lies on the side away from the window.
    assert!(umbra.iter().all(|u| u.1.x < -0.2), "umbra pixels must lie at -X");
    // The window carries ~95% of the light: the umbra keeps only the rest.
    assert!(um < 0.2, "umbra shadow ratio {um}");
    assert!((lm - 1.0).abs() < 0.03, "lit floor shadow ratio {lm}");
}

fn default_like_scene() -> (lightdepth::scene::Scene, lightdepth::map::LightDepthMap) {
    let text = format!(
        "{ROOM}{FLOOR_CAMERA}
[materials.mirror]
type = \"mirror\"
reflectance = 0.9

[materials.glass]
type = \"dielectric\"
ior = 1.5

[materials.rough]
type = \"conductor\"
preset = \"copper\"
roughness = 0.4

[[mesh]]
name = \"mirror\"
class = \"synthetic\"
material = \"mirror\"
shape = \"sphere\"
center = [0.3, 0.3, 0.3]
radius = 0.3

[[mesh]]
name = \"glass\"
class = \"synthetic\"
material = \"glass\"
shape = \"sphere\"
center = [-0.3, 0.5, 0.2]
radius = 0.2

[[mesh]]
name = \"copper\"
class = \"synthetic\"
material = \"rough\"
shape = \"sphere\"
center = [0.6, -0.3, 0.15]
radius = 0.15
"
    );
    (scene(&text), room_map(50.0).0)
}

/// Embree and the pure-Rust BVH give the same image for the same seed: identical sample streams,
/// so the only differences come from hit points that differ in the last bits.
#[test]
fn backends_give_the_same_image() {
    let (scene, map) = default_like_scene();
    let a = render_scene(&scene, Some(&map), &Setup { accel: AccelKind::Embree, ..Setup::default() });
    let b = render_scene(&scene, Some(&map), &Setup { accel: AccelKind::Bvh, ..Setup::default() });
    let (ma, mb) = (a.means(), b.means());
    let mut close = 0;
    let mut sum_diff = 0.0f64;
    let mut sum = 0.0f64;
    for (p, q) in ma.iter().zip(&mb) {
        let d = (p.radiance - q.radiance).abs().max_element();
        if d <= 1e-3 * p.radiance.max_element().max(1e-3) {
            close += 1;
        }
        sum_diff += d as f64;
        sum += p.radiance.max_element() as f64;
    }
    let frac = close as f64 / ma.len() as f64;
    eprintln!("backends: {:.2}% of pixels within 1e-3, total relative difference {:.2e}", 100.0 * frac, sum_diff / sum);
    assert!(frac > 0.99, "only {frac} of pixels agree");
    assert!(sum_diff / sum < 1e-3, "{}", sum_diff / sum);
}

/// The thread count does not change the image: bit for bit.
#[test]
fn thread_count_does_not_change_the_image() {
    let (scene, map) = default_like_scene();
    let one = render_scene(&scene, Some(&map), &Setup { threads: 1, ..Setup::default() });
    let two = render_scene(&scene, Some(&map), &Setup { threads: 2, ..Setup::default() });
    let three = render_scene(&scene, Some(&map), &Setup { threads: 3, ..Setup::default() });
    assert_eq!(one.film.pixels, two.film.pixels);
    assert_eq!(one.film.pixels, three.film.pixels);
    let ind = lightdepth::shading::sampler::SamplerKind::Independent;
    let one_i = render_scene(&scene, Some(&map), &Setup { threads: 1, sampler: ind, ..Setup::default() });
    let three_i = render_scene(&scene, Some(&map), &Setup { threads: 3, sampler: ind, ..Setup::default() });
    assert_eq!(one_i.film.pixels, three_i.film.pixels, "independent sampler");
    assert_ne!(one_i.film.pixels, one.film.pixels, "the independent sampler draws other samples");
}

/// A region renders exactly the pixels of the full frame: crops stitch without seams.
#[test]
fn regions_stitch_exactly() {
    let (scene, map) = default_like_scene();
    let full = render_scene(&scene, Some(&map), &Setup::default());
    let region = Region { x0: 10, y0: 5, x1: 30, y1: 21 };
    let crop = render_scene(&scene, Some(&map), &Setup { region: Some(region), ..Setup::default() });
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let a = full.film.pixels[(y * 48 + x) as usize];
            let b = crop.film.pixels[((y - region.y0) * region.width() + (x - region.x0)) as usize];
            assert_eq!(a, b, "pixel {x},{y}");
        }
    }
}

/// Without synthetic meshes there is nothing to simulate: no shadow ray is traced, and the
/// floor shows the map's floor colour, (0.2, 0.25, 0.3) as `room_map` wrote it (not the plate
/// pass, which the integrator sets from the same look-up), wherever the filter's reach sees
/// floor only.
#[test]
fn no_synthetic_objects_means_no_support_work() {
    let scene = scene(&format!("{ROOM}{FLOOR_CAMERA}"));
    let (map, _) = room_map(30.0);
    let r = render_scene(&scene, Some(&map), &Setup::default());
    assert_eq!(r.counters.shadow_rays, 0);
    let (w, h) = Setup::default().size;
    let means = r.means();
    let floor = |x: u32, y: u32| means[(y * w + x) as usize].normal.z > 0.9999;
    let mut checked = 0;
    for y in 2..h - 2 {
        for x in 2..w - 2 {
            if (y - 2..=y + 2).all(|v| (x - 2..=x + 2).all(|u| floor(u, v))) {
                let got = means[(y * w + x) as usize].radiance;
                let off = (got - Vec3::new(0.2, 0.25, 0.3)).abs().max_element();
                assert!(off < 1e-5, "floor pixel ({x}, {y}) is {got}, not the map's floor colour");
                checked += 1;
            }
        }
    }
    assert!(checked > 200, "only {checked} floor pixels");
}

/// The plate behind a synthetic carpet on the support floor (a thin box whose bottom face lies
/// on the floor, as in the default scene) is the floor's capture, exactly what the frame without
/// the carpet shows there. The plate ray is the camera ray among the real classes: stepping past
/// the carpet's hits instead can step past the floor too, where the carpet's bottom face and
/// the floor coincide, and find the room's shell half a metre below (another floor texel).
#[test]
fn plate_behind_a_carpet_is_the_floor_under_it() {
    let room = ROOM.replace("min = [-2.0, -2.0, -0.001]", "min = [-2.0, -2.0, -0.5]");
    let carpet = r#"
[[mesh]]
name = "carpet"
class = "synthetic"
material = "grey"
shape = "box"
min = [-1.0, -1.0, 0.0]
max = [1.2, 1.2, 0.008]
"#;
    let with = scene(&format!("{room}{FLOOR_CAMERA}{carpet}"));
    let without = scene(&format!("{room}{FLOOR_CAMERA}"));
    // A checkered floor (10 cm squares), so that another floor point has another colour.
    let o = Vec3::new(0.0, 0.0, 1.5);
    let map = map_from_fn(512, 256, o, |d| {
        let z = box_depth(o, d);
        let x = o + d * z;
        let c = if x.z < 0.01 {
            if ((x.x * 10.0).floor() + (x.y * 10.0).floor()) as i64 % 2 == 0 {
                Vec3::splat(0.8)
            } else {
                Vec3::splat(0.1)
            }
        } else {
            Vec3::splat(0.3)
        };
        (c, z)
    });
    for accel in [AccelKind::Embree, AccelKind::Bvh] {
        let setup = Setup { accel, ..Setup::default() };
        let a = render_scene(&with, Some(&map), &setup).means();
        let b = render_scene(&without, Some(&map), &setup).means();
        let covered: Vec<usize> = (0..a.len()).filter(|&i| a[i].alpha > 0.999).collect();
        assert!(covered.len() > 200, "{accel:?}: the carpet covers only {} pixels", covered.len());
        for &i in &covered {
            // Without synthetic objects the floor's beauty is exactly M(p̂), the plate.
            let (plate, floor) = (a[i].plate, b[i].radiance);
            assert!(
                (plate - floor).abs().max_element() <= 1e-5 * floor.max_element().max(1.0),
                "{accel:?} pixel {i}: plate {plate} behind the carpet, floor {floor} without it"
            );
        }
    }
}

/// Directional mode ignores depth, so from a camera away from the map origin the environment
/// is looked up by direction; light-depth mode looks it up by position. Both are finite.
#[test]
fn modes_differ_where_depth_matters() {
    let (scene, map) = default_like_scene();
    let mut dir_map = map.clone();
    dir_map.make_directional();
    let ld = render_scene(&scene, Some(&map), &Setup::default());
    let s = Setup { opts: Options { lighting: Lighting::Directional, ..Options::default() }, ..Setup::default() };
    let dir = render_scene(&scene, Some(&dir_map), &s);
    assert_all_finite(&ld, "light-depth");
    assert_all_finite(&dir, "directional");
    let differ = ld
        .means()
        .iter()
        .zip(dir.means())
        .filter(|(a, b)| (a.radiance - b.radiance).abs().max_element() > 0.05)
        .count();
    assert!(differ > 100, "only {differ} pixels differ between the modes");
}

/// A ball high over a support floor, under a map that is dim above the horizon and bright
/// below it, in directional mode: the ball's underside is lit by the floor, which only BSDF rays
/// can reach, because the light sample in each such direction is a light at infinity behind the
/// floor, and support blocks shadow rays from synthetic points. With the floor as environment
/// instead (which blocks nothing, so light sampling reaches the same light), the ball must get the
/// same light within the floor's share of the ball's shadow. The BSDF ray's MIS weight used to
/// count the light sample that could never arrive: the underside came out 40% too dark.
#[test]
fn directional_mode_keeps_the_light_a_support_floor_sends_up() {
    let ball_over = |floor_class: &str| {
        format!(
            r#"
[materials.white]
type = "diffuse"
albedo = 0.8

[materials.grey]
type = "diffuse"
albedo = 0.5

[[mesh]]
name = "floor"
class = "{floor_class}"
material = "grey"
shape = "quad"
corners = [[-200.0, -200.0, 0.0], [200.0, -200.0, 0.0], [200.0, 200.0, 0.0], [-200.0, 200.0, 0.0]]

[[mesh]]
name = "ball"
class = "synthetic"
material = "white"
shape = "sphere"
center = [0.0, 0.0, 6.0]
radius = 0.3

[[camera]]
type = "perspective"
position = [0.0, -2.0, 5.0]
look_at = [0.0, 0.0, 6.0]
up = [0.0, 0.0, 1.0]
fov = 20.0
"#
        )
    };
    // The map origin at the ball, so that the floor, where support points look up M by position
    // from it, is all below its horizon.
    let map = map_from_fn(64, 32, Vec3::new(0.0, 0.0, 6.0), |d| {
        (Vec3::splat(if d.z < 0.0 { 4.0 } else { 0.5 }), f32::INFINITY)
    });
    let s = Setup {
        spp: 64,
        size: (40, 40),
        opts: Options { lighting: Lighting::Directional, ..Options::default() },
        ..Setup::default()
    };
    let ball_mean = |class: &str| {
        let r = render_scene(&scene(&ball_over(class)), Some(&map), &s);
        assert_all_finite(&r, class);
        let on: Vec<_> = r.means().iter().filter(|p| p.alpha > 0.999).map(|p| p.radiance.x as f64).collect();
        assert!(on.len() > 200, "{class}: the ball covers {} pixels", on.len());
        on.iter().sum::<f64>() / on.len() as f64
    };
    let (support, environment) = (ball_mean("support"), ball_mean("environment"));
    eprintln!("ball over a support floor {support:.4}, over an environment floor {environment:.4}");
    assert!(
        (support - environment).abs() < 0.03 * environment,
        "support floor {support}, environment floor {environment}"
    );
}
