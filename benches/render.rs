//! Render benchmark (a bench binary, not criterion: one frame takes seconds).
//!
//! `cargo bench --bench render` renders the default scene (scenes/default.toml, 640x360, 64 spp)
//! on both backends, interleaved, `RUNS` times each, and reports the median time, samples per
//! second and ray queries per second inside the render. On the same scene it then times a raw
//! intersection loop — a pass of 16 camera rays per pixel traced as one coherent batch (as the
//! render traces them), a cosine-distributed bounce ray from each hit, and a shadow segment to
//! a map light — with nothing else going on, so the render's ray rate can be read as a fraction
//! of what the engine alone does. It also records every ray query of one render per backend (in
//! each thread's order) and replays exactly those queries with nothing else going on: the replay
//! time over the render time is the share of the render that the engine's own work would take at
//! its raw speed. `LIGHTDEPTH_BENCH_RUNS` overrides `RUNS`;
//! `LIGHTDEPTH_BENCH_SIZE=WxH` and `LIGHTDEPTH_BENCH_SPP` the frame;
//! `LIGHTDEPTH_BENCH_SCENE=path.toml` another scene and `LIGHTDEPTH_BENCH_LIGHTING` another
//! lighting mode (`light-depth`, `directional`, `full`). A scene without a map (or in full
//! lighting, which does not use it) has no raw loop: its shadow segments go to map lights.

use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use lightdepth::accel::{self, ALL_CLASSES, RayEngine, bvh::BvhEngine, embree::EmbreeEngine};
use lightdepth::core::ray::{Hit, Ray, offset_origin_coarse};
use lightdepth::core::visibility::PrimClass;
use lightdepth::image::film::Region;
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::{Integrator, Options};
use lightdepth::render::{RenderRequest, render};
use lightdepth::scene::{Lighting, Scene};
use lightdepth::shading::bsdf::{Frame, cosine_hemisphere};
use lightdepth::shading::sampler::Sampler;

fn env_or<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Frame1 {
    seconds: f64,
    rays: u64,
}

/// Render the default scene's camera at `w`×`h`, `spp`, timed from right after the
/// integrator's setup; `at_start` runs at that point.
fn render_timed<E: RayEngine>(
    engine: &E,
    scene: &Scene,
    map: Option<&lightdepth::map::LightDepthMap>,
    w: u32,
    h: u32,
    spp: u32,
    at_start: impl FnOnce(),
) -> Frame1 {
    let opts = Options::from_settings(&scene.settings, scene.settings.lighting);
    let integrator = Integrator::new(engine, scene, map, opts);
    let req = RenderRequest {
        camera: &scene.camera(None).unwrap().camera,
        width: w,
        height: h,
        region: Region::full(w, h),
        spp,
        seed: 1,
        sampler: scene.settings.sampler,
        passes: scene.settings.passes,
        adaptive: scene.settings.adaptive,
        filter: FilterSampler::for_filter(&scene.settings.filter),
        time_limit: None,
        interrupt: None,
        progress: false,
        cryptomatte: false,
        light_passes: false,
    };
    at_start();
    let t = Instant::now();
    let out = render(&integrator, &req);
    let seconds = t.elapsed().as_secs_f64();
    Frame1 { seconds, rays: out.counters.closest_rays + out.counters.shadow_rays }
}

/// One ray query a render made, as the integrator asked it.
#[derive(Clone, Copy)]
enum Query {
    /// A coherent batch: `len` rays of the log's `batch_rays` from `start`, among `classes`.
    Batch {
        start: u32,
        len: u32,
        classes: u32,
    },
    /// A closest hit among `classes`.
    Closest(Ray, u32),
    Occluded(Ray, PrimClass),
}

/// The queries one thread made, in its order.
#[derive(Default)]
struct Log {
    queries: Vec<Query>,
    batch_rays: Vec<Ray>,
}

/// A [`RayEngine`] that answers through `inner` and, once armed, logs every query by rayon
/// thread (arming after the integrator's setup leaves out the queries of its map scan, which the
/// timed render does not include either).
struct Recorder<'a, E> {
    inner: &'a E,
    armed: AtomicBool,
    logs: Vec<Mutex<Log>>,
}

impl<'a, E: RayEngine> Recorder<'a, E> {
    fn new(inner: &'a E) -> Self {
        Recorder {
            inner,
            armed: AtomicBool::new(false),
            logs: (0..rayon::current_num_threads() + 1).map(|_| Mutex::default()).collect(),
        }
    }

