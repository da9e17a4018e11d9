//! Validation of the method against ground truth (docs/accuracy.md), correctness not time.
//!
//! The scene `scenes/validation/room.toml` is a modelled room lit by a lamp. Its empty room is
//! captured here as a light-depth map (full mode, equirect, at the map origin); the CG objects are
//! rendered into that map (light-depth mode) and into the same map with its depth dropped
//! (directional mode, the traditional baseline), and both are compared with a full path-traced
//! render of room + objects (ground truth). Regions are defined from the scene's geometry: the
//! objects' shadow on the support floor, the inside of the mirror ball's silhouette, the support
//! floor far from any object, and the rest of the frame.

mod common;

use std::path::Path;
use std::sync::OnceLock;

use common::*;
use glam::{Vec2, Vec3};
use lightdepth::image::film::PixelMean;
use lightdepth::image::filter::FilterSampler;
use lightdepth::map::LightDepthMap;
use lightdepth::method::integrator::Options;
use lightdepth::output::compare::{Metrics, metrics};
use lightdepth::scene::camera::Camera;
use lightdepth::scene::{Lighting, Scene, SupportEstimator};

/// Capture point (the scene's `[map] origin`).
const CAPTURE_AT: Vec3 = Vec3::new(0.3, 1.0, 1.3);
const MAP_SIZE: (u32, u32) = (256, 128);
const MAP_SPP: u32 = 128;
const FRAME: (u32, u32) = (96, 72);
const TRUTH_SPP: u32 = 512;
const RENDER_SPP: u32 = 128;
const CAMERAS: [&str; 2] = ["capture", "displaced"];

/// The support estimator under test: the control variate, unbiased and all but noiseless where
/// nothing is blocked. (Eq. 3 as written is unbiased too but far noisier here: its light samples
/// are drawn by the map's luminance as seen from the capture point, and wall texels close to a
/// floor point get weights up to ~(z/d)² larger than their pdf — measured at 256 spp, relMSE vs
/// ground truth 0.74 over the frame, 2.6 in the shadow, against 0.044 and 0.29 for the control
/// variate; see docs/accuracy.md for the estimators' efficiency.)
const EST: SupportEstimator = SupportEstimator::ControlVariate;

const DIFFUSE_BALL: (Vec3, f32) = (Vec3::new(-0.5, -0.5, 0.3), 0.3);
const MIRROR_BALL: (Vec3, f32) = (Vec3::new(0.5, -0.2, 0.3), 0.3);
/// Lamp panel corners (x and y ranges) at height 2.39.
const LAMP: ([f32; 2], [f32; 2], f32) = ([0.75, 1.25], [-0.85, -0.35], 2.39);

fn load_scene() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/validation/room.toml");
    let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    // The constants above are the file's geometry.
    let origin = scene.map.as_ref().expect("[map]").transform.origin;
    assert_eq!(origin, CAPTURE_AT, "capture point of {}", path.display());
    scene
}

struct Fixture {
    scene: Scene,
    map: LightDepthMap,
    /// Per camera (capture, displaced): ground truth, light-depth and directional renders, and
    /// the regions.
    views: Vec<View>,
}

struct View {
    truth: Vec<PixelMean>,
    light_depth: Vec<PixelMean>,
    directional: Vec<PixelMean>,
    regions: Regions,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let scene = load_scene();
        let map = capture_map(&scene, CAPTURE_AT, MAP_SIZE, MAP_SPP, 7);
        let mut dir_map = map.clone();
        dir_map.make_directional();
        let views = CAMERAS
            .iter()
            .map(|c| {
                let truth = render(&scene, None, c, Lighting::Full, EST, TRUTH_SPP, 11).means();
                let light_depth =
                    render(&scene, Some(&map), c, Lighting::LightDepth, EST, RENDER_SPP, render_seed()).means();
                let directional =
                    render(&scene, Some(&dir_map), c, Lighting::Directional, EST, RENDER_SPP, render_seed()).means();
                let regions = regions(&scene.camera(Some(c)).unwrap().camera, &truth);
                View { truth, light_depth, directional, regions }
            })
            .collect();
        Fixture { scene, map, views }
    })
}

