//! The render driver: spreads camera samples over threads in passes, reports progress, and stops
//! cleanly on a time limit or an interrupt, keeping every sample taken so far.
//!
//! A pass adds a batch of samples to every pixel of the region, rows in parallel. Each pixel's
//! samples are taken in index order with a sampler that depends only on (pixel, index, seed),
//! so the image depends neither on the thread count nor on the region. An interrupt is checked
//! before every row: rows not yet started keep the samples of earlier passes, and each pixel is
//! the mean of the samples it has.

use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{RayEngine, class_bits};
use crate::core::ray::Ray;
use crate::core::visibility::PrimClass;
use crate::image::cryptomatte::IdCounts;
use crate::image::film::{Film, PixelSum, Region, SampleValue};
use crate::image::filter::FilterSampler;
use crate::image::light_passes::LightSums;
use crate::method::integrator::{Counters, Integrator};
use crate::scene::camera::{Camera, PreparedCamera};
use crate::scene::{AdaptiveSampling, Passes};
use crate::shading::sampler::{Sampler, SamplerKind};

/// What to render.
pub struct RenderRequest<'a> {
    pub camera: &'a Camera,
    pub width: u32,
    pub height: u32,
    pub region: Region,
    pub spp: u32,
    pub seed: u64,
    pub sampler: SamplerKind,
    /// Which passes the film accumulates (beauty only skips the others' work).
    pub passes: Passes,
    /// Adaptive sampling: pixels stop early once their noise is low enough.
    pub adaptive: Option<AdaptiveSampling>,
    pub filter: FilterSampler,
    /// Stop starting new rows after this long.
    pub time_limit: Option<Duration>,
    /// Set from a signal handler to stop early.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Print progress to stderr (a bar on a terminal, plain lines otherwise).
    pub progress: bool,
    /// Count each pixel's samples per mesh for the ID mattes ([`Film::ids`]).
    pub cryptomatte: bool,
    /// Split each sample's light by light pass ([`Film::lights`], [`crate::image::light_passes`]).
    pub light_passes: bool,
}

/// What came out.
#[derive(Debug)]
pub struct RenderOutcome {
    pub film: Film,
    /// True if the render stopped (time limit, interrupt) before every pixel had the samples
    /// it was to take (all of them, or under adaptive sampling those it needed).
    pub stopped_early: bool,
    pub interrupted: bool,
    pub elapsed: Duration,
    pub counters: Counters,
    /// Each pixel's ray queries so far, beside the film's pixels (for the time-left estimate;
    /// what a resumed render starts from with the film).
    pub rays: Vec<u32>,
}

/// Most samples a pixel takes in one pass.
const MAX_PASS: u32 = 16;
/// The time the rest of a render will take, `elapsed` into it, pass by pass: each pass still to
/// come is given as (the thread time its rows will take, the thread time of its costliest row).
/// A pass lasts its rows' thread time shared over the threads as busy as they were since `mark`
/// (the rows took `cost_done` of thread time in that window), and at least as long as its
/// costliest row, which runs on one thread. Capped by what a time limit leaves. The mark is the
/// end of the first pass, or a pass 2 to 4 s ago.
///
/// The first pass is never in the pace: it also builds the tables that are filled on first use
/// (support lights, E0's grid nodes), and on the default scene at 320×180, 64 spp, it took 0.3 s
/// for one sample per pixel against about 0.05 s for each later one (an estimate from it said
/// 21 s where 3 s were left). The latest passes' pace rather than the mean since the first pass,
/// and costs per row rather than one per pixel sample, because under adaptive sampling the
/// pixels still sampling are the noisy ones, whose samples cost more, and the rows that hold them
/// leave the threads less to share: at the end of an adaptive render the last passes hold a
/// few rows, and each takes a thread of its own while the others wait. `None` until work has
/// been done since the mark.
fn time_left(
    elapsed: Duration,
    mark: Option<Duration>,
    cost_done: f64,
    passes_left: &[(f64, f64)],
    limit: Option<Duration>,
) -> Option<Duration> {
    let window = elapsed.checked_sub(mark?)?.as_secs_f64();
    if !(cost_done > 0.0 && window > 0.0) {
        return None;
    }
    // Thread seconds per second in the window: how many threads the rows kept busy.
    let busy = cost_done * 1e-9 / window;
    let rest: f64 = passes_left.iter().map(|&(sum, max)| (sum * 1e-9 / busy).max(max * 1e-9)).sum();
    let rest = Duration::from_secs_f64(rest.clamp(0.0, 1e9));
    Some(limit.map_or(rest, |l| rest.min(l.saturating_sub(elapsed))))
}

