//! Sampling the map: the pdf is a density, samples follow luminance × solid angle, pdfs seen
//! from points off the origin agree with brute-force integration, and lights sit where the LTW
//! says.

mod map_common;

use std::f64::consts::PI;

use glam::{Quat, Vec2, Vec3};
use lightdepth::core::color::luminance;
use lightdepth::map::equirect::{dir_to_uv, pixel_center_uv, pixel_solid_angle, uv_to_dir, uv_to_pixel};
use lightdepth::map::{LightDepthMap, MapTransform, Up};
use map_common::{Rng, test_radiance};

fn tilted() -> MapTransform {
    MapTransform::new(Vec3::new(0.3, -1.0, 2.0), Vec3::new(20.0, -35.0, 110.0), 1.7, Up::Y)
}

#[test]
fn every_pixel_centre_round_trips() {
    for (w, h) in [(16, 8), (7, 5), (1, 1), (3, 64)] {
        for y in 0..h {
            for x in 0..w {
                let uv = pixel_center_uv(x, y, w, h);
                let d = uv_to_dir(uv);
                assert!((d.length() - 1.0).abs() < 1e-5);
                let back = dir_to_uv(d);
                let du = (back.x - uv.x).abs().min(1.0 - (back.x - uv.x).abs());
                assert!(du < 1e-5 && (back.y - uv.y).abs() < 1e-5, "{w}x{h} ({x},{y}): {uv} -> {d} -> {back}");
                assert_eq!(uv_to_pixel(back, w, h), (x, y));
            }
        }
        // Through a rotated, Y-up map too.
        let m = LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], None, tilted(), None).unwrap();
        for y in 0..h {
            for x in 0..w {
                let t = m.texel(x, y);
                assert_eq!(m.pixel_of_dir(t.dir_world), (x, y), "{w}x{h}");
            }
        }
    }
}

#[test]
fn pdf_integrates_to_one_over_the_sphere() {
    let (w, h) = (64, 32);
    let map = LightDepthMap::from_pixels(w, h, test_radiance(w, h, 7), None, tilted(), None).unwrap();
    let mut rng = Rng(1);
    let n = 400_000;
    let p = Vec3::new(5.0, 5.0, 5.0); // directional map: p does not matter
    let mut sum = 0.0f64;
    for _ in 0..n {
        sum += map.pdf_dir(p, rng.sphere()) as f64;
    }
    let integral = sum / n as f64 * 4.0 * PI;
    assert!((integral - 1.0).abs() < 0.01, "∫ pdf dω = {integral}");

    // And the light estimator is unbiased for ∫ L dω (exact: Σ L Ω).
    let mut exact = glam::DVec3::ZERO;
    for y in 0..h {
        for x in 0..w {
            let t = map.texel(x, y);
            exact += t.radiance.as_dvec3() * t.solid_angle as f64;
        }
    }
    let mut est = glam::DVec3::ZERO;
    let n = 200_000;
    for _ in 0..n {
        let s = map.sample(rng.vec2(), p).unwrap();
        assert!(s.position.is_none() && s.distance == f32::INFINITY);
        assert!((s.pdf - map.pdf_dir(p, s.wi)).abs() <= 1e-3 * s.pdf, "{} vs {}", s.pdf, map.pdf_dir(p, s.wi));
        est += s.radiance.as_dvec3() / s.pdf as f64;
    }
    est /= n as f64;
    let rel = ((est - exact) / exact).abs().max_element();
    assert!(rel < 0.01, "MC {est} vs exact {exact}");
}

#[test]
fn samples_follow_luminance_times_solid_angle() {
    let (w, h) = (8, 4);
    let rad = test_radiance(w, h, 3);
    let map = LightDepthMap::from_pixels(w, h, rad.clone(), None, tilted(), None).unwrap();
    let total: f64 = (0..w * h).map(|i| luminance(rad[i]) as f64 * pixel_solid_angle(i / w, w, h)).sum();
    let n = 200_000usize;
    let mut counts = vec![0usize; w * h];
    let mut rng = Rng(11);
    for _ in 0..n {
        let s = map.sample(rng.vec2(), Vec3::ZERO).unwrap();
        let (x, y) = map.pixel_of_dir(s.wi);
        counts[y * w + x] += 1;
    }
    let mut chi2 = 0.0;
    for i in 0..w * h {
        let expected = n as f64 * luminance(rad[i]) as f64 * pixel_solid_angle(i / w, w, h) / total;
        chi2 += (counts[i] as f64 - expected).powi(2) / expected;
    }
    // 31 degrees of freedom: p = 0.001 at 61.1.
    assert!(chi2 < 61.1, "chi-square {chi2}");
}

