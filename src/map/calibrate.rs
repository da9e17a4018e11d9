//! Fitting a map's placement to the model: the rotation and origin that make the panorama's
//! pixels look at the model's points, from correspondences a user gives (a room corner seen at
//! pixel (412, 88) is the model's point (2, 1.6, 2.4)).
//!
//! The unknowns are the rotation `R` (of `LTW = origin + scale · R · U`, `U` the up convention,
//! which stays as the scene has it) and the origin; the scale does not change a direction, so
//! directions cannot fix it. The fit minimizes the squared angles between each pixel's direction
//! `R·U·d` and the direction from the origin to its point, `(P − o)/|P − o|`, by Levenberg–Marquardt
//! over a rotation vector (a small rotation composed onto the current one) and the origin,
//! started from the better of the scene's rotation and the rotation that best turns the pixels'
//! directions onto the points' as seen from the scene's origin (Horn's closed form). Six
//! unknowns take at least three points (two equations each), not on one line with the origin;
//! three fit exactly, so a fourth and more are what make the residual a check.

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3, Quat};

use super::transform::MapTransform;

/// One correspondence: a panorama pixel and the model point it shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    /// Column and row in the panorama, from its top-left pixel: a whole number is that pixel's
    /// centre (`u = (x + 0.5) / width`), fractions lie between centres.
    pub pixel: [f64; 2],
    /// The model's point, in world coordinates.
    pub point: DVec3,
    /// The line of the file it was read from (1-based; 0 when not from a file).
    pub line: usize,
}

/// Why correspondences cannot be read or fitted. Every message names the file and, for a bad
/// line, the line and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{}: cannot read the correspondences: {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error("{}:{line}: {message}", path.display())]
    Line { path: PathBuf, line: usize, message: String },
    #[error(
        "{}: {count} correspondence{} given: the rotation and the origin are six unknowns, and each point fixes two, so at least 3 points are needed (4 or more to check the fit)",
        path.display(),
        if *count == 1 { "" } else { "s" }
    )]
    TooFew { path: PathBuf, count: usize },
    #[error("{}: {message}", path.display())]
    Degenerate { path: PathBuf, message: String },
}

/// Read correspondences: one per line, five numbers separated by commas or blanks (`x, y, X, Y,
/// Z`: the panorama pixel, then the model point). `#` starts a comment; blank lines are skipped,
/// and so is a first line of column names (`x,y,X,Y,Z`).
pub fn read_correspondences(path: &Path) -> Result<Vec<Correspondence>, CalibrationError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CalibrationError::Read { path: path.to_path_buf(), message: e.to_string() })?;
    parse_correspondences(&text, path)
}

/// [`read_correspondences`] of text, as if it were the file `path` (for messages).
pub fn parse_correspondences(text: &str, path: &Path) -> Result<Vec<Correspondence>, CalibrationError> {
    let mut out = Vec::new();
    let mut first = true;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let fields: Vec<&str> = body.split(|c: char| c == ',' || c.is_whitespace()).filter(|f| !f.is_empty()).collect();
        let was_first = std::mem::replace(&mut first, false);
        if was_first && fields.iter().all(|f| f.parse::<f64>().is_err()) {
            continue;
        }
        let bad = |message: String| CalibrationError::Line { path: path.to_path_buf(), line, message };
        let expected = "expected 5 numbers: x, y of the panorama pixel, then X, Y, Z of the model point";
        if fields.len() != 5 {
            return Err(bad(format!("{expected}; the line has {} field(s): '{body}'", fields.len())));
        }
        let mut v = [0f64; 5];
        for (i, f) in fields.iter().enumerate() {
            v[i] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("field {} is '{f}', not a finite number ({expected})", i + 1)))?;
        }
        out.push(Correspondence { pixel: [v[0], v[1]], point: DVec3::new(v[2], v[3], v[4]), line });
    }
    Ok(out)
}

/// The fitted placement and how well it fits.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The scene's transform with the fitted rotation and origin (scale and up kept).
    pub transform: MapTransform,
    /// The fitted rotation as the scene file writes it: XYZ Euler degrees ([`euler_xyz_of`]).
    pub rotation_deg: DVec3,
    pub origin: DVec3,
    /// Per correspondence, the angle between its pixel and its point, in panorama pixels
    /// (2π / width radians to a pixel).
    pub residual_px: Vec<f64>,
    /// Root mean square of [`Fit::residual_px`].
    pub rms_px: f64,
}

