//! Load an 8192×4096 light-depth map and build its sampling tables: wall time and resident
//! bytes per pixel; and the map's depth surface over the whole map (nothing modelled, as in
//! `scenes/validation/cycles_unmodelled.toml`): its build time, triangles and bytes. The map is synthetic (smooth HDR radiance with a few hot spots, depth of a
//! box room in A), written once as an RGBA half-float ZIP-compressed EXR — the convention of the
//! method's Blender add-on — into a temporary folder.
//!
//! Run: `cargo bench --bench map` (set `LIGHTDEPTH_BENCH_W`/`_H` for another size).

use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use exr::prelude::{Blocks, Compression, Image, Layer, LayerAttributes, LineOrder};
use exr::prelude::{Encoding, SpecificChannels, WritableImage};
use glam::Vec3;
use lightdepth::map::equirect::{pixel_center_uv, uv_to_dir};
use lightdepth::map::{LightDepthMap, MapSpec, MapTransform};
use lightdepth::method::depth_surface::DepthSurface;

fn dims() -> (usize, usize) {
    let get = |k: &str, d: usize| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    (get("LIGHTDEPTH_BENCH_W", 8192), get("LIGHTDEPTH_BENCH_H", 4096))
}

fn write_map(path: &Path, w: usize, h: usize) {
    let pixel = move |pos: exr::math::Vec2<usize>| {
        let (x, y) = (pos.0, pos.1);
        let d = uv_to_dir(pixel_center_uv(x, y, w, h));
        // Box room 4 × 3.2 × 2.4 seen from (0.4, 0.2, 1.5): radial distance to the walls.
        let o = Vec3::new(0.4, 0.2, 1.5);
        let (lo, hi) = (Vec3::new(-2.0, -1.6, 0.0), Vec3::new(2.0, 1.6, 2.4));
        let mut t = f32::INFINITY;
        for a in 0..3 {
            if d[a] > 1e-6 {
                t = t.min((hi[a] - o[a]) / d[a]);
            } else if d[a] < -1e-6 {
                t = t.min((lo[a] - o[a]) / d[a]);
            }
        }
        let base = 0.2 + 0.8 * (0.5 + 0.5 * (8.0 * d.x).sin() * (5.0 * d.y).cos());
        let hot = if d.z > 0.95 { 2000.0 } else { 0.0 }
            + if (d - Vec3::new(0.6, 0.6, 0.52).normalize()).length() < 0.02 { 6e4 } else { 0.0 };
        let r = base + hot;
        (half::f16::from_f32(r), half::f16::from_f32(r * 0.9), half::f16::from_f32(r * 0.8), half::f16::from_f32(t))
    };
    let channels = SpecificChannels::rgba(pixel);
    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let layer = Layer::new((w, h), LayerAttributes::default(), encoding, channels);
    Image::from_layer(layer).write().to_file(path).expect("write the benchmark map");
}

fn rss_kib(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse().ok()
}

fn setup() -> (PathBuf, PathBuf, usize, usize) {
    let (w, h) = dims();
    let dir = std::env::temp_dir().join(format!("lightdepth-bench-map-{w}x{h}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("map.exr");
    if !file.is_file() {
        let t = Instant::now();
        write_map(&file, w, h);
        eprintln!(
            "wrote {} ({:.1} MB) in {:.2?}",
            file.display(),
            std::fs::metadata(&file).map_or(0.0, |m| m.len() as f64 / 1e6),
            t.elapsed()
        );
    }
    (dir, file, w, h)
}

fn bench(c: &mut Criterion) {
    let (dir, _file, w, h) = setup();
    let mut spec = MapSpec::new("map.exr");
    spec.transform = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let n = (w * h) as f64;

    // One measured load for the resident-memory figures.
    let rss0 = rss_kib("VmRSS:").unwrap_or(0);
    let t = Instant::now();
    let map = LightDepthMap::load(&spec, &dir).expect("load");
    let dt = t.elapsed();
    let rss1 = rss_kib("VmRSS:").unwrap_or(0);
    let hwm = rss_kib("VmHWM:").unwrap_or(0);
    eprintln!(
        "{w}x{h}: load + tables {:.2?}; heap held by the map {:.2} B/pixel; RSS growth {:.2} B/pixel; peak RSS {:.0} MiB",
        dt,
        map.heap_bytes() as f64 / n,
        (rss1.saturating_sub(rss0) * 1024) as f64 / n,
        hwm as f64 / 1024.0
    );
    assert!(map.has_depth());
    let t = Instant::now();
    let surface = DepthSurface::build(&map, None);
    let dt = t.elapsed();
    let mesh = surface.to_mesh();
    eprintln!(
        "{w}x{h}: depth surface {:.2?}, {} triangles, {:.1} MB held ({:.1} MB as a mesh)",
        dt,
        mesh.indices.len(),
        surface.heap_bytes() as f64 / 1e6,
        (mesh.positions.len() * 12 + mesh.indices.len() * 12) as f64 / 1e6
    );
    drop((surface, mesh));
    // Pixels for the table-only measurement.
    let radiance: Vec<Vec3> = (0..w * h).map(|i| map.pixel_radiance(i % w, i / w)).collect();
    drop(map);

    let mut g = c.benchmark_group("map");
    g.sample_size(10);
    g.bench_function(format!("load_exr_and_build_tables_{w}x{h}"), |b| {
        b.iter(|| LightDepthMap::load(&spec, &dir).expect("load"))
    });
    let map = LightDepthMap::load(&spec, &dir).expect("load");
    g.bench_function(format!("depth_surface_{w}x{h}"), |b| b.iter(|| DepthSurface::build(&map, None)));
    drop(map);
    g.bench_function(format!("build_tables_from_pixels_{w}x{h}"), |b| {
        b.iter_batched(
            || radiance.clone(),
            |r| LightDepthMap::from_pixels(w, h, r, None, MapTransform::default(), None).expect("build"),
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
