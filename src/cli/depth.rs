//! `lightdepth depth`: a photographed panorama's depth from the modelled room, written as a
//! light-depth map (RGBA float, radial depth in A) for reuse.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::accel::{self, AccelKind};
use crate::cli::args::*;
use crate::cli::{Outcome, PanoramaDepth, load_panorama, load_scene};
use crate::output::{atomic, exr};
use crate::say;

#[derive(Args)]
pub(crate) struct DepthArgs {
    /// The scene file: its [map] (the panorama and its placement) and the room's environment
    /// and support meshes.
    pub(crate) scene: PathBuf,
    /// Output map EXR (RGBA float, radial depth in A, 0 where no mesh is seen).
    #[arg(short, long, value_parser = parse_exr_path)]
    pub(crate) output: PathBuf,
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

pub(crate) fn run(a: DepthArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    // The file's radiance as it is (the scene that reads the result applies its own intensity),
    // whatever the scene's depth.
    let (_, map) = load_panorama(&scene, PanoramaDepth::FromMeshes, "the depth is computed for its panorama")?;
    if let Some(w) = map.warning() {
        say!("lightdepth: warning: {w}");
    }
    atomic::check_writable(&a.output)?;
    let pool = accel::thread_pool(a.threads)?;
    let start = std::time::Instant::now();
    let depth = pool.install(|| scene.depth_from_meshes(&map, a.accel))?;
    let (w, h) = (map.width(), map.height());
    let z: Vec<f32> = depth.iter().map(|p| p.depth).collect();
    exr::write_map_exr(&a.output, w, h, map.radiance(), &z)?;
    if !a.quiet {
        let seen = depth.iter().filter(|p| p.depth.is_finite()).count();
        let edges = depth.iter().filter(|p| p.depth.is_finite() && p.coverage < 1.0).count();
        say!(
            "lightdepth: wrote {} ({w}x{h}, depth in A) in {:.2} s: {seen} of {} pixels see a modelled mesh \
             ({edges} of them straddle an edge and take the nearest surface), the rest are infinitely far",
            a.output.display(),
            start.elapsed().as_secs_f64(),
            w * h
        );
    }
    Ok(Outcome::Done)
}
