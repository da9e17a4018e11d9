//! The `lightdepth compare` command line: metrics on images with known differences, overall, in a
//! channel mask and in a region; the false-colour error PNG; the `--max-relmse` exit code; and
//! bad input (exit 2, with a message that names the file).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::Vec3;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lightdepth"))
}

/// A fresh folder for one test.
fn dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lightdepth-cli-compare-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 4×2 RGBA float EXR: the colours row-major, A as given.
fn write(path: &Path, rgb: &[Vec3], a: &[f32]) {
    lightdepth::output::exr::write_map_exr(path, 4, 2, rgb, a).unwrap();
}

/// Reference: every pixel 1. Test: row 0 equal, row 1 = 2 (an error of 1 in each channel), and
/// its A channel is 1 on row 0, 0 on row 1.
fn pair(d: &Path) -> (PathBuf, PathBuf) {
    let (t, r) = (d.join("test.exr"), d.join("ref.exr"));
    let mut rgb = vec![Vec3::ONE; 8];
    rgb[4..].fill(Vec3::splat(2.0));
    write(&t, &rgb, &[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    write(&r, &[Vec3::ONE; 8], &[0.0; 8]);
    (t, r)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run lightdepth")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The value of one `name value` line of compare's output.
fn metric(out: &Output, name: &str) -> f64 {
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| {
            let mut it = l.split_whitespace();
            (it.next() == Some(name)).then(|| it.next().unwrap().parse::<f64>().unwrap())
        })
        .unwrap_or_else(|| panic!("no '{name}' in output:\n{text}"))
}

fn assert_close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-5 * b.abs().max(1e-12), "{a} vs {b}");
}