/// Per row of the region, the thread time its passes took and the ray queries they made, since
/// the rate window's start (`mark`) and since the next start (`next_mark`).
struct RowCosts {
    since_mark: Vec<[AtomicU64; 2]>,
    since_next: Vec<[AtomicU64; 2]>,
}

impl RowCosts {
    fn new(rows: usize) -> RowCosts {
        let zeros = || (0..rows).map(|_| [AtomicU64::new(0), AtomicU64::new(0)]).collect();
        RowCosts { since_mark: zeros(), since_next: zeros() }
    }

    fn add(&self, row: usize, nanos: u64, rays: u64) {
        for set in [&self.since_mark, &self.since_next] {
            set[row][0].fetch_add(nanos, Ordering::Relaxed);
            set[row][1].fetch_add(rays, Ordering::Relaxed);
        }
    }

    /// The window moves on: what was counted since the next start is now since the start, and
    /// the next start is now.
    fn advance(&mut self) {
        std::mem::swap(&mut self.since_mark, &mut self.since_next);
        self.restart_next();
    }

    /// The next start is now.
    fn restart_next(&mut self) {
        for c in &self.since_next {
            c[0].store(0, Ordering::Relaxed);
            c[1].store(0, Ordering::Relaxed);
        }
    }

    /// (thread time since the mark, each row's thread time per ray query since the mark), in
    /// nanoseconds. A row that made no queries since the mark is costed at the mean.
    fn done_and_rates(&self) -> (f64, Vec<f64>) {
        let get = |c: &[AtomicU64; 2]| (c[0].load(Ordering::Relaxed) as f64, c[1].load(Ordering::Relaxed) as f64);
        let (t, n) = self.since_mark.iter().map(get).fold((0.0, 0.0), |(a, b), (t, n)| (a + t, b + n));
        let mean = if n > 0.0 { t / n } else { 0.0 };
        let rates = self
            .since_mark
            .iter()
            .map(|c| {
                let (t, n) = get(c);
                if n > 0.0 { t / n } else { mean }
            })
            .collect();
        (t, rates)
    }
}

/// The work still to do, pass by pass: for each row of the region and each pass still to come,
/// the ray queries a sample of each of the row's pixels likely to take that pass makes, summed.
/// A pixel's queries per sample are its own so far: under adaptive sampling the pixels that
/// sample longest are the costly ones (glass, contact shadows), and costing each row's rest at
/// the row's mean put the estimate 14% low on the default scene.
struct WorkLeft {
    /// The sizes (samples per pixel) of the passes still to come.
    sizes: Vec<u32>,
    /// Row-major: row `r`'s sum for the `k`-th pass to come at `r * sizes.len() + k`.
    rays: Vec<f64>,
    /// Pixel samples still to take.
    samples: u64,
}

impl WorkLeft {
    /// Per pass to come, (the thread time of all its rows, of its costliest row) at each row's
    /// `rates` (thread time per ray query).
    fn pass_costs(&self, rates: &[f64]) -> Vec<(f64, f64)> {
        let k = self.sizes.len();
        let mut out = vec![(0.0f64, 0.0f64); k];
        if k == 0 {
            return out;
        }
        for (row, &rate) in self.rays.chunks(k).zip(rates) {
            for ((o, &r), &n) in out.iter_mut().zip(row).zip(&self.sizes) {
                let c = r * n as f64 * rate;
                o.0 += c;
                o.1 = o.1.max(c);
            }
        }
        out
    }
}