#[test]
fn directions_are_uniform_in_solid_angle_within_a_pixel() {
    // Two pixels: upper and lower hemisphere. Within each, cos θ must be uniform.
    let map = LightDepthMap::from_pixels(1, 2, vec![Vec3::ONE, Vec3::splat(3.0)], None, MapTransform::default(), None)
        .unwrap();
    let bins = 10;
    let mut up = vec![0usize; bins];
    let mut down = vec![0usize; bins];
    let mut rng = Rng(5);
    let n = 100_000;
    for _ in 0..n {
        let s = map.sample(rng.vec2(), Vec3::ZERO).unwrap();
        let z = s.wi.z;
        if z >= 0.0 {
            up[((z * bins as f32) as usize).min(bins - 1)] += 1;
        } else {
            down[((-z * bins as f32) as usize).min(bins - 1)] += 1;
        }
        // pdf is constant per pixel: L/Σ(LΩ) with Σ = 2π·1 + 2π·3.
        let want = if z >= 0.0 { 1.0 } else { 3.0 } / (8.0 * std::f32::consts::PI);
        assert!((s.pdf - want).abs() < 1e-5, "{}", s.pdf);
    }
    let (nu, nd) = (up.iter().sum::<usize>() as f64, down.iter().sum::<usize>() as f64);
    assert!((nd / n as f64 - 0.75).abs() < 0.01, "lower-half fraction {}", nd / n as f64);
    for (c, tot) in [(&up, nu), (&down, nd)] {
        let e = tot / bins as f64;
        let chi2: f64 = c.iter().map(|&k| (k as f64 - e).powi(2) / e).sum();
        assert!(chi2 < 27.9, "chi-square {chi2} for {c:?}"); // 9 dof, p = 0.001
    }
}

/// A closed map: a sphere of radius `r` (map units) around the origin.
fn sphere_map(w: usize, h: usize, r: f32, t: MapTransform) -> LightDepthMap {
    LightDepthMap::from_pixels(w, h, test_radiance(w, h, 21), Some(vec![r; w * h]), t, None).unwrap()
}

/// Where the ray from world point `p` along `d` leaves the map's sphere (world).
fn hit_sphere(t: &MapTransform, r: f32, p: Vec3, d: Vec3) -> Vec3 {
    let (pl, dl) = (t.wtl_point(p).as_dvec3(), t.wtl_dir(d).as_dvec3());
    let b = pl.dot(dl);
    let c = pl.length_squared() - (r as f64).powi(2);
    let s = -b + (b * b - c).sqrt();
    t.ltw_point((pl + dl * s).as_vec3())
}

#[test]
fn pdf_at_a_point_off_the_origin_matches_brute_force() {
    let (w, h) = (64, 32);
    let r = 2.0;
    let t = MapTransform::new(Vec3::new(1.0, 2.0, 0.5), Vec3::new(0.0, 0.0, 40.0), 1.5, Up::Z);
    let map = sphere_map(w, h, r, t);
    let n = 400_000;
    for p_l in [Vec3::new(0.02, -0.01, 0.03), Vec3::new(0.6, 0.3, -0.4)] {
        let p = t.ltw_point(p_l);
        // Brute force: ∫ pdf_at_p dω over directions from p.
        let mut rng = Rng(99);
        let mut sum = 0.0f64;
        for _ in 0..n {
            let d = rng.sphere();
            let x = hit_sphere(&t, r, p, d);
            sum += map.pdf_point(p, x) as f64;
        }
        let integral = sum / n as f64 * 4.0 * PI;
        // The reconstructed patches face the receiver, so the integral is
        // ∫ q(ω) cos θ_p / cos θ_o dω_o (cos θ_o = 1 on a sphere), computed over the pixels.
        let mut expected = 0.0f64;
        let sub = 4; // sub-pixel quadrature
        for y in 0..h {
            for x in 0..w {
                let q = map.pdf_texel(x, y) as f64;
                for j in 0..sub {
                    for i in 0..sub {
                        let uv = Vec2::new(
                            (x as f32 + (i as f32 + 0.5) / sub as f32) / w as f32,
                            (y as f32 + (j as f32 + 0.5) / sub as f32) / h as f32,
                        );
                        let dl = uv_to_dir(uv);
                        let v = (dl * r - p_l).normalize();
                        let cos_p = dl.dot(v) as f64;
                        let omega = pixel_solid_angle(y, w, h) / (sub * sub) as f64;
                        expected += q * cos_p * omega;
                    }
                }
            }
        }
        eprintln!("p_l {p_l}: brute force {integral}, facing-model expectation {expected}");
        assert!(
            (integral - expected).abs() < 0.01 * expected,
            "p_l {p_l}: brute force {integral}, expected {expected}"
        );
        if p_l.length() < 0.1 {
            assert!((integral - 1.0).abs() < 0.01, "near the origin ∫ pdf dω = {integral}");
        }
    }
}

