//! `[map] depth = "meshes"`: a panorama's depth from the modelled room. Checked against an
//! analytic scene (a box edge in front of a wall, at known coverages of one pixel) and against
//! the depth Blender 5 wrote for the room of its fixtures.

use std::path::Path;

use glam::Vec3;
use lightdepth::accel::AccelKind;
use lightdepth::map::equirect::{pixel_center_uv, uv_to_dir};
use lightdepth::map::{LightDepthMap, MapSpec, MapTransform};
use lightdepth::scene::Scene;
use lightdepth::scene::model_view::{DEPTH_GRID, PixelDepth};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn scene(toml: &str) -> Scene {
    Scene::from_toml_str(toml, &Path::new(ROOT).join("tests/inline.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn grey_map(w: usize, h: usize, origin: Vec3) -> LightDepthMap {
    LightDepthMap::from_pixels(w, h, vec![Vec3::splat(0.5); w * h], None, MapTransform::at(origin), None).unwrap()
}

/// A wall at x = 3 (environment) and, in front of it, a board in the plane x = 1 that ends at
/// the edge y = `edge` (support); a synthetic ball between them; the map at the origin.
fn wall_and_box(edge: f32) -> Scene {
    scene(&format!(
        r#"
[[mesh]]
name = "wall"
class = "environment"
shape = "quad"
corners = [[3.0, -6.0, -6.0], [3.0, 6.0, -6.0], [3.0, 6.0, 6.0], [3.0, -6.0, 6.0]]

[[mesh]]
name = "board"
class = "support"
shape = "quad"
corners = [[1.0, -6.0, -6.0], [1.0, {edge}, -6.0], [1.0, {edge}, 6.0], [1.0, -6.0, 6.0]]

[[mesh]]
name = "inserted"
class = "synthetic"
shape = "sphere"
center = [2.0, 0.0, 0.0]
radius = 0.5
"#
    ))
}

/// Pixels that straddle the board's edge take the nearest surface as soon as one of their rays
/// meets it, with the share of rays that do as their coverage (the covered fraction of the
/// pixel, to the grid's 1/8); pixels wholly on one surface take the distance along their centre
/// ray; the synthetic ball in front of the wall is not there; the poles see nothing and are
/// infinitely far.
#[test]
fn an_edge_pixel_takes_the_nearest_surface_with_its_coverage() {
    let (w, h) = (64usize, 32usize);
    let x0 = w / 2; // u in [0.5, 0.5 + 1/w): azimuth from 0 down to -2π/w
    let step = std::f32::consts::TAU / w as f32;
    let mut checked = 0;
    for covered in [0.05f32, 0.2, 0.45, 0.7, 0.95] {
        // The box (y < edge on the plane x = 1) covers the part u > 0.5 + (1 - covered)/w of the
        // column: azimuth below -(1 - covered)·step.
        let edge = (-(1.0 - covered) * step).tan();
        let sc = wall_and_box(edge);
        let map = grey_map(w, h, Vec3::ZERO);
        let d = sc.depth_from_meshes(&map, AccelKind::Bvh).unwrap();
        let dir = |x: usize, y: usize| uv_to_dir(pixel_center_uv(x, y, w, h));
        for y in [h / 2 - 1, h / 2] {
            let p = d[y * w + x0];
            // Grid columns at 1/8, 3/8, 5/8, 7/8 of the width: those past 1 - covered hit the box.
            let columns = (0..DEPTH_GRID).filter(|&k| (k as f32 + 0.5) / DEPTH_GRID as f32 > 1.0 - covered).count();
            // The board's share of the rays where one meets it; else the wall's, all of them.
            let want = if columns > 0 { columns as f32 / DEPTH_GRID as f32 } else { 1.0 };
            assert!((p.coverage - want).abs() < 1e-6, "covered {covered}: coverage {} vs {want}", p.coverage);
            if columns > 0 {
                assert!((p.coverage - covered).abs() <= 0.5 / DEPTH_GRID as f32 + 1e-6, "covered {covered}: {p:?}");
            }
            let c = dir(x0, y);
            // The distance to the plane x = k along the pixel's rays lies within the pixel's
            // spread of 1/(sin θ cos φ) (under 1% here).
            let plane = |k: f32| k / c.x;
            if columns == DEPTH_GRID {
                // No ray sees the wall: one surface, its distance along the centre ray.
                assert!(
                    (p.depth - plane(1.0)).abs() < 1e-5 * plane(1.0),
                    "covered {covered}: {p:?} vs board {}",
                    plane(1.0)
                );
            } else if columns > 0 {
                // The nearest of the board's rays, analytically: the distance to x = 1 along each
                // grid ray past the edge.
                let g = DEPTH_GRID as f32;
                let nearest = (0..DEPTH_GRID * DEPTH_GRID)
                    .filter(|k| ((k % DEPTH_GRID) as f32 + 0.5) / g > 1.0 - covered)
                    .map(|k| {
                        let uv = glam::Vec2::new(
                            (x0 as f32 + ((k % DEPTH_GRID) as f32 + 0.5) / g) / w as f32,
                            (y as f32 + ((k / DEPTH_GRID) as f32 + 0.5) / g) / h as f32,
                        );
                        1.0 / uv_to_dir(uv).x
                    })
                    .fold(f32::MAX, f32::min);
                assert!(
                    (p.depth - nearest).abs() < 1e-5 * nearest,
                    "covered {covered}: {p:?} vs the board's nearest {nearest}"
                );
                assert!(
                    (p.depth - plane(1.0)).abs() < 0.01 * plane(1.0),
                    "covered {covered}: {p:?} vs board {}",
                    plane(1.0)
                );
            } else {
                // All rays on the wall: its distance along the centre ray.
                assert!(
                    (p.depth - plane(3.0)).abs() < 1e-5 * plane(3.0),
                    "covered {covered}: {p:?} vs wall {}",
                    plane(3.0)
                );
                assert_eq!(p.coverage, 1.0, "the wall fills the pixel");
            }
            checked += 1;
        }
        // Wholly on the box (left of the edge's column) and wholly on the wall (right of it).
        for (x, k) in [(x0 + 2, 1.0), (x0 - 2, 3.0)] {
            let p = d[(h / 2) * w + x];
            let c = dir(x, h / 2);
            assert!((p.depth - k / c.x).abs() < 1e-5 * k / c.x, "pixel {x}: {p:?} vs {}", k / c.x);
            assert_eq!(p.coverage, 1.0);
        }
        // The poles: nothing within reach, infinitely far (directional), never NaN.
        for p in d[..w].iter().chain(&d[(h - 1) * w..]) {
            assert_eq!(*p, PixelDepth { depth: f32::INFINITY, coverage: 0.0 });
        }
        assert!(d.iter().all(|p| p.depth == f32::INFINITY || (p.depth.is_finite() && p.depth > 0.0)));
    }
    assert_eq!(checked, 10);
}

/// The depth is a pure function of the pixel: one thread and two give the same bits, and so do
/// both ray engines to float tolerance.
#[test]
fn the_depth_does_not_depend_on_the_thread_count() {
    let sc = wall_and_box(0.37);
    let map = grey_map(128, 64, Vec3::new(0.1, -0.2, 0.05));
    let run = |threads: usize, accel| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| sc.depth_from_meshes(&map, accel).unwrap())
    };
    let one = run(1, AccelKind::Bvh);
    let two = run(2, AccelKind::Bvh);
    assert!(one.iter().zip(&two).all(|(a, b)| a.depth.to_bits() == b.depth.to_bits() && a.coverage == b.coverage));
    let embree = run(2, AccelKind::Embree);
    for (a, b) in one.iter().zip(&embree) {
        assert!(a.depth == b.depth || (a.depth - b.depth).abs() < 1e-4 * a.depth, "{a:?} vs {b:?}");
    }
}