/// The work of each row of the region in each pass from pass `next` of `plan` (the pass sizes of
/// [`passes`]`(spp)`) on, from each pixel's ray queries so far (`rays`, beside the film's
/// pixels): every pixel takes every pass, or under adaptive sampling each pixel takes passes
/// until the end of the one in which the render will find it converged by its own prediction
/// ([`PixelSum::samples_needed`]; the noise is tested between passes).
fn work_left(
    film: &Film,
    rays: &[u32],
    width: usize,
    adaptive: Option<AdaptiveSampling>,
    plan: &[u32],
    next: usize,
) -> WorkLeft {
    let spp: u32 = plan.iter().sum();
    let sizes = plan.get(next..).unwrap_or_default().to_vec();
    let ends = pass_ends(spp);
    let k = sizes.len();
    let per_row: Vec<(Vec<f64>, u64)> = film
        .pixels
        .par_chunks(width.max(1))
        .zip(rays.par_chunks(width.max(1)))
        .map(|(row, rays)| {
            // What each pixel adds to the passes it takes: its ray queries per sample, summed
            // into the pass of its last samples and then from the last pass back.
            let mut last = vec![0f64; k];
            let mut samples = 0u64;
            for (px, &r) in row.iter().zip(rays) {
                let end = match adaptive {
                    None => k.saturating_sub(1),
                    Some(a) => match ends.partition_point(|&e| e < px.samples_needed(&a, spp)).checked_sub(next) {
                        Some(i) => i.min(k.saturating_sub(1)),
                        None => continue,
                    },
                };
                if let Some(slot) = last.get_mut(end) {
                    *slot += r as f64 / px.samples.max(1) as f64;
                    samples += ends[next + end].saturating_sub(px.samples) as u64;
                }
            }
            for i in (0..k.saturating_sub(1)).rev() {
                last[i] += last[i + 1];
            }
            (last, samples)
        })
        .collect();
    let samples = per_row.iter().map(|r| r.1).sum();
    WorkLeft { sizes, rays: per_row.into_iter().flat_map(|r| r.0).collect(), samples }
}

/// The samples per pixel at the end of each pass of [`passes`]`(spp)`.
fn pass_ends(spp: u32) -> Vec<u32> {
    passes(spp)
        .iter()
        .scan(0, |done, &n| {
            *done += n;
            Some(*done)
        })
        .collect()
}

/// Least time between two plain progress lines (without a terminal).
const PROGRESS_INTERVAL: Duration = Duration::from_secs(2);

/// Pass sizes: 1, 1, 2, 4, … capped at [`MAX_PASS`] samples per pass, summing to `spp`.
fn passes(spp: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let (mut done, mut next) = (0u32, 1u32);
    while done < spp {
        let n = next.min(spp - done);
        out.push(n);
        done += n;
        if out.len() > 1 {
            next = (next * 2).min(MAX_PASS);
        }
    }
    out
}

/// The classes of the real place: the plate behind the synthetic objects is the closest hit
/// among them.
const REAL_CLASSES: u32 = class_bits(&[PrimClass::Support, PrimClass::Environment, PrimClass::Captured]);

/// One pass over one row of the region.
struct RowPass<'r, 'a> {
    y: u32,
    x0: u32,
    /// The samples per pixel at the pass's start and end: each pixel takes its samples from the
    /// count it has up to `end` (from `start`, except in a resumed render, whose pixels can start
    /// anywhere in the pass).
    start: u32,
    end: u32,
    inv_size: Vec2,
    camera: &'r PreparedCamera,
    req: &'r RenderRequest<'a>,
}

