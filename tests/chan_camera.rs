//! Nuke `.chan` camera tracks against Blender: `tests/fixtures/chan/` holds a camera that Blender
//! 5 animated (travelling, turning about all three axes, zooming) exported as `.chan` in two
//! rotation orders, and where Blender projects eight world points in each of its 24 frames. The
//! camera lightdepth imports from each file, posed at each frame, must send the ray through
//! each of those pixels to its point.

use std::path::Path;

use glam::{Vec2, Vec3};
use lightdepth::scene::Scene;

const W: f32 = 320.0;
const H: f32 = 180.0;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/chan").join(name)
}

fn scene(chan_lines: &str) -> Scene {
    let text = format!(
        "[render]\nwidth = 320\nheight = 180\n\n[[camera]]\nname = \"tracked\"\ntype = \"perspective\"\n{chan_lines}"
    );
    Scene::from_toml_str(&text, &fixture("scene.toml")).unwrap()
}

/// Blender's projections: (frame, world point, pixel from the top-left).
fn projections() -> Vec<(i64, Vec3, Vec2)> {
    let text = std::fs::read_to_string(fixture("projections.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0] as i64, Vec3::new(v[1] as f32, v[2] as f32, v[3] as f32), Vec2::new(v[4] as f32, v[5] as f32))
        })
        .collect()
}

/// The largest error, in pixels, between where Blender sees each point and where lightdepth's
/// ray through that pixel passes: the angle between the ray and the point, over the angle a
/// pixel spans at the image centre.
fn worst_pixel_error(mut s: Scene) -> f32 {
    let mut worst = 0f32;
    let rows = projections();
    assert_eq!(rows.len(), 24 * 8);
    for (frame, point, px) in rows {
        s.pose(frame).unwrap();
        let cam = &s.cameras[0].camera;
        let ray = cam.generate_ray(px / Vec2::new(W, H), W / H).unwrap();
        let to_point = (point - ray.org).normalize();
        // atan2 of the cross and dot products: acos of a dot product near 1 cannot resolve the
        // angle of a hundredth of a pixel in 32-bit floats.
        let d = ray.dir.normalize();
        let angle = d.cross(to_point).length().atan2(d.dot(to_point));
        let lightdepth::scene::camera::Camera::Perspective { fov_deg, .. } = *cam else { panic!() };
        let per_pixel = 2.0 * (fov_deg.to_radians() * 0.5).tan() / H;
        worst = worst.max(angle.tan() / per_pixel);
    }
    worst
}

#[test]
fn chan_in_both_rotation_orders_matches_blender_to_a_thousandth_of_a_pixel() {
    for (file, order) in [("camera_xyz.chan", "xyz"), ("camera_zxy.chan", "zxy")] {
        let s = scene(&format!("chan = \"{file}\"\nchan_rotation_order = \"{order}\"\nchan_up = \"+Z\"\n"));
        assert_eq!(s.animation.frames, Some((1, 24)), "{file}");
        let e = worst_pixel_error(s);
        eprintln!("{file}: worst {e:.2e} px");
        // Blender writes single-precision values: about 1e-4 px is its own rounding and ours
        // (`cargo test --release --test chan_camera -- --nocapture` prints it).
        assert!(e < 1e-3, "{file}: {e} px");
    }
}

#[test]
fn the_wrong_convention_is_visibly_wrong() {
    // The same file read in the other order, or left Y-up, misses by many pixels: the test
    // above can tell the conventions apart.
    let swapped = scene("chan = \"camera_xyz.chan\"\nchan_rotation_order = \"zxy\"\nchan_up = \"+Z\"\n");
    assert!(worst_pixel_error(swapped) > 5.0);
    let y_up = scene("chan = \"camera_zxy.chan\"\nchan_up = \"+Y\"\n");
    assert!(worst_pixel_error(y_up) > 5.0);
}

#[test]
fn a_broken_chan_file_is_named_with_its_line() {
    let dir = std::env::temp_dir().join(format!("lightdepth-chan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dir = Dir(dir);
    std::fs::write(dir.0.join("bad.chan"), "1 0 0 0 0 0 0 40\n2 0 0 zero 0 0 0 40\n").unwrap();
    let text = "[[camera]]\ntype = \"perspective\"\nchan = \"bad.chan\"\n";
    let e = Scene::from_toml_str(text, &dir.0.join("s.toml")).unwrap_err().to_string();
    assert!(e.contains("bad.chan:2:") && e.contains("tz 'zero'"), "{e}");
    let text = "[[camera]]\ntype = \"perspective\"\nchan = \"missing.chan\"\n";
    let e = Scene::from_toml_str(text, &dir.0.join("s.toml")).unwrap_err().to_string();
    assert!(e.contains("missing.chan"), "{e}");
    let text = "[[camera]]\ntype = \"perspective\"\nchan = \"bad.chan\"\nposition = [0, 0, 0]\n";
    std::fs::write(dir.0.join("bad.chan"), "1 0 0 0 0 0 0\n").unwrap();
    let e = Scene::from_toml_str(text, &dir.0.join("s.toml")).unwrap_err().to_string();
    assert!(e.contains("both place the camera"), "{e}");
}

/// A scratch folder, removed at the end.
struct Dir(std::path::PathBuf);

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
