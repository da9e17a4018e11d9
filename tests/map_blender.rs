//! The Blender 5 fixtures (`tests/fixtures/blender5`, see its README): both conventions load,
//! agree, and reproduce the facts of the scene they were rendered from.

use std::path::Path;

use glam::Vec3;
use lightdepth::core::color::luminance;
use lightdepth::map::{LightDepthMap, MapSpec, MapTransform};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/blender5");
const ORIGIN: Vec3 = Vec3::new(0.4, 0.2, 1.5);

fn load(file: &str) -> LightDepthMap {
    let mut spec = MapSpec::new(file);
    spec.transform = MapTransform::at(ORIGIN);
    LightDepthMap::load(&spec, Path::new(DIR)).unwrap_or_else(|e| panic!("{file}: {e}"))
}

fn depths(m: &LightDepthMap) -> Vec<f32> {
    let mut v = Vec::new();
    for y in 0..m.height() {
        for x in 0..m.width() {
            v.push(m.texel(x, y).depth);
        }
    }
    v
}

fn check_facts(m: &LightDepthMap, name: &str) {
    assert_eq!((m.width(), m.height()), (256, 128), "{name}");
    assert!(m.has_depth(), "{name}");
    let d = depths(m);
    let (mn, mx) = d.iter().fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    assert!(mn >= 0.885 && mx <= 3.315, "{name}: depth range [{mn}, {mx}]");
    let w = m.width();
    let row_mean = |y: usize| d[y * w..(y + 1) * w].iter().sum::<f32>() / w as f32;
    let (zen, nad) = (row_mean(0), row_mean(m.height() - 1));
    assert!((zen - 0.89).abs() < 0.01, "{name}: zenith depth {zen}");
    assert!((nad - 1.50).abs() < 0.01, "{name}: nadir depth {nad}");

    // The brightest pixels are the lamp: their lights land on its rectangle.
    let mut max_l = 0.0f32;
    for y in 0..m.height() {
        for x in 0..w {
            max_l = max_l.max(luminance(m.texel(x, y).radiance));
        }
    }
    // Fully covered lamp pixels sit on the lamp plane; partially covered edge pixels (>= half
    // the lamp's luminance) mix lamp and ceiling (1 cm above) depths.
    for (frac, z_lo, z_hi, min_count) in [(0.9, 2.385, 2.395, 20), (0.5, 2.385, 2.401, 30)] {
        let mut n = 0;
        let tol = 0.03; // pixel footprint (~2.5 cm at 1 m) plus half-float depth
        for y in 0..m.height() {
            for x in 0..w {
                let t = m.texel(x, y);
                if luminance(t.radiance) < frac * max_l {
                    continue;
                }
                n += 1;
                let p = t.position.unwrap_or_else(|| panic!("{name}: lamp pixel ({x},{y}) has no position"));
                assert!(
                    p.x > 0.3 - tol
                        && p.x < 0.9 + tol
                        && p.y > -0.3 - tol
                        && p.y < 0.3 + tol
                        && p.z > z_lo
                        && p.z < z_hi,
                    "{name}: lamp pixel ({x},{y}) (>= {frac} of max) light at {p}"
                );
            }
        }
        assert!(n >= min_count, "{name}: only {n} lamp pixels >= {frac} of max");
    }
}

#[test]
fn rgba_depth_in_alpha_matches_the_scene() {
    check_facts(&load("room_rgba_depth_in_alpha.exr"), "rgba");
}

#[test]
fn multipart_multilayer_matches_the_scene() {
    check_facts(&load("room_multilayer.exr"), "multilayer");
}

#[test]
fn both_conventions_agree() {
    let a = load("room_rgba_depth_in_alpha.exr");
    let b = load("room_multilayer.exr");
    for y in 0..a.height() {
        for x in 0..a.width() {
            let (ta, tb) = (a.texel(x, y), b.texel(x, y));
            assert_eq!(ta.radiance, tb.radiance, "radiance at ({x},{y})");
            // A is half, Z is float: agree to half precision.
            assert!((ta.depth - tb.depth).abs() <= 2e-3 * tb.depth, "depth at ({x},{y}): {} vs {}", ta.depth, tb.depth);
        }
    }
}

#[test]
fn the_example_scene_map_is_the_fixture() {
    let spec = MapSpec::new("room_blender5.exr");
    let m = LightDepthMap::load(&spec, Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/maps"))).unwrap();
    assert_eq!((m.width(), m.height()), (256, 128));
}