#[test]
fn positioned_samples_are_consistent_and_unbiased() {
    let (w, h) = (64, 32);
    let t = tilted();
    let map = sphere_map(w, h, 2.0, t);
    let p = t.ltw_point(Vec3::new(0.5, -0.3, 0.2));
    let n_dir = Vec3::new(0.3, 0.9, -0.2).normalize();
    let mut rng = Rng(4);
    let n = 200_000;
    let mut est = glam::DVec3::ZERO;
    for _ in 0..n {
        let s = map.sample(rng.vec2(), p).unwrap();
        let x = s.position.unwrap();
        assert!(((x - p).length() - s.distance).abs() < 1e-4 && (s.wi - (x - p).normalize()).length() < 1e-4);
        // Light on the sphere: |WTL(x)| = r.
        assert!((t.wtl_point(x).length() - 2.0).abs() < 1e-4);
        let pp = map.pdf_point(p, x);
        assert!((pp - s.pdf).abs() <= 2e-3 * s.pdf, "pdf_point {pp} vs sample {}", s.pdf);
        let pd = map.pdf_dir(p, x - t.origin);
        assert!((pd - s.pdf).abs() <= 2e-3 * s.pdf, "pdf_dir {pd} vs sample {}", s.pdf);
        let c = s.wi.dot(n_dir).max(0.0) as f64;
        est += s.radiance.as_dvec3() * c / s.pdf as f64;
    }
    est /= n as f64;
    // The exact texel sum of the same (facing-patch) model.
    let exact = map.irradiance(p, n_dir).as_dvec3();
    let rel = ((est - exact) / exact).abs().max_element();
    assert!(rel < 0.02, "MC irradiance {est} vs texel sum {exact}");
}

#[test]
fn one_bright_pixel_lands_where_the_ltw_puts_it() {
    let (w, h) = (32, 16);
    let (px, py) = (5usize, 3usize);
    let z = 3.0f32;
    let mut rad = vec![Vec3::ZERO; w * h];
    rad[py * w + px] = Vec3::new(100.0, 50.0, 25.0);
    let origin = Vec3::new(1.0, 2.0, 3.0);
    let scale = 2.0;
    let t = MapTransform::new(origin, Vec3::new(0.0, 30.0, 0.0), scale, Up::Y);
    let map = LightDepthMap::from_pixels(w, h, rad, Some(vec![z; w * h]), t, None).unwrap();
    // Expected by hand: equirect, then Z-up → Y-up (x, y, z) → (x, z, −y), then 30° about +Y.
    let u = (px as f64 + 0.5) / w as f64;
    let v = (py as f64 + 0.5) / h as f64;
    let (phi, theta) = ((0.5 - u) * 2.0 * PI, v * PI);
    let dl = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()];
    let dy = [dl[0], dl[2], -dl[1]];
    let a = 30f64.to_radians();
    let dr = [dy[0] * a.cos() + dy[2] * a.sin(), dy[1], -dy[0] * a.sin() + dy[2] * a.cos()];
    let k = (z * scale) as f64;
    let want = Vec3::new(
        (origin.x as f64 + k * dr[0]) as f32,
        (origin.y as f64 + k * dr[1]) as f32,
        (origin.z as f64 + k * dr[2]) as f32,
    );
    let texel = map.texel(px, py);
    let got = texel.position.unwrap();
    assert!((got - want).length() < 1e-4, "texel light at {got}, expected {want}");
    assert!((texel.depth - 6.0).abs() < 1e-6);
    // Every sample is that pixel, inside its footprint, with the converted pdf.
    let footprint = (k * PI / h as f64 * 1.5) as f32;
    let p = Vec3::new(-1.0, 0.5, 2.0);
    let q = 1.0 / pixel_solid_angle(py, w, h);
    let mut rng = Rng(8);
    for _ in 0..1000 {
        let s = map.sample(rng.vec2(), p).unwrap();
        let x = s.position.unwrap();
        assert!((x - want).length() < footprint, "sample light at {x}, pixel centre {want}");
        assert_eq!(s.radiance, Vec3::new(100.0, 50.0, 25.0));
        let want_pdf = q * ((x - p).length_squared() as f64) / (k * k);
        assert!(((s.pdf as f64) - want_pdf).abs() < 1e-3 * want_pdf, "pdf {} vs {want_pdf}", s.pdf);
    }
    // Seen along the pixel's direction from the origin, the directional lookup finds it.
    assert!(map.radiance_dir_nearest(texel.dir_world).x == 100.0);
    assert!(map.radiance_point(want).x > 10.0);
    let _ = Quat::IDENTITY;
}

