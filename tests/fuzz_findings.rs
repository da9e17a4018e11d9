//! Inputs a mutation fuzzer found lightdepth mishandling, replayed through the binary
//! (`tests/fixtures/fuzz/`: a small scene in `base/`, and per case the files that differ).
//! Each test states what the right outcome is: the exit status, a message in plain words that
//! names the file and what was expected, and no output where the input was bad.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/fuzz");

/// A fresh folder with the base scene and the files of `case` over it.
fn case(case: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ld-fuzz-{case}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for from in [Path::new(FIXTURES).join("base"), Path::new(FIXTURES).join(case)] {
        if let Ok(entries) = std::fs::read_dir(&from) {
            for e in entries {
                let e = e.unwrap();
                std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
            }
        }
    }
    dir
}

/// Run lightdepth in `dir`: exit status and stderr.
fn run(dir: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lightdepth")).args(args).current_dir(dir).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn render(dir: &Path, extra: &[&str]) -> (i32, String) {
    let mut args = vec!["render", "scene.toml", "-o", "out/out.exr", "--size", "32x18", "--spp", "1", "-q"];
    args.extend_from_slice(extra);
    run(dir, &args)
}

/// No Rust debug formatting in a message meant for a user.
fn plain_words(e: &str) {
    for debug in ["Some(", "None)", "Version {", "\\u{", "\\0"] {
        assert!(!e.contains(debug), "debug formatting ({debug}) in: {e}");
    }
}

#[test]
fn a_corrupt_dwaa_map_is_named_in_plain_words() {
    let d = case("exr-001");
    let (code, e) = render(&d, &[]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("map.exr") && e.contains("DWAA"), "{e}");
    plain_words(&e);
    assert!(!d.join("out/out.exr").exists());
}

/// A 7 KB DWAA map whose header claims 16 million lines: refused from the header (its blocks
/// cannot fit in the file) before the reader reserves 4.26 GB, so under an address-space limit
/// (a container's, a farm's) it is exit 2 with the reason, not an abort.
#[test]
fn a_map_header_larger_than_its_file_is_refused_before_allocating() {
    let d = case("exr-003");
    std::fs::create_dir_all(d.join("out")).unwrap();
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 6000000 && exec \"$0\" render scene.toml -o out/out.exr --size 32x18 --spp 1 -q")
        .arg(env!("CARGO_BIN_EXE_lightdepth"))
        .current_dir(&d)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("map.exr") && e.contains("64x16646176") && e.contains("offset table"), "{e}");
    plain_words(&e);
    assert!(!d.join("out/out.exr").exists());
}

