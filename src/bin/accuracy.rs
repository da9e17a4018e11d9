//! `make accuracy`: the method's error against a full ground-truth render, and what accuracy costs
//! in time.
//!
//! On the validation scene (`scenes/validation/room.toml`) this captures the empty room's
//! light-depth map, renders a high-spp ground truth (full mode) once, then renders an spp ladder
//! (1, 2, 4, … samples per pixel) for each configuration — light-depth against the directional
//! baseline, the three support estimators (eq3, ratio, control variate), Embree against the
//! pure-Rust BVH — and measures each frame's error against the truth and its render time. It
//! writes `accuracy.csv`, `accuracy.svg` (log-log error against time, one series per
//! configuration) and `summary.md` (the figures derived from the curves) to the output folder.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use glam::{Quat, Vec3};

use lightdepth::accel::{self, AccelKind, RayEngine};
use lightdepth::core::visibility::PrimClass;
use lightdepth::image::film::{Film, Region};
use lightdepth::image::filter::FilterSampler;
use lightdepth::map::{LightDepthMap, MapTransform};
use lightdepth::method::integrator::{Integrator, Options};
use lightdepth::output::compare::{Metrics, metrics};
use lightdepth::output::exr;
use lightdepth::render::{RenderRequest, render};
use lightdepth::scene::camera::Camera;
use lightdepth::scene::{Lighting, Passes, Scene, SupportEstimator};

#[derive(Parser)]
#[command(name = "accuracy", about = "Error of the light-depth method against ground truth, and its cost in time")]
struct Args {
    /// The validation scene.
    #[arg(long, default_value = "scenes/validation/room.toml")]
    scene: PathBuf,
    /// Camera of the scene to measure from.
    #[arg(long, default_value = "displaced")]
    camera: String,
    /// Frame size.
    #[arg(long, default_value = "128x96", value_parser = parse_size)]
    size: (u32, u32),
    /// Top of the spp ladder (a power of two).
    #[arg(long, default_value_t = 1024)]
    max_spp: u32,
    /// Samples per pixel of the ground truth.
    #[arg(long, default_value_t = 8192)]
    truth_spp: u32,
    /// Map size and samples per pixel of the capture.
    #[arg(long, default_value = "256x128", value_parser = parse_size)]
    map_size: (u32, u32),
    #[arg(long, default_value_t = 256)]
    map_spp: u32,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Output folder.
    #[arg(short, long, default_value = "out/accuracy")]
    output: PathBuf,
    /// Render nothing: re-plot and re-summarize an accuracy.csv written earlier.
    #[arg(long, value_name = "CSV")]
    from_csv: Option<PathBuf>,
}

/// Rows of an accuracy.csv (the columns this program writes).
fn read_csv(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || anyhow::anyhow!("{}:{}: not an accuracy.csv row", path.display(), i + 1);
        if f.len() < 13 {
            return Err(bad());
        }
        let config = CONFIGS.iter().find(|c| c.name == f[0]).ok_or_else(bad)?.name;
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad());
        let m = Metrics {
            pixels: 0,
            rel_mse: num(7)?,
            rmse: num(8)?,
            mae: num(9)?,
            max_error: num(10)?,
            mean_test: num(11)?,
            mean_reference: num(12)?,
        };
        rows.push(Row { config, spp: f[4].parse().map_err(|_| bad())?, seconds: num(5)?, wall: num(6)?, m });
    }
    Ok(rows)
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let v: Vec<u32> = s
        .split('x')
        .map(|p| p.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected WxH, got '{s}'"))?;
    match v[..] {
        [w, h] if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!("expected WxH, got '{s}'")),
    }
}

/// One measured configuration.
#[derive(Clone, Copy)]
struct Config {
    name: &'static str,
    lighting: Lighting,
    estimator: SupportEstimator,
    accel: AccelKind,
    /// The surface patch model (`light_patches = "surface"`) rather than the facing one (docs/method.md §5).
    surface: bool,
}

