//! Joining region renders of one frame (`render --region`, each written as the data window of
//! the full frame) into one EXR, for frames split over machines.
//!
//! The renderer draws every pixel's samples from the pixel, its sample index and the seed alone,
//! so a region holds exactly the pixels the whole frame has there, and regions of one render agree
//! bit for bit where they overlap. Stitching checks that: the parts must be of one frame size with
//! the same channels and ID-matte metadata, and wherever two overlap their values must be equal;
//! the parts must cover the whole frame unless gaps are allowed (then the result is the rectangle
//! they span, and pixels in it that no part covers are 0).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::scene::ExrCompression;

/// What can be wrong with the parts.
#[derive(Debug, thiserror::Error)]
pub enum StitchError {
    #[error("cannot read '{}': {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error("{0}")]
    Mismatch(String),
    #[error(transparent)]
    Write(#[from] crate::output::atomic::WriteError),
}

/// One region render as read back.
#[derive(Clone, Debug)]
pub struct Part {
    pub path: PathBuf,
    /// The full frame's size (the display window).
    pub frame: (usize, usize),
    /// The region's first pixel and size (the data window).
    pub origin: (usize, usize),
    pub size: (usize, usize),
    /// Channels by name, row-major over the region.
    pub channels: BTreeMap<String, Vec<f32>>,
    pub comments: Option<String>,
    /// Text attributes other than the comments (the ID mattes' metadata).
    pub text: BTreeMap<String, String>,
    /// The part's name, if the file gives one (lightdepth's do not).
    pub part_name: Option<String>,
    /// The channels stored as 16-bit floats (`render --half`).
    pub half: BTreeSet<String>,
    /// How the file's pixels are compressed (`None` for a method lightdepth does not write).
    pub compression: Option<ExrCompression>,
}

/// Read a region render.
pub fn read_part(path: &Path) -> Result<Part, StitchError> {
    use exr::prelude::*;
    let err = |message: String| StitchError::Read { path: path.to_path_buf(), message };
    crate::core::exr_bounds::check(path, 2, crate::core::memory::available()).map_err(err)?;
    let img = read_all_flat_layers_from_file(path).map_err(|e| err(crate::output::compare::read_failure(path, e)))?;
    if img.layer_data.len() != 1 {
        return Err(err(format!("it has {} parts; a region render has one", img.layer_data.len())));
    }
    let display = img.attributes.display_window;
    let layer = &img.layer_data[0];
    let pos = layer.attributes.layer_position;
    let (dx, dy) = (pos.x() as i64 - display.position.x() as i64, pos.y() as i64 - display.position.y() as i64);
    let (w, h) = (layer.size.width(), layer.size.height());
    let (fw, fh) = (display.size.width(), display.size.height());
    if dx < 0 || dy < 0 || dx as usize + w > fw || dy as usize + h > fh {
        return Err(err(format!(
            "its data window ({dx}, {dy}) {w}x{h} does not lie inside its {fw}x{fh} display window"
        )));
    }
    let channels =
        layer.channel_data.list.iter().map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect())).collect();
    let half = layer
        .channel_data
        .list
        .iter()
        .filter(|c| matches!(c.sample_data, FlatSamples::F16(_)))
        .map(|c| c.name.to_string())
        .collect();
    let text = layer
        .attributes
        .other
        .iter()
        .filter_map(|(k, v)| match v {
            AttributeValue::Text(t) => Some((k.to_string(), t.to_string())),
            _ => None,
        })
        .collect();
    Ok(Part {
        path: path.to_path_buf(),
        frame: (fw, fh),
        origin: (dx as usize, dy as usize),
        size: (w, h),
        channels,
        comments: layer.attributes.comments.as_ref().map(|t| t.to_string()),
        text,
        part_name: layer.attributes.layer_name.as_ref().map(|t| t.to_string()),
        half,
        compression: compression_of(layer.encoding.compression),
    })
}

/// lightdepth's name for an exr crate compression method (the one [`crate::image::film`] writes it
/// with, whatever its parameters).
fn compression_of(c: exr::compression::Compression) -> Option<ExrCompression> {
    let d = std::mem::discriminant(&c);
    ExrCompression::ALL.iter().copied().find(|&e| std::mem::discriminant(&crate::output::exr::exr_method(e)) == d)
}

