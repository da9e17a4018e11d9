//! Depth of field through a thin-lens perspective camera: three small emissive balls on a black
//! background, one on the plane in focus, one nearer and one farther. The blur of each is measured
//! from the rendered image and checked against the thin-lens circle of confusion; the lens keeps
//! each ball's light and its position in the frame, and the image does not depend on the thread
//! count.

mod common;

use common::*;
use glam::Vec3;
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::Options;
use lightdepth::scene::Lighting;
use lightdepth::scene::camera::{Camera, FovAxis, ThinLens};

const W: u32 = 96;
const H: u32 = 64;
const VFOV: f32 = 30.0;
/// Camera at the origin looking along +X; the plane in focus is 4 units away.
const FOCUS: f32 = 4.0;
const APERTURE: f32 = 0.2;
/// Ball radius per unit of depth: every ball's pinhole image is 3 pixels in radius, so each
/// spot gathers about 7 000 hits at 256 spp (1.2% noise on its total).
const BALL: f32 = 0.025;

/// (depth along the view axis, lateral offset along +Y: left in the image, pixel column it
/// projects to through the lens centre).
const BALLS: [(f32, f32, f32); 3] = [(2.0, 0.46894, 20.0), (FOCUS, 0.0, 48.0), (8.0, -1.87550, 76.0)];

fn balls_scene() -> String {
    let mut s = String::from("[materials.glow]\ntype = \"emissive\"\nradiance = 1.0\ntwo_sided = true\n");
    for (i, (z, y, _)) in BALLS.iter().enumerate() {
        let r = BALL * z;
        s += &format!(
            "\n[[mesh]]\nname = \"ball{i}\"\nclass = \"synthetic\"\nmaterial = \"glow\"\nshape = \"sphere\"\n\
             center = [{z}, {y}, 0.0]\nradius = {r}\nsegments = 32\n"
        );
    }
    s + "\n[[camera]]\ntype = \"perspective\"\nposition = [0.0, 0.0, 0.0]\nlook_at = [4.0, 0.0, 0.0]\nfov = 30.0\n"
}

fn camera(lens: Option<ThinLens>) -> Camera {
    Camera::Perspective {
        position: Vec3::ZERO,
        look_at: Vec3::X,
        up: Vec3::Z,
        fov_deg: VFOV,
        fov_axis: FovAxis::Vertical,
        lens,
    }
}

fn render(lens: Option<ThinLens>, threads: usize) -> Vec<f32> {
    let scene = scene(&balls_scene());
    let opts = Options { lighting: Lighting::Full, max_bounces: 0, ..Options::default() };
    let s = Setup { spp: 256, size: (W, H), opts, threads, ..Setup::default() };
    let r = render_with_camera(&scene, None, &s, &camera(lens), FilterSampler::box_filter());
    assert_all_finite(&r, "thin-lens balls");
    r.means().iter().map(|p| p.radiance.x).collect()
}

/// A ball's spot in a window of ±14 pixels around column `cx`: total, centroid, and the mean
/// squared distance from the centroid (pixel centres, weighted by value).
fn spot(img: &[f32], cx: f32) -> (f32, (f32, f32), f32) {
    let (x0, x1) = ((cx - 14.0).max(0.0) as u32, ((cx + 14.0) as u32).min(W));
    let (y0, y1) = (32 - 14, 32 + 14);
    let mut sum = 0.0f64;
    let (mut mx, mut my) = (0.0f64, 0.0f64);
    for y in y0..y1 {
        for x in x0..x1 {
            let v = img[(y * W + x) as usize] as f64;
            sum += v;
            mx += v * (x as f64 + 0.5);
            my += v * (y as f64 + 0.5);
        }
    }
    let (mx, my) = (mx / sum, my / sum);
    let mut r2 = 0.0f64;
    for y in y0..y1 {
        for x in x0..x1 {
            let v = img[(y * W + x) as usize] as f64;
            r2 += v * ((x as f64 + 0.5 - mx).powi(2) + (y as f64 + 0.5 - my).powi(2));
        }
    }
    (sum as f32, (mx as f32, my as f32), (r2 / sum) as f32)
}