/// The seed of the method's and the baseline's renders: 3, or `LIGHTDEPTH_SEED`. The bounds
/// below are 1.5× the worst of seeds 3, 4 and 5, re-measured with
/// `for s in 3 4 5; do LIGHTDEPTH_SEED=$s cargo test --release --test validation -- --nocapture; done`.
fn render_seed() -> u64 {
    std::env::var("LIGHTDEPTH_SEED").map_or(3, |s| s.parse().expect("LIGHTDEPTH_SEED: a number"))
}

fn render(
    scene: &Scene,
    map: Option<&LightDepthMap>,
    camera: &str,
    lighting: Lighting,
    est: SupportEstimator,
    spp: u32,
    seed: u64,
) -> Rendered {
    let st = &scene.settings;
    let opts = Options {
        lighting,
        max_bounces: st.max_bounces,
        rr_depth: st.rr_depth,
        support_estimator: est,
        ..Options::default()
    };
    let s = Setup { spp, size: FRAME, opts, seed, ..Setup::default() };
    let cam = &scene.camera(Some(camera)).unwrap().camera;
    let r = render_with_camera(scene, map, &s, cam, FilterSampler::gaussian(1.5));
    assert_all_finite(&r, camera);
    r
}

fn ray_sphere(o: Vec3, d: Vec3, (c, r): (Vec3, f32)) -> Option<f32> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.length_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 1e-4).then_some(t)
}

fn segment_hits_sphere(a: Vec3, b: Vec3, (c, r): (Vec3, f32)) -> bool {
    let t = ((c - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
    (a + (b - a) * t - c).length() < r
}

/// Pixel regions of one camera, from the geometry.
struct Regions {
    /// Floor pixels where at least one of 7×7 points of the lamp is hidden by a ball.
    shadow: Vec<bool>,
    /// Pixels well inside the mirror ball's silhouette.
    mirror: Vec<bool>,
    /// Everything else.
    rest: Vec<bool>,
    /// Floor pixels more than 1 m from both balls.
    far_floor: Vec<bool>,
}

fn regions(camera: &Camera, truth: &[PixelMean]) -> Regions {
    let (w, h) = FRAME;
    let aspect = w as f32 / h as f32;
    let n = (w * h) as usize;
    let mut r =
        Regions { shadow: vec![false; n], mirror: vec![false; n], rest: vec![false; n], far_floor: vec![false; n] };
    let lamp: Vec<Vec3> = (0..49)
        .map(|i| {
            let (u, v) = ((i % 7) as f32 / 6.0, (i / 7) as f32 / 6.0);
            Vec3::new(LAMP.0[0] + u * (LAMP.0[1] - LAMP.0[0]), LAMP.1[0] + v * (LAMP.1[1] - LAMP.1[0]), LAMP.2)
        })
        .collect();
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let ray = camera
                .generate_ray(Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32), aspect)
                .unwrap();
            let d = ray.dir.normalize();
            let t_ball = [DIFFUSE_BALL, MIRROR_BALL].map(|b| ray_sphere(ray.org, d, b).unwrap_or(f32::INFINITY));
            let t_floor = if d.z < 0.0 { -ray.org.z / d.z } else { f32::INFINITY };
            let inner_mirror = ray_sphere(ray.org, d, (MIRROR_BALL.0, 0.9 * MIRROR_BALL.1));
            if inner_mirror.is_some() && t_ball[1] < t_ball[0] && truth[i].alpha > 0.999 {
                r.mirror[i] = true;
                continue;
            }
            let q = ray.org + d * t_floor;
            let on_floor =
                t_floor < t_ball[0].min(t_ball[1]) && truth[i].alpha == 0.0 && q.x.abs() < 1.95 && q.y.abs() < 1.55;
            if on_floor {
                let blocked = lamp
                    .iter()
                    .filter(|&&l| segment_hits_sphere(q, l, DIFFUSE_BALL) || segment_hits_sphere(q, l, MIRROR_BALL))
                    .count();
                if blocked > 0 {
                    r.shadow[i] = true;
                    continue;
                }
                let far = |(c, _): (Vec3, f32)| Vec2::new(q.x - c.x, q.y - c.y).length() > 1.0;
                r.far_floor[i] = far(DIFFUSE_BALL) && far(MIRROR_BALL);
            }
            r.rest[i] = true;
        }
    }
    r
}

