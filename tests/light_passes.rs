//! Light passes (`--light-passes`): the beauty split by how its light reached the camera. On the
//! default scene, in each lighting mode: the beauty is bit for bit the render's without them,
//! the passes add up to it pixel by pixel, each pass lies where its light can come from (no
//! diffuse light where the camera sees only the room, no plate where it sees only synthetic
//! objects), every pass the scene calls for is there, direct light only (one bounce) leaves the
//! indirect passes empty, and a resumed render's passes are the single render's.

mod common;

use common::*;
use glam::Vec3;
use lightdepth::image::film::Film;
use lightdepth::image::filter::FilterSampler;
use lightdepth::image::light_passes::{COUNT, LightPass, NAMES};
use lightdepth::map::LightDepthMap;
use lightdepth::method::integrator::Options;
use lightdepth::render::Start;
use lightdepth::scene::{Lighting, Scene};

const SIZE: (u32, u32) = (64, 36);

fn default_scene() -> Scene {
    Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml")).unwrap()
}

fn map_for(sc: &Scene, lighting: Lighting) -> Option<LightDepthMap> {
    let mut map = sc.load_map().unwrap().unwrap();
    match lighting {
        Lighting::Full => None,
        Lighting::Directional => {
            map.make_directional();
            Some(map)
        }
        Lighting::LightDepth => Some(map),
    }
}

struct Job<'a> {
    lighting: Lighting,
    map: Option<&'a LightDepthMap>,
    camera: &'a str,
    max_bounces: Option<u32>,
    spp: u32,
}

fn render(sc: &Scene, j: &Job<'_>, light_passes: bool, start: Option<Start>) -> Rendered {
    let mut opts = Options::from_settings(&sc.settings, j.lighting);
    if let Some(b) = j.max_bounces {
        opts.max_bounces = b;
    }
    let s = Setup { opts, spp: j.spp, size: SIZE, light_passes, start, ..Setup::default() };
    let camera = &sc.camera(Some(j.camera)).unwrap().camera;
    let r = render_with_camera(sc, j.map, &s, camera, FilterSampler::gaussian(1.5));
    assert_all_finite(&r, "light passes");
    r
}

/// Each pass's total over the frame.
fn totals(f: &Film) -> [f32; COUNT] {
    let mut t = [0f32; COUNT];
    for l in &f.lights {
        for (t, v) in t.iter_mut().zip(&l.0) {
            *t += v.x + v.y + v.z;
        }
    }
    t
}

fn pass(f: &Film, i: usize, p: LightPass) -> Vec3 {
    f.lights[i].0[p as usize]
}

/// The passes add up to the beauty in every pixel's sums (to the rounding of a different order
/// of additions), and the beauty is the render's without light passes, bit for bit.
fn check_sums(with: &Film, without: &Film, what: &str) {
    assert!(with.has_lights() && !without.has_lights(), "{what}");
    for (i, (p, q)) in with.pixels.iter().zip(&without.pixels).enumerate() {
        assert_eq!(format!("{p:?}"), format!("{q:?}"), "{what}: pixel {i}'s sums differ with light passes");
        let parts = with.lights[i].0;
        let total: Vec3 = parts.iter().copied().sum();
        let scale: f32 = parts.iter().map(|v| v.abs().max_element()).sum::<f32>() + 1e-6;
        let err = (total - p.radiance).abs().max_element();
        assert!(
            err <= 1e-5 * scale,
            "{what}: pixel {i}: passes add up to {total}, the beauty is {} ({parts:?})",
            p.radiance
        );
    }
}