/// A scene without a room to take the depth from, and an origin from which no pixel sees one,
/// are refused with what to do.
#[test]
fn depth_from_no_room_is_refused() {
    let sc = scene("[[mesh]]\nname = \"ball\"\nclass = \"synthetic\"\nshape = \"sphere\"\n");
    let e = sc.depth_from_meshes(&grey_map(16, 8, Vec3::ZERO), AccelKind::Bvh).unwrap_err().to_string();
    assert!(e.contains("depth = \"meshes\"") && e.contains("no environment or support mesh"), "{e}");
    let sc = wall_and_box(0.0);
    let e = sc.depth_from_meshes(&grey_map(16, 8, Vec3::new(1e6, 0.0, 0.0)), AccelKind::Bvh).unwrap_err().to_string();
    assert!(e.contains("no map pixel sees a modelled mesh") && e.contains("[map] origin"), "{e}");
}

/// The Blender 5 fixture room, modelled (scenes/validation/blender_room.toml, `depth =
/// "meshes"`), gives Blender's own depth: the loaded map's depth is the meshes', and against
/// the radial depth Blender wrote in the fixture's alpha (half floats) the median relative
/// difference is 1.6·10⁻⁴ and the 99th percentile 4.5·10⁻⁴, within half-float rounding
/// (4.9·10⁻⁴) at every pixel but one at the lamp's edge (1.1%: the lamp there, the ceiling 1 cm
/// behind it here, both seen by the pixel's centre ray within a hair of the edge).
#[test]
fn the_blender_room_from_its_meshes_has_blenders_depth() {
    let sc = Scene::load(&Path::new(ROOT).join("scenes/validation/blender_room.toml")).unwrap();
    let map = sc.load_map_with(AccelKind::Embree).unwrap().unwrap();
    assert!(map.has_depth());
    let (w, h) = (map.width(), map.height());
    assert_eq!((w, h), (256, 128));
    let mut spec = MapSpec::new("room_rgba_depth_in_alpha.exr");
    spec.transform = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let blender = LightDepthMap::load(&spec, &Path::new(ROOT).join("tests/fixtures/blender5")).unwrap();
    let (ours, theirs) = (map.depth_light(), blender.depth_light());
    let mut rel: Vec<(f32, usize)> =
        ours.iter().zip(theirs).enumerate().map(|(i, (a, b))| ((a - b).abs() / b, i)).collect();
    assert!(rel.iter().all(|r| r.0.is_finite()), "every pixel sees the room in both");
    rel.sort_by(|a, b| a.0.total_cmp(&b.0));
    let q = |f: f64| rel[((rel.len() - 1) as f64 * f) as usize].0;
    let (median, p99, max) = (q(0.5), q(0.99), rel.last().unwrap().0);
    eprintln!("relative depth difference: median {median:.2e}, 99th percentile {p99:.2e}, max {max:.2e}");
    for &(r, i) in rel.iter().rev().take(8) {
        let p = map.texel(i % w, i / w).position.unwrap();
        eprintln!("  pixel ({}, {}): {r:.2e}, ours {} Blender's {} at {p}", i % w, i / w, ours[i], theirs[i]);
    }
    assert!(median < 5e-4, "median {median}");
    assert!(p99 < 1e-3, "99th percentile {p99}");
    // Beyond half-float rounding (half a unit in the last place: up to 4.9e-4 of the value, and
    // 1e-5 for the two renderers' own arithmetic) only at
    // the lamp's edge, where the centre ray meets the lamp in one and the ceiling 1 cm behind it
    // in the other.
    let lamp_edge = |i: usize| {
        let p = map.texel(i % w, i / w).position.unwrap();
        let near = |v: f32, a: f32, b: f32| (v - a).abs() < 0.03 || (v - b).abs() < 0.03;
        p.z > 2.38 && (near(p.x, 0.3, 0.9) || near(p.y, -0.3, 0.3))
    };
    let beyond: Vec<usize> = rel.iter().filter(|r| r.0 > 5.0e-4).map(|r| r.1).collect();
    eprintln!("{} pixels beyond half-float rounding, all at the lamp's edge", beyond.len());
    assert!(beyond.len() <= 4 && beyond.iter().all(|&i| lamp_edge(i)), "{beyond:?}");
    assert!(max < 0.02, "max {max}");
}