    fn record(&self, f: impl FnOnce(&mut Log)) {
        if self.armed.load(Ordering::Relaxed) {
            // Each pool thread has its own log (uncontended); anything else shares the last one.
            let i = rayon::current_thread_index().unwrap_or(self.logs.len() - 1).min(self.logs.len() - 1);
            f(&mut self.logs[i].lock().unwrap());
        }
    }

    fn record_batch(&self, rays: &[Ray], classes: u32) {
        self.record(|log| {
            let start = log.batch_rays.len() as u32;
            log.batch_rays.extend_from_slice(rays);
            log.queries.push(Query::Batch { start, len: rays.len() as u32, classes });
        });
    }
}

impl<E: RayEngine> RayEngine for Recorder<'_, E> {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.record(|l| l.queries.push(Query::Closest(*ray, ALL_CLASSES)));
        self.inner.intersect(ray)
    }

    fn intersect_coherent(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.record_batch(rays, ALL_CLASSES);
        self.inner.intersect_coherent(rays, hits)
    }

    fn intersect_among(&self, ray: &Ray, classes: u32) -> Option<Hit> {
        self.record(|l| l.queries.push(Query::Closest(*ray, classes)));
        self.inner.intersect_among(ray, classes)
    }

    fn intersect_coherent_among(&self, rays: &[Ray], hits: &mut [Option<Hit>], classes: u32) {
        self.record_batch(rays, classes);
        self.inner.intersect_coherent_among(rays, hits, classes)
    }

    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool {
        self.record(|l| l.queries.push(Query::Occluded(*ray, origin)));
        self.inner.occluded(ray, origin)
    }
}

/// Queries per replay task: long enough runs of one thread's order to keep its locality.
const REPLAY_CHUNK: usize = 4096;

