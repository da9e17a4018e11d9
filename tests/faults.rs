//! Faults injected into the binary, and what it makes of them:
//! - SIGKILL at points spread over a checkpointed, resumed render, its writes included: the runs
//!   that follow finish the same EXR, PNG and resume file byte for byte, and leave no temporary;
//! - a full disk (a small tmpfs where the tests may mount one, else a file-size limit) during the
//!   EXR, the PNG and the resume file's write: exit 3 naming the file, the earlier files intact;
//! - the inputs removed while the render runs: the frame is the one it would have been;
//! - an address-space limit (`ulimit -v`) too small for the frame or the map: exit 2 with the
//!   sizes, not an abort.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ld-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene() -> String {
    format!("{ROOT}/scenes/default.toml")
}

/// The files in `dir` whose names mark a write in progress.
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Run to the end: exit status and stderr.
fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(BIN).args(args).stdin(Stdio::null()).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Run under `sh` with `limits` (shell commands such as `ulimit -v N`) set first.
fn run_limited(limits: &str, args: &[&str], dir: &Path) -> (Option<i32>, String) {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("{limits} && exec \"$0\" \"$@\""))
        .arg(BIN)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Fractions of a render's time spread over (0, 1.2): a fixed sequence (so a failure replays),
/// from a small linear congruential generator.
fn kill_points(n: usize) -> Vec<f64> {
    let mut state = 0x2545_f491_u64;
    (0..n)
        .map(|_| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            0.05 + 1.15 * ((state >> 11) as f64 / (1u64 << 53) as f64)
        })
        .collect()
}