#[test]
fn light_passes_add_up_to_the_beauty_and_lie_where_their_light_comes_from() {
    let sc = default_scene();
    for lighting in [Lighting::LightDepth, Lighting::Directional] {
        let map = map_for(&sc, lighting);
        let job = Job { lighting, map: map.as_ref(), camera: "main", max_bounces: None, spp: 8 };
        let with = render(&sc, &job, true, None);
        let without = render(&sc, &job, false, None);
        let what = format!("{lighting}");
        check_sums(&with.film, &without.film, &what);
        let means = with.means();
        let (mut real, mut synthetic) = (0, 0);
        for (i, m) in means.iter().enumerate() {
            let lobes = [
                LightPass::Emission,
                LightPass::DiffuseDirect,
                LightPass::DiffuseIndirect,
                LightPass::SpecularDirect,
                LightPass::SpecularIndirect,
                LightPass::TransmissionDirect,
                LightPass::TransmissionIndirect,
            ];
            if m.alpha == 0.0 {
                // Every camera sample met the room first: its plate, or a support surface (room
                // points the map cannot see, like the floor under the table, are shaded with
                // their material, and their light is still their class's).
                real += 1;
                for p in lobes {
                    assert_eq!(
                        pass(&with.film, i, p),
                        Vec3::ZERO,
                        "{what}: pixel {i} sees only the room, and has {}",
                        NAMES[p as usize]
                    );
                }
            } else if m.alpha == 1.0 {
                synthetic += 1;
                for p in [LightPass::Environment, LightPass::Support, LightPass::SupportCg] {
                    assert_eq!(
                        pass(&with.film, i, p),
                        Vec3::ZERO,
                        "{what}: pixel {i} sees only synthetic objects, and has {}",
                        NAMES[p as usize]
                    );
                }
            }
        }
        assert!(real > 1000 && synthetic > 100, "{what}: {real} room pixels, {synthetic} synthetic ones");
        // The default scene calls for every pass but synthetic emission (its lamp is the room's,
        // in the map) and direct transmission (the glass ball is smooth and closed: what it
        // refracts is met inside it first): the plate, the support surfaces with the objects'
        // shadows and their light, the diffuse balls and carpet, the mirror and gold balls, the
        // glass ball.
        let t = totals(&with.film);
        for (k, name) in NAMES.iter().enumerate() {
            if k == LightPass::Emission as usize {
                assert_eq!(t[k], 0.0, "{what}: {name}");
            } else if k == LightPass::TransmissionDirect as usize {
                assert!(t[k] <= 1e-3 * t[LightPass::TransmissionIndirect as usize], "{what}: {name}: {t:?}");
            } else {
                assert!(t[k] > 0.0, "{what}: {name} is empty: {t:?}");
            }
        }
    }
}

#[test]
fn in_full_lighting_the_lamp_is_emission_and_the_room_is_shaded_by_lobe() {
    let sc = default_scene();
    // The panorama sees the ceiling lamp.
    let job = Job { lighting: Lighting::Full, map: None, camera: "pano", max_bounces: None, spp: 4 };
    let with = render(&sc, &job, true, None);
    let without = render(&sc, &job, false, None);
    check_sums(&with.film, &without.film, "full");
    let t = totals(&with.film);
    // No map: nothing is plate or support.
    for p in [LightPass::Environment, LightPass::Support, LightPass::SupportCg] {
        assert_eq!(t[p as usize], 0.0, "full: {}", NAMES[p as usize]);
    }
    for p in [
        LightPass::Emission,
        LightPass::DiffuseDirect,
        LightPass::DiffuseIndirect,
        LightPass::SpecularDirect,
        LightPass::TransmissionIndirect,
    ] {
        assert!(t[p as usize] > 0.0, "full: {} is empty: {t:?}", NAMES[p as usize]);
    }
    // The lamp's pixels hold its radiance as emission.
    let lamp = (0..with.film.pixels.len())
        .filter(|&i| pass(&with.film, i, LightPass::Emission).x > 19.0 * with.film.pixels[i].samples as f32)
        .count();
    assert!(lamp > 0, "no pixel shows the lamp at its radiance");
}

#[test]
fn direct_light_only_leaves_the_indirect_passes_empty() {
    let sc = default_scene();
    for lighting in [Lighting::LightDepth, Lighting::Full] {
        let map = map_for(&sc, lighting);
        let job = Job { lighting, map: map.as_ref(), camera: "main", max_bounces: Some(1), spp: 4 };
        let with = render(&sc, &job, true, None);
        let without = render(&sc, &job, false, None);
        check_sums(&with.film, &without.film, "one bounce");
        let t = totals(&with.film);
        for p in [LightPass::DiffuseIndirect, LightPass::SpecularIndirect, LightPass::TransmissionIndirect] {
            assert_eq!(t[p as usize], 0.0, "{lighting}, one bounce: {}", NAMES[p as usize]);
        }
        for p in [LightPass::DiffuseDirect, LightPass::SpecularDirect] {
            assert!(t[p as usize] > 0.0, "{lighting}, one bounce: {} is empty", NAMES[p as usize]);
        }
    }
}

#[test]
fn a_resumed_render_has_the_single_renders_light_passes() {
    let sc = default_scene();
    let map = map_for(&sc, Lighting::LightDepth);
    let job = |spp| Job { lighting: Lighting::LightDepth, map: map.as_ref(), camera: "main", max_bounces: None, spp };
    let single = render(&sc, &job(12), true, None);
    let early = render(&sc, &job(5), true, None);
    let start = Start { film: early.film, rays: early.rays };
    let resumed = render(&sc, &job(12), true, Some(start));
    assert_eq!(format!("{:?}", single.film.pixels), format!("{:?}", resumed.film.pixels));
    assert_eq!(format!("{:?}", single.film.lights), format!("{:?}", resumed.film.lights));
}
