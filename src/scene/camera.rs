//! Cameras: turn a film position into a primary ray.
//!
//! Film coordinates are `[0, 1)²` with `(0, 0)` at the top-left corner of the image. Three
//! projections, each placeable anywhere in the world:
//! * **perspective** — pinhole, or a thin lens with depth of field; the field of view given as
//!   an angle (vertical or horizontal) or as a focal length on a film back, as camera-matching
//!   tools export it;
//! * **equirect** — full 360°×180° panorama in the convention of [`crate::map::equirect`] (so
//!   an equirect camera with the map's orientation at the map origin reproduces the map pixel for
//!   pixel), optionally omni-directional stereo (ODS) for VR-360: each eye's rays start on a
//!   horizontal circle of the interocular distance, tangent to it, with the two eyes stacked top
//!   (left) and bottom (right) or rendered alone;
//! * **fisheye** — angular (equidistant) fisheye, 180° across the inscribed circle by default:
//!   the fulldome "domemaster" format, dome zenith (`look_at`) at the image centre, `up` towards
//!   the top of the image.

use glam::{Quat, Vec2, Vec3};

use crate::core::ray::Ray;
use crate::core::sampling::concentric_disk;
use crate::map::equirect::{safe_normalize, uv_to_dir};

/// A projection and its placement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Camera {
    Perspective {
        position: Vec3,
        look_at: Vec3,
        up: Vec3,
        /// Field of view in degrees, in (0, 180), across the image axis `fov_axis` names.
        fov_deg: f32,
        fov_axis: FovAxis,
        /// Depth of field; `None` is a pinhole.
        lens: Option<ThinLens>,
    },
    Equirect {
        position: Vec3,
        /// Camera (Z-up equirect) frame → world.
        orientation: Quat,
        /// Omni-directional stereo; `None` is a mono panorama from `position`.
        stereo: Option<Stereo>,
    },
    Fisheye {
        position: Vec3,
        /// The point the image centre (dome zenith) looks at.
        look_at: Vec3,
        /// Towards the top of the image.
        up: Vec3,
        /// Angle across the inscribed circle in degrees, in (0, 360]; 180 = domemaster.
        fov_deg: f32,
    },
}

/// Which eyes an omni-directional stereo panorama holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StereoLayout {
    /// Both, the left eye in the top half of the frame and the right eye in the bottom half (the
    /// layout of YouTube's and most players' VR-360 stereo video).
    TopBottom,
    Left,
    Right,
}

/// Omni-directional stereo (ODS) for an equirect camera: for every direction the eye sits on a
/// horizontal circle of diameter `ipd` around the camera position, tangent to the direction, so
/// that looking anywhere around, the two eyes are `ipd` apart across the view. Towards the poles
/// the circle shrinks (pole merging, as Cycles does): full size up to `pole_merge_from` degrees of
/// elevation, none from `pole_merge_to` on, smoothly in between, so the zenith and nadir do not
/// show two images.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stereo {
    pub layout: StereoLayout,
    /// Interocular distance in scene units, ≥ 0.
    pub ipd: f32,
    /// Elevations in degrees, `0 ≤ from < to ≤ 90`.
    pub pole_merge_from: f32,
    pub pole_merge_to: f32,
}

impl Stereo {
    /// 64 mm in a metre scene, merging from 60° to 75° (Cycles' defaults).
    pub const DEFAULT_IPD: f32 = 0.064;
    pub const DEFAULT_POLE_MERGE: [f32; 2] = [60.0, 75.0];
}

/// Which image axis a perspective camera's field of view spans.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FovAxis {
    /// Top to bottom (pbrt's and Mitsuba's `fov_axis = "y"`).
    Vertical,
    /// Left to right: a focal length on a horizontal film back (Nuke's and Maya's aperture,
    /// Blender's sensor width with the sensor fit on horizontal).
    Horizontal,
    /// The larger of the two: horizontal for a landscape frame, vertical for a portrait one
    /// (Blender's sensor fit Auto, Mitsuba's `fov_axis = "larger"`).
    Larger,
}

