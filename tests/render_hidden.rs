//! Room points the capture cannot see. A light-depth map holds, in the direction of a floor point
//! under a table, the table top the capture point saw instead; eq. 2/3 would paint the table's
//! colour on the floor (a projection of the table onto everything behind it). Such points are
//! shaded with their material instead ([`LightDepthMap::hides_point`]). Checked against a full
//! path-traced ground truth of the same modelled room, from a camera below the table top.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use lightdepth::image::filter::FilterSampler;
use lightdepth::map::{LightDepthMap, Occlusion};
use lightdepth::method::integrator::Options;
use lightdepth::method::map_surfaces::MapSurfaces;
use lightdepth::scene::Lighting;
use lightdepth::scene::camera::Camera;

const CAPTURE_AT: Vec3 = Vec3::new(0.0, 0.0, 1.6);

/// A room lit by a ceiling lamp, with a support floor (blue-grey) and a support table top (red).
const ROOM: &str = r#"
[render]
max_bounces = 4

[materials.floor]
type = "diffuse"
albedo = [0.3, 0.35, 0.45]

[materials.table]
type = "diffuse"
albedo = [0.7, 0.12, 0.08]

[materials.walls]
type = "diffuse"
albedo = 0.6

[materials.lamp]
type = "emissive"
radiance = 12.0
albedo = 0.0
two_sided = false

[[mesh]]
name = "floor"
class = "support"
material = "floor"
shape = "quad"
corners = [[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0], [-2.0, 2.0, 0.0]]

[[mesh]]
name = "table"
class = "support"
material = "table"
shape = "box"
min = [-0.6, -0.4, 0.7]
max = [0.6, 0.4, 0.75]

[[mesh]]
name = "room"
class = "environment"
material = "walls"
shape = "box"
min = [-2.0, -2.0, -0.001]
max = [2.0, 2.0, 2.5]
inward = true

[[mesh]]
name = "lamp"
class = "environment"
material = "lamp"
shape = "quad"
corners = [[0.6, -0.5, 2.49], [0.6, 0.5, 2.49], [1.4, 0.5, 2.49], [1.4, -0.5, 2.49]]

[[camera]]
type = "perspective"
position = [1.9, -1.9, 0.35]
look_at = [0.0, 0.0, 0.15]
up = [0.0, 0.0, 1.0]
fov = 45.0
"#;

const FRAME: (u32, u32) = (64, 48);

/// Pixels whose centre ray reaches the floor under the table top (inset by 5 cm), and pixels
/// whose centre ray reaches the floor outside the table's projection from the capture point.
fn floor_pixels(camera: &Camera) -> (Vec<usize>, Vec<usize>) {
    let (w, h) = FRAME;
    let cam = camera.prepare(w as f32 / h as f32);
    let (mut under, mut open) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let film = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
            let Some(ray) = cam.generate_ray(film, glam::Vec2::splat(0.5)) else { continue };
            if ray.dir.z >= 0.0 {
                continue;
            }
            let t = -ray.org.z / ray.dir.z;
            let p = ray.org + ray.dir * t;
            if p.x.abs() > 1.9 || p.y.abs() > 1.9 {
                continue;
            }
            let i = (y * w + x) as usize;
            if p.x.abs() < 0.55 && p.y.abs() < 0.35 {
                under.push(i);
            } else {
                // Clear of the table's shadow from the capture point: the projection of the top
                // from 1.6 m onto the floor spans 1.6/(1.6 − 0.75) ≈ 1.9× the table, and the
                // map's bilinear lookups blend the table's red in for ~10 cm beyond it (points
                // that are reshaded too, being next to a nearer pixel).
                let proj = 1.6 / (1.6 - 0.75) + 0.5;
                if p.x.abs() > 0.6 * proj || p.y.abs() > 0.4 * proj {
                    open.push(i);
                }
            }
        }
    }
    (under, open)
}

