//! Image textures: loading a colour image as linear RGB texels and looking it up at a surface's
//! texture coordinates (bilinear, repeating).
//!
//! Texture coordinates follow OBJ and Blender: `(0, 0)` is the image's bottom-left corner and
//! `v` runs up (glTF's top-left origin is converted when a glTF mesh is loaded). 8- and 16-bit
//! images (PNG, JPEG) hold sRGB-encoded colour and are decoded to linear; float images (OpenEXR,
//! Radiance `.hdr`) are linear already, as Blender assumes by default.

use std::path::Path;

use glam::{Vec2, Vec3};

/// A linear-RGB image, row 0 at the top.
#[derive(Clone, PartialEq)]
pub struct Texture {
    width: usize,
    height: usize,
    texels: Texels,
}

/// Texel storage: 8-bit images keep their sRGB bytes (3 bytes a texel instead of 12, so a
/// 4096² colour map takes 50 MB, not 200 MB) and are decoded through a table at lookup; other
/// images are kept as linear floats.
#[derive(Clone, PartialEq)]
enum Texels {
    Srgb8(Vec<[u8; 3]>),
    Linear(Vec<Vec3>),
}

/// sRGB byte → linear value, for [`Texels::Srgb8`].
fn srgb8_table() -> &'static [f32; 256] {
    static TABLE: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)))
}

/// The sRGB transfer function's inverse (IEC 61966-2-1): encoded value in [0, 1] to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// A `width × height` image with `count` texels: not empty, and every texel there.
fn check_size(width: usize, height: usize, count: usize) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("the image is empty ({width}×{height})"));
    }
    if count != width * height {
        return Err(format!("expected {width}×{height} texels, got {count}"));
    }
    Ok(())
}

impl std::fmt::Debug for Texture {
    /// The size, not the texels (a scene's debug print would otherwise hold every texel).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Texture({}×{})", self.width, self.height)
    }
}

impl Texture {
    /// A texture from `width × height` linear texels, row 0 at the top. Every texel must be
    /// finite and non-negative.
    pub fn from_texels(width: usize, height: usize, texels: Vec<Vec3>) -> Result<Texture, String> {
        check_size(width, height, texels.len())?;
        if let Some(i) = texels.iter().position(|t| !(t.is_finite() && t.min_element() >= 0.0)) {
            return Err(format!("texel ({}, {}) is {}: expected finite values ≥ 0", i % width, i / width, texels[i]));
        }
        Ok(Texture { width, height, texels: Texels::Linear(texels) })
    }

    /// A texture from `width × height` sRGB-encoded 8-bit texels, row 0 at the top.
    pub fn from_srgb8(width: usize, height: usize, texels: Vec<[u8; 3]>) -> Result<Texture, String> {
        check_size(width, height, texels.len())?;
        Ok(Texture { width, height, texels: Texels::Srgb8(texels) })
    }

    /// Bytes the texels take.
    pub fn texel_bytes(&self) -> usize {
        match &self.texels {
            Texels::Srgb8(t) => t.len() * 3,
            Texels::Linear(t) => t.len() * std::mem::size_of::<Vec3>(),
        }
    }

    /// Load an image file: PNG or JPEG (sRGB, decoded to linear), OpenEXR or Radiance `.hdr`
    /// (linear). The error names what is wrong, not the path; callers add it.
    pub fn load(path: &Path) -> Result<Texture, String> {
        let name = path.to_string_lossy().to_ascii_lowercase();
        if name.ends_with(".exr") {
            return Self::load_exr(path);
        }
        let open = || {
            image::ImageReader::open(path)
                .map_err(|e| format!("cannot open: {e}"))?
                .with_guessed_format()
                .map_err(|e| format!("cannot read: {e}"))
        };
        check_claimed_size(path, open()?)?;
        let img = open()?.decode().map_err(|e| format!("cannot decode the image: {e}"))?;
        // 8-bit colour keeps its bytes; 16-bit is decoded to linear floats, float images taken as
        // they are.
        if img.color().bytes_per_pixel() / img.color().channel_count() == 1 {
            let rgb = img.to_rgb8();
            let (w, h) = (rgb.width() as usize, rgb.height() as usize);
            return Texture::from_srgb8(w, h, rgb.pixels().map(|p| p.0).collect());
        }
        let float = matches!(img.color(), image::ColorType::Rgb32F | image::ColorType::Rgba32F);
        let rgb = img.to_rgb32f();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        let decode = |c: f32| if float { c } else { srgb_to_linear(c) };
        let texels = rgb.pixels().map(|p| Vec3::new(decode(p.0[0]), decode(p.0[1]), decode(p.0[2]))).collect();
        Texture::from_texels(w, h, texels)
    }

