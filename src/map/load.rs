//! Reading light-depth maps from files.
//!
//! Accepted: OpenEXR (half, float or uint channels; single- or multi-part), Radiance `.hdr`
//! (radiance only, through the `image` crate) and PNG or JPEG panoramas (radiance only, sRGB
//! linearised, with a warning that their highlights are clipped). Channels are matched by the last component of
//! their full name (`<part or layer>.<channel>`), across every part of the file:
//!
//! * radiance: `R`, `G`, `B` of one layer, preferring the unnamed layer, then a layer whose name
//!   ends in `Combined` (Blender 5 multilayer: part `ViewLayer.Combined`), then the first;
//! * depth (auto): `<layer ending in Depth>.Z` (Blender: `ViewLayer.Depth.Z`), else an unnamed
//!   `Z`, else a channel called `depth` (other layers' `Z`, e.g. `Normal.Z`, are not depth); else the `A` of
//!   the radiance layer (the authors' Blender add-on stores depth in alpha) unless it is exactly
//!   1 everywhere (then it is coverage alpha and the map has no depth);
//! * a separate depth file: the channel named by `depth_channel`, else a `Z`/`depth` channel,
//!   else its only channel.

use std::path::{Path, PathBuf};

use exr::prelude::{AnyChannels, FlatSamples, Image, Layers, ReadChannels, ReadLayers, read};
use glam::Vec3;
use half::f16;
use rayon::prelude::*;

use super::{LightDepthMap, MapError, MapSpec, usable_radiance};

/// One EXR channel, borrowed.
#[derive(Clone, Copy)]
enum Chan<'a> {
    F16(&'a [f16]),
    F32(&'a [f32]),
    U32(&'a [u32]),
}

impl Chan<'_> {
    #[inline]
    fn get(&self, i: usize) -> f32 {
        match self {
            Chan::F16(v) => v[i].to_f32(),
            Chan::F32(v) => v[i],
            Chan::U32(v) => v[i] as f32,
        }
    }

    /// Convert `out.len()` samples starting at `start` to `f32` (vectorised for half).
    fn read_into(&self, start: usize, out: &mut [f32]) {
        use half::slice::HalfFloatSliceExt;
        let end = start + out.len();
        match self {
            Chan::F16(v) => v[start..end].convert_to_f32_slice(out),
            Chan::F32(v) => out.copy_from_slice(&v[start..end]),
            Chan::U32(v) => {
                for (o, &i) in out.iter_mut().zip(&v[start..end]) {
                    *o = i as f32;
                }
            }
        }
    }

    fn len(&self) -> usize {
        match self {
            Chan::F16(v) => v.len(),
            Chan::F32(v) => v.len(),
            Chan::U32(v) => v.len(),
        }
    }
}

struct NamedChan<'a> {
    full: String,
    prefix: String,
    last: String,
    width: usize,
    height: usize,
    data: Chan<'a>,
}

type ExrImage = Image<Layers<AnyChannels<FlatSamples>>>;

fn read_exr(path: &Path) -> Result<ExrImage, MapError> {
    // The samples as read, and the map's own f32 copy of them (plus the depth).
    crate::core::exr_bounds::check(path, 3, crate::core::memory::available())
        .map_err(|message| MapError::Read { path: path.to_path_buf(), message })?;
    read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(|e| MapError::Read {
            path: path.to_path_buf(),
            message: format!("not a readable OpenEXR file: {}", crate::core::plain::plain(&e.to_string())),
        })
}