fn mean_of(
    px: &[lightdepth::image::film::PixelMean],
    idx: &[usize],
    f: impl Fn(&lightdepth::image::film::PixelMean) -> Vec3,
) -> Vec3 {
    idx.iter().map(|&i| f(&px[i])).sum::<Vec3>() / idx.len() as f32
}

#[test]
fn floor_under_a_table_is_shaded_with_its_material_not_painted_with_the_table() {
    let scene = scene(ROOM);
    let map: LightDepthMap = capture_map(&scene, CAPTURE_AT, (256, 128), 64, 3);
    let camera = scene.camera(None).unwrap().camera;

    // The map does see the open floor and the table top, and does not see the floor under it.
    let up = Vec3::Z;
    let at = |x: f32, y: f32, z: f32, n: Vec3| map.hides_point(Vec3::new(x, y, z), n);
    assert_eq!(at(1.5, 1.2, 0.0, up), Occlusion::Visible, "open floor");
    assert_eq!(at(0.2, 0.1, 0.75, up), Occlusion::Visible, "table top");
    assert!(matches!(at(0.2, 0.1, 0.0, up), Occlusion::Behind { .. }), "floor under the table");
    assert_eq!(at(0.2, 0.1, 0.7, -up), Occlusion::BackFacing, "the table's underside");
    assert_eq!(at(1.5, 1.2, 0.0, -up), Occlusion::BackFacing, "the floor's back face");

    let (under, open) = floor_pixels(&camera);
    assert!(under.len() > 40 && open.len() > 100, "{} under, {} open", under.len(), open.len());

    let render = |lighting: Lighting, spp: u32| {
        let mut opts = Options { lighting, ..Options::default() };
        opts.max_bounces = scene.settings.max_bounces;
        let s = Setup { spp, size: FRAME, opts, ..Setup::default() };
        render_with_camera(&scene, Some(&map), &s, &camera, FilterSampler::box_filter())
    };
    let ld = render(Lighting::LightDepth, 64);
    assert_all_finite(&ld, "light-depth");
    let truth = render(Lighting::Full, 256);
    let (ld, truth) = (ld.means(), truth.means());

    let got = mean_of(&ld, &under, |p| p.radiance);
    let want = mean_of(&truth, &under, |p| p.radiance);
    let painted = mean_of(&ld, &under, |p| p.plate);
    eprintln!("under the table: light-depth {got}, truth {want}, the map's value there {painted}");
    // The map's value is the table top's red, lit from the lamp; the floor under the table is
    // dim blue-grey.
    assert!(painted.x > 2.0 * painted.z, "the test needs the map to show the table there: {painted}");
    let rel = ((got - want).abs() / want).max_element();
    assert!(rel < 0.3, "under the table: {got} vs truth {want} ({rel:.2} relative)");
    assert!(got.z > got.x, "the floor under the table keeps the floor's colour: {got}");
    let err_painted = ((painted - want).abs() / want).max_element();
    assert!(rel < 0.2 * err_painted, "{rel} vs {err_painted}");

    // Where the map sees the floor, the floor is still exactly the photograph.
    let (b, m) = (mean_of(&ld, &open, |p| p.radiance), mean_of(&ld, &open, |p| p.plate));
    let d = ((b - m).abs() / m).max_element();
    assert!(d < 1e-3, "open floor: beauty {b} vs plate {m}");
}