#[test]
fn ply_headers_say_what_is_wrong_and_where() {
    let d = case("mesh-001");
    let (code, e) = render(&d, &["--lighting", "full"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("tet.ply:13") && e.contains("a second format line") && e.contains("on line 2"), "{e}");
    plain_words(&e);
    let d = case("mesh-002");
    let (code, e) = render(&d, &["--lighting", "full"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("tet.ply:1") && e.contains("does not start with the line 'ply'"), "{e}");
    plain_words(&e);
}

#[test]
fn strings_with_invisible_characters_are_named_by_their_code_points() {
    for (c, field) in [("toml-001", "expected an array of length 3"), ("toml-003", "expected f32")] {
        let d = case(c);
        let (code, e) = render(&d, &[]);
        assert_eq!(code, 2, "{c}: {e}");
        assert!(e.contains("scene.toml:") && e.contains("U+202E, U+0000") && e.contains(field), "{c}: {e}");
        assert!(!e.contains('\u{202e}'), "{c}: the raw character reached the terminal: {e}");
        plain_words(&e);
    }
}

#[test]
fn compare_names_the_region_option_and_the_file() {
    let d = case("cmpstitch-001");
    let (code, e) = run(&d, &["compare", "a.exr", "b.exr", "--region", "0,0,100000,100000"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("--region 0,0,100000,100000") && e.contains("b.exr") && e.contains("32x18"), "{e}");
}

#[test]
fn one_half_of_a_frame_does_not_stitch_into_the_frame() {
    let d = case("stitch-single-part");
    let (code, e) = run(&d, &["stitch", "p1.exr", "-o", "frame.exr"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("cover only 16x18 pixels at (0, 0) of the 32x18 frame"), "{e}");
    assert!(!d.join("frame.exr").exists() && !d.join("frame.png").exists());
}

#[test]
fn compare_fails_when_its_metrics_cannot_be_written() {
    let d = case("compare-stdout-full");
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_lightdepth"))
        .args(["compare", "full.exr", "seed2.exr"])
        .current_dir(&d)
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{e}");
    assert!(e.contains("cannot write the metrics to standard output"), "{e}");
}

#[test]
fn a_fifo_a_device_or_a_link_loop_is_not_called_missing() {
    let d = case("notfound");
    let scene = std::fs::read_to_string(d.join("scene.toml")).unwrap();
    assert!(std::process::Command::new("mkfifo").arg(d.join("fifo.obj")).status().unwrap().success());
    std::os::unix::fs::symlink("lb.obj", d.join("la.obj")).unwrap();
    std::os::unix::fs::symlink("la.obj", d.join("lb.obj")).unwrap();
    for (file, what) in [
        ("fifo.obj", "is a FIFO (named pipe), not a file"),
        ("/dev/zero", "is a character device, not a file"),
        ("la.obj", "is a loop of symbolic links"),
    ] {
        std::fs::write(d.join("s2.toml"), scene.replace("file = \"cube.obj\"", &format!("file = \"{file}\""))).unwrap();
        let (code, e) = run(&d, &["render", "s2.toml", "-o", "out/out.exr", "--size", "32x18", "--spp", "1", "-q"]);
        assert_eq!(code, 2, "{file}: {e}");
        assert!(e.contains(&format!("mesh file '{file}' {what}")), "{file}: {e}");
    }
}

/// One OBJ face of 100,000 references to the 8 corners of a cube is 99,998 triangles of which
/// at most 8·7·6 differ: the engines keep one of each, so the BVH builder does not merge tens
/// of thousands of equal boxes (it took over 20 s), and the render finishes.
#[test]
fn a_polygon_fanned_over_its_few_corners_builds_once_per_distinct_triangle() {
    use lightdepth::accel::{BvhEngine, EmbreeEngine};
    use lightdepth::scene::{Lighting, Scene};
    let d = case("mesh-003");
    let scene = Scene::load(&d.join("scene.toml")).unwrap();
    let inputs = scene.engine_inputs(Lighting::Full);
    let bvh = BvhEngine::new(&inputs).unwrap().build_stats();
    let embree = EmbreeEngine::new(&inputs).unwrap().build_stats();
    assert!(bvh.duplicates_skipped > 70_000 && bvh.triangles <= 8 * 7 * 6, "{bvh:?}");
    assert_eq!((bvh.triangles, bvh.duplicates_skipped), (embree.triangles, embree.duplicates_skipped));
    let (code, e) = render(&d, &["--accel", "bvh"]);
    assert_eq!(code, 0, "{e}");
}

#[test]
fn absurd_sample_counts_are_refused_before_anything_is_reserved() {
    let d = case("spp");
    let (code, e) = run(&d, &["render", "scene.toml", "-o", "out/out.exr", "--spp", "4294967295", "-q"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("--spp") && e.contains("16777216"), "{e}");
    let scene = std::fs::read_to_string(d.join("scene.toml")).unwrap().replace("spp = 1\n", "spp = 4294967295\n");
    std::fs::write(d.join("big.toml"), scene).unwrap();
    let (code, e) = run(&d, &["render", "big.toml", "-o", "out/out.exr", "-q"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("big.toml:") && e.contains("spp = 4294967295: expected at most 16777216"), "{e}");
}

/// An ASCII PLY line that does not parse is quoted in part: a 1 MB line gives a short message.
#[test]
fn a_huge_bad_ply_line_is_quoted_in_part() {
    let d = case("long-line");
    let bad = "x".repeat(1 << 20);
    let ply = format!(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
         element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n{bad}\n0 1 0\n3 0 1 2\n"
    );
    std::fs::write(d.join("tet.ply"), ply).unwrap();
    let (code, e) = render(&d, &["--lighting", "full"]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("tet.ply:11") && e.contains("is not a number"), "{e}");
    assert!(e.len() < 1000, "a {} byte message", e.len());
}
