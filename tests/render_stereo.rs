//! Omni-directional stereo panoramas (`stereo = "top-bottom"` on an equirect camera): a small
//! emissive ball straight ahead appears shifted between the eyes by the ODS disparity, in the
//! right direction; one near the zenith, where the eyes merge, does not shift; and the single-eye
//! layouts are the halves of the top-bottom frame.

mod common;

use common::*;
use glam::Vec3;
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::Options;
use lightdepth::scene::Lighting;

const W: u32 = 256;
const IPD: f32 = 0.5;

fn scene_text(stereo: &str, ball: Vec3) -> String {
    format!(
        r#"
[materials.glow]
type = "emissive"
radiance = 1.0

[[mesh]]
name = "ball"
material = "glow"
shape = "sphere"
center = [{}, {}, {}]
radius = 0.05
segments = 32

[[camera]]
type = "equirect"
position = [0.0, 0.0, 0.0]
stereo = "{stereo}"
ipd = {IPD}
"#,
        ball.x, ball.y, ball.z
    )
}

/// Beauty luminance of a full-mode render, `W × h`.
fn render(stereo: &str, ball: Vec3, h: u32) -> Vec<f32> {
    let sc = scene(&scene_text(stereo, ball));
    let opts = Options { lighting: Lighting::Full, max_bounces: 0, ..Options::default() };
    let s = Setup { spp: 16, size: (W, h), opts, filter: Some(FilterSampler::box_filter()), ..Setup::default() };
    let r = render_scene(&sc, None, &s);
    assert_all_finite(&r, "stereo panorama");
    r.means().iter().map(|p| p.radiance.x).collect()
}

/// Value-weighted centroid (column, row) of the rows `rows` of a `W`-wide image.
fn centroid(img: &[f32], rows: std::ops::Range<u32>) -> (f32, f32, f32) {
    let (mut s, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
    for y in rows {
        for x in 0..W {
            let v = img[(y * W + x) as usize] as f64;
            s += v;
            sx += v * (x as f64 + 0.5);
            sy += v * (y as f64 + 0.5);
        }
    }
    ((sx / s) as f32, (sy / s) as f32, s as f32)
}

#[test]
fn the_eyes_see_a_near_ball_apart_by_the_ods_disparity() {
    let d = 1.0f32;
    let img = render("top-bottom", Vec3::new(d, 0.0, 0.0), W);
    let (lx, ly, ls) = centroid(&img, 0..W / 2);
    let (rx, ry, rs) = centroid(&img, W / 2..W);
    // Each eye's ray reaching the ball is tangent to the circle of radius ipd/2, so it turns by
    // asin(ipd / 2d) from the centre's; the left eye (on the +Y side) looks a little towards −Y,
    // which is to the right in the panorama (larger u).
    let shift = (IPD / (2.0 * d)).asin() / std::f32::consts::TAU * W as f32;
    eprintln!(
        "left eye at column {lx:.2}, right eye at {rx:.2}; expected {:.2} and {:.2}",
        128.0 + shift,
        128.0 - shift
    );
    assert!((lx - (128.0 + shift)).abs() < 0.3, "left eye's ball at column {lx}, expected {}", 128.0 + shift);
    assert!((rx - (128.0 - shift)).abs() < 0.3, "right eye's ball at column {rx}, expected {}", 128.0 - shift);
    // Same height in both halves (the horizon), and the same light.
    assert!((ly - 64.0).abs() < 0.3 && (ry - 192.0).abs() < 0.3, "rows {ly}, {ry}");
    assert!((ls / rs - 1.0).abs() < 0.05, "light {ls} against {rs}");
}

#[test]
fn near_the_zenith_the_eyes_merge() {
    // 80° up: above the default merge band (60°–75°), both eyes sit at the centre.
    let e = 80f32.to_radians();
    let img = render("top-bottom", Vec3::new(e.cos(), 0.0, e.sin()) * 1.0, W);
    let (lx, ly, _) = centroid(&img, 0..W / 2);
    let (rx, ry, _) = centroid(&img, W / 2..W);
    assert!((lx - rx).abs() < 0.05, "columns {lx} and {rx}");
    assert!((ly - (ry - 128.0)).abs() < 0.05, "rows {ly} and {ry}");
}

#[test]
fn single_eye_layouts_are_the_halves_of_top_bottom() {
    let ball = Vec3::new(1.0, 0.3, 0.2);
    let both = render("top-bottom", ball, W);
    let (left, right) = (render("left", ball, W / 2), render("right", ball, W / 2));
    let (a, b) = (centroid(&both, 0..W / 2), centroid(&left, 0..W / 2));
    assert!((a.0 - b.0).abs() < 0.1 && (a.1 - b.1).abs() < 0.1, "left eye {a:?} against {b:?}");
    let (a, b) = (centroid(&both, W / 2..W), centroid(&right, 0..W / 2));
    assert!((a.0 - b.0).abs() < 0.1 && (a.1 - 128.0 - b.1).abs() < 0.1, "right eye {a:?} against {b:?}");
}

#[test]
fn the_default_filter_does_not_mix_the_eyes_at_the_seam() {
    // A lamp above, nothing below: each eye's nadir row is black and its zenith row lit, with
    // the default Gaussian filter (1.5 px), whose samples reach across the seam between eyes.
    let text = r#"
[materials.glow]
type = "emissive"
radiance = 1.0

[[mesh]]
name = "ceiling"
material = "glow"
shape = "disk"
center = [0.0, 0.0, 1.0]
radius = 100.0
normal = [0.0, 0.0, -1.0]
segments = 64

[[camera]]
type = "equirect"
position = [0.0, 0.0, 0.0]
stereo = "top-bottom"
ipd = 0.0
"#;
    let sc = scene(text);
    let opts = Options { lighting: Lighting::Full, max_bounces: 0, ..Options::default() };
    let s = Setup { spp: 16, size: (64, 64), opts, ..Setup::default() };
    let r = render_scene(&sc, None, &s);
    let means = r.means();
    let row = |y: usize| means[y * 64..(y + 1) * 64].iter().map(|p| p.radiance.x).sum::<f32>() / 64.0;
    for (y, want) in [(0, 1.0), (31, 0.0), (32, 1.0), (63, 0.0)] {
        assert!((row(y) - want).abs() < 1e-3, "row {y}: {} where {want} is expected", row(y));
    }
}
