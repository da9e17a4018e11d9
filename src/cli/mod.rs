//! The `lightdepth` command line: argument parsing, one module per command, and the mapping of
//! errors to exit statuses. The binary's `main` calls [`main`].
//!
//! Exit statuses: 0 success, 1 a comparison over `--max-relmse`, 2 bad input (command line,
//! scene, map, mesh: the message names the file, the field and what was expected), 3 render or
//! output failure, 130 interrupted (the image converged so far has been written).

mod args;
mod capture;
mod compare;
mod depth;
mod export;
mod farm;
mod fit;
mod frames;
mod memory;
mod overlay;
mod render;
mod stitch;

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use crate::accel::{EngineFn, RayEngine};
use crate::map::LightDepthMap;
use crate::method::integrator::{Integrator, Options, RoomTables};
use crate::render::{Checkpoints, RenderOutcome, RenderRequest, Start, render_with_checkpoints};
use crate::say;
use crate::scene::Scene;

use capture::CaptureArgs;
use compare::CompareArgs;
use depth::DepthArgs;
use export::ExportArgs;
use farm::FarmArgs;
use fit::FitArgs;
use overlay::OverlayArgs;
use render::RenderArgs;
use stitch::StitchArgs;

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
pub(crate) const EXIT_STATUS: &str = "Exit status: 0 success, 1 comparison over --max-relmse, 2 bad input (the message names the \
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
    /// Write a shot as render-farm jobs: Slurm job arrays (a task per frame, or per tile of a
    /// frame with a dependent task per frame that stitches them) with the script that submits
    /// them, and the same shot as an Open Job Description template.
    #[command(after_help = EXIT_STATUS)]
    Farm(FarmArgs),
    /// A photographed panorama's depth from the modelled room (the [map]'s environment and
    /// support meshes), written as a light-depth map EXR (RGBA, depth in A).
    #[command(after_help = EXIT_STATUS)]
    Depth(DepthArgs),
    /// Draw the modelled meshes' outlines over the panorama (or a camera's view of it) as a PNG,
    /// to see whether the model lines up with the photograph.
    #[command(after_help = EXIT_STATUS)]
    Overlay(OverlayArgs),
    /// Fit the [map]'s rotation and origin to panorama pixels of known model points (a CSV of
    /// x, y, X, Y, Z); prints the [map] values and the residual in pixels.
    #[command(after_help = EXIT_STATUS)]
    Fit(FitArgs),
}

/// Errors that stand for bad input rather than a failing render.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub(crate) struct BadInput(pub(crate) String);

/// How a command ended, when it did not fail.
#[derive(Debug)]
pub(crate) enum Outcome {
    Done,
    Interrupted,
    /// A comparison above its threshold.
    OverThreshold,
}

/// Run the command line: parse the arguments, run the command, and turn its outcome into the
/// exit status.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // The Embree version is the library's own answer, asked only when it is wanted.
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayVersion => {
            println!(
                "lightdepth {}\nray engines: {}; pure-Rust BVH",
                env!("CARGO_PKG_VERSION"),
                crate::accel::embree::version_report()
            );
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Capture(a) => capture::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Stitch(a) => stitch::run(a),
        Command::Farm(a) => farm::run(a),
        Command::ExportMeshes(a) => export::run(a),
        Command::Depth(a) => depth::run(a),
        Command::Overlay(a) => overlay::run(a),
        Command::Fit(a) => fit::run(a),
    };
    match result {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::Interrupted) => ExitCode::from(130),
        Ok(Outcome::OverThreshold) => ExitCode::from(1),
        Err(e) => {
            say!("lightdepth: error: {e:#}");
            let bad_input = e.chain().any(|c| {
                c.is::<BadInput>()
                    || c.is::<crate::scene::SceneError>()
                    || c.is::<crate::map::MapError>()
                    || c.downcast_ref::<crate::accel::AccelError>()
                        .is_some_and(|e| matches!(e, crate::accel::AccelError::BadSetting { .. }))
                    || c.downcast_ref::<crate::output::compare::CompareError>()
                        .is_some_and(|e| !matches!(e, crate::output::compare::CompareError::Write(_)))
                    // No denoiser in this build, or frames it cannot take; a failing one is exit 3.
                    || c.downcast_ref::<crate::image::denoise::DenoiseError>()
                        .is_some_and(|e| !matches!(e, crate::image::denoise::DenoiseError::Failed { .. }))
                    || c.downcast_ref::<crate::output::stitch::StitchError>()
                        .is_some_and(|e| !matches!(e, crate::output::stitch::StitchError::Write(_)))
            });
            ExitCode::from(if bad_input { 2 } else { 3 })
        }
    }
}

pub(crate) fn load_scene(path: &Path) -> Result<Scene> {
    Ok(Scene::load(path)?)
}

/// The depth a calibration command loads a scene's panorama with.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum PanoramaDepth {
    /// None: only the radiance and its placement (`overlay`, `fit`).
    Ignored,
    /// From the modelled meshes, with the file's radiance as it is, without the scene's
    /// `intensity` (`depth`).
    FromMeshes,
}

