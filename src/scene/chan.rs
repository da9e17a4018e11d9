//! Nuke `.chan` camera tracks: the format Nuke, Blender, SynthEyes and 3DEqualizer exchange
//! tracked cameras in.
//!
//! One line per frame, numbers separated by white space: `frame tx ty tz rx ry rz [vfov]`. The
//! translation is the camera's position; the rotation, Euler angles in degrees applied in the
//! order [`RotationOrder`] names about the fixed world axes, turns the camera, which looks along
//! its −Z with +Y up (Nuke's camera and Blender's); the optional eighth column is the vertical
//! field of view in degrees. The file's world is Y-up (Nuke's; Blender's exporter turns its Z-up
//! world into it); a Z-up scene (`chan_up = "+Z"`) turns it back by +90° about X. Blank lines
//! and lines starting with `#` are skipped. Between the frames written the track is interpolated
//! linearly (positions) and by slerp (rotations); before the first and after the last it holds.

use std::path::Path;

use glam::{Quat, Vec3};

use super::track::{Interpolation, MAX_FRAME, Track};
use crate::core::plain::quote;

/// The order in which a `.chan` line's three rotations are applied, about the fixed world axes:
/// `"zxy"` (Nuke's default for cameras) turns about Z first, then X, then Y, so the rotation is
/// `Ry · Rx · Rz` on column vectors; `"xyz"` is `Rz · Ry · Rx` (Blender's default Euler order).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RotationOrder([usize; 3]);

impl RotationOrder {
    /// Nuke's default camera order.
    pub const ZXY: RotationOrder = RotationOrder([2, 0, 1]);

    /// The rotation that `degrees` (about X, Y and Z) give in this order.
    pub fn rotation(self, degrees: Vec3) -> Quat {
        let r = degrees * (std::f32::consts::PI / 180.0);
        let about = |axis: usize| match axis {
            0 => Quat::from_rotation_x(r.x),
            1 => Quat::from_rotation_y(r.y),
            _ => Quat::from_rotation_z(r.z),
        };
        let [a, b, c] = self.0;
        (about(c) * about(b) * about(a)).normalize()
    }
}

impl std::str::FromStr for RotationOrder {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad =
            || format!("rotation order '{s}': expected three different axes, one of xyz, xzy, yxz, yzx, zxy, zyx");
        let axes: Vec<usize> = s
            .to_ascii_lowercase()
            .chars()
            .map(|c| match c {
                'x' => Ok(0),
                'y' => Ok(1),
                'z' => Ok(2),
                _ => Err(bad()),
            })
            .collect::<Result<_, _>>()?;
        match axes[..] {
            [a, b, c] if a != b && b != c && a != c => Ok(RotationOrder([a, b, c])),
            _ => Err(bad()),
        }
    }
}

/// A camera track read from a `.chan` file, in the scene's axes.
#[derive(Clone, Debug, PartialEq)]
pub struct ChanTrack {
    pub position: Track<Vec3>,
    /// Camera (looking along −Z, +Y up) → world.
    pub orientation: Track<Quat>,
    /// Vertical field of view in degrees, when the file has the eighth column.
    pub vfov: Option<Track<f32>>,
}

/// The most lines a `.chan` file may have: a million frames, over eleven hours at 24 fps.
pub const MAX_LINES: usize = 1_000_000;

