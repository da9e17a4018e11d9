//! The method against an independent truth: Blender Cycles' renders of a room with CG objects
//! (tests/fixtures/cycles_truth/, made by its `make_truth.py`; modelled for lightdepth in
//! scenes/validation/cycles_room.toml). lightdepth renders the objects into the light-depth map
//! Cycles made of the empty room, from the capture point and from a displaced camera, and each
//! region of the frame is held to Cycles' truth:
//!
//! - the objects (diffuse ball, flat box, glass ball) and the mirror ball, by the truth's object
//!   index;
//! - the support floor that the objects change (shadows, bounce): floor pixels where the truth
//!   and the empty-room plate differ by more than 8% after a 5×5 blur;
//! - the floor they leave alone (within 1.5%), and its bias (mean against mean).
//!
//! The `directional` baseline (the same map at infinity) must be clearly worse on the objects
//! and on the changed floor. Cycles' shadow-catcher composite is measured beside them for
//! docs/accuracy.md (printed, not gated: it is Cycles' workflow, not lightdepth).
//!
//! Bounds are 1.5× the worst of seeds 1, 2 and 3 at this spp, measured with
//! `LIGHTDEPTH_SEEDS=1,2,3 cargo test --release --test cycles_truth -- --nocapture` (it prints
//! every figure; without the variable it renders seed 1). A map whose depth is read 25% too long
//! fails the changed floor's bound by 2×.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use glam::Vec3;
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::Options;
use lightdepth::output::compare::{Image, metrics};
use lightdepth::scene::{Lighting, Scene};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const SPP: u32 = 128;
const BOUNDS_CAPTURE: [f64; 5] = [0.020, 0.016, 0.0087, 0.0027, 0.0061];
const BOUNDS_DISPLACED: [f64; 5] = [0.0144, 0.025, 0.010, 0.0015, 0.0029];

fn fixture(name: &str) -> PathBuf {
    Path::new(ROOT).join("tests/fixtures/cycles_truth").join(name)
}