const CONFIGS: [Config; 6] = [
    Config {
        name: "light-depth",
        lighting: Lighting::LightDepth,
        estimator: SupportEstimator::ControlVariate,
        accel: AccelKind::Embree,
        surface: true,
    },
    Config {
        name: "directional",
        lighting: Lighting::Directional,
        estimator: SupportEstimator::ControlVariate,
        accel: AccelKind::Embree,
        surface: true,
    },
    Config {
        name: "light-depth eq3",
        lighting: Lighting::LightDepth,
        estimator: SupportEstimator::Eq3,
        accel: AccelKind::Embree,
        surface: true,
    },
    Config {
        name: "light-depth ratio",
        lighting: Lighting::LightDepth,
        estimator: SupportEstimator::Ratio,
        accel: AccelKind::Embree,
        surface: true,
    },
    Config {
        name: "light-depth facing",
        lighting: Lighting::LightDepth,
        estimator: SupportEstimator::ControlVariate,
        accel: AccelKind::Embree,
        surface: false,
    },
    Config {
        name: "light-depth BVH",
        lighting: Lighting::LightDepth,
        estimator: SupportEstimator::ControlVariate,
        accel: AccelKind::Bvh,
        surface: true,
    },
];

/// A row of the CSV.
#[derive(Clone)]
struct Row {
    config: &'static str,
    spp: u32,
    /// CPU time of the frame (all threads), the measure the figures use: unlike wall time it
    /// does not grow when other processes share the cores.
    seconds: f64,
    wall: f64,
    m: Metrics,
}

/// CPU time (user + system, all threads) this process has used so far, in seconds, from
/// /proc/self/stat (Linux); None elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn options(scene: &Scene, lighting: Lighting, estimator: SupportEstimator) -> Options {
    Options { support_estimator: estimator, ..Options::from_settings(&scene.settings, lighting) }
}

/// Render one frame; the time covers the integrator's set-up (E0 cache, support texels) and the
/// render, not the engine build.
#[allow(clippy::too_many_arguments)] // one call site per lighting mode, each naming every input
fn frame<E: RayEngine>(
    engine: &E,
    scene: &Scene,
    map: Option<&LightDepthMap>,
    opts: Options,
    camera: &Camera,
    (width, height): (u32, u32),
    spp: u32,
    filter: FilterSampler,
) -> (Film, f64, f64) {
    let start = Instant::now();
    let cpu0 = cpu_seconds();
    let integrator = Integrator::new(engine, scene, map, opts);
    let req = RenderRequest {
        camera,
        width,
        height,
        region: Region::full(width, height),
        spp,
        seed: scene.settings.seed,
        sampler: scene.settings.sampler,
        passes: Passes::All,
        adaptive: None,
        filter,
        time_limit: None,
        interrupt: None,
        progress: false,
        cryptomatte: false,
        light_passes: false,
    };
    let out = render(&integrator, &req);
    if out.counters.non_finite > 0 {
        eprintln!("accuracy: warning: {} non-finite contributions dropped", out.counters.non_finite);
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a).max(0.01),
        _ => wall,
    };
    (out.film, cpu, wall)
}

/// One configuration's ladder of frames, on whichever engine [`accel::with_engine`] builds;
/// `each` gets every rung's (spp, film, CPU seconds, wall seconds) as it is rendered.
struct Ladder<'a> {
    scene: &'a Scene,
    map: &'a LightDepthMap,
    opts: Options,
    camera: &'a Camera,
    size: (u32, u32),
    rungs: &'a [u32],
    filter: &'a FilterSampler,
    each: &'a mut (dyn FnMut(u32, Film, f64, f64) -> Result<()> + Send),
}

impl accel::EngineFn<Result<()>> for Ladder<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> Result<()> {
        for &spp in self.rungs {
            let (film, secs, wall) =
                frame(engine, self.scene, Some(self.map), self.opts, self.camera, self.size, spp, self.filter.clone());
            (self.each)(spp, film, secs, wall)?;
        }
        Ok(())
    }
}

