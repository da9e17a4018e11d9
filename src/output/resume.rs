//! Resumable renders: a film's sums and per-pixel ray counts, with what they were rendered
//! with, kept in a file beside the output (`frame.resume` beside `frame.exr`) so that a later
//! render can go on from them, stopped early or asked for more samples per pixel.
//!
//! The file holds the sums exactly (their `f32` bits), so a render resumed from it gives the
//! image a single render would have, byte for byte ([`crate::render::render_from`]). What the
//! sums depend on is kept as named entries ([`Provenance`]): the frame, region, camera, lighting,
//! ray engine, seed, passes, sampler and adaptive sampling (which may be made stricter) as values, and the `[render]` table,
//! materials (with their textures), meshes and map as digests of their loaded contents. A render
//! goes on from a file only if every entry is equal, and otherwise says which one differs.
//!
//! Layout (little-endian): the 16-byte [`MAGIC`], a `u32` format version, the entries (a `u32`
//! count, then per entry a `u32` length and the key's UTF-8 bytes, the same for the value), the
//! frame's width and height and the region's `x0 y0 x1 y1` and a flags word (1: the film keeps
//! ID counts for the ID mattes; 2: light-pass sums) (`u32` each), then per pixel of the region
//! 19 `u32` words (the [`PixelSum`] fields in declaration order, floats as their bits, then the
//! ray count), then with ID counts per pixel the [`IdCounts`]' ids and counts (16 words), then
//! with light passes per pixel the [`LightSums`]' 30 floats, and last the CRC-32 of every byte
//! before it.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::core::checksum::Digest;
use crate::image::cryptomatte::{IdCounts, SLOTS};
use crate::image::film::{Film, PixelSum, Region};
use crate::image::light_passes::{self, LightSums};
use crate::output::atomic::WriteError;
use crate::render::Start;

/// The file's first bytes.
pub const MAGIC: &[u8; 16] = b"lightdepth-sums\n";
/// The layout's version.
const VERSION: u32 = 2;
/// `u32` words per pixel.
const WORDS: usize = 19;
/// `u32` words per pixel of light-pass sums.
const LIGHT_WORDS: usize = light_passes::COUNT * 3;

/// Errors reading a resume file, or a file that does not belong to this render.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("cannot read '{}': {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error("'{}' is not a complete lightdepth resume file ({message}): remove it to start afresh", path.display())]
    Corrupt { path: PathBuf, message: String },
    #[error("'{}' holds sums rendered with {key} {was}, and this render has {key} {now}: {hint}, or remove the file to start afresh", path.display())]
    Differs { path: PathBuf, key: String, was: String, now: String, hint: String },
    #[error("'{}' holds sums rendered with other {key} than this render's ({what}): render with the same to go on from them, or remove the file to start afresh", path.display())]
    Changed { path: PathBuf, key: String, what: &'static str },
    #[error("'{}' holds up to {had} samples per pixel, more than the {asked} this render asks for: ask for at least {had} (--spp {had}), or remove the file to start afresh", path.display())]
    TooManySamples { path: PathBuf, had: u32, asked: u32 },
}

/// What a film's sums depend on: `(key, value)` entries, compared one by one. A value that
/// starts with `#` is a digest of loaded contents, reported as changed rather than quoted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Provenance {
    pub entries: Vec<(String, String)>,
}

/// What a digest entry covers, for the message when it differs.
fn digest_covers(key: &str) -> &'static str {
    match key {
        "[render] settings" => "the [render] table's filter, bounces, estimators or the like changed",
        "materials" => "the [materials] tables or their texture files changed",
        "meshes" => "the [[mesh]] tables or their files changed",
        "map" => "the [map] table or its files changed",
        "camera settings" => "the camera's table changed",
        _ => "its contents changed",
    }
}

impl Provenance {
    pub fn push(&mut self, key: &str, value: impl Into<String>) {
        self.entries.push((key.to_string(), value.into()));
    }

    /// An entry whose value is the digest `d` of loaded contents.
    pub fn push_digest(&mut self, key: &str, d: Digest) {
        self.push(key, format!("#{:08x}", d.finish()));
    }