/// A real object that is in the photograph but not in the scene (a crate nobody modelled) hides
/// the floor behind it from the capture point. That floor keeps the map — the crate's captured
/// colour — rather than being reshaded: seen from the capture point, that is the photograph.
#[test]
fn floor_behind_an_unmodelled_object_keeps_the_photograph() {
    let crate_mesh = r#"
[materials.green]
type = "diffuse"
albedo = [0.1, 0.6, 0.15]

[[mesh]]
name = "crate"
class = "support"
material = "green"
shape = "box"
min = [1.0, 0.6, 0.0]
max = [1.5, 1.1, 0.5]
"#;
    let with_crate = scene(&format!("{ROOM}{crate_mesh}"));
    let map = capture_map(&with_crate, CAPTURE_AT, (256, 128), 16, 5);
    let mut scene = with_crate.clone();
    scene.meshes.retain(|m| m.name != "crate");
    // From the capture point, looking at where the crate was.
    let camera = Camera::perspective(CAPTURE_AT, Vec3::new(1.25, 0.85, 0.25), Vec3::Z, 20.0);
    let opts = Options { max_bounces: 4, ..Options::default() };
    let s = Setup { spp: 4, size: (32, 32), opts, ..Setup::default() };
    let r = render_with_camera(&scene, Some(&map), &s, &camera, FilterSampler::box_filter());
    assert_all_finite(&r, "crate");
    let px = r.means();
    // The frame centre: the crate's top face in the photograph, the bare floor in the scene.
    let centre: Vec<_> = (12..20).flat_map(|y| (12..20).map(move |x| y * 32 + x)).collect();
    let (b, m) = (mean_of(&px, &centre, |p| p.radiance), mean_of(&px, &centre, |p| p.plate));
    assert!(m.y > 2.0 * m.x, "the photograph shows the green crate there: {m}");
    let d = ((b - m).abs() / m).max_element();
    assert!(d < 1e-3, "the floor behind the unmodelled crate shows the photograph: {b} vs {m}");
}

/// The scan that finds which map pixels lie on modelled meshes looks past synthetic objects (the
/// map was captured without them): table-top pixels behind a ball standing between the capture
/// point and the table are still table, so the floor under them is still reshaded.
#[test]
fn map_surfaces_look_past_synthetic_objects() {
    let ball = r#"
[[mesh]]
name = "ball"
class = "synthetic"
shape = "sphere"
center = [0.3, 0.2, 1.1]
radius = 0.15
"#;
    let scene = scene(&format!("{ROOM}{ball}"));
    let map = capture_map(&scene, CAPTURE_AT, (256, 128), 4, 7);
    let inputs = scene.engine_inputs(Lighting::LightDepth);
    let engine = lightdepth::accel::EmbreeEngine::new(&inputs).expect("embree");
    let surfaces = MapSurfaces::scan(&map, &engine, |g| scene.meshes[g as usize].class);
    // A table-top point straight behind the ball as seen from the capture point.
    let dir = (Vec3::new(0.3, 0.2, 1.1) - CAPTURE_AT).normalize();
    let t = (0.75 - CAPTURE_AT.z) / dir.z;
    let top = CAPTURE_AT + dir * t;
    assert!(top.x.abs() < 0.6 && top.y.abs() < 0.4, "{top} is on the table top");
    let (x, y) = map.pixel_of_dir(top - CAPTURE_AT);
    assert!(surfaces.on_modelled(x as u32, y as u32), "pixel {x},{y} behind the ball lies on the table");
    assert!(surfaces.on_support(x as u32, y as u32), "and the table is support");
    // The floor point under it is hidden by modelled geometry.
    let floor = CAPTURE_AT + dir * (-CAPTURE_AT.z / dir.z);
    assert!(matches!(map.hides_point(floor, Vec3::Z), Occlusion::Behind { .. }));
}

/// The frame's pixels whose centre ray (through `camera`, at `size`) meets the plane z = `z` at a
/// point `keep` accepts.
fn plane_pixels(camera: &Camera, size: (u32, u32), z: f32, keep: impl Fn(Vec3) -> bool) -> Vec<usize> {
    let cam = camera.prepare(size.0 as f32 / size.1 as f32);
    let mut out = Vec::new();
    for y in 0..size.1 {
        for x in 0..size.0 {
            let film = Vec2::new((x as f32 + 0.5) / size.0 as f32, (y as f32 + 0.5) / size.1 as f32);
            let Some(ray) = cam.generate_ray(film, Vec2::splat(0.5)) else { continue };
            if ray.dir.z >= 0.0 {
                continue;
            }
            if keep(ray.org + ray.dir * ((z - ray.org.z) / ray.dir.z)) {
                out.push((y * size.0 + x) as usize);
            }
        }
    }
    out
}

