//! The `lightdepth` command line: a thin layer over the library.
//!
//! Exit codes: 0 success, 2 bad input (command line, scene, map, mesh), 3 render or output
//! failure, 130 interrupted (the image converged so far has been written).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use glam::Vec3;

use lightdepth::{out, say};
use lightdepth::accel::{self, AccelKind, MeshInput, RayEngine};
use lightdepth::camera::Camera;
use lightdepth::compare;
use lightdepth::film::{self, Film, Region};
use lightdepth::integrator::{Integrator, Options};
use lightdepth::map::LightDepthMap;
use lightdepth::render::{RenderRequest, render_with_checkpoints};
use lightdepth::scene::{ExrCompression, Lighting, Passes, Scene};
use lightdepth::visibility::PrimClass;

#[derive(Parser)]
#[command(
    name = "lightdepth",
    version,
    about = "Path-trace synthetic objects into captured 360° scenes lit by light-depth maps",
    after_help = EXIT_STATUS
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The exit statuses, shown under every command's help.
const EXIT_STATUS: &str = "Exit status: 0 success, 1 comparison over --max-relmse, 2 bad input (the message names the \
file, the field and what was expected), 3 render or output failure, 130 interrupted (Ctrl-C or SIGTERM: the image \
converged so far is written).";

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a multi-channel EXR (and a PNG preview beside it).
    #[command(after_help = EXIT_STATUS)]
    Render(RenderArgs),
    /// Render a modelled scene in full mode as an equirectangular light-depth map (depth in A).
    #[command(after_help = EXIT_STATUS)]
    Capture(CaptureArgs),
    /// Write every mesh of a scene, in world space, as binary PLY (mesh_000.ply, …) plus the
    /// conductor presets (presets.txt) and the default camera (camera.txt), for cross-checks
    /// with other renderers.
    #[command(hide = true)]
    ExportMeshes(ExportArgs),
    /// Error metrics of a render against a reference (RMSE, relMSE, MAE, max), optionally in a
    /// mask, with a false-colour error PNG; `--max-relmse` sets the exit code.
    #[command(after_help = EXIT_STATUS)]
    Compare(CompareArgs),
    /// Join region renders of one frame (render --region, each to its own EXR) into one EXR and
    /// its PNG preview. The parts must agree bit for bit where they overlap, as regions of one
    /// render do.
    #[command(after_help = EXIT_STATUS)]
    Stitch(StitchArgs),
}

#[derive(Args)]
struct StitchArgs {
    /// The region renders (EXR).
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Output EXR (a PNG preview is written beside it).
    #[arg(short, long, value_parser = parse_exr_path)]
    output: PathBuf,
    /// Write pixels no part covers as 0 instead of stopping.
    #[arg(long)]
    allow_gaps: bool,
    /// Exposure of the PNG preview in stops (-64 to 64).
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_exposure)]
    exposure: f32,
    /// How the EXR's pixels are compressed: none, rle, zips, zip, piz (lossless), pxr24, b44,
    /// b44a, dwaa, dwab (lossy). Default: the parts' own, if they share one, else zip.
    #[arg(long, value_name = "NAME", value_parser = parse_compression)]
    compression: Option<ExrCompression>,
}

#[derive(Args)]
struct ExportArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Args)]
struct CompareArgs {
    /// The image under test.
    test: PathBuf,
    /// The reference image.
    reference: PathBuf,
    /// Compare only where this channel (e.g. A, shadow.Y) is above --threshold (prefix with ! to invert).
    #[arg(long, value_name = "CHANNEL")]
    mask: Option<String>,
    /// The mask channel's value above which a pixel is compared.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true, value_parser = parse_finite)]
    threshold: f32,
    /// Compare only the pixels [x0, x1) × [y0, y1).
    #[arg(long, value_name = "x0,y0,x1,y1", value_parser = parse_region, conflicts_with = "mask")]
    region: Option<[u32; 4]>,
    /// Write a false-colour PNG of the relative error here.
    #[arg(long, value_name = "PNG", value_parser = parse_png_path)]
    error_png: Option<PathBuf>,
    /// Relative error at which the false colour saturates (> 0).
    #[arg(long, default_value_t = 0.5, value_parser = parse_positive)]
    error_scale: f32,
    /// Exit with status 1 if the relative MSE exceeds this (>= 0).
    #[arg(long, value_name = "X", value_parser = parse_non_negative)]
    max_relmse: Option<f64>,
}

#[derive(Args)]
struct Common {
    /// Samples per pixel (overrides the scene's [render] spp).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    spp: Option<u32>,
    /// Worker threads (0 = all cores; at most 1024).
    #[arg(long, default_value_t = 0, value_parser = parse_threads)]
    threads: usize,
    /// Sampler seed (overrides the scene's).
    #[arg(long)]
    seed: Option<u64>,
    /// Ray engine: embree (Intel Embree) or bvh (the pure-Rust BVH).
    #[arg(long, value_name = "embree|bvh", default_value = "embree", value_parser = parse_accel)]
    accel: AccelKind,
    /// Stop after this many seconds (> 0; 0 = no limit) and write what has converged.
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = parse_seconds)]
    time_limit: Option<Duration>,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args)]
