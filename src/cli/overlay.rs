//! `lightdepth overlay`: the modelled meshes' outlines drawn over the panorama, or over a
//! camera's view of it, as a PNG: whether the model lines up with the photograph, at a glance.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::accel::{self, AccelKind};
use crate::cli::args::*;
use crate::cli::{Outcome, PanoramaDepth, load_panorama, load_scene};
use crate::output::{atomic, png};
use crate::say;
use crate::scene::Lighting;
use crate::scene::model_view::OutlineJob;

#[derive(Args)]
pub(crate) struct OverlayArgs {
    /// The scene file: its [map] and meshes.
    pub(crate) scene: PathBuf,
    /// Output PNG.
    #[arg(short, long, value_parser = parse_png_path)]
    pub(crate) output: PathBuf,
    /// Draw over this camera's view instead of the panorama.
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// Size of the camera view (default: the scene's [render] width and height); the panorama
    /// is drawn at its own size.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub(crate) size: Option<(u32, u32)>,
    /// Exposure in stops over the automatic one (the photograph's median at mid-grey).
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_exposure)]
    pub(crate) exposure: f32,
    /// Ray engine: embree (Intel Embree) or bvh (the pure-Rust BVH).
    #[arg(long, value_name = "embree|bvh", default_value = "embree", value_parser = parse_accel)]
    pub(crate) accel: AccelKind,
    /// Worker threads (0 = all cores; at most 1024).
    #[arg(long, default_value_t = 0, value_parser = parse_threads)]
    pub(crate) threads: usize,
    /// No summary line.
    #[arg(long, short)]
    pub(crate) quiet: bool,
}

pub(crate) fn run(a: OverlayArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    // Only the panorama and its placement are drawn: no depth is read or computed.
    let (_, map) = load_panorama(&scene, PanoramaDepth::Ignored, "there is no panorama to draw over")?;
    let camera = match &a.camera {
        None => None,
        Some(name) => {
            let c = &scene.camera(Some(name))?.camera;
            let (w, h) = a.size.unwrap_or((scene.settings.width, scene.settings.height));
            Some((c, w as usize, h as usize))
        }
    };
    atomic::check_writable(&a.output)?;
    let inputs = scene.engine_inputs(Lighting::LightDepth);
    let pool = accel::thread_pool(a.threads)?;
    let job = OutlineJob { scene: &scene, map: &map, camera };
    let outline = pool.install(|| accel::with_engine(a.accel, &inputs, job))?;
    png::write_outline_png(&a.output, &outline, a.exposure)?;
    if !a.quiet {
        let lines = outline.edge.iter().filter(|e| e.is_some()).count();
        say!(
            "lightdepth: wrote {} ({}x{}, {lines} outline pixels: environment cyan, support yellow, synthetic magenta)",
            a.output.display(),
            outline.width,
            outline.height
        );
    }
    Ok(Outcome::Done)
}