/// Light-depth at `ld_spp` and the full path-traced truth at `truth_spp` of `scene` through
/// `camera` (box filter), as pixel means.
fn ld_and_truth(
    scene: &lightdepth::scene::Scene,
    map: &LightDepthMap,
    camera: &Camera,
    size: (u32, u32),
    (ld_spp, truth_spp): (u32, u32),
) -> (Vec<lightdepth::image::film::PixelMean>, Vec<lightdepth::image::film::PixelMean>) {
    let render = |lighting: Lighting, spp: u32| {
        let opts = Options { lighting, max_bounces: scene.settings.max_bounces, ..Options::default() };
        let s = Setup { spp, size, opts, ..Setup::default() };
        render_with_camera(scene, Some(map), &s, camera, FilterSampler::box_filter()).means()
    };
    (render(Lighting::LightDepth, ld_spp), render(Lighting::Full, truth_spp))
}

/// The floor along the edge of what the capture point cannot see. A capture keeps the nearest
/// depth seen in each pixel, so the map's pixels along the table top's silhouette hold the
/// table's depth and a blend of table and floor, while their centre rays pass the edge and
/// reach the floor. Those pixels must count as lying on the modelled table: the floor just
/// behind the edge is then reshaded like the rest of what the table hides, instead of taking
/// the blend (a dotted red line along the edge of the table's projection).
#[test]
fn floor_along_the_tables_silhouette_is_not_tinted_by_it() {
    let scene = scene(ROOM);
    let map: LightDepthMap = capture_map(&scene, CAPTURE_AT, (256, 128), 64, 3);
    let camera = scene.camera(None).unwrap().camera;
    let size = (128u32, 96u32);
    // The table top's shadow from the capture point on the floor, and a band 8 cm wide outside
    // it (about two map pixels there).
    let proj = CAPTURE_AT.z / (CAPTURE_AT.z - 0.75);
    let (hx, hy) = (0.6 * proj, 0.4 * proj);
    let band = plane_pixels(&camera, size, 0.0, |p| {
        let (dx, dy) = (p.x.abs() - hx, p.y.abs() - hy);
        dx.max(dy) > 0.0 && dx.max(dy) < 0.08 && p.x.abs() < 1.9 && p.y.abs() < 1.9
    });
    assert!(band.len() > 30, "{} band pixels", band.len());
    let (ld, truth) = ld_and_truth(&scene, &map, &camera, size, (32, 256));
    let got = mean_of(&ld, &band, |p| p.radiance);
    let want = mean_of(&truth, &band, |p| p.radiance);
    // Redness: the table is red (0.7, 0.12, 0.08), the floor blue-grey (0.3, 0.35, 0.45).
    let (r_got, r_want) = (got.x / got.z, want.x / want.z);
    eprintln!(
        "band of {} pixels: light-depth {got} (red/blue {r_got:.3}), truth {want} (red/blue {r_want:.3})",
        band.len()
    );
    assert!(
        (r_got / r_want - 1.0).abs() < 0.05,
        "the floor along the silhouette is tinted: {r_got:.3} against {r_want:.3}"
    );
    let rel = ((got - want).abs() / want).max_element();
    assert!(rel < 0.1, "the floor along the silhouette: {got} vs truth {want}");
}

