//! The E0 cache against the map's own brute-force irradiance sum, on the real Blender room map:
//! the interpolated in-plane grid must stay within a stated tolerance on the floor and a table
//! top, including points close to the walls.

use glam::Vec3;
use lightdepth::core::visibility::PrimClass;
use lightdepth::map::{LightDepthMap, MapSpec, MapTransform};
use lightdepth::method::irradiance::{CacheMesh, IrradianceCache};

const MAP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/blender5/room_rgba_depth_in_alpha.exr");

fn quad(x0: f32, x1: f32, y0: f32, y1: f32, z: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    (
        vec![Vec3::new(x0, y0, z), Vec3::new(x1, y0, z), Vec3::new(x1, y1, z), Vec3::new(x0, y1, z)],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

fn hash01(i: u32, k: u32) -> f32 {
    let h = lightdepth::core::hash::mix64(((i as u64) << 32) | k as u64);
    (h >> 40) as f32 / (1u64 << 24) as f32
}

#[test]
fn cached_e0_matches_brute_force_on_floor_and_table() {
    let mut spec = MapSpec::new(MAP);
    spec.transform = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let map = LightDepthMap::load(&spec, std::path::Path::new(".")).expect("fixture map loads");
    let floor = quad(-2.0, 2.0, -1.6, 1.6, 0.0);
    let table = quad(-0.5, 0.5, -0.3, 0.3, 0.72);
    let wall = quad(-2.0, 2.0, -1.6, 1.6, 2.4); // not support: must be ignored
    let meshes = [
        CacheMesh { class: PrimClass::Support, positions: &floor.0, indices: &floor.1 },
        CacheMesh { class: PrimClass::Support, positions: &table.0, indices: &table.1 },
        CacheMesh { class: PrimClass::Environment, positions: &wall.0, indices: &wall.1 },
    ];
    let cache = IrradianceCache::new(&map, meshes, None);
    assert_eq!(cache.plane_count(), 2);
    assert!(cache.e0(2, 0, Vec3::ZERO, Vec3::Z).is_none(), "environment meshes have no E0");

    let mut worst = 0.0f32;
    let mut sum_rel = 0.0f32;
    let mut plain_diff: Vec<f32> = Vec::new();
    let n = 300;
    for i in 0..n {
        let (mesh, p) = if i % 3 == 0 {
            (1u32, Vec3::new(-0.5 + hash01(i, 1), -0.3 + 0.6 * hash01(i, 2), 0.72))
        } else {
            // Floor, including points within a few cm of the walls.
            (0u32, Vec3::new(-1.98 + 3.96 * hash01(i, 1), -1.58 + 3.16 * hash01(i, 2), 0.0))
        };
        let prim = 0; // both triangles of a quad share its plane
        let (e, n_used) = cache.e0(mesh, prim, p, Vec3::Z).expect("support triangle");
        assert!((n_used - Vec3::Z).length() < 1e-5);
        let exact = cache.exact(p, Vec3::Z);
        let rel = ((e - exact).abs() / exact.max(Vec3::splat(1e-6))).max_element();
        sum_rel += rel;
        worst = worst.max(rel);
        // Away from the walls the regularized model is the map's plain patch model: the sum must
        // agree with the map's own brute-force irradiance.
        let margin = (2.0 - p.x.abs()).min(1.6 - p.y.abs());
        // Pointwise the plain sum carries the spikes of the floor's own (edge-on, depth-noisy)
        // texels — up to tens of percent next to a texel — so the bound is on the median.
        if mesh == 0 && margin > 0.3 {
            let plain = map.irradiance(p, Vec3::Z);
            plain_diff.push(((exact - plain) / plain).x);
        }
    }
    plain_diff.sort_by(f32::total_cmp);
    let median = plain_diff[plain_diff.len() / 2];
    eprintln!(
        "regularized vs plain patch model away from walls: median {median:.2e}, range {:.2e}..{:.2e} over {} points",
        plain_diff[0],
        plain_diff[plain_diff.len() - 1],
        plain_diff.len()
    );
    assert!(plain_diff.len() > 50 && median.abs() < 1e-2, "{median}");
    let mean = sum_rel / n as f32;
    eprintln!("E0 cache vs brute force: mean relative error {mean:.2e}, worst {worst:.2e}");
    assert!(mean < 2e-3, "mean relative error {mean}");
    assert!(worst < 2e-2, "worst relative error {worst}");
    // From below, the floor sees nothing above it: E0 from the other side differs.
    let (below, _) = cache.e0(0, 0, Vec3::new(0.0, 0.0, 0.0), -Vec3::Z).unwrap();
    let above = cache.e0(0, 0, Vec3::new(0.0, 0.0, 0.0), Vec3::Z).unwrap().0;
    assert!(below.max_element() < above.max_element());
    // Nodes are kept densely over each plane's triangles and in a map beyond them (a query the
    // integrator never makes, but the cache must still answer it): the table's plane queried a
    // metre outside the table top uses the map and agrees with the exact sum as well.
    for p in [Vec3::new(1.4, 0.9, 0.72), Vec3::new(-1.2, -1.1, 0.72)] {
        let (e, _) = cache.e0(1, 0, p, Vec3::Z).unwrap();
        let exact = cache.exact(p, Vec3::Z);
        let rel = ((e - exact).abs() / exact.max(Vec3::splat(1e-6))).max_element();
        assert!(rel < 2e-2, "outside the dense range at {p}: {e} vs {exact}");
    }
}

/// The support estimator's sample weight has E0 as its expectation: eq. 3 then converges to
/// M(p̂) exactly where nothing blocks. Checked on the real Blender map (half-float depth), at
/// points on the floor, near a wall and on the table.
#[test]
fn support_estimator_expectation_is_e0() {
    use lightdepth::method::irradiance::support_sample_weight;
    use lightdepth::shading::sampler::Sampler;
    let mut spec = MapSpec::new(MAP);
    spec.transform = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let map = LightDepthMap::load(&spec, std::path::Path::new(".")).expect("fixture map loads");
    let floor = quad(-2.0, 2.0, -1.6, 1.6, 0.0);
    let cache = IrradianceCache::new(
        &map,
        [CacheMesh { class: PrimClass::Support, positions: &floor.0, indices: &floor.1 }],
        None,
    );
    for p in [Vec3::new(0.3, 0.2, 0.0), Vec3::new(-1.9, 1.0, 0.0), Vec3::new(1.2, -1.2, 0.0)] {
        let n = Vec3::Z;
        let samples = 1u32 << 19;
        let mut acc = glam::DVec3::ZERO;
        for i in 0..samples {
            let mut s = Sampler::new(7, i, 3);
            if let Some(ls) = map.sample(s.next_2d(), p) {
                acc += support_sample_weight(&map, p, n, &ls).as_dvec3();
            }
        }
        let mc = (acc / samples as f64).as_vec3();
        let exact = cache.exact(p, n);
        let rel = ((mc - exact).abs() / exact).max_element();
        eprintln!("{p}: E[weight] {mc} vs E0 {exact} ({rel:.2e})");
        assert!(rel < 5e-3, "{p}: {mc} vs {exact}");
    }
}

/// A map whose depths lie very far away (1e13 map units: a sky written as a large finite depth)
/// lights a support plane as a map without depth does. The cube of such a distance overflowed
/// the cache's f32 terms, so E0 was 0 and the shadows on support surfaces vanished.
#[test]
fn very_far_depths_light_like_directional_ones() {
    let (w, h) = (32, 16);
    let floor = quad(-2.0, 2.0, -1.6, 1.6, 0.0);
    let e0 = |depth: Option<f32>, scale: f32| {
        let mut t = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
        t.scale = scale;
        let map =
            LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], depth.map(|z| vec![z; w * h]), t, None).unwrap();
        let cache = IrradianceCache::new(
            &map,
            [CacheMesh { class: PrimClass::Support, positions: &floor.0, indices: &floor.1 }],
            None,
        );
        cache.e0(0, 0, Vec3::new(0.3, -0.2, 0.0), Vec3::Z).expect("support triangle").0
    };
    let directional = e0(None, 1.0);
    assert!((directional.x - std::f32::consts::PI).abs() < 0.05, "{directional}");
    for (z, scale) in [(1e13, 1.0), (3e30, 1.0), (1e7, 1e6)] {
        let far = e0(Some(z), scale);
        assert!(
            (far - directional).abs().max_element() < 1e-3 * directional.x,
            "depth {z} at scale {scale}: {far} against {directional}"
        );
    }
}

