//! Caustic regularization (`[render] caustic_roughness`): a mirror ball over a support floor under
//! a small, bright ceiling lamp of the map. Exact specular paths bring the lamp's reflection to the
//! floor only through cosine bounces that happen to hit its image in the ball (fireflies);
//! regularized, the mirror is a narrow GGX reflector on those paths, light sampling reaches the
//! lamp through it, and the same light arrives as a smooth glow.

mod common;

use common::hard_cases::ceiling_lamp_map;
use common::*;
use lightdepth::image::film::PixelMean;
use lightdepth::method::integrator::Options;

/// The mirror ball and the camera, after [`GREY_ROOM`].
const BALL: &str = r#"
[materials.mirror]
type = "mirror"
reflectance = 0.95

[[mesh]]
name = "ball"
class = "synthetic"
material = "mirror"
shape = "sphere"
center = [0.0, 0.0, 0.45]
radius = 0.35

[[camera]]
type = "perspective"
position = [-1.6, -1.6, 1.4]
look_at = [0.0, 0.0, 0.2]
up = [0.0, 0.0, 1.0]
fov = 50.0
"#;

/// Map origin at (0.3, 0.2, 1.5): a grey room with a 0.4 m square lamp of radiance 150 on the
/// ceiling above the ball.
fn lamp_map() -> lightdepth::map::LightDepthMap {
    ceiling_lamp_map((0.2, 0.1), 0.2, 150.0, 0.25)
}

/// Luminance of the floor pixels (alpha 0) and how many of them stand out of their 5×5
/// neighbourhood's median by more than 25% (and 0.02): fireflies.
fn floor_stats(px: &[PixelMean], (w, h): (u32, u32)) -> (f64, usize, usize) {
    let (w, h) = (w as usize, h as usize);
    let y = |i: usize| {
        let c = px[i].radiance;
        0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
    };
    let (mut sum, mut n, mut spikes) = (0.0f64, 0usize, 0usize);
    for j in 2..h - 2 {
        for i in 2..w - 2 {
            let k = j * w + i;
            if px[k].alpha > 0.0 {
                continue;
            }
            let mut hood: Vec<f32> = (0..25).map(|q| y((j + q / 5 - 2) * w + i + q % 5 - 2)).collect();
            hood.sort_by(f32::total_cmp);
            let med = hood[12];
            let v = y(k);
            sum += v as f64;
            n += 1;
            if v > med * 1.25 && v > med + 0.02 {
                spikes += 1;
            }
        }
    }
    (sum / n as f64, n, spikes)
}

/// Under both patch models (the facing one and the surface one, the default), with
/// the floor's bounce over the cosine hemisphere: the firefly count scales with the floor's
/// albedo estimate π·M/E0, through which every bounce off the floor passes, and the surface
/// model's E0 makes that albedo higher on this floor. Its regularized floor therefore keeps more
/// pixels above the spike threshold (5 against 2 facing, 19 exact for both): the threshold meets
/// brighter bounce light. Each model is held to what it measured with margin: a third of the
/// exact count with facing patches, half with surface patches. With the default guided bounce (towards the ball) the
/// regularized floor has none left (31 exact), held to a quarter. The test prints the counts:
/// `cargo test --release --test render_caustics -- --nocapture`.
#[test]
fn regularized_mirror_caustic_keeps_its_light_without_the_fireflies() {
    let scene = scene(&format!("{GREY_ROOM}{BALL}"));
    let map = lamp_map();
    let size = (96, 64);
    for (emitter_cosines, guided_support_bounce, cut) in [(false, false, 3), (true, false, 2), (true, true, 4)] {
        let setup = |alpha: Option<f32>, max_bounces: u32| Setup {
            spp: 64,
            size,
            opts: Options {
                caustic_alpha: alpha,
                clamp_indirect: None,
                emitter_cosines,
                guided_support_bounce,
                max_bounces,
                ..Options::default()
            },
            ..Setup::default()
        };
        let exact = render_scene(&scene, Some(&map), &setup(None, 8));
        let soft = render_scene(&scene, Some(&map), &setup(Some(0.25), 8));
        assert_all_finite(&exact, "exact caustics");
        assert_all_finite(&soft, "regularized caustics");
        let (m_exact, n, s_exact) = floor_stats(&exact.means(), size);
        let (m_soft, _, s_soft) = floor_stats(&soft.means(), size);
        // Without the ball's light on the floor (its paths cut off), to show that there is some.
        let (m_dark, _, _) = floor_stats(&render_scene(&scene, Some(&map), &setup(None, 0)).means(), size);
        eprintln!(
            "emitter cosines {emitter_cosines}, guided bounce {guided_support_bounce}: floor pixels {n}: mean {m_exact:.4} exact, {m_soft:.4} regularized, \
             {m_dark:.4} without bounces; fireflies {s_exact} exact, {s_soft} regularized"
        );
        // The convex mirror spreads the lamp's light thin: about 1% of the floor's mean.
        assert!(m_exact > m_dark * 1.005, "the mirror must add light to the floor ({m_exact} vs {m_dark})");
        // The regularized glow carries nearly the same light. The rough lobe loses some of the
        // caustic's own light at the ball's grazing rims (0.5% of the floor's mean here), which
        // is what the option trades for the fireflies.
        assert!((m_soft - m_exact).abs() <= 0.015 * m_exact, "regularized mean {m_soft} vs exact {m_exact}");
        assert!(s_exact >= 15, "the exact caustic should be noisy at 64 spp ({s_exact} fireflies)");
        assert!(s_soft * cut <= s_exact, "regularization should cut the fireflies: {s_soft} vs {s_exact}");
    }
}

#[test]
fn regularization_is_off_unless_asked_and_leaves_camera_reflections_sharp() {
    let scene = scene(&format!("{GREY_ROOM}{BALL}"));
    let map = lamp_map();
    // Off unless asked: neither the integrator's defaults nor a scene without the key regularize.
    assert_eq!(Options::default().caustic_alpha, None);
    assert_eq!(Options::from_settings(&scene.settings, scene.settings.lighting).caustic_alpha, None);
    let asked = common::scene(&format!("[render]\ncaustic_roughness = 0.5\n{GREY_ROOM}{BALL}"));
    assert_eq!(Options::from_settings(&asked.settings, asked.settings.lighting).caustic_alpha, Some(0.25));
    let a = render_scene(&scene, Some(&map), &Setup { spp: 8, size: (48, 32), ..Setup::default() });
    // Pixels whose camera ray meets the ball first and reflects into the room see the same mirror
    // image with or without regularization (only paths that scattered diffusely change). The
    // ball's own pixels differ only where their reflected ray reaches the floor and bounces on.
    let soft = render_scene(
        &scene,
        Some(&map),
        &Setup {
            opts: Options { caustic_alpha: Some(0.25), ..Options::default() },
            ..Setup { spp: 8, size: (48, 32), ..Setup::default() }
        },
    );
    let (ma, ms) = (a.means(), soft.means());
    let same_ball = ma.iter().zip(&ms).filter(|(x, y)| x.alpha == 1.0 && x.radiance == y.radiance).count();
    let ball = ma.iter().filter(|x| x.alpha == 1.0).count();
    assert!(ball > 50, "the ball should cover the frame's centre ({ball} pixels)");
    assert!(same_ball * 4 >= ball, "{same_ball} of {ball} ball pixels unchanged: camera reflections must stay exact");
}
