//! `lightdepth render`: a scene to a multi-channel EXR and its PNG preview, with the overrides,
//! resume files and checkpoints the command line offers.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Result;
use clap::Args;

use crate::accel::{self, AccelKind, Engine};
use crate::cli::args::*;
use crate::cli::frames::frame_path;
use crate::cli::memory::check_frame_memory;
use crate::cli::{BadInput, Job, Outcome, interrupt_flag, load_scene, nothing_to_keep, print_summary};
use crate::image::film::{Film, Region};
use crate::image::filter::FilterSampler;
use crate::map::LightDepthMap;
use crate::method::integrator::Options;
use crate::output::{atomic, exr, png};
use crate::render::RenderRequest;
use crate::say;
use crate::scene::camera::Camera;
use crate::scene::{ExrCompression, Lighting, Passes, Scene};

#[derive(Args)]
pub(crate) struct RenderArgs {
    /// The scene file (TOML; see scenes/default.toml).
    pub(crate) scene: PathBuf,
    /// Output EXR (a PNG preview is written beside it).
    #[arg(short, long, default_value = "out/render.exr", value_parser = parse_exr_path)]
    pub(crate) output: PathBuf,
    #[command(flatten)]
    pub(crate) common: Common,
    /// Camera name from the scene file (default: the first).
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// Render only the pixels [x0, x1) × [y0, y1).
    #[arg(long, value_name = "x0,y0,x1,y1", value_parser = parse_region, conflicts_with = "tile")]
    pub(crate) region: Option<[u32; 4]>,
    /// With --tile: the frame cut into COLSxROWS tiles of (nearly) equal size, as a farm renders
    /// it (`lightdepth stitch` joins them).
    #[arg(long, value_name = "COLSxROWS", value_parser = parse_tiles, requires = "tile")]
    pub(crate) tiles: Option<(u32, u32)>,
    /// Render only tile I of --tiles (0 = top left, row by row), as --region would.
    #[arg(long, value_name = "I", requires = "tiles")]
    pub(crate) tile: Option<u32>,
    /// Lighting mode (overrides the scene's): light-depth (the map's positioned lights), directional
    /// (the map as lights at infinity, depth ignored) or full (every mesh as modelled, no map).
    #[arg(long, value_name = "MODE", value_parser = parse_lighting)]
    pub(crate) lighting: Option<Lighting>,
    /// Frame size (overrides the scene's), e.g. 640x360.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub(crate) size: Option<(u32, u32)>,
    /// Passes in the EXR (overrides the scene's): all, or beauty (RGBA only).
    #[arg(long, value_name = "all|beauty", value_parser = parse_passes)]
    pub(crate) passes: Option<Passes>,
    /// Adaptive sampling threshold (overrides the scene's noise_threshold; 0 = off): pixels stop
    /// once their noise is below it, after adaptive_min_spp samples (16).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub(crate) noise_threshold: Option<f32>,
    /// Exposure of the PNG preview in stops (-64 to 64).
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_exposure)]
    pub(crate) exposure: f32,
    /// Keep the film's sums beside the output (OUT.resume) and go on from the ones an earlier
    /// --resume render of the same scene and settings left there: a render stopped early
    /// continues, and one with more --spp adds samples, to the image a single render would give.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Write ID mattes (Cryptomatte layers by mesh and by material name) into the EXR, as
    /// `cryptomatte = true` in [render] does.
    #[arg(long)]
    pub(crate) cryptomatte: bool,
    /// Store the EXR's image passes as 16-bit floats, half the file (depth, sample counts and ID
    /// mattes stay 32-bit; values beyond ±65504 are written as ±65504), as `half_float = true`
    /// in [render] does.
    #[arg(long)]
    pub(crate) half: bool,
    /// Write light passes into the EXR: the beauty split into environment, emission, support,
    /// support_cg and diffuse, specular and transmission light, direct and indirect, which add up
    /// to the beauty (as `light_passes = true` in [render] does).
    #[arg(long)]
    pub(crate) light_passes: bool,
    /// How the EXR's pixels are compressed: none, rle, zips, zip (the default), piz (lossless);
    /// pxr24, b44, b44a, dwaa, dwab (lossy), as `exr_compression` in [render] says.
    #[arg(long, value_name = "NAME", value_parser = parse_compression)]
    pub(crate) compression: Option<ExrCompression>,
    /// Every S seconds (at the end of a pass), write the image so far, and with --resume its
    /// sums, so that a render that is killed (SIGKILL, a crash, a lost machine) keeps what it
    /// had then. The render waits while they are written.
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = parse_interval)]
    pub(crate) checkpoint: Option<Duration>,
    /// Render frame N of the scene's shot: its cameras and meshes where the keys put them at N,
    /// its sampler seed mixed with N (so a frame alone is the same as inside a range). `-o` may
    /// number the file (shot.####.exr).
    #[arg(long, value_name = "N", value_parser = crate::cli::frames::parse_frame, conflicts_with = "frames", allow_negative_numbers = true)]
    pub(crate) frame: Option<i64>,
    /// Render frames FIRST-LAST, or every STEP-th with FIRST-LASTxSTEP (1-240x2), or the scene's
    /// own [animation] frames with "scene"; each to -o with its run of '#' replaced by the frame
    /// number, zero-padded to the run's length (shot.####.exr: shot.0001.exr, ...).
    #[arg(long, value_name = "FIRST-LAST[xSTEP]|scene", allow_hyphen_values = true)]
    pub(crate) frames: Option<String>,
    /// In a shot (--frames, --frame, or an animated scene): leave a frame whose EXR and PNG are
    /// there and complete (not a checkpoint, not interrupted, not stopped by the time limit) as
    /// it is, for restarts.
    #[arg(long)]
    pub(crate) skip_existing: bool,
    /// Denoise the frame with Intel Open Image Denoise as it is written (as `denoise = true` in
    /// [render] does): the beauty, delta, shadow and light passes; the noisy beauty is kept in
    /// noisy.R/G/B. Not with --region: denoise region renders after `stitch --denoise`.
    #[arg(long)]
    pub(crate) denoise: bool,
}