/// The parts joined: a region (the smallest rectangle holding them all) of the frame.
#[derive(Clone, Debug)]
pub struct Stitched {
    pub frame: (usize, usize),
    pub origin: (usize, usize),
    pub size: (usize, usize),
    pub channels: BTreeMap<String, Vec<f32>>,
    pub comments: String,
    pub text: BTreeMap<String, String>,
    /// The channels the parts store as 16-bit floats (written so again: no precision is lost).
    pub half: BTreeSet<String>,
    /// The parts' compression where they all share one (else `zip`).
    pub compression: ExrCompression,
    /// Pixels no part covered (0 in every channel; only with gaps allowed).
    pub gaps: usize,
}

/// Join `parts` (at least one). Without `allow_gaps` they must cover the whole frame. With it,
/// the result is the rectangle the parts span, and pixels inside it that no part covers are 0.
pub fn stitch(parts: &[Part], allow_gaps: bool) -> Result<Stitched, StitchError> {
    let mismatch = |m: String| Err(StitchError::Mismatch(m));
    let Some(first) = parts.first() else { return mismatch("nothing to stitch: name the region renders".into()) };
    let names: Vec<&String> = first.channels.keys().collect();
    for p in &parts[1..] {
        if p.frame != first.frame {
            return mismatch(format!(
                "'{}' is a region of a {}x{} frame and '{}' of a {}x{} frame: they are not regions of one frame",
                p.path.display(),
                p.frame.0,
                p.frame.1,
                first.path.display(),
                first.frame.0,
                first.frame.1
            ));
        }
        if p.channels.keys().collect::<Vec<_>>() != names {
            return mismatch(format!(
                "'{}' has the channels {} and '{}' has {}: they were not rendered with the same passes",
                p.path.display(),
                p.channels.keys().cloned().collect::<Vec<_>>().join(", "),
                first.path.display(),
                names.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
            ));
        }
        if p.half != first.half {
            return mismatch(format!(
                "'{}' and '{}' store their channels at different precisions (one was rendered with --half)",
                p.path.display(),
                first.path.display()
            ));
        }
        if p.text != first.text {
            return mismatch(format!(
                "'{}' and '{}' have different ID-matte metadata (their scenes' meshes or materials differ)",
                p.path.display(),
                first.path.display()
            ));
        }
    }
    let x0 = parts.iter().map(|p| p.origin.0).min().unwrap_or(0);
    let y0 = parts.iter().map(|p| p.origin.1).min().unwrap_or(0);
    let x1 = parts.iter().map(|p| p.origin.0 + p.size.0).max().unwrap_or(0);
    let y1 = parts.iter().map(|p| p.origin.1 + p.size.1).max().unwrap_or(0);
    let (w, h) = (x1 - x0, y1 - y0);
    let mut channels: BTreeMap<String, Vec<f32>> = names.iter().map(|n| ((*n).clone(), vec![0f32; w * h])).collect();
    // Which part wrote each pixel first, for the overlap check and the gaps.
    let mut owner: Vec<u32> = vec![u32::MAX; w * h];
    for (k, p) in parts.iter().enumerate() {
        for y in 0..p.size.1 {
            for x in 0..p.size.0 {
                let src = y * p.size.0 + x;
                let dst = (p.origin.1 + y - y0) * w + (p.origin.0 + x - x0);
                if owner[dst] == u32::MAX {
                    owner[dst] = k as u32;
                    for (name, out) in channels.iter_mut() {
                        out[dst] = p.channels[name][src];
                    }
                    continue;
                }
                for (name, out) in &channels {
                    let v = p.channels[name][src];
                    if v.to_bits() != out[dst].to_bits() && !(v.is_nan() && out[dst].is_nan()) {
                        let other = &parts[owner[dst] as usize];
                        // A lossy compression rounds each part in its own blocks.
                        let why = match [p.compression, other.compression].into_iter().flatten().find(|c| c.is_lossy()) {
                            Some(c) => format!(
                                "{c} compression is lossy and changes each part's values in its own blocks: render the regions with a \
                                 lossless --compression (zip, piz, ...) and give the stitched frame the lossy one"
                            ),
                            None => "they are not regions of one render (the same scene, settings, seed and samples per pixel)".into(),
                        };
                        return mismatch(format!(
                            "'{}' and '{}' overlap at pixel ({}, {}) and differ there ({name}: {v} against {}): {why}",
                            p.path.display(),
                            other.path.display(),
                            p.origin.0 + x,
                            p.origin.1 + y,
                            out[dst]
                        ));
                    }
                }
            }
        }
    }
    // Without gaps allowed the parts must make the whole frame: a region left out (a farm task
    // that failed, a part not copied back) is an error, not a smaller frame.
    if !allow_gaps && (x0, y0, w, h) != (0, 0, first.frame.0, first.frame.1) {
        return mismatch(format!(
            "the regions cover only {w}x{h} pixels at ({x0}, {y0}) of the {}x{} frame: render the missing regions, or \
             stitch with --allow-gaps to write just the rectangle the parts span",
            first.frame.0, first.frame.1,
        ));
    }
    let gaps = owner.iter().filter(|&&o| o == u32::MAX).count();
    if gaps > 0 && !allow_gaps {
        let i = owner.iter().position(|&o| o == u32::MAX).unwrap_or(0);
        return mismatch(format!(
            "the regions leave {gaps} pixels of the {w}x{h} rectangle they span uncovered, the first at ({}, {}): render the \
             missing region, or stitch with --allow-gaps to write them as 0",
            x0 + i % w,
            y0 + i / w
        ));
    }
    let comments = match &first.comments {
        Some(c) => format!("{c}; stitched from {} regions", parts.len()),
        None => format!("stitched from {} regions", parts.len()),
    };
    Ok(Stitched {
        frame: first.frame,
        origin: (x0, y0),
        size: (w, h),
        channels,
        comments,
        text: first.text.clone(),
        half: first.half.clone(),
        compression: match first.compression {
            Some(c) if parts.iter().all(|p| p.compression == Some(c)) => c,
            _ => ExrCompression::Zip,
        },
        gaps,
    })
}

