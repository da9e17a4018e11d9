//! The map's depth as geometry ([`lightdepth::method::depth_surface`]): a real object that is in
//! the capture but not among the scene's meshes (a cabinet nobody modelled) keeps its place from
//! a camera away from the capture point, and a synthetic object beside it loses the light the
//! cabinet hides from it. Checked against a full path-traced ground truth of the room with the
//! cabinet modelled, against the same render without the depth surface (the cabinet only
//! painted on what lies behind it), and, for the cut at silhouettes, on the mesh itself.
//!
//! Bounds are 1.5× the worst of seeds 1 to 3, re-measured with
//! `LIGHTDEPTH_SEEDS=1,2,3 cargo test --release --test depth_surface -- --nocapture`.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use lightdepth::core::visibility::PrimClass;
use lightdepth::image::film::PixelMean;
use lightdepth::image::filter::FilterSampler;
use lightdepth::map::LightDepthMap;
use lightdepth::method::integrator::Options;
use lightdepth::scene::camera::Camera;
use lightdepth::scene::{Lighting, Scene};

const CAPTURE_AT: Vec3 = Vec3::new(-1.0, -1.2, 1.6);
const CABINET: (Vec3, Vec3) = (Vec3::new(1.6, -0.5, 0.0), Vec3::new(1.9, -0.1, 1.4));
const BALL: (Vec3, f32) = (Vec3::new(1.3, -0.9, 0.3), 0.25);

/// A room lit by a window in its +X wall and a ceiling lamp, with a support floor, a green
/// cabinet against the window wall (environment: the capture sees it; the light-depth scenes
/// leave it out) and a synthetic ball in front of the cabinet's face that the capture point
/// sees, which hides part of the window from the ball.
const ROOM: &str = r#"
[render]
max_bounces = 4

[materials.floor]
type = "diffuse"
albedo = [0.3, 0.35, 0.45]

[materials.walls]
type = "diffuse"
albedo = 0.6

[materials.cabinet]
type = "diffuse"
albedo = [0.1, 0.6, 0.15]

[materials.ball]
type = "diffuse"
albedo = 0.8

[materials.window]
type = "emissive"
radiance = 20.0
albedo = 0.0
two_sided = false

[materials.lamp]
type = "emissive"
radiance = 3.0
albedo = 0.0
two_sided = false

[[mesh]]
name = "floor"
class = "support"
material = "floor"
shape = "quad"
corners = [[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0], [-2.0, 2.0, 0.0]]

[[mesh]]
name = "room"
class = "environment"
material = "walls"
shape = "box"
min = [-2.0, -2.0, -0.001]
max = [2.0, 2.0, 2.5]
inward = true

[[mesh]]
name = "window"
class = "environment"
material = "window"
shape = "quad"
corners = [[1.999, 0.2, 0.2], [1.999, 0.2, 1.4], [1.999, 1.2, 1.4], [1.999, 1.2, 0.2]]

[[mesh]]
name = "lamp"
class = "environment"
material = "lamp"
shape = "quad"
corners = [[-1.4, -0.5, 2.49], [-1.4, 0.5, 2.49], [-0.6, 0.5, 2.49], [-0.6, -0.5, 2.49]]

[[mesh]]
name = "cabinet"
class = "environment"
material = "cabinet"
shape = "box"
min = [1.6, -0.5, 0.0]
max = [1.9, -0.1, 1.4]

[[mesh]]
name = "ball"
class = "synthetic"
material = "ball"
shape = "sphere"
center = [1.3, -0.9, 0.3]
radius = 0.25
"#;

const FRAME: (u32, u32) = (64, 48);
const MAP: (u32, u32) = (512, 256);

/// About 2.4 m from the capture point, looking at the ball and the cabinet's side.
fn displaced() -> Camera {
    Camera::perspective(Vec3::new(0.6, -1.9, 0.7), Vec3::new(1.7, -0.6, 0.5), Vec3::Z, 50.0)
}