struct RenderArgs {
    /// The scene file (TOML; see scenes/default.toml).
    scene: PathBuf,
    /// Output EXR (a PNG preview is written beside it).
    #[arg(short, long, default_value = "out/render.exr", value_parser = parse_exr_path)]
    output: PathBuf,
    #[command(flatten)]
    common: Common,
    /// Camera name from the scene file (default: the first).
    #[arg(long)]
    camera: Option<String>,
    /// Render only the pixels [x0, x1) × [y0, y1).
    #[arg(long, value_name = "x0,y0,x1,y1", value_parser = parse_region)]
    region: Option<[u32; 4]>,
    /// Lighting mode (overrides the scene's): light-depth (the map's positioned lights), directional
    /// (the map as lights at infinity, depth ignored) or full (every mesh as modelled, no map).
    #[arg(long, value_name = "MODE", value_parser = parse_lighting)]
    lighting: Option<Lighting>,
    /// Frame size (overrides the scene's), e.g. 640x360.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Passes in the EXR (overrides the scene's): all, or beauty (RGBA only).
    #[arg(long, value_name = "all|beauty", value_parser = parse_passes)]
    passes: Option<Passes>,
    /// Adaptive sampling threshold (overrides the scene's noise_threshold; 0 = off): pixels stop
    /// once their noise is below it, after adaptive_min_spp samples (16).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    noise_threshold: Option<f32>,
    /// Exposure of the PNG preview in stops (-64 to 64).
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_exposure)]
    exposure: f32,
    /// Keep the film's sums beside the output (OUT.resume) and go on from the ones an earlier
    /// --resume render of the same scene and settings left there: a render stopped early
    /// continues, and one with more --spp adds samples, to the image a single render would give.
    #[arg(long)]
    resume: bool,
    /// Write ID mattes (Cryptomatte layers by mesh and by material name) into the EXR, as
    /// `cryptomatte = true` in [render] does.
    #[arg(long)]
    cryptomatte: bool,
    /// Store the EXR's image passes as 16-bit floats, half the file (depth, sample counts and ID
    /// mattes stay 32-bit; values beyond ±65504 are written as ±65504), as `half_float = true`
    /// in [render] does.
    #[arg(long)]
    half: bool,
    /// Write light passes into the EXR: the beauty split into environment, emission, support,
    /// support_cg and diffuse, specular and transmission light, direct and indirect, which add up
    /// to the beauty (as `light_passes = true` in [render] does).
    #[arg(long)]
    light_passes: bool,
    /// How the EXR's pixels are compressed: none, rle, zips, zip (the default), piz (lossless);
    /// pxr24, b44, b44a, dwaa, dwab (lossy), as `exr_compression` in [render] says.
    #[arg(long, value_name = "NAME", value_parser = parse_compression)]
    compression: Option<ExrCompression>,
    /// Every S seconds (at the end of a pass), write the image so far, and with --resume its
    /// sums, so that a render that is killed (SIGKILL, a crash, a lost machine) keeps what it
    /// had then. The render waits while they are written.
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = parse_interval)]
    checkpoint: Option<Duration>,
}

#[derive(Args)]
struct CaptureArgs {
    /// The scene file (TOML) of the modelled room.
    scene: PathBuf,
    /// Capture point (world space).
    #[arg(long, value_name = "x,y,z", value_parser = parse_vec3)]
    at: Vec3,
    /// Map size.
    #[arg(long, value_name = "WxH", default_value = "1024x512", value_parser = parse_size)]
    size: (u32, u32),
    /// Output map EXR (RGBA float, radial depth in A).
    #[arg(short, long, value_parser = parse_exr_path)]
    output: PathBuf,
    /// Leave the synthetic meshes out (capture the empty room).
    #[arg(long)]
    without_synthetic: bool,
    #[command(flatten)]
    common: Common,
}

fn parse_accel(s: &str) -> Result<AccelKind, String> {
    s.parse()
}
fn parse_lighting(s: &str) -> Result<Lighting, String> {
    s.parse::<Lighting>().map_err(|e| e.to_string())
}
fn parse_passes(s: &str) -> Result<Passes, String> {
    s.parse::<Passes>()
}
fn parse_compression(s: &str) -> Result<ExrCompression, String> {
    s.parse::<ExrCompression>()
}
fn numbers<T: std::str::FromStr>(s: &str, sep: char, n: usize, what: &str) -> Result<Vec<T>, String> {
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
fn parse_region(s: &str) -> Result<[u32; 4], String> {
    let v = numbers::<u32>(s, ',', 4, "x0,y0,x1,y1")?;
    if v[2] <= v[0] || v[3] <= v[1] {
        return Err(format!("empty region '{s}': need x1 > x0 and y1 > y0"));
    }
    Ok([v[0], v[1], v[2], v[3]])
}
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let v = numbers::<u32>(s, 'x', 2, "WIDTHxHEIGHT, e.g. 640x360")?;
    let max = lightdepth::scene::MAX_FRAME_SIDE;
    if v[0] == 0 || v[1] == 0 || v[0] > max || v[1] > max {
        return Err(format!("size '{s}' out of range: each side must be 1..={max}"));
    }
    Ok((v[0], v[1]))
}
/// Worker threads: 0 (all cores) up to a bound that keeps a mistyped count from spawning
/// threads by the hundred thousand (each reserves a stack) before the render starts.
const MAX_THREADS: usize = 1024;
fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n <= MAX_THREADS => Ok(n),
        _ => Err(format!("expected 0 (all cores) to {MAX_THREADS} worker threads, got '{s}'")),
    }
}
/// A time limit in seconds: finite and positive; 0, or more than a `Duration` holds, is no limit.
fn parse_seconds(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(0.0) => Ok(Duration::MAX),
        Ok(t) if t.is_finite() && t > 0.0 => Ok(Duration::try_from_secs_f64(t).unwrap_or(Duration::MAX)),
        _ => Err(format!("expected a number of seconds > 0 (0: no limit), got '{s}'")),
    }
}
/// PNG exposure in stops: finite, within ±64 (a factor of 2^64 either way).
fn parse_interval(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e9 => Ok(Duration::from_secs_f64(v)),
        _ => Err(format!("'{s}' is not a number of seconds > 0")),
    }
}

