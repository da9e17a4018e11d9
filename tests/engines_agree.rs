//! The shipped scenes render the same on this build's Embree (3 or 4, whichever it links) and on
//! the pure-Rust BVH, through the command line as a user runs it; and the build says which Embree
//! it runs. (Embree 3 against Embree 4 needs two builds: `make test-embree4` compares them.)
//!
//! The tolerance is the one of `backends_give_the_same_image` (tests/render_correctness.rs): more
//! than 99% of pixels within 1e-3 relative (largest channel), and a total relative difference
//! below 1e-3. Same seed, same sample streams: the engines differ only in the last bits of hit
//! points.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use lightdepth::accel::embree;

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-engines-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).stdin(Stdio::null()).output().expect("binary runs");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "lightdepth {args:?} failed: {err}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn comments(exr: &Path) -> String {
    let meta = exr::meta::MetaData::read_from_file(exr, false).unwrap();
    meta.headers[0].own_attributes.comments.as_ref().map(|t| t.to_string()).unwrap_or_default()
}

/// Render `scene` at `size` and `spp` on Embree and on the BVH and hold the two images to the
/// tolerance; the EXR headers name the engines.
fn agree(name: &str, scene: &Path, size: &str, spp: &str) {
    let d = tmpdir(name);
    let mut images = Vec::new();
    for accel in ["embree", "bvh"] {
        let out = d.join(format!("{accel}.exr"));
        run(&[
            "render",
            scene.to_str().unwrap(),
            "--accel",
            accel,
            "--size",
            size,
            "--spp",
            spp,
            "-q",
            "-o",
            out.to_str().unwrap(),
        ]);
        let notes = comments(&out);
        let want = match accel {
            "embree" => format!("embree {}.", embree::MAJOR),
            _ => "bvh".to_string(),
        };
        assert!(notes.contains(&want), "{name}: the {accel} frame's comments lack '{want}': {notes}");
        images.push(lightdepth::output::compare::Image::load(&out).unwrap());
    }
    let (e, b) = (&images[0], &images[1]);
    assert_eq!((e.width, e.height), (b.width, b.height));
    let (mut close, mut sum_diff, mut sum) = (0usize, 0.0f64, 0.0f64);
    for (p, q) in e.rgb.iter().zip(&b.rgb) {
        assert!(p.is_finite() && q.is_finite(), "{name}: non-finite pixel");
        let d = (*p - *q).abs().max_element();
        if d <= 1e-3 * p.max_element().max(1e-3) {
            close += 1;
        }
        sum_diff += d as f64;
        sum += p.max_element() as f64;
    }
    let frac = close as f64 / e.rgb.len() as f64;
    let rel = sum_diff / sum;
    eprintln!(
        "{name}: embree {} vs bvh: {:.2}% of pixels within 1e-3, total relative difference {rel:.2e}",
        embree::MAJOR,
        100.0 * frac
    );
    assert!(sum > 0.0, "{name}: a black frame proves nothing");
    assert!(frac > 0.99, "{name}: only {frac} of pixels agree");
    assert!(rel < 1e-3, "{name}: total relative difference {rel}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn default_scene_agrees_with_the_bvh() {
    agree("default", &Path::new(ROOT).join("scenes/default.toml"), "96x54", "8");
}

#[test]
fn example_scene_agrees_with_the_bvh() {
    agree("example", &Path::new(ROOT).join("scenes/example.toml"), "96x54", "8");
}

/// The validation room's map is not shipped: capture a small one where the scene's relative
/// path (`../../out/validation/room-map.exr`) finds it, beside a copy of the scene.
#[test]
fn validation_room_agrees_with_the_bvh() {
    let d = tmpdir("room-setup");
    let scene = d.join("scenes/validation/room.toml");
    std::fs::create_dir_all(scene.parent().unwrap()).unwrap();
    std::fs::copy(Path::new(ROOT).join("scenes/validation/room.toml"), &scene).unwrap();
    let map = d.join("out/validation/room-map.exr");
    std::fs::create_dir_all(map.parent().unwrap()).unwrap();
    run(&[
        "capture",
        scene.to_str().unwrap(),
        "--without-synthetic",
        "--at",
        "0.3,1.0,1.3",
        "--size",
        "128x64",
        "--spp",
        "16",
        "-q",
        "-o",
        map.to_str().unwrap(),
    ]);
    agree("validation-room", &scene, "96x72", "8");
    let _ = std::fs::remove_dir_all(&d);
}

/// The library this build runs with is of the major version it was compiled for, and
/// `--version` names it as the library reports it.
#[test]
fn the_build_names_the_embree_it_runs() {
    let runtime = embree::runtime_version().expect("an Embree device");
    assert_eq!(runtime.major(), embree::MAJOR, "compiled for Embree {}, runs {runtime}", embree::MAJOR);
    assert_eq!(embree::header_version().major(), embree::MAJOR);
    let text = run(&["--version"]);
    assert!(text.starts_with(&format!("lightdepth {}\n", env!("CARGO_PKG_VERSION"))), "{text}");
    let want = format!("Embree {runtime} (libembree{};", embree::MAJOR);
    assert!(text.contains(&want), "{text} lacks {want}");
    // Resume files: Embree 3 keeps the name earlier files have; Embree 4 says its major version.
    let label = embree::resume_label(Some(embree::EmbreeIsa::Avx2));
    match embree::MAJOR {
        3 => assert_eq!(label, "embree (avx2)"),
        m => assert_eq!(label, format!("embree {m} (avx2)")),
    }
}
