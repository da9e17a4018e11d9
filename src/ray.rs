//! Rays, hits and robust ray-origin offsetting shared by every stage of the renderer.
//!
//! A [`Ray`] is a segment `org + t·dir` for `t` in `[tnear, tfar]`; a [`Hit`] is what a
//! closest-hit query reports, with Embree's barycentric convention. [`offset_origin`] moves a
//! surface point off its surface by an amount that scales with its magnitude, so rays leaving
//! far-from-origin geometry do not re-hit it.

use glam::Vec3;

/// A ray segment. `dir` need not be unit length; `t` is measured in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub org: Vec3,
    pub dir: Vec3,
    pub tnear: f32,
    pub tfar: f32,
}

impl Ray {
    /// A ray from `org` along `dir` over `[0, inf)`.
    #[inline]
    pub fn new(org: Vec3, dir: Vec3) -> Ray {
        Ray { org, dir, tnear: 0.0, tfar: f32::INFINITY }
    }

    /// The segment from `from` to `to` (t in `[0, 1]`, `dir = to - from`), shortened at the
    /// far end by the relative margin `shorten` (e.g. 1e-3 ends the ray 0.1% before `to`).
    #[inline]
    pub fn segment(from: Vec3, to: Vec3, shorten: f32) -> Ray {
        Ray { org: from, dir: to - from, tnear: 0.0, tfar: 1.0 - shorten }
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.org + self.dir * t
    }
}

/// A closest hit.
///
/// Barycentrics follow Embree: the hit point is `(1-u-v)·v0 + u·v1 + v·v2`. `ng` is the
/// unnormalized geometric normal `(v1 - v0) × (v2 - v0)`, identical on both backends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Index of the geometry in the list the engine was built from.
    pub geom_id: u32,
    /// Index of the triangle within that geometry.
    pub prim_id: u32,
    pub t: f32,
    pub u: f32,
    pub v: f32,
    pub ng: Vec3,
}

/// Offset a point on a surface along its geometric normal `ng` (unit, facing the side the new
/// ray leaves on) by an error bound that grows with the point's magnitude (float spacing at
/// |p| plus a small absolute floor), in the spirit of pbrt's `OffsetRayOrigin`.
#[inline]
pub fn offset_origin(p: Vec3, ng: Vec3) -> Vec3 {
    // ~32 ulps of the largest coordinate plus an absolute floor for points near the origin.
    let err = p.abs().max_element() * (32.0 * f32::EPSILON) + 1e-5;
    p + ng * err
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_stops_short() {
        let r = Ray::segment(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), 1e-3);
        assert!((r.at(r.tfar).z - 1.998).abs() < 1e-6);
    }

    #[test]
    fn offset_scales_with_magnitude() {
        let n = Vec3::Z;
        let near = offset_origin(Vec3::ZERO, n);
        assert!(near.z > 0.0 && near.z < 1e-4);
        let far = offset_origin(Vec3::new(1e4, 0.0, 0.0), n);
        // Float spacing at 1e4 is ~1e-3; the offset must clear it.
        assert!(far.z > 1e-3, "{}", far.z);
    }
}