fn channels_of<'a>(path: &Path, img: &'a ExrImage) -> Result<Vec<NamedChan<'a>>, MapError> {
    let mut out = Vec::new();
    for layer in img.layer_data.iter() {
        let lname = layer.attributes.layer_name.as_ref().map(|t| t.to_string()).unwrap_or_default();
        for ch in layer.channel_data.list.iter() {
            let cname = ch.name.to_string();
            let full = if lname.is_empty() || cname.starts_with(&format!("{lname}.")) {
                cname
            } else {
                format!("{lname}.{cname}")
            };
            if ch.sampling != exr::math::Vec2(1, 1) {
                return Err(MapError::Subsampled {
                    path: path.to_path_buf(),
                    channel: full,
                    sampling: (ch.sampling.0, ch.sampling.1),
                });
            }
            let (prefix, last) = match full.rsplit_once('.') {
                Some((p, l)) => (p.to_string(), l.to_string()),
                None => (String::new(), full.clone()),
            };
            let data = match &ch.sample_data {
                FlatSamples::F16(v) => Chan::F16(v),
                FlatSamples::F32(v) => Chan::F32(v),
                FlatSamples::U32(v) => Chan::U32(v),
            };
            out.push(NamedChan { full, prefix, last, width: layer.size.0, height: layer.size.1, data });
        }
    }
    Ok(out)
}

fn channel_list(chans: &[NamedChan<'_>]) -> String {
    if chans.is_empty() {
        return "(none)".into();
    }
    chans.iter().map(|c| c.full.as_str()).collect::<Vec<_>>().join(", ")
}

fn find_last<'a, 'b>(chans: &'b [NamedChan<'a>], prefix: &str, last: &str) -> Option<&'b NamedChan<'a>> {
    chans.iter().find(|c| c.prefix == prefix && c.last.eq_ignore_ascii_case(last))
}

/// The R, G, B channels of the preferred layer.
fn find_rgb<'a, 'b>(chans: &'b [NamedChan<'a>]) -> Option<[&'b NamedChan<'a>; 3]> {
    let mut best: Option<(u8, [&NamedChan<'a>; 3])> = None;
    for c in chans {
        if !c.last.eq_ignore_ascii_case("R") {
            continue;
        }
        let (Some(g), Some(b)) = (find_last(chans, &c.prefix, "G"), find_last(chans, &c.prefix, "B")) else {
            continue;
        };
        let rank = if c.prefix.is_empty() {
            0
        } else if c.prefix.to_ascii_lowercase().ends_with("combined") {
            1
        } else {
            2
        };
        if best.as_ref().is_none_or(|(r, _)| rank < *r) {
            best = Some((rank, [c, g, b]));
        }
    }
    best.map(|(_, v)| v)
}

/// A `Z`/`depth` channel, by preference: `<...>Depth.Z` (Blender's depth pass), then an unnamed
/// `Z`, then any channel called `depth`. Other layers' `Z` channels (Normal.Z, Position.Z,
/// Vector.Z, Mist.Z, …) are not depth and are never picked automatically.
fn find_z<'a, 'b>(chans: &'b [NamedChan<'a>]) -> Option<&'b NamedChan<'a>> {
    let mut best: Option<(u8, &NamedChan<'a>)> = None;
    for c in chans {
        let p = c.prefix.to_ascii_lowercase();
        let rank = if c.last.eq_ignore_ascii_case("Z") && p.ends_with("depth") {
            0
        } else if c.last.eq_ignore_ascii_case("Z") && p.is_empty() {
            1
        } else if c.last.eq_ignore_ascii_case("depth") {
            2
        } else {
            continue;
        };
        if best.as_ref().is_none_or(|(r, _)| rank < *r) {
            best = Some((rank, c));
        }
    }
    best.map(|(_, c)| c)
}

/// A channel named explicitly: exact full name, else last component, else full-name suffix.
fn find_named<'a, 'b>(chans: &'b [NamedChan<'a>], name: &str) -> Option<&'b NamedChan<'a>> {
    chans
        .iter()
        .find(|c| c.full == name)
        .or_else(|| chans.iter().find(|c| c.last.eq_ignore_ascii_case(name)))
        .or_else(|| chans.iter().find(|c| c.full.ends_with(&format!(".{name}"))))
}

fn resolve(written: &Path, base_dir: &Path) -> Result<PathBuf, MapError> {
    let resolved = if written.is_absolute() { written.to_path_buf() } else { base_dir.join(written) };
    if let Some(problem) = crate::core::file_check::not_a_file(&resolved) {
        return Err(MapError::NotFound { written: written.display().to_string(), resolved, problem });
    }
    Ok(resolved)
}

fn ext_of(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// A whole channel as `f32`, converted row by row in parallel.
fn to_vec(c: &NamedChan<'_>) -> Vec<f32> {
    let mut out = vec![0f32; c.data.len()];
    let w = c.width.max(1);
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| c.data.read_into(y * w, row));
    out
}

fn check_size(path: &Path, c: &NamedChan<'_>, w: usize, h: usize) -> Result<(), MapError> {
    if c.width != w || c.height != h || c.data.len() != w * h {
        return Err(MapError::SizeMismatch {
            source_name: path.display().to_string(),
            what: format!("channel '{}'", c.full),
            got_w: c.width,
            got_h: c.height,
            want_w: w,
            want_h: h,
        });
    }
    Ok(())
}

/// What `depth_channel` asks for.
enum DepthWanted<'s> {
    Auto,
    None,
    Alpha,
    Z,
    Named(&'s str),
}

fn depth_wanted(s: Option<&str>) -> DepthWanted<'_> {
    match s.map(str::trim) {
        None | Some("") | Some("auto") => DepthWanted::Auto,
        Some("none") => DepthWanted::None,
        Some("A") | Some("a") | Some("alpha") => DepthWanted::Alpha,
        Some("Z") | Some("z") | Some("depth") => DepthWanted::Z,
        Some(n) => DepthWanted::Named(n),
    }
}