fn parse_exposure(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(e) if e.is_finite() && e.abs() <= 64.0 => Ok(e),
        _ => Err(format!("expected an exposure in stops from -64 to 64, got '{s}'")),
    }
}
/// `s` as a path if its file name ends in `.EXT` (any case), else the error, naming the
/// extension and `why`.
fn path_with_extension(s: &str, ext: &str, why: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    if p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext)) && p.file_stem().is_some() {
        Ok(p)
    } else {
        Err(format!("expected a file name ending in .{ext}{why}, got '{s}'"))
    }
}
/// An output image path: OpenEXR, so its name ends in `.exr`. Another name would hold EXR data
/// under the wrong extension, or, for `x.png`, be overwritten by the preview.
fn parse_exr_path(s: &str) -> Result<PathBuf, String> {
    path_with_extension(s, "exr", " (the output is an OpenEXR image)")
}
/// An image path whose name ends in `.png`: the format the file is written in.
fn parse_png_path(s: &str) -> Result<PathBuf, String> {
    path_with_extension(s, "png", "")
}
fn parse_finite(s: &str) -> Result<f32, String> {
    s.trim().parse::<f32>().ok().filter(|x| x.is_finite()).ok_or_else(|| format!("expected a finite number, got '{s}'"))
}
fn parse_positive(s: &str) -> Result<f32, String> {
    parse_finite(s).ok().filter(|x| *x > 0.0).ok_or_else(|| format!("expected a finite number > 0, got '{s}'"))
}
fn parse_non_negative(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x >= 0.0)
        .ok_or_else(|| format!("expected a finite number >= 0, got '{s}'"))
}
fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v = numbers::<f32>(s, ',', 3, "x,y,z")?;
    let p = Vec3::new(v[0], v[1], v[2]);
    if !p.is_finite() {
        return Err(format!("'{s}' is not a finite point"));
    }
    Ok(p)
}

/// Bytes a frame of `pixels` needs at its peak, when it is written: the film's sums, their means
/// and the EXR's channel buffers (the PNG's bytes are few beside them).
fn frame_bytes(pixels: u64, passes: Passes, cryptomatte: bool, light_passes: bool) -> u64 {
    let film = std::mem::size_of::<lightdepth::film::PixelSum>() as u64;
    // The ID mattes: each pixel's counts, and 24 channels of 4 bytes, gathered and written.
    let ids = if cryptomatte { std::mem::size_of::<lightdepth::cryptomatte::IdCounts>() as u64 + 2 * 24 * 4 } else { 0 };
    // The light passes: each pixel's sums, their means and their channels, gathered and written.
    let lights = if light_passes { 2 * std::mem::size_of::<lightdepth::light_passes::LightSums>() as u64 + 2 * 3 * lightdepth::light_passes::COUNT as u64 * 4 } else { 0 };
    // The kept channels and the sample count (`spp.Y`, under adaptive sampling), f32 each.
    let kept = match passes {
        Passes::All => lightdepth::film::EXR_CHANNELS.len(),
        Passes::Beauty => 4,
    };
    pixels * (2 * film + 2 * (kept as u64 + 1) * 4 + ids + lights)
}

