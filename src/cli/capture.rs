//! `lightdepth capture`: a modelled room rendered in full lighting as an equirectangular
//! light-depth map (radiance in RGB, radial depth in A).

use std::path::PathBuf;

use anyhow::{Result, anyhow, bail};
use clap::Args;
use glam::Vec3;

use crate::accel;
use crate::cli::args::*;
use crate::cli::memory::check_frame_memory;
use crate::cli::{BadInput, Job, Outcome, interrupt_flag, load_scene, nothing_to_keep, print_summary};
use crate::core::visibility::PrimClass;
use crate::image::film::{self, Region};
use crate::image::filter::FilterSampler;
use crate::method::integrator::Options;
use crate::output::{atomic, exr};
use crate::render::RenderRequest;
use crate::say;
use crate::scene::camera::Camera;
use crate::scene::{Lighting, Passes};

#[derive(Args)]
pub(crate) struct CaptureArgs {
    /// The scene file (TOML) of the modelled room.
    pub(crate) scene: PathBuf,
    /// Capture point (world space).
    #[arg(long, value_name = "x,y,z", value_parser = parse_vec3)]
    pub(crate) at: Vec3,
    /// Map size.
    #[arg(long, value_name = "WxH", default_value = "1024x512", value_parser = parse_size)]
    pub(crate) size: (u32, u32),
    /// Output map EXR (RGBA float, radial depth in A).
    #[arg(short, long, value_parser = parse_exr_path)]
    pub(crate) output: PathBuf,
    /// Leave the synthetic meshes out (capture the empty room).
    #[arg(long)]
    pub(crate) without_synthetic: bool,
    #[command(flatten)]
    pub(crate) common: Common,
}

pub(crate) fn run(a: CaptureArgs) -> Result<Outcome> {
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
    atomic::check_writable(&a.output)?;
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
        filter: FilterSampler::box_filter(),
        time_limit: a.common.time_limit,
        interrupt: Some(interrupt.clone()),
        progress: !a.common.quiet,
        cryptomatte: false,
        light_passes: false,
    };
    let inputs = scene.engine_inputs(Lighting::Full);
    let pool = accel::thread_pool(a.common.threads)?;
    let job = Job {
        scene: &scene,
        map: None,
        opts: Options::from_settings(&scene.settings, Lighting::Full),
        req,
        start: None,
        checkpoints: None,
        tables: None,
    };
    let outcome = pool.install(|| accel::with_engine(a.common.accel, &inputs, job))?;
    print_summary(&outcome, a.common.quiet);
    if let Some(o) = nothing_to_keep(&outcome, &a.output)? {
        return Ok(o);
    }
    let means = outcome.film.means();
    let radiance: Vec<Vec3> = means.iter().map(|p| p.radiance).collect();
    let depth: Vec<f32> =
        means.iter().map(|p| if p.depth < film::MISS_DEPTH { p.depth } else { f32::INFINITY }).collect();
    // (A capture stopped early keeps what it has, black or not.)
    if !outcome.stopped_early && radiance.iter().all(|c| *c == Vec3::ZERO) {
        bail!(anyhow!(BadInput(format!(
            "{}: the capture at {} is black: the scene has no emitters visible from there",
            a.scene.display(),
            a.at
        ))));
    }
    exr::write_map_exr(&a.output, width as usize, height as usize, &radiance, &depth)?;
    if !a.common.quiet {
        say!("lightdepth: wrote {} ({}x{}, depth in A)", a.output.display(), width, height);
    }
    Ok(if outcome.interrupted { Outcome::Interrupted } else { Outcome::Done })
}