/// A thin lens: rays start on a disk of `radius` around the camera position, perpendicular to
/// the view direction, and converge on the plane at `focus_distance` along it (pbrt's
/// `lensradius`/`focaldistance`, Mitsuba's `thinlens`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThinLens {
    /// Aperture radius in scene units, > 0.
    pub radius: f32,
    /// Distance of the plane in focus, along the view direction, in scene units, > 0.
    pub focus_distance: f32,
}

impl ThinLens {
    /// The fastest f-number: f/0.5 is the limit of a lens in air (N = 1 / (2 NA), and the
    /// numerical aperture NA = sin θ of the cone the lens takes in is below 1); the fastest made
    /// are about f/0.7 (Zeiss's 50 mm Planar for NASA, and Kubrick).
    pub const MIN_FSTOP: f32 = 0.5;
    /// The slowest: f/10000, past the slowest pinhole cameras (f/100 to f/1000). Slower is a
    /// pinhole in effect, and its radius can underflow; leave the aperture out for one.
    pub const MAX_FSTOP: f32 = 10000.0;
    /// The nearest focus distance, in scene units. A thin lens's ray direction is
    /// `dir · focus − offset`, normalised from its squared length, which underflows `f32` below
    /// about 1e-15; a millionth of a unit (a micrometre in a metre scene) leaves a margin.
    pub const MIN_FOCUS: f32 = 1e-6;
    /// The farthest focus distance: 10¹⁰ scene units, beyond which a map's depth counts as
    /// infinitely far. Focused there a lens is focused at infinity already, and `dir · focus`
    /// overflows `f32` above about 1e38 (the ray was lost, a black pixel).
    pub const MAX_FOCUS: f32 = 1e10;

    /// Why this lens is unusable, if it is. The radius is at most the focus distance: a lens of
    /// focal length f at f/N has an aperture radius of f / (2N), at most f at N ≥ 0.5, and it
    /// focuses only beyond f, so no lens has a larger aperture than its focus distance (the rays
    /// from the rim of such an aperture reach the plane in focus at over 45°). Any real shallow
    /// focus, however extreme, is well inside that.
    pub fn problem(&self) -> Option<String> {
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return Some(format!("aperture radius = {}: expected a finite number > 0", self.radius));
        }
        if !(Self::MIN_FOCUS..=Self::MAX_FOCUS).contains(&self.focus_distance) {
            return Some(format!(
                "focus_distance = {}: expected a distance from 1e-6 to 1e10 scene units",
                self.focus_distance
            ));
        }
        if self.radius > self.focus_distance {
            return Some(format!(
                "aperture radius = {}: expected at most the focus distance, {} (no lens has a wider aperture)",
                self.radius, self.focus_distance
            ));
        }
        None
    }

    /// The aperture radius of a lens of focal length `focal_mm` at f-number `fstop`, in scene
    /// units of `metres_per_unit` metres: half the entrance pupil's diameter `f/N`.
    pub fn radius_from_fstop(focal_mm: f32, fstop: f32, metres_per_unit: f32) -> f32 {
        focal_mm / (2.0 * fstop) * 1e-3 / metres_per_unit
    }
}

/// The narrowest field of view a perspective or fisheye camera takes, in degrees (3.6 arc
/// seconds; across 1000 pixels that is about the resolution of `f32` directions already).
pub const MIN_FOV: f32 = 1e-3;
/// The widest field of view a perspective camera takes, in degrees: the image plane's half
/// extent `tan(fov / 2)` is 1146 there, and at 180 it is infinite.
pub const MAX_PERSPECTIVE_FOV: f32 = 179.9;

/// The field of view, in degrees, of a lens of focal length `focal_mm` on a film back
/// `sensor_mm` wide (both in millimetres): `2·atan(sensor / 2f)`.
pub fn fov_from_focal_length(focal_mm: f32, sensor_mm: f32) -> f32 {
    2.0 * (sensor_mm / (2.0 * focal_mm)).atan().to_degrees()
}

