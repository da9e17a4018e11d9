//! OpenEXR output: the film as one multi-channel file (beauty, Z, N, albedo, shadow, delta,
//! plate, spp, light passes, ID mattes), any part of it as channels of a data window, and a
//! light-depth map (RGB + depth in A).

use std::path::Path;

use glam::Vec3;

use crate::image::film::{Film, PixelMean};
use crate::output::atomic::{WriteError, write_atomically};

/// The channels of the beauty EXR, in compositor naming (`layer.channel`).
pub const EXR_CHANNELS: [&str; 19] = [
    "R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "albedo.R", "albedo.G", "albedo.B", "shadow.Y", "delta.R", "delta.G",
    "delta.B", "plate.R", "plate.G", "plate.B", "unseen.Y",
];

/// Write the film as one multi-channel OpenEXR: beauty RGBA (A = synthetic coverage), Z
/// (nearest first-hit distance), N (world normal), albedo, shadow (support shadow ratio),
/// delta (beauty − plate, to add over the original plate), plate and unseen (the share of each
/// pixel that shows a surface the capture point never saw). A region is written as the
/// data window of the full display window.
///
/// What [`write_exr`] writes besides the film.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExrOptions<'a> {
    pub passes: crate::scene::Passes,
    /// The header's standard `comments` attribute: how the frame was made.
    pub comments: Option<&'a str>,
    /// With the names the meshes' IDs stand for (and ID counts in the film), the Cryptomatte
    /// layers are added, with their metadata ([`crate::image::cryptomatte`]).
    pub ids: Option<&'a crate::image::cryptomatte::Names>,
    /// Store the image passes as 16-bit floats (half the size); depth, sample counts and ID
    /// mattes stay 32-bit. Values beyond half's range (±65504) are written as ±65504, not as
    /// infinities.
    pub half: bool,
    /// How the pixels are compressed. One that changes 32-bit values is refused with ID mattes,
    /// whose IDs are bit patterns.
    pub compression: crate::scene::ExrCompression,
    /// A denoised frame ([`crate::output::denoise`]): its channels replace the film's of the same
    /// name, and its noisy beauty (`noisy.R/G/B`) is added.
    pub denoised: Option<&'a crate::output::denoise::Channels>,
}

/// The largest finite 16-bit float.
pub const HALF_MAX: f32 = 65504.0;

/// `v` as a 16-bit float, clamped to the finite range.
fn to_half(v: f32) -> half::f16 {
    half::f16::from_f32(if v.is_nan() { 0.0 } else { v.clamp(-HALF_MAX, HALF_MAX) })
}

/// Write the film as described in [`ExrOptions`].
pub fn write_exr(film: &Film, path: &Path, o: &ExrOptions<'_>) -> Result<(), WriteError> {
    use exr::prelude::*;
    let (passes, comments, ids) = (o.passes, o.comments, o.ids);
    if let Some(message) = o.compression.refused_with_ids().filter(|_| ids.is_some() && film.has_ids()) {
        return Err(WriteError::Write { path: path.to_path_buf(), message });
    }
    let keep = match passes {
        crate::scene::Passes::All => EXR_CHANNELS.len(),
        crate::scene::Passes::Beauty => 4,
    };
    // A denoised frame's channels replace the film's of the same name, and add the noisy beauty.
    let mut channels = image_channels(film, keep);
    if let Some(d) = o.denoised {
        for (name, v) in channels.iter_mut() {
            if let Some(dv) = d.get(name) {
                v.clone_from(dv);
            }
        }
        for name in crate::output::denoise::NOISY {
            if let Some(v) = d.get(name) {
                channels.push((name.to_string(), v.clone()));
            }
        }
    }
    let mut list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
        .into_iter()
        .map(|(name, values)| {
            // Depth in metres can pass half's range and needs its precision (a compositor's
            // depth of field or fog): it stays 32-bit.
            let half = o.half && name != "Z";
            AnyChannel::new(name.as_str(), image_samples(values.into_iter(), half))
        })
        .collect();
    if film.adaptive && passes == crate::scene::Passes::All {
        // Where adaptive sampling spent its samples.
        list.push(AnyChannel::new("spp.Y", FlatSamples::F32(film.pixels.iter().map(|p| p.samples as f32).collect())));
    }
    let mut crypto_attrs = Vec::new();
    if let Some(names) = ids.filter(|_| film.has_ids()) {
        let samples: Vec<u32> = film.pixels.iter().map(|p| p.samples).collect();
        for layer in crate::image::cryptomatte::layers(&film.ids, &samples, names) {
            list.extend(layer.channels.into_iter().map(|(n, v)| AnyChannel::new(n.as_str(), FlatSamples::F32(v))));
            crypto_attrs.extend(layer.attributes);
        }
    }
    let r = film.region;
    let window = ExrWindow {
        frame: (film.width as usize, film.height as usize),
        origin: (r.x0 as usize, r.y0 as usize),
        size: (r.width() as usize, r.height() as usize),
    };
    write_exr_channels(path, &window, list, comments, &crypto_attrs, o.compression)
}

