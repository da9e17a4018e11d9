//! `lightdepth farm`: a shot as jobs for a render farm: a Slurm job array per tile (a task per
//! frame) and a dependent array that stitches each frame's tiles as soon as they are done, and
//! the same shot as an Open Job Description template (the job format AWS Deadline Cloud runs).
//!
//! The job folder holds everything a farm needs and nothing that depends on this machine's
//! state: `render.sbatch` (its argument is the tile), `stitch.sbatch`, `submit.sh` (which
//! submits them in order and prints the job ids), `shot.openjd.yaml`, and the tiles' and the
//! logs' folders. Every task is a plain `lightdepth render --frame N --tiles CxR --tile I`, so a
//! task rerun on another node gives the same tile, byte for byte, and `--skip-existing` makes
//! a requeued task keep a tile that is already complete. The exit codes are lightdepth's own.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use crate::cli::args::*;
use crate::cli::frames::{FrameRange, frame_path, has_frame_number, parse_frame_range};
use crate::cli::{BadInput, Outcome, load_scene};
use crate::output::atomic;
use crate::say;
use crate::scene::Lighting;

#[derive(Args)]
pub(crate) struct FarmArgs {
    /// The scene file (TOML).
    pub(crate) scene: PathBuf,
    /// The frames: FIRST-LAST, FIRST-LASTxSTEP, or "scene" for the scene's [animation] frames.
    #[arg(long, value_name = "FIRST-LAST[xSTEP]|scene", allow_hyphen_values = true)]
    pub(crate) frames: String,
    /// The frames' EXRs, with a run of '#' for the frame number (out/shot.####.exr); PNG
    /// previews are written beside them.
    #[arg(short, long, value_parser = parse_exr_path)]
    pub(crate) output: PathBuf,
    /// Cut every frame into COLSxROWS tiles, each its own task, stitched by a dependent task per
    /// frame (default 1x1: a task per frame, no stitching).
    #[arg(long, value_name = "COLSxROWS", value_parser = parse_tiles, default_value = "1x1")]
    pub(crate) tiles: (u32, u32),
    /// Where the job's scripts, tiles and logs go (default: beside the output, NAME.farm).
    #[arg(long, value_name = "DIR")]
    pub(crate) job_dir: Option<PathBuf>,
    /// The job's name on the farm (default: the scene file's name).
    #[arg(long)]
    pub(crate) name: Option<String>,
    /// Slurm partition to submit to (default: the cluster's default).
    #[arg(long)]
    pub(crate) partition: Option<String>,
    /// CPUs per task (Slurm's --cpus-per-task; the render uses as many threads).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub(crate) cpus: u32,
    /// Submit the job with `sbatch` once it is written.
    #[arg(long)]
    pub(crate) submit: bool,
    /// With --submit: wait until the last frame is done; exit 3 if a task failed.
    #[arg(long, requires = "submit")]
    pub(crate) wait: bool,
    // Render options passed on to every task.
    /// Samples per pixel (overrides the scene's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=crate::scene::MAX_SPP as i64))]
    pub(crate) spp: Option<u32>,
    /// Frame size (overrides the scene's), e.g. 1920x1080.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub(crate) size: Option<(u32, u32)>,
    /// Camera name from the scene file (default: the first).
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// Lighting mode (overrides the scene's).
    #[arg(long, value_name = "MODE", value_parser = parse_lighting)]
    pub(crate) lighting: Option<Lighting>,
    /// Sampler seed (overrides the scene's; each frame mixes it with its number).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
}

