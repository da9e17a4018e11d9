//! The support bounce (`[render] support_bounce`): a support point's bounce only brings light that
//! synthetic objects add, so by default it is drawn towards their bounding spheres instead of over
//! the cosine hemisphere. On a support floor lit by a lamp of the map, with a bright diffuse ball,
//! a small synthetic emitter, a rug (flat: its bounding sphere is large, so its weight must follow
//! how much of it is seen) and a mirror ball on it, both strategies must give the floor the same
//! light (the guided one stays unbiased, its MIS with the emitter's light sampling included), and
//! the guided one must give less noise where the synthetic objects light the floor.

mod common;

use common::hard_cases::ceiling_lamp_map;
use common::*;
use glam::Vec3;
use lightdepth::method::integrator::Options;

const CAMERA: &str = r#"
[[camera]]
type = "perspective"
position = [0.0, -1.8, 1.5]
look_at = [0.0, 0.0, 0.1]
up = [0.0, 0.0, 1.0]
fov = 55.0
"#;

const OBJECTS: &str = r#"
[materials.white]
type = "diffuse"
albedo = [0.9, 0.3, 0.2]

[materials.glow]
type = "emissive"
radiance = 40.0
albedo = 0.5

[materials.mirror]
type = "mirror"
reflectance = 0.95

[[mesh]]
name = "ball"
class = "synthetic"
material = "white"
shape = "sphere"
center = [0.0, 0.0, 0.4]
radius = 0.4

[[mesh]]
name = "glow"
class = "synthetic"
material = "glow"
shape = "sphere"
center = [0.7, -0.5, 0.12]
radius = 0.06

[materials.rug]
type = "diffuse"
albedo = [0.2, 0.8, 0.3]

[[mesh]]
name = "rug"
class = "synthetic"
material = "rug"
shape = "quad"
corners = [[-1.2, -0.9, 0.005], [-0.2, -0.9, 0.005], [-0.2, 0.1, 0.005], [-1.2, 0.1, 0.005]]

[[mesh]]
name = "mirror"
class = "synthetic"
material = "mirror"
shape = "sphere"
center = [-0.6, 0.6, 0.25]
radius = 0.25
"#;

/// A grey room with a 0.5 m square lamp of radiance 60 on the ceiling, off to one side.
fn lamp_map() -> lightdepth::map::LightDepthMap {
    ceiling_lamp_map((0.8, -0.3), 0.25, 60.0, 0.3)
}

fn luminance(c: Vec3) -> f64 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64
}

#[test]
fn guided_support_bounce_keeps_the_floor_light_and_cuts_its_noise() {
    let scene = scene(&format!("{GREY_ROOM}{OBJECTS}{CAMERA}"));
    let map = lamp_map();
    let size = (64, 48);
    let render = |guided: bool, seed: u64, spp: u32| {
        let opts = Options { guided_support_bounce: guided, clamp_indirect: None, ..Options::default() };
        let r = render_scene(&scene, Some(&map), &Setup { spp, size, seed, opts, ..Setup::default() });
        assert_all_finite(&r, if guided { "guided bounce" } else { "cosine bounce" });
        r.means()
    };
    let (g1, g2) = (render(true, 1, 64), render(true, 2, 64));
    let (c1, c2) = (render(false, 1, 64), render(false, 2, 64));
    // The floor (alpha 0) where the synthetic objects add light: brighter than its photograph by
    // over 2% in a long cosine render.
    let reference = render(false, 9, 512);
    let lit: Vec<usize> = (0..reference.len())
        .filter(|&i| {
            reference[i].alpha == 0.0 && luminance(reference[i].radiance) > 1.02 * luminance(reference[i].plate) + 1e-3
        })
        .collect();
    let floor: Vec<usize> = (0..reference.len()).filter(|&i| reference[i].alpha == 0.0).collect();
    assert!(lit.len() > 100, "the objects should light part of the floor ({} pixels)", lit.len());
    let mean = |px: &[lightdepth::image::film::PixelMean], set: &[usize]| {
        set.iter().map(|&i| luminance(px[i].radiance)).sum::<f64>() / set.len() as f64
    };
    let rel_mse = |a: &[lightdepth::image::film::PixelMean], b: &[lightdepth::image::film::PixelMean]| {
        lit.iter()
            .map(|&i| {
                let (x, y) = (luminance(a[i].radiance), luminance(b[i].radiance));
                (x - y).powi(2) / (((x + y) / 2.0).powi(2) + 0.01)
            })
            .sum::<f64>()
            / lit.len() as f64
    };
    let (added_g, added_c, added_ref) = [(&g1, &g2), (&c1, &c2), (&reference, &reference)]
        .map(|(a, b)| {
            let plate = lit.iter().map(|&i| luminance(a[i].plate)).sum::<f64>() / lit.len() as f64;
            (mean(a, &lit) + mean(b, &lit)) / 2.0 - plate
        })
        .into();
    let (noise_g, noise_c) = (rel_mse(&g1, &g2), rel_mse(&c1, &c2));
    let (floor_g, floor_c) =
        ((mean(&g1, &floor) + mean(&g2, &floor)) / 2.0, (mean(&c1, &floor) + mean(&c2, &floor)) / 2.0);
    eprintln!(
        "lit floor pixels {}: light the objects add {added_g:.5} guided, {added_c:.5} cosine, {added_ref:.5} reference; \
         two-seed relMSE {noise_g:.3e} guided, {noise_c:.3e} cosine; floor mean {floor_g:.5} guided, {floor_c:.5} cosine",
        lit.len()
    );
    // Same light. The lit pixels were chosen on the reference, which biases it up a little where
    // its noise made them bright, so the two strategies are compared with each other: 0.4% apart
    // here (measured). Over six seed pairs at 1024 spp, what the objects add to the whole floor
    // differed by −0.00002 ± 0.00007 (0.05% of it). Held to 3% of each other, 5% of the
    // reference, and the whole floor's mean to 0.5%.
    assert!((added_g / added_c - 1.0).abs() < 0.03, "guided adds {added_g}, cosine {added_c}");
    assert!((added_g / added_ref - 1.0).abs() < 0.05, "guided adds {added_g}, reference {added_ref}");
    assert!((floor_g / floor_c - 1.0).abs() < 0.005, "floor mean {floor_g} guided against {floor_c} cosine");
    // Less noise where the objects light the floor (the two-seed relMSE printed above: 2.5e-3
    // against 6.4e-3).
    assert!(noise_g < 0.5 * noise_c, "guided relMSE {noise_g} against cosine {noise_c}");
}

/// The scene file's `support_bounce` reaches the integrator: guided by default, cosine when
/// asked, and a misspelt value is refused with the names it accepts.
#[test]
fn support_bounce_setting_reaches_the_integrator() {
    let options = |render: &str| {
        let s = scene(&format!("{render}{GREY_ROOM}{CAMERA}"));
        Options::from_settings(&s.settings, s.settings.lighting)
    };
    assert!(options("").guided_support_bounce);
    assert!(options("[render]\nsupport_bounce = \"guided\"\n").guided_support_bounce);
    assert!(!options("[render]\nsupport_bounce = \"cosine\"\n").guided_support_bounce);
    let bad = lightdepth::scene::Scene::from_toml_str(
        &format!("[render]\nsupport_bounce = \"towards\"\n{GREY_ROOM}{CAMERA}"),
        std::path::Path::new("inline.toml"),
    );
    let Err(e) = bad else { panic!("an unknown support_bounce must be an error") };
    let e = e.to_string();
    assert!(e.contains("guided, cosine"), "{e}");
}