/// The film's image passes as the EXR holds them, 32-bit, by name: the first `keep` of
/// [`EXR_CHANNELS`] (4: the beauty only), then the light passes if the film has them.
pub fn image_channels(film: &Film, keep: usize) -> Vec<(String, Vec<f32>)> {
    let means = film.means();
    // Each channel's value of a pixel, in the order of `EXR_CHANNELS`; only the kept ones are
    // gathered.
    let values: [fn(&PixelMean) -> f32; 19] = [
        |p| p.radiance.x,
        |p| p.radiance.y,
        |p| p.radiance.z,
        |p| p.alpha,
        |p| p.depth,
        |p| p.normal.x,
        |p| p.normal.y,
        |p| p.normal.z,
        |p| p.albedo.x,
        |p| p.albedo.y,
        |p| p.albedo.z,
        |p| p.shadow,
        |p| p.radiance.x - p.plate.x,
        |p| p.radiance.y - p.plate.y,
        |p| p.radiance.z - p.plate.z,
        |p| p.plate.x,
        |p| p.plate.y,
        |p| p.plate.z,
        |p| p.unseen,
    ];
    let mut list: Vec<(String, Vec<f32>)> = EXR_CHANNELS
        .iter()
        .zip(values)
        .take(keep)
        .map(|(name, value)| (name.to_string(), means.iter().map(value).collect()))
        .collect();
    if film.has_lights() {
        let means: Vec<crate::image::light_passes::LightSums> =
            film.lights.iter().zip(&film.pixels).map(|(l, p)| l.mean(p.samples)).collect();
        for (k, name) in crate::image::light_passes::NAMES.iter().enumerate() {
            for (c, channel) in ["R", "G", "B"].iter().enumerate() {
                list.push((format!("{name}.{channel}"), means.iter().map(|m| m.0[k][c]).collect()));
            }
        }
    }
    list
}

/// An image pass's values, as 16-bit floats (clamped to their range) if `half`.
fn image_samples(values: impl Iterator<Item = f32>, half: bool) -> exr::prelude::FlatSamples {
    use exr::prelude::FlatSamples;
    if half { FlatSamples::F16(values.map(to_half).collect()) } else { FlatSamples::F32(values.collect()) }
}

/// The exr crate's compression method for `c`.
pub(crate) fn exr_method(c: crate::scene::ExrCompression) -> exr::compression::Compression {
    use crate::scene::ExrCompression as C;
    use exr::compression::Compression;
    match c {
        C::None => Compression::Uncompressed,
        C::Rle => Compression::RLE,
        C::Zips => Compression::ZIP1,
        C::Zip => Compression::ZIP16,
        C::Piz => Compression::PIZ,
        C::Pxr24 => Compression::PXR24,
        C::B44 => Compression::B44,
        C::B44a => Compression::B44A,
        C::Dwaa => Compression::DWAA(None),
        C::Dwab => Compression::DWAB(None),
    }
}

/// The exr crate's encoding for `c`: scanlines in increasing order (`zip` is the crate's
/// `SMALL_LOSSLESS`, what lightdepth always wrote before the choice was offered).
fn encoding(c: crate::scene::ExrCompression) -> exr::prelude::Encoding {
    use exr::prelude::*;
    Encoding { compression: exr_method(c), blocks: Blocks::ScanLines, line_order: LineOrder::Increasing }
}

/// Where a region's pixels lie in its frame.
pub struct ExrWindow {
    /// The frame's size (the display window).
    pub frame: (usize, usize),
    /// The region's first pixel and size (the data window).
    pub origin: (usize, usize),
    pub size: (usize, usize),
}

/// The `comments` of the EXR at `path` (how lightdepth made it), read from its header alone;
/// `None` if it has none or is not a readable EXR.
pub fn read_comments(path: &Path) -> Option<String> {
    let meta = exr::meta::MetaData::read_from_file(path, false).ok()?;
    meta.headers.first()?.own_attributes.comments.as_ref().map(|t| t.to_string())
}