/// Add one pass's samples to the pixels of one row. Not inlined into the render loop on
/// purpose: as a function argument the integrator is known to be immutable for the call (Rust
/// marks a shared reference to a type without interior mutability `noalias readonly`), so its
/// settings and table pointers are loaded once per row. Reached through the rayon closure's
/// captures, they were reloaded at every path's start (about 80 instructions per sample, by
/// callgrind), because the compiler had to assume the Embree calls in between might change them.
/// Returns the number of pixel samples taken.
/// With `SPLIT` (and `lights`), each sample's light is also split by light pass into `lights`;
/// the two are separate functions so that the render without light passes keeps its own copy of
/// the path loop, as before they existed.
#[inline(never)]
fn render_row<E: RayEngine, const SPLIT: bool>(
    integrator: &Integrator<'_, E>,
    row: &RowPass<'_, '_>,
    pixels: &mut [PixelSum],
    rays_of: &mut [u32],
    mut ids: Option<&mut [IdCounts]>,
    mut lights: Option<&mut [LightSums]>,
    c: &mut Counters,
) -> u64 {
    let RowPass { y, x0, start, end, inv_size, camera, req } = *row;
    let beauty_only = req.passes == Passes::Beauty;
    let tracked = req.adaptive.is_some();
    // One pass's camera rays of a pixel are traced together (a coherent batch: Embree
    // packets), then each path goes on alone, in sample order.
    let mut samplers: [Option<Sampler>; MAX_PASS as usize] = Default::default();
    let mut rays = [Ray::new(Vec3::ZERO, Vec3::Z); MAX_PASS as usize];
    let mut slot = [0usize; MAX_PASS as usize];
    let mut hits = [None; MAX_PASS as usize];
    let mut plate_rays = rays;
    let mut plate_of = [0usize; MAX_PASS as usize];
    let mut plate_hits = [None; MAX_PASS as usize];
    let has_lens = camera.has_lens();
    let mut sampled = 0;
    for (i, (px, rays_of)) in pixels.iter_mut().zip(rays_of).enumerate() {
        // The noise is tested at the pass's start, as in a single render. A pixel below the
        // start stopped at an earlier pass's start, converged, and stays so: its sums no longer
        // change. A resumed pixel inside the pass (an earlier render's samples per pixel ended
        // there) was not converged at its start, and takes its samples to the end.
        if px.samples >= end
            || px.samples < start
            || (px.samples == start && req.adaptive.is_some_and(|a| px.converged(&a)))
        {
            continue;
        }
        // At most MAX_PASS: a pixel has at least the previous pass's end (see `render_from`).
        let (first, n) = (px.samples, (end - px.samples).min(MAX_PASS));
        sampled += n as u64;
        let queries = c.closest_rays + c.shadow_rays;
        let x = x0 + i as u32;
        let pixel_id = y as u64 * req.width as u64 + x as u64;
        let pixel_y = (y as f32 + 0.5) * inv_size.y;
        let mut traced = 0;
        for (k, s) in (first..first + n).enumerate() {
            let mut sampler = Sampler::with_kind(req.sampler, pixel_id, s, req.seed);
            let offset = req.filter.sample(sampler.next_2d());
            let film_pos = (Vec2::new(x as f32 + 0.5, y as f32 + 0.5) + offset) * inv_size;
            // Dimension pair 1 is the lens's; a pinhole does not draw it.
            let lens = if has_lens { sampler.next_2d() } else { Vec2::splat(0.5) };
            samplers[k] = camera.generate_pixel_ray(film_pos, pixel_y, lens).map(|ray| {
                rays[traced] = ray;
                slot[k] = traced;
                traced += 1;
                sampler
            });
        }
        integrator.engine().intersect_coherent(&rays[..traced], &mut hits[..traced]);
        // The plate behind the camera rays that hit synthetic objects: their closest hits among
        // the real classes, traced as one more batch.
        let mut behind = 0;
        for j in 0..traced {
            plate_of[j] = usize::MAX;
            if hits[j].is_some_and(|h| integrator.wants_plate(&h)) {
                plate_rays[behind] = rays[j];
                plate_of[j] = behind;
                behind += 1;
            }
        }
        if behind > 0 {
            c.closest_rays += behind as u64;
            integrator.engine().intersect_coherent_among(
                &plate_rays[..behind],
                &mut plate_hits[..behind],
                REAL_CLASSES,
            );
        }
        for k in 0..n as usize {
            let value = match samplers[k].as_mut() {
                Some(sampler) => {
                    let j = slot[k];
                    if let (Some(ids), Some(h)) = (ids.as_deref_mut(), hits[j]) {
                        ids[i].add(h.geom_id);
                    }
                    let plate = plate_hits.get(plate_of[j]).copied().flatten();
                    match lights.as_deref_mut() {
                        Some(lights) if SPLIT => {
                            let mut split = LightSums::EMPTY;
                            let v = integrator.li_traced_split(rays[j], hits[j], plate, sampler, c, &mut split);
                            lights[i].add(&split);
                            v
                        }
                        _ => integrator.li_traced(rays[j], hits[j], plate, sampler, c),
                    }
                }
                None => SampleValue::BLACK,
            };
            // The sample is added in place, from the registers that hold it (through a call, the
            // sums were read back from memory before the stores that wrote them had drained).
            // The pass set and the tracking flag are read through `black_box` so that the
            // compiler does not unswitch the loop on them into copies of the inlined path loop
            // (1% more instructions).
            if std::hint::black_box(beauty_only) {
                px.add_beauty(&value);
            } else {
                px.add(&value);
            }
            if std::hint::black_box(tracked) {
                px.track(&value);
            }
        }
        *rays_of = rays_of.saturating_add((c.closest_rays + c.shadow_rays - queries).min(u32::MAX as u64) as u32);
    }
    sampled
}

