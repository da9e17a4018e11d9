//! Numerical hard cases: no NaN or Inf may reach any pass, and the image must still make sense.
//! Camera at the map origin, shading points next to light positions (a ball lit by a bright patch
//! of floor whose depth is stored as half float), zero / infinite / NaN depth pixels, a 1e6 HDR
//! pixel, grazing rays, and a scene 1e4 units from the origin.

mod common;

use common::hard_cases::{box_depth, camera, degenerate_map, plain, room, room_map};
use common::scene as scene_from;
use common::*;
use glam::Vec3;

#[test]
fn camera_at_the_map_origin() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let scene = scene(&(room("", Vec3::ZERO) + &camera(o, Vec3::new(1.0, 0.6, 0.9))));
    let map = room_map(o, Vec3::ZERO, plain);
    let r = render_scene(&scene, Some(&map), &Setup::default());
    assert_all_finite(&r, "camera at the map origin");
    // The environment seen from the capture point is the map itself: at each wall pixel,
    // `plain` at the wall point the pixel centre looks at (computed here from the room's box,
    // not read back from the film), where the 5×5 pixels around it (the filter's reach) see
    // the same value (the grey wall; the window is too small in this view to have such pixels).
    let (w, h) = Setup::default().size;
    let cam = scene.camera(None).unwrap().camera.prepare(w as f32 / h as f32);
    let seen = |x: i64, y: i64| {
        let uv = glam::Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
        let d = cam.generate_ray(uv, glam::Vec2::splat(0.5)).unwrap().dir;
        plain(o + d * box_depth(o, d))
    };
    let means = r.means();
    let (mut checked, mut window, mut worst) = (0, 0, 0.0f32);
    for y in 2..h as i64 - 2 {
        for x in 2..w as i64 - 2 {
            let p = means[(y * w as i64 + x) as usize];
            let want = seen(x, y);
            let uniform = (-2..=2).all(|dy| (-2..=2).all(|dx| seen(x + dx, y + dy) == want));
            if p.alpha == 0.0 && p.normal.z.abs() < 1e-4 && uniform {
                checked += 1;
                window += (want.x > 1.0) as usize;
                worst = worst.max(((p.radiance - want) / want).abs().max_element());
            }
        }
    }
    assert!(checked > 100, "{checked} wall pixels ({window} in the window)");
    assert!(worst < 1e-4, "a wall pixel is {worst} (relative) off the map's radiance there");
}

