//! Numerical stability: for each hard case of `tests/render_hard_cases.rs` (camera at the map
//! origin, shading points at light positions, zero / infinite / NaN depth pixels, a 1e6 HDR
//! pixel, grazing rays, a scene 1e4 units from the origin) the render converges to its own
//! high-spp reference as samples grow — relMSE at 4, 16 and 64 spp strictly decreasing, with a
//! log-log slope near −1 (error ∝ 1/spp) — with no NaN or Inf in any pass and no firefly
//! surviving at 64 spp (the largest pixel error bounded relative to the reference's largest
//! pixel).
//!
//! The slope is −1 for independent samples; the sampler is Owen-scrambled Sobol, which converges
//! faster on smooth pixels, so slopes between −1.0 and −1.35 are measured (printed by each test).
//! Measured (relMSE at 4, 16, 64 spp; slope; max error at 64 spp / reference max):
//!
//! | case                 | relMSE 4 / 16 / 64         | slope | firefly ratio |
//! |----------------------|----------------------------|-------|---------------|
//! | camera at origin     | 3.9e-1 / 7.4e-2 / 9.1e-3   | −1.35 | 0.016         |
//! | lights on the floor  | 9.8e-1 / 1.1e-1 / 2.7e-2   | −1.29 | 0.20          |
//! | zero/inf/NaN depths  | 1.2e-1 / 2.7e-2 / 5.8e-3   | −1.08 | 0.007         |
//! | 1e6 pixel            | 7.0e-2 / 8.4e-3 / 3.4e-3   | −1.09 | 0.66 (!)      |
//! | grazing (c. variate) | 2.3e-2 / 1.2e-2 / 7.8e-4   | −1.21 | 0.008         |
//! | 1e4 from the origin  | 1.1e-1 / 2.5e-2 / 6.8e-3   | −1.00 | 0.015         |
//!
//! Two cases fail and are ignored for the lead, each next to a passing variant:
//! - the 1e6 pixel leaves fireflies: BSDF rays that hit the environment (or escape) are given
//!   the *bilinear* map radiance (`radiance_point` / `radiance_dir`), which spreads the 1e6
//!   pixel over its neighbours, while NEE samples and MIS weighs the *piecewise-constant* pixels.
//!   Hits on the neighbours get MIS weight ~1 and radiance ~1e6/4: two 1024-spp references
//!   differ by 364 on a pixel worth ~30–100, already with max_bounces = 1;
//! - eq. 3 near a wall corner (the grazing camera sits 0.1 m from two walls): light samples are
//!   drawn by the map's luminance as seen from the capture point, and a wall texel a few cm
//!   from the floor point gets a weight up to 1600× E0, so eq. 3 does not settle by 64 spp.

mod common;

use common::hard_cases::*;
use common::*;
use glam::Vec3;
use lightdepth::map::LightDepthMap;
use lightdepth::method::integrator::Options;
use lightdepth::output::compare::metrics;
use lightdepth::scene::{Scene, SupportEstimator};

const REFERENCE_SPP: u32 = 1024;
const LADDER: [u32; 3] = [4, 16, 64];

struct Case {
    name: &'static str,
    scene: Scene,
    map: LightDepthMap,
    opts: Options,
}

/// The largest pixel error at 64 spp may be this fraction of the reference's brightest pixel.
const FIREFLY: f64 = 0.3;
/// The log-log slope of relMSE against spp must lie in this range. Steeper than −1 is normal:
/// the sampler is Owen-scrambled Sobol, and with the control-variate support estimator (the
/// default) walls and unshadowed floor are exact, leaving only the smooth integrands of the
/// balls (measured −2.18 for the camera at the map origin). The reference is rendered with an
/// independent seed, so a slope this steep is convergence, not correlation.
const SLOPE: (f64, f64) = (-3.0, -0.8);

/// Convergence of one case, with the measured numbers printed for the record. Returns relMSE
/// at the ladder's rungs.
fn converges(case: Case, check_fireflies: bool) -> [f64; 3] {
    let s = |spp: u32, seed: u64| Setup { spp, seed, opts: case.opts, ..Setup::default() };
    let reference = render_scene(&case.scene, Some(&case.map), &s(REFERENCE_SPP, 1001));
    assert_all_finite(&reference, case.name);
    let rref: Vec<Vec3> = reference.means().iter().map(|p| p.radiance).collect();
    let ref_max = rref.iter().map(|c| c.max_element() as f64).fold(0.0, f64::max);
    let all = vec![true; rref.len()];
    let mut errs = Vec::new();
    let mut max_err = 0.0;
    for spp in LADDER {
        let r = render_scene(&case.scene, Some(&case.map), &s(spp, 7));
        assert_all_finite(&r, case.name);
        let rgb: Vec<Vec3> = r.means().iter().map(|p| p.radiance).collect();
        let m = metrics(&rgb, &rref, &all);
        errs.push(m.rel_mse);
        max_err = m.max_error;
    }
    // Least-squares slope of log relMSE against log spp.
    let xs: Vec<f64> = LADDER.iter().map(|&n| (n as f64).ln()).collect();
    let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / 3.0, ys.iter().sum::<f64>() / 3.0);
    let slope = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / xs.iter().map(|x| (x - mx) * (x - mx)).sum::<f64>();
    eprintln!(
        "{}: relMSE at {:?} spp = {:.3e} {:.3e} {:.3e}, slope {slope:.2}; max error at 64 spp {max_err:.3e}, reference max {ref_max:.3e} (ratio {:.3})",
        case.name,
        LADDER,
        errs[0],
        errs[1],
        errs[2],
        max_err / ref_max
    );
    assert!(errs[0] > errs[1] && errs[1] > errs[2], "{}: relMSE not strictly decreasing: {errs:?}", case.name);
    assert!(slope > SLOPE.0 && slope < SLOPE.1, "{}: log-log slope {slope} (relMSE {errs:?})", case.name);
    assert!(
        !check_fireflies || max_err < FIREFLY * ref_max,
        "{}: firefly: max error {max_err} at 64 spp, reference max {ref_max}",
        case.name
    );
    [errs[0], errs[1], errs[2]]
}

