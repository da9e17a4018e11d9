//! `clamp_indirect` bounds every indirect contribution: in a room lit only through bounces (a
//! lamp that shines on the ceiling alone), no sample of a pixel brings more than `max_bounces`
//! times the clamp, so no pixel mean exceeds it, while the unclamped render is far brighter; a
//! looser clamp takes less away, and clamping never adds light.

mod common;

use common::*;
use lightdepth::method::integrator::Options;
use lightdepth::scene::Lighting;

const ROOM: &str = r#"
[materials.grey]
type = "diffuse"
albedo = 0.7

[materials.lamp]
type = "emissive"
radiance = 50.0
two_sided = false

[[mesh]]
name = "room"
class = "synthetic"
material = "grey"
shape = "box"
min = [-2.0, -2.0, 0.0]
max = [2.0, 2.0, 2.5]
inward = true

# A panel 30 cm under the ceiling that lights the ceiling only: its front faces up.
[[mesh]]
name = "lamp"
class = "synthetic"
material = "lamp"
shape = "quad"
corners = [[-0.3, -0.3, 2.2], [0.3, -0.3, 2.2], [0.3, 0.3, 2.2], [-0.3, 0.3, 2.2]]

[[camera]]
type = "perspective"
position = [0.0, -1.8, 1.2]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
"#;

const BOUNCES: u32 = 8;

fn render(clamp: Option<f32>) -> Vec<f32> {
    let scene = scene(ROOM);
    let opts = Options { lighting: Lighting::Full, max_bounces: BOUNCES, clamp_indirect: clamp, ..Options::default() };
    let s = Setup { spp: 64, size: (48, 32), opts, ..Setup::default() };
    let r = render_scene(&scene, None, &s);
    assert_all_finite(&r, "clamp room");
    r.means().iter().map(|p| 0.2126 * p.radiance.x + 0.7152 * p.radiance.y + 0.0722 * p.radiance.z).collect()
}

#[test]
fn the_indirect_clamp_bounds_every_pixel() {
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    let max = |v: &[f32]| v.iter().copied().fold(0.0f32, f32::max);
    let free = render(None);
    let tight = 1e-3;
    let clamped = render(Some(tight));
    let loose = render(Some(0.5));
    println!(
        "mean luminance: unclamped {:.4}, clamp 0.5 {:.4}, clamp {tight} {:.5} (max pixel {:.5}, unclamped {:.4})",
        mean(&free),
        mean(&loose),
        mean(&clamped),
        max(&clamped),
        max(&free)
    );
    // Every sample of every pixel: at most one clamped contribution per bounce.
    assert!(
        max(&clamped) <= BOUNCES as f32 * tight * 1.0001,
        "a pixel at {} over {BOUNCES} × the clamp {tight}",
        max(&clamped)
    );
    assert!(mean(&free) > 100.0 * max(&clamped) as f64, "the room is lit too weakly to tell: {}", mean(&free));
    assert!(mean(&clamped) < mean(&loose) && mean(&loose) <= mean(&free) * 1.0001);
}