/// A ball just above a bright patch of floor: the lights of that patch lie on the support floor
/// (to half-float precision), and a shadow ray running all the way to them would be blocked by
/// the floor that emits them. The ball's underside must be lit by the patch.
#[test]
fn ball_lit_by_a_bright_patch_of_floor() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    // The ball raised to 0.9 over the patch; the camera low, looking up at its underside.
    let text = room("", Vec3::ZERO).replace("center = [0.3, 0.2, 0.26]", "center = [0.3, 0.2, 0.9]")
        + &camera(Vec3::new(-0.6, -0.5, 0.03), Vec3::new(0.3, 0.2, 0.8));
    let scene = scene_from(&text);
    let bright_patch = |x: Vec3| {
        if x.z < 0.01 && (x.x - 0.3).abs() < 0.5 && (x.y - 0.2).abs() < 0.5 { Vec3::splat(50.0) } else { plain(x) }
    };
    let s = Setup { spp: 32, size: (64, 48), ..Setup::default() };
    let lit = render_scene(&scene, Some(&room_map(o, Vec3::ZERO, bright_patch)), &s);
    let dark = render_scene(&scene, Some(&room_map(o, Vec3::ZERO, plain)), &s);
    assert_all_finite(&lit, "floor patch");
    // The lower half of the ball: synthetic pixels whose normal points down.
    let underside = |r: &Rendered| {
        let v: Vec<f32> =
            r.means().iter().filter(|p| p.alpha > 0.99 && p.normal.z < -0.2).map(|p| p.radiance.x).collect();
        (v.iter().sum::<f32>() / v.len().max(1) as f32, v.len())
    };
    // Reference: the same floor as environment, which never blocks a shadow ray and is never
    // shadowed. The ball floats high enough over the patch that its own shadow on it is small
    // (the shadow pass reads 0.987 there), so with the support floor the patch must light the
    // ball about as much: a shadow ray that ran all the way to the patch's lights would be
    // blocked by the floor that emits them for about half of them (depth rounding and in-pixel
    // sampling put half the light points below the floor).
    let env_floor = scene_from(&text.replacen("class = \"support\"", "class = \"environment\"", 1));
    let reference = render_scene(&env_floor, Some(&room_map(o, Vec3::ZERO, bright_patch)), &s);
    let ((l, nl), (d, _), (e, _)) = (underside(&lit), underside(&dark), underside(&reference));
    eprintln!(
        "underside of the ball: {l:.3} lit by the floor patch, {e:.3} with a non-blocking floor, {d:.3} without the patch ({nl} pixels)"
    );
    assert!(nl > 20);
    assert!(l > 5.0 * d.max(1e-3), "the bright floor patch must light the ball: {l} vs {d}");
    // The reference reaches the patch partly by NEE, whose patch model takes every texel to
    // face the receiver: a floor texel seen obliquely from the ball (cos ≈ 0.85) but nearly
    // head-on from the map origin (cos ≈ 0.97) gets ~14% too much solid angle. The support floor
    // is reached by BSDF rays against its true geometry only, so it may sit that much lower; a
    // floor that blocked its own light would lose about half of it.
    assert!(l > 0.8 * e && l < 1.05 * e, "the support floor must not block the light it emits: {l} vs {e}");
}

#[test]
fn zero_infinite_and_nan_depths_and_a_1e6_pixel() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let scene = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-1.5, -1.5, 1.2), Vec3::new(0.3, 0.2, 0.1))));
    let r = render_scene(&scene, Some(&degenerate_map(o)), &Setup::default());
    assert_all_finite(&r, "zero/inf/NaN depth, 1e6 pixel");
}

/// The room's ball made of material `name` (defined by `material`, TOML) under setup `s` in three
/// hard cases: the degenerate depths with the 1e6 pixel, grazing along the floor, 1e4 units out.
/// Every pass must be finite; returns the degenerate-depth render and its scene.
fn ball_in_the_hard_cases(name: &str, material: &str, s: &Setup) -> (Rendered, lightdepth::scene::Scene) {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let with_ball =
        |shift: Vec3| room(material, shift).replace("material = \"white\"", &format!("material = \"{name}\""));
    let looking = scene(&(with_ball(Vec3::ZERO) + &camera(Vec3::new(-1.5, -1.5, 1.2), Vec3::new(0.3, 0.2, 0.1))));
    let degenerate = render_scene(&looking, Some(&degenerate_map(o)), s);
    assert_all_finite(&degenerate, &format!("{name}, zero/inf/NaN depth, 1e6 pixel"));
    let grazing = scene(&(with_ball(Vec3::ZERO) + &camera(Vec3::new(-1.9, -1.9, 1e-4), Vec3::new(1.9, 1.9, 1e-4))));
    assert_all_finite(&render_scene(&grazing, Some(&room_map(o, Vec3::ZERO, plain)), s), &format!("{name}, grazing"));
    let shift = Vec3::new(1e4, -1e4, 1e4);
    let far =
        scene(&(with_ball(shift) + &camera(Vec3::new(-1.5, -1.5, 1.2) + shift, Vec3::new(0.3, 0.2, 0.1) + shift)));
    assert_all_finite(
        &render_scene(&far, Some(&room_map(o, shift, plain)), s),
        &format!("{name}, far from the origin"),
    );
    (degenerate, looking)
}