fn rgb(film: &Film) -> Vec<Vec3> {
    film.means().iter().map(|p| p.radiance).collect()
}

/// The empty room's light-depth map, as `lightdepth capture --without-synthetic` makes it.
fn capture(scene: &Scene, at: Vec3, size: (u32, u32), spp: u32) -> Result<LightDepthMap> {
    let mut room = scene.clone();
    room.meshes.retain(|m| m.class != PrimClass::Synthetic);
    let inputs = room.engine_inputs(Lighting::Full);
    let engine = accel::EmbreeEngine::new(&inputs)?;
    let camera = Camera::Equirect { position: at, orientation: Quat::IDENTITY, stereo: None };
    let opts = options(&room, Lighting::Full, SupportEstimator::default());
    let (film, _, _) = frame(&engine, &room, None, opts, &camera, size, spp, FilterSampler::box_filter());
    let means = film.means();
    let radiance: Vec<Vec3> = means.iter().map(|p| p.radiance).collect();
    let depth: Vec<f32> = means
        .iter()
        .map(|p| if p.depth < lightdepth::image::film::MISS_DEPTH { p.depth } else { f32::INFINITY })
        .collect();
    Ok(LightDepthMap::from_pixels(size.0 as usize, size.1 as usize, radiance, Some(depth), MapTransform::at(at), None)?)
}