/// The floor along the foot of a wall. A map pixel there may show the wall, lit differently from
/// the floor; a bilinear lookup from a floor point blends it in (a bright line along every
/// floor–wall edge). The lookup takes only the pixels whose surface normal is the receiver's.
#[test]
fn floor_along_the_walls_is_not_tinted_by_them() {
    let scene = scene(ROOM);
    let map: LightDepthMap = capture_map(&scene, CAPTURE_AT, (256, 128), 64, 3);
    // Looking down at the corner of the floor and two walls, from inside the room, clear of the
    // table.
    let camera = Camera::perspective(Vec3::new(0.2, 1.0, 1.2), Vec3::new(-1.9, 1.9, 0.0), Vec3::Z, 40.0);
    let size = (96u32, 96u32);
    // Floor points within 4 cm of a wall (about a map pixel there), before the corner.
    let band = plane_pixels(&camera, size, 0.0, |p| {
        let near_wall = (p.x < -1.96 && p.y < 1.9) || (p.y > 1.96 && p.x > -1.9);
        near_wall && p.x > -2.0 && p.y < 2.0
    });
    // And a band 15–30 cm from them, where no map pixel shows a wall.
    let clear = plane_pixels(&camera, size, 0.0, |p| {
        let (dx, dy) = (p.x + 2.0, 2.0 - p.y);
        dx.min(dy) > 0.15 && dx.min(dy) < 0.3 && p.x < 0.0 && p.y > 0.0
    });
    assert!(band.len() > 20, "{} band pixels", band.len());
    let (ld, truth) = ld_and_truth(&scene, &map, &camera, size, (16, 256));
    let rel = |idx: &[usize]| {
        let (got, want) = (mean_of(&ld, idx, |p| p.radiance), mean_of(&truth, idx, |p| p.radiance));
        (got, want, ((got - want).abs() / want).max_element())
    };
    let ((got, want, near), (_, _, away)) = (rel(&band), rel(&clear));
    eprintln!(
        "floor along the walls, {} pixels: light-depth {got}, truth {want} ({near:.3} relative); 15-30 cm away, {} pixels: {away:.3}",
        band.len(),
        clear.len()
    );
    // Measured on this capture (seed 3): 0.067; 0.075 with the crease pixels at the walls' foot
    // (`MapSurfaces::on_crease`) kept in the blend, 0.213 with the plain bilinear lookup. The
    // figure depends on the capture's noise: over capture seeds 1-6 it ranged 0.06-0.13, with
    // the crease pixels left out lowering it 8-14% on each. The rest is the capture's own blending
    // inside pixels that straddle the edge, where no clean pixel is within reach.
    assert!(near < 0.12, "the floor along the walls: {got} vs truth {want}");
    // Away from the walls the method itself is this close.
    assert!(clear.len() > 100 && away < 0.03, "15-30 cm from the walls: {away} relative ({} pixels)", clear.len());
}

/// The table top along its edge. The map's pixels on the edge blend the table top with the floor
/// beyond it (the capture keeps their depth, the table's, and their normal, the table's), so the
/// table's own points next to the edge took some of the floor's colour. The lookup leaves such
/// silhouette pixels out while a pixel inside the top shows it.
#[test]
fn table_top_along_its_edge_is_not_tinted_by_the_floor() {
    let scene = scene(ROOM);
    let map: LightDepthMap = capture_map(&scene, CAPTURE_AT, (256, 128), 64, 3);
    // Looking down at the table's +x edge from beyond it, the floor far below the edge.
    let camera = Camera::perspective(Vec3::new(1.6, 0.1, 1.5), Vec3::new(0.45, 0.0, 0.75), Vec3::Z, 25.0);
    let size = (96u32, 96u32);
    // Top points within 4 cm of the +x edge (about a map pixel there), off the corners.
    let band = plane_pixels(&camera, size, 0.75, |p| p.x > 0.56 && p.x < 0.595 && p.y.abs() < 0.3);
    assert!(band.len() > 20, "{} band pixels", band.len());
    let (ld, truth) = ld_and_truth(&scene, &map, &camera, size, (16, 256));
    let (got, want) = (mean_of(&ld, &band, |p| p.radiance), mean_of(&truth, &band, |p| p.radiance));
    // Blueness: the table is red (0.7, 0.12, 0.08), the floor blue-grey (0.3, 0.35, 0.45).
    let (b_got, b_want) = (got.z / got.x, want.z / want.x);
    eprintln!(
        "table top along its edge, {} pixels: light-depth {got} (blue/red {b_got:.4}), truth {want} (blue/red {b_want:.4})",
        band.len()
    );
    // Measured: 9.5% bluer than the truth (40% with the silhouette pixels blended in).
    assert!(
        (b_got / b_want - 1.0).abs() < 0.2,
        "the table top along its edge is tinted: blue/red {b_got:.4} against {b_want:.4}"
    );
}
