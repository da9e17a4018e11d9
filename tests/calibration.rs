//! Fitting a map's rotation and origin to correspondences (`lightdepth fit`): on a synthetic
//! panorama of the Blender fixture room placed with a known rotation and offset, the fit recovers
//! both, its residual is ~0 for exact pixels and grows with the pixels' noise; too few points and
//! points on one line are refused.

use std::path::Path;

use glam::{DVec3, Vec3};
use lightdepth::map::calibrate::{CalibrationError, Correspondence, fit, pixel_of_point};
use lightdepth::map::{MapTransform, Up, euler_xyz_deg};

const W: usize = 1024;
const H: usize = 512;

/// The room's 8 corners and the lamp's 4 (tests/fixtures/blender5/README.md).
fn room_points() -> Vec<DVec3> {
    let mut v = Vec::new();
    for &x in &[-2.0, 2.0] {
        for &y in &[-1.6, 1.6] {
            for &z in &[0.0, 2.4] {
                v.push(DVec3::new(x, y, z));
            }
        }
    }
    for &(x, y) in &[(0.3, -0.3), (0.3, 0.3), (0.9, 0.3), (0.9, -0.3)] {
        v.push(DVec3::new(x, y, 2.39));
    }
    v
}

/// A deterministic normal deviate per (point, axis), by Box–Muller over a hash.
fn gauss(i: usize, k: usize) -> f64 {
    let h = |n: u64| {
        let mut z = n.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (u1, u2) = (h((i * 2 + k) as u64 * 2 + 1).max(1e-12), h((i * 2 + k) as u64 * 2 + 2));
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The correspondences a user would read off the panorama a map placed by `truth` shows, with
/// `noise` pixels of error in each coordinate.
fn observed(truth: &MapTransform, points: &[DVec3], noise: f64) -> Vec<Correspondence> {
    points
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let [x, y] = pixel_of_point(truth, p, W, H);
            Correspondence { pixel: [x + noise * gauss(i, 0), y + noise * gauss(i, 1)], point: p, line: i + 1 }
        })
        .collect()
}

fn truth(up: Up) -> (MapTransform, DVec3) {
    let deg = DVec3::new(1.5, -2.0, 35.0);
    (MapTransform::new(Vec3::new(0.45, 0.15, 1.52), deg.as_vec3(), 1.0, up), deg)
}

/// From the scene's first guess (the capture point 7 cm off, no rotation), exact pixels give
/// back the rotation to 0.001° and the origin to 0.1 mm with a residual under 10⁻³ px, for Z-up
/// and Y-up maps; the fitted rotation written as the scene file's Euler angles is the truth's.
#[test]
fn the_fit_recovers_a_known_rotation_and_offset() {
    for up in [Up::Z, Up::Y] {
        let (t, deg) = truth(up);
        let guess = MapTransform { origin: Vec3::new(0.4, 0.2, 1.5), up, ..MapTransform::default() };
        let f = fit(&observed(&t, &room_points(), 0.0), W, H, &guess, Path::new("points.csv")).unwrap();
        let angle = f.transform.rotation.angle_between(t.rotation).to_degrees();
        let off = (f.origin - t.origin.as_dvec3()).length();
        eprintln!("{up}: rotation off by {angle:.2e}°, origin by {off:.2e}, residual {:.2e} px", f.rms_px);
        assert!(angle < 1e-3, "{up}: rotation off by {angle}°");
        assert!(off < 1e-4, "{up}: origin off by {off}");
        assert!(f.rms_px < 1e-3, "{up}: residual {} px", f.rms_px);
        assert!((f.rotation_deg - deg).abs().max_element() < 1e-3, "{up}: {} vs {deg}", f.rotation_deg);
        let q = euler_xyz_deg(f.rotation_deg.as_vec3());
        assert!(q.angle_between(t.rotation) < 1e-4);
    }
}

/// With noisy pixels the residual is about the noise and grows with it, and so do the errors of the recovered placement.
#[test]
fn the_residual_grows_with_the_noise() {
    let (t, _) = truth(Up::Z);
    let guess = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let mut last = (0.0, 0.0);
    for noise in [0.25, 1.0, 4.0] {
        let f = fit(&observed(&t, &room_points(), noise), W, H, &guess, Path::new("points.csv")).unwrap();
        let d = |q: glam::Quat| glam::DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64);
        let angle = d(f.transform.rotation).angle_between(d(t.rotation)).to_degrees();
        let off = (f.origin - t.origin.as_dvec3()).length();
        eprintln!("noise {noise} px: residual {:.3} px RMS, rotation off {angle:.3}°, origin off {off:.4}", f.rms_px);
        assert!(f.rms_px > 0.3 * noise && f.rms_px < 1.5 * noise, "noise {noise}: residual {}", f.rms_px);
        assert!(f.rms_px > 2.0 * last.0, "the residual grows with the noise");
        assert!(off > last.1, "so does the origin's error");
        // A pixel is 0.35° at 1024 wide: the fit stays within a few pixels' angle.
        assert!(angle < noise * 0.35, "noise {noise}: rotation off by {angle}°");
        last = (f.rms_px, off);
    }
}

/// Two points are too few for six unknowns, and three points on one line do not fix the origin
/// (it can turn about the line): both refused, naming the file.
#[test]
fn too_few_or_collinear_points_are_refused() {
    let (t, _) = truth(Up::Z);
    let guess = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let p = Path::new("points.csv");
    let two = observed(&t, &room_points()[..2], 0.0);
    let e = fit(&two, W, H, &guess, p).unwrap_err();
    assert!(matches!(e, CalibrationError::TooFew { count: 2, .. }), "{e}");
    assert!(e.to_string().contains("points.csv") && e.to_string().contains("at least 3"), "{e}");
    // Three exact points fit (exactly).
    let three = observed(&t, &[room_points()[0], room_points()[3], room_points()[5]], 0.0);
    assert!(fit(&three, W, H, &guess, p).unwrap().rms_px < 1e-3);
    let line: Vec<DVec3> = (0..4).map(|k| DVec3::new(-2.0 + k as f64, 1.6, 2.4)).collect();
    let e = fit(&observed(&t, &line, 0.0), W, H, &guess, p).unwrap_err().to_string();
    assert!(e.contains("points.csv") && e.contains("do not determine"), "{e}");
    // A pixel outside the panorama names its line.
    let mut bad = observed(&t, &room_points(), 0.0);
    bad[4].pixel = [W as f64 + 3.0, 10.0];
    let e = fit(&bad, W, H, &guess, p).unwrap_err().to_string();
    assert!(e.starts_with("points.csv:5:") && e.contains("outside the 1024x512"), "{e}");
}