fn rgb(m: &[PixelMean]) -> Vec<Vec3> {
    m.iter().map(|p| p.radiance).collect()
}

fn count(sel: &[bool]) -> usize {
    sel.iter().filter(|&&b| b).count()
}

struct Errors {
    all: Metrics,
    shadow: Metrics,
    mirror: Metrics,
    rest: Metrics,
}

fn errors(test: &[PixelMean], v: &View) -> Errors {
    let (t, r) = (rgb(test), rgb(&v.truth));
    let e = |sel: &[bool]| metrics(&t, &r, sel);
    Errors {
        all: e(&vec![true; t.len()]),
        shadow: e(&v.regions.shadow),
        mirror: e(&v.regions.mirror),
        rest: e(&v.regions.rest),
    }
}

fn report(cam: &str, v: &View) -> (Errors, Errors) {
    let (ld, dir) = (errors(&v.light_depth, v), errors(&v.directional, v));
    let reg = &v.regions;
    eprintln!(
        "{cam}: pixels shadow {} mirror {} rest {} far floor {}",
        count(&reg.shadow),
        count(&reg.mirror),
        count(&reg.rest),
        count(&reg.far_floor)
    );
    for (name, e) in [("light-depth", &ld), ("directional", &dir)] {
        eprintln!(
            "{cam}: {name:12} relMSE all {:.3e} shadow {:.3e} mirror {:.3e} rest {:.3e}; shadow mean {:.4} (truth {:.4})",
            e.all.rel_mse,
            e.shadow.rel_mse,
            e.mirror.rel_mse,
            e.rest.rel_mse,
            e.shadow.mean_test,
            e.shadow.mean_reference
        );
    }
    (ld, dir)
}

/// The geometry-defined regions are big enough to measure.
#[test]
fn regions_are_populated() {
    let f = fixture();
    for (cam, v) in CAMERAS.iter().zip(&f.views) {
        let r = &v.regions;
        let n = [count(&r.shadow), count(&r.mirror), count(&r.rest), count(&r.far_floor)];
        eprintln!("{cam}: shadow {} mirror {} rest {} far floor {}", n[0], n[1], n[2], n[3]);
        assert!(n[0] > 300 && n[1] > 100 && n[2] > 4000 && n[3] > 300, "{cam}: regions {n:?}");
    }
}

/// Ground-truth noise, for the thresholds below: two truths with different seeds differ by a
/// relMSE each truth carries about half of. The method's relMSE against the truth is of the
/// same order: what is left of its error is mostly the truth's noise. Bounds: 1.5× the
/// measured (`cargo test --release --test validation -- --nocapture` prints it).
#[test]
fn ground_truth_noise_is_small() {
    let f = fixture();
    let v = &f.views[0];
    let other = render(&f.scene, None, CAMERAS[0], Lighting::Full, EST, TRUTH_SPP, 12).means();
    let e = errors(&other, v);
    eprintln!(
        "truth vs truth: relMSE all {:.3e} shadow {:.3e} mirror {:.3e} rest {:.3e}",
        e.all.rel_mse, e.shadow.rel_mse, e.mirror.rel_mse, e.rest.rel_mse
    );
    assert!(e.all.rel_mse < 0.024, "{}", e.all.rel_mse);
    assert!(e.shadow.rel_mse < 0.026 && e.mirror.rel_mse < 0.038, "{} {}", e.shadow.rel_mse, e.mirror.rel_mse);
}

