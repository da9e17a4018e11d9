//! The command line as a user meets it: exit codes, messages that name the file and the field,
//! outputs written atomically, an interrupted render that keeps what it has, and capture.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-cli-{}-{name}", std::process::id()));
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

fn example() -> String {
    format!("{ROOT}/scenes/example.toml")
}

fn no_temporaries(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left behind: {left:?}");
}

#[test]
fn render_writes_exr_and_png() {
    let d = tmpdir("render");
    let out = d.join("frame.exr");
    let (code, _, err) =
        run(&["render", &example(), "-o", out.to_str().unwrap(), "--size", "32x18", "--spp", "2", "-q"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.exists() && d.join("frame.png").exists());
    no_temporaries(&d);
    let img = lightdepth::output::compare::Image::load(&out).unwrap();
    assert_eq!((img.width, img.height), (32, 18));
    for c in lightdepth::output::exr::EXR_CHANNELS {
        assert!(img.channel(c).is_some(), "missing channel {c}");
    }
    assert!(img.rgb.iter().all(|c| c.is_finite()));
    // The header says how the frame was made.
    let meta = exr::meta::MetaData::read_from_file(&out, false).unwrap();
    let attrs = &meta.headers[0].own_attributes;
    let comments = attrs.comments.as_ref().map(|t| t.to_string()).unwrap_or_default();
    for part in ["example.toml", "camera ", "light-depth lighting", "2..2 of 2 samples per pixel", "seed ", "embree"] {
        assert!(comments.contains(part), "comments lack '{part}': {comments}");
    }
    assert!(attrs.software_name.as_ref().is_some_and(|t| t.to_string().starts_with("lightdepth ")));
    // Nothing in the file varies from run to run: a second render of the same frame is the same
    // file, byte for byte.
    let again = d.join("again.exr");
    let (code, _, err) =
        run(&["render", &example(), "-o", again.to_str().unwrap(), "--size", "32x18", "--spp", "2", "-q"]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&again).unwrap(), "two renders of one frame differ");
    // Beauty only: the same RGBA, bit for bit, and no other channel.
    let beauty = d.join("beauty.exr");
    let (code, _, err) = run(&[
        "render",
        &example(),
        "-o",
        beauty.to_str().unwrap(),
        "--size",
        "32x18",
        "--spp",
        "2",
        "-q",
        "--passes",
        "beauty",
    ]);
    assert_eq!(code, 0, "{err}");
    let b = lightdepth::output::compare::Image::load(&beauty).unwrap();
    assert_eq!(b.rgb, img.rgb);
    assert_eq!(b.channel("A"), img.channel("A"));
    for c in &lightdepth::output::exr::EXR_CHANNELS[4..] {
        assert!(b.channel(c).is_none(), "beauty-only EXR has channel {c}");
    }
    // Adaptive sampling adds the per-pixel sample count and says so in the summary.
    let adaptive = d.join("adaptive.exr");
    let (code, _, err) = run(&[
        "render",
        &example(),
        "-o",
        adaptive.to_str().unwrap(),
        "--size",
        "32x18",
        "--spp",
        "32",
        "--noise-threshold",
        "0.05",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("(adaptive: mean"), "{err}");
    let a = lightdepth::output::compare::Image::load(&adaptive).unwrap();
    let spp = a.channel("spp.Y").expect("spp.Y channel");
    assert!(spp.iter().all(|&n| (16.0..=32.0).contains(&n)) && spp.iter().any(|&n| n < 32.0), "{spp:?}");
    assert!(img.channel("spp.Y").is_none(), "a fixed render has no spp channel");
    let (code, _, err) = run(&["render", &example(), "--noise-threshold", "-0.1", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--noise-threshold -0.1"), "{err}");
    let (code, _, err) = run(&["render", &example(), "--passes", "aovs", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("all, beauty"), "{err}");
}

#[test]
fn missing_scene_names_the_path_and_exits_2() {
    let (code, _, err) = run(&["render", "no/such/scene.toml", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no/such/scene.toml"), "{err}");
}

#[test]
fn syntax_error_gives_line_and_column_and_exits_2() {
    let d = tmpdir("syntax");
    let f = d.join("bad.toml");
    std::fs::write(&f, "[render]\nwidth = 64\nheight = \"tall\"\n").unwrap();
    let (code, _, err) = run(&["render", f.to_str().unwrap(), "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.toml:3:"), "{err}");
}

#[test]
fn missing_map_is_named_once_as_written_and_resolved() {
    let d = tmpdir("nomap");
    let f = d.join("s.toml");
    std::fs::write(&f, "[map]\nradiance = \"gone.exr\"\n[[camera]]\ntype = \"equirect\"\nposition = [0, 0, 1]\n")
        .unwrap();
    let (code, _, err) = run(&["render", f.to_str().unwrap(), "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("gone.exr") && err.contains(d.join("gone.exr").to_str().unwrap()), "{err}");
    assert_eq!(err.matches("not found").count(), 1, "the cause is printed once: {err}");
}

#[test]
fn bad_region_and_bad_accel_exit_2() {
    let (code, _, err) = run(&["render", &example(), "--region", "10,10,5,5", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("region"), "{err}");
    let (code, _, err) = run(&["render", &example(), "--size", "32x18", "--region", "0,0,64,64", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("outside"), "{err}");
    let (code, _, err) = run(&["render", &example(), "--accel", "optix", "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("embree or bvh"), "{err}");
}

/// Each command's help names the values its options take and the exit statuses, which scripts
/// depend on; every lighting mode and engine the help names is accepted.
#[test]
fn help_names_the_choices_and_the_exit_statuses() {
    for cmd in ["render", "capture", "compare"] {
        let (code, out, err) = run(&[cmd, "--help"]);
        assert_eq!(code, 0, "{err}");
        for status in ["0 success", "1 comparison", "2 bad input", "3 render or output failure", "130 interrupted"] {
            assert!(out.contains(status), "{cmd} --help lacks '{status}':\n{out}");
        }
    }
    let (_, out, _) = run(&["render", "--help"]);
    for want in [
        "<SCENE>  The scene file",
        "--accel <embree|bvh>",
        "--passes <all|beauty>",
        "light-depth (",
        "directional (",
        "full (",
    ] {
        assert!(out.contains(want), "render --help lacks '{want}':\n{out}");
    }
    for (opt, value) in [
        ("--accel", "embree"),
        ("--accel", "bvh"),
        ("--lighting", "light-depth"),
        ("--lighting", "directional"),
        ("--lighting", "full"),
        ("--passes", "all"),
        ("--passes", "beauty"),
    ] {
        // A bad size stops the run after the options parsed: exit 2 naming the size, not the option.
        let (code, _, err) = run(&["render", &example(), opt, value, "--size", "0x0", "-q"]);
        assert_eq!(code, 2, "{opt} {value}: {err}");
        assert!(!err.contains(opt), "{opt} {value} refused: {err}");
    }
}

/// Numbers and output names the command line cannot use are refused up front (exit 2, the
/// option and what it takes named), before anything is rendered or written: a zero sample
/// count (a black frame otherwise), time limits a `Duration` cannot hold (a panic otherwise),
/// a thread count by the hundred thousand (a hang spawning them), a NaN exposure, and an
/// output not named .exr (for `x.png` the preview would overwrite the EXR).
#[test]
fn unusable_numbers_and_output_names_exit_2_and_write_nothing() {
    let d = tmpdir("bad-args");
    let out = d.join("frame.exr");
    let o = out.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["--spp", "0"], "--spp"),
        (&["--time-limit", "inf"], "seconds > 0"),
        (&["--time-limit", "-1"], "seconds > 0"),
        (&["--time-limit", "nan"], "seconds > 0"),
        (&["--threads", "100000"], "to 1024 worker threads"),
        (&["--exposure", "nan"], "from -64 to 64"),
        (&["--exposure", "1e9"], "from -64 to 64"),
        (&["--checkpoint", "0"], "seconds > 0"),
        (&["--checkpoint", "-5"], "seconds > 0"),
        (&["--checkpoint", "soon"], "seconds > 0"),
    ];
    let ex = example();
    for (extra, expect) in cases {
        let mut args = vec!["render", ex.as_str(), "-o", o, "--size", "16x9", "-q"];
        args.extend_from_slice(extra);
        let (code, _, err) = run(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(err.contains(expect), "{extra:?}: {err}");
    }
    for name in ["frame.png", "frame", "frame.exr.tmp"] {
        let p = d.join(name);
        let (code, _, err) =
            run(&["render", &example(), "-o", p.to_str().unwrap(), "--size", "16x9", "--spp", "1", "-q"]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains("ending in .exr"), "{name}: {err}");
    }
    let map = d.join("map.png");
    let (code, _, err) = run(&[
        "capture",
        &format!("{ROOT}/scenes/default.toml"),
        "--at",
        "0.4,0.2,1.5",
        "--size",
        "8x4",
        "--spp",
        "1",
        "-o",
        map.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("ending in .exr"), "{err}");
    let entries: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
    assert!(entries.is_empty(), "nothing may be written: {entries:?}");
    // A time limit too long for a Duration is no limit, not a panic; 0 is no limit too.
    for t in ["1e30", "0"] {
        let (code, _, err) =
            run(&["render", &example(), "-o", o, "--size", "16x9", "--spp", "1", "-q", "--time-limit", t]);
        assert_eq!(code, 0, "--time-limit {t}: {err}");
    }
}

/// A frame too large for the memory there is is refused before anything is loaded or
/// rendered, not left to the allocator or the OOM killer; a region of it renders. A scene
/// file's sides are bounded as --size's are.
#[test]
fn a_frame_larger_than_memory_is_refused_up_front() {
    let d = tmpdir("huge");
    let out = d.join("huge.exr");
    let o = out.to_str().unwrap();
    // 65536² pixels need about 1.1 TiB: refused wherever less memory is available (and run
    // only there, since elsewhere it would render for real).
    let available_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix("MemAvailable:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map(|kb| kb >> 20);
    if available_gib.is_some_and(|g| g < 1000) {
        let (code, _, err) = run(&["render", &example(), "-o", o, "--size", "65536x65536", "-q"]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("65536x65536 frame needs about") && err.contains("--region"), "{err}");
        assert!(!out.exists());
    }
    let (code, _, err) =
        run(&["render", &example(), "-o", o, "--size", "65536x65536", "--region", "0,0,8,8", "--spp", "1", "-q"]);
    assert_eq!(code, 0, "a small region of a huge frame renders: {err}");
    let scene = d.join("wide.toml");
    std::fs::write(
        &scene,
        "[render]\nwidth = 70000\nheight = 18\nspp = 1\nlighting = \"full\"\n\n[materials.m]\ntype = \"diffuse\"\n\n\
         [[mesh]]\nname = \"ball\"\nclass = \"synthetic\"\nmaterial = \"m\"\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\n\n\
         [[camera]]\ntype = \"perspective\"\nposition = [0.0, -5.0, 0.0]\nlook_at = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov = 40.0\n",
    )
    .unwrap();
    let (code, _, err) = run(&["render", scene.to_str().unwrap(), "-o", o, "-q"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("width = 70000") && err.contains("at most 65536"), "{err}");
}

/// An output that cannot be written is found before the render, not after it: exit 3 and no
/// render summary.
#[test]
fn an_unwritable_output_fails_before_rendering() {
    let d = tmpdir("unwritable");
    let out = d.join("taken.exr");
    std::fs::create_dir_all(&out).unwrap();
    let (code, _, err) = run(&["render", &example(), "-o", out.to_str().unwrap(), "--size", "16x9", "--spp", "1"]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("taken.exr") && err.contains("folder"), "{err}");
    assert!(!err.contains("samples per pixel"), "it must not have rendered: {err}");
}

/// Messages that cannot be written cost the messages, not the render: a log reader that went
/// away (`lightdepth render … 2>&1 | head -1`) or a full disk under the log used to panic at the
/// next progress line (exit 101) and lose the image. `/dev/full` fails every write, which makes
/// the test independent of pipe buffering.
#[test]
fn unwritable_stderr_and_stdout_do_not_stop_the_render() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else { return };
    let d = tmpdir("closed-stderr");
    let out = d.join("frame.exr");
    let status = Command::new(BIN)
        .args(["render", &example(), "-o", out.to_str().unwrap(), "--size", "32x18", "--spp", "4"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(full.try_clone().unwrap())
        .status()
        .expect("binary runs");
    assert_eq!(status.code(), Some(0));
    assert!(out.exists() && d.join("frame.png").exists());
    // The comparison's metrics are its output, not messages: a stdout that cannot take them is
    // an output failure (tests/fuzz_findings.rs checks the message).
    let status = Command::new(BIN)
        .args(["compare", out.to_str().unwrap(), out.to_str().unwrap()])
        .stdout(full)
        .stderr(Stdio::null())
        .status()
        .expect("binary runs");
    assert_eq!(status.code(), Some(3));
}

/// A negative exposure (which the parser used to take for an unknown flag) darkens the PNG
/// preview and leaves the EXR as it is.
#[test]
fn negative_exposure_darkens_the_preview_only() {
    let d = tmpdir("exposure");
    let mean_png = |p: &Path| {
        let img = image::open(p).unwrap().to_rgb8();
        img.pixels().map(|px| px.0.iter().map(|&c| c as f64).sum::<f64>()).sum::<f64>() / img.pixels().len() as f64
    };
    let mut means = Vec::new();
    for (name, stops) in [("plain.exr", "0"), ("dark.exr", "-2")] {
        let out = d.join(name);
        let (code, _, err) = run(&[
            "render",
            &example(),
            "-o",
            out.to_str().unwrap(),
            "--size",
            "32x18",
            "--spp",
            "2",
            "-q",
            "--exposure",
            stops,
        ]);
        assert_eq!(code, 0, "{err}");
        means.push(mean_png(&out.with_extension("png")));
    }
    assert!(means[1] < 0.75 * means[0], "two stops down must darken the preview: {means:?}");
    let a = lightdepth::output::compare::Image::load(&d.join("plain.exr")).unwrap();
    let b = lightdepth::output::compare::Image::load(&d.join("dark.exr")).unwrap();
    assert_eq!(a.rgb, b.rgb, "exposure is a preview setting; the EXR is the same");
}

/// The Embree instruction-set override: a value it does not take is bad input (exit 2, the
/// variable and the accepted values named, no output written); a valid one renders.
#[test]
fn bad_embree_isa_setting_exits_2() {
    let d = tmpdir("embree_isa");
    let out = d.join("isa.exr");
    let args = ["render", &example(), "--size", "16x9", "--spp", "1", "-q", "-o", out.to_str().unwrap()];
    let run_with = |isa: &str| {
        let o = Command::new(BIN)
            .args(args)
            .env("LIGHTDEPTH_EMBREE_ISA", isa)
            .stdin(Stdio::null())
            .output()
            .expect("binary runs");
        (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (code, err) = run_with("avx1024");
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("LIGHTDEPTH_EMBREE_ISA") && err.contains("avx1024") && err.contains("sse4.2, avx, avx2, avx512"),
        "{err}"
    );
    assert!(!out.exists(), "nothing is written on bad input");
    no_temporaries(&d);
    let (code, err) = run_with("SSE4.2");
    assert_eq!(code, 0, "{err}");
    assert!(out.exists());
}

/// SIGTERM mid-render: the image converged so far is written (every pixel has samples) and the
/// exit code says "interrupted".
#[test]
fn sigterm_writes_the_image_so_far_and_exits_130() {
    let d = tmpdir("sigterm");
    let out = d.join("partial.exr");
    let mut child = Command::new(BIN)
        .args(["render", &example(), "-o", out.to_str().unwrap(), "--size", "96x54", "--spp", "100000"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first passes are done (progress lines on stderr), then interrupt.
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "render did not stop after SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    use std::io::Read;
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(out.exists(), "no partial image: {err}");
    no_temporaries(&d);
    let img = lightdepth::output::compare::Image::load(&out).unwrap();
    assert!(img.rgb.iter().all(|c| c.is_finite()));
    let lit = img.rgb.iter().filter(|c| c.max_element() > 0.0).count();
    assert!(lit > img.rgb.len() / 2, "the partial image has content");
}

/// A second signal during the write of the output exits at once, and takes the temporary file
/// with it: the previous file under the output's name stays as it was, or (had the EXR's rename
/// come first) the new one is whole; no `.NAME.PID.tmp` is left beside it.
#[test]
fn a_second_signal_during_the_write_leaves_no_temporary_file() {
    let d = tmpdir("second-signal");
    let out = d.join("frame.exr");
    let png = d.join("frame.png");
    std::fs::write(&out, "the previous frame").unwrap();
    std::fs::write(&png, "the previous preview").unwrap();
    let mut child = Command::new(BIN)
        .args(["render", &example(), "-o", out.to_str().unwrap(), "--size", "2048x1024", "--spp", "1", "-q"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id().to_string();
    // The EXR is being written once its temporary file has bytes (the pre-render check makes
    // and removes an empty one under the same name).
    let tmp = d.join(format!(".frame.exr.{pid}.tmp"));
    let start = Instant::now();
    while !std::fs::metadata(&tmp).is_ok_and(|m| m.len() > 0) {
        assert!(child.try_wait().unwrap().is_none(), "the render ended before its write was seen");
        assert!(start.elapsed() < Duration::from_secs(120), "no write started");
        std::thread::sleep(Duration::from_millis(1));
    }
    // The two signals 100 ms apart: signals of one kind that arrive before the handling thread
    // reads them count once (a person's two presses of Ctrl-C are farther apart than that), and
    // the EXR and PNG writes of this frame take over a second.
    for _ in 0..2 {
        assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
        std::thread::sleep(Duration::from_millis(100));
    }
    let status = child.wait().unwrap();
    let mut err = String::new();
    use std::io::Read;
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    no_temporaries(&d);
    // The EXR and the PNG are renamed together: both are the previous files (the signal came
    // during the EXR's write), or (had the renames come first) both are new and whole.
    let (kept, kept_png) = (std::fs::read(&out).unwrap(), std::fs::read(&png).unwrap());
    let previous = kept == b"the previous frame" && kept_png == b"the previous preview";
    let new = lightdepth::output::compare::Image::load(&out).is_ok() && kept_png.starts_with(b"\x89PNG");
    assert!(previous || new, "the outputs are not one render's: {} and {} bytes", kept.len(), kept_png.len());
    assert!(previous, "the signal came during the EXR's write, yet the new files were renamed into place");
}

#[test]
fn time_limit_stops_early_and_writes_the_image() {
    let d = tmpdir("timelimit");
    let out = d.join("t.exr");
    let (code, _, err) = run(&[
        "render",
        &example(),
        "-o",
        out.to_str().unwrap(),
        "--size",
        "96x54",
        "--spp",
        "100000",
        "--time-limit",
        "1",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.exists());
    assert!(err.contains("samples per pixel"), "{err}");
}

/// Without a terminal, progress is plain lines: the first pass, the last, and at most one line
/// per 2 s between them, not one per pass (256 spp is 20 passes).
#[test]
fn plain_progress_lines_are_few() {
    let d = tmpdir("progress");
    let out = d.join("p.exr");
    let t = std::time::Instant::now();
    let (code, _, err) = run(&["render", &example(), "-o", out.to_str().unwrap(), "--size", "32x18", "--spp", "256"]);
    let seconds = t.elapsed().as_secs_f64();
    assert_eq!(code, 0, "{err}");
    // `lightdepth: 37%: pass 3/20: ...`
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("%: pass ")).collect();
    assert!(lines.first().is_some_and(|l| l.contains("%: pass 1/20:")), "{err}");
    assert!(lines.last().is_some_and(|l| l.starts_with("lightdepth: 100%: pass 20/20: 256 of 256")), "{err}");
    assert!(lines.len() as f64 <= 2.0 + seconds / 2.0, "{} lines in {seconds:.1} s: {err}", lines.len());
}

/// `capture` renders a light-depth map of the default scene's modelled room that the loader
/// reads back: nadir depth is the capture height above the floor, the lamp is right above.
#[test]
fn capture_round_trips_through_the_map_loader() {
    let d = tmpdir("capture");
    let out = d.join("map.exr");
    let (code, _, err) = run(&[
        "capture",
        &format!("{ROOT}/scenes/default.toml"),
        "--without-synthetic",
        "--at",
        "0.4,0.2,1.5",
        "--size",
        "64x32",
        "--spp",
        "8",
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    no_temporaries(&d);
    let mut spec = lightdepth::map::MapSpec::new(&out);
    spec.transform = lightdepth::map::MapTransform::at(glam::Vec3::new(0.4, 0.2, 1.5));
    let map = lightdepth::map::LightDepthMap::load(&spec, Path::new(".")).unwrap();
    assert!(map.has_depth());
    let nadir = map.texel(32, 31).depth;
    assert!((nadir - 1.5).abs() < 0.01, "nadir depth {nadir}");
    let zenith = map.texel(32, 0);
    assert!(zenith.depth < 1.0 && zenith.radiance.x > 5.0, "the lamp is above the capture point: {zenith:?}");
}

/// A map whose depth is in other units than the scene (here `scale = 100` on the default scene,
/// whose map is in metres like its room) is told, naming `[map] scale`, and so is an origin from
/// which the map sees none of the room; the default scene as shipped renders without a warning.
#[test]
fn a_map_in_other_units_than_the_room_is_warned_about() {
    let d = tmpdir("map-units");
    let text = std::fs::read_to_string(format!("{ROOT}/scenes/default.toml")).unwrap();
    let text = text.replace("\"maps/room.exr\"", &format!("\"{ROOT}/scenes/maps/room.exr\""));
    assert!(text.contains(&format!("{ROOT}/scenes/maps/room.exr")), "the default scene's map is maps/room.exr");
    let render = |name: &str, text: &str| {
        let scene = d.join(name);
        std::fs::write(&scene, text).unwrap();
        let out = d.join(format!("{name}.exr"));
        run(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--size", "32x18", "--spp", "1", "-q"])
    };
    let (code, _, err) = render("as_shipped.toml", &text);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("warning"), "{err}");
    let (code, _, err) = render("scaled.toml", &text.replacen("[map]\n", "[map]\nscale = 100\n", 1));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: the map's depth lies on the modelled meshes at only 0 of the"), "{err}");
    assert!(err.contains("check [map] scale"), "{err}");
    // An origin in millimetres (the room is in metres) sees none of the room: the warning names
    // the origin.
    assert!(text.contains("origin = [0.4, 0.2, 1.5]"), "the default scene's map origin");
    let (code, _, err) =
        render("origin_mm.toml", &text.replacen("origin = [0.4, 0.2, 1.5]", "origin = [400, 200, 1500]", 1));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: none of the map's 131072 pixels with a depth sees a modelled"), "{err}");
    assert!(err.contains("map origin [400, 200, 1500]: check [map] origin"), "{err}");
}

/// The `comments` attribute of an EXR's header (how the frame was made).
fn exr_comments(path: &Path) -> String {
    let meta = exr::meta::MetaData::read_from_file(path, false).unwrap();
    meta.headers[0].own_attributes.comments.as_ref().map(|t| t.to_string()).unwrap_or_default()
}

/// `--resume` keeps the film's sums beside the output (`r.resume` beside `r.exr`). A render
/// stopped by its time limit and resumed, after one that went on from fewer samples per pixel,
/// writes the single render's file byte for byte. Sums of other settings, more samples than
/// asked for or a damaged file are refused with the reason (exit 2), and the outputs are left
/// as they were.
#[test]
fn a_resumed_render_writes_the_single_renders_file() {
    let d = tmpdir("resume");
    let ex = example();
    let out = |name: &str| d.join(name).to_str().unwrap().to_string();
    let render = |extra: &[&str]| {
        let mut args = vec!["render", ex.as_str(), "--size", "160x90"];
        args.extend_from_slice(extra);
        run(&args)
    };
    let (code, _, err) = render(&["-o", &out("single.exr"), "--spp", "32", "-q"]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = render(&["-o", &out("r.exr"), "--spp", "8", "--resume"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("no ") && err.contains("r.resume yet: starting afresh"), "{err}");
    assert!(d.join("r.resume").exists() && d.join("r.exr").exists() && d.join("r.png").exists(), "{err}");
    // Stopped by the time limit: its sums are kept, and the next render goes on from them.
    let mut stopped = false;
    for limit in ["0.1", "0.2"] {
        let (code, _, err) = render(&["-o", &out("r.exr"), "--spp", "32", "--resume", "--time-limit", limit]);
        assert_eq!(code, 0, "{err}");
        assert!(err.contains("going on from") && err.contains("r.resume"), "{err}");
        stopped |= exr_comments(&d.join("r.exr")).contains("stopped by the time limit");
    }
    assert!(stopped, "neither time limit stopped the render early");
    let (code, _, err) = render(&["-o", &out("r.exr"), "--spp", "32", "--resume", "-q"]);
    assert_eq!(code, 0, "{err}");
    let single = std::fs::read(d.join("single.exr")).unwrap();
    assert!(
        std::fs::read(d.join("r.exr")).unwrap() == single,
        "the resumed render's file differs from the single render's"
    );
    no_temporaries(&d);

    // What is refused, and leaves r.exr and r.resume as they were.
    let state = std::fs::read(d.join("r.resume")).unwrap();
    let r_exr = out("r.exr");
    let refused = |extra: &[&str], expect: &[&str]| {
        let mut args = vec!["-o", r_exr.as_str(), "--resume", "-q"];
        args.extend_from_slice(extra);
        let (code, _, err) = render(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        for e in expect {
            assert!(err.contains(e), "{extra:?}: '{e}' not in: {err}");
        }
        assert!(std::fs::read(d.join("r.exr")).unwrap() == single, "{extra:?} changed the output");
    };
    refused(&["--spp", "32", "--seed", "5"], &["r.resume", "seed 1, and this render has seed 5", "remove the file"]);
    refused(
        &["--spp", "32", "--lighting", "directional"],
        &["lighting light-depth, and this render has lighting directional"],
    );
    refused(&["--spp", "32", "--accel", "bvh"], &["ray engine embree"]);
    refused(&["--spp", "32", "--camera", "lens"], &["camera"]);
    refused(&["--spp", "16"], &["up to 32 samples per pixel, more than the 16"]);
    refused(&["--spp", "32", "--light-passes"], &["light passes off, and this render has light passes on"]);
    // Adaptive sampling may only be made stricter: these sums took every sample.
    refused(
        &["--spp", "32", "--noise-threshold", "0.05"],
        &["noise threshold off, and this render has noise threshold 0.05", "a lower --noise-threshold"],
    );
    assert!(std::fs::read(d.join("r.resume")).unwrap() == state);
    std::fs::write(d.join("r.resume"), &state[..state.len() / 2]).unwrap();
    refused(&["--spp", "32"], &["r.resume", "not a complete lightdepth resume file", "bytes long"]);
    // The same scene with another material is other sums.
    let text = std::fs::read_to_string(&ex).unwrap().replace("roughness = 0.25", "roughness = 0.3");
    let edited = d.join("edited.toml");
    std::fs::write(
        &edited,
        text.replace("\"maps/", &format!("\"{ROOT}/scenes/maps/"))
            .replace("\"textures/", &format!("\"{ROOT}/scenes/textures/")),
    )
    .unwrap();
    std::fs::write(d.join("r.resume"), &state).unwrap();
    let (code, _, err) = run(&[
        "render",
        edited.to_str().unwrap(),
        "--size",
        "160x90",
        "-o",
        &out("r.exr"),
        "--spp",
        "32",
        "--resume",
        "-q",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("other materials than this render's"), "{err}");
}

/// `--checkpoint` writes the image and (with `--resume`) its sums while the render runs: a
/// render killed outright (SIGKILL: no handler runs) keeps the last checkpoint, an image whose
/// header says so, and a render resumed from it writes the single render's file byte for byte.
#[test]
fn a_killed_render_keeps_its_last_checkpoint_and_resumes_from_it() {
    let d = tmpdir("checkpoint");
    let ex = example();
    let (single, out) = (d.join("single.exr"), d.join("k.exr"));
    let args = |o: &Path| {
        ["render", ex.as_str(), "--size", "160x90", "--spp", "256", "-o", o.to_str().unwrap()].map(String::from)
    };
    let (code, _, err) = run(&args(&single).iter().map(String::as_str).chain(["-q"]).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
    let mut child = Command::new(BIN)
        .args(args(&out))
        .args(["--resume", "--checkpoint", "0.2", "-q"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !d.join("k.resume").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the render ended before a checkpoint was seen");
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint written");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // The checkpoint's image is whole and says what it is.
    let img = lightdepth::output::compare::Image::load(&out).unwrap();
    assert!(img.rgb.iter().all(|c| c.is_finite()));
    let notes = exr_comments(&out);
    assert!(notes.contains(", checkpoint") && notes.contains("of 256 samples per pixel"), "{notes}");
    let (code, _, err) = run(&args(&out).iter().map(String::as_str).chain(["--resume"]).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("going on from"), "{err}");
    assert!(
        std::fs::read(&out).unwrap() == std::fs::read(&single).unwrap(),
        "the resumed render's file differs from the single render's"
    );
}

/// `--half` stores the image passes as 16-bit floats: each value is the 32-bit render's,
/// rounded to half (and clamped to its finite range); depth, the sample counts and the ID mattes
/// stay 32-bit; the file is well under half the size. Stitching half parts keeps them half.
#[test]
fn half_floats_store_the_image_passes_and_keep_depth_and_ids_full() {
    let d = tmpdir("half");
    let ex = example();
    let out = |n: &str| d.join(n).to_str().unwrap().to_string();
    for (name, extra) in [("full.exr", vec![]), ("half.exr", vec!["--half"])] {
        let mut args = vec![
            "render",
            ex.as_str(),
            "--size",
            "64x36",
            "--spp",
            "16",
            "--noise-threshold",
            "0.05",
            "--cryptomatte",
            "-q",
            "-o",
        ];
        let o = out(name);
        args.push(&o);
        args.extend(extra);
        let (code, _, err) = run(&args);
        assert_eq!(code, 0, "{err}");
    }
    let full = lightdepth::output::stitch::read_part(&d.join("full.exr")).unwrap();
    let half = lightdepth::output::stitch::read_part(&d.join("half.exr")).unwrap();
    assert!(full.half.is_empty());
    for name in full.channels.keys() {
        let expect_half = !(name == "Z" || name == "spp.Y" || name.contains("Crypto"));
        assert_eq!(half.half.contains(name), expect_half, "{name}");
        for (&h, &f) in half.channels[name].iter().zip(&full.channels[name]) {
            let want = if expect_half { half::f16::from_f32(f.clamp(-65504.0, 65504.0)).to_f32() } else { f };
            assert_eq!(h.to_bits(), want.to_bits(), "{name}: {h} for {f}");
        }
    }
    let size = |n: &str| std::fs::metadata(d.join(n)).unwrap().len();
    assert!(size("half.exr") * 10 < size("full.exr") * 7, "{} against {} bytes", size("half.exr"), size("full.exr"));
    // Stitched, half parts stay half.
    for (name, region) in [("a.exr", "0,0,64,18"), ("b.exr", "0,18,64,36")] {
        let o = out(name);
        let (code, _, err) =
            run(&["render", &ex, "--size", "64x36", "--spp", "2", "--half", "-q", "--region", region, "-o", &o]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, _, err) = run(&["stitch", &out("a.exr"), &out("b.exr"), "-o", &out("ab.exr")]);
    assert_eq!(code, 0, "{err}");
    let ab = lightdepth::output::stitch::read_part(&d.join("ab.exr")).unwrap();
    assert!(ab.half.contains("R") && !ab.half.contains("Z"));
    // A half part and a 32-bit one are refused.
    let o = out("b32.exr");
    let (code, _, err) =
        run(&["render", &ex, "--size", "64x36", "--spp", "2", "-q", "--region", "0,18,64,36", "-o", &o]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = run(&["stitch", &out("a.exr"), &o, "-o", &out("mixed.exr")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("different precisions"), "{err}");
}

/// `--light-passes` adds the beauty split by light pass to the EXR: every pass's R, G and B,
/// which add up to the beauty, 32-bit or (with `--half`) 16-bit like the other image passes;
/// region renders with them stitch into the frame's.
#[test]
fn light_passes_add_up_to_the_beauty_in_the_file() {
    let d = tmpdir("light-passes");
    let ex = example();
    let out = |n: &str| d.join(n).to_str().unwrap().to_string();
    let (code, _, err) =
        run(&["render", &ex, "--size", "64x36", "--spp", "8", "--light-passes", "-q", "-o", &out("lp.exr")]);
    assert_eq!(code, 0, "{err}");
    let e = lightdepth::output::stitch::read_part(&d.join("lp.exr")).unwrap();
    for (c, channel) in ["R", "G", "B"].iter().enumerate() {
        let mut sum = vec![0f32; e.channels[*channel].len()];
        for name in lightdepth::image::light_passes::NAMES {
            let v = e.channels.get(&format!("{name}.{channel}")).unwrap_or_else(|| panic!("no {name}.{channel}"));
            sum.iter_mut().zip(v).for_each(|(s, v)| *s += v);
        }
        for (i, (s, b)) in sum.iter().zip(&e.channels[*channel]).enumerate() {
            // The beauty is clamped at 0 as a whole (the support control variate's mean can dip
            // below 0 at few samples), the passes are not.
            assert!(
                (s.max(0.0) - b).abs() <= 1e-4 * b.abs().max(1e-2),
                "channel {c}, pixel {i}: passes {s}, beauty {b}"
            );
        }
    }
    // Without the flag there are none.
    let (code, _, err) = run(&["render", &ex, "--size", "64x36", "--spp", "2", "-q", "-o", &out("plain.exr")]);
    assert_eq!(code, 0, "{err}");
    let plain = lightdepth::output::stitch::read_part(&d.join("plain.exr")).unwrap();
    assert!(!plain.channels.contains_key("support.R") && !plain.channels.contains_key("diffuse_direct.R"));
    // `light_passes = true` in [render] does what the flag does.
    let text = std::fs::read_to_string(&ex).unwrap().replacen("[render]", "[render]\nlight_passes = true", 1);
    let scene = d.join("lp.toml");
    std::fs::write(
        &scene,
        text.replace("\"maps/", &format!("\"{ROOT}/scenes/maps/"))
            .replace("\"textures/", &format!("\"{ROOT}/scenes/textures/")),
    )
    .unwrap();
    let (code, _, err) =
        run(&["render", scene.to_str().unwrap(), "--size", "64x36", "--spp", "8", "-q", "-o", &out("file.exr")]);
    assert_eq!(code, 0, "{err}");
    // The same pixels (the header's notes name the scene file).
    assert!(lightdepth::output::stitch::read_part(&d.join("file.exr")).unwrap().channels == e.channels);
    // Half floats, and two regions stitched.
    for (name, region) in [("a.exr", "0,0,64,20"), ("b.exr", "0,16,64,36")] {
        let (code, _, err) = run(&[
            "render",
            &ex,
            "--size",
            "64x36",
            "--spp",
            "8",
            "--light-passes",
            "--half",
            "-q",
            "--region",
            region,
            "-o",
            &out(name),
        ]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, _, err) = run(&["stitch", &out("a.exr"), &out("b.exr"), "-o", &out("ab.exr")]);
    assert_eq!(code, 0, "{err}");
    let ab = lightdepth::output::stitch::read_part(&d.join("ab.exr")).unwrap();
    assert!(ab.half.contains("diffuse_direct.R") && !ab.half.contains("Z"));
    for (k, v) in &e.channels {
        if k.contains('.') && lightdepth::image::light_passes::NAMES.contains(&k.split('.').next().unwrap()) {
            for (i, (h, f)) in ab.channels[k].iter().zip(v).enumerate() {
                assert_eq!(*h, half::f16::from_f32(f.clamp(-65504.0, 65504.0)).to_f32(), "{k}, pixel {i}");
            }
        }
    }
    no_temporaries(&d);
}

/// `--compression` (or `exr_compression` in [render]) chooses OpenEXR's compression: the lossless
/// ones give the default (zip) file's values bit for bit, the lossy ones values near them, each
/// the same file twice; one that changes 32-bit values is refused with ID mattes (exit 2, nothing
/// written); stitching keeps the parts' compression unless told another.
#[test]
fn exr_compression_is_chosen_and_lossless_ones_keep_every_bit() {
    use lightdepth::scene::ExrCompression;
    let d = tmpdir("compression");
    let ex = example();
    let out = |n: &str| d.join(n).to_str().unwrap().to_string();
    let render = |name: &str, extra: &[&str]| {
        let mut args = vec!["render", ex.as_str(), "--size", "48x27", "--spp", "4", "-q", "-o"];
        let o = out(name);
        args.push(&o);
        args.extend_from_slice(extra);
        let (code, _, err) = run(&args);
        assert_eq!(code, 0, "{extra:?}: {err}");
        lightdepth::output::stitch::read_part(&d.join(name)).unwrap()
    };
    let zip = render("zip.exr", &[]);
    assert_eq!(zip.compression, Some(ExrCompression::Zip));
    for name in ExrCompression::NAMES {
        let file = format!("{name}.exr");
        let e = render(&file, &["--compression", name]);
        let c: ExrCompression = name.parse().unwrap();
        assert_eq!(e.compression, Some(c), "{name}");
        assert_eq!(e.channels.keys().collect::<Vec<_>>(), zip.channels.keys().collect::<Vec<_>>(), "{name}");
        let again = std::fs::read(d.join(&file)).unwrap();
        render("again.exr", &["--compression", name]);
        assert!(std::fs::read(d.join("again.exr")).unwrap() == again, "{name}: two renders differ");
        for (k, v) in &e.channels {
            let z = &zip.channels[k];
            if !c.is_lossy() {
                assert!(v == z, "{name}: channel {k} differs from zip's");
            } else {
                // Depth and alpha stay exact even under the DCT; colours move by a little.
                let worst = v.iter().zip(z).map(|(a, b)| (a - b).abs() / b.abs().max(1.0)).fold(0f32, f32::max);
                let bound = if c.changes_32_bit() && k != "Z" && k != "A" { 0.3 } else { 0.0 };
                let bound = if c == ExrCompression::Pxr24 { 1e-4 } else { bound };
                assert!(worst <= bound, "{name}: channel {k} moved by {worst}");
            }
        }
    }
    assert!(
        std::fs::metadata(d.join("dwaa.exr")).unwrap().len() * 2 < std::fs::metadata(d.join("zip.exr")).unwrap().len()
    );
    // With ID mattes, a compression that changes 32-bit values is refused up front.
    let (code, _, err) = run(&[
        "render",
        &ex,
        "--size",
        "48x27",
        "--spp",
        "1",
        "--cryptomatte",
        "--compression",
        "dwaa",
        "-q",
        "-o",
        &out("ids.exr"),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("dwaa compression would change the ID mattes' IDs") && err.contains("lossless"), "{err}");
    assert!(!d.join("ids.exr").exists());
    let (code, _, err) =
        run(&["render", &ex, "--size", "48x27", "--spp", "1", "--compression", "zstd", "-q", "-o", &out("bad.exr")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("zstd") && err.contains("piz"), "{err}");
    // In the scene file.
    let text = std::fs::read_to_string(&ex).unwrap();
    let edited = d.join("c.toml");
    let fix = |t: String| {
        t.replace("\"maps/", &format!("\"{ROOT}/scenes/maps/"))
            .replace("\"textures/", &format!("\"{ROOT}/scenes/textures/"))
    };
    std::fs::write(&edited, fix(text.replacen("[render]", "[render]\nexr_compression = \"piz\"", 1))).unwrap();
    let (code, _, err) =
        run(&["render", edited.to_str().unwrap(), "--size", "48x27", "--spp", "1", "-q", "-o", &out("file.exr")]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        lightdepth::output::stitch::read_part(&d.join("file.exr")).unwrap().compression,
        Some(ExrCompression::Piz)
    );
    std::fs::write(&edited, fix(text.replacen("[render]", "[render]\nexr_compression = \"lzw\"", 1))).unwrap();
    let (code, _, err) = run(&["render", edited.to_str().unwrap(), "-q", "-o", &out("file2.exr")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("c.toml") && err.contains("unknown EXR compression 'lzw'"), "{err}");
    // Stitched: the parts' compression, or the one asked for.
    for (name, region) in [("a.exr", "0,0,48,14"), ("b.exr", "0,14,48,27")] {
        render(name, &["--compression", "piz", "--region", region]);
    }
    assert_eq!(run(&["stitch", &out("a.exr"), &out("b.exr"), "-o", &out("ab.exr")]).0, 0);
    let ab = lightdepth::output::stitch::read_part(&d.join("ab.exr")).unwrap();
    assert_eq!(ab.compression, Some(ExrCompression::Piz));
    assert!(ab.channels == zip.channels);
    assert_eq!(run(&["stitch", &out("a.exr"), &out("b.exr"), "-o", &out("ab2.exr"), "--compression", "rle"]).0, 0);
    assert_eq!(
        lightdepth::output::stitch::read_part(&d.join("ab2.exr")).unwrap().compression,
        Some(ExrCompression::Rle)
    );
    // Lossy parts round their overlap each in its own blocks: refused, saying why.
    render("la.exr", &["--compression", "dwaa", "--region", "0,0,48,20"]);
    render("lb.exr", &["--compression", "dwaa", "--region", "0,10,48,27"]);
    let (code, _, err) = run(&["stitch", &out("la.exr"), &out("lb.exr"), "-o", &out("lab.exr")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("dwaa compression is lossy") && err.contains("lossless --compression"), "{err}");
    // Parts with ID mattes are not stitched into a compression that changes their IDs.
    render("ids_a.exr", &["--cryptomatte", "--region", "0,0,48,14"]);
    render("ids_b.exr", &["--cryptomatte", "--region", "0,14,48,27"]);
    let (code, _, err) =
        run(&["stitch", &out("ids_a.exr"), &out("ids_b.exr"), "-o", &out("ids.exr"), "--compression", "pxr24"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("pxr24 compression would change the ID mattes' IDs"), "{err}");
    assert!(!d.join("ids.exr").exists());
    no_temporaries(&d);
}
