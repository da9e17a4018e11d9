//! The commands for a photographed panorama: `depth` (the depth from the modelled room, as a
//! light-depth map), `overlay` (the model's outlines over the photograph) and `fit` (the map's
//! rotation and origin from correspondences): what they write, and bad input refused with exit
//! status 2, naming the file and line, with nothing written.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use glam::{DVec3, Vec3};
use lightdepth::map::calibrate::pixel_of_point;
use lightdepth::map::{LightDepthMap, MapSpec, MapTransform};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-cli-photo-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(BIN).args(args).stdin(Stdio::null()).output().expect("binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn blender_room() -> String {
    format!("{ROOT}/scenes/validation/blender_room.toml")
}

/// `depth` writes the panorama with the meshes' depth in A; it loads back as the scene's own
/// `depth = "meshes"` map, pixel for pixel, and with both ray engines alike.
#[test]
fn depth_writes_the_map_with_the_meshes_depth() {
    let d = tmpdir("depth");
    let out = d.join("room.exr");
    let (code, _, err) = run(&["depth", &blender_room(), "-o", out.to_str().unwrap(), "--accel", "bvh"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("32768 of 32768 pixels see a modelled mesh"), "{err}");
    let mut spec = MapSpec::new(out.file_name().unwrap().to_str().unwrap());
    spec.transform = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let written = LightDepthMap::load(&spec, &d).unwrap();
    let scene = lightdepth::scene::Scene::load(Path::new(&blender_room())).unwrap();
    let own = scene.load_map_with(lightdepth::accel::AccelKind::Bvh).unwrap().unwrap();
    assert_eq!(written.depth_light(), own.depth_light());
    assert_eq!(written.radiance(), own.radiance());
    // Embree: the same depths to float tolerance.
    let (code, _, err) = run(&["depth", &blender_room(), "-o", d.join("e.exr").to_str().unwrap(), "-q"]);
    assert_eq!(code, 0, "{err}");
    let mut spec_e = spec.clone();
    spec_e.radiance = "e.exr".into();
    let e = LightDepthMap::load(&spec_e, &d).unwrap();
    assert!(e.depth_light().iter().zip(written.depth_light()).all(|(a, b)| (a - b).abs() <= 1e-4 * b));
}

/// `overlay` writes the panorama (at its own size) and a camera's view with the outlines drawn.
#[test]
fn overlay_writes_the_outlines_over_the_panorama_and_a_camera() {
    let d = tmpdir("overlay");
    let pano = d.join("pano.png");
    let (code, _, err) = run(&["overlay", &blender_room(), "-o", pano.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let img = image::open(&pano).unwrap().into_rgb8();
    assert_eq!(img.dimensions(), (256, 128));
    // The room's edges: cyan (environment) and yellow (the support floor) pixels are there.
    let cyan = img.pixels().filter(|p| p.0 == [0, 255, 255]).count();
    let yellow = img.pixels().filter(|p| p.0[0] == 255 && p.0[2] == 0 && p.0[1] > 200).count();
    assert!(cyan > 300 && yellow > 200, "{cyan} cyan, {yellow} yellow outline pixels");
    let view = d.join("view.png");
    let (code, _, err) =
        run(&["overlay", &blender_room(), "--camera", "main", "--size", "64x36", "-o", view.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(image::open(&view).unwrap().into_rgb8().dimensions(), (64, 36));
    // An unknown camera: exit 2, the cameras listed, nothing written.
    let none = d.join("none.png");
    let (code, _, err) = run(&["overlay", &blender_room(), "--camera", "nope", "-o", none.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nope") && err.contains("main"), "{err}");
    assert!(!none.exists());
}

/// `fit` prints the [map] values that place the panorama: here the Blender room's corners read
/// off its panorama, which was taken at (0.4, 0.2, 1.5) unrotated, from a scene whose [map] is
/// 10 cm and 5° off.
#[test]
fn fit_prints_the_map_values_and_the_residual() {
    let d = tmpdir("fit");
    let truth = MapTransform::at(Vec3::new(0.4, 0.2, 1.5));
    let mut csv = String::from("# x, y, X, Y, Z\n");
    for &(x, y, z) in &[
        (-2.0, -1.6, 0.0),
        (2.0, -1.6, 0.0),
        (2.0, 1.6, 0.0),
        (-2.0, 1.6, 0.0),
        (-2.0, -1.6, 2.4),
        (2.0, -1.6, 2.4),
        (2.0, 1.6, 2.4),
        (-2.0, 1.6, 2.4),
    ] {
        let [px, py] = pixel_of_point(&truth, DVec3::new(x, y, z), 256, 128);
        csv += &format!("{:.2}, {:.2}, {x}, {y}, {z}\n", px, py);
    }
    std::fs::write(d.join("points.csv"), &csv).unwrap();
    let text = std::fs::read_to_string(blender_room()).unwrap();
    let off = text
        .replace("origin = [0.4, 0.2, 1.5]", "origin = [0.5, 0.2, 1.5]")
        .replace("rotation = [0.0, 0.0, 0.0]", "rotation = [0.0, 0.0, 5.0]")
        .replace("\"../maps/room_blender5.exr\"", &format!("\"{ROOT}/scenes/maps/room_blender5.exr\""));
    std::fs::write(d.join("off.toml"), off).unwrap();
    let scene = d.join("off.toml");
    let (code, out, err) = run(&["fit", scene.to_str().unwrap(), d.join("points.csv").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    eprintln!("{out}{err}");
    assert!(out.contains("[map]"), "{out}");
    let vec3 = |key: &str| -> DVec3 {
        let line = out.lines().find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no {key} in {out}"));
        let v: Vec<f64> =
            line.split(['[', ']']).nth(1).unwrap().split(',').map(|x| x.trim().parse().unwrap()).collect();
        DVec3::new(v[0], v[1], v[2])
    };
    // Pixels rounded to 0.01 (0.014° at 256 wide): the truth to a millimetre and 0.01°.
    assert!((vec3("origin = ") - DVec3::new(0.4, 0.2, 1.5)).length() < 1e-3, "{out}");
    assert!(vec3("rotation = ").length() < 0.01, "{out}");
    assert!(out.contains("correspondences"), "{out}");
    let rms: f64 = out.split("residual ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(rms < 0.05, "residual {rms} px (pixels rounded to 0.01)");

    // A bad line: exit 2, the file, the line and what was expected.
    std::fs::write(d.join("bad.csv"), format!("{csv}12, 40, 1.0, 2.0\n")).unwrap();
    let (code, _, err) = run(&["fit", scene.to_str().unwrap(), d.join("bad.csv").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.csv:10: expected 5 numbers"), "{err}");
    // Two points: too few.
    let two: String = csv.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(d.join("two.csv"), two).unwrap();
    let (code, _, err) = run(&["fit", scene.to_str().unwrap(), d.join("two.csv").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("two.csv") && err.contains("at least 3 points"), "{err}");
    // A missing file.
    let (code, _, err) = run(&["fit", scene.to_str().unwrap(), d.join("nope.csv").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nope.csv"), "{err}");
}

/// `depth` and `render` refuse what they cannot use, with exit status 2 and nothing written: a
/// scene without a map, an LDR panorama that does not decode, `depth = "meshes"` with a
/// `depth_channel`.
#[test]
fn bad_input_is_refused_with_nothing_written() {
    let d = tmpdir("bad");
    let out = d.join("out.exr");
    std::fs::write(d.join("nomap.toml"), "[[mesh]]\nname = \"f\"\nclass = \"environment\"\nshape = \"quad\"\n")
        .unwrap();
    let (code, _, err) = run(&["depth", d.join("nomap.toml").to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nomap.toml") && err.contains("[map]"), "{err}");
    std::fs::write(d.join("broken.jpg"), b"\xff\xd8\xff not a jpeg").unwrap();
    let scene = "[map]\nradiance = \"broken.jpg\"\ndepth = \"meshes\"\n[[mesh]]\nname = \"f\"\nclass = \"environment\"\nshape = \"quad\"\n";
    std::fs::write(d.join("ldr.toml"), scene).unwrap();
    let (code, _, err) = run(&["depth", d.join("ldr.toml").to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("broken.jpg") && err.contains("not a readable PNG or JPEG"), "{err}");
    let (code, _, err) = run(&["render", d.join("ldr.toml").to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 2, "{err}");
    std::fs::write(
        d.join("chan.toml"),
        scene.replace("depth = \"meshes\"", "depth = \"meshes\"\ndepth_channel = \"A\""),
    )
    .unwrap();
    let (code, _, err) = run(&["render", d.join("chan.toml").to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("depth_channel") && err.contains("meshes"), "{err}");
    assert!(!out.exists() && !d.join("out.png").exists());
}