struct Fixture {
    map: LightDepthMap,
    /// The truth scene (cabinet modelled) and the light-depth one (cabinet left out).
    truth: Scene,
    plain: Scene,
    /// `plain` with the map's depth surface.
    surfaced: Scene,
    triangles: usize,
}

fn fixture() -> Fixture {
    let truth = scene(ROOM);
    let map = capture_map(&truth, CAPTURE_AT, MAP, 64, 11);
    let mut plain = truth.clone();
    plain.meshes.retain(|m| m.name != "cabinet");
    let mut surfaced = plain.clone();
    let triangles = add_depth_surface(&mut surfaced, &map);
    Fixture { map, truth, plain, surfaced, triangles }
}

fn ray_box(o: Vec3, d: Vec3, (lo, hi): (Vec3, Vec3)) -> Option<(f32, Vec3)> {
    let inv = d.recip();
    let (t0, t1) = ((lo - o) * inv, (hi - o) * inv);
    let (tmin, tmax) = (t0.min(t1), t0.max(t1));
    let (near, far) = (tmin.max_element(), tmax.min_element());
    if near > far || far <= 0.0 {
        return None;
    }
    let axis = if tmin.x == near {
        0
    } else if tmin.y == near {
        1
    } else {
        2
    };
    let mut n = Vec3::ZERO;
    n[axis] = -d[axis].signum();
    Some((near, n))
}

fn ray_sphere(o: Vec3, d: Vec3, (c, r): (Vec3, f32)) -> Option<f32> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.length_squared() - r * r);
    (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|t| *t > 0.0)
}

/// Pixels whose rays (all four corners and the centre) meet the cabinet first on a face the
/// capture point saw, and those that meet the ball first.
fn regions(camera: &Camera) -> (Vec<usize>, Vec<usize>) {
    let (w, h) = FRAME;
    let cam = camera.prepare(w as f32 / h as f32);
    let (mut cabinet, mut ball) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let mut kinds = Vec::new();
            for (dx, dy) in [(0.5, 0.5), (0.05, 0.05), (0.95, 0.05), (0.05, 0.95), (0.95, 0.95)] {
                let film = Vec2::new((x as f32 + dx) / w as f32, (y as f32 + dy) / h as f32);
                let Some(ray) = cam.generate_ray(film, Vec2::splat(0.5)) else { continue };
                let d = ray.dir.normalize();
                let tb = ray_sphere(ray.org, d, BALL).unwrap_or(f32::INFINITY);
                let kind = match ray_box(ray.org, d, CABINET) {
                    Some((t, n)) if t < tb => {
                        let p = ray.org + d * t;
                        // Seen from the capture point, not edge-on: a face seen at a grazing
                        // angle spans too few map pixels to be joined (the -Y face, at 13°).
                        if n.dot(CAPTURE_AT - p) > 0.5 * (CAPTURE_AT - p).length() { 1 } else { 0 }
                    }
                    _ if tb.is_finite() => 2,
                    _ => 0,
                };
                kinds.push(kind);
            }
            let i = (y * w + x) as usize;
            if kinds.len() == 5 && kinds.iter().all(|&k| k == 1) {
                cabinet.push(i);
            } else if kinds.len() == 5 && kinds.iter().all(|&k| k == 2) {
                ball.push(i);
            }
        }
    }
    (cabinet, ball)
}

fn render(scene: &Scene, map: &LightDepthMap, lighting: Lighting, spp: u32, seed: u64) -> Vec<PixelMean> {
    render_from(scene, map, lighting, spp, seed, &displaced())
}

fn render_from(
    scene: &Scene,
    map: &LightDepthMap,
    lighting: Lighting,
    spp: u32,
    seed: u64,
    camera: &Camera,
) -> Vec<PixelMean> {
    let opts = Options { lighting, max_bounces: scene.settings.max_bounces, ..Options::default() };
    let s = Setup { spp, size: FRAME, opts, seed, ..Setup::default() };
    let r = render_with_camera(scene, Some(map), &s, camera, FilterSampler::box_filter());
    assert_all_finite(&r, "depth-surface room");
    r.means()
}

