//! Frames of a shot on the command line: `--frames 1-240x2` and `--frame N`, and the numbered
//! output names (`shot.####.exr`) they write.

use std::path::{Path, PathBuf};

use crate::scene::animation::MAX_FRAME;

/// `FIRST-LAST` or `FIRST-LASTxSTEP` (or a single `N`), inclusive; negative frames as in
/// `-10--1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct FrameRange {
    pub(crate) first: i64,
    pub(crate) last: i64,
    pub(crate) step: i64,
}

impl FrameRange {
    pub(crate) fn frames(&self) -> impl Iterator<Item = i64> + use<> {
        (self.first..=self.last).step_by(self.step as usize)
    }
}

fn frame_number(s: &str, whole: &str) -> Result<i64, String> {
    match s.trim().parse::<i64>() {
        Ok(f) if f.abs() <= MAX_FRAME => Ok(f),
        _ => Err(format!("frame '{s}' in '{whole}': expected a whole frame number within ±{MAX_FRAME}")),
    }
}

/// Parse a `--frames` value.
pub(crate) fn parse_frame_range(s: &str) -> Result<FrameRange, String> {
    let (range, step) = match s.split_once('x') {
        Some((r, st)) => match st.trim().parse::<i64>() {
            Ok(n) if n >= 1 && n <= MAX_FRAME => (r, n),
            _ => return Err(format!("step '{st}' in '{s}': expected a whole number >= 1")),
        },
        None => (s, 1),
    };
    // The dash between the frames is the first one after a digit (`-5--1`, `3-7`).
    let bytes = range.as_bytes();
    let dash = (1..bytes.len()).find(|&i| bytes[i] == b'-' && bytes[i - 1].is_ascii_digit());
    let (first, last) = match dash {
        Some(i) => (frame_number(&range[..i], s)?, frame_number(&range[i + 1..], s)?),
        None => {
            let f = frame_number(range, s)?;
            (f, f)
        }
    };
    if last < first {
        return Err(format!("frames '{s}': the last frame {last} comes before the first {first}"));
    }
    Ok(FrameRange { first, last, step })
}

/// Parse a `--frame` value.
pub(crate) fn parse_frame(s: &str) -> Result<i64, String> {
    frame_number(s, s)
}

/// The run of `#` in an output's file name, as (start, length) in the name; an error for more
/// than one run (which would be ambiguous).
fn hash_run(name: &str) -> Result<Option<(usize, usize)>, String> {
    let mut runs = name.match_indices('#').map(|(i, _)| i).collect::<Vec<_>>();
    let Some(&start) = runs.first() else { return Ok(None) };
    runs.dedup_by(|b, a| *b == *a + 1);
    let len = name[start..].chars().take_while(|&c| c == '#').count();
    if name[start + len..].contains('#') {
        return Err(format!("'{name}' has more than one run of '#': give one, as in shot.####.exr"));
    }
    Ok(Some((start, len)))
}

/// Does `output`'s file name have a `#` run for the frame number?
pub(crate) fn has_frame_number(output: &Path) -> Result<bool, String> {
    let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(hash_run(&name)?.is_some())
}

/// `output` with its `#` run replaced by `frame`, zero-padded to the run's length (`####` and
/// frame 7: `0007`; a negative frame keeps its sign before the digits, as Nuke writes it).
/// Without a run, `output` itself.
pub(crate) fn frame_path(output: &Path, frame: i64) -> Result<PathBuf, String> {
    let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let Some((start, len)) = hash_run(&name)? else { return Ok(output.to_path_buf()) };
    let digits = if frame < 0 { format!("-{:0len$}", -frame, len = len) } else { format!("{frame:0len$}") };
    Ok(output.with_file_name(format!("{}{digits}{}", &name[..start], &name[start + len..])))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse() {
        let r = |s| parse_frame_range(s).unwrap();
        assert_eq!(r("1-240").frames().count(), 240);
        assert_eq!(r("1-10x3").frames().collect::<Vec<_>>(), vec![1, 4, 7, 10]);
        assert_eq!(r("5").frames().collect::<Vec<_>>(), vec![5]);
        assert_eq!(r("-3--1").frames().collect::<Vec<_>>(), vec![-3, -2, -1]);
        assert_eq!(r("-2-1").frames().collect::<Vec<_>>(), vec![-2, -1, 0, 1]);
        for bad in ["", "a-3", "3-1", "1-5x0", "1-5x", "1-99999999999", "1-2-3"] {
            assert!(parse_frame_range(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn hashes_become_padded_frames() {
        let p = |o: &str, f| frame_path(Path::new(o), f).unwrap().display().to_string();
        assert_eq!(p("out/shot.####.exr", 7), "out/shot.0007.exr");
        assert_eq!(p("out/shot.#.exr", 1234), "out/shot.1234.exr");
        assert_eq!(p("out/shot_##.exr", -3), "out/shot_-03.exr");
        assert_eq!(p("out/still.exr", 3), "out/still.exr");
        // A '#' in a folder name is left alone.
        assert_eq!(p("out#1/s.##.exr", 2), "out#1/s.02.exr");
        assert!(frame_path(Path::new("a.##.#.exr"), 1).is_err());
    }
}