/// How a frame was made, for its EXR's `comments`: scene, camera, lighting, samples, seed,
/// engine, and whether it stopped early.
pub(crate) fn render_notes(
    a: &RenderArgs,
    scene: &Scene,
    camera: &str,
    lighting: Lighting,
    film: &Film,
    stopped: &str,
) -> String {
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

/// Where and how a render's outputs are written.
pub(crate) struct Outputs<'a> {
    args: &'a RenderArgs,
    /// The EXR (the frame's, in a shot); the PNG and the resume file are beside it.
    output: &'a Path,
    /// The frame of the shot, if this is one.
    frame: Option<i64>,
    scene: &'a Scene,
    camera: &'a str,
    lighting: Lighting,
    /// The passes written (the render takes all of them when it is denoised, for the guides).
    passes: Passes,
    /// With `--resume`: the sums' file and what they depend on.
    resume: Option<(&'a Path, &'a crate::output::resume::Provenance)>,
    /// With ID mattes: the names their IDs stand for.
    ids: Option<crate::image::cryptomatte::Names>,
    /// The image passes as 16-bit floats.
    half: bool,
    compression: ExrCompression,
}

/// A frame denoised as it is written: its channels ([`crate::output::denoise`]) and what the
/// EXR's notes say of it.
pub(crate) struct Denoised {
    channels: crate::output::denoise::Channels,
    note: String,
}

/// Denoise the film's image passes.
fn denoise(film: &Film, denoiser: &crate::image::denoise::Denoiser, quiet: bool) -> Result<Denoised> {
    let started = std::time::Instant::now();
    let mut channels = exr::image_channels(film, exr::EXR_CHANNELS.len()).into_iter().collect();
    let (w, h) = (film.region.width() as usize, film.region.height() as usize);
    let note = crate::output::denoise::denoise(&mut channels, w, h, denoiser)?;
    if !quiet {
        say!("lightdepth: denoised in {:.2} s", started.elapsed().as_secs_f64());
    }
    Ok(Denoised { channels, note })
}