/// Regularized caustics (a mirror ball that paths from the floor reach and leave as a GGX lobe)
/// in the hard cases.
#[test]
fn regularized_mirror_caustics_in_the_hard_cases() {
    let mirror = "[materials.mirror]\ntype = \"mirror\"\nreflectance = 0.95\n";
    let s = Setup {
        opts: lightdepth::method::integrator::Options { caustic_alpha: Some(0.25), ..Default::default() },
        ..Setup::default()
    };
    let (r, scene) = ball_in_the_hard_cases("mirror", mirror, &s);
    // The regularized lobes are exercised: the image is not the exact one.
    let exact = render_scene(&scene, Some(&degenerate_map(Vec3::new(0.0, 0.0, 1.5))), &Setup::default());
    let changed = r.means().iter().zip(exact.means()).filter(|(a, b)| a.radiance != b.radiance).count();
    assert!(changed > 0, "no pixel went through a regularized mirror");
}

/// Frosted glass (a GGX-rough dielectric, seen and refracted through from both sides) in the
/// hard cases.
#[test]
fn frosted_glass_in_the_hard_cases() {
    let frosted = "[materials.frosted]\ntype = \"dielectric\"\nior = 1.5\nroughness = 0.3\n";
    let (r, _) = ball_in_the_hard_cases("frosted", frosted, &Setup::default());
    assert!(r.means().iter().any(|p| p.alpha == 1.0), "the glass ball is in view");
}

/// Light passes in the hard cases (frosted glass, whose light samples reach the lobes on both
/// sides): every pass finite, and the beauty the render's without them, bit for bit, in each.
#[test]
fn light_passes_in_the_hard_cases() {
    let frosted = "[materials.frosted]\ntype = \"dielectric\"\nior = 1.5\nroughness = 0.3\n";
    let with = Setup { light_passes: true, ..Setup::default() };
    let (r, scene) = ball_in_the_hard_cases("frosted", frosted, &with);
    let without = render_scene(&scene, Some(&degenerate_map(Vec3::new(0.0, 0.0, 1.5))), &Setup::default());
    assert!(r.film.has_lights() && !without.film.has_lights());
    assert_eq!(format!("{:?}", r.film.pixels), format!("{:?}", without.film.pixels));
    // Both of the frosted ball's lobes are reached: its light samples' reflection, and what it
    // refracts (met inside it first, so indirect: a closed object's own far side blocks a light
    // sample through it).
    use lightdepth::image::light_passes::LightPass;
    let total = |p: LightPass| r.film.lights.iter().map(|l| l.0[p as usize].x).sum::<f32>();
    assert!(total(LightPass::SpecularDirect) > 0.0 && total(LightPass::TransmissionIndirect) > 0.0);
    let o = Vec3::new(0.0, 0.0, 1.5);
    let at_origin = scene_from(&(room("", Vec3::ZERO) + &camera(o, Vec3::new(1.0, 0.6, 0.9))));
    assert_all_finite(
        &render_scene(&at_origin, Some(&room_map(o, Vec3::ZERO, plain)), &with),
        "light passes, camera at the map origin",
    );
}

/// Grazing: the camera a hair above the support floor, looking along it.
#[test]
fn grazing_rays_along_the_floor() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let scene = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-1.9, -1.9, 1e-4), Vec3::new(1.9, 1.9, 1e-4))));
    let r = render_scene(&scene, Some(&room_map(o, Vec3::ZERO, plain)), &Setup::default());
    assert_all_finite(&r, "grazing");
}

/// The same scene 1e4 units from the origin renders (nearly) the same image: ray offsets scale
/// with the coordinates instead of being absolute.
#[test]
fn far_from_the_origin() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let cam = |s: Vec3| camera(Vec3::new(-1.5, -1.5, 1.2) + s, Vec3::new(0.3, 0.2, 0.1) + s);
    let shift = Vec3::new(1e4, -1e4, 1e4);
    let near = scene(&(room("", Vec3::ZERO) + &cam(Vec3::ZERO)));
    let far = scene(&(room("", shift) + &cam(shift)));
    let s = Setup { spp: 32, ..Setup::default() };
    let a = render_scene(&near, Some(&room_map(o, Vec3::ZERO, plain)), &s);
    let b = render_scene(&far, Some(&room_map(o, shift, plain)), &s);
    assert_all_finite(&b, "far from the origin");
    let mean = |r: &Rendered| r.means().iter().map(|p| p.radiance.x as f64).sum::<f64>() / r.means().len() as f64;
    let (ma, mb) = (mean(&a), mean(&b));
    eprintln!("mean radiance near {ma:.4}, far {mb:.4}");
    assert!((ma - mb).abs() < 0.03 * ma, "{ma} vs {mb}");
    // The ball's shadow survives the move: shadowed floor pixels exist in both.
    let shadowed = |r: &Rendered| r.means().iter().filter(|p| p.alpha == 0.0 && p.shadow < 0.7).count();
    let (sa, sb) = (shadowed(&a), shadowed(&b));
    assert!(sa > 10 && (sa as f64 - sb as f64).abs() < 0.3 * sa as f64, "shadow pixels {sa} vs {sb}");
}