const O: Vec3 = Vec3::new(0.0, 0.0, 1.5);

#[test]
fn camera_at_the_map_origin() {
    let scene = scene(&(room("", Vec3::ZERO) + &camera(O, Vec3::new(1.0, 0.6, 0.9))));
    converges(
        Case { name: "camera at the map origin", scene, map: room_map(O, Vec3::ZERO, plain), opts: Options::default() },
        true,
    );
}

#[test]
fn shading_points_at_light_positions() {
    // A ball over a bright patch of floor, seen from below: its underside is lit by lights that
    // lie on the support floor (to half-float precision).
    let text = room("", Vec3::ZERO).replace("center = [0.3, 0.2, 0.26]", "center = [0.3, 0.2, 0.9]")
        + &camera(Vec3::new(-0.6, -0.5, 0.03), Vec3::new(0.3, 0.2, 0.8));
    let patch = |x: Vec3| {
        if x.z < 0.01 && (x.x - 0.3).abs() < 0.5 && (x.y - 0.2).abs() < 0.5 { Vec3::splat(50.0) } else { plain(x) }
    };
    converges(
        Case {
            name: "lights on the floor",
            scene: scene(&text),
            map: room_map(O, Vec3::ZERO, patch),
            opts: Options::default(),
        },
        true,
    );
}

#[test]
fn zero_infinite_and_nan_depth_pixels() {
    let scene = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-1.5, -1.5, 1.2), Vec3::new(0.3, 0.2, 0.1))));
    let mut i = 0usize;
    let map = map_from_fn(128, 64, O, |d| {
        i += 1;
        let z = degenerate_depth(i, O, d);
        (plain(O + d * box_depth(O, d)), z)
    });
    converges(Case { name: "zero/inf/NaN depths", scene, map, opts: Options::default() }, true);
}

fn hdr_case() -> Case {
    // One positioned pixel of 1e6 on the ceiling almost straight above the ball: a point light
    // carrying most of the map's power, next to a dim room.
    let scene = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-1.5, -1.5, 1.2), Vec3::new(0.3, 0.2, 0.1))));
    let (w, h) = (128usize, 64usize);
    let mut i = 0usize;
    let map = map_from_fn(w, h, O, |d| {
        let c = if i == 3 * w + 90 { Vec3::splat(1e6) } else { Vec3::splat(0.3) };
        i += 1;
        (c, half::f16::from_f32(box_depth(O, d)).to_f32())
    });
    Case { name: "1e6 pixel", scene, map, opts: Options::default() }
}

/// Finite and converging (the firefly check is the test below).
#[test]
fn extreme_hdr_pixel() {
    converges(hdr_case(), false);
}

/// BSDF rays that MIS against light sampling see the same piecewise-constant pixels (they once
/// got the bilinear radiance, and a 1e6 pixel leaked into its neighbours' footprint with a MIS
/// weight of ~1: fireflies of ~4e5 per sample).
#[test]
fn extreme_hdr_pixel_leaves_no_fireflies() {
    converges(hdr_case(), true);
}

fn grazing_case(est: SupportEstimator) -> Case {
    let scene = scene(&(room("", Vec3::ZERO) + &camera(Vec3::new(-1.9, -1.9, 1e-4), Vec3::new(1.9, 1.9, 1e-4))));
    let opts = Options { support_estimator: est, ..Options::default() };
    Case { name: "grazing", scene, map: room_map(O, Vec3::ZERO, plain), opts }
}

/// Grazing: the camera a hair above the support floor, looking along it, with the control
/// variate (exactly M where nothing is blocked, so the floor's numerics are what is tested).
#[test]
fn grazing_rays_along_the_floor() {
    converges(grazing_case(SupportEstimator::ControlVariate), true);
}

/// The same with eq. 3, whose samples weigh the light by `w/E0` unblocked as well as blocked.
/// Next to a wall corner, one support-light table for the whole floor drew the nearby wall texels
/// far less often than they matter there (relMSE 6.5, 14.0, 2.9 at 4, 16, 64 spp, not
/// decreasing). With a table per tile of the floor it reads 1.22, 0.224, 0.050.
#[test]
fn grazing_rays_along_the_floor_eq3() {
    let errs = converges(grazing_case(SupportEstimator::Eq3), true);
    assert!(errs[2] < 0.5, "eq. 3 along the floor: relMSE {} at 64 spp", errs[2]);
}

#[test]
fn far_from_the_origin() {
    let shift = Vec3::new(1e4, -1e4, 1e4);
    let text = room("", shift) + &camera(Vec3::new(-1.5, -1.5, 1.2) + shift, Vec3::new(0.3, 0.2, 0.1) + shift);
    converges(
        Case {
            name: "1e4 from the origin",
            scene: scene(&text),
            map: room_map(O, shift, plain),
            opts: Options::default(),
        },
        true,
    );
}