/// Bytes of memory available, from the text of `/proc/meminfo` (`MemAvailable`) and of a cgroup
/// v2's `memory.max` and `memory.current` (a container's limit, which meminfo does not show; "max"
/// is no limit): the lesser of the two where both are known.
fn available_memory(meminfo: Option<&str>, cgroup_max: Option<&str>, cgroup_current: Option<&str>) -> Option<u64> {
    let meminfo = meminfo.and_then(|m| {
        m.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let number = |v: Option<&str>| v.and_then(|v| v.trim().parse::<u64>().ok());
    let cgroup = number(cgroup_max).map(|max| max.saturating_sub(number(cgroup_current).unwrap_or(0)));
    [meminfo, cgroup].into_iter().flatten().min()
}

/// Refuse a frame that cannot fit in the memory available now (Linux's `MemAvailable`, or what
/// a container's cgroup limit leaves, whichever is less): it would end in an allocation failure
/// or the OOM killer hours into the render, not an error. Where neither figure can be read,
/// nothing is checked.
fn check_frame_memory(width: u32, height: u32, pixels: u64, passes: Passes, cryptomatte: bool, light_passes: bool) -> Result<()> {
    let read = |f: &str| std::fs::read_to_string(f).ok();
    let Some(available) = available_memory(
        read("/proc/meminfo").as_deref(),
        read("/sys/fs/cgroup/memory.max").as_deref(),
        read("/sys/fs/cgroup/memory.current").as_deref(),
    ) else {
        return Ok(());
    };
    let need = frame_bytes(pixels, passes, cryptomatte, light_passes);
    if need > available {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(BadInput(format!(
            "a {width}x{height} frame needs about {:.1} GiB for its film and EXR, more than the {:.1} GiB of memory available: \
             render it in parts with --region, or smaller",
            gib(need),
            gib(available)
        ))
        .into());
    }
    Ok(())
}

/// Errors that stand for bad input rather than a failing render.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

#[derive(Debug)]
enum Outcome {
    Done,
    Interrupted,
    /// A comparison above its threshold.
    OverThreshold,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // The Embree version is the library's own answer, asked only when it is wanted.
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayVersion => {
            println!("lightdepth {}\nray engines: {}; pure-Rust BVH", env!("CARGO_PKG_VERSION"), accel::embree::version_report());
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Command::Render(a) => cmd_render(a),
        Command::Capture(a) => cmd_capture(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Stitch(a) => cmd_stitch(a),
        Command::ExportMeshes(a) => cmd_export(a),
    };
    match result {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::Interrupted) => ExitCode::from(130),
        Ok(Outcome::OverThreshold) => ExitCode::from(1),
        Err(e) => {
            say!("lightdepth: error: {e:#}");
            let bad_input = e.chain().any(|c| {
                c.is::<BadInput>()
                    || c.is::<lightdepth::scene::SceneError>()
                    || c.is::<lightdepth::map::MapError>()
                    || c.downcast_ref::<lightdepth::accel::AccelError>().is_some_and(|e| matches!(e, lightdepth::accel::AccelError::BadSetting { .. }))
                    || c.downcast_ref::<compare::CompareError>().is_some_and(|e| !matches!(e, compare::CompareError::Write(_)))
                    || c.downcast_ref::<lightdepth::stitch::StitchError>().is_some_and(|e| !matches!(e, lightdepth::stitch::StitchError::Write(_)))
            });
            ExitCode::from(if bad_input { 2 } else { 3 })
        }
    }
}

fn load_scene(path: &Path) -> Result<Scene> {
    Ok(Scene::load(path)?)
}

fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let mut signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM])
        .context("installing signal handler")?;
    let seen = flag.clone();
    // The first signal asks the render to stop and write what it has; a second one exits at
    // once, with the temporary files of any write in progress removed (from this thread, not
    // the signal handler).
    std::thread::Builder::new()
        .name("lightdepth-signals".into())
        .spawn(move || {
            for _ in signals.forever() {
                if seen.swap(true, Ordering::SeqCst) {
                    let _held = lightdepth::film::remove_pending_temporaries();
                    // `_exit`: no atexit handlers or C++ static destructors (Embree's, TBB's)
                    // run while worker threads are still inside them.
                    signal_hook::low_level::exit(130);
                }
            }
        })
        .context("starting the signal thread")?;
    Ok(flag)
}


/// Mesh inputs for the engine; in full mode every mesh is ordinary geometry that blocks light.
fn engine_inputs(scene: &Scene, lighting: Lighting) -> Vec<MeshInput<'_>> {
    let mut inputs = scene.mesh_inputs();
    if lighting == Lighting::Full {
        inputs.iter_mut().for_each(|m| m.class = PrimClass::Synthetic);
    }
    inputs
}

/// Build the chosen engine and run `f` with it (monomorphized per backend).
fn with_engine<R>(kind: AccelKind, inputs: &[MeshInput<'_>], f: impl EngineFn<R>) -> Result<R> {
    match kind {
        AccelKind::Embree => Ok(f.call(&accel::embree::EmbreeEngine::new(inputs)?)),
        AccelKind::Bvh => Ok(f.call(&accel::bvh::BvhEngine::new(inputs)?)),
    }
}

trait EngineFn<R> {
    fn call<E: RayEngine>(self, engine: &E) -> R;
}

struct Job<'a> {
    scene: &'a Scene,
    map: Option<&'a LightDepthMap>,
    opts: Options,
    req: RenderRequest<'a>,
    start: Option<lightdepth::render::Start>,
    checkpoints: Option<lightdepth::render::Checkpoints<'a>>,
}

impl EngineFn<lightdepth::render::RenderOutcome> for Job<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> lightdepth::render::RenderOutcome {
        let integrator = Integrator::new(engine, self.scene, self.map, self.opts);
        if let Some(w) = integrator.map_depth_warning() {
            say!("lightdepth: warning: {w}");
        }
        render_with_checkpoints(&integrator, &self.req, self.start, self.checkpoints)
    }
}


/// A render stopped (interrupted, or out of time) before it took a single sample has nothing to
/// keep: it writes nothing, since a black image would replace the file a previous render left at
/// `output`. Interrupted, it exits as interrupted; out of time, it is an error (exit 3).
fn nothing_to_keep(o: &lightdepth::render::RenderOutcome, output: &Path) -> Result<Option<Outcome>> {
    if !o.stopped_early || o.film.pixels.iter().any(|p| p.samples > 0) {
        return Ok(None);
    }
    if o.interrupted {
        say!("lightdepth: interrupted before the first sample: nothing written ({} left as it was)", output.display());
        return Ok(Some(Outcome::Interrupted));
    }
    bail!("the time limit ran out before the first sample: nothing written ({} left as it was)", output.display())
}