/// The blur radius in pixels: the lens convolves the ball's pinhole image with a uniform disk of
/// radius ρ, whose E[r²] is ρ²/2, and the second moments of convolved images add.
fn blur_radius(r2_lens: f32, r2_pinhole: f32) -> f32 {
    (2.0 * (r2_lens - r2_pinhole)).max(0.0).sqrt()
}

#[test]
fn blur_follows_the_thin_lens_circle_of_confusion() {
    let lens = ThinLens { radius: APERTURE, focus_distance: FOCUS };
    let pinhole = render(None, 2);
    let dof = render(Some(lens), 2);
    let t = (VFOV.to_radians() / 2.0).tan();
    for &(z, _, cx) in &BALLS {
        // The lens point a reaches the plane in focus at a·(1 − d/z) off the ball's pinhole
        // image: a disk of radius R·|1 − d/z| there, H / (2·d·tan(fov/2)) pixels per unit.
        let expected = APERTURE * (1.0 - FOCUS / z).abs() * H as f32 / (2.0 * FOCUS * t);
        let (sum_p, c_p, r2_p) = spot(&pinhole, cx);
        let (sum_d, c_d, r2_d) = spot(&dof, cx);
        let blurred = blur_radius(r2_d, r2_p);
        eprintln!(
            "ball at {z}: blur {blurred:.3} px (thin lens {expected:.3}), light {sum_d:.3} vs {sum_p:.3} (pinhole)"
        );
        if z == FOCUS {
            assert!(blurred < 0.2, "the ball on the plane in focus stays sharp: {blurred} px");
        } else {
            assert!(
                (blurred - expected).abs() < 0.03 * expected,
                "ball at {z}: blur {blurred} px, thin lens {expected} px"
            );
        }
        // The lens moves no light out of the spot and no spot off the ball's image.
        assert!((sum_d / sum_p - 1.0).abs() < 0.04, "ball at {z}: light {sum_d} with the lens, {sum_p} without");
        assert!((c_d.0 - cx).abs() < 0.2 && (c_d.1 - 32.0).abs() < 0.2, "ball at {z}: spot centred at {c_d:?}");
        assert!((c_p.0 - cx).abs() < 0.2 && (c_p.1 - 32.0).abs() < 0.2, "ball at {z}: pinhole spot at {c_p:?}");
    }
}

#[test]
fn lens_images_do_not_depend_on_the_thread_count() {
    let lens = Some(ThinLens { radius: APERTURE, focus_distance: FOCUS });
    let (one, two) = (render(lens, 1), render(lens, 2));
    assert!(one.iter().zip(&two).all(|(a, b)| a.to_bits() == b.to_bits()), "1 and 2 threads differ");
}

/// A lens camera in a light-depth scene with a support floor, far from the world origin: every
/// pass stays finite, and the depth pass where the lens is focused (on the floor) is the pinhole's.
#[test]
fn lens_cameras_in_light_depth_scenes_stay_finite() {
    use common::hard_cases::{plain, room, room_map};
    let o = Vec3::splat(1e4);
    let cam = |lens: &str| {
        format!(
            "[[camera]]\ntype = \"perspective\"\nposition = [{}, {}, {}]\nlook_at = [{}, {}, {}]\nfov = 60.0\n{lens}",
            o.x - 1.5,
            o.y - 1.0,
            o.z + 1.2,
            o.x,
            o.y,
            o.z
        )
    };
    let map = room_map(o + Vec3::new(0.0, 0.0, 1.2), Vec3::ZERO, plain);
    let setup = Setup { spp: 8, ..Setup::default() };
    let lens = render_scene(&scene(&(room("", o) + &cam("aperture_radius = 0.05\n"))), Some(&map), &setup);
    let pinhole = render_scene(&scene(&(room("", o) + &cam(""))), Some(&map), &setup);
    assert_all_finite(&lens, "lens camera 1e4 units out");
    let at = |r: &Rendered| r.means()[16 * 48 + 24].depth;
    assert!(
        (at(&lens) / at(&pinhole) - 1.0).abs() < 0.02,
        "depth at the focus: {} with the lens, {} without",
        at(&lens),
        at(&pinhole)
    );
}