/// Keep `v`, the film's per-pixel data beside its `n` pixels, when `on` (starting from `empty`
/// where it holds none yet, as in a film resumed without it), else drop it.
fn keep_beside<T: Clone>(v: &mut Vec<T>, on: bool, n: usize, empty: T) {
    if !on {
        *v = Vec::new();
    } else if v.len() != n {
        *v = vec![empty; n];
    }
}

/// `v`'s rows of `width` (`height` of them), or `height` times `None` when `v` is empty.
fn rows_of<T>(v: &mut [T], width: usize, height: u32) -> Vec<Option<&mut [T]>> {
    if v.is_empty() { (0..height).map(|_| None).collect() } else { v.chunks_mut(width.max(1)).map(Some).collect() }
}

/// Render `req` with `integrator`. Runs in the current rayon pool.
pub fn render<E: RayEngine>(integrator: &Integrator<'_, E>, req: &RenderRequest<'_>) -> RenderOutcome {
    render_from(integrator, req, None)
}

/// Where a resumed render starts: the film and per-pixel ray queries an earlier render of the
/// same request left (its [`RenderOutcome::film`] and [`RenderOutcome::rays`]).
#[derive(Clone, Debug)]
pub struct Start {
    pub film: Film,
    pub rays: Vec<u32>,
}

/// [`render`], continuing from `start` if given: each pixel goes on from the samples it has, in
/// the same passes, so a render stopped early and resumed, or resumed with more samples per
/// pixel, gives the image a single render would have. The pass plan is the whole request's; a
/// pixel takes no samples in the passes that end at or below its count, and in the first pass
/// that ends above it, the samples from its count up to that end (at most a pass's size, as the
/// pass before ended at or below its count). `start` must be of `req`'s region (else it is
/// ignored and the render starts afresh).
pub fn render_from<E: RayEngine>(
    integrator: &Integrator<'_, E>,
    req: &RenderRequest<'_>,
    start_from: Option<Start>,
) -> RenderOutcome {
    render_with_checkpoints(integrator, req, start_from, None)
}

/// Writes of the render so far while it runs, so that a render that is killed (SIGKILL, a crash,
/// a lost machine) keeps what it had at the last one: `write` is called with the film and the
/// per-pixel ray queries at the end of the first pass that ends `every` or more after the
/// previous call (or the start), except after the last pass and once the render is stopping
/// (its caller writes the outcome then). The threads wait while it runs.
pub struct Checkpoints<'c> {
    pub every: Duration,
    pub write: &'c mut (dyn FnMut(&Film, &[u32]) + Send),
}

