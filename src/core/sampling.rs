//! Warps from the unit square to the shapes that sampling needs beyond the BSDFs' own.

use glam::Vec2;
use std::f32::consts::PI;

use crate::core::trig::sin_cos_small;

/// Shirley–Chiu concentric map from the unit square to the unit disk.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = u * 2.0 - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    // θ = φ in the first case and π/2 − φ in the second, with |φ| ≤ π/4. Which case holds is a
    // coin flip per sample, so both are computed and selected instead of branched on (a
    // mispredicted branch costs more than the few extra multiplies).
    // The selects are blends by m ∈ {0, 1} (exact: one term is ±0), which the compiler keeps
    // branch-free.
    let m = (o.x.abs() > o.y.abs()) as u32 as f32;
    let blend = |x: f32, y: f32| m * x + (1.0 - m) * y;
    let (r, t) = (blend(o.x, o.y), blend(o.y, o.x));
    let (s, c) = sin_cos_small((PI / 4.0) * (t / r));
    let (a, b) = (r * c, r * s);
    Vec2::new(blend(a, b), blend(b, a))
}
