//! Which of a frame's EXR channels are denoised, and how, for `render --denoise` and
//! `stitch --denoise`: one function over the frame's channels by name, so that a render
//! denoised as it is written and region renders stitched, then denoised, are the same frame.
//!
//! - `R G B`, the beauty, is denoised with the prefiltered albedo and normal
//!   ([`crate::image::denoise`]); the noisy beauty moves to `noisy.R noisy.G noisy.B`, as
//!   Cycles keeps its "Noisy Image" beside the denoised one.
//! - `delta` is derived, not denoised: denoised beauty − plate. The plate (a map look-up per
//!   camera ray) carries no Monte Carlo noise, so `plate + delta = beauty` holds for the
//!   denoised beauty as it did for the noisy one.
//! - `shadow.Y` and each light pass are denoised with the same guides (the shadow ratio as a
//!   grey image). Light passes are denoised one by one, as Cycles does, so they add up to the
//!   denoised beauty only approximately, and their values below 0 (the control variate's dips)
//!   are taken as 0.
//! - `A`, `Z`, `N`, `albedo`, `plate`, `spp.Y` and the ID mattes are written as rendered.

use std::collections::BTreeMap;

use crate::image::denoise::{DenoiseError, Denoiser};

/// A frame's channels by name, each row-major over the frame (or region).
pub type Channels = BTreeMap<String, Vec<f32>>;

/// The channels the noisy beauty is kept in.
pub const NOISY: [&str; 3] = ["noisy.R", "noisy.G", "noisy.B"];

/// Denoise `channels` (a `width × height` frame) in place, as the module's documentation says,
/// and return what was done, for the EXR's comments.
pub fn denoise(channels: &mut Channels, width: usize, height: usize, d: &Denoiser) -> Result<String, DenoiseError> {
    let n = width * height;
    if channels.contains_key(NOISY[0]) {
        return Err(DenoiseError::Input("it is denoised already (it has noisy.R, the beauty before denoising)".into()));
    }
    if let Some((name, v)) = channels.iter().find(|(_, v)| v.len() != n) {
        return Err(DenoiseError::Input(format!(
            "channel {name} holds {} values for {width}x{height} pixels",
            v.len()
        )));
    }
    let Some(beauty) = interleave(channels, ["R", "G", "B"]) else {
        return Err(DenoiseError::Input("it has no beauty (R, G and B channels) to denoise".into()));
    };
    let guides =
        match (interleave(channels, ["albedo.R", "albedo.G", "albedo.B"]), interleave(channels, ["N.X", "N.Y", "N.Z"]))
        {
            (Some(albedo), Some(normal)) => Some(d.guides(width, height, albedo, normal)?),
            _ => None,
        };
    let g = guides.as_ref();
    let mut done = vec!["beauty"];
    let clean = d.color("the beauty", width, height, &beauty, g)?;
    for (c, (name, noisy)) in ["R", "G", "B"].into_iter().zip(NOISY).enumerate() {
        let before = channels.insert(name.to_string(), plane(&clean, c)).unwrap_or_default();
        channels.insert(noisy.to_string(), before);
    }
    let delta = ["delta.R", "delta.G", "delta.B"];
    let plate = ["plate.R", "plate.G", "plate.B"];
    if delta.iter().chain(&plate).all(|k| channels.contains_key(*k)) {
        for (c, (dk, pk)) in delta.iter().zip(plate).enumerate() {
            let v: Vec<f32> = channels[pk].iter().enumerate().map(|(i, &p)| clean[3 * i + c] - p).collect();
            channels.insert(dk.to_string(), v);
        }
        done.push("delta (denoised beauty - plate)");
    }
    if let Some(s) = channels.get("shadow.Y") {
        let grey: Vec<f32> = s.iter().flat_map(|&v| [v; 3]).collect();
        let out = d.color("shadow.Y", width, height, &grey, g)?;
        let mean = (0..n).map(|i| (out[3 * i] + out[3 * i + 1] + out[3 * i + 2]) / 3.0).collect();
        channels.insert("shadow.Y".into(), mean);
        done.push("shadow.Y");
    }
    let mut lights = 0;
    for name in crate::image::light_passes::NAMES {
        let keys = ["R", "G", "B"].map(|c| format!("{name}.{c}"));
        let Some(v) = interleave(channels, keys.each_ref().map(String::as_str)) else { continue };
        let out = d.color(&format!("the {name} pass"), width, height, &v, g)?;
        for (c, k) in keys.into_iter().enumerate() {
            channels.insert(k, plane(&out, c));
        }
        lights += 1;
    }
    if lights > 0 {
        done.push("the light passes");
    }
    let aux = if g.is_some() { "prefiltered albedo and normal" } else { "no albedo or normal" };
    Ok(format!(
        "denoised with Open Image Denoise {} (RT filter, HDR, {aux}): {}; noisy.R/G/B hold the beauty before",
        d.version(),
        done.join(", ")
    ))
}

/// The three channels `names` as one RGB image (three values a pixel), if all are there.
fn interleave(channels: &Channels, names: [&str; 3]) -> Option<Vec<f32>> {
    let [r, g, b] = names.map(|k| channels.get(k));
    let (r, g, b) = (r?, g?, b?);
    Some(r.iter().zip(g).zip(b).flat_map(|((&r, &g), &b)| [r, g, b]).collect())
}

/// Channel `c` of an RGB image.
fn plane(rgb: &[f32], c: usize) -> Vec<f32> {
    rgb.chunks_exact(3).map(|p| p[c]).collect()
}