/// Write `channels` (row-major over the window's region) as lightdepth's one-part EXR, with
/// `comments` and the text attributes `text`, through a temporary name.
pub fn write_exr_channels(
    path: &Path,
    window: &ExrWindow,
    channels: exr::prelude::SmallVec<[exr::prelude::AnyChannel<exr::prelude::FlatSamples>; 4]>,
    comments: Option<&str>,
    text: &[(String, String)],
    compression: crate::scene::ExrCompression,
) -> Result<(), WriteError> {
    use exr::prelude::*;
    // `Text` holds 8-bit characters: anything else becomes '?' rather than failing the write.
    let ascii =
        |t: &str| Text::from(t.chars().map(|ch| if ch.is_ascii() { ch } else { '?' }).collect::<String>().as_str());
    // No layer (part) name: Blender puts a part's name before its channels' names, and then finds
    // no Cryptomatte layer under the metadata's name.
    let mut attrs = LayerAttributes {
        layer_position: Vec2(window.origin.0 as i32, window.origin.1 as i32),
        software_name: Some(Text::from(concat!("lightdepth ", env!("CARGO_PKG_VERSION")))),
        comments: comments.map(ascii),
        ..LayerAttributes::default()
    };
    for (k, v) in text {
        attrs.other.insert(ascii(k), AttributeValue::Text(ascii(v)));
    }
    let layer = Layer::new(window.size, attrs, encoding(compression), AnyChannels::sort(channels));
    let mut image = Image::from_layer(layer);
    image.attributes.display_window = IntegerBounds::new(Vec2(0, 0), Vec2(window.frame.0, window.frame.1));
    write_atomically(path, |tmp| {
        image.write().to_file(tmp).map_err(|e| e.to_string())?;
        sort_header_attributes(tmp).map_err(|e| format!("cannot order its header: {e}"))
    })
}

/// Put the attributes of the one-part EXR at `path` in name order, in place. The exr crate
/// writes the attributes it does not know (the ID mattes' metadata) in a `HashMap`'s order,
/// which changes from run to run; OpenEXR allows any order, and the header keeps its length,
/// so the offsets after it stay right. The same render then gives the same file, byte for byte.
fn sort_header_attributes(path: &Path) -> std::io::Result<()> {
    use std::io::{Read, Seek, SeekFrom, Write};
    let bad = |m: &str| std::io::Error::new(std::io::ErrorKind::InvalidData, m.to_string());
    let mut file = std::fs::OpenOptions::new().read(true).write(true).open(path)?;
    let mut r = std::io::BufReader::new(&mut file);
    let mut start = [0u8; 8];
    r.read_exact(&mut start)?;
    // A single-part scanline file: the version field's flag bits (tiled, long names, deep,
    // multi-part) are all clear.
    if start[5] != 0 || start[6] != 0 || start[7] != 0 {
        return Err(bad("not a single-part scanline file"));
    }
    let read_name = |r: &mut std::io::BufReader<&mut std::fs::File>| -> std::io::Result<Vec<u8>> {
        let mut s = Vec::new();
        let mut b = [0u8; 1];
        loop {
            r.read_exact(&mut b)?;
            if b[0] == 0 {
                return Ok(s);
            }
            s.push(b[0]);
            if s.len() > 255 {
                return Err(bad("attribute name too long"));
            }
        }
    };
    let mut attributes: Vec<(Vec<u8>, Vec<u8>)> = Vec::new();
    loop {
        let name = read_name(&mut r)?;
        if name.is_empty() {
            break;
        }
        let kind = read_name(&mut r)?;
        let mut size = [0u8; 4];
        r.read_exact(&mut size)?;
        let n = u32::from_le_bytes(size) as usize;
        let mut value = vec![0u8; n];
        r.read_exact(&mut value)?;
        let mut bytes = Vec::with_capacity(name.len() + kind.len() + 6 + n);
        bytes.extend_from_slice(&name);
        bytes.push(0);
        bytes.extend_from_slice(&kind);
        bytes.push(0);
        bytes.extend_from_slice(&size);
        bytes.extend_from_slice(&value);
        attributes.push((name, bytes));
    }
    drop(r);
    attributes.sort_by(|a, b| a.0.cmp(&b.0));
    let header: Vec<u8> = attributes.into_iter().flat_map(|(_, b)| b).collect();
    file.seek(SeekFrom::Start(8))?;
    file.write_all(&header)
}

