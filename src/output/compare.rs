//! Image comparison: error metrics between a test EXR and a reference EXR, overall and inside a
//! mask, and a false-colour picture of where they differ.
//!
//! Metrics are over the RGB channels: RMSE, relative MSE (squared error over the reference
//! value squared plus 1e-2, the convention of pbrt's and Mitsuba's test suites, so that black
//! reference pixels do not dominate), mean absolute error and maximum absolute error. A mask is
//! either a channel of one of the two files (a pixel is in where the value is above a threshold)
//! or a pixel region.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::output::atomic::{WriteError, write_atomically};

/// A loaded image: RGB plus every other channel by name.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<Vec3>,
    pub channels: Vec<(String, Vec<f32>)>,
}

/// Errors of the compare tool.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("cannot read '{path}': {message}")]
    Read { path: PathBuf, message: String },
    #[error("'{path}' has no R, G, B (or Y) channels; it has: {channels}")]
    NoColour { path: PathBuf, channels: String },
    #[error("'{a}' is {aw}x{ah} but '{b}' is {bw}x{bh}: images must be the same size")]
    Size { a: PathBuf, b: PathBuf, aw: usize, ah: usize, bw: usize, bh: usize },
    #[error("mask channel '{name}' is in neither file; '{path}' has: {channels}")]
    NoMaskChannel { name: String, path: PathBuf, channels: String },
    #[error(
        "--region {},{},{},{} lies outside '{}', a {width}x{height} image: expected x0 < x1 <= {width} and y0 < y1 <= {height}",
        region[0], region[1], region[2], region[3], path.display()
    )]
    Region { region: [usize; 4], path: PathBuf, width: usize, height: usize },
    #[error("the mask selects no pixel")]
    EmptyMask,
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What went wrong reading `path` as OpenEXR: a file that is readable but does not start with
/// OpenEXR's magic number is named as such (the exr crate says "file identifier missing").
pub fn read_failure(path: &Path, e: exr::error::Error) -> String {
    let mut magic = [0u8; 4];
    let readable = std::fs::File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic)).is_ok();
    if readable && magic != [0x76, 0x2f, 0x31, 0x01] {
        "not an OpenEXR file: compare reads OpenEXR images (a render's .exr, not its PNG preview)".into()
    } else {
        crate::core::plain::plain(&e.to_string())
    }
}

impl Image {
    /// Load the first layer of an OpenEXR file. Colour is R, G, B (with or without a layer
    /// prefix such as `beauty.`), or Y for greyscale.
    pub fn load(path: &Path) -> Result<Image, CompareError> {
        crate::core::exr_bounds::check(path, 2, crate::core::memory::available())
            .map_err(|message| CompareError::Read { path: path.to_path_buf(), message })?;
        let img = exr::prelude::read_all_flat_layers_from_file(path)
            .map_err(|e| CompareError::Read { path: path.to_path_buf(), message: read_failure(path, e) })?;
        let layer = img
            .layer_data
            .into_iter()
            .next()
            .ok_or_else(|| CompareError::Read { path: path.to_path_buf(), message: "no layers".into() })?;
        let (width, height) = (layer.size.0, layer.size.1);
        let channels: Vec<(String, Vec<f32>)> = layer
            .channel_data
            .list
            .into_iter()
            .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
            .collect();
        let find = |n: &str| channels.iter().find(|(name, _)| name == n).map(|(_, v)| v);
        let rgb = match (find("R"), find("G"), find("B"), find("Y")) {
            (Some(r), Some(g), Some(b), _) => (0..width * height).map(|i| Vec3::new(r[i], g[i], b[i])).collect(),
            (_, _, _, Some(y)) => y.iter().map(|&v| Vec3::splat(v)).collect(),
            _ => {
                return Err(CompareError::NoColour {
                    path: path.to_path_buf(),
                    channels: channels.iter().map(|c| c.0.as_str()).collect::<Vec<_>>().join(", "),
                });
            }
        };
        Ok(Image { width, height, rgb, channels })
    }

    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.channels.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    fn channel_names(&self) -> String {
        self.channels.iter().map(|c| c.0.as_str()).collect::<Vec<_>>().join(", ")
    }
}

/// Error metrics over a set of pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Metrics {
    pub pixels: usize,
    pub rmse: f64,
    pub rel_mse: f64,
    pub mae: f64,
    pub max_error: f64,
    /// Mean of the test image's and of the reference's RGB, for context.
    pub mean_test: f64,
    pub mean_reference: f64,
}

/// Relative-MSE regularizer (added to the squared reference value).
pub const REL_EPS: f64 = 1e-2;

/// Which pixels to compare.
#[derive(Clone, Debug)]
pub enum Mask {
    All,
    /// Pixels where `channel` (of the test image, else the reference) exceeds `threshold`;
    /// `invert` selects the others.
    Channel {
        name: String,
        threshold: f32,
        invert: bool,
    },
    /// `[x0, y0, x1, y1)`.
    Region([usize; 4]),
}

