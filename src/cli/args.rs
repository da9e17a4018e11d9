//! What the commands share on the command line: the options common to render and capture, and
//! the value parsers that turn a malformed argument into clap's usage error (exit 2) naming
//! what was expected.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use glam::Vec3;

use crate::accel::AccelKind;
use crate::scene::{ExrCompression, Lighting, Passes};

#[derive(Args)]
pub(crate) struct Common {
    /// Samples per pixel (overrides the scene's [render] spp).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=crate::scene::MAX_SPP as i64))]
    pub(crate) spp: Option<u32>,
    /// Worker threads (0 = all cores; at most 1024).
    #[arg(long, default_value_t = 0, value_parser = parse_threads)]
    pub(crate) threads: usize,
    /// Sampler seed (overrides the scene's).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Ray engine: embree (Intel Embree) or bvh (the pure-Rust BVH).
    #[arg(long, value_name = "embree|bvh", default_value = "embree", value_parser = parse_accel)]
    pub(crate) accel: AccelKind,
    /// Stop after this many seconds (> 0; 0 = no limit) and write what has converged.
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = parse_seconds)]
    pub(crate) time_limit: Option<Duration>,
    /// No progress output.
    #[arg(long, short)]
    pub(crate) quiet: bool,
}

pub(crate) fn parse_accel(s: &str) -> Result<AccelKind, String> {
    s.parse()
}
pub(crate) fn parse_lighting(s: &str) -> Result<Lighting, String> {
    s.parse::<Lighting>().map_err(|e| e.to_string())
}
pub(crate) fn parse_passes(s: &str) -> Result<Passes, String> {
    s.parse::<Passes>()
}
pub(crate) fn parse_compression(s: &str) -> Result<ExrCompression, String> {
    s.parse::<ExrCompression>()
}
pub(crate) fn numbers<T: std::str::FromStr>(s: &str, sep: char, n: usize, what: &str) -> Result<Vec<T>, String> {
    let v: Vec<T> = s
        .split(sep)
        .map(|p| p.trim().parse::<T>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected {what}, got '{s}'"))?;
    if v.len() != n {
        return Err(format!("expected {what}, got '{s}'"));
    }
    Ok(v)
}
pub(crate) fn parse_region(s: &str) -> Result<[u32; 4], String> {
    let v = numbers::<u32>(s, ',', 4, "x0,y0,x1,y1")?;
    if v[2] <= v[0] || v[3] <= v[1] {
        return Err(format!("empty region '{s}': need x1 > x0 and y1 > y0"));
    }
    Ok([v[0], v[1], v[2], v[3]])
}
/// `COLSxROWS` tiles, each at least 1 and at most 256.
pub(crate) fn parse_tiles(s: &str) -> Result<(u32, u32), String> {
    let v = numbers::<u32>(s, 'x', 2, "COLSxROWS, e.g. 2x2")?;
    if !(1..=256).contains(&v[0]) || !(1..=256).contains(&v[1]) {
        return Err(format!("tiles '{s}' out of range: 1 to 256 across and down"));
    }
    Ok((v[0], v[1]))
}
pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let v = numbers::<u32>(s, 'x', 2, "WIDTHxHEIGHT, e.g. 640x360")?;
    let max = crate::scene::MAX_FRAME_SIDE;
    if v[0] == 0 || v[1] == 0 || v[0] > max || v[1] > max {
        return Err(format!("size '{s}' out of range: each side must be 1..={max}"));
    }
    Ok((v[0], v[1]))
}
/// Worker threads: 0 (all cores) up to a bound that keeps a mistyped count from spawning
/// threads by the hundred thousand (each reserves a stack) before the render starts.
pub(crate) const MAX_THREADS: usize = 1024;
pub(crate) fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n <= MAX_THREADS => Ok(n),
        _ => Err(format!("expected 0 (all cores) to {MAX_THREADS} worker threads, got '{s}'")),
    }
}
/// A time limit in seconds: finite and positive; 0, or more than a `Duration` holds, is no limit.
pub(crate) fn parse_seconds(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(0.0) => Ok(Duration::MAX),
        Ok(t) if t.is_finite() && t > 0.0 => Ok(Duration::try_from_secs_f64(t).unwrap_or(Duration::MAX)),
        _ => Err(format!("expected a number of seconds > 0 (0: no limit), got '{s}'")),
    }
}
/// PNG exposure in stops: finite, within ±64 (a factor of 2^64 either way).
pub(crate) fn parse_interval(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e9 => Ok(Duration::from_secs_f64(v)),
        _ => Err(format!("'{s}' is not a number of seconds > 0")),
    }
}

pub(crate) fn parse_exposure(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(e) if e.is_finite() && e.abs() <= 64.0 => Ok(e),
        _ => Err(format!("expected an exposure in stops from -64 to 64, got '{s}'")),
    }
}
/// `s` as a path if its file name ends in `.EXT` (any case), else the error, naming the
/// extension and `why`.
pub(crate) fn path_with_extension(s: &str, ext: &str, why: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    if p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext)) && p.file_stem().is_some() {
        Ok(p)
    } else {
        Err(format!("expected a file name ending in .{ext}{why}, got '{s}'"))
    }
}
/// An output image path: OpenEXR, so its name ends in `.exr`. Another name would hold EXR data
/// under the wrong extension, or, for `x.png`, be overwritten by the preview.
pub(crate) fn parse_exr_path(s: &str) -> Result<PathBuf, String> {
    path_with_extension(s, "exr", " (the output is an OpenEXR image)")
}
/// An image path whose name ends in `.png`: the format the file is written in.
pub(crate) fn parse_png_path(s: &str) -> Result<PathBuf, String> {
    path_with_extension(s, "png", "")
}
pub(crate) fn parse_finite(s: &str) -> Result<f32, String> {
    s.trim().parse::<f32>().ok().filter(|x| x.is_finite()).ok_or_else(|| format!("expected a finite number, got '{s}'"))
}
pub(crate) fn parse_positive(s: &str) -> Result<f32, String> {
    parse_finite(s).ok().filter(|x| *x > 0.0).ok_or_else(|| format!("expected a finite number > 0, got '{s}'"))
}
pub(crate) fn parse_non_negative(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x >= 0.0)
        .ok_or_else(|| format!("expected a finite number >= 0, got '{s}'"))
}
pub(crate) fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v = numbers::<f32>(s, ',', 3, "x,y,z")?;
    let p = Vec3::new(v[0], v[1], v[2]);
    if !p.is_finite() {
        return Err(format!("'{s}' is not a finite point"));
    }
    Ok(p)
}