#[test]
fn depth_rules_and_guards() {
    let (w, h) = (4, 2);
    let depth = vec![-1.0, 0.0, f32::NAN, f32::INFINITY, 5.0, 50.0, 1e-30, 1.0];
    let map =
        LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], Some(depth), MapTransform::default(), Some(10.0))
            .unwrap();
    assert!(map.has_depth());
    for x in 0..4 {
        assert!(map.texel(x, 0).position.is_none() && map.texel(x, 0).depth == f32::INFINITY, "pixel {x}");
    }
    assert!(map.texel(0, 1).position.is_some() && map.texel(0, 1).depth == 5.0);
    assert!(map.texel(1, 1).position.is_none(), "beyond far");
    // Out-of-range texel coordinates clamp instead of panicking.
    assert_eq!(map.texel(100, 100).depth, 1.0);
    let mut rng = Rng(3);
    for p in [Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0), map.texel(3, 1).position.unwrap(), Vec3::splat(1e30)] {
        for _ in 0..2000 {
            if let Some(s) = map.sample(rng.vec2(), p) {
                assert!(s.pdf.is_finite() && s.pdf > 0.0 && s.wi.is_finite() && s.radiance.is_finite(), "{s:?} at {p}");
                assert!((s.wi.length() - 1.0).abs() < 1e-3);
            }
            let d = rng.sphere();
            for v in [map.pdf_dir(p, d), map.pdf_point(p, d), map.pdf_point(p, Vec3::ZERO), map.pdf_dir(p, Vec3::ZERO)]
            {
                assert!(v.is_finite() && v >= 0.0, "{v}");
            }
            assert!(map.radiance_point(p).is_finite() && map.radiance_dir(d).is_finite());
        }
    }
    // Sampled exactly at its own light position: no sample rather than an infinite pdf.
    let one =
        LightDepthMap::from_pixels(1, 1, vec![Vec3::ONE], Some(vec![2.0]), MapTransform::default(), None).unwrap();
    let s = one.sample(Vec2::new(0.5, 0.5), Vec3::ZERO).unwrap();
    assert!(one.sample(Vec2::new(0.5, 0.5), s.position.unwrap()).is_none());
    assert_eq!(one.pdf_point(s.position.unwrap(), s.position.unwrap()), 0.0);
    assert!(one.radiance_point(Vec3::ZERO).is_finite());

    // Directional mode drops the depth.
    let mut m2 = map.clone();
    m2.make_directional();
    assert!(!m2.has_depth() && m2.texel(0, 1).position.is_none());
    assert!(m2.sample(Vec2::splat(0.3), Vec3::ONE).unwrap().position.is_none());

    // A black map has no light to sample.
    let black = LightDepthMap::from_pixels(2, 2, vec![Vec3::ZERO; 4], None, MapTransform::default(), None).unwrap();
    assert!(black.sample(Vec2::splat(0.5), Vec3::ZERO).is_none());
    assert_eq!(black.pdf_dir(Vec3::ZERO, Vec3::X), 0.0);
}

#[test]
fn bad_radiance_is_an_error_naming_pixel_and_value() {
    for (bad, what) in [(f32::NAN, "NaN"), (-0.5, "-0.5"), (f32::INFINITY, "inf")] {
        let mut rad = vec![Vec3::ONE; 6];
        rad[4] = Vec3::new(1.0, bad, 1.0);
        let e = LightDepthMap::from_pixels(3, 2, rad, None, MapTransform::default(), None).unwrap_err().to_string();
        assert!(e.contains("(1, 1)") && e.contains(what) && e.contains("channel G"), "{e}");
    }
    let e = LightDepthMap::from_pixels(3, 2, vec![Vec3::ONE; 5], None, MapTransform::default(), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("5 radiance values") && e.contains("3x2"), "{e}");
    let bad_t = MapTransform { scale: 0.0, ..Default::default() };
    let e = LightDepthMap::from_pixels(1, 1, vec![Vec3::ONE], None, bad_t, None).unwrap_err().to_string();
    assert!(e.contains("scale"), "{e}");
    // Huge but finite HDR values work.
    let mut rad = vec![Vec3::splat(0.01); 16 * 8];
    rad[40] = Vec3::splat(1e6);
    let m = LightDepthMap::from_pixels(16, 8, rad, Some(vec![1.0; 128]), MapTransform::default(), None).unwrap();
    let mut rng = Rng(2);
    let mut hits = 0;
    for _ in 0..1000 {
        let s = m.sample(rng.vec2(), Vec3::new(0.1, 0.0, 0.0)).unwrap();
        assert!(s.pdf.is_finite() && s.pdf > 0.0);
        hits += (s.radiance.x == 1e6) as usize;
    }
    assert!(hits > 990, "{hits}");
}