fn main() -> Result<()> {
    let a = Args::parse();
    if !a.max_spp.is_power_of_two() {
        bail!("--max-spp must be a power of two");
    }
    let t0 = Instant::now();
    if let Some(csv) = &a.from_csv {
        let rows = read_csv(csv)?;
        std::fs::create_dir_all(&a.output).with_context(|| format!("creating {}", a.output.display()))?;
        let threads =
            if a.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { a.threads };
        plot(&rows, &a.output.join("accuracy.svg"), &a, threads)?;
        let summary = summarize(&rows, &a, threads, f64::NAN, f64::NAN, f64::NAN);
        std::fs::write(a.output.join("summary.md"), &summary)?;
        print!("{summary}");
        return Ok(());
    }
    let scene = Scene::load(&a.scene)?;
    let at =
        scene.map.as_ref().context("the validation scene needs a [map] origin (the capture point)")?.transform.origin;
    let camera = scene.camera(Some(&a.camera))?.camera;
    let filter = FilterSampler::for_filter(&scene.settings.filter);
    let pool = accel::thread_pool(a.threads)?;
    let threads = pool.current_num_threads();
    std::fs::create_dir_all(&a.output).with_context(|| format!("creating {}", a.output.display()))?;

    let (map, map_s) = pool.install(|| {
        let s = Instant::now();
        capture(&scene, at, a.map_size, a.map_spp).map(|m| (m, s.elapsed().as_secs_f64()))
    })?;
    eprintln!(
        "accuracy: captured the {}x{} map at {at} ({} spp) in {map_s:.1} s",
        a.map_size.0, a.map_size.1, a.map_spp
    );
    // Leave the map where the scene's [map] expects it, so the CLI commands of its header work.
    if let Some(spec) = &scene.map {
        let path = scene.base_dir().join(&spec.radiance);
        let (w, h) = (map.width(), map.height());
        let depth: Vec<f32> =
            (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| map.texel(x, y).depth).collect();
        if let Err(e) = exr::write_map_exr(&path, w, h, map.radiance(), &depth) {
            eprintln!("accuracy: could not write the map to {}: {e}", path.display());
        }
    }
    let mut dir_map = map.clone();
    dir_map.make_directional();

    let (truth, truth_s, _) = pool.install(|| -> Result<_> {
        let inputs = scene.engine_inputs(Lighting::Full);
        let engine = accel::EmbreeEngine::new(&inputs)?;
        let opts = options(&scene, Lighting::Full, SupportEstimator::default());
        Ok(frame(&engine, &scene, None, opts, &camera, a.size, a.truth_spp, filter.clone()))
    })?;
    eprintln!("accuracy: ground truth {}x{} at {} spp in {truth_s:.1} s", a.size.0, a.size.1, a.truth_spp);
    exr::write_exr(&truth, &a.output.join("truth.exr"), &exr::ExrOptions::default())?;
    let truth_rgb = rgb(&truth);
    let all = vec![true; truth_rgb.len()];

    let ladder: Vec<u32> = (0..=a.max_spp.trailing_zeros()).map(|k| 1u32 << k).collect();
    let mut rows: Vec<Row> = Vec::new();
    for c in CONFIGS {
        let m = if c.lighting == Lighting::Directional { &dir_map } else { &map };
        let opts = Options { emitter_cosines: c.surface, ..options(&scene, c.lighting, c.estimator) };
        let inputs = scene.engine_inputs(c.lighting);
        let mut each = |spp: u32, film: Film, secs: f64, wall: f64| -> Result<()> {
            let e = metrics(&rgb(&film), &truth_rgb, &all);
            eprintln!(
                "accuracy: {:18} {spp:5} spp {secs:8.2} CPU s ({wall:6.2} s wall)  relMSE {:.4e}  RMSE {:.4e}",
                c.name, e.rel_mse, e.rmse
            );
            if spp == a.max_spp {
                let name = c.name.replace(' ', "-");
                exr::write_exr(&film, &a.output.join(format!("{name}.exr")), &exr::ExrOptions::default())?;
            }
            rows.push(Row { config: c.name, spp, seconds: secs, wall, m: e });
            Ok(())
        };
        let job = Ladder {
            scene: &scene,
            map: m,
            opts,
            camera: &camera,
            size: a.size,
            rungs: &ladder,
            filter: &filter,
            each: &mut each,
        };
        pool.install(|| accel::with_engine(c.accel, &inputs, job))??;
    }

    let mut csv = String::from(
        "config,lighting,estimator,accel,spp,cpu_seconds,wall_seconds,rel_mse,rmse,mae,max_error,mean,mean_truth\n",
    );
    for r in &rows {
        let c = CONFIGS.iter().find(|c| c.name == r.config).unwrap();
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.3},{:.4},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e}",
            r.config,
            c.lighting,
            c.estimator,
            c.accel.name(),
            r.spp,
            r.seconds,
            r.wall,
            r.m.rel_mse,
            r.m.rmse,
            r.m.mae,
            r.m.max_error,
            r.m.mean_test,
            r.m.mean_reference
        );
    }
    let csv_path = a.output.join("accuracy.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("writing {}", csv_path.display()))?;
    let svg_path = a.output.join("accuracy.svg");
    plot(&rows, &svg_path, &a, threads)?;
    let summary = summarize(&rows, &a, threads, map_s, truth_s, t0.elapsed().as_secs_f64());
    let md_path = a.output.join("summary.md");
    std::fs::write(&md_path, &summary).with_context(|| format!("writing {}", md_path.display()))?;
    print!("{summary}");
    eprintln!(
        "accuracy: wrote {}, {} and {} in {:.0} s",
        csv_path.display(),
        svg_path.display(),
        md_path.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn series<'a>(rows: &'a [Row], config: &str) -> Vec<&'a Row> {
    rows.iter().filter(|r| r.config == config).collect()
}

/// Time at which a series first reaches relMSE `target`, interpolated log-log between rungs.
fn time_to_reach(s: &[&Row], target: f64) -> Option<f64> {
    if s.first()?.m.rel_mse <= target {
        return Some(s[0].seconds);
    }
    s.windows(2).find(|w| w[1].m.rel_mse <= target).map(|w| {
        let (e0, e1) = (w[0].m.rel_mse.ln(), w[1].m.rel_mse.ln());
        let (t0, t1) = (w[0].seconds.ln(), w[1].seconds.ln());
        let f = if e0 != e1 { (target.ln() - e0) / (e1 - e0) } else { 1.0 };
        (t0 + f * (t1 - t0)).exp()
    })
}