fn mean(px: &[PixelMean], idx: &[usize]) -> Vec3 {
    idx.iter().map(|&i| px[i].radiance).sum::<Vec3>() / idx.len() as f32
}

/// Mean over `idx` of the per-pixel squared error relative to the truth's luminance (relMSE).
fn rel_mse(test: &[PixelMean], truth: &[PixelMean], idx: &[usize]) -> f64 {
    let lum = |c: Vec3| (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64;
    idx.iter()
        .map(|&i| {
            let (a, b) = (lum(test[i].radiance), lum(truth[i].radiance));
            (a - b) * (a - b) / (b * b + 1e-4)
        })
        .sum::<f64>()
        / idx.len() as f64
}

#[test]
fn an_unmodelled_cabinet_keeps_its_place_from_a_displaced_camera() {
    let f = fixture();
    assert!(f.triangles > 300, "the cabinet's pixels make a surface: {} triangles", f.triangles);
    let captured = f.surfaced.meshes.last().unwrap();
    assert_eq!(captured.class, PrimClass::Captured);
    // Nothing else in the room is left unmodelled: the surface stands where the cabinet is.
    let off = captured
        .positions
        .iter()
        .filter(|p| !(p.cmpge(CABINET.0 - 0.05).all() && p.cmple(CABINET.1 + 0.05).all()))
        .count();
    assert!(
        off * 50 < captured.positions.len(),
        "{off} of {} vertices stand away from the cabinet",
        captured.positions.len()
    );

    let (cabinet, _) = regions(&displaced());
    assert!(cabinet.len() > 60, "{} cabinet pixels", cabinet.len());
    let truth = render(&f.truth, &f.map, Lighting::Full, 512, 1);
    let green = mean(&truth, &cabinet);
    assert!(green.y > 2.0 * green.x, "the test needs the truth to show the green cabinet there: {green}");
    let (mut worst, mut worst_ratio) = (0f64, 0f64);
    for seed in seeds(&[1]) {
        let with = render(&f.surfaced, &f.map, Lighting::LightDepth, 64, seed);
        let without = render(&f.plain, &f.map, Lighting::LightDepth, 64, seed);
        let (cw, co) = (rel_mse(&with, &truth, &cabinet), rel_mse(&without, &truth, &cabinet));
        eprintln!(
            "seed {seed}: the cabinet's pixels: relMSE {cw:.4} with the depth surface, {co:.1} without (means {}, {}; \
             truth {green})",
            mean(&with, &cabinet),
            mean(&without, &cabinet)
        );
        worst = worst.max(cw);
        worst_ratio = worst_ratio.max(cw / co);
    }
    assert!(worst < CABINET_REL_MSE, "the cabinet's relMSE {worst:.4} with the depth surface");
    assert!(worst_ratio < 1e-3, "the depth surface's cabinet error is {worst_ratio:.2e} of the plain render's");
}

/// 1.5× the worst measured over seeds 1–3 (the module's command; 0.0027, against about 7000
/// without the depth surface).
const CABINET_REL_MSE: f64 = 0.004;

/// From the capture point the depth surface is the photograph: the cabinet's pixels render as
/// the map shows them, with or without the surface.
#[test]
fn from_the_capture_point_the_surface_is_the_photograph() {
    let f = fixture();
    let cam = Camera::perspective(CAPTURE_AT, Vec3::new(1.75, -0.3, 0.7), Vec3::Z, 20.0);
    let opts = Options { max_bounces: 4, ..Options::default() };
    let s = Setup { spp: 16, size: FRAME, opts, ..Setup::default() };
    let with = render_with_camera(&f.surfaced, Some(&f.map), &s, &cam, FilterSampler::box_filter()).means();
    let without = render_with_camera(&f.plain, Some(&f.map), &s, &cam, FilterSampler::box_filter()).means();
    let (cabinet, _) = regions(&cam);
    assert!(cabinet.len() > 200, "{} cabinet pixels", cabinet.len());
    let (a, b) = (mean(&with, &cabinet), mean(&without, &cabinet));
    let d = ((a - b).abs() / b).max_element();
    eprintln!("from the capture point, the cabinet: {a} with the surface, {b} without ({d:.5} relative)");
    // 1.5× the measured 0.0097: the surface's look-up keeps to the pixels that show the
    // cabinet's face, the wall behind it blends the silhouette's pixels in.
    assert!(d < 0.015, "from the capture point, the cabinet: {a} with the surface, {b} without");
}

/// A long low sideboard nobody modelled stands in front of a window; a synthetic ball beside it
/// is in its shadow (every ray from the ball to the window meets the sideboard's face that the
/// capture point sees). The ball's side towards the window, seen from a camera in the gap:
/// with the depth surface, as dark as the truth; without it, lit by the window through the
/// sideboard.
const SHADOW_ROOM: &str = r#"
[render]
max_bounces = 4

[materials.floor]
type = "diffuse"
albedo = [0.3, 0.35, 0.45]

[materials.walls]
type = "diffuse"
albedo = 0.6

[materials.sideboard]
type = "diffuse"
albedo = [0.5, 0.3, 0.1]

[materials.ball]
type = "diffuse"
albedo = 0.8

[materials.window]
type = "emissive"
radiance = 20.0
albedo = 0.0
two_sided = false

[[mesh]]
name = "floor"
class = "support"
material = "floor"
shape = "quad"
corners = [[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0], [-2.0, 2.0, 0.0]]

[[mesh]]
name = "room"
class = "environment"
material = "walls"
shape = "box"
min = [-2.0, -2.0, -0.001]
max = [2.0, 2.0, 2.5]
inward = true

[[mesh]]
name = "window"
class = "environment"
material = "window"
shape = "quad"
corners = [[0.2, -1.999, 0.2], [1.2, -1.999, 0.2], [1.2, -1.999, 1.4], [0.2, -1.999, 1.4]]

[[mesh]]
name = "sideboard"
class = "environment"
material = "sideboard"
shape = "box"
min = [0.1, -1.6, 0.0]
max = [1.3, -1.3, 1.2]

[[mesh]]
name = "ball"
class = "synthetic"
material = "ball"
shape = "sphere"
center = [0.7, -0.9, 0.3]
radius = 0.25
"#;

const SHADOW_CAPTURE_AT: Vec3 = Vec3::new(-1.0, 0.5, 1.6);

#[test]
fn a_ball_beside_an_unmodelled_sideboard_is_in_its_shadow() {
    let truth_scene = scene(SHADOW_ROOM);
    let map = capture_map(&truth_scene, SHADOW_CAPTURE_AT, MAP, 64, 13);
    let mut plain = truth_scene.clone();
    plain.meshes.retain(|m| m.name != "sideboard");
    let mut surfaced = plain.clone();
    assert!(add_depth_surface(&mut surfaced, &map) > 300);
    // In the gap between the sideboard and the ball, looking at the ball's side towards the window.
    let cam = Camera::perspective(Vec3::new(0.7, -1.27, 0.35), Vec3::new(0.7, -0.9, 0.3), Vec3::Z, 60.0);
    let (w, h) = FRAME;
    let prepared = cam.prepare(w as f32 / h as f32);
    let ball: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let film = Vec2::new(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            prepared.generate_ray(film, Vec2::splat(0.5)).is_some_and(|r| {
                let d = r.dir.normalize();
                ray_sphere(r.org, d, (Vec3::new(0.7, -0.9, 0.3), 0.24)).is_some()
            })
        })
        .map(|i| i as usize)
        .collect();
    assert!(ball.len() > 200, "{} ball pixels", ball.len());
    let truth = mean(&render_from(&truth_scene, &map, Lighting::Full, 512, 1, &cam), &ball);
    let mut worst = 0f32;
    for seed in seeds(&[1]) {
        let with = mean(&render_from(&surfaced, &map, Lighting::LightDepth, 64, seed, &cam), &ball);
        let without = mean(&render_from(&plain, &map, Lighting::LightDepth, 64, seed, &cam), &ball);
        let (ew, eo) = (((with - truth) / truth).abs().max_element(), ((without - truth) / truth).abs().max_element());
        eprintln!(
            "seed {seed}: the ball's shadowed side: {with} with the depth surface, {without} without, truth {truth} \
             (relative error {ew:.3}, {eo:.3})"
        );
        worst = worst.max(ew);
        assert!(
            without.y > 1.5 * truth.y,
            "without the depth surface the window lights the ball: {without} vs {truth}"
        );
    }
    assert!(worst < SHADOW_ERROR, "the ball's shadowed side is {worst:.3} off the truth with the depth surface");
}

