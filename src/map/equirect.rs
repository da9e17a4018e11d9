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

const TAU: f32 = std::f32::consts::TAU;
const PI: f32 = std::f32::consts::PI;

/// Normalize `d` robustly (pre-scaled so huge finite vectors do not overflow). `None` for zero
/// or non-finite input.
#[inline]
pub(crate) fn safe_normalize(d: Vec3) -> Option<Vec3> {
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

/// Light-space direction → `(u, v)` in `[0, 1)×[0, 1]`. Need not be unit length. Zero or
/// non-finite input maps to `(0.5, 0.5)` (the +X horizon).
#[inline]
pub fn dir_to_uv(d: Vec3) -> Vec2 {
    let Some(n) = safe_normalize(d) else {
        return Vec2::new(0.5, 0.5);
    };
    let theta = n.z.clamp(-1.0, 1.0).acos();
    let phi = n.y.atan2(n.x);
    let mut u = 0.5 - phi / TAU;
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
    Vec2::new(u, (theta / PI).clamp(0.0, 1.0))
}

/// `(u, v)` → unit light-space direction. `u` is periodic, `v` is clamped to `[0, 1]`;
/// non-finite input gives +Z.
#[inline]
pub fn uv_to_dir(uv: Vec2) -> Vec3 {
    if !uv.is_finite() {
        return Vec3::Z;
    }
    let u = uv.x - uv.x.floor();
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
    let phi = (0.5 - u) * TAU;
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// The pixel containing `uv` in a `w × h` map (clamped into range).
#[inline]
pub fn uv_to_pixel(uv: Vec2, w: usize, h: usize) -> (usize, usize) {
    let fx = if uv.x.is_finite() { uv.x - uv.x.floor() } else { 0.5 };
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
    fn solid_angles_sum_to_4pi() {
        let (w, h) = (7, 5);
        let s: f64 = (0..h).map(|y| pixel_solid_angle(y, w, h) * w as f64).sum();
        assert!((s - 4.0 * PI64).abs() < 1e-12);
    }
}
