//! LTW / WTL: the placement of a light-depth map in the world.
//!
//! Light space is the map's own frame (Z up, see [`super::equirect`]), in the map's depth units.
//! `LTW(p) = origin + scale · R · U · p`, where `U` turns the map's up axis (+Z) into the world
//! axis named by [`Up`] and `R` is a further rotation given in world axes (XYZ Euler degrees in the
//! scene file, like Blender's). WTL is the inverse. Directions use the rotation only.

use glam::{Quat, Vec3};
use std::fmt;
use std::str::FromStr;

use super::equirect::safe_normalize;

/// Which world axis the map's up axis (+Z in light space) maps to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum Up {
    /// World is Z-up (Blender): light space and world axes coincide before `rotation`.
    #[default]
    Z,
    /// World is Y-up (glTF, most game engines): light (x, y, z) → world (x, z, −y), the
    /// conversion Blender's glTF exporter applies.
    Y,
}

impl Up {
    /// The rotation taking light-space axes to world axes for this convention.
    pub fn to_world(self) -> Quat {
        match self {
            Up::Z => Quat::IDENTITY,
            Up::Y => Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Up::Z => "+Z",
            Up::Y => "+Y",
        }
    }
}

impl fmt::Display for Up {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An up-axis name that is neither Z nor Y.
#[derive(Debug, thiserror::Error)]
#[error(
    "unknown up axis '{0}': expected \"+Z\" (Blender) or \"+Y\" (glTF); \"z\", \"Z\", \"y\", \"Y\" are accepted too"
)]
pub struct UnknownUp(pub String);

impl FromStr for Up {
    type Err = UnknownUp;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "+Z" | "+z" | "Z" | "z" => Ok(Up::Z),
            "+Y" | "+y" | "Y" | "y" => Ok(Up::Y),
            _ => Err(UnknownUp(s.to_string())),
        }
    }
}

/// XYZ Euler angles in degrees → quaternion, with Blender's meaning: rotate about world X first,
/// then world Y, then world Z (`R = Rz · Ry · Rx`).
pub fn euler_xyz_deg(deg: Vec3) -> Quat {
    let r = deg * (std::f32::consts::PI / 180.0);
    (Quat::from_rotation_z(r.z) * Quat::from_rotation_y(r.y) * Quat::from_rotation_x(r.x)).normalize()
}

/// Placement of a map in the world: origin, rotation, uniform scale and up-axis convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapTransform {
    /// World position of the map's centre of projection (the capture point).
    pub origin: Vec3,
    /// Rotation in world axes applied after the up-axis conversion (unit quaternion).
    pub rotation: Quat,
    /// World units per map depth unit (> 0).
    pub scale: f32,
    /// Which world axis the map's up axis maps to.
    pub up: Up,
}

impl Default for MapTransform {
    fn default() -> Self {
        MapTransform { origin: Vec3::ZERO, rotation: Quat::IDENTITY, scale: 1.0, up: Up::Z }
    }
}

impl MapTransform {
    /// From scene-file values: rotation as XYZ Euler degrees (see [`euler_xyz_deg`]).
    pub fn new(origin: Vec3, rotation_deg: Vec3, scale: f32, up: Up) -> MapTransform {
        MapTransform { origin, rotation: euler_xyz_deg(rotation_deg), scale, up }
    }

    /// A map at `origin`, unrotated, unit scale, Z up.
    pub fn at(origin: Vec3) -> MapTransform {
        MapTransform { origin, ..Default::default() }
    }

    /// Why this transform cannot be used, if it cannot (non-finite values, scale ≤ 0,
    /// zero quaternion).
    pub fn validate(&self) -> Result<(), String> {
        if !self.origin.is_finite() {
            return Err(format!("map origin {} is not finite", self.origin));
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(format!("map scale {} must be a finite number > 0", self.scale));
        }
        let l = self.rotation.length();
        if !(l.is_finite() && (l - 1.0).abs() < 1e-3) {
            return Err(format!("map rotation {:?} is not a unit quaternion", self.rotation));
        }
        Ok(())
    }

    /// The full light→world rotation `R · U`.
    #[inline]
    pub fn light_to_world_rotation(&self) -> Quat {
        self.rotation * self.up.to_world()
    }

    /// Are light-space axes the world's (Z up, no rotation)? Then the rotations below are the
    /// identity and are skipped: they compose two quaternions and rotate by the product, on
    /// every map lookup and light sample. Rotating a finite vector by the identity quaternion
    /// returns it unchanged (up to the sign of a zero component), so the fast path changes no
    /// result.
    #[inline]
    fn unrotated(&self) -> bool {
        self.up == Up::Z && self.rotation == Quat::IDENTITY
    }