/// Time multiplier that halves relMSE between two rungs: (t1/t0)^(ln 2 / ln(e0/e1)); None
/// where the error falls by less than 1.25× (the configuration is at its bias floor).
fn halving_cost(a: &Row, b: &Row) -> Option<f64> {
    let gain = (a.m.rel_mse / b.m.rel_mse).ln();
    (gain > 1.25f64.ln()).then(|| (b.seconds / a.seconds).powf(std::f64::consts::LN_2 / gain))
}

/// Weighted least-squares fit of relMSE = bias + c / spp over the rungs from 8 spp up (weights
/// 1/relMSE², i.e. relative residuals): the converged error of a configuration and its noise
/// constant.
fn fit_bias(s: &[&Row]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = s.iter().filter(|r| r.spp >= 8).map(|r| (1.0 / r.spp as f64, r.m.rel_mse)).collect();
    if pts.len() < 2 {
        return None;
    }
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y) in &pts {
        let w = 1.0 / (y * y);
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = sw * sxx - sx * sx;
    if det.abs() < 1e-300 {
        return None;
    }
    let c = (sw * sxy - sx * sy) / det;
    let b = (sy - c * sx) / sw;
    Some((b, c))
}

fn summarize(rows: &[Row], a: &Args, threads: usize, map_s: f64, truth_s: f64, total_s: f64) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "# Accuracy against time — measured figures\n");
    let _ = write!(
        o,
        "Scene `{}`, camera `{}`, {}x{} pixels, {} threads",
        a.scene.display(),
        a.camera,
        a.size.0,
        a.size.1,
        threads
    );
    if map_s.is_finite() {
        let _ = write!(
            o,
            "; map {}x{} at {} spp ({map_s:.1} s wall); ground truth {} spp ({truth_s:.1} CPU s); whole run {total_s:.0} s wall",
            a.map_size.0, a.map_size.1, a.map_spp, a.truth_spp
        );
    }
    let _ = writeln!(
        o,
        ". Times are CPU seconds per frame (all threads; divide by the thread count for the wall time on an unloaded machine).\n"
    );
    let _ = writeln!(o, "## relMSE against ground truth (CPU seconds)\n");
    let ladder: Vec<u32> = series(rows, CONFIGS[0].name).iter().map(|r| r.spp).collect();
    let _ = write!(o, "| spp |");
    for c in CONFIGS {
        let _ = write!(o, " {} |", c.name);
    }
    let _ = write!(o, "\n|---|");
    for _ in CONFIGS {
        let _ = write!(o, "---|");
    }
    let _ = writeln!(o);
    for &spp in &ladder {
        let _ = write!(o, "| {spp} |");
        for c in CONFIGS {
            if let Some(r) = rows.iter().find(|r| r.config == c.name && r.spp == spp) {
                let _ = write!(o, " {:.3e} ({:.2} s) |", r.m.rel_mse, r.seconds);
            }
        }
        let _ = writeln!(o);
    }
    let _ = writeln!(o, "\n## What halving relMSE costs\n");
    let _ = writeln!(o, "Time multiplier per halving of relMSE, between rungs (2.0 = error ∝ 1/time):\n");
    let _ =
        writeln!(o, "| config | 1→16 spp | 16→256 spp | 256→{} spp |\n|---|---|---|---|", ladder.last().unwrap_or(&0));
    for c in CONFIGS {
        let s = series(rows, c.name);
        let at = |spp: u32| s.iter().find(|r| r.spp == spp).copied();
        let cell = |x: u32, y: u32| match (at(x), at(y)) {
            (Some(p), Some(q)) => halving_cost(p, q).map_or(
                format!("floor: error ×{:.2} for {:.1}× the time", q.m.rel_mse / p.m.rel_mse, q.seconds / p.seconds),
                |v| format!("{v:.2}×"),
            ),
            _ => "–".into(),
        };
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} |",
            c.name,
            cell(1, 16),
            cell(16, 256),
            cell(256, *ladder.last().unwrap_or(&256))
        );
    }
    let _ = writeln!(o, "\n## Converged error and noise\n");
    let _ = writeln!(
        o,
        "Fit relMSE = bias + c/spp (rungs from 8 spp up). `bias` is what more samples cannot remove (the method's error against the truth, plus the truth's own noise); past spp = c/bias, doubling the samples gains less than 1.5× in error.\n"
    );
    let _ = writeln!(o, "| config | bias | c | c/bias (spp) |\n|---|---|---|---|");
    for c in CONFIGS {
        if let Some((b, k)) = fit_bias(&series(rows, c.name)) {
            let _ =
                writeln!(o, "| {} | {b:.3e} | {k:.3e} | {:.0} |", c.name, if b > 0.0 { k / b } else { f64::INFINITY });
        }
    }
    let ld = series(rows, "light-depth");
    let dir = series(rows, "directional");
    if let (Some(d_last), Some(l_last)) = (dir.last(), ld.last()) {
        let _ = writeln!(o, "\n## Light-depth against the directional baseline\n");
        let _ = writeln!(
            o,
            "At {} spp: light-depth relMSE {:.3e} in {:.2} s, directional {:.3e} in {:.2} s ({:.1}× the error).",
            l_last.spp,
            l_last.m.rel_mse,
            l_last.seconds,
            d_last.m.rel_mse,
            d_last.seconds,
            d_last.m.rel_mse / l_last.m.rel_mse
        );
        match time_to_reach(&ld, d_last.m.rel_mse) {
            Some(t) => {
                let _ = writeln!(
                    o,
                    "Light-depth reaches directional's error at {} spp ({:.3e}) in {t:.3} s, {:.0}× sooner than directional's {:.2} s.",
                    d_last.spp,
                    d_last.m.rel_mse,
                    d_last.seconds / t,
                    d_last.seconds
                );
            }
            None => {
                let _ = writeln!(o, "Light-depth does not reach directional's error at {} spp.", d_last.spp);
            }
        }
        let ratio: Vec<f64> =
            ld.iter().zip(&dir).filter(|(l, _)| l.spp >= 16).map(|(l, d)| l.seconds / d.seconds).collect();
        if !ratio.is_empty() {
            let _ = writeln!(
                o,
                "Time per frame, light-depth / directional (16 spp and up): {:.2}×.",
                ratio.iter().sum::<f64>() / ratio.len() as f64
            );
        }
    }
    let _ = writeln!(o, "\n## Support estimators\n");
    let ests = ["light-depth eq3", "light-depth ratio", "light-depth"];
    let target = ests.iter().filter_map(|n| series(rows, n).last().map(|r| r.m.rel_mse)).fold(0.0, f64::max);
    let times: Vec<(&str, Option<f64>)> = ests.iter().map(|n| (*n, time_to_reach(&series(rows, n), target))).collect();
    let _ = writeln!(o, "Time to reach relMSE {target:.3e} (the worst estimator's error at the top of the ladder):\n");
    let cv_t = times[2].1;
    for (n, t) in &times {
        let label = if *n == "light-depth" {
            "control variate".to_string()
        } else {
            n.trim_start_matches("light-depth ").to_string()
        };
        match (t, cv_t) {
            (Some(t), Some(cv)) => {
                let _ = writeln!(o, "- {label}: {t:.3} s (efficiency relative to the control variate {:.2})", cv / t);
            }
            _ => {
                let _ = writeln!(o, "- {label}: not reached");
            }
        }
    }
    for spp in [16u32, 256] {
        let e: Vec<String> = ests
            .iter()
            .filter_map(|n| {
                rows.iter()
                    .find(|r| r.config == *n && r.spp == spp)
                    .map(|r| format!("{} {:.3e}", n.trim_start_matches("light-depth "), r.m.rel_mse))
            })
            .collect();
        let _ = writeln!(o, "\nrelMSE at {spp} spp: {}.", e.join(", ").replace("light-depth", "control variate"));
    }
    let bvh = series(rows, "light-depth BVH");
    let r: Vec<f64> = bvh.iter().zip(&ld).filter(|(b, _)| b.spp >= 16).map(|(b, e)| b.seconds / e.seconds).collect();
    if !r.is_empty() {
        let same = bvh.iter().zip(&ld).all(|(b, e)| (b.m.rel_mse / e.m.rel_mse - 1.0).abs() < 0.02);
        let _ = writeln!(o, "\n## Ray engines\n");
        let _ = writeln!(
            o,
            "Pure-Rust BVH / Embree time per frame (16 spp and up): {:.2}× (min {:.2}×, max {:.2}×); errors {}.",
            r.iter().sum::<f64>() / r.len() as f64,
            r.iter().copied().fold(f64::INFINITY, f64::min),
            r.iter().copied().fold(0.0, f64::max),
            if same {
                "identical within 2% at every rung (same sample streams)"
            } else {
                "differ by more than 2% at some rung"
            }
        );
    }
    o
}