/// Light-space direction of panorama position `pixel` in a `w × h` map (the map convention:
/// `u = 0.5` along +X, `v = 0` up), in `f64`.
pub fn pixel_direction(pixel: [f64; 2], w: usize, h: usize) -> DVec3 {
    let u = (pixel[0] + 0.5) / w as f64;
    let v = ((pixel[1] + 0.5) / h as f64).clamp(0.0, 1.0);
    let phi = (0.5 - u) * std::f64::consts::TAU;
    let theta = v * std::f64::consts::PI;
    DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

/// The panorama position (as [`Correspondence::pixel`]) at which a `w × h` map placed by
/// `transform` sees world point `p`: the inverse of [`pixel_direction`].
pub fn pixel_of_point(transform: &MapTransform, p: DVec3, w: usize, h: usize) -> [f64; 2] {
    let r = dquat(transform.light_to_world_rotation());
    let d = (r.inverse() * (p - transform.origin.as_dvec3())).normalize();
    let u = (0.5 - d.y.atan2(d.x) / std::f64::consts::TAU).rem_euclid(1.0);
    let v = d.z.clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
    [u * w as f64 - 0.5, v * h as f64 - 0.5]
}

fn dquat(q: Quat) -> DQuat {
    DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize()
}

/// XYZ Euler angles in degrees (`R = Rz·Ry·Rx`, the scene file's `rotation`) of a rotation: the
/// inverse of [`super::euler_xyz_deg`], with X = 0 at gimbal lock (Y = ±90°).
pub fn euler_xyz_of(q: DQuat) -> DVec3 {
    let m = DMat3::from_quat(q.normalize());
    // Column-major: m.col(j)[i] is row i, column j.
    let at = |i: usize, j: usize| m.col(j)[i];
    let sy = (-at(2, 0)).clamp(-1.0, 1.0);
    let y = sy.asin();
    let (x, z) = if sy.abs() < 1.0 - 1e-12 {
        (at(2, 1).atan2(at(2, 2)), at(1, 0).atan2(at(0, 0)))
    } else {
        (0.0, (-at(0, 1)).atan2(at(1, 1)))
    };
    DVec3::new(x, y, z) * (180.0 / std::f64::consts::PI)
}

/// The residuals (3 per point: the difference of unit directions, whose length is the angle to
/// first order) and their Jacobian rows (∂/∂ rotation vector, ∂/∂ origin) at rotation `r`
/// (`R`, applied to directions that hold `U` already) and origin `o`.
fn residuals(dirs: &[DVec3], pts: &[DVec3], r: DQuat, o: DVec3) -> (Vec<f64>, Vec<[f64; 6]>) {
    let mut res = Vec::with_capacity(3 * dirs.len());
    let mut jac = Vec::with_capacity(3 * dirs.len());
    for (d, p) in dirs.iter().zip(pts) {
        let a = r * *d;
        let q = *p - o;
        let dist = q.length().max(1e-12);
        let b = q / dist;
        // r = b − a; a(ω) = exp(ω)·a ≈ a + ω × a, so ∂r/∂ω = [a]×; ∂b/∂o = −(I − b bᵀ)/|P − o|.
        let e = b - a;
        for i in 0..3 {
            res.push(e[i]);
            let ax = [DVec3::new(0.0, -a.z, a.y), DVec3::new(a.z, 0.0, -a.x), DVec3::new(-a.y, a.x, 0.0)][i];
            let mut row = [0.0; 6];
            for j in 0..3 {
                row[j] = ax[j];
                let delta = if i == j { 1.0 } else { 0.0 };
                row[3 + j] = -(delta - b[i] * b[j]) / dist;
            }
            jac.push(row);
        }
    }
    (res, jac)
}

fn cost(dirs: &[DVec3], pts: &[DVec3], r: DQuat, o: DVec3) -> f64 {
    dirs.iter().zip(pts).map(|(d, p)| ((*p - o).normalize_or_zero() - r * *d).length_squared()).sum()
}

/// Solve the symmetric positive (semi)definite `a x = b` by Gaussian elimination with partial
/// pivoting; `None` when it is singular. (Index loops, as the algorithm is written.)
#[allow(clippy::needless_range_loop)]
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for c in 0..6 {
        let p = (c..6).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if !(a[p][c].abs() > 1e-300) {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..6 {
            let f = a[r][c] / a[c][c];
            for k in c..6 {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for c in (0..6).rev() {
        let s: f64 = (c + 1..6).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Eigenvalues and eigenvectors (columns) of a symmetric `n × n` matrix by cyclic Jacobi
/// rotations.
#[allow(clippy::needless_range_loop)]
fn jacobi_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..100 {
        let off: f64 = (0..N)
            .flat_map(|i| (0..N).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..N {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..N {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    (std::array::from_fn(|i| a[i][i]), v)
}

/// The rotation that best turns unit directions `a` onto unit directions `b` (Horn's
/// quaternion: the eigenvector of the largest eigenvalue of his 4 × 4 matrix).
fn best_rotation(a: &[DVec3], b: &[DVec3]) -> DQuat {
    let mut s = [[0.0; 3]; 3];
    for (x, y) in a.iter().zip(b) {
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += x[i] * y[j];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (vals, vecs) = jacobi_eigen(n);
    let k = (0..4).max_by(|&i, &j| vals[i].total_cmp(&vals[j])).unwrap_or(0);
    let q = DQuat::from_xyzw(vecs[1][k], vecs[2][k], vecs[3][k], vecs[0][k]);
    if q.length() > 0.5 { q.normalize() } else { DQuat::IDENTITY }
}

/// Levenberg–Marquardt from rotation `r` (`R`) and origin `o`; the final pair, its cost
/// and the normal matrix there.
fn refine(dirs: &[DVec3], pts: &[DVec3], mut r: DQuat, mut o: DVec3) -> (DQuat, DVec3, f64, [[f64; 6]; 6]) {
    let mut lambda = 1e-3;
    let mut c = cost(dirs, pts, r, o);
    let normal = |jac: &[[f64; 6]]| {
        let mut a = [[0.0; 6]; 6];
        for row in jac {
            for i in 0..6 {
                for j in 0..6 {
                    a[i][j] += row[i] * row[j];
                }
            }
        }
        a
    };
    for _ in 0..500 {
        let (res, jac) = residuals(dirs, pts, r, o);
        let a = normal(&jac);
        let mut g = [0.0; 6];
        for (row, e) in jac.iter().zip(&res) {
            for i in 0..6 {
                g[i] -= row[i] * e;
            }
        }
        let mut improved = false;
        let mut step = 0.0;
        while lambda < 1e12 {
            let mut damped = a;
            for (i, row) in damped.iter_mut().enumerate() {
                row[i] += lambda * a[i][i].max(1e-12);
            }
            let Some(x) = solve6(damped, g) else {
                lambda *= 10.0;
                continue;
            };
            let w = DVec3::new(x[0], x[1], x[2]);
            let r2 = (DQuat::from_scaled_axis(w) * r).normalize();
            let o2 = o + DVec3::new(x[3], x[4], x[5]);
            let c2 = cost(dirs, pts, r2, o2);
            if c2 < c {
                step = w.length() + DVec3::new(x[3], x[4], x[5]).length() / (1.0 + o.length());
                (r, o, c) = (r2, o2, c2);
                lambda = (lambda / 3.0).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        if !improved || step < 1e-14 || c < 1e-28 {
            break;
        }
    }
    let (_, jac) = residuals(dirs, pts, r, o);
    (r, o, c, normal(&jac))
}

/// Fit the rotation and origin of a `width × height` map to `points`, from the scene's
/// `initial` placement (its scale and up are kept). `path` names the file for messages.
pub fn fit(
    points: &[Correspondence],
    width: usize,
    height: usize,
    initial: &MapTransform,
    path: &Path,
) -> Result<Fit, CalibrationError> {
    let degenerate = |message: String| CalibrationError::Degenerate { path: path.to_path_buf(), message };
    if points.len() < 3 {
        return Err(CalibrationError::TooFew { path: path.to_path_buf(), count: points.len() });
    }
    for c in points {
        let [x, y] = c.pixel;
        if !(-0.5..width as f64 - 0.5).contains(&x) || !(-0.5..=height as f64 - 0.5).contains(&y) {
            return Err(CalibrationError::Line {
                path: path.to_path_buf(),
                line: c.line,
                message: format!(
                    "pixel ({x}, {y}) lies outside the {width}x{height} panorama: expected x in [-0.5, {}) and y in [-0.5, {}]",
                    width as f64 - 0.5,
                    height as f64 - 0.5
                ),
            });
        }
    }
    let up = dquat(initial.up.to_world());
    // Directions in the world frame before `R`: `U·d`.
    let dirs: Vec<DVec3> = points.iter().map(|c| up * pixel_direction(c.pixel, width, height)).collect();
    let pts: Vec<DVec3> = points.iter().map(|c| c.point).collect();
    let o0 = initial.origin.as_dvec3();
    if let Some(c) = points.iter().find(|c| (c.point - o0).length() < 1e-9) {
        return Err(CalibrationError::Line {
            path: path.to_path_buf(),
            line: c.line,
            message: format!("the model point {} is the map origin, which sees it in no direction", c.point),
        });
    }
    let r0 = dquat(initial.rotation);
    let seen: Vec<DVec3> = pts.iter().map(|p| (*p - o0).normalize()).collect();
    let horn = best_rotation(&dirs, &seen);
    let (r, o, _, normal) = [r0, horn]
        .into_iter()
        .map(|r| refine(&dirs, &pts, r, o0))
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .expect("two starts");
    // The normal matrix's conditioning, with each unknown scaled to its column: a singular one
    // is a fit the points do not determine (on one line with the origin, or all alike).
    let d: Vec<f64> = (0..6).map(|i| normal[i][i].max(1e-300).sqrt()).collect();
    let scaled: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| normal[i][j] / (d[i] * d[j])));
    let (vals, _) = jacobi_eigen(scaled);
    let (lo, hi) = vals.iter().fold((f64::MAX, 0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if !(lo > 1e-10 * hi) || !o.is_finite() {
        return Err(degenerate(format!(
            "the {} points do not determine both the rotation and the origin (they lie nearly on one line, or \
             repeat one another): give points spread over the room, such as corners of the floor and the ceiling",
            points.len()
        )));
    }
    let px_per_rad = width as f64 / std::f64::consts::TAU;
    let residual_px: Vec<f64> =
        dirs.iter().zip(&pts).map(|(d, p)| (r * *d).angle_between((*p - o).normalize()) * px_per_rad).collect();
    let rms_px = (residual_px.iter().map(|v| v * v).sum::<f64>() / residual_px.len() as f64).sqrt();
    // The directions already hold `U`: `r` is the scene's `R`.
    let rot = r.normalize();
    let transform = MapTransform {
        origin: o.as_vec3(),
        rotation: Quat::from_xyzw(rot.x as f32, rot.y as f32, rot.z as f32, rot.w as f32).normalize(),
        ..*initial
    };
    Ok(Fit { transform, rotation_deg: euler_xyz_of(rot), origin: o, residual_px, rms_px })
}

/// `v` as a scene file's vec3, to `digits` decimals.
pub fn toml_vec3(v: DVec3, digits: usize) -> String {
    let f = |x: f64| {
        let s = format!("{x:.digits$}");
        // No "-0.000".
        if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') { format!("{:.digits$}", 0.0) } else { s }
    };
    format!("[{}, {}, {}]", f(v.x), f(v.y), f(v.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::euler_xyz_deg;
    use glam::Vec3;

    #[test]
    fn euler_angles_round_trip() {
        for deg in
            [DVec3::new(10.0, -20.0, 30.0), DVec3::new(-170.0, 45.0, 95.0), DVec3::new(0.0, 0.0, -35.0), DVec3::ZERO]
        {
            let q = dquat(euler_xyz_deg(deg.as_vec3()));
            let back = euler_xyz_of(q);
            let q2 = dquat(euler_xyz_deg(back.as_vec3()));
            assert!(q.dot(q2).abs() > 1.0 - 1e-10, "{deg} -> {back}");
            assert!((back - deg).length() < 1e-3, "{deg} -> {back}");
        }
    }

    #[test]
    fn pixels_and_points_are_inverse() {
        let t = MapTransform::new(Vec3::new(0.4, 0.2, 1.5), Vec3::new(3.0, -2.0, 40.0), 1.0, crate::map::Up::Y);
        let p = DVec3::new(2.0, -1.6, 2.4);
        let px = pixel_of_point(&t, p, 1024, 512);
        let d = dquat(t.light_to_world_rotation()) * pixel_direction(px, 1024, 512);
        assert!(d.angle_between(p - t.origin.as_dvec3()) < 1e-9);
    }

    #[test]
    fn horn_finds_a_known_rotation() {
        let q = DQuat::from_scaled_axis(DVec3::new(0.3, -1.2, 2.0));
        let a: Vec<DVec3> =
            [DVec3::X, DVec3::Y, DVec3::new(0.3, 0.4, -0.8).normalize(), DVec3::new(-1.0, 0.2, 0.1).normalize()]
                .to_vec();
        let b: Vec<DVec3> = a.iter().map(|v| q * *v).collect();
        let r = best_rotation(&a, &b);
        assert!(r.dot(q).abs() > 1.0 - 1e-10, "{r:?} vs {q:?}");
    }

    #[test]
    fn bad_lines_name_the_line_and_what_was_expected() {
        let p = Path::new("points.csv");
        let ok = parse_correspondences("x,y,X,Y,Z\n# corners\n10, 20, 1, 2, 3\n\n11 21 1 2 3 # the lamp\n", p).unwrap();
        assert_eq!(ok.len(), 2);
        assert_eq!((ok[0].line, ok[1].line), (3, 5));
        let e = parse_correspondences("10, 20, 1, 2, 3\n10, 20, 1, 2\n", p).unwrap_err().to_string();
        assert!(e.starts_with("points.csv:2: expected 5 numbers") && e.contains("4 field"), "{e}");
        let e = parse_correspondences("10, 20, 1, 2, 3\n10, 20, one, 2, 3\n", p).unwrap_err().to_string();
        assert!(e.starts_with("points.csv:2: field 3 is 'one'"), "{e}");
        let e = parse_correspondences("10, 20, 1, 2, nan\n", p).unwrap_err().to_string();
        assert!(e.starts_with("points.csv:1: field 5"), "{e}");
    }
}
