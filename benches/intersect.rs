//! Ray-engine throughput: Embree (through our wrapper) vs our CWBVH backend vs raw obvhs, on the
//! Stanford dragon and on a procedural mesh, for closest-hit and occlusion queries with coherent
//! (pinhole camera) and incoherent (cosine bounce) rays; plus the wrapper's overhead over bare
//! `rtcIntersect1`, filter callback vs geometry masks, and build time and memory.
//!
//! `LIGHTDEPTH_BENCH_QUICK=engines` prints only the engine comparison lines (`ENGINE case
//! contender Mrays/s`) that `scripts/bench-engines.sh` collects from an Embree 3 and an Embree 4
//! build run alternately.
//!
//! Everything runs single-threaded inside `lightdepth::accel::thread_pool(1)` (FTZ/DAZ set), so
//! the numbers are per core. Fetch the dragon first with `benches/fetch_dragon.sh`; without it the
//! dragon benches are skipped with a message. `LIGHTDEPTH_DRAGON` overrides the file path.

use std::hint::black_box;
use std::io::Read;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput};
use glam::{Vec3, Vec3A};
use lightdepth::accel::{
    BuildQuality, BvhEngine, EmbreeEngine, EmbreeOptions, MeshInput, OcclusionMode, RayEngine, thread_pool,
};
use lightdepth::core::ray::{Ray, offset_origin_coarse};
use lightdepth::core::visibility::PrimClass;
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;

/// Rays per benchmark iteration (criterion reports rays/s with Throughput::Elements).
const BATCH: usize = 1 << 16;

struct Mesh {
    name: String,
    positions: Vec<Vec3>,
    indices: Vec<[u32; 3]>,
    class: PrimClass,
}

impl Mesh {
    fn input(&self) -> MeshInput<'_> {
        MeshInput { name: &self.name, positions: &self.positions, indices: &self.indices, class: self.class }
    }
    fn with_class(&self, class: PrimClass) -> Mesh {
        Mesh { name: self.name.clone(), positions: self.positions.clone(), indices: self.indices.clone(), class }
    }
    fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), p| (a.min(*p), b.max(*p)))
    }
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32 / (1u64 << 24) as f32
    }
}

// ---------------------------------------------------------------------------------------------
// Scenes

fn load_dragon() -> Option<Mesh> {
    let path = std::env::var("LIGHTDEPTH_DRAGON")
        .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/data/dragon_vrip.ply.gz").to_string());
    let file = match std::fs::File::open(&path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("SKIP dragon benches: cannot open {path} ({e}); run benches/fetch_dragon.sh first");
            return None;
        }
    };
    let mut bytes = Vec::new();
    if let Err(e) = flate2::read::GzDecoder::new(file).read_to_end(&mut bytes) {
        eprintln!("SKIP dragon benches: {path} is not a readable gzip file ({e})");
        return None;
    }
    let parser = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new();
    let ply = match parser.read_ply(&mut bytes.as_slice()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("SKIP dragon benches: cannot parse {path} ({e})");
            return None;
        }
    };
    use ply_rs_bw::ply::Property as P;
    let scalar = |p: Option<&P>| match p {
        Some(P::Float(v)) => *v,
        Some(P::Double(v)) => *v as f32,
        _ => f32::NAN,
    };
    let positions: Vec<Vec3> = ply
        .payload
        .get("vertex")?
        .iter()
        .map(|v| Vec3::new(scalar(v.get("x")), scalar(v.get("y")), scalar(v.get("z"))))
        .collect();
    let mut indices = Vec::new();
    for f in ply.payload.get("face")? {
        let list: Vec<u32> = match f.get("vertex_indices").or_else(|| f.get("vertex_index")) {
            Some(P::ListInt(l)) => l.iter().map(|&i| i as u32).collect(),
            Some(P::ListUInt(l)) => l.clone(),
            _ => continue,
        };
        for k in 1..list.len().saturating_sub(1) {
            indices.push([list[0], list[k], list[k + 1]]);
        }
    }
    Some(Mesh { name: "dragon".into(), positions, indices, class: PrimClass::Synthetic })
}