/// A scene's `[map]` spec, set for `depth`, and the panorama it loads; a scene without `[map]`
/// is bad input, the message ending with `why` a panorama is needed.
pub(crate) fn load_panorama(
    scene: &Scene,
    depth: PanoramaDepth,
    why: &str,
) -> Result<(crate::map::MapSpec, crate::map::LightDepthMap)> {
    let Some(spec) = &scene.map else {
        return Err(BadInput(format!("{}: no [map] table: {why}", scene.path.display())).into());
    };
    let mut spec = spec.clone();
    spec.depth = None;
    match depth {
        PanoramaDepth::Ignored => {
            spec.from_meshes = false;
            spec.depth_channel = Some("none".into());
        }
        PanoramaDepth::FromMeshes => {
            spec.intensity = 1.0;
            spec.from_meshes = true;
            spec.depth_channel = None;
        }
    }
    let map = crate::map::LightDepthMap::load(&spec, scene.base_dir())
        .map_err(|error| crate::scene::SceneError::Map { file: scene.path.clone(), error })?;
    Ok((spec, map))
}

pub(crate) fn interrupt_flag() -> Result<Arc<AtomicBool>> {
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
                    let _held = crate::output::atomic::remove_pending_temporaries();
                    // `_exit`: no atexit handlers or C++ static destructors (Embree's, TBB's)
                    // run while worker threads are still inside them.
                    signal_hook::low_level::exit(130);
                }
            }
        })
        .context("starting the signal thread")?;
    Ok(flag)
}

/// A render through [`crate::accel::with_engine`]: the integrator over the engine it builds.
pub(crate) struct Job<'a> {
    pub(crate) scene: &'a Scene,
    pub(crate) map: Option<&'a LightDepthMap>,
    pub(crate) opts: Options,
    pub(crate) req: RenderRequest<'a>,
    pub(crate) start: Option<Start>,
    pub(crate) checkpoints: Option<Checkpoints<'a>>,
    /// The map's tables of the modelled room, built once ([`RoomTablesJob`]); `None`: built here.
    pub(crate) tables: Option<RoomTables>,
}

/// The map's tables of the modelled room ([`RoomTables`]), through an engine built from
/// [`Scene::room_inputs`]: the same for every frame of a shot, wherever its objects move.
pub(crate) struct RoomTablesJob<'a> {
    pub(crate) scene: &'a Scene,
    pub(crate) map: Option<&'a LightDepthMap>,
    pub(crate) opts: Options,
}

impl EngineFn<RoomTables> for RoomTablesJob<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> RoomTables {
        Integrator::new(engine, self.scene, self.map, self.opts).room_tables()
    }
}

impl EngineFn<RenderOutcome> for Job<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> RenderOutcome {
        if let Some(w) = self.map.and_then(LightDepthMap::warning) {
            say!("lightdepth: warning: {w}");
        }
        // The unseen pass's march only where the film keeps it.
        let opts = Options { unseen_pass: self.req.passes == crate::scene::Passes::All, ..self.opts };
        let integrator = Integrator::with_tables(engine, self.scene, self.map, opts, self.tables);
        if let Some(w) = integrator.map_depth_warning() {
            say!("lightdepth: warning: {w}");
        }
        render_with_checkpoints(&integrator, &self.req, self.start, self.checkpoints)
    }
}

/// A render stopped (interrupted, or out of time) before it took a single sample has nothing to
/// keep: it writes nothing, since a black image would replace the file a previous render left at
/// `output`. Interrupted, it exits as interrupted; out of time, it is an error (exit 3).
pub(crate) fn nothing_to_keep(o: &RenderOutcome, output: &Path) -> Result<Option<Outcome>> {
    if !o.stopped_early || o.film.pixels.iter().any(|p| p.samples > 0) {
        return Ok(None);
    }
    if o.interrupted {
        say!("lightdepth: interrupted before the first sample: nothing written ({} left as it was)", output.display());
        return Ok(Some(Outcome::Interrupted));
    }
    bail!("the time limit ran out before the first sample: nothing written ({} left as it was)", output.display())
}

/// The render's time, samples and ray rate on stderr (unless `quiet`).
pub(crate) fn print_summary(o: &RenderOutcome, quiet: bool) {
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
        if o.counters.non_finite > 0 {
            format!(", {} non-finite contributions dropped", o.counters.non_finite)
        } else {
            String::new()
        }
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::film::{Film, Region};
    use std::time::Duration;

    fn outcome(samples: u32, interrupted: bool) -> RenderOutcome {
        let mut film = Film::new(4, 4, Region::full(4, 4));
        film.pixels[5].samples = samples;
        RenderOutcome {
            film,
            stopped_early: interrupted,
            interrupted,
            elapsed: Duration::ZERO,
            counters: Default::default(),
            rays: vec![0; 4],
        }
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