struct Loaded {
    width: usize,
    height: usize,
    radiance: Vec<Vec3>,
    depth: Option<Vec<f32>>,
    /// What the user should be told about the file (an 8-bit panorama's clipped highlights).
    warning: Option<String>,
}

fn load_exr_radiance(
    path: &Path,
    wanted: &DepthWanted<'_>,
    depth_elsewhere: bool,
    intensity: f32,
) -> Result<Loaded, MapError> {
    let img = read_exr(path)?;
    let chans = channels_of(path, &img)?;
    let [r, g, b] = find_rgb(&chans)
        .ok_or_else(|| MapError::NoRadianceChannels { path: path.to_path_buf(), channels: channel_list(&chans) })?;
    let (w, h) = (r.width, r.height);
    check_size(path, g, w, h)?;
    check_size(path, b, w, h)?;
    let (radiance, negatives) = convert_radiance(path, [r.data, g.data, b.data], w, h, intensity)?;
    let warning = (negatives > 0).then(|| {
        format!(
            "{}: {negatives} radiance values below 0 (lossy compression or a colour conversion leaves them in \
             photographs) were read as 0",
            path.display()
        )
    });
    let alpha = find_last(&chans, &r.prefix, "A");
    let no_depth = |wanted: String, alpha_hint: &'static str| MapError::NoDepthChannel {
        path: path.to_path_buf(),
        wanted,
        alpha: alpha_hint,
        channels: channel_list(&chans),
    };
    let depth_chan = if depth_elsewhere {
        None
    } else {
        match wanted {
            DepthWanted::None => None,
            DepthWanted::Auto => match find_z(&chans) {
                Some(z) => Some(z),
                None => alpha.filter(|a| (0..a.data.len()).into_par_iter().any(|i| a.data.get(i) != 1.0)),
            },
            DepthWanted::Alpha => {
                Some(alpha.ok_or_else(|| no_depth(" (depth_channel = \"A\")".into(), ", or A for depth in alpha"))?)
            }
            DepthWanted::Z => Some(find_z(&chans).ok_or_else(|| no_depth(" (depth_channel = \"Z\")".into(), ""))?),
            DepthWanted::Named(n) => Some(find_named(&chans, n).ok_or_else(|| no_depth(format!(" named '{n}'"), ""))?),
        }
    };
    let depth = match depth_chan {
        Some(c) => {
            check_size(path, c, w, h)?;
            Some(to_vec(c))
        }
        None => None,
    };
    Ok(Loaded { width: w, height: h, radiance, depth, warning })
}