    fn load_exr(path: &Path) -> Result<Texture, String> {
        use exr::prelude::read_first_rgba_layer_from_file;
        // The texels are f32 RGB, at most the file's samples again.
        crate::core::exr_bounds::check(path, 2, crate::core::memory::available())?;
        let rgba = read_first_rgba_layer_from_file(
            path,
            |res, _| (res.width(), vec![Vec3::ZERO; res.width() * res.height()]),
            |(w, texels): &mut (usize, Vec<Vec3>), p, (r, g, b, _a): (f32, f32, f32, f32)| {
                texels[p.y() * *w + p.x()] = Vec3::new(r, g, b);
            },
        );
        match rgba {
            Ok(img) => {
                let (w, texels) = img.layer_data.channel_data.pixels;
                let h = texels.len() / w.max(1);
                Texture::from_texels(w, h, texels)
            }
            // No R, G, B layer: a grey (Y) image, as EXR stores one, or a clear error that names
            // the channels the file has.
            Err(exr::error::Error::Invalid(_)) | Err(exr::error::Error::NotSupported(_)) => Self::load_grey_exr(path),
            Err(e) => Err(format!("cannot read OpenEXR: {}", crate::core::plain::plain(&e.to_string()))),
        }
    }

    /// An EXR texture without R, G and B: its first layer's `Y` channel as grey.
    fn load_grey_exr(path: &Path) -> Result<Texture, String> {
        use exr::prelude::*;
        let img = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(path)
            .map_err(|e| format!("cannot read OpenEXR: {}", crate::core::plain::plain(&e.to_string())))?;
        let layer = &img.layer_data;
        let channels = &layer.channel_data.list;
        let is_y = |c: &AnyChannel<FlatSamples>| {
            let name = c.name.to_string();
            name == "Y" || name.ends_with(".Y")
        };
        let Some(y) = channels.iter().find(|c| is_y(c)) else {
            let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
            return Err(format!(
                "cannot read OpenEXR: expected R, G and B channels, or Y for a grey image; the file has {}",
                if names.is_empty() { "none".to_string() } else { names.join(", ") }
            ));
        };
        let (w, h) = (layer.size.0, layer.size.1);
        let texels = (0..w * h).map(|i| Vec3::splat(y.sample_data.value_by_flat_index(i).to_f32())).collect();
        Texture::from_texels(w, h, texels)
    }

