//! Fisheye, dome and equirect renders, through the whole renderer, see the directions their
//! projections promise: lit by a map at infinite depth whose radiance is a smooth function of
//! direction, every pixel's value is that function at the pixel centre's direction, computed
//! here from each projection's definition (not from the camera code). So a fisheye pixel and the
//! equirect pixel that look the same way agree, and a mirrored, rotated or mis-scaled projection
//! fails.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::Options;
use lightdepth::scene::Lighting;

/// The map's radiance in direction `d`: smooth, and different in every direction.
fn pattern(d: Vec3) -> Vec3 {
    Vec3::new(0.6 + 0.4 * d.x, 0.6 + 0.4 * d.y, 0.6 + 0.4 * d.z)
}

/// What a pixel should show.
enum Sees {
    /// The map in this direction's radiance.
    Value(Vec3),
    /// Nothing: outside a fisheye's circle.
    Black,
    /// Not checked (on a fisheye's rim, at an equirect's poles).
    Skip,
}

/// Largest error of the render of `camera` (TOML) at `size` against `expect(film uv)`, and how
/// many pixels were checked.
fn worst(camera: &str, size: (u32, u32), expect: impl Fn(Vec2) -> Sees) -> (f32, usize) {
    let text = camera.to_string();
    let scene = scene(&text);
    let map = map_from_fn(1024, 512, Vec3::ZERO, |d| (pattern(d), f32::INFINITY));
    let opts = Options { lighting: Lighting::LightDepth, ..Options::default() };
    let s = Setup { spp: 16, size, opts, filter: Some(FilterSampler::box_filter()), ..Setup::default() };
    let r = render_scene(&scene, Some(&map), &s);
    assert_all_finite(&r, camera);
    let (w, h) = size;
    let (mut err, mut n) = (0.0f32, 0usize);
    for (i, p) in r.means().iter().enumerate() {
        let uv = Vec2::new((i as u32 % w) as f32 + 0.5, (i as u32 / w) as f32 + 0.5) / Vec2::new(w as f32, h as f32);
        match expect(uv) {
            Sees::Value(want) => {
                let e = (p.radiance - want).abs().max_element();
                err = err.max(e);
                n += 1;
            }
            Sees::Black => assert!(p.radiance.max_element() < 1e-6, "{camera}: {uv} is not black"),
            Sees::Skip => {}
        }
    }
    (err, n)
}

/// An equidistant fisheye's direction at film `uv`: the angle from the view axis grows linearly
/// with the distance from the image centre, to half the field of view at the inscribed circle;
/// right in the image is the camera's right (`forward × up`), the top its up.
fn fisheye(position: Vec3, look_at: Vec3, up: Vec3, fov_deg: f32, (w, h): (u32, u32)) -> impl Fn(Vec2) -> Sees {
    let aspect = w as f32 / h as f32;
    let f = (look_at - position).normalize();
    let r = f.cross(up).normalize();
    let u = r.cross(f);
    move |uv| {
        let p = Vec2::new((uv.x - 0.5) * aspect, 0.5 - uv.y);
        let rho = p.length() / (0.5 * aspect.min(1.0));
        // Samples of a pixel within two pixels of the circle may fall either side of it.
        let rim = 4.0 / h as f32;
        if rho > 1.0 + rim {
            return Sees::Black;
        }
        if rho > 1.0 - rim {
            return Sees::Skip;
        }
        let theta = rho * fov_deg.to_radians() / 2.0;
        let phi = p.y.atan2(p.x);
        Sees::Value(pattern(f * theta.cos() + (r * phi.cos() + u * phi.sin()) * theta.sin()))
    }
}

/// 1.5× the worst measured over the cases below (`cargo test --release --test render_panoramic
/// -- --nocapture` prints them): the map's bilinear look-ups and a pixel's spread of directions.
/// A direction off by a pixel costs about 1e-2.
const BOUND: f32 = 3.6e-4;

#[test]
fn an_equirect_render_sees_longitude_and_latitude() {
    // Centre column along +X, columns turning towards +Y to the left, top row up (the map's
    // own convention, so an equirect camera at the origin reproduces the map).
    let expect = |uv: Vec2| {
        let (phi, theta) = ((0.5 - uv.x) * std::f32::consts::TAU, uv.y * std::f32::consts::PI);
        if uv.y < 0.02 || uv.y > 0.98 {
            return Sees::Skip;
        }
        Sees::Value(pattern(Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())))
    };
    let (err, n) = worst("[[camera]]\ntype = \"equirect\"\nposition = [0.0, 0.0, 0.0]\n", (128, 64), expect);
    println!("equirect: {n} pixels, worst {err:.2e}");
    assert!(n > 7000 && err < BOUND, "equirect: {err} over {n} pixels");
}

#[test]
fn fisheye_and_dome_renders_see_their_directions() {
    let cases = [
        ("fisheye 180", Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.6, 1.4), Vec3::Z, 180.0, (96, 64)),
        ("fisheye 220", Vec3::new(0.0, 0.0, 1.0), Vec3::new(-0.3, 1.0, 0.8), Vec3::Z, 220.0, (64, 64)),
        ("dome (fisheye 180 looking up)", Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 2.0), Vec3::Y, 180.0, (64, 64)),
    ];
    for (name, pos, at, up, fov, size) in cases {
        let camera = format!(
            "[[camera]]\ntype = \"fisheye\"\nposition = {:?}\nlook_at = {:?}\nup = {:?}\nfov = {fov}\n",
            pos.to_array(),
            at.to_array(),
            up.to_array()
        );
        let (err, n) = worst(&camera, size, fisheye(pos, at, up, fov, size));
        println!("{name}: {n} pixels, worst {err:.2e}");
        assert!(n > 2500 && err < BOUND, "{name}: {err} over {n} pixels");
        // Mirrored left to right, the same render no longer matches.
        let mirrored = fisheye(pos, at, up, fov, size);
        let (err, _) = worst(&camera, size, |uv| mirrored(Vec2::new(1.0 - uv.x, uv.y)));
        assert!(err > 5.0 * BOUND, "{name}: a mirrored fisheye passes ({err})");
    }
}