/// Interleave three channels into RGB, scaled by `intensity`, and check every value (finite,
/// not negative) in the same pass. Parallel over rows. Finite negative values, which lossy compression
/// (DWAA, DWAB, B44) and colour conversions leave in photographs (the hotel room's DWAB file has
/// some of −2·10⁻⁶), are read as 0 and counted: they are no light, and rejecting the file would
/// leave a user with no way to use it.
fn convert_radiance(
    path: &Path,
    chans: [Chan<'_>; 3],
    w: usize,
    h: usize,
    intensity: f32,
) -> Result<(Vec<Vec3>, usize), MapError> {
    let mut radiance = vec![Vec3::ZERO; w * h];
    let negatives = std::sync::atomic::AtomicUsize::new(0);
    let bad = radiance
        .par_chunks_mut(w.max(1))
        .enumerate()
        .map_init(
            || [vec![0f32; w], vec![0f32; w], vec![0f32; w]],
            |buf, (y, row)| {
                for (c, b) in chans.iter().zip(buf.iter_mut()) {
                    c.read_into(y * w, b);
                }
                let mut first = None;
                let mut below = 0;
                for (x, px) in row.iter_mut().enumerate() {
                    // (NaN is not below 0: it stays, and is reported.)
                    let mut zero_below = |v: f32| {
                        if v < 0.0 && v.is_finite() {
                            below += 1;
                            0.0
                        } else {
                            v
                        }
                    };
                    let raw = Vec3::new(zero_below(buf[0][x]), zero_below(buf[1][x]), zero_below(buf[2][x]));
                    let c = raw * intensity;
                    if first.is_none() && !c.to_array().into_iter().all(usable_radiance) {
                        // The value after `intensity` (what failed), and the file's.
                        let k = (0..3).find(|&k| !usable_radiance(c[k])).unwrap_or(0);
                        first = Some((y * w + x, k, c[k], raw[k]));
                    }
                    *px = c;
                }
                negatives.fetch_add(below, std::sync::atomic::Ordering::Relaxed);
                first
            },
        )
        .filter_map(|f| f)
        .min_by_key(|f| f.0);
    if let Some((i, k, value, raw)) = bad {
        return Err(bad_radiance(path, (i % w, i / w), k, value, raw, intensity));
    }
    Ok((radiance, negatives.into_inner()))
}

/// The error for the first unusable radiance value: the file's own, or, when the file's value
/// is fine and `intensity` took it out of range, one that says so (the file holds no Inf).
fn bad_radiance(path: &Path, (x, y): (usize, usize), k: usize, value: f32, raw: f32, intensity: f32) -> MapError {
    let channel = ['R', 'G', 'B'][k];
    if usable_radiance(raw) {
        return MapError::Invalid {
            source_name: path.display().to_string(),
            message: format!(
                "radiance at pixel ({x}, {y}) channel {channel} is {raw}, and {value} after [map] intensity = {intensity}: \
                 expected a value in [0, {:e}] (lower the intensity)",
                crate::core::color::MAX_RADIANCE
            ),
        };
    }
    MapError::BadRadiance { source_name: path.display().to_string(), x, y, channel, value }
}

fn load_hdr_radiance(path: &Path, intensity: f32) -> Result<Loaded, MapError> {
    let read_err = |e: String| MapError::Read { path: path.to_path_buf(), message: e };
    let img = image::ImageReader::open(path)
        .map_err(|e| read_err(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| read_err(e.to_string()))?
        .decode()
        .map_err(|e| read_err(format!("not a readable Radiance HDR file: {e}")))?
        .into_rgb32f();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let raw = img.into_raw();
    let radiance: Vec<Vec3> = raw.par_chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2]) * intensity).collect();
    // RGBE holds neither NaN nor negatives, but `intensity` can overflow it.
    if let Some(i) = radiance.par_iter().position_first(|c| !c.to_array().into_iter().all(usable_radiance)) {
        let k = (0..3).find(|&k| !usable_radiance(radiance[i][k])).unwrap_or(0);
        return Err(bad_radiance(path, (i % w.max(1), i / w.max(1)), k, radiance[i][k], raw[3 * i + k], intensity));
    }
    Ok(Loaded { width: w, height: h, radiance, depth: None, warning: None })
}

