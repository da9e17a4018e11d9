//! The equirectangular (latitude–longitude) convention every map and equirect camera shares.
//!
//! Light space is Blender's: Z up. `u` runs left to right over the image, `v` top to bottom.
//! `u = 0.5` looks along +X, `u = 0.25` along +Y, `u = 0.75` along −Y (so `u = 0`/`1` is −X);
//! `v = 0` is the top row (+Z), `v = 1` the bottom (−Z). With φ = atan2(y, x) and θ the angle
//! from +Z: `u = 0.5 − φ / 2π`, `v = θ / π`. This is the layout of a Blender Environment Texture,
//! so panoramas rendered by Blender's equirectangular camera line up without any rotation.
//!
//! Pixel `(x, y)` of a `w × h` map covers `u ∈ [x/w, (x+1)/w)`, `v ∈ [y/h, (y+1)/h)`; its centre
//! is at `((x + ½)/w, (y + ½)/h)`. Every function here is total: zero, non-finite or huge inputs
//! give some finite output instead of NaN.

use glam::{Vec2, Vec3};
use std::f64::consts::PI as PI64;

use crate::core::trig;

const TAU: f32 = std::f32::consts::TAU;
const PI: f32 = std::f32::consts::PI;

/// Normalize `d` robustly (pre-scaled so huge finite vectors do not overflow). `None` for zero
/// or non-finite input.
#[inline]
pub(crate) fn safe_normalize(d: Vec3) -> Option<Vec3> {
    // Fast path: a squared length well inside the normal range cannot have overflowed or
    // underflowed, so one square root and one reciprocal do (NaN fails the test).
    let l2 = d.length_squared();
    if l2 > 1e-30 && l2 < 1e30 {
        return Some(d * (1.0 / l2.sqrt()));
    }
    if !d.is_finite() {
        return None;
    }
    let m = d.abs().max_element();
    if m <= 0.0 {
        return None;
    }
    let s = d / m;
    let n = s / s.length();
    if n.is_finite() { Some(n) } else { None }
}

/// `atan2(y, x)` in `[-π, π]` without libm: an odd polynomial for atan on `[0, 1]` (degree 15,
/// fitted to 4e-8 rad; in f32 arithmetic at most 3e-7 rad, 1.2 ulp of π) and
/// octant folding. Map lookups do two of these per query, where libm's `acosf` and `atan2f`
/// were a tenth of a frame. Zero inputs give ±0 or ±π as `atan2` does; no input gives NaN
/// unless one is NaN.
#[inline]
pub(crate) fn fast_atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    let a = if hi > 0.0 { lo / hi } else { 0.0 };
    let a = if a.is_finite() { a } else { 1.0 };
    let s = a * a;
    let mut r = -0.004_055_599_f32;
    r = r * s + 0.021_866_585;
    r = r * s - 0.055_917_39;
    r = r * s + 0.096_425_54;
    r = r * s - 0.139_087_63;
    r = r * s + 0.199_465_91;
    r = r * s - 0.333_298_63;
    r = r * s + 0.999_999_34;
    let mut t = r * a;
    if ay > ax {
        t = std::f32::consts::FRAC_PI_2 - t;
    }
    if x.is_sign_negative() {
        t = PI - t;
    }
    t.copysign(y)
}

/// Light-space direction → `(u, v)` in `[0, 1)×[0, 1]`. Need not be unit length. Zero or
/// non-finite input maps to `(0.5, 0.5)` (the +X horizon).
#[inline]
pub fn dir_to_uv(d: Vec3) -> Vec2 {
    // Fast path: with the squared length well inside the normal range nothing below can
    // overflow or underflow, and both arctangents are scale-free, so no scaling is needed (NaN
    // and infinite input fail the test).
    let l2 = d.length_squared();
    if l2 > 1e-30 && l2 < 1e30 {
        return uv_of_finite(d);
    }
    if !d.is_finite() || d == Vec3::ZERO {
        return Vec2::new(0.5, 0.5);
    }
    // Scale so that huge or tiny components neither overflow nor underflow.
    let n = d / d.abs().max_element();
    if !n.is_finite() {
        // Subnormal input flushed to zero by DAZ on render threads.
        return Vec2::new(0.5, 0.5);
    }
    uv_of_finite(n)
}