/// Per-pixel selection for `mask`.
pub fn mask_pixels(
    test: &Image,
    reference: &Image,
    reference_path: &Path,
    mask: &Mask,
) -> Result<Vec<bool>, CompareError> {
    let n = test.width * test.height;
    let sel = match mask {
        Mask::All => vec![true; n],
        Mask::Channel { name, threshold, invert } => {
            let c =
                test.channel(name).or_else(|| reference.channel(name)).ok_or_else(|| CompareError::NoMaskChannel {
                    name: name.clone(),
                    path: reference_path.to_path_buf(),
                    channels: reference.channel_names(),
                })?;
            c.iter().map(|&v| (v > *threshold) != *invert).collect()
        }
        Mask::Region(r) => {
            let [x0, y0, x1, y1] = *r;
            if x1 > test.width || y1 > test.height || x0 >= x1 || y0 >= y1 {
                return Err(CompareError::Region {
                    region: *r,
                    path: reference_path.to_path_buf(),
                    width: test.width,
                    height: test.height,
                });
            }
            (0..n).map(|i| (x0..x1).contains(&(i % test.width)) && (y0..y1).contains(&(i / test.width))).collect()
        }
    };
    Ok(sel)
}

/// Metrics of `test` against `reference` over the selected pixels.
pub fn metrics(test: &[Vec3], reference: &[Vec3], select: &[bool]) -> Metrics {
    let mut m = Metrics::default();
    let (mut se, mut rel, mut ae, mut st, mut sr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((a, b), &s) in test.iter().zip(reference).zip(select) {
        if !s {
            continue;
        }
        m.pixels += 1;
        for k in 0..3 {
            let (x, y) = (a[k] as f64, b[k] as f64);
            let (x, y) = (if x.is_finite() { x } else { f64::MAX.sqrt() }, if y.is_finite() { y } else { 0.0 });
            let d = x - y;
            se += d * d;
            rel += d * d / (y * y + REL_EPS);
            ae += d.abs();
            m.max_error = m.max_error.max(d.abs());
            st += x;
            sr += y;
        }
    }
    if m.pixels > 0 {
        let n = (3 * m.pixels) as f64;
        m.rmse = (se / n).sqrt();
        m.rel_mse = rel / n;
        m.mae = ae / n;
        m.mean_test = st / n;
        m.mean_reference = sr / n;
    }
    m
}

/// Compare two files.
pub fn compare_files(test: &Path, reference: &Path, mask: &Mask) -> Result<(Metrics, Image, Image), CompareError> {
    let a = Image::load(test)?;
    let b = Image::load(reference)?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(CompareError::Size {
            a: test.to_path_buf(),
            b: reference.to_path_buf(),
            aw: a.width,
            ah: a.height,
            bw: b.width,
            bh: b.height,
        });
    }
    let sel = mask_pixels(&a, &b, reference, mask)?;
    let m = metrics(&a.rgb, &b.rgb, &sel);
    if m.pixels == 0 {
        return Err(CompareError::EmptyMask);
    }
    Ok((m, a, b))
}

/// A perceptually ordered colour ramp (black → blue → magenta → orange → yellow) for t in [0, 1].
fn ramp(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[0.0, 0.0, 0.0], [0.15, 0.1, 0.55], [0.7, 0.15, 0.55], [0.98, 0.5, 0.1], [1.0, 1.0, 0.6]];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 1.0 } * (STOPS.len() - 1) as f32;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let c = |k: usize| STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f;
    [0, 1, 2].map(|k| (c(k) * 255.0 + 0.5) as u8)
}

/// Write a false-colour PNG of the per-pixel relative error |a − b| / (|b| + 0.1), saturating at
/// `scale`; pixels outside the mask are drawn dark grey.
pub fn write_error_png(
    test: &Image,
    reference: &Image,
    select: &[bool],
    scale: f32,
    path: &Path,
) -> Result<(), CompareError> {
    let bytes: Vec<u8> = test
        .rgb
        .iter()
        .zip(&reference.rgb)
        .zip(select)
        .flat_map(|((a, b), &s)| {
            if !s {
                return [40, 40, 40];
            }
            let e = ((*a - *b).abs() / (b.abs() + Vec3::splat(0.1))).max_element();
            ramp(e / scale.max(1e-6))
        })
        .collect();
    let (w, h) = (test.width as u32, test.height as u32);
    write_atomically(path, |tmp| crate::output::png::save_rgb8(tmp, &bytes, w, h))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_known_differences() {
        let a = vec![Vec3::splat(1.0), Vec3::splat(2.0), Vec3::ZERO];
        let b = vec![Vec3::splat(1.0), Vec3::splat(1.0), Vec3::ZERO];
        let m = metrics(&a, &b, &[true, true, true]);
        assert_eq!(m.pixels, 3);
        assert!((m.rmse - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((m.mae - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(m.max_error, 1.0);
        assert!((m.rel_mse - (1.0 / 1.01) / 3.0).abs() < 1e-12);
        let only_equal = metrics(&a, &b, &[true, false, true]);
        assert_eq!(only_equal.rmse, 0.0);
        assert_eq!(only_equal.pixels, 2);
    }

    #[test]
    fn non_finite_test_pixels_count_as_huge_errors() {
        let m = metrics(&[Vec3::NAN], &[Vec3::ONE], &[true]);
        assert!(m.rmse > 1e100);
    }
}