/// The sRGB transfer function's inverse (IEC 61966-2-1): encoded value in [0, 1] to linear.
#[inline]
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// Encoded values at or above this (254.5/255) are clipped highlights of an 8-bit panorama.
const CLIPPED: f32 = 254.5 / 255.0;

/// An 8- or 16-bit PNG or a JPEG panorama (what phones and consumer 360° cameras write), read as
/// sRGB-encoded colour and linearised, times `intensity`. Such a file clips every highlight at
/// 1: a window or a lamp tens of thousands of times brighter than the walls is stored as white,
/// so the map's lights are far too weak. The map says so ([`LightDepthMap::warning`]), with the
/// share of clipped pixels.
fn load_ldr_radiance(path: &Path, intensity: f32) -> Result<Loaded, MapError> {
    let read_err = |e: String| MapError::Read {
        path: path.to_path_buf(),
        message: format!(
            "not a readable PNG or JPEG image ({e}): expected an 8- or 16-bit PNG or a JPEG panorama, or an \
             OpenEXR (.exr) or Radiance HDR (.hdr) file"
        ),
    };
    let img = image::ImageReader::open(path)
        .map_err(|e| read_err(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| read_err(e.to_string()))?
        .decode()
        .map_err(|e| read_err(e.to_string()))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    // Encoded values in [0, 1], whatever the bit depth.
    let encoded = img.into_rgb32f().into_raw();
    let clipped = encoded.par_chunks_exact(3).filter(|c| c.iter().any(|&v| v >= CLIPPED)).count();
    let radiance: Vec<Vec3> = encoded
        .par_chunks_exact(3)
        .map(|c| Vec3::new(srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2])) * intensity)
        .collect();
    if let Some(i) = radiance.par_iter().position_first(|c| !c.to_array().into_iter().all(usable_radiance)) {
        let k = (0..3).find(|&k| !usable_radiance(radiance[i][k])).unwrap_or(0);
        let raw = srgb_to_linear(encoded[3 * i + k]);
        return Err(bad_radiance(path, (i % w.max(1), i / w.max(1)), k, radiance[i][k], raw, intensity));
    }
    let warning = format!(
        "{}: an 8-bit (LDR) panorama, read as sRGB: its highlights are clipped ({} of its {} pixels are white in a \
         channel), so its lamps and windows light the scene far too weakly and the CG objects' shadows come out \
         too soft and too light; raise [map] intensity to compensate, or capture an HDR (bracketed exposures \
         merged into an .exr or .hdr)",
        path.display(),
        clipped,
        w * h
    );
    Ok(Loaded { width: w, height: h, radiance, depth: None, warning: Some(warning) })
}

fn load_depth_file(path: &Path, wanted: &DepthWanted<'_>, w: usize, h: usize) -> Result<Vec<f32>, MapError> {
    let ext = ext_of(path);
    if ext != "exr" {
        return Err(MapError::UnsupportedFormat {
            path: path.to_path_buf(),
            ext,
            extra: " (a depth map must be a one-channel OpenEXR file)",
        });
    }
    let img = read_exr(path)?;
    let chans = channels_of(path, &img)?;
    let no_depth = |wanted: String| MapError::NoDepthChannel {
        path: path.to_path_buf(),
        wanted,
        alpha: ", or a file with a single channel",
        channels: channel_list(&chans),
    };
    let c = match wanted {
        DepthWanted::Named(n) => find_named(&chans, n).ok_or_else(|| no_depth(format!(" named '{n}'")))?,
        DepthWanted::Alpha => find_named(&chans, "A").ok_or_else(|| no_depth(" (depth_channel = \"A\")".into()))?,
        _ => match find_z(&chans) {
            Some(z) => z,
            None if chans.len() == 1 => &chans[0],
            None => return Err(no_depth(String::new())),
        },
    };
    check_size(path, c, w, h)?;
    Ok(to_vec(c))
}