/// How a frame was made, for its EXR's `comments`: scene, camera, lighting, samples, seed,
/// engine, and whether it stopped early.
fn render_notes(a: &RenderArgs, scene: &Scene, camera: &str, lighting: Lighting, film: &Film, stopped: &str) -> String {
    let (min, max) = film.sample_range();
    let accel = match a.common.accel {
        AccelKind::Embree => accel::embree::engine_label(),
        AccelKind::Bvh => "bvh".to_string(),
    };
    // No render time: the same scene, seed and samples give the same file, byte for byte.
    format!(
        "{}: camera {camera}, {lighting} lighting, {min}..{max} of {} samples per pixel, seed {}, {accel}{stopped}",
        a.scene.display(),
        scene.settings.spp,
        scene.settings.seed,
    )
}

fn print_summary(o: &lightdepth::render::RenderOutcome, quiet: bool) {
    if quiet {
        return;
    }
    let (min, max) = o.film.sample_range();
    let secs = o.elapsed.as_secs_f64().max(1e-9);
    let rays = o.counters.closest_rays + o.counters.shadow_rays;
    let adaptive = if o.film.adaptive {
        let total: u64 = o.film.pixels.iter().map(|p| p.samples as u64).sum();
        format!(" (adaptive: mean {:.1})", total as f64 / o.film.pixels.len().max(1) as f64)
    } else {
        String::new()
    };
    say!(
        "lightdepth: {:.2} s, {}..{} samples per pixel{adaptive}, {:.2} Mrays/s ({} closest, {} shadow){}",
        secs,
        min,
        max,
        rays as f64 / secs / 1e6,
        o.counters.closest_rays,
        o.counters.shadow_rays,
        if o.counters.non_finite > 0 { format!(", {} non-finite contributions dropped", o.counters.non_finite) } else { String::new() }
    );
}

/// Where and how a render's outputs are written.
struct Outputs<'a> {
    args: &'a RenderArgs,
    scene: &'a Scene,
    camera: &'a str,
    lighting: Lighting,
    passes: Passes,
    /// With `--resume`: the sums' file and what they depend on.
    resume: Option<(&'a Path, &'a lightdepth::resume::Provenance)>,
    /// With ID mattes: the names their IDs stand for.
    ids: Option<lightdepth::cryptomatte::Names>,
    /// The image passes as 16-bit floats.
    half: bool,
    compression: ExrCompression,
}

/// Write the EXR, its PNG preview and with `--resume` the sums, each through a temporary name;
/// `stopped` ends the EXR's notes (", interrupted" and the like). Returns what was written.
/// The three are renamed into place together ([`film::write_together`]), so that they always
/// belong to one render.
fn write_outputs(o: &Outputs<'_>, film: &Film, rays: &[u32], stopped: &str) -> Result<String> {
    let a = o.args;
    let notes = render_notes(a, o.scene, o.camera, o.lighting, film, stopped);
    let png = a.output.with_extension("png");
    film::write_together(|| {
        let exr = film::ExrOptions { passes: o.passes, comments: Some(&notes), ids: o.ids.as_ref(), half: o.half, compression: o.compression };
        film::write_exr(film, &a.output, &exr)?;
        film::write_png(film, &png, a.exposure)?;
        if let Some((path, p)) = o.resume {
            lightdepth::resume::write(path, p, film, rays)?;
        }
        Ok(())
    })?;
    Ok(match o.resume {
        Some((path, _)) => format!("{}, {} and {}", a.output.display(), png.display(), path.display()),
        None => format!("{} and {}", a.output.display(), png.display()),
    })
}