/// Parse `text` (the file `file`, for messages); `z_up` turns the file's Y-up world into a
/// Z-up scene. An error is `LINE: message` (1-based).
pub fn parse(text: &str, order: RotationOrder, z_up: bool) -> Result<ChanTrack, (usize, String)> {
    let to_scene = if z_up { Quat::from_rotation_x(std::f32::consts::FRAC_PI_2) } else { Quat::IDENTITY };
    let mut rows: Vec<(f64, Vec3, Quat, Option<f32>)> = Vec::new();
    let mut columns = None;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if rows.len() == MAX_LINES {
            return Err((n, format!("more than {MAX_LINES} frames")));
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if !(fields.len() == 7 || fields.len() == 8) {
            return Err((
                n,
                format!(
                    "{} values in '{}': expected 7 (frame tx ty tz rx ry rz) or 8 (and the vertical field of view)",
                    fields.len(),
                    quote(line, 80)
                ),
            ));
        }
        if *columns.get_or_insert(fields.len()) != fields.len() {
            return Err((
                n,
                format!(
                    "{} values where the lines before have {}: every line needs the same columns",
                    fields.len(),
                    columns.unwrap()
                ),
            ));
        }
        let mut v = [0f64; 8];
        for (k, f) in fields.iter().enumerate() {
            match f.parse::<f64>() {
                Ok(x) if x.is_finite() => v[k] = x,
                _ => {
                    let name = ["frame", "tx", "ty", "tz", "rx", "ry", "rz", "vfov"][k];
                    return Err((n, format!("{name} '{}' is not a finite number", quote(f, 40))));
                }
            }
        }
        let frame = v[0];
        if frame.abs() > MAX_FRAME as f64 {
            return Err((n, format!("frame {frame}: expected a frame within ±{}", MAX_FRAME)));
        }
        if let Some(&(last, ..)) = rows.last() {
            if frame == last {
                return Err((n, format!("frame {frame} is given twice")));
            }
            if frame < last {
                return Err((n, format!("frame {frame} comes after frame {last}: frames must increase")));
            }
        }
        let p = Vec3::new(v[1] as f32, v[2] as f32, v[3] as f32);
        let q = order.rotation(Vec3::new(v[4] as f32, v[5] as f32, v[6] as f32));
        if !p.is_finite() {
            return Err((n, format!("position {p} does not fit 32-bit floats")));
        }
        let vfov = match fields.len() {
            8 => {
                let f = v[7] as f32;
                if !(f > 0.0 && f < 180.0) {
                    return Err((n, format!("vfov {f}: expected a vertical field of view in degrees in (0, 180)")));
                }
                Some(f)
            }
            _ => None,
        };
        rows.push((frame, to_scene * p, (to_scene * q).normalize(), vfov));
    }
    if rows.is_empty() {
        return Err((0, "no frames: expected lines of 'frame tx ty tz rx ry rz [vfov]'".into()));
    }
    let lin = Interpolation::Linear;
    Ok(ChanTrack {
        position: Track::new(rows.iter().map(|r| (r.0, r.1)).collect(), lin),
        orientation: Track::new(rows.iter().map(|r| (r.0, r.2)).collect(), lin),
        vfov: rows[0].3.is_some().then(|| Track::new(rows.iter().map(|r| (r.0, r.3.unwrap())).collect(), lin)),
    })
}

/// Read and parse the file at `path`: an error names the file and the line.
pub fn load(path: &Path, order: RotationOrder, z_up: bool) -> Result<ChanTrack, String> {
    let text = std::fs::read(path)
        .map_err(|e| format!("{}: {}", path.display(), crate::core::file_check::plain_io_error(&e)))?;
    let text = String::from_utf8(text)
        .map_err(|_| format!("{}: not a text file (a .chan file is lines of numbers)", path.display()))?;
    parse(&text, order, z_up).map_err(|(line, m)| match line {
        0 => format!("{}: {m}", path.display()),
        _ => format!("{}:{line}: {m}", path.display()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_compose_about_fixed_axes() {
        let xyz: RotationOrder = "xyz".parse().unwrap();
        let d = Vec3::new(10.0, 20.0, 30.0);
        let r = d * (std::f32::consts::PI / 180.0);
        let want = Quat::from_rotation_z(r.z) * Quat::from_rotation_y(r.y) * Quat::from_rotation_x(r.x);
        assert!(xyz.rotation(d).abs_diff_eq(want, 1e-6));
        let zxy = RotationOrder::ZXY.rotation(d);
        let want = Quat::from_rotation_y(r.y) * Quat::from_rotation_x(r.x) * Quat::from_rotation_z(r.z);
        assert!(zxy.abs_diff_eq(want, 1e-6));
        assert!("xxy".parse::<RotationOrder>().is_err());
        assert!("xy".parse::<RotationOrder>().is_err());
    }

    #[test]
    fn y_up_file_into_z_up_scene() {
        // A camera 2 up (Y) and 5 back (+Z) in the file, unrotated: looking along −Z (towards
        // −Z of the file). In a Z-up scene it is 2 up (Z) and 5 towards −Y, looking along +Y.
        let t = parse("1 0 2 5 0 0 0\n", RotationOrder::ZXY, true).unwrap();
        assert!((t.position.at(1.0) - Vec3::new(0.0, -5.0, 2.0)).length() < 1e-6);
        let q = t.orientation.rotation_at(1.0);
        assert!((q * Vec3::NEG_Z - Vec3::Y).length() < 1e-6);
        assert!((q * Vec3::Y - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn bad_lines_name_their_line() {
        let e = |s: &str| parse(s, RotationOrder::ZXY, false).unwrap_err();
        assert_eq!(e("1 0 0 0 0 0 0\n2 0 0 0 0 0\n").0, 2);
        assert!(e("1 0 0 0 0 0 0\n1 0 0 0 0 0 0\n").1.contains("twice"));
        assert!(e("2 0 0 0 0 0 0\n1 0 0 0 0 0 0\n").1.contains("must increase"));
        assert!(e("1 0 0 nan 0 0 0\n").1.contains("tz"));
        assert!(e("1 0 0 0 0 0 0 40\n2 0 0 0 0 0 0\n").1.contains("same columns"));
        assert!(e("1 0 0 0 0 0 0 190\n").1.contains("vfov"));
        assert_eq!(e("# nothing\n\n").0, 0);
    }
}
