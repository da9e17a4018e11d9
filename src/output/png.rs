//! The tonemapped 8-bit sRGB PNG preview.

use std::path::Path;

use glam::Vec3;

use crate::image::film::Film;
use crate::output::atomic::{WriteError, write_atomically};

/// sRGB transfer function of a linear value (clamped to [0, 1]).
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    let x = if x.is_finite() { x.clamp(0.0, 1.0) } else { 0.0 };
    if x <= 0.003_130_8 { 12.92 * x } else { 1.055 * x.powf(1.0 / 2.4) - 0.055 }
}

/// Write an 8-bit sRGB PNG preview of the beauty pass at `exposure` stops.
pub fn write_png(film: &Film, path: &Path, exposure: f32) -> Result<(), WriteError> {
    let r = film.region;
    let rgb: Vec<Vec3> = film.pixels.iter().map(|p| p.mean().radiance).collect();
    write_png_rgb(path, r.width(), r.height(), &rgb, exposure)
}

/// Write linear `rgb` (row-major, `width × height`) as an 8-bit sRGB PNG at `exposure` stops.
pub fn write_png_rgb(path: &Path, width: u32, height: u32, rgb: &[Vec3], exposure: f32) -> Result<(), WriteError> {
    let scale = 2f32.powf(exposure);
    let bytes: Vec<u8> = rgb
        .iter()
        .flat_map(|&c| {
            let c = c * scale;
            [c.x, c.y, c.z].map(|v| (srgb_encode(v) * 255.0 + 0.5) as u8)
        })
        .collect();
    write_atomically(path, |tmp| save_rgb8(tmp, &bytes, width, height))
}

/// Save 8-bit RGB `bytes` as a PNG at `path`: encoded in memory, then written and flushed in one
/// call, so that a full disk or any other write error is reported (the image crate's own file
/// writer flushes its buffer when it is dropped, where the error is lost, and would leave a
/// truncated PNG to be renamed into place).
pub(crate) fn save_rgb8(path: &Path, bytes: &[u8], width: u32, height: u32) -> Result<(), String> {
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        bytes,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| e.to_string())?;
    std::fs::write(path, &png).map_err(|e| e.to_string())
}

/// Write `outline` (the panorama or a camera's view with the modelled meshes' outlines,
/// [`crate::scene::model_view`]) as an 8-bit sRGB PNG: the photograph exposed so that its median
/// luminance is mid-grey (0.18) at `exposure` 0, the outlines of environment meshes in cyan, of
/// support meshes in yellow and of synthetic ones in magenta.
pub fn write_outline_png(
    path: &Path,
    outline: &crate::scene::model_view::Outline,
    exposure: f32,
) -> Result<(), WriteError> {
    use crate::core::visibility::PrimClass;
    let mut lum: Vec<f32> =
        outline.background.iter().map(|&c| crate::core::color::luminance(c)).filter(|l| *l > 0.0).collect();
    let median = if lum.is_empty() {
        1.0
    } else {
        let k = lum.len() / 2;
        *lum.select_nth_unstable_by(k, f32::total_cmp).1
    };
    let gain = 0.18 / median.max(1e-12) * 2f32.powf(exposure);
    let rgb: Vec<Vec3> = outline
        .background
        .iter()
        .zip(&outline.edge)
        .map(|(&c, e)| match e {
            Some(PrimClass::Environment) => Vec3::new(0.0, 1.0, 1.0),
            Some(PrimClass::Support) => Vec3::new(1.0, 0.85, 0.0),
            Some(PrimClass::Captured) => Vec3::new(0.3, 1.0, 0.3),
            Some(PrimClass::Synthetic) => Vec3::new(1.0, 0.0, 1.0),
            None => c * gain,
        })
        .collect();
    write_png_rgb(path, outline.width as u32, outline.height as u32, &rgb, 0.0)
}