fn cmd_render(a: RenderArgs) -> Result<Outcome> {
    let mut scene = load_scene(&a.scene)?;
    if let Some((w, h)) = a.size {
        scene.settings.width = w;
        scene.settings.height = h;
    }
    if let Some(spp) = a.common.spp {
        scene.settings.spp = spp;
    }
    if let Some(seed) = a.common.seed {
        scene.settings.seed = seed;
    }
    scene.settings.cryptomatte |= a.cryptomatte;
    scene.settings.half_float |= a.half;
    scene.settings.light_passes |= a.light_passes;
    if let Some(c) = a.compression {
        scene.settings.exr_compression = c;
    }
    if let Some(m) = scene.settings.exr_compression.refused_with_ids().filter(|_| scene.settings.cryptomatte) {
        return Err(BadInput(format!("{}: {m}", a.scene.display())).into());
    }
    let lighting = a.lighting.unwrap_or(scene.settings.lighting);
    let (width, height) = (scene.settings.width, scene.settings.height);
    let region = match a.region {
        None => Region::full(width, height),
        Some([x0, y0, x1, y1]) => {
            if x1 > width || y1 > height {
                return Err(BadInput(format!("--region {x0},{y0},{x1},{y1} lies outside the {width}x{height} frame")).into());
            }
            Region { x0, y0, x1, y1 }
        }
    };
    check_frame_memory(
        width,
        height,
        region.pixel_count() as u64,
        a.passes.unwrap_or(scene.settings.passes),
        scene.settings.cryptomatte,
        scene.settings.light_passes,
    )?;
    let mut map = match lighting {
        Lighting::Full => None,
        _ => Some(scene.load_map()?.ok_or_else(|| {
            BadInput(format!(
                "{}: lighting '{}' needs a [map] table (or render with --lighting full)",
                a.scene.display(),
                lighting
            ))
        })?),
    };
    if lighting == Lighting::Directional {
        map.as_mut().map(LightDepthMap::make_directional);
    }
    let named_camera = scene.camera(a.camera.as_deref())?;
    let camera: &Camera = &named_camera.camera;
    let adaptive = match a.noise_threshold {
        None => scene.settings.adaptive,
        Some(0.0) => None,
        Some(t) if t.is_finite() && t > 0.0 => Some(lightdepth::scene::AdaptiveSampling {
            threshold: t,
            min_spp: scene.settings.adaptive.map_or(lightdepth::scene::AdaptiveSampling::DEFAULT_MIN_SPP, |a| a.min_spp),
        }),
        Some(t) => return Err(BadInput(format!("--noise-threshold {t}: expected a finite number >= 0 (0 turns adaptive sampling off)")).into()),
    };
    // Both outputs are checked before the render rather than found unwritable after it, and
    // after every input check, so that bad input creates no output folder.
    film::check_writable(&a.output)?;
    film::check_writable(&a.output.with_extension("png"))?;
    let state = a.resume.then(|| a.output.with_extension("resume"));
    if let Some(s) = &state {
        film::check_writable(s)?;
    }
    let interrupt = interrupt_flag()?;
    let req = RenderRequest {
        camera,
        width,
        height,
        region,
        spp: scene.settings.spp,
        seed: scene.settings.seed,
        sampler: scene.settings.sampler,
        passes: a.passes.unwrap_or(scene.settings.passes),
        adaptive,
        filter: film::FilterSampler::for_filter(&scene.settings.filter),
        time_limit: a.common.time_limit,
        interrupt: Some(interrupt.clone()),
        progress: !a.common.quiet,
        cryptomatte: scene.settings.cryptomatte,
        light_passes: scene.settings.light_passes,
    };
    let provenance = state.as_ref().map(|_| {
        let engine = match a.common.accel {
            AccelKind::Embree => accel::embree::resume_label(accel::embree::EmbreeIsa::from_env().ok()),
            AccelKind::Bvh => "bvh".to_string(),
        };
        lightdepth::resume::provenance(&scene, map.as_ref(), &req, &named_camera.name, lighting, &engine)
    });
    let start = match (&state, &provenance) {
        (Some(path), Some(now)) => match lightdepth::resume::read(path).map_err(|e| BadInput(e.to_string()))? {
            Some(saved) => {
                let start = saved.check(now, req.spp, path).map_err(|e| BadInput(e.to_string()))?;
                if !a.common.quiet {
                    let (min, max) = start.film.sample_range();
                    say!("lightdepth: going on from {}: {min}..{max} samples per pixel", path.display());
                }
                Some(start)
            }
            None => {
                if !a.common.quiet {
                    say!("lightdepth: no {} yet: starting afresh", path.display());
                }
                None
            }
        },
        _ => None,
    };
    let inputs = engine_inputs(&scene, lighting);
    let pool = accel::thread_pool(a.common.threads)?;
    let outputs = Outputs {
        args: &a,
        scene: &scene,
        camera: &named_camera.name,
        lighting,
        passes: req.passes,
        resume: state.as_deref().zip(provenance.as_ref()),
        ids: scene.settings.cryptomatte.then(|| lightdepth::cryptomatte::Names::of(&scene)),
        half: scene.settings.half_float,
        compression: scene.settings.exr_compression,
    };
    let mut checkpoint = |film: &Film, rays: &[u32]| match write_outputs(&outputs, film, rays, ", checkpoint") {
        Ok(wrote) if !a.common.quiet && !std::io::stderr().is_terminal() => say!("lightdepth: checkpoint: wrote {wrote}"),
        Ok(_) => {}
        // The render goes on: its outcome is written at the end as usual.
        Err(e) => say!("lightdepth: warning: checkpoint not written: {e:#}"),
    };
    let checkpoints = a.checkpoint.map(|every| lightdepth::render::Checkpoints { every, write: &mut checkpoint });
    let job = Job { scene: &scene, map: map.as_ref(), opts: Options::from_settings(&scene.settings, lighting), req, start, checkpoints };
    let outcome = pool.install(|| with_engine(a.common.accel, &inputs, job))?;
    print_summary(&outcome, a.common.quiet);
    if let Some(o) = nothing_to_keep(&outcome, &a.output)? {
        return Ok(o);
    }
    let stopped = if outcome.interrupted {
        ", interrupted"
    } else if outcome.stopped_early {
        ", stopped by the time limit"
    } else {
        ""
    };
    let wrote = write_outputs(&outputs, &outcome.film, &outcome.rays, stopped)?;
    if !a.common.quiet {
        say!("lightdepth: wrote {wrote}");
    }
    Ok(if outcome.interrupted { Outcome::Interrupted } else { Outcome::Done })
}