/// Closed noisy UV sphere (rings × segs quads) plus scattered slivers, ~270k triangles.
fn procedural() -> Mesh {
    let (rings, segs) = (256u32, 512u32);
    let radius = |d: Vec3| 1.0 + 0.05 * (9.0 * d.x).sin() * (7.0 * d.y).cos() + 0.02 * (23.0 * d.z + 1.0).sin();
    let mut positions = vec![Vec3::Z * radius(Vec3::Z)];
    for r in 1..rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segs {
            let ph = std::f32::consts::TAU * s as f32 / segs as f32;
            let d = Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            positions.push(d * radius(d));
        }
    }
    positions.push(-Vec3::Z * radius(-Vec3::Z));
    let south = positions.len() as u32 - 1;
    let at = |r: u32, s: u32| 1 + (r - 1) * segs + (s % segs);
    let mut indices = Vec::new();
    for s in 0..segs {
        indices.push([0, at(1, s), at(1, s + 1)]);
        indices.push([south, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segs {
            indices.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            indices.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    let mut rng = Rng(42);
    for _ in 0..10_000 {
        let c = Vec3::new(rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5) * 3.0;
        let a = Vec3::new(rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5).normalize_or(Vec3::X) * 0.2;
        let b = a.any_orthonormal_vector() * 2e-3;
        let n = positions.len() as u32;
        positions.extend([c - a, c + a, c + b]);
        indices.push([n, n + 1, n + 2]);
    }
    Mesh { name: "procedural".into(), positions, indices, class: PrimClass::Synthetic }
}

// ---------------------------------------------------------------------------------------------
// Rays

struct RaySets {
    camera: Vec<Ray>,
    bounce: Vec<Ray>,
    shadow: Vec<Ray>,
    bounce_segments: Vec<Ray>,
}

/// Pinhole camera rays (256 × 256), cosine bounce rays from their first hits, shadow segments
/// from the first hits to a point light, and the bounce rays cut to the scene's size.
fn ray_sets(mesh: &Mesh, engine: &dyn RayEngine) -> RaySets {
    let (lo, hi) = mesh.bounds();
    let center = (lo + hi) * 0.5;
    let diag = (hi - lo).length();
    let eye = center + Vec3::new(0.35, 0.25, 1.0).normalize() * diag * 1.1;
    let fwd = (center - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let side = (BATCH as f32).sqrt() as usize;
    let tan = (20f32).to_radians().tan();
    let mut camera = Vec::with_capacity(BATCH);
    for y in 0..side {
        for x in 0..side {
            let sx = ((x as f32 + 0.5) / side as f32 * 2.0 - 1.0) * tan;
            let sy = ((y as f32 + 0.5) / side as f32 * 2.0 - 1.0) * tan;
            camera.push(Ray::new(eye, (fwd + right * sx + up * sy).normalize()));
        }
    }
    let light = center + up * diag;
    let mut rng = Rng(7);
    let firsts: Vec<(Vec3, Vec3)> = camera
        .iter()
        .filter_map(|r| {
            let h = engine.intersect(r)?;
            let mut n = h.ng.normalize_or_zero();
            if n.dot(r.dir) > 0.0 {
                n = -n;
            }
            Some((offset_origin_coarse(r.at(h.t), n), n))
        })
        .collect();
    assert!(!firsts.is_empty(), "the camera sees nothing of {}", mesh.name);
    let mut bounce = Vec::with_capacity(BATCH);
    let mut shadow = Vec::with_capacity(BATCH);
    for i in 0..BATCH {
        let (p, n) = firsts[i % firsts.len()];
        // Cosine-distributed direction around n.
        let (u1, u2) = (rng.f(), rng.f());
        let (r, phi) = (u1.sqrt(), std::f32::consts::TAU * u2);
        let t = n.any_orthonormal_vector();
        let b = n.cross(t);
        let d = t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt();
        bounce.push(Ray::new(p, d));
        shadow.push(Ray::segment(p, light, 1e-3));
    }
    let bounce_segments = bounce.iter().map(|r| Ray { tfar: diag * 0.5, ..*r }).collect();
    eprintln!(
        "rays {}: {} of {} camera rays hit; {} bounce rays, {} shadow segments",
        mesh.name,
        firsts.len(),
        camera.len(),
        bounce.len(),
        shadow.len()
    );
    RaySets { camera, bounce, shadow, bounce_segments }
}

// ---------------------------------------------------------------------------------------------
// Raw obvhs: its own builder, its own `ray_traverse` and `Triangle::intersect`.

struct RawObvhs {
    bvh: CwBvh,
    tris: Vec<Triangle>,
}

impl RawObvhs {
    fn new(meshes: &[&Mesh]) -> RawObvhs {
        let tris: Vec<Triangle> = meshes
            .iter()
            .flat_map(|m| {
                m.indices.iter().map(|t| {
                    let [a, b, c] = t.map(|i| Vec3A::from(m.positions[i as usize]));
                    Triangle { v0: a, v1: b, v2: c }
                })
            })
            .collect();
        let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
        RawObvhs { bvh, tris }
    }
    fn ray(r: &Ray) -> obvhs::ray::Ray {
        obvhs::ray::Ray::new(r.org.into(), r.dir.into(), r.tnear, r.tfar)
    }
    fn intersect(&self, r: &Ray) -> bool {
        let mut hit = RayHit::none();
        self.bvh.ray_traverse(Self::ray(r), &mut hit, |ray, id| {
            self.tris[self.bvh.primitive_indices[id] as usize].intersect(ray)
        })
    }
    fn occluded(&self, r: &Ray) -> bool {
        !self.bvh.ray_traverse_miss(Self::ray(r), |ray, id| {
            self.tris[self.bvh.primitive_indices[id] as usize].intersect(ray)
        })
    }
}

// ---------------------------------------------------------------------------------------------

fn count_hits(engine: &dyn RayEngine, rays: &[Ray]) -> usize {
    rays.iter().filter(|r| engine.intersect(r).is_some()).count()
}

fn count_occluded(engine: &dyn RayEngine, rays: &[Ray], origin: PrimClass) -> usize {
    rays.iter().filter(|r| engine.occluded(r, origin)).count()
}

/// Min-of-N wall time of `f` over the batch, in Mrays/s, interleaving the contenders so that
/// the machine's load hits them alike (`LIGHTDEPTH_BENCH_QUICK` tuning aid, not criterion).
fn interleaved_min(label: &str, n: usize, contenders: &[(&str, &dyn Fn() -> usize)]) {
    let mut best = vec![f64::MAX; contenders.len()];
    for _ in 0..n {
        for (k, (_, f)) in contenders.iter().enumerate() {
            let t = Instant::now();
            black_box(f());
            best[k] = best[k].min(t.elapsed().as_secs_f64());
        }
    }
    let line: Vec<String> =
        contenders.iter().zip(&best).map(|((name, _), t)| format!("{name} {:.3}", BATCH as f64 / t / 1e6)).collect();
    eprintln!("MIN-OF-{n} {label} Mrays/s: {}", line.join(", "));
}

/// The camera rays (a square raster, row by row) reordered into 4 × 4 tiles: consecutive chunks
/// of 16 are the coherent batches of one pixel's samples.
fn tiles_of_16(camera: &[Ray]) -> Vec<Ray> {
    let side = (camera.len() as f64).sqrt() as usize;
    let mut out = Vec::with_capacity(camera.len());
    for ty in (0..side).step_by(4) {
        for tx in (0..side).step_by(4) {
            for y in ty..(ty + 4).min(side) {
                for x in tx..(tx + 4).min(side) {
                    out.push(camera[y * side + x]);
                }
            }
        }
    }
    out
}

fn count_coherent_hits(engine: &dyn RayEngine, rays: &[Ray]) -> usize {
    let mut hits = [None; 16];
    let mut n = 0;
    for chunk in rays.chunks(16) {
        let h = &mut hits[..chunk.len()];
        engine.intersect_coherent(chunk, h);
        n += h.iter().filter(|h| h.is_some()).count();
    }
    n
}

/// Embree (this build's major version) against the BVH, and against bare Embree calls, on the
/// dragon: one `ENGINE case contender Mrays/s` line per contender and case (min of 7 interleaved
/// runs), for `scripts/bench-engines.sh` to collect across an Embree 3 and an Embree 4 build.
fn engines(dragon: &Mesh) {
    let e = format!("embree{}", lightdepth::accel::embree::MAJOR);
    let inp = [dragon.input()];
    let embree = EmbreeEngine::new(&inp).expect("embree build");
    let bvh = BvhEngine::new(&inp).expect("bvh build");
    let sets = ray_sets(dragon, &embree);
    let tiles = tiles_of_16(&sets.camera);
    // The filter's scene: the dragon as support beside a synthetic ball (as in `filter_vs_mask`).
    let support = dragon.with_class(PrimClass::Support);
    let (lo, hi) = dragon.bounds();
    let mut ball = procedural();
    ball.indices.truncate(2 * 512 * 255);
    let r = (hi - lo).length() * 0.15;
    let at = Vec3::new(hi.x + r, (lo.y + hi.y) * 0.5, (lo.z + hi.z) * 0.5);
    ball.positions.iter_mut().for_each(|p| *p = at + *p * r);
    ball.name = "ball".into();
    let scene = [support.input(), ball.input()];
    let filter = EmbreeEngine::new(&scene).expect("embree");
    let filter_bvh = BvhEngine::new(&scene).expect("bvh");
    let segs = &sets.bounce_segments;
    let n = 7;
    type Contenders<'a> = Vec<(String, Box<dyn Fn() -> usize + 'a>)>;
    let cases: Vec<(&str, &[Ray], Contenders)> = vec![
        (
            "closest/incoherent",
            &sets.bounce,
            vec![
                (e.clone(), Box::new(|| count_hits(&embree, &sets.bounce))),
                ("bvh".into(), Box::new(|| count_hits(&bvh, &sets.bounce))),
            ],
        ),
        (
            "closest/coherent-packets",
            &tiles,
            vec![
                (e.clone(), Box::new(|| count_coherent_hits(&embree, &tiles))),
                ("bvh".into(), Box::new(|| count_coherent_hits(&bvh, &tiles))),
            ],
        ),
        (
            "occluded/filter-rejects-much",
            segs,
            vec![
                (e.clone(), Box::new(|| count_occluded(&filter, segs, PrimClass::Support))),
                ("bvh".into(), Box::new(|| count_occluded(&filter_bvh, segs, PrimClass::Support))),
            ],
        ),
        (
            "occluded/filter-rejects-nothing",
            segs,
            vec![
                (e.clone(), Box::new(|| count_occluded(&filter, segs, PrimClass::Synthetic))),
                ("bvh".into(), Box::new(|| count_occluded(&filter_bvh, segs, PrimClass::Synthetic))),
            ],
        ),
        (
            "overhead/incoherent",
            &sets.bounce,
            vec![
                (format!("raw-{e}"), Box::new(|| embree.raw_intersect1_batch(&sets.bounce).0)),
                (format!("wrapper-{e}"), Box::new(|| count_hits(&embree, &sets.bounce))),
            ],
        ),
    ];
    for (case, rays, contenders) in &cases {
        let answers: Vec<usize> = contenders.iter().map(|(_, f)| f()).collect();
        eprintln!("check {case}: {answers:?}");
        let mut best = vec![f64::MAX; contenders.len()];
        for _ in 0..n {
            for (k, (_, f)) in contenders.iter().enumerate() {
                let t = Instant::now();
                black_box(f());
                best[k] = best[k].min(t.elapsed().as_secs_f64());
            }
        }
        for ((name, _), t) in contenders.iter().zip(&best) {
            println!("ENGINE {case} {name} {:.4}", rays.len() as f64 / t / 1e6);
        }
    }
}

fn queries(c: &mut Criterion, mesh: &Mesh) {
    let inp = [mesh.input()];
    let embree = EmbreeEngine::new(&inp).expect("embree build");
    let bvh = BvhEngine::new(&inp).expect("bvh build");
    let st = bvh.build_stats();
    eprintln!(
        "BUILD-IN-QUERIES {} bvh: {:.3} s ({:.3} s per million), {:.1} bytes/triangle",
        mesh.name,
        st.build_seconds,
        st.build_seconds * 1e6 / st.triangles as f64,
        st.bytes as f64 / st.triangles as f64
    );
    let raw = RawObvhs::new(&[mesh]);
    let sets = ray_sets(mesh, &embree);
    let s = &mesh.name;
    if std::env::var_os("LIGHTDEPTH_BENCH_QUICK").is_some() {
        let o = PrimClass::Synthetic;
        interleaved_min(
            &format!("closest/incoherent/{s}"),
            15,
            &[
                ("embree", &|| count_hits(&embree, &sets.bounce)),
                ("bvh", &|| count_hits(&bvh, &sets.bounce)),
                ("obvhs", &|| sets.bounce.iter().filter(|r| raw.intersect(r)).count()),
            ],
        );
        interleaved_min(
            &format!("closest/coherent/{s}"),
            15,
            &[
                ("embree", &|| count_hits(&embree, &sets.camera)),
                ("bvh", &|| count_hits(&bvh, &sets.camera)),
                ("obvhs", &|| sets.camera.iter().filter(|r| raw.intersect(r)).count()),
            ],
        );
        interleaved_min(
            &format!("occluded/incoherent/{s}"),
            15,
            &[
                ("embree", &|| count_occluded(&embree, &sets.bounce_segments, o)),
                ("bvh", &|| count_occluded(&bvh, &sets.bounce_segments, o)),
                ("obvhs", &|| sets.bounce_segments.iter().filter(|r| raw.occluded(r)).count()),
            ],
        );
        interleaved_min(
            &format!("overhead/incoherent/{s}"),
            15,
            &[
                ("raw-rtcIntersect1", &|| embree.raw_intersect1_batch(&sets.bounce).0),
                ("wrapper-intersect", &|| count_hits(&embree, &sets.bounce)),
            ],
        );
        return;
    }

    for (kind, rays) in [("coherent", &sets.camera), ("incoherent", &sets.bounce)] {
        let (e, b, o) =
            (count_hits(&embree, rays), count_hits(&bvh, rays), rays.iter().filter(|r| raw.intersect(r)).count());
        eprintln!("check {s} closest {kind}: hits embree {e}, bvh {b}, obvhs {o}");
        let mut g = c.benchmark_group(format!("closest/{kind}/{s}"));
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_function("embree", |bch| bch.iter(|| black_box(count_hits(&embree, rays))));
        g.bench_function("bvh", |bch| bch.iter(|| black_box(count_hits(&bvh, rays))));
        g.bench_function("obvhs", |bch| bch.iter(|| black_box(rays.iter().filter(|r| raw.intersect(r)).count())));
        g.finish();
        interleaved_min(
            &format!("closest/{kind}/{s}"),
            9,
            &[
                ("embree", &|| count_hits(&embree, rays)),
                ("bvh", &|| count_hits(&bvh, rays)),
                ("obvhs", &|| rays.iter().filter(|r| raw.intersect(r)).count()),
            ],
        );
    }
    for (kind, rays) in [("coherent", &sets.shadow), ("incoherent", &sets.bounce_segments)] {
        let o = PrimClass::Synthetic;
        let (e, b, r) = (
            count_occluded(&embree, rays, o),
            count_occluded(&bvh, rays, o),
            rays.iter().filter(|r| raw.occluded(r)).count(),
        );
        eprintln!("check {s} occlusion {kind}: occluded embree {e}, bvh {b}, obvhs {r}");
        let mut g = c.benchmark_group(format!("occluded/{kind}/{s}"));
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_function("embree", |bch| bch.iter(|| black_box(count_occluded(&embree, rays, o))));
        g.bench_function("bvh", |bch| bch.iter(|| black_box(count_occluded(&bvh, rays, o))));
        g.bench_function("obvhs", |bch| bch.iter(|| black_box(rays.iter().filter(|r| raw.occluded(r)).count())));
        g.finish();
        interleaved_min(
            &format!("occluded/{kind}/{s}"),
            9,
            &[
                ("embree", &|| count_occluded(&embree, rays, o)),
                ("bvh", &|| count_occluded(&bvh, rays, o)),
                ("obvhs", &|| rays.iter().filter(|r| raw.occluded(r)).count()),
            ],
        );
    }

    // The wrapper's overhead over bare rtcIntersect1 (same scene, same rays).
    let mut g = c.benchmark_group(format!("overhead/incoherent/{s}"));
    g.throughput(Throughput::Elements(sets.bounce.len() as u64));
    eprintln!("check {s} raw rtcIntersect1 hits {}", embree.raw_intersect1_batch(&sets.bounce).0);
    g.bench_function("raw-rtcIntersect1", |bch| bch.iter(|| black_box(embree.raw_intersect1_batch(&sets.bounce))));
    g.bench_function("wrapper-intersect", |bch| bch.iter(|| black_box(count_hits(&embree, &sets.bounce))));
    g.finish();
    interleaved_min(
        &format!("overhead/incoherent/{s}"),
        9,
        &[
            ("raw-rtcIntersect1", &|| embree.raw_intersect1_batch(&sets.bounce).0),
            ("wrapper-intersect", &|| count_hits(&embree, &sets.bounce)),
        ],
    );
}

/// Filter callback vs geometry masks. The dragon is *support* and a synthetic ball sits beside
/// it; bounce segments leave the dragon. From a synthetic origin the table rejects nothing
/// (support blocks): the filter runs on every candidate hit and accepts. From a support origin
/// it rejects every dragon hit: the filter makes traversal go on, masks skip the dragon.
/// The baseline is the same dragon as *synthetic* (no callback installed at all).
fn filter_vs_mask(c: &mut Criterion, dragon: &Mesh) {
    let support = dragon.with_class(PrimClass::Support);
    let (lo, hi) = dragon.bounds();
    let mut ball = procedural();
    ball.indices.truncate(2 * 512 * 255); // the sphere only, no slivers
    let r = (hi - lo).length() * 0.15;
    let at = Vec3::new(hi.x + r, (lo.y + hi.y) * 0.5, (lo.z + hi.z) * 0.5);
    ball.positions.iter_mut().for_each(|p| *p = at + *p * r);
    ball.name = "ball".into();
    let scene = [support.input(), ball.input()];
    let baseline_scene = [dragon.input(), ball.input()];
    let filter = EmbreeEngine::new(&scene).expect("embree");
    let mask =
        EmbreeEngine::with_options(&scene, EmbreeOptions { occlusion: OcclusionMode::Mask, ..Default::default() })
            .expect("embree");
    let baseline = EmbreeEngine::new(&baseline_scene).expect("embree");
    let bvh = BvhEngine::new(&scene).expect("bvh");
    let rays = ray_sets(dragon, &baseline).bounce_segments;
    for (case, origin) in [("rejects-nothing", PrimClass::Synthetic), ("rejects-much", PrimClass::Support)] {
        eprintln!(
            "check filter/{case}: occluded filter {}, mask {}, bvh {}, baseline {}",
            count_occluded(&filter, &rays, origin),
            count_occluded(&mask, &rays, origin),
            count_occluded(&bvh, &rays, origin),
            count_occluded(&baseline, &rays, PrimClass::Synthetic)
        );
        let mut g = c.benchmark_group(format!("visibility/{case}/dragon"));
        g.throughput(Throughput::Elements(rays.len() as u64));
        if origin == PrimClass::Synthetic {
            g.bench_function("embree-no-callback", |b| {
                b.iter(|| black_box(count_occluded(&baseline, &rays, PrimClass::Synthetic)))
            });
        }
        g.bench_function("embree-filter", |b| b.iter(|| black_box(count_occluded(&filter, &rays, origin))));
        g.bench_function("embree-mask", |b| b.iter(|| black_box(count_occluded(&mask, &rays, origin))));
        g.bench_function("bvh", |b| b.iter(|| black_box(count_occluded(&bvh, &rays, origin))));
        g.finish();
        interleaved_min(
            &format!("visibility/{case}/dragon"),
            9,
            &[
                ("embree-no-callback", &|| count_occluded(&baseline, &rays, PrimClass::Synthetic)),
                ("embree-filter", &|| count_occluded(&filter, &rays, origin)),
                ("embree-mask", &|| count_occluded(&mask, &rays, origin)),
                ("bvh", &|| count_occluded(&bvh, &rays, origin)),
            ],
        );
    }
}

fn builds(c: &mut Criterion, mesh: &Mesh) {
    let inp = [mesh.input()];
    let one = EmbreeOptions { quality: BuildQuality::Medium, build_threads: 1, ..Default::default() };
    let all = EmbreeOptions { quality: BuildQuality::Medium, build_threads: 0, ..Default::default() };
    // One measured build of each for the report (bytes do not vary between runs).
    for (name, stats, peak) in [
        ("embree-medium-1thread", {
            let e = EmbreeEngine::with_options(&inp, one).unwrap();
            (e.build_stats(), e.peak_embree_bytes())
        }),
        ("embree-medium-allthreads", {
            let e = EmbreeEngine::with_options(&inp, all).unwrap();
            (e.build_stats(), e.peak_embree_bytes())
        }),
        ("bvh-1thread", {
            let b = BvhEngine::new(&inp).unwrap();
            (b.build_stats(), 0)
        }),
    ]
    .map(|(n, (s, p))| (n, s, p))
    {
        eprintln!(
            "BUILD {} {name}: {} triangles, {:.3} s ({:.3} s per million), {} bytes = {:.1} bytes/triangle{}",
            mesh.name,
            stats.triangles,
            stats.build_seconds,
            stats.build_seconds * 1e6 / stats.triangles as f64,
            stats.bytes,
            stats.bytes as f64 / stats.triangles as f64,
            if peak > 0 {
                format!(", Embree peak {:.1} bytes/triangle", peak as f64 / stats.triangles as f64)
            } else {
                String::new()
            }
        );
    }
    let mut g = c.benchmark_group(format!("build/{}", mesh.name));
    g.sample_size(10).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_millis(100));
    g.throughput(Throughput::Elements(mesh.indices.len() as u64));
    g.bench_function(BenchmarkId::from_parameter("embree-medium-1thread"), |b| {
        b.iter(|| EmbreeEngine::with_options(&inp, one).unwrap())
    });
    g.bench_function(BenchmarkId::from_parameter("embree-medium-allthreads"), |b| {
        b.iter(|| EmbreeEngine::with_options(&inp, all).unwrap())
    });
    g.bench_function(BenchmarkId::from_parameter("bvh-1thread"), |b| b.iter(|| BvhEngine::new(&inp).unwrap()));
    g.finish();
}

fn main() {
    let pool = thread_pool(1).expect("thread pool");
    pool.install(|| {
        let mut c = Criterion::default()
            .sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2))
            .configure_from_args();
        let t = Instant::now();
        let dragon = load_dragon();
        if let Some(d) = &dragon {
            eprintln!(
                "dragon: {} vertices, {} triangles, loaded in {:.1} s",
                d.positions.len(),
                d.indices.len(),
                t.elapsed().as_secs_f64()
            );
        }
        // LIGHTDEPTH_BENCH_QUICK=1: only the dragon query benches (for tuning; skips the rest of the setup).
        let quick = std::env::var_os("LIGHTDEPTH_BENCH_QUICK").is_some();
        if std::env::var("LIGHTDEPTH_BENCH_QUICK").as_deref() == Ok("engines") {
            match &dragon {
                Some(d) => engines(d),
                None => eprintln!("SKIP the engine comparison: no dragon (make bench-data)"),
            }
            return;
        }
        if let Some(d) = &dragon {
            queries(&mut c, d);
        }
        // LIGHTDEPTH_BENCH_QUICK=all: the procedural mesh's query benches too.
        let proc_mesh = procedural();
        if quick && std::env::var("LIGHTDEPTH_BENCH_QUICK").as_deref() != Ok("all") {
            c.final_summary();
            return;
        }
        queries(&mut c, &proc_mesh);
        if quick {
            c.final_summary();
            return;
        }
        if let Some(d) = &dragon {
            filter_vs_mask(&mut c, d);
            builds(&mut c, d);
        }
        builds(&mut c, &proc_mesh);
        c.final_summary();
    });
}