pub(crate) fn load(spec: &MapSpec, base_dir: &Path) -> Result<LightDepthMap, MapError> {
    let rpath = resolve(&spec.radiance, base_dir)?;
    if !(spec.intensity.is_finite() && spec.intensity >= 0.0) {
        return Err(MapError::Invalid {
            source_name: rpath.display().to_string(),
            message: format!("intensity = {}: expected a finite number >= 0", spec.intensity),
        });
    }
    let wanted = depth_wanted(spec.depth_channel.as_deref());
    let dpath = match &spec.depth {
        Some(d) => Some(resolve(d, base_dir)?),
        None => None,
    };
    let mut loaded = match ext_of(&rpath).as_str() {
        "exr" => load_exr_radiance(&rpath, &wanted, dpath.is_some(), spec.intensity)?,
        "hdr" | "pic" | "rgbe" => load_hdr_radiance(&rpath, spec.intensity)?,
        "png" | "jpg" | "jpeg" => load_ldr_radiance(&rpath, spec.intensity)?,
        other => {
            return Err(MapError::UnsupportedFormat {
                path: rpath.clone(),
                ext: other.to_string(),
                extra: ", or a PNG or JPEG panorama (8- or 16-bit sRGB)",
            });
        }
    };
    let warning = loaded.warning.take();
    let depth = match (&dpath, &wanted) {
        // Depth from the meshes is the scene's to compute: the file's is not read.
        _ if spec.from_meshes => None,
        (_, DepthWanted::None) => None,
        (Some(d), _) => Some(load_depth_file(d, &wanted, loaded.width, loaded.height)?),
        (None, _) => loaded.depth,
    };
    let mut map = LightDepthMap::build(
        &rpath.display().to_string(),
        loaded.width,
        loaded.height,
        loaded.radiance,
        depth,
        spec.transform,
        spec.far,
        // EXR radiance was checked while converting; HDR (RGBE) cannot hold NaN or negatives
        // but intensity could overflow it, so it is checked again.
        ext_of(&rpath) == "exr",
    )?;
    if let Some(w) = warning {
        map.set_warning(w);
    }
    Ok(map)
}

pub(crate) fn write_exr(map: &LightDepthMap, path: &Path) -> Result<(), MapError> {
    use exr::prelude::{
        Blocks, Compression, Encoding, Layer, LayerAttributes, LineOrder, SpecificChannels, WritableImage,
    };
    let (w, h) = (map.width(), map.height());
    let rad = map.radiance();
    let depth = map.depth_light();
    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let err = |e: exr::error::Error| MapError::Read {
        path: path.to_path_buf(),
        message: format!("cannot write OpenEXR: {e}"),
    };
    if depth.is_empty() {
        let px = |p: exr::math::Vec2<usize>| {
            let c = rad[p.1 * w + p.0];
            (c.x, c.y, c.z)
        };
        let layer = Layer::new((w, h), LayerAttributes::default(), encoding, SpecificChannels::rgb(px));
        Image::from_layer(layer).write().to_file(path).map_err(err)
    } else {
        let px = |p: exr::math::Vec2<usize>| {
            let i = p.1 * w + p.0;
            let c = rad[i];
            (c.x, c.y, c.z, depth[i])
        };
        let layer = Layer::new((w, h), LayerAttributes::default(), encoding, SpecificChannels::rgba(px));
        Image::from_layer(layer).write().to_file(path).map_err(err)
    }
}