#[test]
fn metrics_over_the_whole_image() {
    let d = dir("whole");
    let (t, r) = pair(&d);
    let out = run(&["compare", s(&t), s(&r)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // 4 of 8 pixels off by 1 in every channel.
    assert_eq!(metric(&out, "pixels"), 8.0);
    assert_close(metric(&out, "rmse"), 0.5f64.sqrt());
    assert_close(metric(&out, "relmse"), 0.5 / 1.01);
    assert_close(metric(&out, "mae"), 0.5);
    assert_close(metric(&out, "max"), 1.0);
    assert_close(metric(&out, "mean"), 1.5);
    // An image against itself: all zero.
    let same = run(&["compare", s(&r), s(&r)]);
    assert!(same.status.success());
    assert_eq!(metric(&same, "rmse"), 0.0);
    assert_eq!(metric(&same, "relmse"), 0.0);
}

#[test]
fn metrics_in_a_channel_mask() {
    let d = dir("mask");
    let (t, r) = pair(&d);
    // A > 0.5: row 0 only, where the images agree.
    let inside = run(&["compare", s(&t), s(&r), "--mask", "A"]);
    assert!(inside.status.success(), "{}", String::from_utf8_lossy(&inside.stderr));
    assert_eq!(metric(&inside, "pixels"), 4.0);
    assert_eq!(metric(&inside, "rmse"), 0.0);
    // Inverted: row 1, where they differ by 1.
    let outside = run(&["compare", s(&t), s(&r), "--mask", "!A"]);
    assert!(outside.status.success());
    assert_eq!(metric(&outside, "pixels"), 4.0);
    assert_close(metric(&outside, "rmse"), 1.0);
    assert_close(metric(&outside, "relmse"), 1.0 / 1.01);
    // The threshold moves the mask edge: A > 1.5 selects nothing, which is an error.
    let none = run(&["compare", s(&t), s(&r), "--mask", "A", "--threshold", "1.5"]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("no pixel"));
}

#[test]
fn metrics_in_a_region() {
    let d = dir("region");
    let (t, r) = pair(&d);
    let row1 = run(&["compare", s(&t), s(&r), "--region", "0,1,4,2"]);
    assert!(row1.status.success(), "{}", String::from_utf8_lossy(&row1.stderr));
    assert_eq!(metric(&row1, "pixels"), 4.0);
    assert_close(metric(&row1, "mae"), 1.0);
    let corner = run(&["compare", s(&t), s(&r), "--region", "1,0,3,1"]);
    assert_eq!(metric(&corner, "pixels"), 2.0);
    assert_eq!(metric(&corner, "max"), 0.0);
    // A region straddling both rows: 2 of 4 pixels off.
    let square = run(&["compare", s(&t), s(&r), "--region", "2,0,4,2"]);
    assert_close(metric(&square, "rmse"), 0.5f64.sqrt());
    // Outside the image, or empty: bad input.
    for bad in ["0,0,5,2", "2,1,2,2"] {
        let out = run(&["compare", s(&t), s(&r), "--region", bad]);
        assert_eq!(out.status.code(), Some(2), "--region {bad}");
    }
}

#[test]
fn max_relmse_sets_the_exit_code() {
    let d = dir("threshold");
    let (t, r) = pair(&d);
    // relMSE is 0.495.
    let over = run(&["compare", s(&t), s(&r), "--max-relmse", "0.4"]);
    assert_eq!(over.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&over.stderr).contains("exceeds"));
    // The metrics are still printed.
    assert_close(metric(&over, "relmse"), 0.5 / 1.01);
    let under = run(&["compare", s(&t), s(&r), "--max-relmse", "0.6"]);
    assert_eq!(under.status.code(), Some(0));
    // The threshold applies to the masked pixels only.
    let masked = run(&["compare", s(&t), s(&r), "--mask", "A", "--max-relmse", "1e-9"]);
    assert_eq!(masked.status.code(), Some(0));
}

#[test]
fn error_png_shows_where_the_images_differ() {
    let d = dir("png");
    let (t, r) = pair(&d);
    let png = d.join("err.png");
    let out = run(&["compare", s(&t), s(&r), "--error-png", s(&png)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).expect("error PNG").to_rgb8();
    assert_eq!(img.dimensions(), (4, 2));
    for x in 0..4 {
        assert_eq!(img.get_pixel(x, 0).0, [0, 0, 0], "equal pixels are black");
        // A relative error of 1/(1+0.1) saturates the default scale 0.5: the ramp's top.
        assert!(img.get_pixel(x, 1).0.iter().map(|&c| c as u32).sum::<u32>() > 300, "{:?}", img.get_pixel(x, 1));
    }
    // Outside a mask: dark grey.
    let png2 = d.join("err-masked.png");
    let out = run(&["compare", s(&t), s(&r), "--mask", "A", "--error-png", s(&png2)]);
    assert!(out.status.success());
    let img = image::open(&png2).unwrap().to_rgb8();
    assert_eq!(img.get_pixel(0, 1).0, [40, 40, 40]);
}

/// Bad input exits with 2 and names the offending file.
#[test]
fn bad_input_exits_2_naming_the_file() {
    let d = dir("bad");
    let (t, r) = pair(&d);
    let check = |args: &[&str], needle: &str| {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: message '{err}' does not name '{needle}'");
    };
    let missing = d.join("missing.exr");
    check(&["compare", s(&missing), s(&r)], s(&missing));
    check(&["compare", s(&t), s(&missing)], s(&missing));
    let garbage = d.join("garbage.exr");
    std::fs::write(&garbage, b"not an exr").unwrap();
    check(&["compare", s(&t), s(&garbage)], s(&garbage));
    check(&["compare", s(&t), s(&garbage)], "not an OpenEXR file");
    // A PNG preview given in place of its EXR is named as what it is.
    let png = d.join("preview.png");
    image::RgbImage::new(2, 2).save(&png).unwrap();
    check(&["compare", s(&png), s(&r)], "not an OpenEXR file");
    // A different size names both files.
    let small = d.join("small.exr");
    lightdepth::output::exr::write_map_exr(&small, 2, 2, &[Vec3::ONE; 4], &[0.0; 4]).unwrap();
    check(&["compare", s(&t), s(&small)], s(&small));
    // An unknown mask channel names the channel and lists the file's channels.
    check(&["compare", s(&t), s(&r), "--mask", "shadow.Y"], "shadow.Y");
    // A bad command line is bad input too.
    check(&["compare", s(&t)], "REFERENCE");
}