/// Close up on the ball's contact shadow (the ball hangs 1 cm over the floor), 1e4 units out: the
/// floor there is as dark as near the origin. Ray offsets follow the rounding of each hit
/// point's own coordinates ([`lightdepth::core::ray::interpolation_error`]); the old bound, 32 ulps of
/// the largest coordinate, lifted the floor's shadow rays 4 cm, into the ball, and darkened a
/// ring of floor around the contact that the window lights.
#[test]
fn contact_shadow_far_from_the_origin() {
    let o = Vec3::new(0.0, 0.0, 1.5);
    let cam = |s: Vec3| camera(Vec3::new(0.75, -0.25, 0.35) + s, Vec3::new(0.3, 0.2, 0.0) + s);
    let shift = Vec3::new(1e4, -1e4, 1e4);
    let near = scene(&(room("", Vec3::ZERO) + &cam(Vec3::ZERO)));
    let far = scene(&(room("", shift) + &cam(shift)));
    let s = Setup { spp: 64, size: (64, 48), ..Setup::default() };
    let a = render_scene(&near, Some(&room_map(o, Vec3::ZERO, plain)), &s);
    let b = render_scene(&far, Some(&room_map(o, shift, plain)), &s);
    assert_all_finite(&b, "contact shadow far from the origin");
    // The floor pixels in the ball's shadow near the origin (shadow ratio below 0.8).
    let core: Vec<usize> = (0..a.means().len())
        .filter(|&i| a.means()[i].alpha == 0.0 && b.means()[i].alpha == 0.0 && a.means()[i].shadow < 0.8)
        .collect();
    let mean = |r: &Rendered| core.iter().map(|&i| r.means()[i].radiance.x as f64).sum::<f64>() / core.len() as f64;
    let (ma, mb) = (mean(&a), mean(&b));
    eprintln!("the contact shadow over {} pixels: near {ma:.4}, far {mb:.4}", core.len());
    // Measured: 0.1546 near, 0.1514 far (2%); with the old bound 0.1339 far (13% darker).
    assert!(core.len() > 100 && (ma - mb).abs() < 0.06 * ma, "near {ma} vs far {mb}");
}

