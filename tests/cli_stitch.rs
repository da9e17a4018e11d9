//! `lightdepth stitch`: region renders of one frame join into the frame a single render gives,
//! every channel bit for bit (ID mattes and their metadata too); parts that do not belong
//! together are refused with the reason and exit 2, and nothing is written then.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(BIN).args(args).stdin(Stdio::null()).output().expect("binary runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn render(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let scene = format!("{ROOT}/scenes/example.toml");
    let mut args = vec![
        "render",
        scene.as_str(),
        "--size",
        "64x36",
        "--spp",
        "4",
        "--cryptomatte",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (code, err) = run(&args);
    assert_eq!(code, 0, "{err}");
    out
}

#[test]
fn regions_stitch_into_the_single_render_and_strangers_are_refused() {
    let d = std::env::temp_dir().join(format!("ld-stitch-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let full = render(&d, "full.exr", &[]);
    // Three regions that overlap by a row and a column.
    let a = render(&d, "a.exr", &["--region", "0,0,64,20"]);
    let b = render(&d, "b.exr", &["--region", "0,19,40,36"]);
    let c = render(&d, "c.exr", &["--region", "39,19,64,36"]);
    let out = d.join("joined.exr");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (code, err) = run(&["stitch", &s(&a), &s(&b), &s(&c), "-o", &s(&out)]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("stitched 3 regions into 64x36 pixels"), "{err}");
    assert!(d.join("joined.png").exists());
    let (joined, single) =
        (lightdepth::output::stitch::read_part(&out).unwrap(), lightdepth::output::stitch::read_part(&full).unwrap());
    assert_eq!((joined.frame, joined.origin, joined.size), (single.frame, single.origin, single.size));
    assert_eq!(joined.channels.keys().collect::<Vec<_>>(), single.channels.keys().collect::<Vec<_>>());
    assert!(joined.channels.keys().any(|k| k.starts_with("lightdepth.CryptoObject")));
    for (name, v) in &single.channels {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(bits(v) == bits(&joined.channels[name]), "channel {name} differs from the single render's");
    }
    assert_eq!(joined.text, single.text, "the ID mattes' metadata");
    assert!(joined.comments.as_deref().unwrap_or("").contains("stitched from 3 regions"));

    // Refused: a gap, a part of another seed, a part of another frame size, not an EXR.
    let refused = |parts: &[&Path], expect: &str| {
        let dest = d.join("refused.exr");
        let mut args = vec!["stitch".to_string()];
        args.extend(parts.iter().map(|p| s(p)));
        args.extend(["-o".to_string(), s(&dest)]);
        let (code, err) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(code, 2, "{expect}: {err}");
        assert!(err.contains(expect), "'{expect}' not in: {err}");
        assert!(!dest.exists(), "{expect}: something was written");
    };
    refused(&[&a, &b], "leave 384 pixels of the 64x36 rectangle they span uncovered, the first at (40, 20)");
    let other_seed = render(&d, "seed.exr", &["--region", "39,19,64,36", "--seed", "9"]);
    refused(&[&a, &b, &other_seed], "differ there");
    let small = d.join("small.exr");
    let scene = format!("{ROOT}/scenes/example.toml");
    assert_eq!(run(&["render", &scene, "--size", "32x18", "--spp", "1", "--cryptomatte", "-q", "-o", &s(&small)]).0, 0);
    refused(&[&a, &small], "of a 32x18 frame");
    let plain = render(&d, "plain.exr", &["--region", "39,19,64,36"]);
    let _ = std::fs::remove_file(&plain);
    assert_eq!(
        run(&["render", &scene, "--size", "64x36", "--spp", "4", "-q", "--region", "39,19,64,36", "-o", &s(&plain)]).0,
        0
    );
    refused(&[&a, &b, &plain], "has the channels");
    let text = d.join("notes.exr");
    std::fs::write(&text, "not an image").unwrap();
    refused(&[&a, &text], "not an OpenEXR file");
    // With gaps allowed, the uncovered pixels are 0 and said.
    let gappy = d.join("gappy.exr");
    let (code, err) = run(&["stitch", &s(&a), &s(&b), "--allow-gaps", "-o", &s(&gappy)]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("384 pixels uncovered (written as 0)"), "{err}");
    let g = lightdepth::output::stitch::read_part(&gappy).unwrap();
    assert_eq!(g.channels["R"][20 * 64 + 40], 0.0);
    // One region alone is not the frame: refused, and nothing written, unless gaps are allowed,
    // when it is written as the rectangle it covers.
    let alone = d.join("alone.exr");
    let (code, err) = run(&["stitch", &s(&a), "-o", &s(&alone)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cover only 64x20 pixels at (0, 0) of the 64x36 frame") && err.contains("--allow-gaps"),
        "{err}"
    );
    assert!(!alone.exists() && !alone.with_extension("png").exists());
    let (code, err) = run(&["stitch", &s(&a), "--allow-gaps", "-o", &s(&alone)]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(lightdepth::output::stitch::read_part(&alone).unwrap().size, (64, 20));
    let _ = std::fs::remove_dir_all(&d);
}