/// [`dir_to_uv`] of a nonzero direction whose squared components neither overflow nor underflow.
#[inline(always)]
fn uv_of_finite(n: Vec3) -> Vec2 {
    let theta = fast_atan2((n.x * n.x + n.y * n.y).sqrt(), n.z);
    let phi = fast_atan2(n.y, n.x);
    let mut u = 0.5 - phi * (1.0 / TAU);
    if u >= 1.0 {
        u -= 1.0;
    }
    if u < 0.0 {
        u += 1.0;
    }
    // Rounding can still land exactly on 1.0.
    if u >= 1.0 {
        u = 0.0;
    }
    Vec2::new(u, (theta * (1.0 / PI)).clamp(0.0, 1.0))
}

/// `(u, v)` → unit light-space direction. `u` is periodic, `v` is clamped to `[0, 1]`;
/// non-finite input gives +Z.
#[inline]
pub fn uv_to_dir(uv: Vec2) -> Vec3 {
    if !uv.is_finite() {
        return Vec3::Z;
    }
    let u = uv.x - trig::floor(uv.x);
    let phi = (0.5 - u) * TAU;
    let theta = uv.y.clamp(0.0, 1.0) * PI;
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// Direction from `cos θ` and `u` (used for sampling uniformly in solid angle within a pixel).
#[inline]
pub(crate) fn dir_from_cos_theta(cos_theta: f32, u: f32) -> Vec3 {
    let ct = cos_theta.clamp(-1.0, 1.0);
    let st = (1.0 - ct * ct).max(0.0).sqrt();
    let (sp, cp) = crate::core::trig::sin_cos_turns(0.5 - u);
    Vec3::new(st * cp, st * sp, ct)
}

/// The pixel containing `uv` in a `w × h` map (clamped into range).
#[inline]
pub fn uv_to_pixel(uv: Vec2, w: usize, h: usize) -> (usize, usize) {
    let fx = if uv.x.is_finite() { uv.x - trig::floor(uv.x) } else { 0.5 };
    let fy = if uv.y.is_finite() { uv.y.clamp(0.0, 1.0) } else { 0.5 };
    let x = ((fx * w as f32) as usize).min(w.saturating_sub(1));
    let y = ((fy * h as f32) as usize).min(h.saturating_sub(1));
    (x, y)
}

/// The centre of pixel `(x, y)` in `uv`.
#[inline]
pub fn pixel_center_uv(x: usize, y: usize, w: usize, h: usize) -> Vec2 {
    Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32)
}

/// `cos θ` at the top edge of row `y` of a map with `h` rows (`y = h` gives the bottom edge).
#[inline]
pub fn row_edge_cos(y: usize, h: usize) -> f64 {
    (PI64 * y as f64 / h as f64).cos()
}