#[test]
fn coherent_batches_mask_invalid_rays_and_partial_packets() {
    // Debian's Embree aborts on an invalid ray in an active lane, so packets must mask them;
    // batches of every size up to past one packet must answer as single rays do.
    use lightdepth::accel::{BvhEngine, EmbreeEngine, RayEngine};
    use lightdepth::core::ray::Ray;
    let cam = camera(Vec3::new(-1.5, -1.5, 1.2), Vec3::new(0.3, 0.2, 0.1));
    let sc = scene(&(room("", Vec3::ZERO) + &cam));
    let inputs = sc.engine_inputs(sc.settings.lighting);
    let (e, b) = (EmbreeEngine::new(&inputs).unwrap(), BvhEngine::new(&inputs).unwrap());
    let org = Vec3::new(-1.5, -1.5, 1.2);
    let mut pool: Vec<Ray> = (0..20)
        // Off the diagonals, where two triangles of a quad share an edge and packet and single
        // kernels may break the tie differently.
        .map(|i| Ray::new(org, Vec3::new(1.0, 0.71 + 0.013 * i as f32, -0.4 + 0.05 * i as f32).normalize()))
        .collect();
    pool[3] = Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Z);
    pool[7] = Ray::new(org, Vec3::new(f32::INFINITY, 0.0, 0.0));
    pool[11] = Ray { tnear: f32::NAN, ..pool[11] };
    pool[17] = Ray::new(org, Vec3::new(0.013, 0.021, 1.0).normalize()); // steeply up
    for engine in [&e as &dyn RayEngine, &b as &dyn RayEngine] {
        for n in 1..=pool.len() {
            let mut hits = vec![None; n];
            engine.intersect_coherent(&pool[..n], &mut hits);
            for (i, (r, h)) in pool[..n].iter().zip(&hits).enumerate() {
                let single = engine.intersect(r);
                assert_eq!(single.map(|s| (s.geom_id, s.prim_id)), h.map(|s| (s.geom_id, s.prim_id)), "ray {i} of {n}");
                if let (Some(a), Some(b)) = (single, h) {
                    assert!((a.t - b.t).abs() <= 1e-5 * a.t, "ray {i} of {n}: t {} vs {}", a.t, b.t);
                }
            }
            for i in [3, 7, 11] {
                if i < n {
                    assert!(hits[i].is_none(), "invalid ray {i} of {n} reported a hit");
                }
            }
        }
    }
}

/// Camera rays traced as a coherent batch (Embree packets) get the answers single rays get.
/// Near the origin the answers are identical; 1e4 units from it the two kernels may break ties
/// differently where a ray meets two triangles within the coordinates' float spacing (a shared
/// edge), and nowhere else.
#[test]
fn coherent_batches_match_single_rays() {
    use lightdepth::accel::{BvhEngine, EmbreeEngine, RayEngine};
    let shift = Vec3::new(1e4, -1e4, 1e4);
    for s in [Vec3::ZERO, shift] {
        let cam = camera(Vec3::new(-1.5, -1.5, 1.2) + s, Vec3::new(0.3, 0.2, 0.1) + s);
        let sc = scene(&(room("", s) + &cam));
        let inputs = sc.engine_inputs(sc.settings.lighting);
        let (e, b) = (EmbreeEngine::new(&inputs).unwrap(), BvhEngine::new(&inputs).unwrap());
        let cam = sc.camera(None).unwrap().camera.prepare(48.0 / 32.0);
        let (mut total, mut differ, mut ties) = (0, 0, 0);
        for y in 0..32 {
            for x in 0..48 {
                let rays: Vec<_> = (0..16)
                    .filter_map(|k| {
                        let j = glam::Vec2::new((k % 4) as f32 + 0.5, (k / 4) as f32 + 0.5) / 4.0;
                        cam.generate_ray(
                            glam::Vec2::new((x as f32 + j.x) / 48.0, (y as f32 + j.y) / 32.0),
                            glam::Vec2::splat(0.5),
                        )
                    })
                    .collect();
                for engine in [&e as &dyn RayEngine, &b as &dyn RayEngine] {
                    let mut hits = vec![None; rays.len()];
                    engine.intersect_coherent(&rays, &mut hits);
                    for (r, h) in rays.iter().zip(&hits) {
                        let single = engine.intersect(r);
                        total += 1;
                        match (single, h) {
                            (Some(a), Some(b)) if a.geom_id == b.geom_id && a.prim_id == b.prim_id && a.t == b.t => {}
                            (None, None) => {}
                            (Some(a), Some(b)) if s != Vec3::ZERO && (a.t - b.t).abs() <= 2e-4 * a.t => ties += 1,
                            _ => {
                                differ += 1;
                                eprintln!("single {single:?}\ncoherent {h:?}");
                            }
                        }
                    }
                }
            }
        }
        eprintln!("offset {s}: {total} rays, {ties} edge ties");
        assert_eq!(differ, 0, "{differ} of {total} coherent answers differ from single rays at offset {s}");
        assert!(ties * 1000 < total, "{ties} edge ties of {total}");
    }
}