    /// `Ok` if `self` (the file's) and `now` (this render's) have the same entries, else the
    /// first that differs. Adaptive sampling may be made stricter: a lower noise threshold, a
    /// higher minimum, or none at all. A pixel the earlier render stopped went on sampling
    /// under the stricter rule, and one the stricter rule stops was stopped no earlier by the
    /// looser one, so every pixel takes the samples a single render with the stricter rule
    /// gives it.
    fn check(&self, now: &Provenance, path: &Path) -> Result<(), ResumeError> {
        for (key, value) in &now.entries {
            let was = self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
            let was = if key == LIGHT_PASSES { was.or(Some("off")) } else { was };
            match was {
                Some(w) if w == value => {}
                Some(w) if stricter(key, w, value) => {}
                Some(w) if w.starts_with('#') && value.starts_with('#') => {
                    return Err(ResumeError::Changed { path: path.into(), key: key.clone(), what: digest_covers(key) });
                }
                w => {
                    return Err(ResumeError::Differs {
                        path: path.into(),
                        key: key.clone(),
                        was: w.unwrap_or("(none recorded)").to_string(),
                        now: value.clone(),
                        hint: hint(key),
                    });
                }
            }
        }
        if let Some((key, was)) = self.entries.iter().find(|(k, _)| !now.entries.iter().any(|(n, _)| n == k)) {
            return Err(ResumeError::Differs {
                path: path.into(),
                key: key.clone(),
                was: was.clone(),
                now: "(none)".into(),
                hint: hint(key),
            });
        }
        Ok(())
    }
}

/// The light passes' entry, which files written before it existed lack (read as off).
const LIGHT_PASSES: &str = "light passes";

/// The adaptive-sampling entries' keys.
const THRESHOLD: &str = "noise threshold";
const MINIMUM: &str = "adaptive minimum";

/// Whether `now` is a stricter adaptive rule than `was` for `key` (see [`Provenance::check`]).
fn stricter(key: &str, was: &str, now: &str) -> bool {
    let num = |s: &str| s.parse::<f64>().ok();
    match key {
        THRESHOLD => now == "off" || matches!((num(was), num(now)), (Some(w), Some(n)) if n <= w),
        MINIMUM => now == "off" || matches!((num(was), num(now)), (Some(w), Some(n)) if n >= w),
        _ => false,
    }
}

fn hint(key: &str) -> String {
    match key {
        THRESHOLD => "go on with the same or a lower --noise-threshold (or 0, none)".into(),
        MINIMUM => "go on with the same or a higher adaptive_min_spp".into(),
        _ => format!("render with the same {key} to go on from them"),
    }
}

/// What the sums of a render of `req` depend on: `scene` as loaded (with `req`'s overrides in
/// its settings), `map` as the integrator gets it (after `make_directional`, for directional
/// lighting), the camera's name, the lighting mode and the ray engine's name (`embree (avx2)`:
/// Embree's kernels can differ in a hit's last bits). Not in it: the samples per pixel (a render
/// may go on to more), the thread count (which does not change the image), the time limit and
/// the preview's exposure.
pub fn provenance(
    scene: &crate::scene::Scene,
    map: Option<&crate::map::LightDepthMap>,
    req: &crate::render::RenderRequest<'_>,
    camera_name: &str,
    lighting: crate::scene::Lighting,
    engine: &str,
) -> Provenance {
    let mut p = Provenance::default();
    p.push("lightdepth version", env!("CARGO_PKG_VERSION"));
    p.push("frame size", format!("{}x{}", req.width, req.height));
    let r = req.region;
    p.push("region", format!("{},{},{},{}", r.x0, r.y0, r.x1, r.y1));
    p.push("camera", camera_name);
    let mut d = Digest::new();
    d.debug(req.camera);
    p.push_digest("camera settings", d);
    p.push("lighting", lighting.to_string());
    p.push("ray engine", engine);
    p.push("seed", req.seed.to_string());
    p.push("passes", format!("{:?}", req.passes).to_lowercase());
    p.push("sampler", format!("{:?}", req.sampler).to_lowercase());
    p.push("ID mattes", if req.cryptomatte { "on" } else { "off" });
    p.push(LIGHT_PASSES, if req.light_passes { "on" } else { "off" });
    p.push(THRESHOLD, req.adaptive.map_or("off".to_string(), |a| a.threshold.to_string()));
    p.push(MINIMUM, req.adaptive.map_or("off".to_string(), |a| a.min_spp.to_string()));
    // The rest of [render], with what the entries above already hold (or what may change) set
    // to one value.
    let settings = crate::scene::RenderSettings {
        width: 0,
        height: 0,
        spp: 0,
        seed: 0,
        passes: Default::default(),
        adaptive: None,
        lighting: Default::default(),
        accel: Default::default(),
        sampler: Default::default(),
        cryptomatte: false,
        light_passes: false,
        // How the EXR stores its values, not what the sums are.
        half_float: false,
        denoise: false,
        exr_compression: Default::default(),
        ..scene.settings.clone()
    };
    let mut d = Digest::new();
    d.debug(&settings);
    p.push_digest("[render] settings", d);
    let mut d = Digest::new();
    d.debug(&scene.material_names);
    d.debug(&scene.materials);
    scene.textures.iter().for_each(|t| t.digest(&mut d));
    p.push_digest("materials", d);
    let mut d = Digest::new();
    for m in &scene.meshes {
        d.debug(&(&m.name, m.class, m.material));
        d.vec3s(&m.positions);
        match &m.normals {
            Some(n) => d.vec3s(n),
            None => d.u32(u32::MAX),
        }
        match &m.uvs {
            Some(uv) => {
                d.u32(uv.len() as u32);
                uv.iter().for_each(|t| {
                    d.f32(t.x);
                    d.f32(t.y);
                });
            }
            None => d.u32(u32::MAX),
        }
        d.u32(m.indices.len() as u32);
        m.indices.iter().flatten().for_each(|&i| d.u32(i));
    }
    p.push_digest("meshes", d);
    let mut d = Digest::new();
    d.debug(&scene.map);
    if let Some(m) = map {
        m.digest(&mut d);
    }
    p.push_digest("map", d);
    p
}