/// Replay the recorded queries on `engine` in parallel (each thread's log cut into ordered
/// chunks), with nothing else going on. Returns (seconds, rays).
fn replay<E: RayEngine>(engine: &E, logs: &[Log]) -> (f64, u64) {
    let chunks: Vec<(&Log, &[Query])> =
        logs.iter().flat_map(|l| l.queries.chunks(REPLAY_CHUNK).map(move |c| (l, c))).collect();
    let t = Instant::now();
    let (hits, rays) = chunks
        .par_iter()
        .map(|(log, qs)| {
            let mut buf = [None; 64];
            let (mut hits, mut rays) = (0usize, 0u64);
            for q in qs.iter() {
                match *q {
                    Query::Batch { start, len, classes } => {
                        let rs = &log.batch_rays[start as usize..(start + len) as usize];
                        for part in rs.chunks(buf.len()) {
                            let h = &mut buf[..part.len()];
                            engine.intersect_coherent_among(part, h, classes);
                            hits += h.iter().filter(|h| h.is_some()).count();
                        }
                        rays += len as u64;
                    }
                    Query::Closest(r, classes) => {
                        hits += engine.intersect_among(&r, classes).is_some() as usize;
                        rays += 1;
                    }
                    Query::Occluded(r, c) => {
                        hits += engine.occluded(&r, c) as usize;
                        rays += 1;
                    }
                }
            }
            (hits, rays)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    std::hint::black_box(hits);
    (t.elapsed().as_secs_f64(), rays)
}

/// Camera rays per pixel in the raw set, traced together as the render traces one pass.
const RAW_BATCH: usize = 16;

/// Rays of the kinds a render traces, on this scene: per pixel, a pass of [`RAW_BATCH`] jittered
/// camera rays, and from each first hit one cosine bounce and one shadow segment to a map light.
struct RaySet {
    /// Camera rays, [`RAW_BATCH`] consecutive ones per pixel.
    camera: Vec<Ray>,
    bounce: Vec<Ray>,
    shadow: Vec<Ray>,
}

fn ray_set<E: RayEngine>(engine: &E, scene: &Scene, map: &lightdepth::map::LightDepthMap, w: u32, h: u32) -> RaySet {
    let cam = scene.camera(None).unwrap().camera.prepare(w as f32 / h as f32);
    let mut set = RaySet { camera: Vec::new(), bounce: Vec::new(), shadow: Vec::new() };
    for y in 0..h {
        for x in 0..w {
            let rays: Vec<Ray> = (0..RAW_BATCH as u32)
                .filter_map(|i| {
                    let mut s = Sampler::new((y * w + x) as u64, i, 9);
                    let j = s.next_2d();
                    let lens = s.next_2d();
                    cam.generate_ray(Vec2::new((x as f32 + j.x) / w as f32, (y as f32 + j.y) / h as f32), lens)
                })
                .collect();
            if rays.len() != RAW_BATCH {
                continue;
            }
            for (i, r) in rays.iter().enumerate() {
                let mut s = Sampler::new((y * w + x) as u64, i as u32, 9);
                s.set_dimension(2);
                if let Some(hit) = engine.intersect(r) {
                    let p = r.at(hit.t);
                    let mut n = hit.ng.normalize_or(Vec3::Z);
                    if n.dot(r.dir) > 0.0 {
                        n = -n;
                    }
                    let o = offset_origin_coarse(p, n);
                    set.bounce.push(Ray::new(o, Frame::from_normal(n).to_world(cosine_hemisphere(s.next_2d()))));
                    if let Some(ls) = map.sample(s.next_2d(), p) {
                        set.shadow.push(match ls.position {
                            Some(x) => Ray::segment(o, x, 1e-3),
                            None => Ray::new(o, ls.wi),
                        });
                    }
                }
            }
            set.camera.extend(rays);
        }
    }
    set
}

/// Ray queries per second over the set, `reps` times, in parallel on all cores: camera rays in
/// per-pixel batches through `intersect_coherent` (as the render traces them), bounce rays as
/// single closest-hit queries, shadow segments as single occlusion queries.
/// With `coherent` false, camera rays are single queries too (the loop before the render traced
/// its camera rays in batches).
fn raw_rate<E: RayEngine>(engine: &E, set: &RaySet, reps: usize, coherent: bool) -> f64 {
    let t = Instant::now();
    let mut hits = 0usize;
    for _ in 0..reps {
        hits += if coherent {
            set.camera
                .par_chunks(RAW_BATCH)
                .map(|rays| {
                    let mut h = [None; RAW_BATCH];
                    engine.intersect_coherent(rays, &mut h[..rays.len()]);
                    h.iter().filter(|h| h.is_some()).count()
                })
                .sum::<usize>()
        } else {
            set.camera.par_iter().filter(|r| engine.intersect(r).is_some()).count()
        };
        hits += set.bounce.par_iter().filter(|r| engine.intersect(r).is_some()).count();
        hits += set
            .shadow
            .par_iter()
            .filter(|r| engine.occluded(r, lightdepth::core::visibility::PrimClass::Synthetic))
            .count();
    }
    std::hint::black_box(hits);
    ((set.camera.len() + set.bounce.len() + set.shadow.len()) * reps) as f64 / t.elapsed().as_secs_f64()
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene_path =
        std::env::var("LIGHTDEPTH_BENCH_SCENE").map(Into::into).unwrap_or_else(|_| root.join("scenes/default.toml"));
    let mut scene = Scene::load(&scene_path).unwrap_or_else(|e| panic!("{}: {e}", scene_path.display()));
    if let Ok(l) = std::env::var("LIGHTDEPTH_BENCH_LIGHTING") {
        scene.settings.lighting = match l.as_str() {
            "light-depth" => Lighting::LightDepth,
            "directional" => Lighting::Directional,
            "full" => Lighting::Full,
            other => panic!("LIGHTDEPTH_BENCH_LIGHTING={other}: expected light-depth, directional or full"),
        };
    }
    let map = if scene.settings.lighting == Lighting::Full { None } else { scene.load_map().expect("map") };
    let map = map.as_ref();
    let (w, h) = std::env::var("LIGHTDEPTH_BENCH_SIZE")
        .ok()
        .and_then(|s| s.split_once('x').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?))))
        .unwrap_or((640u32, 360u32));
    let spp = env_or("LIGHTDEPTH_BENCH_SPP", 64u32);
    let runs = env_or("LIGHTDEPTH_BENCH_RUNS", 5usize);
    let inputs = scene.engine_inputs(scene.settings.lighting);
    let pool = accel::thread_pool(0).expect("pool");
    pool.install(|| {
        let embree = EmbreeEngine::new(&inputs).expect("embree");
        let bvh = BvhEngine::new(&inputs).expect("bvh");
        let (mut te, mut tb, mut re, mut rb) = (vec![], vec![], 0u64, 0u64);
        // Warm-up (E0 cache fill and page faults happen in the first render of each).
        render_timed(&embree, &scene, map, 64, 36, 1, || ());
        render_timed(&bvh, &scene, map, 64, 36, 1, || ());
        // One untimed render per backend records the queries to replay.
        let record = |logs: Vec<Mutex<Log>>| -> Vec<Log> { logs.into_iter().map(|m| m.into_inner().unwrap()).collect() };
        let rec_e = Recorder::new(&embree);
        let rec_e_rays = render_timed(&rec_e, &scene, map, w, h, spp, || rec_e.armed.store(true, Ordering::Relaxed)).rays;
        let log_e = record(rec_e.logs);
        let rec_b = Recorder::new(&bvh);
        let rec_b_rays = render_timed(&rec_b, &scene, map, w, h, spp, || rec_b.armed.store(true, Ordering::Relaxed)).rays;
        let log_b = record(rec_b.logs);
        let (mut pe, mut pb, mut pe_rays, mut pb_rays) = (vec![], vec![], 0u64, 0u64);
        for i in 0..runs {
            let a = render_timed(&embree, &scene, map, w, h, spp, || ());
            let b = render_timed(&bvh, &scene, map, w, h, spp, || ());
            let (ra, rays_a) = replay(&embree, &log_e);
            let (rb_, rays_b) = replay(&bvh, &log_b);
            eprintln!(
                "run {}: embree {:.2} s (its queries replayed {:.2} s), bvh {:.2} s (replayed {:.2} s)",
                i + 1,
                a.seconds,
                ra,
                b.seconds,
                rb_
            );
            te.push(a.seconds);
            tb.push(b.seconds);
            pe.push(ra);
            pb.push(rb_);
            re = a.rays;
            rb = b.rays;
            (pe_rays, pb_rays) = (rays_a, rays_b);
        }
        drop((log_e, log_b));
        let (me, mb) = (median(te), median(tb));
        let samples = (w * h * spp) as f64;
        let name = scene_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        println!(
            "{name}, {:?} lighting, {w}x{h}, {spp} spp, {} threads, median of {runs} runs (interleaved)",
            scene.settings.lighting,
            rayon::current_num_threads()
        );
        if let Some(map) = map {
            let set = ray_set(&embree, &scene, map, w, h);
            let (mut raw_e, mut raw_b, mut single_e, mut single_b) = (vec![], vec![], vec![], vec![]);
            for _ in 0..runs {
                raw_e.push(raw_rate(&embree, &set, 2, true));
                raw_b.push(raw_rate(&bvh, &set, 2, true));
                single_e.push(raw_rate(&embree, &set, 2, false));
                single_b.push(raw_rate(&bvh, &set, 2, false));
            }
            let (rawe, rawb) = (median(raw_e), median(raw_b));
            let (single_e, single_b) = (median(single_e), median(single_b));
            println!("| backend | time (s) | Msamples/s | Mrays/s in render | raw Mrays/s, same scene | render/raw | raw, camera rays single | render/raw single |");
            println!("|---|---|---|---|---|---|---|---|");
            for (name, t, rays, raw, single) in [("embree", me, re, rawe, single_e), ("bvh", mb, rb, rawb, single_b)] {
                let inr = rays as f64 / t;
                println!(
                    "| {name} | {t:.2} | {:.2} | {:.2} | {:.2} | {:.0}% | {:.2} | {:.0}% |",
                    samples / t / 1e6,
                    inr / 1e6,
                    raw / 1e6,
                    100.0 * inr / raw,
                    single / 1e6,
                    100.0 * inr / single
                );
            }
        } else {
            println!("(no map in use: no raw loop, whose shadow segments go to map lights)");
            println!("| backend | time (s) | Msamples/s | Mrays/s in render |");
            println!("|---|---|---|---|");
            for (name, t, rays) in [("embree", me, re), ("bvh", mb, rb)] {
                println!("| {name} | {t:.2} | {:.2} | {:.2} |", samples / t / 1e6, rays as f64 / t / 1e6);
            }
        }
        let (mpe, mpb) = (median(pe), median(pb));
        println!();
        println!("the render's own queries replayed (recorded renders traced {rec_e_rays} / {rec_b_rays} rays; replays {pe_rays} / {pb_rays})");
        println!("| backend | render (s) | replay of its queries (s) | replay Mrays/s | replay / render |");
        println!("|---|---|---|---|---|");
        for (name, t, p, n) in [("embree", me, mpe, pe_rays), ("bvh", mb, mpb, pb_rays)] {
            println!("| {name} | {t:.2} | {p:.2} | {:.2} | {:.0}% |", n as f64 / p / 1e6, 100.0 * p / t);
        }
        println!("bvh / embree render time: {:.2}x", mb / me);
    });
}