fn cmd_capture(a: CaptureArgs) -> Result<Outcome> {
    let mut scene = load_scene(&a.scene)?;
    if a.without_synthetic {
        scene.meshes.retain(|m| m.class != PrimClass::Synthetic);
    }
    if let Some(seed) = a.common.seed {
        scene.settings.seed = seed;
    }
    let spp = a.common.spp.unwrap_or(scene.settings.spp);
    let (width, height) = a.size;
    // The map holds RGBA (depth in A): the beauty pass's channels.
    check_frame_memory(width, height, width as u64 * height as u64, Passes::Beauty, false, false)?;
    film::check_writable(&a.output)?;
    // The map convention itself: light space = world axes, Z up (see the README).
    let camera = Camera::Equirect { position: a.at, orientation: glam::Quat::IDENTITY, stereo: None };
    let interrupt = interrupt_flag()?;
    let req = RenderRequest {
        camera: &camera,
        width,
        height,
        region: Region::full(width, height),
        spp,
        seed: scene.settings.seed,
        sampler: scene.settings.sampler,
        // The map needs the depth pass.
        passes: Passes::All,
        adaptive: None,
        // Each map pixel integrates its own solid angle only.
        filter: film::FilterSampler::box_filter(),
        time_limit: a.common.time_limit,
        interrupt: Some(interrupt.clone()),
        progress: !a.common.quiet,
        cryptomatte: false,
        light_passes: false,
    };
    let inputs = engine_inputs(&scene, Lighting::Full);
    let pool = accel::thread_pool(a.common.threads)?;
    let job = Job { scene: &scene, map: None, opts: Options::from_settings(&scene.settings, Lighting::Full), req, start: None, checkpoints: None };
    let outcome = pool.install(|| with_engine(a.common.accel, &inputs, job))?;
    print_summary(&outcome, a.common.quiet);
    if let Some(o) = nothing_to_keep(&outcome, &a.output)? {
        return Ok(o);
    }
    let means = outcome.film.means();
    let radiance: Vec<Vec3> = means.iter().map(|p| p.radiance).collect();
    let depth: Vec<f32> = means.iter().map(|p| if p.depth < film::MISS_DEPTH { p.depth } else { f32::INFINITY }).collect();
    // (A capture stopped early keeps what it has, black or not.)
    if !outcome.stopped_early && radiance.iter().all(|c| *c == Vec3::ZERO) {
        bail!(anyhow!(BadInput(format!(
            "{}: the capture at {} is black: the scene has no emitters visible from there",
            a.scene.display(),
            a.at
        ))));
    }
    film::write_map_exr(&a.output, width as usize, height as usize, &radiance, &depth)?;
    if !a.common.quiet {
        say!("lightdepth: wrote {} ({}x{}, depth in A)", a.output.display(), width, height);
    }
    Ok(if outcome.interrupted { Outcome::Interrupted } else { Outcome::Done })
}

fn cmd_stitch(a: StitchArgs) -> Result<Outcome> {
    use lightdepth::stitch;
    let parts = a.parts.iter().map(|p| stitch::read_part(p)).collect::<Result<Vec<_>, _>>()?;
    let joined = stitch::stitch(&parts, a.allow_gaps)?;
    film::check_writable(&a.output)?;
    film::check_writable(&a.output.with_extension("png"))?;
    stitch::write(&joined, &a.output, a.exposure, a.compression.unwrap_or(joined.compression))?;
    let (w, h) = joined.size;
    let gaps = if joined.gaps > 0 { format!(", {} pixels uncovered (written as 0)", joined.gaps) } else { String::new() };
    say!(
        "lightdepth: stitched {} regions into {w}x{h} pixels at ({}, {}) of the {}x{} frame{gaps}: wrote {} and {}",
        parts.len(),
        joined.origin.0,
        joined.origin.1,
        joined.frame.0,
        joined.frame.1,
        a.output.display(),
        a.output.with_extension("png").display()
    );
    Ok(Outcome::Done)
}

fn cmd_compare(a: CompareArgs) -> Result<Outcome> {
    let mask = match (&a.mask, a.region) {
        (Some(m), _) => {
            let (name, invert) = match m.strip_prefix('!') {
                Some(n) => (n.to_string(), true),
                None => (m.clone(), false),
            };
            compare::Mask::Channel { name, threshold: a.threshold, invert }
        }
        (None, Some(r)) => compare::Mask::Region(r.map(|v| v as usize)),
        (None, None) => compare::Mask::All,
    };
    let (m, test, reference) = compare::compare_files(&a.test, &a.reference, &mask)?;
    out!("pixels     {}", m.pixels);
    out!("rmse       {:.6e}", m.rmse);
    out!("relmse     {:.6e}", m.rel_mse);
    out!("mae        {:.6e}", m.mae);
    out!("max        {:.6e}", m.max_error);
    out!("mean       {:.6e} (reference {:.6e})", m.mean_test, m.mean_reference);
    if let Some(png) = &a.error_png {
        let sel = compare::mask_pixels(&test, &reference, &a.reference, &mask)?;
        compare::write_error_png(&test, &reference, &sel, a.error_scale, png)?;
    }
    match a.max_relmse {
        Some(x) if !(m.rel_mse <= x) => {
            say!("lightdepth: relMSE {:.4e} exceeds --max-relmse {x}", m.rel_mse);
            Ok(Outcome::OverThreshold)
        }
        _ => Ok(Outcome::Done),
    }
}

