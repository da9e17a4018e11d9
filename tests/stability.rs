//! Numerical stability: for each hard case of `tests/render_hard_cases.rs` (camera at the map
//! origin, shading points at light positions, zero / infinite / NaN depth pixels, a 1e6 HDR
//! pixel, grazing rays, a scene 1e4 units from the origin) the render converges to its own
//! high-spp reference as samples grow, with no NaN or Inf in any pass: relMSE at 4, 16 and 64 spp
//! decreasing, its log-log slope steep enough, its value at 64 spp small enough, and no firefly at
//! 64 spp (the largest pixel error against the reference's brightest pixel).
//!
//! Each case has its own [`Bounds`], set from seeds 7, 8 and 9 of the ladder: the slope at 2/3 of
//! the shallowest measured, relMSE at 64 spp and the firefly ratio at 1.5× the worst. Re-measure
//! with `for s in 7 8 9; do LIGHTDEPTH_SEED=$s cargo test --release --test stability --
//! --nocapture; done` (each case prints its figures). The sampler is Owen-scrambled Sobol, which
//! converges faster than 1/spp on smooth pixels: that command prints slopes of −0.80 (the lights
//! on the floor, the noisiest case with a slope bound) to −2.22.
//!
//! The 1e6 pixel, a near-point light carrying most of the map's power, is the noisiest: on one
//! of the three seeds its relMSE rises from 16 to 64 spp (1.1e-3 to 2.0e-3) before it settles,
//! so it is held to a lower error at 64 than at 4 spp and to its bounds, not to a slope.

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

/// What one case must meet (see the module's comment for how each was set).
struct Bounds {
    /// The log-log slope of relMSE against spp must be below this; `None`: relMSE at 64 spp
    /// need only be below relMSE at 4 spp, not strictly decreasing.
    slope: Option<f64>,
    /// relMSE at 64 spp.
    rel_mse_64: f64,
    /// The largest pixel error at 64 spp as a fraction of the reference's brightest pixel;
    /// `None`: not checked.
    firefly: Option<f64>,
}

/// Convergence of one case, with the measured numbers printed for the record. Returns relMSE
/// at the ladder's rungs.
fn converges(case: Case, b: Bounds) -> [f64; 3] {
    let s = |spp: u32, seed: u64| Setup { spp, seed, opts: case.opts, ..Setup::default() };
    let reference = render_scene(&case.scene, Some(&case.map), &s(REFERENCE_SPP, 1001));
    assert_all_finite(&reference, case.name);
    let rref: Vec<Vec3> = reference.means().iter().map(|p| p.radiance).collect();
    let ref_max = rref.iter().map(|c| c.max_element() as f64).fold(0.0, f64::max);
    let all = vec![true; rref.len()];
    let mut errs = Vec::new();
    let mut max_err = 0.0;
    for spp in LADDER {
        let r = render_scene(&case.scene, Some(&case.map), &s(spp, ladder_seed()));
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
    match b.slope {
        Some(bound) => {
            assert!(errs[0] > errs[1] && errs[1] > errs[2], "{}: relMSE not strictly decreasing: {errs:?}", case.name);
            assert!(slope < bound, "{}: log-log slope {slope:.2}, not below {bound} (relMSE {errs:?})", case.name);
        }
        None => assert!(errs[2] < errs[0], "{}: relMSE at 64 spp not below 4 spp's: {errs:?}", case.name),
    }
    assert!(errs[2] < b.rel_mse_64, "{}: relMSE {:.3e} at 64 spp, over {}", case.name, errs[2], b.rel_mse_64);
    if let Some(f) = b.firefly {
        assert!(
            max_err < f * ref_max,
            "{}: firefly: max error {max_err} at 64 spp, over {f} of the reference's max {ref_max}",
            case.name
        );
    }
    [errs[0], errs[1], errs[2]]
}

/// The seed of the ladder's renders: 7, or `LIGHTDEPTH_SEED` (to re-measure the bounds).
fn ladder_seed() -> u64 {
    std::env::var("LIGHTDEPTH_SEED").map_or(7, |s| s.parse().expect("LIGHTDEPTH_SEED: a number"))
}

const O: Vec3 = Vec3::new(0.0, 0.0, 1.5);

#[test]
fn camera_at_the_map_origin() {
    let scene = scene(&(room("", Vec3::ZERO) + &camera(O, Vec3::new(1.0, 0.6, 0.9))));
    converges(
        Case { name: "camera at the map origin", scene, map: room_map(O, Vec3::ZERO, plain), opts: Options::default() },
        Bounds { slope: Some(-0.99), rel_mse_64: 1.6e-4, firefly: Some(0.006) },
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
        Bounds { slope: Some(-0.53), rel_mse_64: 1.4e-2, firefly: Some(0.16) },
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
    converges(
        Case { name: "zero/inf/NaN depths", scene, map, opts: Options::default() },
        Bounds { slope: Some(-0.72), rel_mse_64: 2.8e-3, firefly: Some(0.035) },
    );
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
    converges(hdr_case(), Bounds { slope: None, rel_mse_64: 3.1e-3, firefly: None });
}

/// BSDF rays that MIS against light sampling see the same piecewise-constant pixels (they once
/// got the bilinear radiance, and a 1e6 pixel leaked into its neighbours' footprint with a MIS
/// weight of ~1: fireflies of ~4e5 per sample).
#[test]
fn extreme_hdr_pixel_leaves_no_fireflies() {
    converges(hdr_case(), Bounds { slope: None, rel_mse_64: 3.1e-3, firefly: Some(0.062) });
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
    converges(
        grazing_case(SupportEstimator::ControlVariate),
        Bounds { slope: Some(-0.94), rel_mse_64: 8.6e-4, firefly: Some(0.0135) },
    );
}

/// The same with eq. 3, whose samples weigh the light by `w/E0` unblocked as well as blocked.
/// Next to a wall corner, one support-light table for the whole floor drew the nearby wall texels
/// far less often than they matter there (relMSE 6.5, 14.0, 2.9 at 4, 16, 64 spp, not
/// decreasing). With a table per tile of the floor it reads 1.22, 0.224, 0.050.
#[test]
fn grazing_rays_along_the_floor_eq3() {
    converges(
        grazing_case(SupportEstimator::Eq3),
        Bounds { slope: Some(-0.73), rel_mse_64: 7.5e-2, firefly: Some(0.0135) },
    );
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
        Bounds { slope: Some(-0.65), rel_mse_64: 5.6e-4, firefly: Some(0.011) },
    );
}