/// Two panels of log-log relMSE against CPU seconds: the lighting modes and ray engines, and the
/// support estimators (eq. 3's errors are orders of magnitude above the others').
fn plot(rows: &[Row], path: &Path, a: &Args, threads: usize) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (1200, 520)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("plot: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let title = format!(
        "relMSE against ground truth vs CPU time per frame — validation room, camera '{}', {}x{}, {} threads",
        a.camera, a.size.0, a.size.1, threads
    );
    let root = root.titled(&title, ("sans-serif", 17)).map_err(err)?;
    let panels = root.split_evenly((1, 2));
    let colour = |name: &str| match name {
        "light-depth" => RGBColor(200, 30, 30),
        "directional" => RGBColor(40, 40, 40),
        "light-depth eq3" => RGBColor(30, 110, 200),
        "light-depth ratio" => RGBColor(40, 160, 70),
        "light-depth facing" => RGBColor(150, 60, 160),
        _ => RGBColor(220, 140, 0),
    };
    let groups: [(&str, &[&str]); 2] = [
        (
            "lighting mode, patch model and ray engine",
            &["light-depth", "light-depth facing", "directional", "light-depth BVH"],
        ),
        ("support estimator (light-depth, Embree)", &["light-depth", "light-depth eq3", "light-depth ratio"]),
    ];
    for (area, (caption, names)) in panels.iter().zip(groups) {
        let sel: Vec<&Row> = rows.iter().filter(|r| names.contains(&r.config)).collect();
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
        for r in &sel {
            xmin = xmin.min(r.seconds);
            xmax = xmax.max(r.seconds);
            ymin = ymin.min(r.m.rel_mse);
            ymax = ymax.max(r.m.rel_mse);
        }
        if sel.is_empty() {
            continue;
        }
        let (xmin, xmax, ymin, ymax) = (xmin.max(1e-3) * 0.8, xmax * 1.25, ymin.max(1e-8) * 0.7, ymax * 8.0);
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 15))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((xmin..xmax).log_scale(), (ymin..ymax).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .light_line_style(WHITE)
            .x_desc("CPU seconds per frame")
            .y_desc("relMSE")
            .y_labels(14)
            .x_label_formatter(&|x| if *x >= 10.0 { format!("{x:.0}") } else { format!("{x:.2}") })
            .y_label_formatter(&|y| format!("{y:.0e}"))
            .draw()
            .map_err(err)?;
        for name in names {
            let c = colour(name);
            let pts: Vec<(f64, f64)> = series(rows, name).iter().map(|r| (r.seconds, r.m.rel_mse)).collect();
            let style = ShapeStyle { color: c.to_rgba(), filled: false, stroke_width: 2 };
            let label = match *name {
                "light-depth" if caption.starts_with("support") => "control variate (light-depth)",
                "light-depth" => "light-depth (Embree)",
                "light-depth eq3" => "eq3",
                "light-depth ratio" => "ratio",
                "light-depth BVH" => "light-depth (pure-Rust BVH)",
                "light-depth facing" => "light-depth, facing patches",
                n => n,
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(err)?
                .label(format!("{label} (1..{} spp)", series(rows, name).last().map_or(0, |r| r.spp)))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