/// [`render_from`] with [`Checkpoints`].
pub fn render_with_checkpoints<E: RayEngine>(
    integrator: &Integrator<'_, E>,
    req: &RenderRequest<'_>,
    start_from: Option<Start>,
    mut checkpoints: Option<Checkpoints<'_>>,
) -> RenderOutcome {
    let start = Instant::now();
    let region = req.region;
    let (mut film, mut rays) = match start_from {
        Some(s)
            if s.film.region == region
                && s.film.width == req.width
                && s.film.height == req.height
                && s.rays.len() == s.film.pixels.len()
                && s.film.pixels.len() == region.pixel_count() =>
        {
            (s.film, s.rays)
        }
        _ => {
            let film = Film::new(req.width, req.height, region);
            let rays = vec![0u32; film.pixels.len()];
            (film, rays)
        }
    };
    film.adaptive = req.adaptive.is_some();
    let n = film.pixels.len();
    keep_beside(&mut film.ids, req.cryptomatte, n, IdCounts::EMPTY);
    keep_beside(&mut film.lights, req.light_passes, n, LightSums::EMPTY);
    let aspect = req.width as f32 / req.height.max(1) as f32;
    let camera = req.camera.prepare(aspect);
    let stop = AtomicBool::new(false);
    let interrupted = || req.interrupt.as_ref().is_some_and(|f| f.load(Ordering::Relaxed));
    let shadow = AtomicU64::new(0);
    let closest = AtomicU64::new(0);
    let nonfinite = AtomicU64::new(0);
    let plan = passes(req.spp);
    // The bar counts pixel samples: all of them, or under adaptive sampling those taken so far
    // and those predicted (its length is updated after each pass).
    let total_work = region.pixel_count() as u64 * req.spp as u64;
    let bar = (req.progress && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(total_work);
        b.set_position(film.pixels.iter().map(|p| p.samples.min(req.spp) as u64).sum());
        b.set_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent}% {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let width = region.width() as usize;
    let inv_size = Vec2::new(1.0 / req.width.max(1) as f32, 1.0 / req.height.max(1) as f32);
    let mut first = 0u32;
    let mut completed = 0;
    let mut last_line: Option<Instant> = None;
    // The time-left estimate's rate window: its start, the next start, and the rows' thread
    // time and pixel samples since each.
    let mut mark: Option<Duration> = None;
    let mut next_mark: Option<Duration> = None;
    let mut costs = RowCosts::new(region.height() as usize);
    let mut warmed = false;
    let mut last_checkpoint = Duration::ZERO;
    // Whether the pass took any samples (in a resumed render, the passes its film already holds
    // take none).
    let took = AtomicBool::new(false);
    for (pass_index, &n) in plan.iter().enumerate() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        took.store(false, Ordering::Relaxed);
        // Each row's ID counts and light-pass sums, if they are kept.
        let id_rows = rows_of(&mut film.ids, width, region.height());
        let light_rows = rows_of(&mut film.lights, width, region.height());
        let rows = film
            .pixels
            .par_chunks_mut(width.max(1))
            .zip(rays.par_chunks_mut(width.max(1)))
            .zip(id_rows)
            .zip(light_rows);
        rows.enumerate().for_each(|(row, (((pixels, rays), ids), lights))| {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            if interrupted() || req.time_limit.is_some_and(|t| start.elapsed() >= t) {
                stop.store(true, Ordering::Relaxed);
                return;
            }
            let y = region.y0 + row as u32;
            let mut c = Counters::default();
            let row = RowPass { y, x0: region.x0, start: first, end: first + n, inv_size, camera: &camera, req };
            let t0 = Instant::now();
            let sampled = match lights {
                Some(lights) => render_row::<E, true>(integrator, &row, pixels, rays, ids, Some(lights), &mut c),
                None => render_row::<E, false>(integrator, &row, pixels, rays, ids, None, &mut c),
            };
            if sampled > 0 {
                took.store(true, Ordering::Relaxed);
            }
            if warmed {
                costs.add(
                    y as usize - region.y0 as usize,
                    t0.elapsed().as_nanos() as u64,
                    c.closest_rays + c.shadow_rays,
                );
            }
            closest.fetch_add(c.closest_rays, Ordering::Relaxed);
            shadow.fetch_add(c.shadow_rays, Ordering::Relaxed);
            nonfinite.fetch_add(c.non_finite, Ordering::Relaxed);
            if let Some(b) = &bar {
                b.inc(sampled);
            }
        });
        first += n;
        if !stop.load(Ordering::Relaxed) {
            completed += 1;
        }
        let now = start.elapsed();
        // The rate window starts after the first pass that took samples (the first pass, unless
        // the render resumes), as that pass also built the tables filled on first use.
        if !warmed && took.load(Ordering::Relaxed) {
            warmed = true;
            mark = Some(now);
        }
        // The rate window: from `mark` to now, at least PROGRESS_INTERVAL long once it can be
        // (so that it holds enough passes to be steady) and at most twice that (so that it holds
        // only the latest ones): a new start is noted each PROGRESS_INTERVAL and taken up one
        // interval later.
        if let Some(c) = checkpoints.as_mut()
            && pass_index + 1 < plan.len()
            && !stop.load(Ordering::Relaxed)
            && took.load(Ordering::Relaxed)
            && now.saturating_sub(last_checkpoint) >= c.every
        {
            (c.write)(&film, &rays);
            last_checkpoint = start.elapsed();
        }
        if let Some(t) = next_mark.or(mark)
            && now.saturating_sub(t) >= PROGRESS_INTERVAL
        {
            if next_mark.is_some() {
                mark = next_mark;
                costs.advance();
            } else {
                costs.restart_next();
            }
            next_mark = Some(now);
        }
        if req.progress {
            let last = pass_index + 1 == plan.len() || stop.load(Ordering::Relaxed);
            // Plain lines (no terminal: a log, a farm's job output): the first and last pass,
            // and between them at most one line per PROGRESS_INTERVAL, so a long render does
            // not write hundreds of lines. The bar's message is updated after every pass.
            let line_due =
                last || (took.load(Ordering::Relaxed) && last_line.is_none_or(|t| t.elapsed() >= PROGRESS_INTERVAL));
            let work = (!last && (bar.is_some() || line_due))
                .then(|| work_left(&film, &rays, width, req.adaptive, &plan, pass_index + 1));
            let to_go = work.as_ref().map(|w| w.samples);
            // The share of the samples taken, for a farm's log parser: exact without adaptive
            // sampling, and with it of the samples the unconverged pixels are predicted to take.
            let percent = match to_go {
                _ if pass_index + 1 == plan.len() => 100.0,
                _ if !line_due => 0.0,
                Some(to_go) => {
                    let done: u64 = film.pixels.iter().map(|p| p.samples as u64).sum();
                    100.0 * done as f64 / (done + to_go).max(1) as f64
                }
                // Stopped early: of the samples every pixel was to take.
                None => {
                    let done: u64 = film.pixels.iter().map(|p| p.samples as u64).sum();
                    100.0 * done as f64 / (film.pixels.len() as f64 * req.spp as f64).max(1.0)
                }
            };
            let left = work.and_then(|w| {
                let (done, rates) = costs.done_and_rates();
                time_left(now, mark, done, &w.pass_costs(&rates), req.time_limit)
            });
            let left = left.map_or(String::new(), |t| format!(", about {:.0} s left", t.as_secs_f64()));
            let msg = format!(
                "pass {}/{}: {} of {} samples per pixel, {:.1} s{left}",
                pass_index + 1,
                plan.len(),
                first,
                req.spp,
                start.elapsed().as_secs_f64()
            );
            // Plain lines: what the process works on (`frame 12: `) and the share done, as in
            // `lightdepth: frame 12: 37%: pass 3/8: ...`.
            let line = format!("{}{percent:.0}%: {msg}", crate::core::console::context());
            match &bar {
                Some(b) => {
                    if let Some(to_go) = to_go {
                        b.set_length(b.position() + to_go);
                    }
                    b.set_message(msg);
                }
                None if line_due => {
                    crate::say!("lightdepth: {line}");
                    last_line = Some(Instant::now());
                }
                None => {}
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    RenderOutcome {
        stopped_early: completed < plan.len(),
        interrupted: interrupted(),
        elapsed: start.elapsed(),
        counters: Counters {
            closest_rays: closest.into_inner(),
            shadow_rays: shadow.into_inner(),
            non_finite: nonfinite.into_inner(),
        },
        film,
        rays,
    }
}

#[cfg(test)]
mod tests {
    use super::{RowCosts, WorkLeft, pass_ends, passes, time_left, work_left};
    use crate::scene::AdaptiveSampling;
    use glam::Vec3;
    use std::time::Duration;

    /// A pass to come lasts its rows' thread time over the threads the window kept busy, and at
    /// least its costliest row's; a time limit caps the sum; with nothing done since the mark
    /// (the first pass alone, which also builds tables) there is no estimate.
    #[test]
    fn time_left_shares_each_pass_over_the_busy_threads_and_stops_at_the_limit() {
        let s = Duration::from_secs;
        let mark = Some(s(4));
        let ms = Duration::from_millis;
        // 12 thread seconds in the 6 s since the mark: two threads busy.
        let two = 12e9;
        assert_eq!(time_left(s(10), None, two, &[(8e9, 1e9)], None), None);
        assert_eq!(time_left(s(4), mark, two, &[(8e9, 1e9)], None), None);
        assert_eq!(time_left(s(10), mark, 0.0, &[(8e9, 1e9)], None), None);
        // 8 thread seconds over two threads; then 2 over two, but one row alone takes 1.5 s.
        assert_eq!(time_left(s(10), mark, two, &[(8e9, 1e9), (2e9, 1.5e9)], None), Some(ms(5_500)));
        // One thread busy in the window (6 thread seconds): the same work takes twice as long,
        // where no row alone holds it up.
        assert_eq!(time_left(s(10), mark, 6e9, &[(8e9, 1e9)], None), Some(s(8)));
        assert_eq!(time_left(s(10), mark, two, &[], None), Some(s(0)));
        assert_eq!(time_left(s(10), mark, two, &[(8e9, 1e9), (2e9, 1.5e9)], Some(s(12))), Some(s(2)));
        assert_eq!(time_left(s(30), mark, two, &[(8e9, 1e9)], Some(s(25))), Some(s(0)));
    }

    /// Each row is costed at its own time per sample in the window; a row without samples in it
    /// at the mean; the window's start moves on with `advance`.
    #[test]
    fn rows_are_costed_at_their_own_pace() {
        let mut c = RowCosts::new(3);
        c.add(0, 100, 10); // 10 ns a query
        c.add(1, 600, 20); // 30 ns a query
        // Row 2 made none: the mean, 700 / 30 ns a query.
        let (done, rates) = c.done_and_rates();
        assert_eq!(done, 700.0);
        assert_eq!(rates[..2], [10.0, 30.0]);
        assert!((rates[2] - 700.0 / 30.0).abs() < 1e-9, "{rates:?}");
        c.restart_next();
        c.add(0, 40, 1);
        c.advance();
        assert_eq!(c.done_and_rates(), (40.0, vec![40.0; 3]));
        c.advance();
        assert_eq!(c.done_and_rates(), (0.0, vec![0.0; 3]));
    }

    /// Per pass to come, the rows' thread time and the costliest row's: each row's ray queries
    /// in the pass at its own time per query.
    #[test]
    fn work_left_costs_each_pass_by_its_rows() {
        // Passes of 4 and 8 samples to come; row 0's pixels make 3 queries a sample in both
        // passes, row 1's one pixel 1 in the first only.
        let w = WorkLeft { sizes: vec![4, 8], rays: vec![3.0, 3.0, 1.0, 0.0], samples: 0 };
        let c = w.pass_costs(&[10.0, 100.0]);
        assert_eq!(c, vec![(120.0 + 400.0, 400.0), (240.0, 240.0)]);
        assert_eq!(WorkLeft { sizes: vec![], rays: vec![], samples: 0 }.pass_costs(&[1.0]), vec![]);
    }

    /// Without adaptive sampling every pixel takes every pass to come; with it, a converged
    /// pixel takes none and the others take passes up to the one in which they are predicted to
    /// converge. Each brings its own ray queries per sample so far.
    #[test]
    fn work_left_follows_each_pixels_prediction() {
        use crate::image::film::{Film, Region, SampleValue};
        let plan = passes(64); // 1, 1, 2, 4, 8, 16, 16, 16: ends 1, 2, 4, 8, 16, 32, 48, 64
        let mut film = Film::new(3, 1, Region::full(3, 1));
        // 16 samples each: pixel 0 constant (converged), pixels 1 and 2 noisy; 1, 2 and 4 ray
        // queries a sample.
        for (i, px) in film.pixels.iter_mut().enumerate() {
            for k in 0..16 {
                let v = match i {
                    0 => 1.0,
                    1 => [0.9, 1.1][k % 2],
                    _ => [0.0, 2.0][k % 2],
                };
                let s = SampleValue { radiance: Vec3::splat(v), ..SampleValue::BLACK };
                px.add(&s);
                px.track(&s);
            }
        }
        let rays = [16, 32, 64];
        let w = work_left(&film, &rays, 3, None, &plan, 5);
        assert_eq!((w.sizes.clone(), w.rays.clone(), w.samples), (vec![16, 16, 16], vec![7.0; 3], 3 * 48));
        let a = AdaptiveSampling { threshold: 0.02, min_spp: 16 };
        let need: Vec<u32> = film.pixels.iter().map(|p| p.samples_needed(&a, 64)).collect();
        assert_eq!(need[0], 16, "{need:?}");
        assert!(need[1] > 16 && need[1] <= 32 && need[2] > 48, "{need:?}");
        // After pass 5 (16 samples): pixel 1 takes pass 6 only, pixel 2 passes 6 to 8.
        let w = work_left(&film, &rays, 3, Some(a), &plan, 5);
        assert_eq!((w.rays.clone(), w.samples), (vec![6.0, 4.0, 4.0], 16 * 4));
    }

    #[test]
    fn passes_sum_to_spp() {
        for spp in [0u32, 1, 2, 3, 16, 64, 100, 1024] {
            let p = passes(spp);
            assert_eq!(p.iter().sum::<u32>(), spp);
            assert!(p.iter().all(|&n| (1..=16).contains(&n)));
        }
        assert_eq!(passes(8), vec![1, 1, 2, 4]);
        assert_eq!(pass_ends(70), vec![1, 2, 4, 8, 16, 32, 48, 64, 70]);
    }
}