fn load(name: &str) -> Image {
    Image::load(&fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The regions of one shot, as pixel masks.
struct Regions {
    objects: Vec<bool>,
    mirror: Vec<bool>,
    changed: Vec<bool>,
    untouched: Vec<bool>,
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The mean luminance of the 5×5 pixels around each pixel (clamped at the edges).
fn blurred(img: &Image) -> Vec<f32> {
    let (w, h) = (img.width as i64, img.height as i64);
    let mut out = vec![0.0; img.rgb.len()];
    for y in 0..h {
        for x in 0..w {
            let (mut s, mut n) = (0.0, 0.0);
            for dy in -2..=2 {
                for dx in -2..=2 {
                    let (u, v) = ((x + dx).clamp(0, w - 1), (y + dy).clamp(0, h - 1));
                    s += luminance(img.rgb[(v * w + u) as usize]);
                    n += 1.0;
                }
            }
            out[(y * w + x) as usize] = s / n;
        }
    }
    out
}

fn regions(truth: &Image, plate: &Image) -> Regions {
    let index: Vec<u32> =
        truth.channel("A").expect("the truth's A is the object index").iter().map(|&a| a.round() as u32).collect();
    let (t, p) = (blurred(truth), blurred(plate));
    let change: Vec<f32> = t.iter().zip(&p).map(|(t, p)| (t - p).abs() / p.max(1e-3)).collect();
    let floor = |i: usize| index[i] == 1;
    Regions {
        objects: index.iter().map(|&k| matches!(k, 3..=5)).collect(),
        mirror: index.iter().map(|&k| k == 2).collect(),
        changed: (0..index.len()).map(|i| floor(i) && change[i] > 0.08).collect(),
        untouched: (0..index.len()).map(|i| floor(i) && change[i] < 0.015).collect(),
    }
}

/// relMSE per region and the untouched floor's bias (mean ÷ truth's mean − 1).
#[derive(Debug, Clone, Copy)]
struct Scores {
    objects: f64,
    mirror: f64,
    changed: f64,
    untouched: f64,
    bias: f64,
}

fn scores(test: &[Vec3], truth: &Image, r: &Regions) -> Scores {
    let m = |sel: &[bool]| metrics(test, &truth.rgb, sel);
    let u = m(&r.untouched);
    Scores {
        objects: m(&r.objects).rel_mse,
        mirror: m(&r.mirror).rel_mse,
        changed: m(&r.changed).rel_mse,
        untouched: u.rel_mse,
        bias: u.mean_test / u.mean_reference - 1.0,
    }
}

/// lightdepth's render of the scene through `camera` in `lighting`, with `seed`.
fn render(scene: &Scene, camera: &str, lighting: Lighting, seed: u64) -> Vec<Vec3> {
    let mut map = scene.load_map().expect("the map loads").expect("the scene has a map");
    if lighting == Lighting::Directional {
        map.make_directional();
    }
    let s = Setup {
        spp: SPP,
        size: (scene.settings.width, scene.settings.height),
        opts: Options::from_settings(&scene.settings, lighting),
        seed,
        ..Setup::default()
    };
    let cam = &scene.camera(Some(camera)).expect("camera").camera;
    let r = render_with_camera(scene, Some(&map), &s, cam, FilterSampler::for_filter(&scene.settings.filter));
    assert_all_finite(&r, camera);
    r.means().iter().map(|p| p.radiance).collect()
}

#[test]
fn the_method_is_close_to_cycles_and_directional_is_not() {
    let scene = Scene::load(&Path::new(ROOT).join("scenes/validation/cycles_room.toml")).expect("scene loads");
    // Per camera, the method's bounds: relMSE on the objects, the mirror ball, the changed floor
    // and the untouched floor, then the untouched floor's |bias|. 1.5x the worst of seeds 1-3:
    // LIGHTDEPTH_SEEDS=1,2,3 cargo test --release --test cycles_truth -- --nocapture
    let bounds = [("capture", BOUNDS_CAPTURE), ("displaced", BOUNDS_DISPLACED)];
    for (camera, [objects, mirror, changed, untouched, bias]) in bounds {
        let truth = load(&format!("truth_{camera}.exr"));
        let plate = load(&format!("plate_{camera}.exr"));
        let catcher = load(&format!("catcher_{camera}.exr"));
        let r = regions(&truth, &plate);
        let count = |m: &[bool]| m.iter().filter(|&&b| b).count();
        let sizes = [&r.objects, &r.mirror, &r.changed, &r.untouched].map(|m| count(m));
        println!("{camera}: pixels in the objects, mirror, changed floor, untouched floor: {sizes:?}");
        assert!(sizes.iter().all(|&n| n >= 300), "{camera}: a region is too small to measure: {sizes:?}");
        println!("{camera}: Cycles shadow catcher {:?}", scores(&catcher.rgb, &truth, &r));
        let directional = scores(&render(&scene, camera, Lighting::Directional, 1), &truth, &r);
        println!("{camera}: directional {directional:?}");
        for seed in seeds(&[1]) {
            let m = scores(&render(&scene, camera, Lighting::LightDepth, seed), &truth, &r);
            println!("{camera}: method, seed {seed}: {m:?}");
            let within = [
                ("objects", m.objects, objects),
                ("mirror ball", m.mirror, mirror),
                ("changed floor", m.changed, changed),
                ("untouched floor", m.untouched, untouched),
                ("untouched floor's |bias|", m.bias.abs(), bias),
            ];
            for (region, value, bound) in within {
                assert!(value <= bound, "{camera}, seed {seed}: {region}: {value:.4} over the bound {bound}");
            }
            // The baseline at infinity is clearly worse where the light's position matters.
            for (region, ld, dir) in
                [("objects", m.objects, directional.objects), ("changed floor", m.changed, directional.changed)]
            {
                assert!(
                    dir > 4.0 * ld,
                    "{camera}: {region}: directional relMSE {dir:.4} is not 4x the method's {ld:.4}"
                );
            }
        }
    }
}