/// (a) The light-depth render is close to ground truth over the frame, from both cameras. Bound:
/// 1.5× the worst of seeds 3 to 5 ([`render_seed`] gives the command).
#[test]
fn light_depth_is_close_to_ground_truth() {
    let f = fixture();
    for (cam, v) in CAMERAS.iter().zip(&f.views) {
        let (ld, _) = report(cam, v);
        assert!(ld.all.rel_mse < 0.025, "{cam}: light-depth relMSE {}", ld.all.rel_mse);
    }
}

/// (b, c) Light-depth is clearly closer to ground truth than the directional baseline in the
/// shadow on the support floor, in the mirror ball and in the rest of the frame, from the
/// capture point and from the displaced camera: at most a fraction of the baseline's relMSE,
/// and under an absolute bound. Both are 1.5× the worst of seeds 3 to 5 ([`render_seed`]).
#[test]
fn light_depth_beats_directional_in_every_region() {
    let f = fixture();
    for (cam, v) in CAMERAS.iter().zip(&f.views) {
        let (ld, dir) = report(cam, v);
        for (region, a, b, factor, bound) in [
            ("shadow", ld.shadow, dir.shadow, 0.09, 0.027),
            ("mirror", ld.mirror, dir.mirror, 0.02, 0.056),
            ("rest", ld.rest, dir.rest, 0.19, 0.026),
        ] {
            assert!(
                a.rel_mse < factor * b.rel_mse,
                "{cam}, {region}: light-depth relMSE {} is not below {factor} × directional's {}",
                a.rel_mse,
                b.rel_mse
            );
            assert!(a.rel_mse < bound, "{cam}, {region}: light-depth relMSE {} over {bound}", a.rel_mse);
        }
    }
}

/// (d) The support floor far from any object reproduces the capture: the render equals the
/// plate pass (the captured radiance at each floor point: the control variate is exactly M where
/// no shadow ray is blocked, and what remains is light from behind the balls and the pixel
/// filter) and matches ground truth as closely as the plate does (the truth's noise plus the
/// map's). Bounds: 1.5× the worst of seeds 3 to 5 ([`render_seed`]).
#[test]
fn far_support_floor_matches_the_capture() {
    let f = fixture();
    for (cam, v) in CAMERAS.iter().zip(&f.views) {
        let sel = &v.regions.far_floor;
        let plate: Vec<Vec3> = v.light_depth.iter().map(|p| p.plate).collect();
        let vs_plate = metrics(&rgb(&v.light_depth), &plate, sel);
        let vs_truth = metrics(&rgb(&v.light_depth), &rgb(&v.truth), sel);
        let plate_vs_truth = metrics(&plate, &rgb(&v.truth), sel);
        eprintln!(
            "{cam}: far floor relMSE vs plate {:.3e}, vs truth {:.3e}, plate vs truth {:.3e}; mean {:.4} plate {:.4} truth {:.4}",
            vs_plate.rel_mse,
            vs_truth.rel_mse,
            plate_vs_truth.rel_mse,
            vs_plate.mean_test,
            vs_plate.mean_reference,
            vs_truth.mean_reference
        );
        assert!(vs_plate.rel_mse < 5e-4, "{cam}: relMSE vs plate {}", vs_plate.rel_mse);
        assert!(vs_truth.rel_mse < 0.0146, "{cam}: relMSE vs truth {}", vs_truth.rel_mse);
        let bias = vs_truth.mean_test / vs_truth.mean_reference - 1.0;
        assert!(bias.abs() < 0.009, "{cam}: far floor brightness off by {bias:+.4}");
    }
}