/// An orthonormal frame (forward, right, up) from a view direction and an up hint, robust to
/// degenerate input.
fn basis(position: Vec3, look_at: Vec3, up: Vec3) -> (Vec3, Vec3, Vec3) {
    let f = safe_normalize(look_at - position).unwrap_or(Vec3::X);
    let r = safe_normalize(f.cross(up)).unwrap_or_else(|| f.any_orthonormal_vector());
    let u = r.cross(f);
    (f, r, u)
}

/// The part of a [`Camera`] a [`Camera::check`] problem is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraPart {
    Position,
    LookAt,
    Up,
    /// The field of view (perspective: given as `fov` or as a focal length).
    Fov,
    /// The thin lens (perspective).
    Lens,
    /// The equirect camera's orientation (its `up` and `rotation`).
    Orientation,
    Ipd,
    PoleMerge,
}

/// A camera with a name, as the scene file defines it.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedCamera {
    pub name: String,
    pub camera: Camera,
}

impl Camera {
    /// A pinhole perspective camera with a vertical field of view of `fov_deg` degrees.
    pub fn perspective(position: Vec3, look_at: Vec3, up: Vec3, fov_deg: f32) -> Camera {
        Camera::Perspective { position, look_at, up, fov_deg, fov_axis: FovAxis::Vertical, lens: None }
    }

    /// The camera type names a scene file accepts.
    pub const TYPES: [&'static str; 3] = ["perspective", "equirect", "fisheye"];

    /// Where rays start.
    pub fn position(&self) -> Vec3 {
        match *self {
            Camera::Perspective { position, .. }
            | Camera::Equirect { position, .. }
            | Camera::Fisheye { position, .. } => position,
        }
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Camera::Perspective { .. } => "perspective",
            Camera::Equirect { .. } => "equirect",
            Camera::Fisheye { .. } => "fisheye",
        }
    }

    /// Why this camera cannot render, if it cannot.
    pub fn validate(&self) -> Result<(), String> {
        self.check().map_err(|(_, message)| message)
    }

    /// [`Self::validate`], with the part of the camera the problem is in (so that a scene file
    /// can point at the field that sets it).
    pub fn check(&self) -> Result<(), (CameraPart, String)> {
        let view = |position: Vec3, look_at: Vec3, up: Vec3| {
            let not_finite = [(CameraPart::Position, position), (CameraPart::LookAt, look_at), (CameraPart::Up, up)];
            if let Some(&(part, _)) = not_finite.iter().find(|(_, v)| !v.is_finite()) {
                return Err((part, "position, look_at and up must be finite".to_string()));
            }
            let Some(f) = safe_normalize(look_at - position) else {
                return Err((CameraPart::LookAt, format!("look_at {look_at} equals position {position}")));
            };
            if safe_normalize(f.cross(up)).is_none() {
                return Err((CameraPart::Up, format!("up {up} is zero or parallel to the view direction {f}")));
            }
            Ok(())
        };
        match *self {
            Camera::Perspective { position, look_at, up, fov_deg, lens, .. } => {
                view(position, look_at, up)?;
                if !(MIN_FOV..=MAX_PERSPECTIVE_FOV).contains(&fov_deg) {
                    return Err((
                        CameraPart::Fov,
                        format!("fov = {fov_deg}: expected degrees from {MIN_FOV} to {MAX_PERSPECTIVE_FOV}"),
                    ));
                }
                match lens.and_then(|l| l.problem()) {
                    Some(p) => Err((CameraPart::Lens, p)),
                    None => Ok(()),
                }
            }
            Camera::Equirect { position, orientation, stereo } => {
                if !position.is_finite() {
                    return Err((CameraPart::Position, "position must be finite".into()));
                }
                if !(orientation.is_finite() && (orientation.length() - 1.0).abs() < 1e-3) {
                    return Err((CameraPart::Orientation, "orientation must be a unit quaternion".into()));
                }
                if let Some(s) = stereo {
                    if !(s.ipd >= 0.0 && s.ipd.is_finite()) {
                        return Err((CameraPart::Ipd, format!("ipd = {}: expected a finite distance >= 0", s.ipd)));
                    }
                    let (a, b) = (s.pole_merge_from, s.pole_merge_to);
                    if !(a >= 0.0 && a < b && b <= 90.0) {
                        return Err((
                            CameraPart::PoleMerge,
                            format!(
                                "pole_merge = [{a}, {b}]: expected elevations in degrees with 0 <= from < to <= 90"
                            ),
                        ));
                    }
                }
                Ok(())
            }
            Camera::Fisheye { position, look_at, up, fov_deg } => {
                view(position, look_at, up)?;
                if !(MIN_FOV..=360.0).contains(&fov_deg) {
                    return Err((CameraPart::Fov, format!("fov = {fov_deg}: expected degrees from {MIN_FOV} to 360")));
                }
                Ok(())
            }
        }
    }

