//! Shots: frames of an animated scene (`render --frame/--frames`, `--skip-existing`), the
//! scene file's keys and their errors, and `farm`'s jobs. The farm's jobs run on a real Slurm
//! and under Open Job Description's own runner in `make test-farm` (the ignored tests here).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");

fn shot() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/shot.toml").display().to_string()
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-shots-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(BIN).args(args).stdin(Stdio::null()).output().expect("binary runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

const SMALL: [&str; 4] = ["--size", "64x36", "--spp", "4"];

/// Every channel of an EXR, as bits, with the PNG beside it: what "the same frame" means when
/// the files' notes differ (a stitched frame says it was stitched).
fn pixels(exr: &Path) -> (Vec<(String, Vec<u32>)>, Vec<u8>) {
    let part = lightdepth::output::stitch::read_part(exr).unwrap();
    let channels = part.channels.into_iter().map(|(k, v)| (k, v.iter().map(|x| x.to_bits()).collect())).collect();
    (channels, std::fs::read(exr.with_extension("png")).unwrap())
}

#[test]
fn a_frame_alone_is_that_frame_of_a_range_for_any_thread_count() {
    let d = tmpdir("alone");
    let pattern = d.join("s.####.exr");
    let (code, err) =
        run(&[&["render", &shot(), "--frames", "1-3", "-o", path(&pattern), "--threads", "2"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("lightdepth: frame 2: 100%: pass"), "{err}");
    let alone = d.join("alone.exr");
    let (code, err) =
        run(&[&["render", &shot(), "--frame", "2", "-o", path(&alone), "--threads", "1", "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read(&alone).unwrap(), std::fs::read(d.join("s.0002.exr")).unwrap());
    assert_eq!(std::fs::read(alone.with_extension("png")).unwrap(), std::fs::read(d.join("s.0002.png")).unwrap());
    // The frames differ (the camera moves, the ball rolls, the noise is each frame's own).
    assert_ne!(pixels(&d.join("s.0001.exr")).0, pixels(&d.join("s.0002.exr")).0);
    // An animated scene rendered without --frame is its first frame.
    let first = d.join("first.exr");
    let (code, err) = run(&[&["render", &shot(), "-o", path(&first), "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    assert_eq!(pixels(&first), pixels(&d.join("s.0001.exr")));
}

#[test]
fn skip_existing_keeps_complete_frames_and_renders_the_others() {
    let d = tmpdir("skip");
    let pattern = d.join("s.##.exr");
    let args = |extra: &[&'static str]| -> Vec<String> {
        let mut v: Vec<String> =
            ["render", &shot(), "--frames", "1-3", "-o", path(&pattern), "-q"].map(String::from).to_vec();
        v.extend(SMALL.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let go = |extra: &[&'static str]| {
        let a = args(extra);
        run(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (code, err) = go(&[]);
    assert_eq!(code, 0, "{err}");
    let stamp = |f: &str| std::fs::metadata(d.join(f)).unwrap().modified().unwrap();
    let before = stamp("s.01.exr");
    // Frame 2 made incomplete: stopped by its time limit (its notes say so); frame 3 loses
    // its PNG.
    let two = d.join("s.02.exr");
    let (code, err) = run(&[
        "render",
        &shot(),
        "--frame",
        "2",
        "-o",
        path(&two),
        "--size",
        "64x36",
        "--spp",
        "1000000",
        "--time-limit",
        "0.3",
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    let notes = lightdepth::output::exr::read_comments(&two).unwrap();
    assert!(notes.contains("stopped by the time limit"), "{notes}");
    std::fs::remove_file(d.join("s.03.png")).unwrap();
    let (code, err) = go(&["--skip-existing"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stamp("s.01.exr"), before, "a complete frame was rendered again");
    assert!(!lightdepth::output::exr::read_comments(&two).unwrap().contains("stopped"));
    assert!(d.join("s.03.png").is_file());
    // What --skip-existing left and what it rendered are the frames of one uninterrupted run.
    let again = d.join("again.##.exr");
    let (code, err) = run(&[&["render", &shot(), "--frames", "1-3", "-o", path(&again), "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    for f in ["01", "02", "03"] {
        assert_eq!(pixels(&d.join(format!("s.{f}.exr"))), pixels(&d.join(format!("again.{f}.exr"))), "frame {f}");
    }
}

#[test]
fn frame_options_refuse_what_they_cannot_do() {
    let d = tmpdir("refuse");
    let p = |n: &str| d.join(n).display().to_string();
    let (out, one, two) = (p("s.exr"), p("a.#.exr"), p("a.#.#.exr"));
    let cases: [(Vec<&str>, &str); 6] = [
        (vec!["--frames", "1-3", "-o", &out], "has no '#' for the frame number"),
        (vec!["--frames", "3-1", "-o", &one], "comes before the first"),
        (vec!["--frames", "1-5x0", "-o", &one], "step"),
        (vec!["-o", &two, "--frame", "1"], "more than one run of '#'"),
        (vec!["--tiles", "2x2", "--tile", "4", "-o", &out], "numbered 0 to 3"),
        (vec!["--tiles", "100x1", "--tile", "0", "-o", &out], "more tiles than pixels"),
    ];
    for (args, want) in cases {
        let (code, err) = run(&[&["render", &shot()][..], &args, &SMALL].concat());
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(std::fs::read_dir(&d).unwrap().next().is_none(), "{args:?} wrote a file");
    }
    // A still scene has no shot: '#' and --skip-existing need --frame or --frames.
    let still = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml");
    let (code, err) = run(&["render", path(&still), "-o", &one]);
    assert_eq!(code, 2, "{err}");
    let (code, err) = run(&["render", path(&still), "--frames", "scene", "-o", &one]);
    assert!(code == 2 && err.contains("no [animation] frames"), "{err}");
}

#[test]
fn tiles_join_into_the_whole_frame() {
    let d = tmpdir("tiles");
    let mut parts = Vec::new();
    for t in 0..6 {
        let p = d.join(format!("t{t}.#.exr"));
        let (code, err) = run(&[
            &["render", &shot(), "--frame", "5", "--tiles", "3x2", "--tile", &t.to_string(), "-o", path(&p), "-q"][..],
            &SMALL,
        ]
        .concat());
        assert_eq!(code, 0, "{err}");
        parts.push(p.display().to_string());
    }
    let joined = d.join("j.#.exr");
    let mut args = vec!["stitch".to_string(), "--frame".into(), "5".into()];
    args.extend(parts);
    args.extend(["-o".to_string(), path(&joined).to_string()]);
    let (code, err) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
    let whole = d.join("w.exr");
    let (code, err) = run(&[&["render", &shot(), "--frame", "5", "-o", path(&whole), "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    assert_eq!(pixels(&d.join("j.5.exr")), pixels(&whole));
}

/// A scene file with `body` after a small room, in `d`.
fn scene_with(d: &Path, body: &str) -> PathBuf {
    let text = format!(
        "[render]\nwidth = 32\nheight = 18\nspp = 1\nlighting = \"full\"\n\n[[mesh]]\nname = \"floor\"\nclass = \"support\"\nshape = \"quad\"\ncorners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]\n\n{body}"
    );
    let p = d.join("s.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_keys_are_named_with_their_line() {
    let d = tmpdir("keys");
    let ball = "[[mesh]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.2\n";
    let cam = "[[camera]]\nname = \"c\"\ntype = \"perspective\"\nposition = [0, -3, 1]\nlook_at = [0, 0, 0]\n";
    // Each error is at the line `at` is on (its last occurrence).
    let cases: [(String, &str, &str); 8] = [
        (
            format!("{ball}[[mesh.key]]\nframe = 5\n[[mesh.key]]\nframe = 2\n"),
            "comes after the key at frame 5",
            "frame = 2",
        ),
        (format!("{ball}[[mesh.key]]\nframe = 5\n[[mesh.key]]\nframe = 5\n"), "two keys at frame 5", "frame = 5"),
        (format!("{ball}[[mesh.key]]\nframe = 1\ntranslate = [0, nan, 0]\n"), "not finite", "translate"),
        (
            format!("{ball}[[mesh.key]] # first\nframe = 1\nscale = 1\n[[mesh.key]]\nframe = 2\nscale = -1\n"),
            "changes sign",
            "# first",
        ),
        (format!("{ball}[[mesh.key]]\ntranslate = [0, 0, 1]\n"), "a key needs frame = N", "[[mesh.key]]"),
        (
            "[[mesh]]\nname = \"wall\"\nclass = \"environment\"\nshape = \"sphere\"\n[[mesh.key]]\nframe = 1\n"
                .to_string(),
            "only synthetic meshes can move",
            "[[mesh.key]]",
        ),
        (
            format!("{cam}[[camera.key]]\nframe = 1\n[[camera.key]]\nframe = 9\nposition = [0, 0, 0]\n"),
            "at frame 9 the keys give an unusable camera",
            "[[camera]]",
        ),
        (format!("{cam}[[camera.key]]\nframe = 1\nfocus_distance = 2\n"), "need a thin lens", "focus_distance"),
    ];
    for (body, want, at) in cases {
        let p = scene_with(&d, &body);
        let text = std::fs::read_to_string(&p).unwrap();
        let line = text[..text.rfind(at).unwrap()].matches('\n').count() + 1;
        let (code, err) = run(&["render", path(&p), "-o", path(&d.join("o.exr")), "--frame", "1"]);
        assert_eq!(code, 2, "{body}\n{err}");
        assert!(err.contains(want), "{body}\nwant '{want}' in: {err}");
        assert!(err.contains(&format!("s.toml:{line}:")), "{body}\nwant line {line} in: {err}");
    }
}

#[test]
fn farm_writes_the_jobs_and_refuses_bad_shots() {
    let d = tmpdir("farm");
    let out = d.join("shot.####.exr");
    let (code, err) =
        run(&[&["farm", &shot(), "--frames", "1-24x2", "--tiles", "2x2", "-o", path(&out)][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    let job = d.join("shot.farm");
    let read = |f: &str| std::fs::read_to_string(job.join(f)).unwrap();
    let render = read("render.sbatch");
    assert!(render.contains("frames=(1 3 5 7 9 11 13 15 17 19 21 23)"), "{render}");
    assert!(render.contains("--tiles 2x2 --tile \"$tile\"") && render.contains("--skip-existing"), "{render}");
    let submit = read("submit.sh");
    assert!(
        submit.contains("--array=0-11") && submit.contains("aftercorr") && submit.contains("--kill-on-invalid-dep=yes"),
        "{submit}"
    );
    assert!(read("stitch.sbatch").contains("stitch --frame \"$frame\""));
    let jd = read("shot.openjd.yaml");
    assert!(jd.contains("range: \"1-23:2\"") && jd.contains("dependsOn: Render"), "{jd}");
    for f in ["render.sbatch", "stitch.sbatch", "submit.sh"] {
        let st = Command::new("bash").args(["-n", path(&job.join(f))]).status().unwrap();
        assert!(st.success(), "{f} is not valid bash");
    }
    let (x, xh) = (d.join("x.exr").display().to_string(), d.join("x.#.exr").display().to_string());
    let cases: [(Vec<&str>, &str); 3] = [
        (vec!["--frames", "1-4", "-o", &x], "needs a run of '#'"),
        (vec!["--frames", "1-2000", "-o", &xh], "at most 1000 tasks"),
        (vec!["--frames", "1-4", "--tiles", "100x1", "-o", &xh], "more tiles than pixels"),
    ];
    for (args, want) in cases {
        let (code, err) = run(&[&["farm", &shot()][..], &args, &SMALL].concat());
        assert!(code == 2 && err.contains(want), "{args:?}: {err}");
    }
}

/// The shot on the local Slurm that `make test-farm` starts (SLURM_CONF names it): 4 frames as
/// 2×2 tiles, each stitched frame's pixels and PNG identical to the single-machine render; then a
/// job whose tiles fail makes `submit.sh --wait` fail, with no frame written.
#[test]
#[ignore = "needs a Slurm: make test-farm"]
fn slurm_frames_are_the_single_machine_frames() {
    assert!(std::env::var_os("SLURM_CONF").is_some(), "SLURM_CONF is not set: run make test-farm");
    let d = tmpdir("slurm");
    let out = d.join("farm/shot.####.exr");
    let (code, err) = run(&[
        &["farm", &shot(), "--frames", "1-4", "--tiles", "2x2", "-o", path(&out), "--submit", "--wait"][..],
        &SMALL,
    ]
    .concat());
    assert_eq!(code, 0, "{err}");
    let local = d.join("local/shot.####.exr");
    let (code, err) = run(&[&["render", &shot(), "--frames", "1-4", "-o", path(&local), "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    for f in 1..=4 {
        let n = format!("shot.{f:04}.exr");
        assert_eq!(pixels(&d.join("farm").join(&n)), pixels(&d.join("local").join(&n)), "frame {f}");
    }
    // A shot whose scene is gone when the tasks run: every tile fails, so every stitch is
    // cancelled and the submission reports failure.
    let gone = d.join("gone.toml");
    std::fs::copy(shot(), &gone).unwrap();
    for f in ["maps"] {
        let _ = std::os::unix::fs::symlink(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(f), d.join(f));
    }
    let out = d.join("gone/shot.####.exr");
    let (code, err) =
        run(&[&["farm", path(&gone), "--frames", "1-2", "--tiles", "2x1", "-o", path(&out)][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    std::fs::remove_file(&gone).unwrap();
    let st = Command::new("bash").args([path(&d.join("gone/shot.farm/submit.sh")), "--wait"]).status().unwrap();
    assert!(!st.success(), "a job whose every task failed was reported as done");
    assert!(!d.join("gone/shot.0001.exr").exists());
}

/// The same shot through the Open Job Description template, run by `openjd run` (the runner
/// that LIGHTDEPTH_OPENJD names; `make test-farm` installs it from PyPI).
#[test]
#[ignore = "needs openjd-cli: make test-farm"]
fn openjd_frames_are_the_single_machine_frames() {
    let openjd =
        std::env::var("LIGHTDEPTH_OPENJD").expect("LIGHTDEPTH_OPENJD names the openjd program: run make test-farm");
    let d = tmpdir("openjd");
    let out = d.join("jd/shot.####.exr");
    let (code, err) =
        run(&[&["farm", &shot(), "--frames", "2-3", "--tiles", "2x1", "-o", path(&out)][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    let st = Command::new(&openjd).args(["run", path(&d.join("jd/shot.farm/shot.openjd.yaml"))]).status().unwrap();
    assert!(st.success(), "openjd run failed");
    let local = d.join("local/shot.####.exr");
    let (code, err) = run(&[&["render", &shot(), "--frames", "2-3", "-o", path(&local), "-q"][..], &SMALL].concat());
    assert_eq!(code, 0, "{err}");
    for f in 2..=3 {
        let n = format!("shot.{f:04}.exr");
        assert_eq!(pixels(&d.join("jd").join(&n)), pixels(&d.join("local").join(&n)), "frame {f}");
    }
}