/// A film's sums and ray counts as a resume file holds them.
#[derive(Clone, Debug)]
pub struct Saved {
    pub provenance: Provenance,
    pub start: Start,
}

impl Saved {
    /// The sums to go on from for a render of `now` asking `spp` samples per pixel (at most),
    /// or why not.
    pub fn check(self, now: &Provenance, spp: u32, path: &Path) -> Result<Start, ResumeError> {
        self.provenance.check(now, path)?;
        let (_, had) = self.start.film.sample_range();
        if had > spp {
            return Err(ResumeError::TooManySamples { path: path.into(), had, asked: spp });
        }
        Ok(self.start)
    }
}

fn pixel_words(p: &PixelSum, rays: u32) -> [u32; WORDS] {
    let f = |v: f32| v.to_bits();
    [
        f(p.radiance.x),
        f(p.radiance.y),
        f(p.radiance.z),
        f(p.alpha),
        f(p.depth),
        f(p.normal.x),
        f(p.normal.y),
        f(p.normal.z),
        f(p.albedo.x),
        f(p.albedo.y),
        f(p.albedo.z),
        f(p.shadow),
        f(p.plate.x),
        f(p.plate.y),
        f(p.plate.z),
        f(p.unseen),
        f(p.lum2),
        p.samples,
        rays,
    ]
}

fn pixel_from_words(w: &[u32; WORDS]) -> (PixelSum, u32) {
    let f = |i: usize| f32::from_bits(w[i]);
    let v = |i: usize| Vec3::new(f(i), f(i + 1), f(i + 2));
    let p = PixelSum {
        radiance: v(0),
        alpha: f(3),
        depth: f(4),
        normal: v(5),
        albedo: v(8),
        shadow: f(11),
        plate: v(12),
        unseen: f(15),
        lum2: f(16),
        samples: w[17],
    };
    (p, w[18])
}

/// A writer that keeps the CRC-32 of what passes through it.
struct Summed<W> {
    inner: W,
    crc: crc32fast::Hasher,
}