/// Write a light-depth map as one-part RGBA float EXR with radial depth in A (the convention of
/// the method's Blender add-on). Pixels with no depth are written as 0 (infinitely far).
pub fn write_map_exr(
    path: &Path,
    width: usize,
    height: usize,
    radiance: &[Vec3],
    depth: &[f32],
) -> Result<(), WriteError> {
    use exr::prelude::*;
    let channels = SpecificChannels::rgba(|p: Vec2<usize>| {
        let i = p.y() * width + p.x();
        let c = radiance[i];
        let z = depth[i];
        (c.x, c.y, c.z, if z.is_finite() { z } else { 0.0 })
    });
    // Blocks in increasing order: with the crate's default (unspecified) order, tiles compressed
    // in parallel are stored in the order they finish, so two captures of the same pixels could
    // differ byte for byte on a busy machine.
    let encoding = Encoding { line_order: LineOrder::Increasing, ..Encoding::FAST_LOSSLESS };
    let image = Image::from_encoded_channels((width, height), encoding, channels);
    write_atomically(path, |tmp| image.write().to_file(tmp).map_err(|e| e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::film::{Region, SampleValue};
    use crate::output::png::write_png;
    use glam::Vec3;

    #[test]
    fn half_floats_stay_finite() {
        let dir = std::env::temp_dir().join(format!("ld-film-half-{}", std::process::id()));
        let mut film = Film::new(2, 1, Region::full(2, 1));
        let mut s = SampleValue::BLACK;
        s.radiance = Vec3::new(1e6, 1e-9, 0.0);
        // delta.B = 0 - 1e6.
        s.plate = Vec3::new(0.0, 0.0, 1e6);
        s.depth = 1e6;
        film.pixels[0].add(&s);
        let path = dir.join("h.exr");
        write_exr(&film, &path, &ExrOptions { half: true, ..Default::default() }).unwrap();
        let img = exr::prelude::read_all_flat_layers_from_file(&path).unwrap();
        let ch = |n: &str| {
            img.layer_data[0]
                .channel_data
                .list
                .iter()
                .find(|c| c.name.to_string() == n)
                .unwrap()
                .sample_data
                .values_as_f32()
                .collect::<Vec<_>>()
        };
        assert_eq!(ch("R")[0], HALF_MAX);
        assert_eq!(ch("delta.B")[0], -HALF_MAX);
        assert!(ch("G")[0].is_finite() && ch("G")[0] >= 0.0);
        assert_eq!(ch("Z")[0], 1e6);
        assert!(img.layer_data[0].channel_data.list.iter().all(|c| c.sample_data.values_as_f32().all(f32::is_finite)));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn exr_and_png_are_written_atomically_and_read_back() {
        let dir = std::env::temp_dir().join(format!("ld-film-{}", std::process::id()));
        let mut film = Film::new(4, 3, Region { x0: 1, y0: 1, x1: 3, y1: 3 });
        for (i, p) in film.pixels.iter_mut().enumerate() {
            let mut s = SampleValue::BLACK;
            s.radiance = Vec3::splat(i as f32);
            s.depth = 2.0;
            p.add(&s);
        }
        let exr_path = dir.join("a.exr");
        write_exr(&film, &exr_path, &ExrOptions { comments: Some("a note"), ..Default::default() }).unwrap();
        write_png(&film, &dir.join("a.png"), 0.0).unwrap();
        let img = exr::prelude::read_all_flat_layers_from_file(&exr_path).unwrap();
        let layer = &img.layer_data[0];
        assert_eq!(layer.size, exr::prelude::Vec2(2, 2));
        assert_eq!(layer.attributes.layer_position, exr::prelude::Vec2(1, 1));
        let names: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
        for n in EXR_CHANNELS {
            assert!(names.iter().any(|m| m == n), "missing {n} in {names:?}");
        }
        // Beauty only: R, G, B, A and nothing else.
        let beauty_path = dir.join("b.exr");
        write_exr(&film, &beauty_path, &ExrOptions { passes: crate::scene::Passes::Beauty, ..Default::default() })
            .unwrap();
        let img = exr::prelude::read_all_flat_layers_from_file(&beauty_path).unwrap();
        let mut names: Vec<String> = img.layer_data[0].channel_data.list.iter().map(|c| c.name.to_string()).collect();
        names.sort();
        assert_eq!(names, ["A", "B", "G", "R"]);
        // No temporary files are left behind.
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A light-depth map's blocks are stored in increasing order, so that the file is a function
    /// of its pixels alone and not of which compression thread finished first.
    #[test]
    fn map_files_store_their_blocks_in_order() {
        let dir = std::env::temp_dir().join(format!("ld-exr-map-{}", std::process::id()));
        let path = dir.join("map.exr");
        let (w, h) = (300, 200);
        let radiance: Vec<Vec3> = (0..w * h).map(|i| Vec3::splat((i % 97) as f32)).collect();
        let depth: Vec<f32> = (0..w * h).map(|i| 1.0 + (i % 13) as f32).collect();
        write_map_exr(&path, w, h, &radiance, &depth).unwrap();
        let meta = exr::meta::MetaData::read_from_file(&path, false).unwrap();
        assert_eq!(meta.headers[0].line_order, exr::meta::attribute::LineOrder::Increasing);
        let first = std::fs::read(&path).unwrap();
        for _ in 0..4 {
            write_map_exr(&path, w, h, &radiance, &depth).unwrap();
            assert!(std::fs::read(&path).unwrap() == first, "the same pixels gave another file");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