/// Write the EXR, its PNG preview and with `--resume` the sums, each through a temporary name;
/// `stopped` ends the EXR's notes (", interrupted" and the like); `denoised` replaces the
/// film's passes it holds. Returns what was written. The three are renamed into place together
/// ([`atomic::write_together`]), so that they always belong to one render.
pub(crate) fn write_outputs(
    o: &Outputs<'_>,
    film: &Film,
    rays: &[u32],
    stopped: &str,
    denoised: Option<&Denoised>,
) -> Result<String> {
    let a = o.args;
    let mut notes = render_notes(a, o.scene, o.camera, o.lighting, film, stopped);
    if let Some(f) = o.frame {
        // After the scene's name, as `scene.toml: frame 12: camera ...`.
        let fps = o.scene.animation.fps;
        notes = notes.replacen(": camera ", &format!(": frame {f} at {fps} fps: camera "), 1);
    }
    if let Some(d) = denoised {
        notes = format!("{notes}; {}", d.note);
    }
    let png = o.output.with_extension("png");
    atomic::write_together(|| {
        let exr = exr::ExrOptions {
            passes: o.passes,
            comments: Some(&notes),
            ids: o.ids.as_ref(),
            half: o.half,
            compression: o.compression,
            denoised: denoised.map(|d| &d.channels),
        };
        exr::write_exr(film, o.output, &exr)?;
        match denoised {
            // The preview shows the denoised beauty.
            Some(d) => {
                let [r, g, b] = ["R", "G", "B"].map(|k| &d.channels[k]);
                let rgb: Vec<glam::Vec3> = (0..r.len()).map(|i| glam::Vec3::new(r[i], g[i], b[i])).collect();
                let reg = film.region;
                png::write_png_rgb(&png, reg.width(), reg.height(), &rgb, a.exposure)?
            }
            None => png::write_png(film, &png, a.exposure)?,
        }
        if let Some((path, p)) = o.resume {
            crate::output::resume::write(path, p, film, rays)?;
        }
        Ok(())
    })?;
    Ok(match o.resume {
        Some((path, _)) => format!("{}, {} and {}", o.output.display(), png.display(), path.display()),
        None => format!("{} and {}", o.output.display(), png.display()),
    })
}