/// Floor points for the irradiance checks: in the diffuse ball's shadow, between the balls,
/// towards the back wall and in the far corner under the lamp's side.
const FLOOR_POINTS: [Vec3; 5] = [
    Vec3::new(-0.9, -0.6, 0.0),
    Vec3::new(-0.7, -0.3, 0.0),
    Vec3::new(0.3, 0.2, 0.0),
    Vec3::new(-1.0, 1.0, 0.0),
    Vec3::new(1.5, -1.2, 0.0),
];
const FLOOR_ALBEDO: Vec3 = Vec3::new(0.45, 0.4, 0.35);

/// Irradiance split at a floor point `p`, from the map's texels in the patch model that E0 and
/// the support estimator use. Returns (all texels, lamp texels, all texels re-weighted with
/// each texel's true emitter cosine towards `p` over the one towards the capture point).
fn texel_irradiance(map: &LightDepthMap, p: Vec3) -> (f32, f32, f32) {
    use lightdepth::method::irradiance::{outside_slab, support_light_weight};
    let n = Vec3::Z;
    let (mut all, mut lamp, mut true_cos) = (0.0, 0.0, 0.0);
    for y in 0..map.height() {
        for x in 0..map.width() {
            let t = map.texel(x, y);
            let Some(c) = t.position else { continue };
            let h = n.dot(c - p);
            if !outside_slab(h, t.depth) {
                continue;
            }
            let area = t.solid_angle * t.depth * t.depth;
            let w = t.radiance.x * area * support_light_weight(h, (c - p).length_squared(), area);
            all += w;
            if c.z > 2.3 && (0.7..1.3).contains(&c.x) && (-0.9..-0.3).contains(&c.y) && t.radiance.x > 5.0 {
                lamp += w;
            }
            // The room face the texel lies on (its emitter normal).
            let faces = [
                (2.4 - c.z, Vec3::NEG_Z),
                (1.6 - c.y, Vec3::NEG_Y),
                (c.y + 1.6, Vec3::Y),
                (2.0 - c.x, Vec3::NEG_X),
                (c.x + 2.0, Vec3::X),
                (c.z, Vec3::Z),
            ];
            let ne = faces.iter().min_by(|a, b| a.0.abs().total_cmp(&b.0.abs())).unwrap().1;
            let cos_p = ne.dot((p - c).normalize()).max(0.0);
            let cos_o = ne.dot((CAPTURE_AT - c).normalize()).max(1e-3);
            true_cos += w * cos_p / cos_o;
        }
    }
    (all, lamp, true_cos)
}

/// The lamp's direct irradiance at floor point `p` (red channel), by quadrature over the panel.
fn lamp_irradiance(p: Vec3) -> f32 {
    let k = 100;
    let (sx, sy) = (LAMP.0[1] - LAMP.0[0], LAMP.1[1] - LAMP.1[0]);
    let mut e = 0.0;
    for i in 0..k {
        for j in 0..k {
            let q = Vec3::new(
                LAMP.0[0] + sx * (i as f32 + 0.5) / k as f32,
                LAMP.1[0] + sy * (j as f32 + 0.5) / k as f32,
                LAMP.2,
            );
            let v = q - p;
            let d2 = v.length_squared();
            // Radiance 40, both cosines v.z/|v| (panel facing down, floor facing up).
            e += 40.0 * (v.z * v.z / d2) / d2 * (sx * sy / (k * k) as f32);
        }
    }
    e
}

/// The diagnosis of the too-light shadows: with each texel's true emitter cosine, the texel sum
/// is the room's irradiance at the floor (π·M/ρ, M the captured floor radiance), within 1.5× the
/// worst of the five points (the test prints them:
/// `cargo test --release --test validation map_texels -- --nocapture`). So the map and the capture
/// are right, and what [`e0_gives_the_lamp_its_share_of_the_irradiance`] finds is the patch
/// model's.
#[test]
fn map_texels_with_true_emitter_cosines_give_the_room_irradiance() {
    let f = fixture();
    for p in FLOOR_POINTS {
        let e_true = std::f32::consts::PI * f.map.radiance_point(p).x / FLOOR_ALBEDO.x;
        let (_, _, e) = texel_irradiance(&f.map, p);
        eprintln!("{p}: texel sum with true emitter cosines {e:.3}, room irradiance {e_true:.3}");
        assert!((e / e_true - 1.0).abs() < 0.09, "{p}: {e} vs {e_true}");
    }
}