    /// Light-space point (map depth units) → world point.
    #[inline]
    pub fn ltw_point(&self, p: Vec3) -> Vec3 {
        if self.unrotated() {
            return self.origin + p * self.scale;
        }
        self.origin + self.light_to_world_rotation() * (p * self.scale)
    }

    /// World point → light-space point (map depth units).
    #[inline]
    pub fn wtl_point(&self, p: Vec3) -> Vec3 {
        if self.unrotated() {
            return (p - self.origin) / self.scale;
        }
        self.light_to_world_rotation().inverse() * (p - self.origin) / self.scale
    }

    /// Light-space direction → unit world direction (zero for zero or non-finite input).
    #[inline]
    pub fn ltw_dir(&self, d: Vec3) -> Vec3 {
        let w = if self.unrotated() { d } else { self.light_to_world_rotation() * d };
        safe_normalize(w).unwrap_or(Vec3::ZERO)
    }

    /// World direction → unit light-space direction (zero for zero or non-finite input).
    #[inline]
    pub fn wtl_dir(&self, d: Vec3) -> Vec3 {
        let l = if self.unrotated() { d } else { self.light_to_world_rotation().inverse() * d };
        safe_normalize(l).unwrap_or(Vec3::ZERO)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unrotated fast path gives what the quaternions give, for points and directions both
    /// ways, at a non-unit scale and far from the origin; a rotated transform takes the
    /// quaternions.
    #[test]
    fn the_unrotated_fast_path_equals_the_rotation() {
        let t = MapTransform { origin: Vec3::new(1e4, -3.0, 0.25), scale: 2.5, ..Default::default() };
        assert!(t.unrotated());
        let r = t.light_to_world_rotation();
        for k in 0..200 {
            let f = k as f32;
            let p = Vec3::new((f * 0.37).sin() * 7.0, (f * 1.3).cos() * 3.0, f * 0.05 - 4.0);
            assert_eq!(t.ltw_point(p), t.origin + r * (p * t.scale));
            assert_eq!(t.wtl_point(p), r.inverse() * (p - t.origin) / t.scale);
            assert_eq!(t.ltw_dir(p), safe_normalize(r * p).unwrap_or(Vec3::ZERO));
            assert_eq!(t.wtl_dir(p), safe_normalize(r.inverse() * p).unwrap_or(Vec3::ZERO));
        }
        assert!(!MapTransform { up: Up::Y, ..t }.unrotated());
        assert!(!MapTransform::new(t.origin, Vec3::new(0.0, 0.0, 90.0), 1.0, Up::Z).unrotated());
    }

    #[test]
    fn y_up_maps_light_z_to_world_y() {
        let t = MapTransform { up: Up::Y, ..Default::default() };
        assert!((t.ltw_dir(Vec3::Z) - Vec3::Y).length() < 1e-6);
        assert!((t.ltw_dir(Vec3::X) - Vec3::X).length() < 1e-6);
        assert!((t.ltw_dir(Vec3::Y) + Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn round_trips() {
        let t = MapTransform::new(Vec3::new(1.0, -2.0, 3.0), Vec3::new(10.0, 20.0, 30.0), 2.5, Up::Y);
        t.validate().unwrap();
        let p = Vec3::new(0.3, -0.7, 1.9);
        assert!((t.wtl_point(t.ltw_point(p)) - p).length() < 1e-5);
        let d = Vec3::new(0.2, 0.5, -0.8).normalize();
        assert!((t.wtl_dir(t.ltw_dir(d)) - d).length() < 1e-5);
        assert!((t.ltw_point(Vec3::ZERO) - t.origin).length() < 1e-6);
        assert!((t.ltw_point(d) - t.origin).length() - 2.5 < 1e-5);
    }

    #[test]
    fn euler_is_extrinsic_xyz() {
        // 90° about Z takes +X to +Y.
        let q = euler_xyz_deg(Vec3::new(0.0, 0.0, 90.0));
        assert!((q * Vec3::X - Vec3::Y).length() < 1e-6);
        // X first, then Z: +Y -(X 90)-> +Z -(Z 90)-> +Z.
        let q = euler_xyz_deg(Vec3::new(90.0, 0.0, 90.0));
        assert!((q * Vec3::Y - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn parse_up() {
        assert_eq!("+Y".parse::<Up>().unwrap(), Up::Y);
        assert_eq!("z".parse::<Up>().unwrap(), Up::Z);
        let e = "-X".parse::<Up>().unwrap_err().to_string();
        assert!(e.contains("-X") && e.contains("+Z"), "{e}");
    }
}
