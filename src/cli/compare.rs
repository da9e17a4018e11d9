//! `lightdepth compare`: error metrics of a render against a reference, in a mask or region,
//! with a false-colour error image; `--max-relmse` sets the exit status.

use std::path::PathBuf;

use std::io::Write;

use anyhow::{Context, Result};
use clap::Args;

use crate::cli::Outcome;
use crate::cli::args::*;
use crate::output::compare;
use crate::say;

#[derive(Args)]
pub(crate) struct CompareArgs {
    /// The image under test.
    pub(crate) test: PathBuf,
    /// The reference image.
    pub(crate) reference: PathBuf,
    /// Compare only where this channel (e.g. A, shadow.Y) is above --threshold (prefix with ! to invert).
    #[arg(long, value_name = "CHANNEL")]
    pub(crate) mask: Option<String>,
    /// The mask channel's value above which a pixel is compared.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true, value_parser = parse_finite)]
    pub(crate) threshold: f32,
    /// Compare only the pixels [x0, x1) × [y0, y1).
    #[arg(long, value_name = "x0,y0,x1,y1", value_parser = parse_region, conflicts_with = "mask")]
    pub(crate) region: Option<[u32; 4]>,
    /// Write a false-colour PNG of the relative error here.
    #[arg(long, value_name = "PNG", value_parser = parse_png_path)]
    pub(crate) error_png: Option<PathBuf>,
    /// Relative error at which the false colour saturates (> 0).
    #[arg(long, default_value_t = 0.5, value_parser = parse_positive)]
    pub(crate) error_scale: f32,
    /// Exit with status 1 if the relative MSE exceeds this (>= 0).
    #[arg(long, value_name = "X", value_parser = parse_non_negative)]
    pub(crate) max_relmse: Option<f64>,
}

pub(crate) fn run(a: CompareArgs) -> Result<Outcome> {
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
    // The metrics are this command's output: unlike progress messages, failing to write them
    // (a full disk, a closed pipe) is an error (exit 3), not something to drop.
    let text = format!(
        "pixels     {}\nrmse       {:.6e}\nrelmse     {:.6e}\nmae        {:.6e}\nmax        {:.6e}\nmean       {:.6e} (reference {:.6e})\n",
        m.pixels, m.rmse, m.rel_mse, m.mae, m.max_error, m.mean_test, m.mean_reference
    );
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
        .context("cannot write the metrics to standard output")?;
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