/// One kill sequence on `args` (a checkpointed, resumed render to `out`): first a kill while a
/// checkpoint's temporary EXR has bytes, then runs killed after fixed fractions of `span`
/// seconds each (each goes on from the last checkpoint). The number of runs killed.
fn kill_repeatedly(args: &[&str], out: &Path, span: f64) -> usize {
    let mut caught = false;
    for _ in 0..5 {
        let mut child = Command::new(BIN).args(args).stdin(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        let tmp = out.with_file_name(format!(".frame.exr.{}.tmp", child.id()));
        while child.try_wait().unwrap().is_none() {
            if std::fs::metadata(&tmp).is_ok_and(|m| m.len() > 0) {
                child.kill().unwrap();
                caught = true;
                break;
            }
        }
        child.wait().unwrap();
        if caught {
            assert!(tmp.exists(), "a write killed outright leaves its temporary (for the next run to remove)");
            break;
        }
    }
    assert!(caught, "no run was caught writing");
    let mut killed = 1;
    for f in kill_points(9) {
        let mut child = Command::new(BIN).args(args).stdin(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(Duration::from_secs_f64(f * span));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            killed += 1;
        }
        child.wait().unwrap();
    }
    killed
}

/// A render killed outright (SIGKILL) again and again, at points spread over its passes, its
/// checkpoints and its final write, then run to the end: the EXR, the PNG and the resume file
/// are byte for byte those of one uninterrupted render, and no temporary file is left.
#[test]
fn sigkill_at_any_point_resumes_to_the_same_files() {
    let d = tmpdir("sigkill");
    let common = ["--size", "64x36", "--spp", "256", "--threads", "2", "--resume", "-q"];
    let reference = d.join("ref/frame.exr");
    let scene = scene();
    let t0 = Instant::now();
    let mut args = vec!["render", &scene, "-o", reference.to_str().unwrap()];
    args.extend_from_slice(&common);
    let (code, e) = run(&args);
    assert_eq!(code, 0, "{e}");
    let whole = t0.elapsed().as_secs_f64();

    let out = d.join("killed/frame.exr");
    let mut args = vec!["render", &scene, "-o", out.to_str().unwrap(), "--checkpoint", "0.05"];
    args.extend_from_slice(&common);
    // The kills are timed from one measured render on a shared machine: when the runs go faster
    // than that measure, the render finishes before enough of them were cut. Each attempt starts
    // afresh with the delays halved, until at least five runs were killed.
    let mut killed = 0;
    for attempt in 0..4 {
        let _ = std::fs::remove_dir_all(out.parent().unwrap());
        std::fs::create_dir_all(out.parent().unwrap()).unwrap();
        let scale = 0.5f64.powi(attempt + 1);
        killed = kill_repeatedly(&args, &out, whole * scale);
        if killed >= 5 {
            break;
        }
        eprintln!("attempt {attempt}: only {killed} runs were still going when killed; shorter delays");
    }
    assert!(killed >= 5, "only {killed} of the runs were still going when killed");
    eprintln!("{killed} runs killed");
    let (code, e) = run(&args);
    assert_eq!(code, 0, "{e}");
    for ext in ["exr", "png", "resume"] {
        assert!(
            read(&out.with_extension(ext)) == read(&reference.with_extension(ext)),
            "the {ext} after {killed} kills differs from the uninterrupted render's"
        );
    }
    assert_eq!(temporaries(out.parent().unwrap()), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&d);
}

/// A folder with little space: a tmpfs of `bytes` where this process may mount one (root), else
/// `None` and the caller limits the file size instead.
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, bytes: u64) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| SmallDisk(dir.to_path_buf()))
    }

    /// Bytes free on it.
    fn free(&self) -> u64 {
        let out = Command::new("df").args(["-B1", "--output=avail"]).arg(&self.0).output().unwrap();
        String::from_utf8_lossy(&out.stdout).lines().nth(1).unwrap().trim().parse().unwrap()
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// The disk fills up during the EXR's, the PNG's and then the resume file's write of a render
/// that replaces earlier files: each time exit 3 with a message naming the file and the cause,
/// the earlier EXR, PNG and resume file byte for byte as they were, and no temporary left.
#[test]
fn a_full_disk_during_each_write_keeps_the_earlier_files() {
    let d = tmpdir("disk-full");
    let args = |out: &Path, spp: &str| {
        ["render", &scene(), "-o", out.to_str().unwrap(), "--size", "48x27", "--spp", spp, "--resume", "-q"]
            .map(String::from)
    };
    let plain = |a: &[String]| {
        let (code, e) = run(&a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
        (Some(code), e)
    };
    // The sizes of the new files (4 spp, resumed from 2), from a render elsewhere.
    let probe = d.join("probe/frame.exr");
    for spp in ["2", "4"] {
        let (code, e) = plain(&args(&probe, spp));
        assert_eq!(code, Some(0), "{e}");
    }
    let size = |ext: &str| std::fs::metadata(probe.with_extension(ext)).unwrap().len();
    let (exr, png, resume) = (size("exr"), size("png"), size("resume"));

    let folder = d.join("disk");
    let disk = SmallDisk::mount(&folder, 4 * (exr + png + resume) + (1 << 20));
    let out = folder.join("frame.exr");
    // Where each write runs out of space: half-way through it (the EXR, the PNG and the resume
    // file are written in that order, then renamed together), in the tmpfs's 4 KiB pages.
    let pages = |b: u64| b.div_ceil(4096) * 4096;
    let half = |b: u64| pages(b) / 8192 * 4096;
    let rooms = [("exr", half(exr)), ("png", pages(exr)), ("resume", pages(exr) + pages(png) + half(resume))];
    for (what, room) in rooms {
        if disk.is_none() && what == "png" {
            // A file-size limit is per file, and the PNG is smaller than the EXR before it.
            eprintln!("no tmpfs can be mounted here (not root): the PNG's case is left out");
            continue;
        }
        let _ = std::fs::remove_file(folder.join("filler"));
        for ext in ["exr", "png", "resume"] {
            let _ = std::fs::remove_file(out.with_extension(ext));
        }
        let (code, e) = plain(&args(&out, "2"));
        assert_eq!(code, Some(0), "{e}");
        let before: Vec<Vec<u8>> = ["exr", "png", "resume"].iter().map(|x| read(&out.with_extension(x))).collect();
        let more = args(&out, "4");
        let (code, e) = match &disk {
            Some(disk) => {
                // Fill the disk to leave `room` bytes (to the tmpfs's 4 KiB pages).
                let fill = disk.free().saturating_sub(room);
                std::fs::write(folder.join("filler"), vec![0u8; fill as usize]).unwrap();
                plain(&more)
            }
            // A file-size limit stands in for the full disk: the write that crosses it fails with
            // EFBIG (the signal it would raise is ignored, as a long-running service's is).
            None => {
                // The resume file is the largest here (checked), so a limit between the EXR's
                // size and its own fails it alone.
                let limit = match what {
                    "exr" => exr / 2,
                    _ => (exr.max(png) + resume) / 2,
                };
                assert!(resume > exr.max(png), "the resume file is the largest");
                let more: Vec<&str> = more.iter().map(|s| s.as_str()).collect();
                run_limited(&format!("trap '' XFSZ; ulimit -f {}", limit / 512), &more, &d)
            }
        };
        eprintln!("disk full during the {what}: {}", e.trim());
        assert_eq!(code, Some(3), "disk full during the {what}: {e}");
        let named = format!("frame.{what}'");
        assert!(e.contains(&named) && (e.contains("No space left") || e.contains("too large")), "{what}: {e}");
        let after: Vec<Vec<u8>> = ["exr", "png", "resume"].iter().map(|x| read(&out.with_extension(x))).collect();
        assert!(before == after, "disk full during the {what}: an earlier file changed");
        assert_eq!(temporaries(&folder), Vec::<String>::new(), "{what}");
    }
    drop(disk);
    let _ = std::fs::remove_dir_all(&d);
}

/// The scene, its map and its textures removed while the render runs (after they were read):
/// the frame is byte for byte the one the files would have given.
#[test]
fn inputs_removed_during_the_render_do_not_change_it() {
    let d = tmpdir("vanishing");
    let copy = d.join("scenes");
    let status = Command::new("cp").args(["-r", &format!("{ROOT}/scenes")]).arg(&copy).status().unwrap();
    assert!(status.success());
    let scene = copy.join("default.toml");
    let args = |out: &Path| {
        [
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--size",
            "64x36",
            "--spp",
            "96",
            "--threads",
            "2",
        ]
        .map(String::from)
    };
    let reference = d.join("ref.exr");
    let (code, e) = run(&args(&reference).each_ref().map(|s| s.as_str()));
    assert_eq!(code, 0, "{e}");

    let out = d.join("out.exr");
    let mut a = args(&out).to_vec();
    a.extend(["--checkpoint".into(), "0.05".into()]);
    let mut child = Command::new(BIN).args(&a).stdin(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    // The first checkpoint says the render is under way: everything has been read.
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = Vec::new();
    loop {
        let line = lines.next().expect("the render ended before its first checkpoint").unwrap();
        seen.push(line.clone());
        if line.contains("checkpoint: wrote") {
            break;
        }
    }
    std::fs::remove_dir_all(&copy).unwrap();
    for line in lines {
        seen.push(line.unwrap());
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "{}", seen.join("\n"));
    assert!(read(&out) == read(&reference), "the frame changed when its inputs went away");
    let _ = std::fs::remove_dir_all(&d);
}

/// Under an address-space limit (a container's or a farm's `ulimit -v`) a frame or a map that
/// cannot fit is refused with its size and the memory left (exit 2), not found out by an
/// allocation that aborts the process; within the limit the same frame renders.
#[test]
fn an_address_space_limit_is_an_error_not_an_abort() {
    let d = tmpdir("ulimit");
    // 2 GB of address space; lightdepth and its libraries map a few hundred MB of it.
    let limit = "ulimit -v 2000000";
    // A 4096x2048 film with all passes needs well over 1.5 GB.
    let (code, e) = run_limited(limit, &["render", &scene(), "-o", "big.exr", "--size", "4096x2048", "-q"], &d);
    assert_eq!(code, Some(2), "{e}");
    assert!(e.contains("4096x2048") && e.contains("memory available"), "{e}");
    assert!(!d.join("big.exr").exists());

    // An 8192x8192 map of RGBA floats (depth 2 m in A) in a copy of the scenes: 1 GiB of
    // samples as read, 3 GiB with the map's own copy.
    let status = Command::new("cp").args(["-r", &format!("{ROOT}/scenes")]).arg(d.join("scenes")).status().unwrap();
    assert!(status.success());
    let map = d.join("scenes/maps/room.exr");
    exr::prelude::write_rgba_file(&map, 8192, 8192, |_, _| (0.5f32, 0.5f32, 0.5f32, 2.0f32)).unwrap();
    let scene_file = d.join("scenes/default.toml");
    let (code, e) = run_limited(
        limit,
        &["render", scene_file.to_str().unwrap(), "-o", "frame.exr", "--size", "32x18", "--spp", "1", "-q"],
        &d,
    );
    assert_eq!(code, Some(2), "{e}");
    assert!(e.contains("room.exr") && e.contains("8192x8192") && e.contains("memory available"), "{e}");
    assert!(!d.join("frame.exr").exists());

    // The default frame fits under the same limit.
    let (code, e) =
        run_limited(limit, &["render", &scene(), "-o", "small.exr", "--size", "64x36", "--spp", "1", "-q"], &d);
    assert_eq!(code, Some(0), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// An input that exists but cannot be read (no read permission): the scene file, a mesh, the
/// map, a texture. Each is exit 2 naming the file and "Permission denied", with nothing
/// written. Root reads any file whatever its mode, so as root the render runs as `nobody`
/// (`setpriv`); the test says so and is skipped only where neither works.
#[test]
fn an_unreadable_input_is_named_and_nothing_is_written() {
    let root = std::fs::metadata("/proc/self").map(|m| std::os::unix::fs::MetadataExt::uid(&m) == 0).unwrap_or(false);
    let setpriv = Path::new("/usr/bin/setpriv");
    if root && !setpriv.exists() {
        eprintln!("skipped: running as root without setpriv, so no file is unreadable");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let d = tmpdir("unreadable");
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
    let base = Path::new(ROOT).join("tests/fixtures/fuzz/base");
    let texture = Path::new(ROOT).join("scenes/textures");
    let cases = ["scene.toml", "cube.obj", "map.exr", "tex.png"];
    for (i, victim) in cases.iter().enumerate() {
        let dir = d.join(format!("case{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        for f in std::fs::read_dir(&base).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
        }
        // A textured material on the cube (it has texture coordinates).
        let png = std::fs::read_dir(&texture).ok().and_then(|mut r| {
            r.find_map(|e| {
                let p = e.ok()?.path();
                (p.extension()? == "png").then_some(p)
            })
        });
        let Some(png) = png else { panic!("no PNG texture in scenes/textures to test with") };
        std::fs::copy(png, dir.join("tex.png")).unwrap();
        let text = std::fs::read_to_string(dir.join("scene.toml")).unwrap();
        let text = format!("{text}\n[materials.textured]\ntype = \"diffuse\"\nalbedo_texture = \"tex.png\"\n");
        std::fs::write(dir.join("scene.toml"), text).unwrap();
        for f in std::fs::read_dir(&dir).unwrap() {
            std::fs::set_permissions(f.unwrap().path(), std::fs::Permissions::from_mode(0o644)).unwrap();
        }
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        std::fs::set_permissions(dir.join(victim), std::fs::Permissions::from_mode(0o000)).unwrap();
        let out = dir.join("out.exr");
        let scene_file = dir.join("scene.toml");
        let args =
            ["render", scene_file.to_str().unwrap(), "-o", out.to_str().unwrap(), "--size", "16x9", "--spp", "1"];
        let mut cmd = if root {
            let mut c = Command::new(setpriv);
            c.args(["--reuid=65534", "--regid=65534", "--clear-groups", BIN]);
            c
        } else {
            Command::new(BIN)
        };
        let o = cmd.args(args).stdin(Stdio::null()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{victim}: {err}");
        assert!(err.contains(victim) && err.contains("ermission denied"), "{victim}: {err}");
        assert!(!out.exists() && !out.with_extension("png").exists(), "{victim}: an output was written");
    }
    let _ = std::fs::remove_dir_all(&d);
}