/// `s` as one word for a POSIX shell.
fn sh(s: &str) -> String {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"/._-,=+:@%".contains(&b)) {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn sh_path(p: &Path) -> String {
    sh(&p.display().to_string())
}

/// `s` as a YAML double-quoted string (OpenJD's format strings inside are left as they are).
fn yaml(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// The most tasks in one Slurm job array: Slurm's default `MaxArraySize` is 1001 (indices 0 to
/// 1000).
pub(crate) const MAX_ARRAY: usize = 1000;

pub(crate) fn run(a: FarmArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    let range = match a.frames.as_str() {
        "scene" => match scene.animation.frames {
            Some((first, last)) => FrameRange { first, last, step: 1 },
            None => {
                return Err(BadInput(format!(
                    "--frames scene: {} has no [animation] frames and no keys to take them from",
                    a.scene.display()
                ))
                .into());
            }
        },
        r => parse_frame_range(r).map_err(|e| BadInput(format!("--frames {r}: {e}")))?,
    };
    let frames: Vec<i64> = range.frames().collect();
    if frames.len() > MAX_ARRAY {
        return Err(BadInput(format!(
            "--frames {}: {} frames; a Slurm job array holds at most {MAX_ARRAY} tasks by default: submit the shot in parts",
            a.frames,
            frames.len()
        ))
        .into());
    }
    if !has_frame_number(&a.output).map_err(BadInput)? {
        return Err(BadInput(format!(
            "-o {}: needs a run of '#' for the frame number, e.g. {}",
            a.output.display(),
            a.output.with_extension("####.exr").display()
        ))
        .into());
    }
    if let Some(c) = &a.camera {
        scene.camera(Some(c))?;
    }
    let (width, height) = a.size.unwrap_or((scene.settings.width, scene.settings.height));
    let (cols, rows) = a.tiles;
    let tiles = cols * rows;
    for i in 0..tiles {
        crate::cli::render::tile_region(width, height, a.tiles, i).map_err(BadInput)?;
    }
    if tiles > 1 && scene.settings.denoise {
        return Err(BadInput(format!(
            "--tiles {cols}x{rows}: {} has denoise = true, and a tile denoised alone would not match its neighbours: \
             farm it with --tiles 1x1, or set denoise = false and denoise the stitched frames (stitch --denoise)",
            a.scene.display()
        ))
        .into());
    }
    let abs = |p: &Path| std::path::absolute(p).with_context(|| format!("cannot resolve {}", p.display()));
    let scene_path = abs(&a.scene)?;
    let output = abs(&a.output)?;
    let stem = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let base = stem.split('#').next().unwrap_or("shot").trim_end_matches(['.', '_', '-']).to_string();
    let base = if base.is_empty() { "shot".to_string() } else { base };
    let dir = match &a.job_dir {
        Some(d) => abs(d)?,
        None => output.with_file_name(format!("{base}.farm")),
    };
    let name = a
        .name
        .clone()
        .unwrap_or_else(|| a.scene.file_stem().map_or("lightdepth".to_string(), |s| s.to_string_lossy().into_owned()));
    let exe = std::env::current_exe().context("cannot find the lightdepth executable's path")?;

    // Every task's render options, as words.
    let mut opts: Vec<String> = Vec::new();
    if let Some(s) = a.spp {
        opts.extend(["--spp".into(), s.to_string()]);
    }
    opts.extend(["--size".into(), format!("{width}x{height}")]);
    if let Some(c) = &a.camera {
        opts.extend(["--camera".into(), c.clone()]);
    }
    if let Some(l) = a.lighting {
        opts.extend(["--lighting".into(), l.to_string()]);
    }
    if let Some(s) = a.seed {
        opts.extend(["--seed".into(), s.to_string()]);
    }
    let tiled = tiles > 1;
    let tile_out = |t: &str| dir.join("tiles").join(format!("tile{t}")).join(&stem);

    for sub in ["logs", "tiles"] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("cannot create the job folder {}", dir.join(sub).display()))?;
    }
    if let Some(parent) = output.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    atomic::check_writable(&frame_path(&output, frames[0]).map_err(BadInput)?)?;

    let frame_list = frames.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(" ");
    let words = |v: &[String]| v.iter().map(|w| sh(w)).collect::<Vec<_>>().join(" ");
    let header = |job: &str, what: &str, log: &str| {
        let mut h = String::from("#!/usr/bin/env bash\n");
        let _ = writeln!(h, "# {what} Written by `lightdepth farm`; submitted by submit.sh.");
        let _ = writeln!(h, "#SBATCH --job-name={}", sh(&format!("{name}-{job}")));
        let _ = writeln!(h, "#SBATCH --output={}", sh_path(&dir.join("logs").join(log)));
        let _ = writeln!(h, "#SBATCH --cpus-per-task={}", a.cpus);
        if let Some(p) = &a.partition {
            let _ = writeln!(h, "#SBATCH --partition={}", sh(p));
        }
        h.push_str("set -euo pipefail\n");
        let _ = writeln!(h, "frames=({frame_list})");
        h.push_str("frame=${frames[$SLURM_ARRAY_TASK_ID]}\n");
        h
    };
    // The render tasks: one array per tile, a task per frame (index into `frames`).
    let mut render = header(
        "render",
        "Render tasks: task K renders frame frames[K]; the argument is the tile.",
        "render-%x-%A_%a.log",
    );
    let target =
        if tiled { format!("{}/tile$tile/{}", sh_path(&dir.join("tiles")), sh(&stem)) } else { sh_path(&output) };
    let _ = writeln!(render, "tile=${{1:?the tile number}}");
    let _ = writeln!(
        render,
        "exec {} render {} --frame \"$frame\"{} -o {target} --skip-existing --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" {}",
        sh_path(&exe),
        sh_path(&scene_path),
        if tiled { format!(" --tiles {cols}x{rows} --tile \"$tile\"") } else { String::new() },
        words(&opts)
    );
    let parts: Vec<String> = (0..tiles).map(|t| sh_path(&tile_out(&t.to_string()))).collect();
    let mut stitch = header("stitch", "Stitch tasks: task K joins the tiles of frame frames[K].", "stitch-%A_%a.log");
    let _ = writeln!(
        stitch,
        "exec {} stitch --frame \"$frame\" {} -o {}",
        sh_path(&exe),
        parts.join(" "),
        sh_path(&output)
    );
    // Submission: the render arrays, then the stitch array after the corresponding task of
    // every tile's array (aftercorr), cancelled if one of them fails.
    let last = frames.len() - 1;
    let mut submit = String::from("#!/usr/bin/env bash\n");
    let _ = writeln!(
        submit,
        "# Submit the shot to Slurm: {} frame{} of {name}{}. Prints the job ids; with --wait, waits for the last task\n# and exits with the job's status. Written by `lightdepth farm`.",
        frames.len(),
        if frames.len() == 1 { "" } else { "s" },
        if tiled { format!(", {cols}x{rows} tiles each") } else { String::new() }
    );
    submit.push_str("set -euo pipefail\nwait_flag=()\n[ \"${1:-}\" = --wait ] && wait_flag=(--wait)\n");
    let _ = writeln!(submit, "cd {}", sh_path(&dir));
    let array = format!("--array=0-{last}");
    if tiled {
        submit.push_str("ids=()\n");
        let _ = writeln!(submit, "for tile in $(seq 0 {}); do", tiles - 1);
        let _ = writeln!(submit, "  ids+=(\"$(sbatch --parsable {array} render.sbatch \"$tile\")\")");
        submit.push_str("  echo \"render tile $tile: job ${ids[-1]}\"\n");
        submit.push_str("done\n");
        submit.push_str("deps=$(IFS=:; echo \"${ids[*]}\")\n");
        let _ = writeln!(
            submit,
            "stitch=$(sbatch --parsable {array} --dependency=aftercorr:\"$deps\" --kill-on-invalid-dep=yes \"${{wait_flag[@]}}\" stitch.sbatch) || status=$?\nstitch=${{stitch%%$'\\n'*}}\necho \"stitch: job $stitch\""
        );
    } else {
        let _ = writeln!(
            submit,
            "job=$(sbatch --parsable {array} \"${{wait_flag[@]}}\" render.sbatch 0) || status=$?\necho \"render: job ${{job%%$'\\n'*}}\""
        );
    }

    // Waited for: a task that failed cancels its frame's stitch, which `sbatch --wait` does not
    // count as a failure; every frame's files must be there.
    let outs: Vec<String> = frames
        .iter()
        .map(|&f| frame_path(&output, f).map(|p| sh_path(&p)))
        .collect::<Result<_, _>>()
        .map_err(BadInput)?;
    let _ = writeln!(
        submit,
        "if [ ${{#wait_flag[@]}} -gt 0 ]; then\n  missing=0\n  for f in {}; do\n    [ -f \"$f\" ] && [ -f \"${{f%.exr}}.png\" ] || {{ echo \"not written: $f\" >&2; missing=$((missing + 1)); }}\n  done\n  if [ \"$missing\" -gt 0 ]; then\n    echo \"the job failed: $missing of {} frames not written; the tasks' logs are in {}\" >&2\n    exit \"${{status:-1}}\"\n  fi\nfi\nexit \"${{status:-0}}\"",
        outs.join(" "),
        frames.len(),
        sh_path(&dir.join("logs"))
    );

    // The same shot as an Open Job Description template.
    let mut jd = String::new();
    let _ = writeln!(jd, "# {name}: an Open Job Description template written by `lightdepth farm`.");
    let _ = writeln!(jd, "# Run it locally with `openjd run shot.openjd.yaml`, or submit it to Deadline Cloud.");
    jd.push_str("specificationVersion: jobtemplate-2023-09\n");
    let _ = writeln!(jd, "name: {}", yaml(&name));
    jd.push_str("steps:\n- name: Render\n  parameterSpace:\n    taskParameterDefinitions:\n");
    let _ = writeln!(jd, "    - name: Frame\n      type: INT\n      range: {}", yaml(&openjd_range(&range)));
    if tiled {
        let _ = writeln!(jd, "    - name: Tile\n      type: INT\n      range: \"0-{}\"", tiles - 1);
    }
    let mut args =
        vec!["render".to_string(), scene_path.display().to_string(), "--frame".into(), "{{Task.Param.Frame}}".into()];
    if tiled {
        args.extend(["--tiles".into(), format!("{cols}x{rows}"), "--tile".into(), "{{Task.Param.Tile}}".into()]);
        args.extend(["-o".into(), format!("{}/tile{{{{Task.Param.Tile}}}}/{stem}", dir.join("tiles").display())]);
    } else {
        args.extend(["-o".into(), output.display().to_string()]);
    }
    args.extend(["--skip-existing".into(), "--threads".into(), a.cpus.to_string()]);
    args.extend(opts.iter().cloned());
    let list = |v: &[String]| v.iter().map(|w| yaml(w)).collect::<Vec<_>>().join(", ");
    let _ = writeln!(
        jd,
        "  script:\n    actions:\n      onRun:\n        command: {}\n        args: [{}]",
        yaml(&exe.display().to_string()),
        list(&args)
    );
    if tiled {
        let mut sargs = vec!["stitch".to_string(), "--frame".into(), "{{Task.Param.Frame}}".into()];
        sargs.extend((0..tiles).map(|t| tile_out(&t.to_string()).display().to_string()));
        sargs.extend(["-o".into(), output.display().to_string()]);
        jd.push_str("- name: Stitch\n  dependencies:\n  - dependsOn: Render\n  parameterSpace:\n    taskParameterDefinitions:\n");
        let _ = writeln!(jd, "    - name: Frame\n      type: INT\n      range: {}", yaml(&openjd_range(&range)));
        let _ = writeln!(
            jd,
            "  script:\n    actions:\n      onRun:\n        command: {}\n        args: [{}]",
            yaml(&exe.display().to_string()),
            list(&sargs)
        );
    }

    use std::os::unix::fs::PermissionsExt;
    let files = [
        ("render.sbatch", render, 0o755),
        ("stitch.sbatch", stitch, 0o755),
        ("submit.sh", submit, 0o755),
        ("shot.openjd.yaml", jd, 0o644),
    ];
    for (file, text, mode) in &files {
        if *file == "stitch.sbatch" && !tiled {
            let _ = std::fs::remove_file(dir.join(file));
            continue;
        }
        let path = dir.join(file);
        atomic::write_atomically(&path, |tmp| {
            std::fs::write(tmp, text).map_err(|e| e.to_string())?;
            std::fs::set_permissions(tmp, std::fs::Permissions::from_mode(*mode)).map_err(|e| e.to_string())
        })?;
    }
    say!(
        "lightdepth: wrote the farm job for {} frame{} ({}x{} tile{} each) in {}: submit.sh (Slurm), shot.openjd.yaml (Open Job Description)",
        frames.len(),
        if frames.len() == 1 { "" } else { "s" },
        cols,
        rows,
        if tiles == 1 { "" } else { "s" },
        dir.display()
    );
    if !a.submit {
        return Ok(Outcome::Done);
    }
    let mut cmd = std::process::Command::new("bash");
    cmd.arg(dir.join("submit.sh"));
    if a.wait {
        cmd.arg("--wait");
    }
    let status = cmd.status().context("cannot run submit.sh (is bash there?)")?;
    if !status.success() {
        anyhow::bail!(
            "the farm job failed or could not be submitted (submit.sh exited with {}); the tasks' logs are in {}",
            status.code().map_or("a signal".to_string(), |c| c.to_string()),
            dir.join("logs").display()
        );
    }
    Ok(Outcome::Done)
}

/// A frame range in OpenJD's range syntax: `1-24`, `1-24:2`, `7`.
fn openjd_range(r: &FrameRange) -> String {
    let last = r.first + (r.last - r.first) / r.step * r.step;
    match (r.first == last, r.step) {
        (true, _) => r.first.to_string(),
        (false, 1) => format!("{}-{last}", r.first),
        (false, s) => format!("{}-{last}:{s}", r.first),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_words_survive_quoting() {
        assert_eq!(sh("out/shot.####.exr"), "'out/shot.####.exr'");
        assert_eq!(sh("a b"), "'a b'");
        assert_eq!(sh("it's"), r"'it'\''s'");
        assert_eq!(sh("plain/path-1.exr"), "plain/path-1.exr");
        assert_eq!(sh(""), "''");
    }

    #[test]
    fn openjd_ranges() {
        let r = |first, last, step| openjd_range(&FrameRange { first, last, step });
        assert_eq!(r(1, 24, 1), "1-24");
        assert_eq!(r(1, 24, 2), "1-23:2");
        assert_eq!(r(5, 5, 1), "5");
        assert_eq!(r(-3, 3, 3), "-3-3:3");
    }
}