fn cmd_export(a: ExportArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    std::fs::create_dir_all(&a.output).with_context(|| format!("creating {}", a.output.display()))?;
    for (i, m) in scene.meshes.iter().enumerate() {
        let mut bytes = Vec::new();
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment lightdepth mesh '{}'\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n{}{}element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            m.name,
            m.positions.len(),
            if m.normals.is_some() { "property float nx\nproperty float ny\nproperty float nz\n" } else { "" },
            // Texture coordinates as lightdepth (and OBJ, Blender) hold them: v up.
            if m.uvs.is_some() { "property float u\nproperty float v\n" } else { "" },
            m.indices.len()
        );
        bytes.extend_from_slice(header.as_bytes());
        for (j, p) in m.positions.iter().enumerate() {
            for v in p.to_array() {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(n) = &m.normals {
                for v in n[j].to_array() {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
            }
            if let Some(uv) = &m.uvs {
                for v in uv[j].to_array() {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        for t in &m.indices {
            bytes.push(3);
            for v in t {
                bytes.extend_from_slice(&(*v as i32).to_le_bytes());
            }
        }
        let path = a.output.join(format!("mesh_{i:03}.ply"));
        film::write_atomically(&path, |tmp| std::fs::write(tmp, &bytes).map_err(|e| e.to_string()))?;
    }
    let presets: String = lightdepth::material::ConductorPreset::ALL
        .iter()
        .map(|p| {
            let (e, k) = p.eta_k();
            format!("{} {} {} {} {} {} {}\n", p.name(), e.x, e.y, e.z, k.x, k.y, k.z)
        })
        .collect();
    let path = a.output.join("presets.txt");
    film::write_atomically(&path, |tmp| std::fs::write(tmp, presets.as_bytes()).map_err(|e| e.to_string()))?;
    // The default camera as the renderer resolved it (field of view from a focal length, lens
    // radius from an f-number), one `key value…` per line.
    if let Some(c) = scene.cameras.first() {
        use lightdepth::camera::{Camera, FovAxis};
        let v = |v: glam::Vec3| format!("{} {} {}", v.x, v.y, v.z);
        let text = match c.camera {
            Camera::Perspective { position, look_at, up, fov_deg, fov_axis, lens } => {
                let axis = match fov_axis {
                    FovAxis::Vertical => "y",
                    FovAxis::Horizontal => "x",
                    FovAxis::Larger => "larger",
                };
                let lens = lens.map_or(String::new(), |l| format!("aperture_radius {}\nfocus_distance {}\n", l.radius, l.focus_distance));
                format!(
                    "type perspective\nposition {}\nlook_at {}\nup {}\nfov {fov_deg}\nfov_axis {axis}\n{lens}",
                    v(position),
                    v(look_at),
                    v(up)
                )
            }
            other => format!("type {}\nposition {}\n", other.type_name(), v(other.position())),
        };
        let path = a.output.join("camera.txt");
        film::write_atomically(&path, |tmp| std::fs::write(tmp, text.as_bytes()).map_err(|e| e.to_string()))?;
    }
    Ok(Outcome::Done)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lightdepth::film::{Film, Region};
    use lightdepth::render::RenderOutcome;

    fn outcome(samples: u32, interrupted: bool) -> RenderOutcome {
        let mut film = Film::new(4, 4, Region::full(4, 4));
        film.pixels[5].samples = samples;
        RenderOutcome { film, stopped_early: interrupted, interrupted, elapsed: Duration::ZERO, counters: Default::default(), rays: vec![0; 4] }
    }

    /// Available memory is the lesser of meminfo's figure and what a cgroup limit leaves.
    #[test]
    fn available_memory_takes_the_tighter_of_meminfo_and_the_cgroup() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(available_memory(Some(meminfo), None, None), Some(20_000_000 * 1024));
        assert_eq!(available_memory(Some(meminfo), Some("max\n"), Some("123\n")), Some(20_000_000 * 1024));
        assert_eq!(available_memory(Some(meminfo), Some("8589934592\n"), Some("1073741824\n")), Some(7 << 30));
        assert_eq!(available_memory(None, Some("8589934592\n"), None), Some(8 << 30));
        assert_eq!(available_memory(None, None, None), None);
        assert_eq!(available_memory(Some("garbage"), Some("max"), None), None);
    }

    /// Only a render stopped early without a single sample skips writing; one sample anywhere,
    /// or a render that ran to the end, writes.
    #[test]
    fn only_an_interrupted_render_without_samples_writes_nothing() {
        let out = Path::new("frame.exr");
        assert!(matches!(nothing_to_keep(&outcome(0, true), out), Ok(Some(Outcome::Interrupted))));
        assert!(matches!(nothing_to_keep(&outcome(1, true), out), Ok(None)));
        assert!(matches!(nothing_to_keep(&outcome(0, false), out), Ok(None)));
        // Out of time before the first sample: an error, and nothing written.
        let mut timed_out = outcome(0, false);
        timed_out.stopped_early = true;
        let e = nothing_to_keep(&timed_out, out).unwrap_err().to_string();
        assert!(e.contains("time limit") && e.contains("frame.exr"), "{e}");
    }
}