    /// The primary ray through film position `film` (`[0, 1)²`, `(0, 0)` = top-left) for an
    /// image of the given `aspect` (width / height; ignored by equirect), from the lens centre.
    /// The direction is unit length. `None` outside the fisheye's image circle or for
    /// non-finite input.
    pub fn generate_ray(&self, film: Vec2, aspect: f32) -> Option<Ray> {
        self.prepare(aspect).generate_ray(film, Vec2::splat(0.5))
    }

    /// The camera with its frame and projection constants computed once, for generating many
    /// rays at one aspect ratio.
    pub fn prepare(&self, aspect: f32) -> PreparedCamera {
        let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { 1.0 };
        let projection = match *self {
            Camera::Perspective { position, look_at, up, fov_deg, fov_axis, .. } => {
                let (f, r, u) = basis(position, look_at, up);
                let t = (fov_deg.clamp(MIN_FOV, MAX_PERSPECTIVE_FOV).to_radians() * 0.5).tan();
                // Half extents of the image plane at distance 1.
                let (tx, ty) = match fov_axis {
                    FovAxis::Vertical => (t * aspect, t),
                    FovAxis::Horizontal => (t, t / aspect),
                    FovAxis::Larger if aspect >= 1.0 => (t, t / aspect),
                    FovAxis::Larger => (t * aspect, t),
                };
                Projection::Perspective { f, r: r * tx, u: u * ty }
            }
            Camera::Equirect { orientation, stereo: None, .. } => Projection::Equirect { orientation },
            Camera::Equirect { orientation, stereo: Some(s), .. } => Projection::Stereo {
                orientation,
                layout: s.layout,
                half_ipd: 0.5 * s.ipd,
                merge_from: s.pole_merge_from.to_radians(),
                merge_to: s.pole_merge_to.to_radians(),
            },
            Camera::Fisheye { position, look_at, up, fov_deg } => {
                let (f, r, u) = basis(position, look_at, up);
                Projection::Fisheye { f, r, u, half_fov: fov_deg.clamp(MIN_FOV, 360.0).to_radians() * 0.5 }
            }
        };
        let lens = match *self {
            Camera::Perspective { look_at, up, lens: Some(l), .. } => {
                let (_, r, u) = basis(self.position(), look_at, up);
                Some(PreparedLens { r: r * l.radius, u: u * l.radius, focus: l.focus_distance })
            }
            _ => None,
        };
        PreparedCamera { position: self.position(), aspect, projection, lens }
    }
}

#[derive(Clone, Copy, Debug)]
enum Projection {
    /// Forward, and right/up scaled by the image-plane half extents at distance 1.
    Perspective {
        f: Vec3,
        r: Vec3,
        u: Vec3,
    },
    Equirect {
        orientation: Quat,
    },
    /// Omni-directional stereo: the eye(s), half the interocular distance and the pole-merge
    /// elevations in radians.
    Stereo {
        orientation: Quat,
        layout: StereoLayout,
        half_ipd: f32,
        merge_from: f32,
        merge_to: f32,
    },
    Fisheye {
        f: Vec3,
        r: Vec3,
        u: Vec3,
        half_fov: f32,
    },
}

/// A thin lens in world space: the aperture's right and up half axes, and the focus distance.
#[derive(Clone, Copy, Debug)]
struct PreparedLens {
    r: Vec3,
    u: Vec3,
    focus: f32,
}

/// A [`Camera`] prepared for one aspect ratio by [`Camera::prepare`].
#[derive(Clone, Copy, Debug)]
pub struct PreparedCamera {
    position: Vec3,
    aspect: f32,
    projection: Projection,
    /// A perspective camera's thin lens (kept beside the projection, so that a pinhole's ray
    /// costs what it did before lenses existed).
    lens: Option<PreparedLens>,
}

