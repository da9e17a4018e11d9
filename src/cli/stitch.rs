//! `lightdepth stitch`: region renders of one frame joined into one EXR and its preview.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::cli::Outcome;
use crate::cli::args::*;
use crate::output::atomic;
use crate::say;
use crate::scene::ExrCompression;

#[derive(Args)]
pub(crate) struct StitchArgs {
    /// The region renders (EXR).
    #[arg(required = true)]
    pub(crate) parts: Vec<PathBuf>,
    /// Output EXR (a PNG preview is written beside it).
    #[arg(short, long, value_parser = parse_exr_path)]
    pub(crate) output: PathBuf,
    /// Write pixels no part covers as 0 instead of stopping.
    #[arg(long)]
    pub(crate) allow_gaps: bool,
    /// Exposure of the PNG preview in stops (-64 to 64).
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_exposure)]
    pub(crate) exposure: f32,
    /// How the EXR's pixels are compressed: none, rle, zips, zip, piz (lossless), pxr24, b44,
    /// b44a, dwaa, dwab (lossy). Default: the parts' own, if they share one, else zip.
    #[arg(long, value_name = "NAME", value_parser = parse_compression)]
    pub(crate) compression: Option<ExrCompression>,
    /// Denoise the joined frame with Intel Open Image Denoise (as `render --denoise` does a
    /// whole frame): the beauty, delta, shadow and light passes; the noisy beauty is kept in
    /// noisy.R/G/B. Regions are denoised here, after stitching, so that there are no seams.
    #[arg(long)]
    pub(crate) denoise: bool,
    /// The frame of a shot whose tiles these are: each run of '#' in the parts' and the
    /// output's file names becomes the frame number, zero-padded to the run's length (as
    /// `render --frame` names its files), so a farm task can name one frame's files by pattern.
    #[arg(long, value_name = "N", value_parser = crate::cli::frames::parse_frame, allow_negative_numbers = true)]
    pub(crate) frame: Option<i64>,
    /// Threads for the denoiser (0 = all cores; at most 1024).
    #[arg(long, default_value_t = 0, value_parser = parse_threads)]
    pub(crate) threads: usize,
}

pub(crate) fn run(mut a: StitchArgs) -> Result<Outcome> {
    use crate::output::stitch;
    if let Some(f) = a.frame {
        let number = |p: &PathBuf| crate::cli::frames::frame_path(p, f).map_err(crate::cli::BadInput);
        a.parts = a.parts.iter().map(number).collect::<Result<_, _>>()?;
        a.output = number(&a.output)?;
    }
    // Before reading the parts: a build without the denoiser says so at once.
    let denoiser = if a.denoise { Some(crate::image::denoise::Denoiser::new(a.threads)?) } else { None };
    let parts = a.parts.iter().map(|p| stitch::read_part(p)).collect::<Result<Vec<_>, _>>()?;
    let mut joined = stitch::stitch(&parts, a.allow_gaps)?;
    atomic::check_writable(&a.output)?;
    atomic::check_writable(&a.output.with_extension("png"))?;
    if let Some(d) = &denoiser {
        let started = std::time::Instant::now();
        let (w, h) = joined.size;
        let note = crate::output::denoise::denoise(&mut joined.channels, w, h, d)?;
        // The noisy beauty is stored as the beauty was.
        for (noisy, name) in crate::output::denoise::NOISY.iter().zip(["R", "G", "B"]) {
            if joined.half.contains(name) {
                joined.half.insert(noisy.to_string());
            }
        }
        joined.comments = format!("{}; {note}", joined.comments);
        say!("lightdepth: denoised in {:.2} s", started.elapsed().as_secs_f64());
    }
    stitch::write(&joined, &a.output, a.exposure, a.compression.unwrap_or(joined.compression))?;
    let (w, h) = joined.size;
    let gaps =
        if joined.gaps > 0 { format!(", {} pixels uncovered (written as 0)", joined.gaps) } else { String::new() };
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
