//! Cameras: turn a film position into a primary ray.
//!
//! Film coordinates are `[0, 1)²` with `(0, 0)` at the top-left corner of the image. Three
//! projections, each placeable anywhere in the world:
//! * **perspective** — pinhole with a vertical field of view;
//! * **equirect** — full 360°×180° panorama in the convention of [`crate::map::equirect`] (so
//!   an equirect camera with the map's orientation at the map origin reproduces the map pixel for
//!   pixel);
//! * **fisheye** — angular (equidistant) fisheye, 180° across the inscribed circle by default:
//!   the fulldome "domemaster" format, dome zenith (`look_at`) at the image centre, `up` towards
//!   the top of the image.

use glam::{Quat, Vec2, Vec3};

use crate::map::equirect::{safe_normalize, uv_to_dir};
use crate::ray::Ray;

/// A projection and its placement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Camera {
    Perspective {
        position: Vec3,
        look_at: Vec3,
        up: Vec3,
        /// Vertical field of view in degrees, in (0, 180).
        fov_deg: f32,
    },
    Equirect {
        position: Vec3,
        /// Camera (Z-up equirect) frame → world.
        orientation: Quat,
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

/// An orthonormal frame (forward, right, up) from a view direction and an up hint, robust to
/// degenerate input.
fn basis(position: Vec3, look_at: Vec3, up: Vec3) -> (Vec3, Vec3, Vec3) {
    let f = safe_normalize(look_at - position).unwrap_or(Vec3::X);
    let r = safe_normalize(f.cross(up)).unwrap_or_else(|| f.any_orthonormal_vector());
    let u = r.cross(f);
    (f, r, u)
}

/// A camera with a name, as the scene file defines it.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedCamera {
    pub name: String,
    pub camera: Camera,
}

impl Camera {
    /// The camera type names a scene file accepts.
    pub const TYPES: [&'static str; 3] = ["perspective", "equirect", "fisheye"];

    /// Where rays start.
    pub fn position(&self) -> Vec3 {
        match *self {
            Camera::Perspective { position, .. } | Camera::Equirect { position, .. } | Camera::Fisheye { position, .. } => {
                position
            }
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
        let view = |position: Vec3, look_at: Vec3, up: Vec3| {
            if !(position.is_finite() && look_at.is_finite() && up.is_finite()) {
                return Err("position, look_at and up must be finite".to_string());
            }
            let Some(f) = safe_normalize(look_at - position) else {
                return Err(format!("look_at {look_at} equals position {position}"));
            };
            if safe_normalize(f.cross(up)).is_none() {
                return Err(format!("up {up} is zero or parallel to the view direction {f}"));
            }
            Ok(())
        };
        match *self {
            Camera::Perspective { position, look_at, up, fov_deg } => {
                view(position, look_at, up)?;
                if !(fov_deg > 0.0 && fov_deg < 180.0) {
                    return Err(format!("fov = {fov_deg}: expected degrees in (0, 180)"));
                }
                Ok(())
            }
            Camera::Equirect { position, orientation } => {
                if !position.is_finite() {
                    return Err("position must be finite".into());
                }
                if !(orientation.is_finite() && (orientation.length() - 1.0).abs() < 1e-3) {
                    return Err("orientation must be a unit quaternion".into());
                }
                Ok(())
            }
            Camera::Fisheye { position, look_at, up, fov_deg } => {
                view(position, look_at, up)?;
                if !(fov_deg > 0.0 && fov_deg <= 360.0) {
                    return Err(format!("fov = {fov_deg}: expected degrees in (0, 360]"));
                }
                Ok(())
            }
        }
    }

    /// The primary ray through film position `film` (`[0, 1)²`, `(0, 0)` = top-left) for an
    /// image of the given `aspect` (width / height; ignored by equirect). The direction is unit
    /// length. `None` outside the fisheye's image circle or for non-finite input.
    pub fn generate_ray(&self, film: Vec2, aspect: f32) -> Option<Ray> {
        self.prepare(aspect).generate_ray(film)
    }

    /// The camera with its frame and projection constants computed once, for generating many
    /// rays at one aspect ratio.
    pub fn prepare(&self, aspect: f32) -> PreparedCamera {
        let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { 1.0 };
        let projection = match *self {
            Camera::Perspective { position, look_at, up, fov_deg } => {
                let (f, r, u) = basis(position, look_at, up);
                let t = (fov_deg.clamp(1e-3, 179.9).to_radians() * 0.5).tan();
                Projection::Perspective { f, r: r * (t * aspect), u: u * t }
            }
            Camera::Equirect { orientation, .. } => Projection::Equirect { orientation },
            Camera::Fisheye { position, look_at, up, fov_deg } => {
                let (f, r, u) = basis(position, look_at, up);
                Projection::Fisheye { f, r, u, half_fov: fov_deg.clamp(1e-3, 360.0).to_radians() * 0.5 }
            }
        };
        PreparedCamera { position: self.position(), aspect, projection }
    }
}

#[derive(Clone, Copy, Debug)]
enum Projection {
    /// Forward, and right/up scaled by the image-plane half extents.
    Perspective { f: Vec3, r: Vec3, u: Vec3 },
    Equirect { orientation: Quat },
    Fisheye { f: Vec3, r: Vec3, u: Vec3, half_fov: f32 },
}

/// A [`Camera`] prepared for one aspect ratio by [`Camera::prepare`].
#[derive(Clone, Copy, Debug)]
pub struct PreparedCamera {
    position: Vec3,
    aspect: f32,
    projection: Projection,
}

impl PreparedCamera {
    /// See [`Camera::generate_ray`].
    #[inline]
    pub fn generate_ray(&self, film: Vec2) -> Option<Ray> {
        if !film.is_finite() {
            return None;
        }
        let dir = match self.projection {
            Projection::Perspective { f, r, u } => f + r * (2.0 * film.x - 1.0) + u * (1.0 - 2.0 * film.y),
            Projection::Equirect { orientation } => orientation * uv_to_dir(film),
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
        let dir = safe_normalize(dir)?;
        Some(Ray::new(self.position, dir))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perspective_centre_and_corners() {
        let c = Camera::Perspective { position: Vec3::ZERO, look_at: Vec3::X, up: Vec3::Z, fov_deg: 90.0 };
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
        let c = Camera::Perspective { position: Vec3::ZERO, look_at: Vec3::ZERO, up: Vec3::Z, fov_deg: 60.0 };
        assert!(c.validate().unwrap_err().contains("equals position"));
        let r = c.generate_ray(Vec2::splat(0.3), f32::NAN).unwrap();
        assert!(r.dir.is_finite());
        let c = Camera::Perspective { position: Vec3::ZERO, look_at: Vec3::Z, up: Vec3::Z, fov_deg: 60.0 };
        assert!(c.validate().unwrap_err().contains("parallel"));
        assert!(c.generate_ray(Vec2::NAN, 1.0).is_none());
    }
}