    /// Feed the texture's size and texels to `d`.
    pub fn digest(&self, d: &mut crate::core::checksum::Digest) {
        d.u32(self.width as u32);
        d.u32(self.height as u32);
        match &self.texels {
            Texels::Srgb8(t) => t.iter().for_each(|b| d.bytes(b)),
            Texels::Linear(t) => d.vec3s(t),
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The largest texel value over all channels (to check a reflectance stays ≤ 1).
    pub fn max_value(&self) -> f32 {
        match &self.texels {
            Texels::Srgb8(t) => srgb8_table()[t.iter().map(|c| c[0].max(c[1]).max(c[2])).max().unwrap_or(0) as usize],
            Texels::Linear(t) => t.iter().fold(0.0f32, |m, t| m.max(t.max_element())),
        }
    }

    /// The texel at column `x`, row `y` (row 0 at the top), wrapping around.
    #[inline]
    fn texel(&self, x: i64, y: i64) -> Vec3 {
        let x = x.rem_euclid(self.width as i64) as usize;
        let y = y.rem_euclid(self.height as i64) as usize;
        match &self.texels {
            Texels::Srgb8(t) => {
                let (table, c) = (srgb8_table(), t[y * self.width + x]);
                Vec3::new(table[c[0] as usize], table[c[1] as usize], table[c[2] as usize])
            }
            Texels::Linear(t) => t[y * self.width + x],
        }
    }

    /// Bilinear lookup at texture coordinates `uv`, repeating outside [0, 1]. Texel centres sit
    /// at `((x + 0.5) / w, 1 − (y + 0.5) / h)`. Non-finite coordinates read the corner texel.
    #[inline]
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
        // Only the fractional part matters (the texture repeats); taking it first keeps far-out
        // coordinates from losing the texel position to float rounding in the products below.
        let (u, v) = (uv.x - uv.x.floor(), uv.y - uv.y.floor());
        let x = u * self.width as f32 - 0.5;
        let y = (1.0 - v) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = self.texel(x0, y0) * (1.0 - fx) + self.texel(x0 + 1, y0) * fx;
        let bottom = self.texel(x0, y0 + 1) * (1.0 - fx) + self.texel(x0 + 1, y0 + 1) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// The most pixels a JPEG can hold per byte of its file: every 8×8 block of every component
/// costs at least one bit (its DC code), so a grey image holds at most 512 pixels a byte and a
/// colour one fewer; twice that is allowed.
const JPEG_PIXELS_PER_BYTE: u64 = 1024;

/// Refuse an image whose header claims more pixels than its file can hold (a damaged or hostile
/// JPEG of 900 bytes claiming 65285 × 1535 pixels took 3.4 s and 890 MB to decode, found by
/// fuzzing) or than the memory left can take, before decoding it.
fn check_claimed_size(
    path: &Path,
    reader: image::ImageReader<std::io::BufReader<std::fs::File>>,
) -> Result<(), String> {
    let format = reader.format();
    let (w, h) = reader.into_dimensions().map_err(|e| format!("cannot read the image's header: {e}"))?;
    let pixels = w as u64 * h as u64;
    let file = std::fs::metadata(path).map(|m| m.len()).unwrap_or(u64::MAX);
    if format == Some(image::ImageFormat::Jpeg) && pixels > JPEG_PIXELS_PER_BYTE.saturating_mul(file) {
        return Err(format!(
            "the JPEG header claims {w} × {h} pixels, more than its {file} bytes can hold: the file is damaged or cut short"
        ));
    }
    // The decoded image (up to 16 bytes a pixel) and the texels (up to 12).
    let need = pixels.saturating_mul(28);
    if let Some(free) = crate::core::memory::available()
        && need > free
    {
        return Err(format!(
            "{w} × {h} pixels need about {} to decode, more than the {} of memory left",
            crate::core::memory::size_text(need),
            crate::core::memory::size_text(free)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// JPEGs whose headers claim far more pixels than their bytes hold (the fuzzer's hangs in
    /// `fuzz/crashes/jpeg_texture/`) are refused from the header, without decoding.
    #[test]
    fn a_jpeg_claiming_more_pixels_than_it_holds_is_refused() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/crashes/jpeg_texture");
        let tmp = std::env::temp_dir().join(format!("ld-jpeg-claim-{}", std::process::id()));
        std::fs::create_dir_all(&tmp).unwrap();
        for f in std::fs::read_dir(dir).unwrap() {
            let f = f.unwrap().path();
            let p = tmp.join("t.jpg");
            std::fs::copy(&f, &p).unwrap();
            let e = Texture::load(&p).err().unwrap_or_default();
            assert!(e.contains("more than its") && e.contains("bytes can hold"), "{}: {e}", f.display());
        }
        let _ = std::fs::remove_dir_all(&tmp);
    }

    fn checker() -> Texture {
        // 2×2: red, green on top; blue, white below.
        Texture::from_texels(2, 2, vec![Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE]).unwrap()
    }

    #[test]
    fn texel_centres_read_their_texel_and_v_runs_up() {
        let t = checker();
        assert_eq!(t.sample(Vec2::new(0.25, 0.75)), Vec3::X, "top-left");
        assert_eq!(t.sample(Vec2::new(0.75, 0.75)), Vec3::Y, "top-right");
        assert_eq!(t.sample(Vec2::new(0.25, 0.25)), Vec3::Z, "bottom-left");
        assert_eq!(t.sample(Vec2::new(0.75, 0.25)), Vec3::ONE, "bottom-right");
        // Halfway between two texel centres: their mean.
        assert!((t.sample(Vec2::new(0.5, 0.75)) - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
    }

    #[test]
    fn coordinates_repeat_and_stay_finite() {
        let t = checker();
        for (a, b) in [(Vec2::new(0.25, 0.75), Vec2::new(3.25, -1.25)), (Vec2::new(0.1, 0.2), Vec2::new(-0.9, 5.2))] {
            assert!((t.sample(a) - t.sample(b)).length() < 1e-5, "{a} against {b}");
        }
        // The edge wraps: u = 0 is halfway between the last and the first column.
        assert!((t.sample(Vec2::new(0.0, 0.75)) - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
        for uv in [Vec2::NAN, Vec2::new(f32::INFINITY, 0.5), Vec2::splat(1e30), Vec2::splat(-1e9)] {
            let c = t.sample(uv);
            assert!(c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= 1.0, "{uv}: {c}");
        }
    }

    #[test]
    fn srgb_decoding_matches_the_standard() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        // 8-bit 188 is linear 0.5 to within a code value; the linear toe below 0.04045.
        assert!((srgb_to_linear(188.0 / 255.0) - 0.5029).abs() < 1e-3);
        assert!((srgb_to_linear(0.04) - 0.04 / 12.92).abs() < 1e-7);
    }

    #[test]
    fn bad_texels_and_files_are_reported() {
        let e = Texture::from_texels(2, 1, vec![Vec3::ONE, Vec3::new(0.2, f32::NAN, 0.0)]).unwrap_err();
        assert!(e.contains("texel (1, 0)") && e.contains("finite"), "{e}");
        assert!(Texture::from_texels(2, 2, vec![Vec3::ONE]).unwrap_err().contains("2×2"));
        assert!(Texture::from_texels(0, 3, vec![]).unwrap_err().contains("empty"));
        let dir = std::env::temp_dir().join(format!("lightdepth-texture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let garbage = dir.join("garbage.png");
        std::fs::write(&garbage, b"not a png").unwrap();
        assert!(Texture::load(&garbage).unwrap_err().contains("cannot"), "garbage");
        assert!(Texture::load(&dir.join("missing.png")).unwrap_err().contains("cannot open"));
        let bad_exr = dir.join("bad.exr");
        std::fs::write(&bad_exr, b"\x76\x2f\x31\x01 truncated").unwrap();
        assert!(Texture::load(&bad_exr).unwrap_err().contains("OpenEXR"));
        // An EXR with neither R, G, B nor Y names what it holds.
        let odd = dir.join("odd.exr");
        write_exr_channels(&odd, 2, 1, vec![("Z", vec![1.0, 2.0]), ("A", vec![1.0, 1.0])]);
        let e = Texture::load(&odd).unwrap_err();
        assert!(e.contains("R, G and B") && e.contains("A, Z"), "{e}");
    }

    fn write_exr_channels(path: &Path, w: usize, h: usize, chans: Vec<(&str, Vec<f32>)>) {
        use exr::prelude::*;
        let list: SmallVec<[AnyChannel<FlatSamples>; 4]> =
            chans.into_iter().map(|(n, v)| AnyChannel::new(n, FlatSamples::F32(v))).collect();
        let layer = Layer::new((w, h), LayerAttributes::default(), Encoding::FAST_LOSSLESS, AnyChannels::sort(list));
        Image::from_layer(layer).write().to_file(path).unwrap();
    }

    /// A grey EXR (one `Y` channel, as Nuke and OpenImageIO write one) loads as grey texels.
    #[test]
    fn grey_exr_textures_load_as_grey() {
        let dir = std::env::temp_dir().join(format!("lightdepth-texture-grey-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grey.exr");
        write_exr_channels(&path, 3, 2, vec![("Y", vec![0.0, 0.25, 0.5, 0.75, 1.0, 0.125])]);
        let t = Texture::load(&path).unwrap();
        assert_eq!((t.width(), t.height()), (3, 2));
        assert_eq!(t.texel(1, 0), Vec3::splat(0.25));
        assert_eq!(t.texel(2, 1), Vec3::splat(0.125));
        assert_eq!(t.max_value(), 1.0);
    }

    #[test]
    fn png_files_load_as_linear_colour() {
        let dir = std::env::temp_dir().join(format!("lightdepth-texture-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.png");
        // 2×1: sRGB 188 grey on the left, pure red on the right.
        image::RgbImage::from_raw(2, 1, vec![188, 188, 188, 255, 0, 0]).unwrap().save(&path).unwrap();
        let t = Texture::load(&path).unwrap();
        assert_eq!((t.width(), t.height()), (2, 1));
        assert_eq!(t.texel_bytes(), 6, "8-bit colour keeps its bytes");
        // The same texels as linear floats look up the same.
        let floats = Texture::from_texels(2, 1, vec![Vec3::splat(srgb_to_linear(188.0 / 255.0)), Vec3::X]).unwrap();
        for u in [0.0f32, 0.1, 0.25, 0.5, 0.9] {
            assert!((t.sample(Vec2::new(u, 0.5)) - floats.sample(Vec2::new(u, 0.5))).length() < 1e-6, "{u}");
        }
        assert!((t.max_value() - 1.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(0.25, 0.5)) - Vec3::splat(0.5029)).length() < 1e-3);
        assert!((t.sample(Vec2::new(0.75, 0.5)) - Vec3::X).length() < 1e-6);
    }
}