/// 1.5× the worst measured over seeds 1–3 (the module's command; 0.141, a bias: the ball's
/// light there is all indirect, and the map's sideboard face is a sheet without its sides).
const SHADOW_ERROR: f32 = 0.21;

/// Where every positioned map pixel lies on a modelled mesh (the default scene) there is no
/// surface at all, so the scene, its engine and its frames are those of `depth_surface = false`.
#[test]
fn the_default_scene_makes_no_depth_surface() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml");
    let scene = Scene::load(&path).unwrap();
    assert!(scene.map.as_ref().unwrap().depth_surface, "on by default");
    let map = scene.load_map().unwrap().unwrap();
    let mut with = scene.clone();
    assert_eq!(add_depth_surface(&mut with, &map), 0);
    assert_eq!(with.meshes.len(), scene.meshes.len());
}

/// `lightdepth render` adds the surface (and says so) unless the scene turns it off, and the
/// frames differ where the cabinet stands.
#[test]
fn the_command_line_adds_the_surface_unless_turned_off() {
    let dir = std::env::temp_dir().join(format!("ld-depth-surface-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let truth = scene(ROOM);
    capture_map(&truth, CAPTURE_AT, (256, 128), 16, 3).write_exr(&dir.join("map.exr")).unwrap();
    // The light-depth scene: the room without its cabinet, lit by the map, seen from the
    // displaced camera.
    let mut toml = String::new();
    for (i, block) in ROOM.split("\n[").enumerate() {
        let block = if i == 0 { block.to_string() } else { format!("[{block}") };
        if !block.contains("name = \"cabinet\"") {
            toml.push_str(&block);
            toml.push('\n');
        }
    }
    assert!(!toml.contains("name = \"cabinet\"") && toml.contains("name = \"ball\""));
    let camera = "[[camera]]\ntype = \"perspective\"\nposition = [0.6, -1.9, 0.7]\nlook_at = [1.7, -0.6, 0.5]\nup = [0.0, 0.0, 1.0]\nfov = 50.0\n";
    let map = format!(
        "[map]\nradiance = \"map.exr\"\norigin = [{}, {}, {}]\nup = \"+Z\"\n",
        CAPTURE_AT.x, CAPTURE_AT.y, CAPTURE_AT.z
    );
    let run = |name: &str, extra: &str| {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, format!("{toml}\n{map}{extra}\n{camera}")).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_lightdepth"))
            .args(["render", file.to_str().unwrap(), "--size", "32x24", "--spp", "4", "-o"])
            .arg(dir.join(format!("{name}.exr")))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{name}: {stderr}");
        (stderr, std::fs::read(dir.join(format!("{name}.exr"))).unwrap())
    };
    let (said_on, on) = run("on", "");
    let (said_off, off) = run("off", "depth_surface = false\n");
    assert!(said_on.contains("depth surface:") && said_on.contains("triangles"), "{said_on}");
    assert!(!said_off.contains("depth surface"), "{said_off}");
    assert_ne!(on, off, "the cabinet's pixels differ");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A red box nobody modelled stands in the middle of a room, 1.2 m from the capture point and
/// 2.8 m in front of the wall behind it. An omni-directional stereo panorama from the capture
/// point: with the depth surface, each eye sees the box shifted by the box's own disparity, as
/// in the truth; without it, the box is painted on the wall and shifts by the wall's.
#[test]
fn a_stereo_panorama_shows_the_unmodelled_box_at_its_own_disparity() {
    let room = r#"
[render]
max_bounces = 2

[materials.walls]
type = "diffuse"
albedo = 0.6

[materials.red]
type = "diffuse"
albedo = [0.8, 0.05, 0.05]

[materials.lamp]
type = "emissive"
radiance = 5.0
albedo = 0.0

[[mesh]]
name = "room"
class = "environment"
material = "walls"
shape = "box"
min = [-4.0, -4.0, 0.0]
max = [4.0, 4.0, 3.0]
inward = true

[[mesh]]
name = "lamp"
class = "environment"
material = "lamp"
shape = "quad"
corners = [[-1.0, -1.0, 2.99], [-1.0, 1.0, 2.99], [1.0, 1.0, 2.99], [1.0, -1.0, 2.99]]

[[mesh]]
name = "box"
class = "environment"
material = "red"
shape = "box"
min = [1.2, -0.25, 1.0]
max = [1.5, 0.25, 1.5]

[[camera]]
type = "equirect"
position = [0.0, 0.0, 1.25]
stereo = "top-bottom"
ipd = 0.3
"#;
    const W: u32 = 256;
    let at = Vec3::new(0.0, 0.0, 1.25);
    let truth = scene(room);
    let map = capture_map(&truth, at, (1024, 512), 16, 17);
    let mut plain = truth.clone();
    plain.meshes.retain(|m| m.name != "box");
    let mut surfaced = plain.clone();
    assert!(add_depth_surface(&mut surfaced, &map) > 100);
    let render = |sc: &Scene, lighting: Lighting| {
        let opts = Options { lighting, max_bounces: 2, ..Options::default() };
        let s = Setup { spp: 16, size: (W, W), opts, filter: Some(FilterSampler::box_filter()), ..Setup::default() };
        let r = render_scene(sc, Some(&map), &s);
        assert_all_finite(&r, "stereo panorama");
        r.means()
    };
    // The red box's column in each eye: the centroid of red over green.
    let disparity = |img: &[PixelMean]| {
        let eye = |rows: std::ops::Range<u32>| {
            let (mut s, mut sx) = (0.0f64, 0.0f64);
            for y in rows {
                for x in 0..W {
                    let c = img[(y * W + x) as usize].radiance;
                    let v = (c.x - 2.0 * c.y).max(0.0) as f64;
                    s += v;
                    sx += v * (x as f64 + 0.5);
                }
            }
            assert!(s > 0.0, "no red in an eye");
            sx / s
        };
        eye(0..W / 2) - eye(W / 2..W)
    };
    let (t, with, without) = (
        disparity(&render(&truth, Lighting::Full)),
        disparity(&render(&surfaced, Lighting::LightDepth)),
        disparity(&render(&plain, Lighting::LightDepth)),
    );
    // The eyes' rays to a point at distance d turn by asin(ipd / 2d) each way.
    let expect = |d: f64| 2.0 * (0.15 / d).asin() / std::f64::consts::TAU * W as f64;
    eprintln!(
        "disparity (pixels): truth {t:.2}, with the depth surface {with:.2}, without {without:.2}; at the box's \
         face {:.2}, at the wall {:.2}",
        expect(1.2),
        expect(4.0)
    );
    assert!((with - t).abs() < 0.3, "with the depth surface: {with:.2} pixels against the truth's {t:.2}");
    assert!(
        (without - t).abs() > 3.0,
        "the test needs the painted box to shift otherwise: {without:.2} against {t:.2}"
    );
}

/// The first real surface a camera ray from `o` along unit `d` meets in [`ROOM`] (the cabinet
/// modelled), or `None` where the ball is in front: whether the capture point sees it (the
/// segment from it to the capture point leaves the cabinet alone).
fn seen_by_capture(o: Vec3, d: Vec3) -> Option<bool> {
    let (lo, hi) = (Vec3::new(-2.0, -2.0, 0.0), Vec3::new(2.0, 2.0, 2.5));
    let exit = |o: Vec3, d: Vec3| {
        let t = Vec3::select(d.cmpgt(Vec3::ZERO), hi - o, lo - o) / d;
        t.min_element()
    };
    let t_room = exit(o, d);
    let t = ray_box(o, d, CABINET).map_or(t_room, |(t, _)| t.min(t_room));
    if ray_sphere(o, d, BALL).is_some_and(|tb| tb < t) {
        return None;
    }
    let p = o + d * t;
    let to = CAPTURE_AT - p;
    let (dist, dir) = (to.length(), to.normalize());
    // From a little off the surface; a start inside the cabinet (a face turned away) is blocked.
    Some(!ray_box(p + dir * 1e-3, dir, CABINET).is_some_and(|(tc, _)| tc < dist))
}

/// The unseen pass marks what the capture point never saw. From the displaced camera, pixels
/// whose every ray (corners and centre) meets a surface hidden from the capture point (the wall
/// and floor behind the cabinet, the cabinet's far side) against those whose every ray meets one
/// it saw, worked out on the room's boxes alone; from the capture point itself, next to nothing.
#[test]
fn the_unseen_pass_marks_what_the_capture_point_never_saw() {
    let f = fixture();
    let (w, h) = FRAME;
    let classify = |camera: &Camera| {
        let cam = camera.prepare(w as f32 / h as f32);
        let (mut hidden, mut seen) = (Vec::new(), Vec::new());
        for y in 0..h {
            for x in 0..w {
                let kinds: Vec<Option<bool>> = [(0.5, 0.5), (0.05, 0.05), (0.95, 0.05), (0.05, 0.95), (0.95, 0.95)]
                    .iter()
                    .filter_map(|(dx, dy)| {
                        let film = Vec2::new((x as f32 + dx) / w as f32, (y as f32 + dy) / h as f32);
                        cam.generate_ray(film, Vec2::splat(0.5)).map(|r| seen_by_capture(r.org, r.dir.normalize()))
                    })
                    .collect();
                let i = (y * w + x) as usize;
                if kinds.len() == 5 && kinds.iter().all(|k| *k == Some(false)) {
                    hidden.push(i);
                } else if kinds.len() == 5 && kinds.iter().all(|k| *k == Some(true)) {
                    seen.push(i);
                }
            }
        }
        (hidden, seen)
    };
    let share =
        |px: &[PixelMean], idx: &[usize]| idx.iter().map(|&i| px[i].unseen as f64).sum::<f64>() / idx.len() as f64;

    // Across the room from the capture point, looking past the cabinet's far side.
    let behind = Camera::perspective(Vec3::new(1.0, 1.3, 0.9), Vec3::new(1.8, -0.5, 0.6), Vec3::Z, 50.0);
    let (hidden, seen) = classify(&behind);
    assert!(hidden.len() > 30 && seen.len() > 1000, "{} hidden and {} seen pixels", hidden.len(), seen.len());
    let (mut marked, mut false_marks, mut without) = (1f64, 0f64, 0f64);
    for seed in seeds(&[1]) {
        for (name, sc) in [("with the depth surface", &f.surfaced), ("without", &f.plain)] {
            let px = render_from(sc, &f.map, Lighting::LightDepth, 16, seed, &behind);
            let (a, b) = (share(&px, &hidden), share(&px, &seen));
            eprintln!("seed {seed}, {name}: marked unseen: {a:.4} of the hidden pixels, {b:.4} of the seen ones");
            // Without the surface the cabinet's far side is not known to be missing: only what is
            // drawn without a photograph is marked (the wall behind the cabinet, not the wall
            // seen through where its far side stands).
            if name == "without" {
                without = without.max(a);
                continue;
            }
            marked = marked.min(a);
            false_marks = false_marks.max(b);
        }
    }
    assert!(marked > UNSEEN_MARKED, "only {marked:.4} of the pixels the capture never saw are marked");
    assert!(false_marks < UNSEEN_FALSE, "{false_marks:.4} of the pixels the capture saw are marked unseen");
    assert!(without < marked, "the surface's march adds what lies behind the cabinet: {without:.4} then {marked:.4}");

    let capture = Camera::perspective(CAPTURE_AT, Vec3::new(1.75, -0.3, 0.7), Vec3::Z, 60.0);
    let (hidden, _) = classify(&capture);
    assert!(hidden.is_empty(), "the capture point sees every first hit of its own camera");
    let px = render_from(&f.surfaced, &f.map, Lighting::LightDepth, 16, 1, &capture);
    let all: Vec<usize> = (0..px.len()).collect();
    let s = share(&px, &all);
    eprintln!("from the capture point: {s:.5} of the frame marked unseen");
    assert!(s < UNSEEN_AT_CAPTURE, "from the capture point {s:.5} of the frame is marked unseen");
}

// From the module's command: the share of the hidden pixels left unmarked 1.5× the worst of
// seeds 1–3 (0.0047 left), the seen pixels marked (0.0104, at the cabinet's and the ball's
// edges) and the capture point's frame marked (0.0042, at silhouettes, where the look-up blends
// in the surface behind) 1.5× theirs.
const UNSEEN_MARKED: f64 = 1.0 - 0.007;
const UNSEEN_FALSE: f64 = 0.016;
const UNSEEN_AT_CAPTURE: f64 = 0.0065;

/// The floor the ball leaves alone, from the capture point, is as bright as the truth's whether
/// the cabinet is modelled or only in the map (its depth surface, or nothing): an unmodelled
/// object does not darken the support surfaces around it. Untouched: the truth with the ball
/// within 1.5% of the truth without it, on the floor.
#[test]
fn an_unmodelled_cabinet_leaves_the_untouched_floor_as_it_was() {
    let f = fixture();
    let cam = Camera::perspective(CAPTURE_AT, Vec3::new(1.0, -0.5, 0.0), Vec3::Z, 70.0);
    let go = |sc: &Scene, lighting: Lighting, spp: u32, seed: u64| render_from(sc, &f.map, lighting, spp, seed, &cam);
    let truth = go(&f.truth, Lighting::Full, 1024, 3);
    let mut empty = f.truth.clone();
    empty.meshes.retain(|m| m.name != "ball");
    let plate = go(&empty, Lighting::Full, 1024, 3);
    let idx: Vec<usize> = (0..truth.len())
        .filter(|&i| {
            let change = (truth[i].radiance - plate[i].radiance).abs() / plate[i].radiance.max(Vec3::splat(1e-3));
            truth[i].normal.z > 0.99 && change.max_element() < 0.015
        })
        .collect();
    assert!(idx.len() > 1000, "{} untouched floor pixels", idx.len());
    let mut modelled = f.plain.clone();
    modelled.meshes.push(f.truth.meshes.iter().find(|m| m.name == "cabinet").unwrap().clone());
    let sum = |c: Vec3| (c.x + c.y + c.z) as f64;
    let t = sum(mean(&truth, &idx));
    let (mut worst, mut apart) = (0f64, 0f64);
    for seed in seeds(&[1]) {
        let bias = |sc: &Scene| sum(mean(&go(sc, Lighting::LightDepth, 256, seed), &idx)) / t - 1.0;
        let (m, s, p) = (bias(&modelled), bias(&f.surfaced), bias(&f.plain));
        eprintln!(
            "seed {seed}: the untouched floor's bias {m:+.4} modelled, {s:+.4} with the depth surface, {p:+.4} without"
        );
        worst = worst.max(m.abs()).max(s.abs()).max(p.abs());
        apart = apart.max((s - m).abs()).max((p - m).abs());
    }
    assert!(worst < UNTOUCHED_BIAS, "the untouched floor's bias reaches {worst:+.4}");
    assert!(apart < UNTOUCHED_APART, "the unmodelled cabinet moves the untouched floor by {apart:.4}");
}

/// 1.5× the worst of seeds 1–3 over the three scenes (the module's command; +0.0039, the
/// map's own noise: the same with the cabinet modelled).
const UNTOUCHED_BIAS: f64 = 0.006;
/// The same for the bias's change from the modelled cabinet's (0.0009 with the depth surface;
/// 0.0065 if the surface hid the map's lights from the floor).
const UNTOUCHED_APART: f64 = 0.0014;