impl PreparedCamera {
    /// Does [`Self::generate_ray`] use its lens sample? (Callers draw one only then.)
    #[inline]
    pub fn has_lens(&self) -> bool {
        self.lens.is_some()
    }

    /// The primary ray through film position `film` (see [`Camera::generate_ray`]); `lens` in
    /// `[0, 1)²` picks the point on a thin lens's aperture (ignored by the other cameras).
    #[inline(always)]
    pub fn generate_ray(&self, film: Vec2, lens: Vec2) -> Option<Ray> {
        self.generate_pixel_ray(film, film.y, lens)
    }

    /// [`Self::generate_ray`] for a sample of the pixel whose centre is at film height
    /// `pixel_y`: a top-bottom stereo panorama takes the eye from the pixel, not from the
    /// sample, so that a pixel filter wider than a pixel never mixes the two eyes at the seam
    /// (a sample past its eye's pole looks at that pole, as a mono panorama's do). Always
    /// inlined: it runs once per camera sample, and with the lens the compiler stopped inlining
    /// it on its own (+35 instructions per sample, by callgrind).
    #[inline(always)]
    pub fn generate_pixel_ray(&self, film: Vec2, pixel_y: f32, lens: Vec2) -> Option<Ray> {
        if !film.is_finite() {
            return None;
        }
        let dir = match self.projection {
            Projection::Perspective { f, r, u } => f + r * (2.0 * film.x - 1.0) + u * (1.0 - 2.0 * film.y),
            Projection::Equirect { orientation } => orientation * uv_to_dir(film),
            Projection::Stereo { orientation, layout, half_ipd, merge_from, merge_to } => {
                // The eye and the film position within its panorama.
                let (left, v) = match layout {
                    StereoLayout::TopBottom if pixel_y < 0.5 => (true, 2.0 * film.y),
                    StereoLayout::TopBottom => (false, 2.0 * film.y - 1.0),
                    StereoLayout::Left => (true, film.y),
                    StereoLayout::Right => (false, film.y),
                };
                let d = uv_to_dir(Vec2::new(film.x, v));
                // Tangent to the circle: the left eye sits to the left of the horizontal view
                // direction (+Y when looking along +X with Z up), the right eye opposite.
                let horizontal = Vec2::new(d.x, d.y);
                let side = Vec3::new(-horizontal.y, horizontal.x, 0.0).normalize_or_zero();
                let elevation = d.z.clamp(-1.0, 1.0).asin().abs();
                let t = ((elevation - merge_from) / (merge_to - merge_from)).clamp(0.0, 1.0);
                let radius = half_ipd * (1.0 - t * t * (3.0 - 2.0 * t));
                let offset = side * if left { radius } else { -radius };
                let dir = safe_normalize(orientation * d)?;
                return Some(Ray::new(self.position + orientation * offset, dir));
            }
            Projection::Fisheye { f, r, u, half_fov } => {
                let px = (film.x - 0.5) * self.aspect;
                let py = 0.5 - film.y;
                let radius = 0.5 * self.aspect.min(1.0);
                let rho = (px * px + py * py).sqrt() / radius;
                if rho > 1.0 {
                    return None;
                }
                let theta = rho * half_fov;
                let phi = py.atan2(px);
                let (st, ct) = theta.sin_cos();
                f * ct + (r * phi.cos() + u * phi.sin()) * st
            }
        };
        if let Some(l) = self.lens {
            // Only perspective cameras have a lens, and their pinhole direction has unit length
            // along the view axis: it reaches the plane in focus at `focus · dir`, and the ray
            // from the aperture point runs there. The camera position cancels out of the
            // direction, which keeps it exact far from the world origin.
            let d = concentric_disk(lens);
            let offset = l.r * d.x + l.u * d.y;
            let dir = safe_normalize(dir * l.focus - offset)?;
            return Some(Ray::new(self.position + offset, dir));
        }
        let dir = safe_normalize(dir)?;
        Some(Ray::new(self.position, dir))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perspective_centre_and_corners() {
        let c = Camera::perspective(Vec3::ZERO, Vec3::X, Vec3::Z, 90.0);
        c.validate().unwrap();
        let r = c.generate_ray(Vec2::splat(0.5), 2.0).unwrap();
        assert!((r.dir - Vec3::X).length() < 1e-6);
        // Top edge centre: 45° up.
        let r = c.generate_ray(Vec2::new(0.5, 0.0), 2.0).unwrap();
        assert!((r.dir - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
        // Left edge: +Y is on the left when looking along +X with Z up.
        let r = c.generate_ray(Vec2::new(0.0, 0.5), 1.0).unwrap();
        assert!(r.dir.y > 0.5, "{}", r.dir);
    }

    #[test]
    fn fisheye_is_a_dome() {
        let c = Camera::Fisheye { position: Vec3::ONE, look_at: Vec3::ONE + Vec3::Z, up: Vec3::Y, fov_deg: 180.0 };
        c.validate().unwrap();
        assert!((c.generate_ray(Vec2::splat(0.5), 1.0).unwrap().dir - Vec3::Z).length() < 1e-6);
        // Top of the circle: horizon towards `up`.
        let top = c.generate_ray(Vec2::new(0.5, 0.0), 1.0).unwrap().dir;
        assert!((top - Vec3::Y).length() < 1e-5, "{top}");
        assert!(c.generate_ray(Vec2::new(0.02, 0.02), 1.0).is_none());
        // Wide image: the circle is inscribed in the height.
        assert!(c.generate_ray(Vec2::new(0.1, 0.5), 2.0).is_none());
        assert!(c.generate_ray(Vec2::new(0.26, 0.5), 2.0).is_some());
    }

    #[test]
    fn degenerate_cameras_are_reported_and_still_finite() {
        let c = Camera::perspective(Vec3::ZERO, Vec3::ZERO, Vec3::Z, 60.0);
        assert!(c.validate().unwrap_err().contains("equals position"));
        let r = c.generate_ray(Vec2::splat(0.3), f32::NAN).unwrap();
        assert!(r.dir.is_finite());
        let c = Camera::perspective(Vec3::ZERO, Vec3::Z, Vec3::Z, 60.0);
        assert!(c.validate().unwrap_err().contains("parallel"));
        assert!(c.generate_ray(Vec2::NAN, 1.0).is_none());
    }

    fn lens_camera(position: Vec3, radius: f32, focus_distance: f32) -> PreparedCamera {
        let lens = Some(ThinLens { radius, focus_distance });
        let c = Camera::Perspective {
            position,
            look_at: position + Vec3::new(1.0, 2.0, 0.5),
            up: Vec3::Z,
            fov_deg: 40.0,
            fov_axis: FovAxis::Vertical,
            lens,
        };
        c.validate().unwrap();
        c.prepare(1.5)
    }

    #[test]
    fn thin_lens_rays_converge_on_the_plane_in_focus() {
        for position in [Vec3::ZERO, Vec3::splat(1e4)] {
            let cam = lens_camera(position, 0.1, 3.0);
            assert!(cam.has_lens());
            let f = Vec3::new(1.0, 2.0, 0.5).normalize();
            for film in [Vec2::splat(0.5), Vec2::new(0.1, 0.9), Vec2::new(0.97, 0.02)] {
                let centre = cam.generate_ray(film, Vec2::splat(0.5)).unwrap();
                assert_eq!(centre.org, position);
                // Where the ray through the lens centre meets the plane in focus.
                let target = centre.dir * (3.0 / centre.dir.dot(f));
                for k in 0..64 {
                    let u = Vec2::new((k % 8) as f32 + 0.5, (k / 8) as f32 + 0.5) / 8.0;
                    let r = cam.generate_ray(film, u).unwrap();
                    let a = r.org - position;
                    assert!(a.dot(f).abs() < 1e-3 * a.length().max(1.0), "aperture point off the lens plane: {a}");
                    assert!(a.length() <= 0.1 + 1e-4, "aperture point {a} outside the radius");
                    assert!((r.dir.length() - 1.0).abs() < 1e-5);
                    // Far from the world origin the ray origin carries its coordinates' rounding
                    // (half an ulp: 5e-4 at 1e4), and the convergence no more than that.
                    let tol = 3e-5 + 2.0 * position.abs().max_element() * f32::EPSILON;
                    let hit = a + r.dir * ((3.0 - a.dot(f)) / r.dir.dot(f));
                    assert!((hit - target).length() < tol, "{position}: film {film}, lens {u}: {hit} against {target}");
                }
            }
        }
    }

    #[test]
    fn lens_centre_is_the_pinhole() {
        let lens = lens_camera(Vec3::new(0.3, -2.0, 1.0), 0.05, 2.5);
        let pin = Camera::perspective(Vec3::new(0.3, -2.0, 1.0), Vec3::new(1.3, 0.0, 1.5), Vec3::Z, 40.0).prepare(1.5);
        assert!(!pin.has_lens());
        for film in [Vec2::splat(0.5), Vec2::new(0.0, 1.0), Vec2::new(0.8, 0.3)] {
            let (a, b) =
                (lens.generate_ray(film, Vec2::splat(0.5)).unwrap(), pin.generate_ray(film, Vec2::splat(0.1)).unwrap());
            assert_eq!(a.org, b.org);
            assert!((a.dir - b.dir).length() < 1e-6, "{film}: {} against {}", a.dir, b.dir);
        }
    }

    #[test]
    fn focal_length_sets_the_horizontal_field_of_view() {
        // A 50 mm lens on a 36 mm film back: 39.6° across.
        let fov = fov_from_focal_length(50.0, 36.0);
        assert!((fov - 39.5978).abs() < 1e-3, "{fov}");
        let c = Camera::Perspective {
            position: Vec3::ZERO,
            look_at: Vec3::X,
            up: Vec3::Z,
            fov_deg: fov,
            fov_axis: FovAxis::Horizontal,
            lens: None,
        };
        // The left edge is 18 mm off the axis at 50 mm, whatever the aspect; the top edge
        // 18 / aspect.
        for aspect in [1.0f32, 16.0 / 9.0, 2.39] {
            let left = c.generate_ray(Vec2::new(0.0, 0.5), aspect).unwrap().dir;
            assert!((left.y / left.x - 18.0 / 50.0).abs() < 1e-5, "{aspect}: {left}");
            let top = c.generate_ray(Vec2::new(0.5, 0.0), aspect).unwrap().dir;
            assert!((top.z / top.x - 18.0 / aspect / 50.0).abs() < 1e-5, "{aspect}: {top}");
        }
        // Auto fit: the larger dimension, so a portrait frame spans the angle top to bottom.
        let auto = Camera::Perspective {
            position: Vec3::ZERO,
            look_at: Vec3::X,
            up: Vec3::Z,
            fov_deg: fov,
            fov_axis: FovAxis::Larger,
            lens: None,
        };
        for aspect in [16.0f32 / 9.0, 1.0, 9.0 / 16.0] {
            let (left, top) = (
                auto.generate_ray(Vec2::new(0.0, 0.5), aspect).unwrap().dir,
                auto.generate_ray(Vec2::new(0.5, 0.0), aspect).unwrap().dir,
            );
            let larger = if aspect >= 1.0 { left.y / left.x } else { top.z / top.x };
            assert!((larger - 18.0 / 50.0).abs() < 1e-5, "{aspect}: {left} {top}");
        }
        // f/2 at 50 mm in metres: a 25 mm pupil, 12.5 mm in radius; in centimetre units 1.25.
        assert!((ThinLens::radius_from_fstop(50.0, 2.0, 1.0) - 0.0125).abs() < 1e-7);
        assert!((ThinLens::radius_from_fstop(50.0, 2.0, 0.01) - 1.25).abs() < 1e-5);
    }

    #[test]
    fn bad_lenses_are_reported() {
        let lens = |radius, focus_distance| Camera::Perspective {
            position: Vec3::ZERO,
            look_at: Vec3::X,
            up: Vec3::Z,
            fov_deg: 40.0,
            fov_axis: FovAxis::Vertical,
            lens: Some(ThinLens { radius, focus_distance }),
        };
        assert!(lens(-0.1, 2.0).validate().unwrap_err().contains("aperture radius"));
        assert!(lens(f32::INFINITY, 2.0).validate().unwrap_err().contains("aperture radius"));
        assert!(lens(0.1, 0.0).validate().unwrap_err().contains("focus_distance"));
        assert!(lens(0.1, f32::NAN).validate().unwrap_err().contains("focus_distance"));
        // An aperture wider than the focus distance, and a focus beyond 1e10, are no lens's.
        assert!(lens(6.0, 5.0).validate().unwrap_err().contains("at most the focus distance, 5"));
        assert!(lens(5.0, 5.0).validate().is_ok());
        assert!(
            lens(0.1, 1e11)
                .validate()
                .unwrap_err()
                .contains("focus_distance = 100000000000: expected a distance from 1e-6 to 1e10")
        );
        assert!(lens(1e-7, 1e-6).validate().is_ok() && lens(1e-8, 1e-7).validate().is_err());
        // Whatever the lens sample, a ray is finite or absent.
        let cam = lens(0.1, 1e-30).prepare(1.0);
        for u in [Vec2::ZERO, Vec2::ONE, Vec2::NAN, Vec2::splat(0.5)] {
            if let Some(r) = cam.generate_ray(Vec2::splat(0.5), u) {
                assert!(r.org.is_finite() && r.dir.is_finite(), "{u}: {r:?}");
            }
        }
    }

    #[test]
    fn ods_eyes_sit_on_the_circle_tangent_to_the_view() {
        let stereo = Stereo { layout: StereoLayout::TopBottom, ipd: 0.064, pole_merge_from: 60.0, pole_merge_to: 75.0 };
        let orientation = Quat::from_rotation_z(0.7);
        let c = Camera::Equirect { position: Vec3::new(1.0, 2.0, 3.0), orientation, stereo: Some(stereo) };
        c.validate().unwrap();
        let mono = Camera::Equirect { position: Vec3::new(1.0, 2.0, 3.0), orientation, stereo: None };
        for (u, v) in [(0.1f32, 0.5f32), (0.5, 0.3), (0.8, 0.62), (0.33, 0.05), (0.6, 0.97)] {
            let m = mono.generate_ray(Vec2::new(u, v), 1.0).unwrap();
            let l = c.generate_ray(Vec2::new(u, v / 2.0), 1.0).unwrap();
            let r = c.generate_ray(Vec2::new(u, 0.5 + v / 2.0), 1.0).unwrap();
            // Same direction as the mono panorama; origins opposite on a horizontal circle,
            // perpendicular to the direction, the left eye to its left.
            assert!((l.dir - m.dir).length() < 1e-6 && (r.dir - m.dir).length() < 1e-6, "{u} {v}");
            let (a, b) = (l.org - m.org, r.org - m.org);
            assert!((a + b).length() < 1e-6 && a.z.abs() < 1e-7 && a.dot(m.dir).abs() < 1e-6, "{a} {b}");
            let elevation = m.dir.z.asin().abs().to_degrees();
            let radius = a.length();
            if elevation <= 60.0 {
                assert!((radius - 0.032).abs() < 1e-6, "{elevation}°: radius {radius}");
                assert!(m.dir.cross(a).z > 0.0, "the left eye is on the left");
            } else if elevation >= 75.0 {
                assert!(radius < 1e-7, "{elevation}°: merged, radius {radius}");
            } else {
                assert!(radius > 0.0 && radius < 0.032, "{elevation}°: radius {radius}");
            }
        }
        let bad = |ipd, from, to| Camera::Equirect {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            stereo: Some(Stereo { layout: StereoLayout::Left, ipd, pole_merge_from: from, pole_merge_to: to }),
        };
        assert!(bad(-0.1, 60.0, 75.0).validate().unwrap_err().contains("ipd"));
        assert!(bad(0.06, 75.0, 60.0).validate().unwrap_err().contains("pole_merge"));
        assert!(bad(0.06, 60.0, 95.0).validate().unwrap_err().contains("pole_merge"));
    }
}