/// Solid angle (sr) of any one pixel of row `y` of a `w × h` map, seen from the map origin:
/// `(2π / w)·(cos θ_top − cos θ_bottom)`.
#[inline]
pub fn pixel_solid_angle(y: usize, w: usize, h: usize) -> f64 {
    let dphi = 2.0 * PI64 / w as f64;
    dphi * (row_edge_cos(y, h) - row_edge_cos(y + 1, h)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_follow_blender() {
        let close = |a: Vec2, b: Vec2| (a - b).abs().max_element() < 1e-6;
        assert!(close(dir_to_uv(Vec3::X), Vec2::new(0.5, 0.5)));
        assert!(close(dir_to_uv(Vec3::Y), Vec2::new(0.25, 0.5)));
        assert!(close(dir_to_uv(-Vec3::Y), Vec2::new(0.75, 0.5)));
        assert!(dir_to_uv(Vec3::Z).y < 1e-6);
        assert!(dir_to_uv(-Vec3::Z).y > 1.0 - 1e-6);
        assert!((uv_to_dir(Vec2::new(0.5, 0.5)) - Vec3::X).length() < 1e-6);
        assert!((uv_to_dir(Vec2::new(0.25, 0.5)) - Vec3::Y).length() < 1e-6);
        assert!((uv_to_dir(Vec2::new(0.0, 0.5)) + Vec3::X).length() < 1e-6);
    }

    #[test]
    fn degenerate_inputs_stay_finite() {
        for d in [Vec3::ZERO, Vec3::NAN, Vec3::INFINITY, Vec3::splat(1e30), Vec3::new(0.0, 0.0, -1e-38)] {
            let uv = dir_to_uv(d);
            assert!(uv.is_finite() && uv.x >= 0.0 && uv.x < 1.0 && (0.0..=1.0).contains(&uv.y), "{d} -> {uv}");
        }
        for uv in [Vec2::NAN, Vec2::new(1e30, -5.0), Vec2::new(-0.25, 2.0)] {
            let d = uv_to_dir(uv);
            assert!(d.is_finite() && (d.length() - 1.0).abs() < 1e-5, "{uv} -> {d}");
        }
    }

    #[test]
    fn fast_atan2_matches_libm() {
        let mut rng = 0xdead_beef_u64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(1));
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut worst = 0.0f64;
        let specials = [0.0f32, -0.0, 1.0, -1.0, 1e-30, -1e-30, 3e38, -3e38, 1e-45];
        let pairs = specials.iter().flat_map(|&a| specials.iter().map(move |&b| (a, b))).chain((0..200_000).map(|i| {
            let scale = if i % 3 == 0 { 1e-3 } else { 1.0 };
            ((next() * scale) as f32, next() as f32)
        }));
        for (y, x) in pairs {
            let exact = (y as f64).atan2(x as f64);
            let got = fast_atan2(y, x) as f64;
            worst = worst.max((got - exact).abs());
        }
        // Results near ±π have an ulp of 2.4e-7; the fit adds at most half of that.
        assert!(worst < 4e-7, "worst error {worst:e} rad");
        // Exactly the axis directions.
        assert_eq!(fast_atan2(0.0, 1.0), 0.0);
        assert_eq!(fast_atan2(1.0, 0.0), std::f32::consts::FRAC_PI_2);
        assert_eq!(fast_atan2(0.0, -1.0), PI);
        assert_eq!(fast_atan2(-0.0, -1.0), -PI);
    }

    #[test]
    fn dir_to_uv_lands_in_the_pixel_libm_gives() {
        // Pixel assignment with the fast arctangent against f64 trigonometry on an 8K map; only
        // directions within rounding distance of a pixel edge may differ.
        let (w, h) = (8192usize, 4096usize);
        let mut rng = 7u64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(1));
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut differ = 0;
        let n = 100_000;
        for _ in 0..n {
            let d = glam::DVec3::new(next(), next(), next());
            if d.length() < 1e-3 {
                continue;
            }
            let dn = d.normalize();
            let u = (0.5 - dn.y.atan2(dn.x) / (2.0 * PI64)).rem_euclid(1.0);
            let v = dn.z.acos() / PI64;
            let exact = (((u * w as f64) as usize).min(w - 1), ((v * h as f64) as usize).min(h - 1));
            let got = uv_to_pixel(dir_to_uv(d.as_vec3()), w, h);
            if got != exact {
                differ += 1;
                let (fu, fv) = (u * w as f64, v * h as f64);
                let edge = (fu - fu.round()).abs().min((fv - fv.round()).abs());
                assert!(edge < 2e-3, "{d}: {got:?} vs {exact:?}, {edge} pixels from an edge");
            }
        }
        assert!(differ < n / 500, "{differ} of {n} differ");
    }

    #[test]
    fn subnormal_directions_stay_finite_with_daz() {
        // Render threads flush subnormals (FTZ/DAZ): a subnormal direction must not become NaN.
        let pool = crate::accel::thread_pool(1).expect("pool");
        for d in [Vec3::new(1e-40, 1e-41, 0.0), Vec3::new(0.0, -3e-45, 1e-39), Vec3::splat(1e-42)] {
            let uv = pool.install(|| dir_to_uv(d));
            assert!(uv.is_finite() && (0.0..1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y), "{d} -> {uv}");
        }
    }

    #[test]
    fn solid_angles_sum_to_4pi() {
        let (w, h) = (7, 5);
        let s: f64 = (0..h).map(|y| pixel_solid_angle(y, w, h) * w as f64).sum();
        assert!((s - 4.0 * PI64).abs() < 1e-12);
    }
}