/// Maps above the E0 sum's texel budget are merged in square blocks (every real map is): on a
/// 2048×1024 map (blocks of 8×8 pixels) E0 must still be the per-pixel sum that the support
/// estimator's weights, drawn from the map at full resolution, average to. The map: a box room
/// seen from inside, walls with a fine pattern, a small hot lamp on the ceiling and a window.
/// Each point's E0 against a sum over every pixel written out here, and the estimator's mean
/// over 2^19 light samples against that sum. The bounds are 1.5× the worst of the five points,
/// re-measured with `cargo test --release --test irradiance_cache merged -- --nocapture`.
#[test]
fn merged_e0_is_the_per_pixel_sum_the_estimator_averages_to() {
    use lightdepth::map::equirect::{pixel_center_uv, uv_to_dir};
    use lightdepth::method::irradiance::{outside_slab, support_light_weight, support_sample_weight};
    use lightdepth::shading::sampler::Sampler;
    let (w, h) = (2048usize, 1024usize);
    let origin = Vec3::new(0.4, 0.2, 1.5);
    let (lo, hi) = (Vec3::new(-2.0, -1.6, 0.0), Vec3::new(2.0, 1.6, 2.4));
    let (mut radiance, mut depth) = (Vec::with_capacity(w * h), Vec::with_capacity(w * h));
    for y in 0..h {
        for x in 0..w {
            let d = uv_to_dir(pixel_center_uv(x, y, w, h));
            let t = (0..3)
                .filter(|&a| d[a].abs() > 1e-6)
                .map(|a| ((if d[a] > 0.0 { hi[a] } else { lo[a] }) - origin[a]) / d[a])
                .fold(f32::INFINITY, f32::min);
            let q = origin + d * t;
            let lamp = (q.z > 2.39 && (q.x - 0.2).abs() < 0.15 && (q.y + 0.3).abs() < 0.15) as u8 as f32 * 400.0;
            let window = (q.x > 1.99 && (q.y - 0.5).abs() < 0.5 && (q.z - 1.2).abs() < 0.6) as u8 as f32 * 12.0;
            let wall = 0.3 + 0.2 * (23.0 * q.x).sin() * (17.0 * q.y + 11.0 * q.z).cos();
            radiance.push(Vec3::new(wall + lamp + window, 0.9 * wall + lamp + window, 0.8 * wall + lamp));
            depth.push(t);
        }
    }
    let map = LightDepthMap::from_pixels(w, h, radiance, Some(depth), MapTransform::at(origin), None).unwrap();
    let floor = quad(-2.0, 2.0, -1.6, 1.6, 0.0);
    let cache = IrradianceCache::new(
        &map,
        [CacheMesh { class: PrimClass::Support, positions: &floor.0, indices: &floor.1 }],
        None,
    );
    let n = Vec3::Z;
    let (mut worst_merge, mut worst_mc) = (0f32, 0f32);
    for p in [
        Vec3::new(0.3, 0.2, 0.0),
        Vec3::new(0.2, -0.3, 0.0),
        Vec3::new(-1.9, 1.0, 0.0),
        Vec3::new(1.95, 0.5, 0.0),
        Vec3::new(1.2, -1.5, 0.0),
    ] {
        // Every pixel's light at its centre, as E0's model weighs it: M·Ω·z²·g.
        let mut sum = glam::DVec3::ZERO;
        for y in 0..h {
            for x in 0..w {
                let t = map.texel(x, y);
                let Some(c) = t.position else { continue };
                if !outside_slab(n.dot(c - p), t.depth) {
                    continue;
                }
                let area = t.solid_angle * t.depth * t.depth;
                let g = support_light_weight(n.dot(c - p), (c - p).length_squared(), area);
                sum += (t.radiance * (area * g)).as_dvec3();
            }
        }
        let per_pixel = sum.as_vec3();
        let merged = cache.exact(p, n);
        let samples = 1u32 << 19;
        let mut acc = glam::DVec3::ZERO;
        for i in 0..samples {
            let mut s = Sampler::new(11, i, 3);
            if let Some(ls) = map.sample(s.next_2d(), p) {
                acc += support_sample_weight(&map, p, n, &ls).as_dvec3();
            }
        }
        let mc = (acc / samples as f64).as_vec3();
        let rel = |a: Vec3| ((a - per_pixel).abs() / per_pixel).max_element();
        eprintln!(
            "{p}: per-pixel sum {per_pixel}, merged E0 {merged} ({:.2e}), estimator's mean {mc} ({:.2e})",
            rel(merged),
            rel(mc)
        );
        worst_merge = worst_merge.max(rel(merged));
        worst_mc = worst_mc.max(rel(mc));
    }
    assert!(worst_merge < MERGED_E0, "merged E0 is {worst_merge:.2e} off the per-pixel sum");
    assert!(worst_mc < MERGED_MC, "the estimator's mean is {worst_mc:.2e} off the per-pixel sum");
}

// Measured: the merged E0 at most 5.2e-3 off (beside a wall, where a block's centroid stands
// for pixels spread along it), the estimator's mean 1.0e-3.
const MERGED_E0: f32 = 7.8e-3;
const MERGED_MC: f32 = 1.5e-3;