pub(crate) fn run(a: RenderArgs) -> Result<Outcome> {
    // (A shot poses the scene at each frame: `scene` changes between them.)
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
    scene.settings.denoise |= a.denoise;
    if let Some(c) = a.compression {
        scene.settings.exr_compression = c;
    }
    if let Some(m) = scene.settings.exr_compression.refused_with_ids().filter(|_| scene.settings.cryptomatte) {
        return Err(BadInput(format!("{}: {m}", a.scene.display())).into());
    }
    let lighting = a.lighting.unwrap_or(scene.settings.lighting);
    let (width, height) = (scene.settings.width, scene.settings.height);
    let region = match (a.region, a.tiles.zip(a.tile)) {
        (_, Some((tiles, i))) => {
            let [x0, y0, x1, y1] = tile_region(width, height, tiles, i).map_err(BadInput)?;
            Region { x0, y0, x1, y1 }
        }
        (None, None) => Region::full(width, height),
        (Some([x0, y0, x1, y1]), None) => {
            if x1 > width || y1 > height {
                return Err(
                    BadInput(format!("--region {x0},{y0},{x1},{y1} lies outside the {width}x{height} frame")).into()
                );
            }
            Region { x0, y0, x1, y1 }
        }
    };
    let write_passes = a.passes.unwrap_or(scene.settings.passes);
    // A denoised frame is rendered with every pass: the albedo and normal guide the denoiser (the
    // beauty is the same bit for bit), and --passes beauty then writes R G B A and the noisy beauty.
    let passes = if scene.settings.denoise { Passes::All } else { write_passes };
    let denoiser = match scene.settings.denoise {
        false => None,
        // A region cannot see its neighbours: denoised alone, its edges would not match theirs.
        true if region != Region::full(width, height) => {
            return Err(BadInput(format!(
                "--denoise with --region: a region denoised alone does not match its neighbours at the seams; render the \
                 regions without --denoise and join them with `lightdepth stitch --denoise` ({})",
                if a.denoise { "--denoise" } else { "denoise = true in the scene's [render]" }
            ))
            .into());
        }
        true => Some(crate::image::denoise::Denoiser::new(a.common.threads)?),
    };
    check_frame_memory(
        width,
        height,
        region.pixel_count() as u64,
        passes,
        scene.settings.cryptomatte,
        scene.settings.light_passes,
    )?;
    let engine_kind = a.common.accel;
    let mut map = match lighting {
        Lighting::Full => None,
        // (A `depth = "meshes"` map's depth is computed through the engine `--accel` names.)
        Lighting::LightDepth | Lighting::Directional => Some(scene.load_map_with(engine_kind)?.ok_or_else(|| {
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
    let adaptive = match a.noise_threshold {
        None => scene.settings.adaptive,
        Some(0.0) => None,
        Some(t) if t.is_finite() && t > 0.0 => Some(crate::scene::AdaptiveSampling {
            threshold: t,
            min_spp: scene.settings.adaptive.map_or(crate::scene::AdaptiveSampling::DEFAULT_MIN_SPP, |a| a.min_spp),
        }),
        Some(t) => {
            return Err(BadInput(format!(
                "--noise-threshold {t}: expected a finite number >= 0 (0 turns adaptive sampling off)"
            ))
            .into());
        }
    };
    scene.camera(a.camera.as_deref())?;
    let frames = shot_frames(&a, &scene)?;
    // What the map and the room give, built once: the same for a frame alone and in a range.
    let mut tables = {
        let job = crate::cli::RoomTablesJob {
            scene: &scene,
            map: map.as_ref(),
            opts: Options::from_settings(&scene.settings, lighting),
        };
        let inputs = scene.room_inputs(lighting);
        accel::thread_pool(a.common.threads)?.install(|| accel::with_engine(a.common.accel, &inputs, job))?
    };
    // Where the map's pixels lie on no modelled mesh, its depths become a mesh of their own, the
    // scene's last (the same for every frame of a shot).
    if scene.map.as_ref().is_some_and(|s| s.depth_surface)
        && let Some(d) = tables.add_depth_surface(map.as_ref(), lighting)
    {
        if !a.common.quiet {
            say!(
                "lightdepth: the map's depth surface: {} triangles where no mesh is modelled ([map] depth_surface = false turns it off)",
                d.indices.len()
            );
        }
        scene.meshes.push(d.to_mesh());
    }
    let still = Frame {
        tables,
        setup: Setup { lighting, region, passes, write_passes, adaptive, denoiser: denoiser.as_ref() },
        map: map.as_ref(),
        pool: accel::thread_pool(a.common.threads)?,
    };
    let Some(frames) = frames else {
        let inputs = scene.engine_inputs(lighting);
        let engine = still.pool.install(|| Engine::build(a.common.accel, &inputs, &[]))?;
        return render_frame(&a, &scene, &still, &a.output, None, &engine);
    };
    // A shot: every frame's outputs are checked before the first is rendered.
    let jobs: Vec<(i64, PathBuf)> =
        frames.iter().map(|&f| Ok((f, frame_path(&a.output, f).map_err(BadInput)?))).collect::<Result<_>>()?;
    for (_, out) in &jobs {
        atomic::check_writable(out)?;
        atomic::check_writable(&out.with_extension("png"))?;
    }
    let base_seed = scene.settings.seed;
    let started = std::time::Instant::now();
    // One engine for the shot, built at the first frame rendered: a moving camera needs nothing
    // rebuilt, moving meshes only their own trees (the layout is the same for a frame alone).
    let mut moving: Vec<usize> = scene.animation.meshes.iter().map(|m| m.mesh).collect();
    moving.sort_unstable();
    moving.dedup();
    let mut engine: Option<Engine> = None;
    let (mut rendered, mut skipped) = (0usize, 0usize);
    for (i, (f, out)) in jobs.iter().enumerate() {
        if a.skip_existing && frame_is_complete(out) {
            skipped += 1;
            if !a.common.quiet {
                say!("lightdepth: frame {f}: {} is complete, skipped (--skip-existing)", out.display());
            }
            continue;
        }
        scene.pose(*f)?;
        scene.settings.seed = crate::scene::animation::frame_seed(base_seed, *f);
        if !a.common.quiet {
            say!("lightdepth: frame {f} ({} of {}): rendering {}", i + 1, jobs.len(), out.display());
        }
        crate::core::console::set_context(Some(format!("frame {f}")));
        let inputs = scene.engine_inputs(lighting);
        let built = match engine.as_mut() {
            None => engine.insert(still.pool.install(|| Engine::build(a.common.accel, &inputs, &moving))?),
            Some(e) => {
                if !moving.is_empty() {
                    let secs = still.pool.install(|| e.repose(&inputs))?;
                    if !a.common.quiet {
                        say!("lightdepth: {} moving meshes reposed in {:.3} s", moving.len(), secs);
                    }
                }
                e
            }
        };
        let outcome = render_frame(&a, &scene, &still, out, Some(*f), built);
        crate::core::console::set_context(None);
        let outcome = outcome?;
        rendered += 1;
        if matches!(outcome, Outcome::Interrupted) {
            return Ok(outcome);
        }
    }
    if !a.common.quiet && jobs.len() > 1 {
        say!("lightdepth: {rendered} frames rendered, {skipped} skipped, in {:.1} s", started.elapsed().as_secs_f64());
    }
    Ok(Outcome::Done)
}

/// Tile `i` of a `width`×`height` frame cut into `cols`×`rows` tiles, row by row from the top
/// left: `[x0, y0, x1, y1]`, the tiles' edges at the whole pixels below equal shares
/// (⌊k·width/cols⌋).
pub(crate) fn tile_region(width: u32, height: u32, (cols, rows): (u32, u32), i: u32) -> Result<[u32; 4], String> {
    if cols > width || rows > height {
        return Err(format!("--tiles {cols}x{rows}: more tiles than pixels across the {width}x{height} frame"));
    }
    if i >= cols * rows {
        return Err(format!("--tile {i}: the {cols}x{rows} tiles are numbered 0 to {}", cols * rows - 1));
    }
    let (c, r) = ((i % cols) as u64, (i / cols) as u64);
    let edge = |k: u64, n: u32, size: u32| (k * size as u64 / n as u64) as u32;
    Ok([edge(c, cols, width), edge(r, rows, height), edge(c + 1, cols, width), edge(r + 1, rows, height)])
}

/// What every frame of a render shares.
struct Setup<'d> {
    lighting: Lighting,
    region: Region,
    passes: Passes,
    write_passes: Passes,
    adaptive: Option<crate::scene::AdaptiveSampling>,
    denoiser: Option<&'d crate::image::denoise::Denoiser>,
}

/// [`Setup`] and the map, loaded once for a shot.
struct Frame<'d> {
    setup: Setup<'d>,
    tables: crate::method::integrator::RoomTables,
    map: Option<&'d LightDepthMap>,
    /// The pool every ray query runs in.
    pool: rayon::ThreadPool,
}

/// The frames `--frame` and `--frames` name, or the first of an animated scene's shot when
/// neither is given; `None` for a still.
fn shot_frames(a: &RenderArgs, scene: &Scene) -> Result<Option<Vec<i64>>> {
    let named = |output: &Path| crate::cli::frames::has_frame_number(output).map_err(BadInput);
    let frames = match (&a.frames, a.frame) {
        (Some(r), _) => {
            let range = match r.as_str() {
                "scene" => match scene.animation.frames {
                    Some((first, last)) => crate::cli::frames::FrameRange { first, last, step: 1 },
                    None => {
                        return Err(BadInput(format!(
                            "--frames scene: {} has no [animation] frames and no keys to take them from",
                            a.scene.display()
                        ))
                        .into());
                    }
                },
                other => crate::cli::frames::parse_frame_range(other)
                    .map_err(|e| BadInput(format!("--frames {other}: {e}")))?,
            };
            let frames: Vec<i64> = range.frames().collect();
            if frames.len() > 1 && !named(&a.output)? {
                return Err(BadInput(format!(
                    "--frames {r}: -o {} has no '#' for the frame number: write it as, e.g., {}",
                    a.output.display(),
                    a.output.with_extension("####.exr").display()
                ))
                .into());
            }
            Some(frames)
        }
        (None, Some(f)) => Some(vec![f]),
        (None, None) => scene.animation.frames.filter(|_| scene.animation.is_animated()).map(|(first, _)| vec![first]),
    };
    if frames.is_none() && (a.skip_existing || named(&a.output)?) {
        return Err(BadInput(if a.skip_existing {
            "--skip-existing goes with --frames or --frame".to_string()
        } else {
            format!("-o {}: a '#' numbers the frames of --frames or --frame; this is a still", a.output.display())
        })
        .into());
    }
    Ok(frames)
}

/// Is the frame at `exr` complete: its EXR's notes say it is a finished render (not a
/// checkpoint, not interrupted, not stopped early) and its PNG is there? A frame is written
/// through temporary names, so a file under its name is whole; this tells a final frame from
/// a checkpoint of one.
fn frame_is_complete(exr: &Path) -> bool {
    let Some(notes) = exr::read_comments(exr) else { return false };
    let unfinished = [", checkpoint", ", interrupted", ", stopped by the time limit"];
    exr.with_extension("png").is_file() && !unfinished.iter().any(|u| notes.contains(u))
}

/// Render one frame of `scene` as it is posed, to `output` (and its PNG, and its resume file).
fn render_frame(
    a: &RenderArgs,
    scene: &Scene,
    shared: &Frame<'_>,
    output: &Path,
    frame: Option<i64>,
    engine: &Engine,
) -> Result<Outcome> {
    let Setup { lighting, region, passes, write_passes, adaptive, denoiser } = shared.setup;
    let map = shared.map;
    let (width, height) = (scene.settings.width, scene.settings.height);
    let named_camera = scene.camera(a.camera.as_deref())?;
    let camera: &Camera = &named_camera.camera;
    // Both outputs are checked before the render rather than found unwritable after it, and
    // after every input check, so that bad input creates no output folder.
    atomic::check_writable(output)?;
    atomic::check_writable(&output.with_extension("png"))?;
    let state = a.resume.then(|| output.with_extension("resume"));
    if let Some(s) = &state {
        atomic::check_writable(s)?;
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
        passes,
        adaptive,
        filter: FilterSampler::for_filter(&scene.settings.filter),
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
        crate::output::resume::provenance(scene, map, &req, &named_camera.name, lighting, &engine)
    });
    let start = match (&state, &provenance) {
        (Some(path), Some(now)) => match crate::output::resume::read(path).map_err(|e| BadInput(e.to_string()))? {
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
    let outputs = Outputs {
        args: a,
        output,
        frame,
        scene,
        camera: &named_camera.name,
        lighting,
        passes: write_passes,
        resume: state.as_deref().zip(provenance.as_ref()),
        ids: scene.settings.cryptomatte.then(|| crate::image::cryptomatte::Names::of(&scene)),
        half: scene.settings.half_float,
        compression: scene.settings.exr_compression,
    };
    let mut checkpoint = |film: &Film, rays: &[u32]| match write_outputs(&outputs, film, rays, ", checkpoint", None) {
        Ok(wrote) if !a.common.quiet && !std::io::stderr().is_terminal() => {
            say!("lightdepth: checkpoint: wrote {wrote}")
        }
        Ok(_) => {}
        // The render goes on: its outcome is written at the end as usual.
        Err(e) => say!("lightdepth: warning: checkpoint not written: {e:#}"),
    };
    let checkpoints = a.checkpoint.map(|every| crate::render::Checkpoints { every, write: &mut checkpoint });
    let job = Job {
        scene,
        map,
        opts: Options::from_settings(&scene.settings, lighting),
        req,
        start,
        checkpoints,
        tables: Some(shared.tables.clone()),
    };
    let outcome = shared.pool.install(|| engine.run(job));
    print_summary(&outcome, a.common.quiet);
    if let Some(o) = nothing_to_keep(&outcome, output)? {
        return Ok(o);
    }
    let stopped = if outcome.interrupted {
        ", interrupted"
    } else if outcome.stopped_early {
        ", stopped by the time limit"
    } else {
        ""
    };
    let denoised = match denoiser {
        Some(d) => Some(denoise(&outcome.film, d, a.common.quiet)?),
        None => None,
    };
    let wrote = write_outputs(&outputs, &outcome.film, &outcome.rays, stopped, denoised.as_ref())?;
    if !a.common.quiet {
        say!("lightdepth: wrote {wrote}");
    }
    Ok(if outcome.interrupted { Outcome::Interrupted } else { Outcome::Done })
}
