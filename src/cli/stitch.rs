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
}

pub(crate) fn run(a: StitchArgs) -> Result<Outcome> {
    use crate::output::stitch;
    let parts = a.parts.iter().map(|p| stitch::read_part(p)).collect::<Result<Vec<_>, _>>()?;
    let joined = stitch::stitch(&parts, a.allow_gaps)?;
    atomic::check_writable(&a.output)?;
    atomic::check_writable(&a.output.with_extension("png"))?;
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