/// E0 (the unoccluded irradiance of eq. 3) is the room's true irradiance at the floor, so that a
/// synthetic object blocking the lamp removes the right fraction of the light.
///
/// The facing patch model takes every texel to face the receiver, i.e. weights a texel by its
/// area seen from the capture point. The lamp panel is seen at cos 0.53 from the capture point
/// but at cos ~0.85 from the floor under the objects, while the upper walls are seen head-on
/// from the capture point and at grazing angles from the floor. With the facing model the
/// measured lamp share of E0 was 0.39 vs a true 0.66, 0.39/0.68, 0.38/0.73, 0.32/0.55, 0.37/0.70
/// (E0 itself 6–34% too high), and the light-depth shadows came out ~50% too light. The renderer
/// now weights each texel by cos_e(p)/cos_e(origin), with the emitter normal of the modelled
/// surface the texel lies on (`emitters::MapSurfaces`), in E0 and in every pdf alike.
#[test]
fn e0_gives_the_lamp_its_share_of_the_irradiance() {
    use lightdepth::method::irradiance::{CacheMesh, IrradianceCache};
    use lightdepth::method::map_surfaces::MapSurfaces;
    let f = fixture();
    let inputs = f.scene.engine_inputs(Lighting::LightDepth);
    let engine = lightdepth::accel::embree::EmbreeEngine::new(&inputs).expect("engine");
    let surfaces = MapSurfaces::scan(&f.map, &engine, |g| f.scene.meshes[g as usize].class);
    let facing = IrradianceCache::new(
        &f.map,
        f.scene.meshes.iter().map(|m| CacheMesh { class: m.class, positions: &m.positions, indices: &m.indices }),
        None,
    );
    let cache = IrradianceCache::new(
        &f.map,
        f.scene.meshes.iter().map(|m| CacheMesh { class: m.class, positions: &m.positions, indices: &m.indices }),
        Some(&surfaces),
    );
    let mut bad = Vec::new();
    let mut facing_better = 0;
    for p in FLOOR_POINTS {
        let (e0, e_facing) = (cache.exact(p, Vec3::Z).x, facing.exact(p, Vec3::Z).x);
        let e_true = std::f32::consts::PI * f.map.radiance_point(p).x / FLOOR_ALBEDO.x;
        eprintln!(
            "{p}: E0 {e0:.3} (facing model {e_facing:.3}), room irradiance {e_true:.3}, of which the lamp {:.3}",
            lamp_irradiance(p)
        );
        // E0 excludes nothing the room occludes, so it may exceed the true irradiance; the
        // bound is 1.5× the worst of the five points (printed above:
        // `cargo test --release --test validation e0_gives -- --nocapture`), and the facing
        // model's error must not be smaller at more than one point.
        if (e0 / e_true - 1.0).abs() > 0.09 {
            bad.push(format!("{p}: E0 {e0:.3} vs {e_true:.3}"));
        }
        if (e_facing / e_true - 1.0).abs() < (e0 / e_true - 1.0).abs() {
            facing_better += 1;
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("; "));
    assert!(facing_better <= 1, "the facing model is closer at {facing_better} points");
}

/// The shadows of the CG objects on the support floor have the truth's depth: the surface patch
/// model (`light_patches = "surface"`, emitter cosines from the modelled room) gives the lamp its
/// share of E0, and the control variate is not clamped per sample. Bounds on the shadow's mean
/// against the truth's and on its relMSE: 1.5× the worst of seeds 3 to 5 ([`render_seed`]). The
/// facing model (rendered here with the same unclamped estimator and guided light samples) leaves
/// the shadows about 50% too light; this test requires it to stay that far off, so that it shows
/// what the surface model fixes.
#[test]
fn shadows_have_the_depth_of_the_truth() {
    let f = fixture();
    for (ci, cam) in CAMERAS.iter().enumerate() {
        let v = &f.views[ci];
        let (ld, _) = report(cam, v);
        let bias = ld.shadow.mean_test / ld.shadow.mean_reference - 1.0;
        assert!(bias.abs() < 0.056, "{cam}: shadow mean {} vs truth {}", ld.shadow.mean_test, ld.shadow.mean_reference);
        assert!(ld.shadow.rel_mse < 0.027, "{cam}: shadow relMSE {}", ld.shadow.rel_mse);
        let st = &f.scene.settings;
        let facing = Options {
            lighting: Lighting::LightDepth,
            max_bounces: st.max_bounces,
            rr_depth: st.rr_depth,
            support_estimator: EST,
            emitter_cosines: false,
            ..Options::default()
        };
        let s = Setup { spp: RENDER_SPP, size: FRAME, opts: facing, seed: render_seed(), ..Setup::default() };
        let c = &f.scene.camera(Some(cam)).unwrap().camera;
        let r = render_with_camera(&f.scene, Some(&f.map), &s, c, FilterSampler::gaussian(1.5)).means();
        let e = errors(&r, v);
        eprintln!(
            "{cam}: facing model shadow mean {:.4} (truth {:.4}), relMSE {:.3e}",
            e.shadow.mean_test, e.shadow.mean_reference, e.shadow.rel_mse
        );
        assert!(
            e.shadow.mean_test > 1.25 * e.shadow.mean_reference,
            "{cam}: the facing model's shadow {}",
            e.shadow.mean_test
        );
    }
}

/// The same room with its walls, ceiling and lamp left out of the scene, as with a real capture
/// where only the support floor is modelled: the map's lights then have no mesh to lie on, and
/// the surface patch model takes their normals from the map's depth gradient. The shadows keep
/// the truth's depth (the shadow's mean within 1.5× the worst deviation of seeds 3 to 5,
/// [`render_seed`]); the facing model (measured here too) leaves them ~50% too light.
#[test]
fn unmodelled_walls_take_their_normals_from_the_depths() {
    let f = fixture();
    let mut scene = load_scene();
    scene.meshes.retain(|m| m.class != lightdepth::core::visibility::PrimClass::Environment);
    assert!(scene.meshes.iter().all(|m| m.class != lightdepth::core::visibility::PrimClass::Environment));
    for (ci, cam) in CAMERAS.iter().enumerate() {
        let v = &f.views[ci];
        let st = &scene.settings;
        let mut means = [0.0f64; 2];
        for (k, surface) in [true, false].into_iter().enumerate() {
            let opts = Options {
                lighting: Lighting::LightDepth,
                max_bounces: st.max_bounces,
                rr_depth: st.rr_depth,
                support_estimator: EST,
                emitter_cosines: surface,
                ..Options::default()
            };
            let s = Setup { spp: RENDER_SPP, size: FRAME, opts, seed: render_seed(), ..Setup::default() };
            let c = &scene.camera(Some(cam)).unwrap().camera;
            let r = render_with_camera(&scene, Some(&f.map), &s, c, FilterSampler::gaussian(1.5));
            assert_all_finite(&r, cam);
            let e = errors(&r.means(), v);
            eprintln!(
                "{cam}, floor only, {}: shadow mean {:.4} (truth {:.4}), relMSE {:.3e}",
                if surface { "surface patches" } else { "facing patches" },
                e.shadow.mean_test,
                e.shadow.mean_reference,
                e.shadow.rel_mse
            );
            means[k] = e.shadow.mean_test / e.shadow.mean_reference;
        }
        assert!(
            (means[0] - 1.0).abs() < 0.04,
            "{cam}: shadow at {:.3} of the truth with depth-gradient normals",
            means[0]
        );
        assert!(means[1] > 1.25, "{cam}: the facing model's shadow at {:.3} of the truth", means[1]);
    }
}
