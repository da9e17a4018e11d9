//! Denoising (`render --denoise`, `stitch --denoise`) through Open Image Denoise.
//!
//! With the `denoise` feature (`make test` turns it on where OIDN is): a denoised low-sample
//! frame is closer to a high-sample render than the noisy one, pass by pass; plate + delta =
//! beauty still holds; nothing non-finite comes out, whatever goes in; region renders stitched
//! and denoised equal the whole frame denoised; the channels and notes are as documented;
//! the result is the same for any thread count; and a library whose CPU device cannot be made
//! gives exit 2 with the message. Without the feature: `--denoise` gives exit 2 before
//! rendering, with the message that says how to get OIDN, and writes nothing.

#[cfg(feature = "denoise")]
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run_env(args: &[&str], env: &[(&str, &str)]) -> (i32, String) {
    let mut c = Command::new(BIN);
    c.args(args).stdin(Stdio::null());
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().expect("binary runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn run(args: &[&str]) -> (i32, String) {
    run_env(args, &[])
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-denoise-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// Render the default scene at 96×54 into `out` with `spp` samples and the `extra` options.
fn render(out: &Path, spp: u32, extra: &[&str]) -> (i32, String) {
    let scene = format!("{ROOT}/scenes/default.toml");
    let spp = spp.to_string();
    let out = s(out);
    let mut args = vec!["render", scene.as_str(), "--size", "96x54", "--spp", spp.as_str(), "-q", "-o", out.as_str()];
    args.extend_from_slice(extra);
    run(&args)
}

#[cfg(feature = "denoise")]
fn channels(p: &Path) -> BTreeMap<String, Vec<f32>> {
    lightdepth::output::stitch::read_part(p).unwrap().channels
}

/// `--denoise` without the library: exit 2 before rendering, the message that says how to get
/// it, and nothing written.
#[cfg(not(feature = "denoise"))]
#[test]
fn without_the_library_denoise_is_refused_with_how_to_get_it() {
    let d = dir("missing");
    let out = d.join("frame.exr");
    let (code, err) = render(&out, 1, &["--denoise"]);
    assert_eq!(code, 2, "{err}");
    for needle in ["without Open Image Denoise", "make oidn", "openimagedenoise", "Fedora `oidn`", "open-image-denoise"]
    {
        assert!(err.contains(needle), "'{needle}' not in: {err}");
    }
    assert!(!out.exists() && !d.join("frame.png").exists(), "something was written");
    // The scene's `denoise = true` too, and stitch --denoise.
    let scene = d.join("s.toml");
    let text = std::fs::read_to_string(format!("{ROOT}/scenes/default.toml")).unwrap();
    let text = text.replace("[render]", "[render]\ndenoise = true");
    let text = text.replace("\"maps/", &format!("\"{ROOT}/scenes/maps/"));
    std::fs::write(&scene, text).unwrap();
    let (code, err) = run(&["render", &s(&scene), "--spp", "1", "-q", "-o", &s(&out)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("make oidn"), "{err}");
    let (code, err) = run(&["stitch", &s(&out), "--denoise", "-o", &s(&d.join("j.exr"))]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("make oidn"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(feature = "denoise")]
mod with_oidn {
    use super::*;
    use lightdepth::image::denoise::Denoiser;
    use lightdepth::output::denoise::{Channels, denoise};

    /// relMSE (Σ(a−b)²/(b²+10⁻²), the `compare` command's) of channels `names` over all pixels.
    fn rel_mse(test: &Channels, reference: &Channels, names: &[String]) -> f64 {
        let mut sum = 0.0;
        let mut n = 0usize;
        for k in names {
            for (a, b) in test[k].iter().zip(&reference[k]) {
                let (a, b) = (*a as f64, *b as f64);
                sum += (a - b).powi(2) / (b * b + 1e-2);
                n += 1;
            }
        }
        sum / n as f64
    }

    fn rgb(layer: &str) -> Vec<String> {
        ["R", "G", "B"].iter().map(|c| if layer.is_empty() { c.to_string() } else { format!("{layer}.{c}") }).collect()
    }

    /// At 4 spp the denoised beauty, shadow ratio and each light pass with noise in it (relMSE
    /// above 1e-3) are closer to a 1024-spp render than the noisy ones, the others no more than
    /// a little farther; the noisy beauty kept in the file is the plain render's.
    #[test]
    fn a_denoised_frame_is_closer_to_the_reference_pass_by_pass() {
        let d = dir("closer");
        let (noisy, clean, truth) = (d.join("noisy.exr"), d.join("clean.exr"), d.join("truth.exr"));
        for (p, spp, extra) in [
            (&noisy, 4, &["--light-passes"][..]),
            (&clean, 4, &["--light-passes", "--denoise"]),
            (&truth, 1024, &["--light-passes"]),
        ] {
            let (code, err) = render(p, spp, extra);
            assert_eq!(code, 0, "{err}");
        }
        let (noisy, clean, truth) = (channels(&noisy), channels(&clean), channels(&truth));
        // The file keeps the noisy beauty, bit for bit the undenoised render's.
        for (c, k) in rgb("noisy").iter().zip(rgb("")) {
            assert!(clean[c] == noisy[&k], "{c} is not the noisy render's {k}");
        }
        let mut passes: Vec<(String, Vec<String>)> =
            vec![("beauty".into(), rgb("")), ("shadow".into(), vec!["shadow.Y".into()])];
        for name in lightdepth::image::light_passes::NAMES {
            // Only passes with light enough in them to be noisy (the environment pass is the
            // plate, which has no noise to remove).
            let energy: f64 = rgb(name).iter().flat_map(|k| &truth[k]).map(|&v| v as f64).sum();
            if energy > 10.0 && name != "environment" {
                passes.push((name.to_string(), rgb(name)));
            }
        }
        assert!(passes.len() >= 5, "{passes:?}");
        let mut gained = 0;
        for (pass, names) in &passes {
            let (before, after) = (rel_mse(&noisy, &truth, names), rel_mse(&clean, &truth, names));
            eprintln!("{pass}: relMSE {before:.5} noisy, {after:.5} denoised");
            if before > 1e-3 {
                // A pass with noise to remove: denoised, it is closer to the reference.
                assert!(after < 0.8 * before, "{pass}: denoised relMSE {after} against the noisy {before}");
                gained += 1;
            } else {
                // Nearly converged already (the refraction through the glass ball, whose detail the
                // guides do not show: 4.2e-4 noisy, 4.5e-4 denoised): no more than a little worse.
                assert!(after < 1.25 * before, "{pass}: denoised relMSE {after} against the noisy {before}");
            }
        }
        assert!(gained >= 5, "only {gained} passes had noise to remove");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// plate + delta = beauty holds in the denoised file as in the noisy one, the noisy beauty is
    /// beside the denoised one, and the notes say how it was denoised.
    #[test]
    fn channels_notes_and_plate_plus_delta() {
        let d = dir("channels");
        let out = d.join("f.exr");
        let (code, err) = render(&out, 4, &["--denoise", "--threads", "2"]);
        assert_eq!(code, 0, "{err}");
        let part = lightdepth::output::stitch::read_part(&out).unwrap();
        let ch = &part.channels;
        for k in [
            "R", "G", "B", "A", "Z", "noisy.R", "noisy.G", "noisy.B", "delta.R", "plate.R", "shadow.Y", "N.X",
            "albedo.R",
        ] {
            assert!(ch.contains_key(k), "no {k} in {:?}", ch.keys().collect::<Vec<_>>());
        }
        let mut worst = 0f32;
        for c in ["R", "G", "B"] {
            for ((b, p), dl) in ch[c].iter().zip(&ch[&format!("plate.{c}")]).zip(&ch[&format!("delta.{c}")]) {
                worst = worst.max((p + dl - b).abs() / b.abs().max(1.0));
            }
        }
        assert!(worst < 1e-6, "plate + delta is {worst} (relative) off the denoised beauty");
        assert!(ch["R"] != ch["noisy.R"], "the beauty was not denoised");
        let notes = part.comments.unwrap_or_default();
        assert!(
            notes.contains("denoised with Open Image Denoise 2.") && notes.contains("prefiltered albedo and normal"),
            "{notes}"
        );
        // The PNG shows the denoised beauty: the same preview as stitch writes from the channels.
        assert!(d.join("f.png").exists());
        // --passes beauty: R G B A and the noisy beauty only; the same denoised beauty.
        let beauty = d.join("b.exr");
        let (code, err) = render(&beauty, 4, &["--denoise", "--passes", "beauty"]);
        assert_eq!(code, 0, "{err}");
        let b = channels(&beauty);
        assert_eq!(b.keys().cloned().collect::<Vec<_>>(), ["A", "B", "G", "R", "noisy.B", "noisy.G", "noisy.R"]);
        assert!(b["R"] == ch["R"] && b["noisy.G"] == ch["noisy.G"]);
        let _ = std::fs::remove_dir_all(&d);
    }

    /// Regions stitched and then denoised are the whole frame denoised, bit for bit; a region
    /// render cannot be denoised alone (exit 2, pointing at stitch --denoise); a denoised frame is
    /// not denoised twice; one and two threads give the same file.
    #[test]
    fn stitch_denoise_is_the_whole_frame_denoised() {
        let d = dir("stitch");
        let (full, a, b) = (d.join("full.exr"), d.join("a.exr"), d.join("b.exr"));
        assert_eq!(render(&full, 8, &["--denoise", "--threads", "1"]).0, 0);
        assert_eq!(render(&a, 8, &["--region", "0,0,96,30"]).0, 0);
        assert_eq!(render(&b, 8, &["--region", "0,28,96,54"]).0, 0);
        let joined = d.join("joined.exr");
        let (code, err) = run(&["stitch", &s(&a), &s(&b), "--denoise", "--threads", "2", "-o", &s(&joined)]);
        assert_eq!(code, 0, "{err}");
        let (j, f) = (
            lightdepth::output::stitch::read_part(&joined).unwrap(),
            lightdepth::output::stitch::read_part(&full).unwrap(),
        );
        assert_eq!(j.channels.keys().collect::<Vec<_>>(), f.channels.keys().collect::<Vec<_>>());
        for (k, v) in &f.channels {
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(
                bits(v) == bits(&j.channels[k]),
                "{k}: the stitched frame denoised differs from the frame denoised"
            );
        }
        let notes = j.comments.unwrap_or_default();
        assert!(notes.contains("stitched from 2 regions; denoised with Open Image Denoise"), "{notes}");
        // The same render on two threads: the same file, byte for byte.
        let two = d.join("two.exr");
        assert_eq!(render(&two, 8, &["--denoise", "--threads", "2"]).0, 0);
        assert!(
            std::fs::read(&two).unwrap() == std::fs::read(&full).unwrap(),
            "the denoised file depends on the thread count"
        );
        // A region alone is refused, before rendering.
        let region = d.join("region.exr");
        let (code, err) = render(&region, 8, &["--region", "0,0,96,30", "--denoise"]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("stitch --denoise") && !region.exists(), "{err}");
        // Denoising a denoised frame again is refused.
        let (code, err) = run(&["stitch", &s(&full), "--denoise", "-o", &s(&d.join("again.exr"))]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("denoised already"), "{err}");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// Huge HDR values, NaN and infinities, zero albedo and zero normals go in; only finite
    /// values at least 0 come out, and delta is still beauty − plate.
    #[test]
    fn nothing_non_finite_comes_out() {
        let (w, h) = (37, 23);
        let n = w * h;
        let mut ch = Channels::new();
        let value = |i: usize, c: usize| match (i * 7 + c) % 11 {
            0 => 1e6,
            1 => f32::NAN,
            2 => f32::INFINITY,
            3 => -5.0,
            4 => 3e38,
            k => k as f32 * 0.1,
        };
        for (c, k) in ["R", "G", "B"].iter().enumerate() {
            ch.insert(k.to_string(), (0..n).map(|i| value(i, c)).collect());
            ch.insert(format!("albedo.{k}"), vec![0.0; n]);
            ch.insert(format!("plate.{k}"), (0..n).map(|i| (i % 5) as f32).collect());
            ch.insert(format!("delta.{k}"), vec![0.0; n]);
            ch.insert(format!("support.{k}"), (0..n).map(|i| value(i + 3, c)).collect());
        }
        for k in ["N.X", "N.Y", "N.Z"] {
            ch.insert(k.into(), vec![0.0; n]);
        }
        ch.insert("shadow.Y".into(), (0..n).map(|i| value(i, 1)).collect());
        let d = Denoiser::new(2).unwrap();
        denoise(&mut ch, w, h, &d).unwrap();
        for (k, v) in &ch {
            if k.starts_with("noisy.") {
                continue;
            }
            assert!(v.iter().all(|x| x.is_finite()), "{k} has non-finite values");
            if !k.starts_with("delta.") && !k.starts_with("N.") {
                assert!(v.iter().all(|&x| x >= 0.0), "{k} has negative values");
            }
        }
        for c in ["R", "G", "B"] {
            let (delta, plate) = (&ch[&format!("delta.{c}")], &ch[&format!("plate.{c}")]);
            for ((d, b), p) in delta.iter().zip(&ch[c]).zip(plate) {
                assert_eq!(*d, b - p);
            }
        }
        // A frame without a beauty, or with a channel of the wrong size, is bad input.
        let mut bad = Channels::new();
        bad.insert("Y".into(), vec![0.0; n]);
        assert!(denoise(&mut bad, w, h, &d).unwrap_err().to_string().contains("no beauty"));
        ch.insert("x.Y".into(), vec![0.0; 3]);
        ch.remove("noisy.R");
        assert!(denoise(&mut ch, w, h, &d).unwrap_err().to_string().contains("holds 3 values"));
    }

    /// A library that cannot make a CPU device (here: its CPU module left out, with
    /// LD_LIBRARY_PATH pointing at the copy) gives exit 2 before rendering, with the reason.
    /// Needs the library files of OIDN_DIR (`make oidn`); with a system OIDN it is skipped.
    #[test]
    fn a_library_without_its_cpu_device_is_refused_before_rendering() {
        let Some(oidn) = option_env!("OIDN_DIR").filter(|d| !d.is_empty()) else {
            eprintln!("skipped: OIDN_DIR was not set at build time");
            return;
        };
        let d = dir("nodevice");
        let lib = d.join("lib");
        std::fs::create_dir_all(&lib).unwrap();
        for f in ["libOpenImageDenoise.so.2", "libOpenImageDenoise_core.so.2.5.1"] {
            std::fs::copy(Path::new(oidn).join("lib").join(f), lib.join(f)).unwrap();
        }
        let out = d.join("frame.exr");
        let scene = format!("{ROOT}/scenes/default.toml");
        let args = ["render", scene.as_str(), "--size", "16x9", "--spp", "1", "--denoise", "-q", "-o", &s(&out)];
        let (code, err) = run_env(&args, &[("LD_LIBRARY_PATH", &s(&lib))]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("cannot make a CPU device") && err.contains("make oidn"), "{err}");
        assert!(!out.exists());
        let _ = std::fs::remove_dir_all(&d);
    }
}
