//! `lightdepth fit`: the map's rotation and origin fitted to correspondences between panorama
//! pixels and model points, printed as the `[map]` values to paste, with the residual in pixels.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::cli::{BadInput, Outcome, PanoramaDepth, load_panorama, load_scene};
use crate::map::calibrate::{self, toml_vec3};
use crate::{out, say};

#[derive(Args)]
pub(crate) struct FitArgs {
    /// The scene file: its [map] (the panorama, whose size converts pixels to directions, and
    /// the placement the fit starts from).
    pub(crate) scene: PathBuf,
    /// Correspondences, one per line: x, y (panorama pixel, 0 at the top-left pixel's centre),
    /// then X, Y, Z (the model point, world units).
    pub(crate) points: PathBuf,
}

pub(crate) fn run(a: FitArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    let (spec, map) = load_panorama(&scene, PanoramaDepth::Ignored, "there is no panorama to place")?;
    let bad = |e: calibrate::CalibrationError| BadInput(e.to_string());
    let points = calibrate::read_correspondences(&a.points).map_err(bad)?;
    let fit = calibrate::fit(&points, map.width(), map.height(), &spec.transform, &a.points).map_err(bad)?;
    let (worst, max) = fit
        .residual_px
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(y.1))
        .map(|(i, v)| (points[i].line, *v))
        .unwrap_or((0, 0.0));
    out!(
        "# fitted to {} correspondences of {}: residual {:.3} px RMS, {:.3} px at most (line {worst})",
        points.len(),
        a.points.display(),
        fit.rms_px,
        max
    );
    if points.len() == 3 {
        out!("# three points fit exactly: a fourth and more make the residual a check");
    }
    out!("[map]");
    out!("origin = {}", toml_vec3(fit.origin, 4));
    out!("rotation = {}", toml_vec3(fit.rotation_deg, 3));
    out!("up = \"{}\"", spec.transform.up);
    let o0 = spec.transform.origin.as_dvec3();
    say!(
        "lightdepth: the fit moves the origin by {:.4} and turns the map by {:.3}° from the scene's [map]; per point (line: pixels): {}",
        (fit.origin - o0).length(),
        fit.transform.rotation.angle_between(spec.transform.rotation).to_degrees(),
        points.iter().zip(&fit.residual_px).map(|(c, r)| format!("{}: {r:.2}", c.line)).collect::<Vec<_>>().join(", ")
    );
    Ok(Outcome::Done)
}