/// Write `s` as one EXR (its rectangle as the data window of the frame) with `compression`, and
/// a PNG preview of its `R G B` (or `Y`) beside it, at `exposure` stops. A compression that
/// changes 32-bit values is refused for a frame with ID mattes.
pub fn write(s: &Stitched, path: &Path, exposure: f32, compression: ExrCompression) -> Result<(), StitchError> {
    use exr::prelude::*;
    if let Some(m) = compression.refused_with_ids().filter(|_| s.text.keys().any(|k| k.starts_with("cryptomatte/"))) {
        return Err(StitchError::Mismatch(m));
    }
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = s
        .channels
        .iter()
        .map(|(n, v)| {
            let samples = if s.half.contains(n) {
                FlatSamples::F16(v.iter().map(|&x| half::f16::from_f32(x)).collect())
            } else {
                FlatSamples::F32(v.clone())
            };
            AnyChannel::new(n.as_str(), samples)
        })
        .collect();
    let window = crate::output::exr::ExrWindow { frame: s.frame, origin: s.origin, size: s.size };
    let text: Vec<(String, String)> = s.text.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let get = |n: &str| s.channels.get(n);
    let n = s.size.0 * s.size.1;
    let rgb: Vec<Vec3> = match (get("R"), get("G"), get("B"), get("Y")) {
        (Some(r), Some(g), Some(b), _) => (0..n).map(|i| Vec3::new(r[i], g[i], b[i])).collect(),
        (_, _, _, Some(y)) => y.iter().map(|&v| Vec3::splat(v)).collect(),
        _ => vec![Vec3::ZERO; n],
    };
    // The EXR and its preview are renamed into place together.
    crate::output::atomic::write_together(|| {
        crate::output::exr::write_exr_channels(path, &window, list, Some(&s.comments), &text, compression)?;
        crate::output::png::write_png_rgb(&path.with_extension("png"), s.size.0 as u32, s.size.1 as u32, &rgb, exposure)
    })?;
    Ok(())
}
