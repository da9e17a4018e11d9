//! The hotel room (scenes/hotel_room.toml): a real HDR photograph without depth, its depth from a
//! rough model. The window and the lamps (up to 35 744 in the file) light the CG objects without
//! NaN or fireflies; an 8-bit panorama loads as sRGB with a warning, `intensity` scales it, and a
//! file that does not decode is refused naming it.

mod common;

use std::path::Path;

use common::{Setup, assert_all_finite, render_scene};
use glam::Vec3;
use lightdepth::core::color::luminance;
use lightdepth::map::{LightDepthMap, MapSpec};
use lightdepth::method::integrator::Options;
use lightdepth::scene::{Lighting, Scene};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A small render of the scene as shipped: every pass finite, no non-finite contribution
/// dropped, and no firefly: no pixel far above its neighbourhood (more than 8 times the median
/// of its 8 neighbours, and 4 times the photograph's median) that another seed does not repeat
/// (within 50%), outside the mirror ball (whose images of the lamps are smaller than a pixel:
/// isolated, and sampled at 16 spp as any sub-pixel detail is). The photograph's brightest pixels
/// are 35 744 and its median 0.3, so one badly weighted sample of the window or a lamp would
/// show as such a pixel.
#[test]
fn the_hotel_room_renders_without_nan_or_fireflies() {
    let scene = Scene::load(&Path::new(ROOT).join("scenes/hotel_room.toml")).unwrap();
    let map = scene.load_map().unwrap().unwrap();
    assert!(map.has_depth(), "the depth comes from the meshes");
    let brightest = map.radiance().iter().map(|c| c.max_element()).fold(0.0, f32::max);
    assert!(brightest > 30_000.0, "the file's window and lamps: {brightest}");
    let mut lum: Vec<f32> = map.radiance().iter().map(|&c| luminance(c)).collect();
    let k = lum.len() / 2;
    let photo_median = *lum.select_nth_unstable_by(k, f32::total_cmp).1;
    let (w, h) = (96usize, 54usize);
    let s = Setup {
        size: (w as u32, h as u32),
        spp: 16,
        opts: Options::from_settings(&scene.settings, Lighting::LightDepth),
        ..Default::default()
    };
    let r = render_scene(&scene, Some(&map), &s);
    assert_all_finite(&r, "hotel room");
    assert_eq!(r.counters.non_finite, 0, "no non-finite contribution was dropped");
    // The same frame from other samples: a firefly is one rare sample, so it is not there again
    // (a lamp's image in the mirror ball is, in both).
    let other = render_scene(&scene, Some(&map), &Setup { seed: 7, ..s });
    let lum_of = |r: &common::Rendered| -> Vec<f32> { r.means().iter().map(|p| luminance(p.radiance)).collect() };
    let (l, l2) = (lum_of(&r), lum_of(&other));
    // The mirror ball shows the window and the lamps themselves, as small as they are there: a
    // pixel whose filter reaches it (2 pixels around its image) is a picture of a light, not a
    // firefly, and is not tested.
    let ball = &scene.meshes.iter().find(|m| m.name == "mirror_ball").unwrap().positions;
    let centre = ball.iter().copied().sum::<Vec3>() / ball.len() as f32;
    let radius = ball.iter().map(|p| p.distance(centre)).fold(0.0, f32::max);
    let cam = scene.camera(None).unwrap().camera.prepare(w as f32 / h as f32);
    let sees_the_mirror = |x: usize, y: usize| {
        (0..25).any(|k| {
            let film = glam::Vec2::new(
                (x as f32 + 0.5 + (k % 5) as f32 - 2.0) / w as f32,
                (y as f32 + 0.5 + (k / 5) as f32 - 2.0) / h as f32,
            );
            cam.generate_ray(film, glam::Vec2::splat(0.5)).is_some_and(|ray| {
                let oc = ray.org - centre;
                let b = oc.dot(ray.dir);
                b * b - (oc.length_squared() - radius * radius) >= 0.0 && b < 0.0
            })
        })
    };
    let mut isolated = 0;
    let mut fireflies = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let mut n: Vec<f32> = (0..9).filter(|&k| k != 4).map(|k| l[(y + k / 3 - 1) * w + x + k % 3 - 1]).collect();
            n.sort_by(f32::total_cmp);
            let median = 0.5 * (n[3] + n[4]);
            if l[i] > 8.0 * median && l[i] > 4.0 * photo_median && !sees_the_mirror(x, y) {
                isolated += 1;
                if (l[i] - l2[i]).abs() > 0.5 * l[i].max(l2[i]) {
                    fireflies.push((x, y, l[i], l2[i], median));
                }
            }
        }
    }
    eprintln!(
        "photograph median {photo_median}: {isolated} isolated bright pixels, of which {} differ between seeds: {fireflies:?}",
        fireflies.len()
    );
    assert!(fireflies.is_empty(), "fireflies (x, y, seed 1, seed 7, neighbours' median): {fireflies:?}");
    // The CG objects are there and lit: the mirror ball and the clay ball cover pixels whose
    // colour is neither black nor the window's.
    let cg: Vec<f32> = r.means().iter().filter(|p| p.alpha > 0.5).map(|p| luminance(p.radiance)).collect();
    assert!(cg.len() > 100, "{} CG pixels", cg.len());
    assert!(cg.iter().all(|&v| v.is_finite() && v < brightest));
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ld-ldr-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An 8-bit PNG panorama is sRGB: 188/255 reads as 0.5029 linear, 255 as 1 (times `intensity`),
/// and the map warns that the white pixels are clipped highlights; a JPEG loads too.
#[test]
fn an_ldr_panorama_loads_as_srgb_with_a_warning() {
    let d = tmp("ok");
    let (w, h) = (16u32, 8u32);
    let mut px = vec![188u8; (w * h * 3) as usize];
    // Two white (clipped) pixels: a lamp.
    px[..6].fill(255);
    image::save_buffer(d.join("pano.png"), &px, w, h, image::ExtendedColorType::Rgb8).unwrap();
    image::save_buffer(d.join("pano.jpg"), &px, w, h, image::ExtendedColorType::Rgb8).unwrap();
    let mut spec = MapSpec::new("pano.png");
    let m = LightDepthMap::load(&spec, &d).unwrap();
    assert_eq!((m.width(), m.height()), (16, 8));
    assert!((m.pixel_radiance(5, 3) - Vec3::splat(0.5029)).abs().max_element() < 1e-3, "{}", m.pixel_radiance(5, 3));
    assert_eq!(m.pixel_radiance(0, 0), Vec3::ONE);
    let warn = m.warning().expect("a warning about clipping").to_string();
    assert!(warn.contains("pano.png") && warn.contains("clipped") && warn.contains("2 of its 128 pixels"), "{warn}");
    assert!(warn.contains("intensity"), "{warn}");
    spec.intensity = 8.0;
    let m8 = LightDepthMap::load(&spec, &d).unwrap();
    assert!((m8.pixel_radiance(5, 3) - 8.0 * m.pixel_radiance(5, 3)).abs().max_element() < 1e-5);
    let j = LightDepthMap::load(&MapSpec::new("pano.jpg"), &d).unwrap();
    assert!((j.pixel_radiance(8, 4) - Vec3::splat(0.5029)).abs().max_element() < 0.02);
    assert!(j.warning().is_some());
    // An EXR is not clipped: no warning.
    let scene = Scene::load(&Path::new(ROOT).join("scenes/default.toml")).unwrap();
    assert_eq!(scene.load_map().unwrap().unwrap().warning(), None);
}

/// A PNG that does not decode names the file and what was expected.
#[test]
fn an_ldr_file_that_does_not_decode_is_refused() {
    let d = tmp("bad");
    std::fs::write(d.join("broken.png"), b"\x89PNG\r\n\x1a\n not really").unwrap();
    let e = LightDepthMap::load(&MapSpec::new("broken.png"), &d).unwrap_err().to_string();
    assert!(e.contains("broken.png") && e.contains("not a readable PNG or JPEG") && e.contains(".exr"), "{e}");
}