impl<W: Write> Write for Summed<W> {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(b)?;
        self.crc.update(&b[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Write `words` little-endian.
fn put_words(w: &mut impl Write, words: impl IntoIterator<Item = u32>) -> std::io::Result<()> {
    words.into_iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
}

/// Read `N` little-endian words.
fn get_words<const N: usize>(r: &mut impl Read) -> std::io::Result<[u32; N]> {
    let mut out = [0u32; N];
    for v in &mut out {
        let mut b = [0u8; 4];
        r.read_exact(&mut b)?;
        *v = u32::from_le_bytes(b);
    }
    Ok(out)
}

/// Write `film`'s sums and `rays` with `provenance` to `path`, through a temporary name
/// ([`crate::output::atomic::write_atomically`]).
pub fn write(path: &Path, provenance: &Provenance, film: &Film, rays: &[u32]) -> Result<(), WriteError> {
    crate::output::atomic::write_atomically(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
        // The sum under the buffer, so that it is updated a buffer at a time.
        let mut w = BufWriter::with_capacity(1 << 20, Summed { inner: file, crc: crc32fast::Hasher::new() });
        let io = |e: std::io::Error| e.to_string();
        w.write_all(MAGIC).map_err(io)?;
        put_words(&mut w, [VERSION, provenance.entries.len() as u32]).map_err(io)?;
        for (k, v) in &provenance.entries {
            for s in [k, v] {
                put_words(&mut w, [s.len() as u32]).map_err(io)?;
                w.write_all(s.as_bytes()).map_err(io)?;
            }
        }
        let r = film.region;
        let (with_ids, with_lights) = (film.has_ids(), film.has_lights());
        let flags = with_ids as u32 | (with_lights as u32) << 1;
        put_words(&mut w, [film.width, film.height, r.x0, r.y0, r.x1, r.y1, flags]).map_err(io)?;
        for (p, &n) in film.pixels.iter().zip(rays.iter().chain(std::iter::repeat(&0))) {
            put_words(&mut w, pixel_words(p, n)).map_err(io)?;
        }
        if with_ids {
            for c in &film.ids {
                put_words(&mut w, c.ids.iter().chain(&c.counts).copied()).map_err(io)?;
            }
        }
        if with_lights {
            for l in &film.lights {
                put_words(&mut w, l.0.iter().flat_map(|v| v.to_array()).map(f32::to_bits)).map_err(io)?;
            }
        }
        let Summed { inner: mut file, crc } = w.into_inner().map_err(|e| e.error().to_string())?;
        file.write_all(&crc.finalize().to_le_bytes()).map_err(io)?;
        file.sync_all().map_err(io)
    })
}

/// A reader that keeps the CRC-32 of what passes through it.
struct Checked<R> {
    inner: R,
    crc: crc32fast::Hasher,
}

impl<R: Read> Read for Checked<R> {
    fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(b)?;
        self.crc.update(&b[..n]);
        Ok(n)
    }
}

/// Largest key or value length read back (a corrupt length would otherwise allocate wildly).
const MAX_TEXT: u32 = 1 << 16;

/// Read the resume file at `path`; `Ok(None)` if there is none.
pub fn read(path: &Path) -> Result<Option<Saved>, ResumeError> {
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ResumeError::Read { path: path.into(), message: e.to_string() }),
    };
    let size = file.metadata().map(|m| m.len()).unwrap_or(0);
    let corrupt = |message: String| ResumeError::Corrupt { path: path.into(), message };
    let mut r = Checked { inner: BufReader::with_capacity(1 << 20, file), crc: crc32fast::Hasher::new() };
    let short = |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            corrupt("it ends early".into())
        } else {
            ResumeError::Read { path: path.into(), message: e.to_string() }
        }
    };
    let mut magic = [0u8; 16];
    r.read_exact(&mut magic).map_err(short)?;
    if &magic != MAGIC {
        return Err(corrupt("it does not start with lightdepth's resume header".into()));
    }
    let word = |r: &mut Checked<_>| -> Result<u32, ResumeError> { Ok(get_words::<1>(r).map_err(short)?[0]) };
    let version = word(&mut r)?;
    if version != VERSION {
        return Err(corrupt(format!("its format is version {version}; this lightdepth reads version {VERSION}")));
    }
    let count = word(&mut r)?;
    if count > 1024 {
        return Err(corrupt(format!("it claims {count} entries")));
    }
    let mut provenance = Provenance::default();
    for _ in 0..count {
        let mut text = [String::new(), String::new()];
        for t in &mut text {
            let n = word(&mut r)?;
            if n > MAX_TEXT {
                return Err(corrupt(format!("it claims an entry of {n} bytes")));
            }
            let mut b = vec![0u8; n as usize];
            r.read_exact(&mut b).map_err(short)?;
            *t = String::from_utf8(b).map_err(|_| corrupt("an entry is not UTF-8".into()))?;
        }
        let [k, v] = text;
        provenance.entries.push((k, v));
    }
    let [width, height, x0, y0, x1, y1, flags] = get_words::<7>(&mut r).map_err(short)?;
    if flags > 3 {
        return Err(corrupt(format!("its flags word is {flags}")));
    }
    let (with_ids, with_lights) = (flags & 1, flags >> 1);
    let region = Region { x0, y0, x1, y1 };
    if !(x0 < x1 && y0 < y1 && x1 <= width && y1 <= height) {
        return Err(corrupt(format!("its region {x0},{y0},{x1},{y1} does not lie in its {width}x{height} frame")));
    }
    let pixels = (x1 - x0) as u64 * (y1 - y0) as u64;
    // The file's size must match before the film is allocated.
    let header = 16 + 4 + 4 + provenance.entries.iter().map(|(k, v)| 8 + k.len() + v.len()).sum::<usize>() as u64 + 28;
    let per_pixel = WORDS as u64 * 4 + with_ids as u64 * SLOTS as u64 * 8 + with_lights as u64 * LIGHT_WORDS as u64 * 4;
    let expected = pixels.checked_mul(per_pixel).and_then(|b| b.checked_add(header + 4)).unwrap_or(u64::MAX);
    if size != expected {
        return Err(corrupt(format!(
            "it is {size} bytes long, and a {}x{} region's sums take {expected}",
            x1 - x0,
            y1 - y0
        )));
    }
    let mut film = Film::new(width, height, region);
    let mut rays = vec![0u32; film.pixels.len()];
    for (p, n) in film.pixels.iter_mut().zip(rays.iter_mut()) {
        (*p, *n) = pixel_from_words(&get_words::<WORDS>(&mut r).map_err(short)?);
    }
    if with_ids == 1 {
        film.ids = vec![IdCounts::EMPTY; film.pixels.len()];
        for c in &mut film.ids {
            let w = get_words::<{ SLOTS * 2 }>(&mut r).map_err(short)?;
            c.ids.copy_from_slice(&w[..SLOTS]);
            c.counts.copy_from_slice(&w[SLOTS..]);
        }
    }
    if with_lights == 1 {
        film.lights = vec![LightSums::EMPTY; film.pixels.len()];
        for l in &mut film.lights {
            let w = get_words::<LIGHT_WORDS>(&mut r).map_err(short)?;
            for (v, c) in l.0.iter_mut().zip(w.chunks_exact(3)) {
                *v = Vec3::new(f32::from_bits(c[0]), f32::from_bits(c[1]), f32::from_bits(c[2]));
            }
        }
    }
    let sum = r.crc.clone().finalize();
    let mut tail = [0u8; 4];
    r.inner.read_exact(&mut tail).map_err(short)?;
    if u32::from_le_bytes(tail) != sum {
        return Err(corrupt("its checksum does not match its contents".into()));
    }
    Ok(Some(Saved { provenance, start: Start { film, rays } }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn film() -> (Film, Vec<u32>) {
        let mut f = Film::new(5, 4, Region { x0: 1, y0: 1, x1: 4, y1: 3 });
        for (i, p) in f.pixels.iter_mut().enumerate() {
            p.radiance = Vec3::new(i as f32 * 0.1, 1e30, -0.0);
            p.depth = if i == 0 { f32::INFINITY } else { 1.0 / 3.0 };
            p.lum2 = f32::MIN_POSITIVE / 2.0;
            p.samples = i as u32 * 3;
        }
        let rays = (0..f.pixels.len() as u32).map(|i| i * 7).collect();
        f.ids = vec![IdCounts::EMPTY; f.pixels.len()];
        for (i, c) in f.ids.iter_mut().enumerate() {
            (0..i as u32).for_each(|m| c.add(m % 3));
        }
        f.lights = (0..f.pixels.len())
            .map(|i| LightSums(std::array::from_fn(|k| Vec3::new(i as f32, k as f32 * -0.25, f32::MIN_POSITIVE / 3.0))))
            .collect();
        (f, rays)
    }

    fn provenance() -> Provenance {
        let mut p = Provenance::default();
        p.push("seed", "3");
        let mut d = Digest::new();
        d.debug(&[1.5f32, 2.0]);
        p.push_digest("meshes", d);
        p
    }

    #[test]
    fn sums_round_trip_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("ld-resume-{}", std::process::id()));
        let path = dir.join("a.resume");
        let (f, rays) = film();
        write(&path, &provenance(), &f, &rays).unwrap();
        let saved = read(&path).unwrap().unwrap();
        assert_eq!(saved.provenance, provenance());
        assert_eq!(saved.start.rays, rays);
        assert_eq!(saved.start.film.region, f.region);
        assert_eq!((saved.start.film.width, saved.start.film.height), (5, 4));
        for (a, b) in saved.start.film.pixels.iter().zip(&f.pixels) {
            assert_eq!(pixel_words(a, 0), pixel_words(b, 0));
        }
        assert_eq!(saved.start.film.ids, f.ids);
        assert_eq!(format!("{:?}", saved.start.film.lights), format!("{:?}", f.lights));
        // Without ID counts or light passes the file has none.
        for (ids, lights) in [(false, false), (true, false), (false, true)] {
            let mut plain = f.clone();
            if !ids {
                plain.ids.clear();
            }
            if !lights {
                plain.lights.clear();
            }
            write(&path, &provenance(), &plain, &rays).unwrap();
            let back = read(&path).unwrap().unwrap().start.film;
            assert_eq!((back.has_ids(), back.has_lights()), (ids, lights));
            assert_eq!(back.ids, plain.ids);
        }
        write(&path, &provenance(), &f, &rays).unwrap();
        let start = saved.check(&provenance(), 15, &path).unwrap();
        assert_eq!(start.film.sample_range(), (0, 15));
        assert!(read(&dir.join("none.resume")).unwrap().is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn files_from_before_light_passes_resume_without_them() {
        let dir = Path::new("/nonexistent");
        let mut old = provenance();
        let mut off = provenance();
        off.push(LIGHT_PASSES, "off");
        assert!(old.check(&off, dir).is_ok());
        let mut on = provenance();
        on.push(LIGHT_PASSES, "on");
        let e = old.check(&on, dir).unwrap_err().to_string();
        assert!(e.contains("light passes off, and this render has light passes on"), "{e}");
        old.push(LIGHT_PASSES, "on");
        assert!(old.check(&on, dir).is_ok());
        let e = old.check(&off, dir).unwrap_err().to_string();
        assert!(e.contains("light passes on, and this render has light passes off"), "{e}");
    }

    #[test]
    fn damaged_files_and_other_renders_are_refused_with_the_reason() {
        let dir = std::env::temp_dir().join(format!("ld-resume-bad-{}", std::process::id()));
        let path = dir.join("a.resume");
        let (f, rays) = film();
        write(&path, &provenance(), &f, &rays).unwrap();
        let good = std::fs::read(&path).unwrap();
        let msg = |bytes: &[u8]| {
            std::fs::write(&path, bytes).unwrap();
            read(&path).err().map(|e| e.to_string()).unwrap_or_default()
        };
        assert!(msg(&good[..good.len() - 9]).contains("bytes long"), "{}", msg(&good[..good.len() - 9]));
        assert!(msg(&good[..10]).contains("ends early"));
        assert!(msg(b"P3\n1 1\n255\n0 0 0\n").contains("header"));
        let mut flipped = good.clone();
        flipped[good.len() - 40] ^= 1;
        assert!(msg(&flipped).contains("checksum"));
        let mut version = good.clone();
        version[16] = 9;
        assert!(msg(&version).contains("version 9"));
        // Every truncation and every flipped bit is an error, never a panic or a film of
        // another size.
        for n in 0..good.len() {
            assert!(msg(&good[..n]).contains("not a complete"), "cut at {n}");
        }
        for i in 0..good.len() {
            for bit in 0..8 {
                let mut b = good.clone();
                b[i] ^= 1 << bit;
                assert!(!msg(&b).is_empty(), "byte {i} bit {bit} went unnoticed");
            }
        }
        std::fs::write(&path, &good).unwrap();

        let saved = || read(&path).unwrap().unwrap();
        let mut other = provenance();
        other.entries[0].1 = "4".into();
        let e = saved().check(&other, 64, &path).unwrap_err().to_string();
        assert!(e.contains("rendered with seed 3, and this render has seed 4"), "{e}");
        let mut d = Digest::new();
        d.debug(&[1.5f32, 2.5]);
        let mut other = Provenance::default();
        other.push("seed", "3");
        other.push_digest("meshes", d);
        let e = saved().check(&other, 64, &path).unwrap_err().to_string();
        assert!(e.contains("other meshes") && e.contains("[[mesh]]"), "{e}");
        let mut fewer = provenance();
        fewer.entries.pop();
        let e = saved().check(&fewer, 64, &path).unwrap_err().to_string();
        assert!(e.contains("meshes"), "{e}");
        let e = saved().check(&provenance(), 14, &path).unwrap_err().to_string();
        assert!(e.contains("up to 15 samples per pixel, more than the 14"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
