//! Colour: the luminance of linear RGB, and the largest radiance the renderer accepts.

use glam::Vec3;

/// The largest emitted radiance a material may have (per component). Far above any physical
/// light (the sun's disc is about 2·10⁷ W/(sr·m²)), and low enough that the film's sums of
/// samples (and their squares, for adaptive sampling) stay finite in `f32`: an emitter of
/// 3·10³⁸, still a finite `f32`, put Inf pixels in the image.
pub const MAX_RADIANCE: f32 = 1e16;

/// Rec. 709 / sRGB-primaries luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}
