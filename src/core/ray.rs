//! Rays, hits and robust ray-origin offsetting shared by every stage of the renderer.
//!
//! A [`Ray`] is a segment `org + t·dir` for `t` in `[tnear, tfar]`; a [`Hit`] is what a
//! closest-hit query reports, with Embree's barycentric convention. [`offset_origin`] moves a
//! surface point off its surface by the rounding error of the point's own computation
//! ([`interpolation_error`]), so rays leaving far-from-origin geometry do not re-hit it and rays
//! leaving geometry near the origin do not skip what lies just above it;
//! [`offset_origin_coarse`] does the same from the point's magnitude alone.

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

/// Bound on the relative rounding of a point interpolated from three `f32` vertices with
/// barycentrics, `(1 − u − v)·v0 + u·v1 + v·v2`: two roundings in the weight `1 − u − v`, one
/// per product and two in the sum, with or without fused multiply-adds, are γ₇ in pbrt's notation
/// (7·2⁻²⁴ / (1 − 7·2⁻²⁴)); 8·2⁻²⁴ leaves room above it.
pub const INTERPOLATION_GAMMA: f32 = 8.0 * (f32::EPSILON / 2.0);

/// Floor of every offset: clears the ray engines' own rounding for geometry near the origin
/// (both test triangles relative to the ray's origin, where a metre-sized triangle rounds at
/// ~1e-6).
pub const OFFSET_FLOOR: f32 = 1e-5;

/// Per-coordinate bound on the rounding error of the hit point `(1 − u − v)·v0 + u·v1 + v·v2`
/// (pbrt's `pError` for triangles, plus the rounding of the weight `1 − u − v`, which is
/// absolute, at most 2⁻²⁴, however small the weight): it scales with the vertices'
/// coordinates, not with the point's own, so a triangle that straddles a coordinate plane gets
/// the bound its vertices call for.
#[inline]
pub fn interpolation_error(v0: Vec3, v1: Vec3, v2: Vec3, u: f32, v: f32) -> Vec3 {
    let b0 = 1.0 - u - v;
    (v0.abs() * b0.abs() + v1.abs() * u.abs() + v2.abs() * v.abs()) * INTERPOLATION_GAMMA + v0.abs() * f32::EPSILON
}

/// Offset a surface point `p`, computed with per-coordinate rounding error at most `p_err`
/// ([`interpolation_error`]), along its unit geometric normal `ng` (facing the side the new ray
/// leaves on): by the error's extent along the normal plus [`OFFSET_FLOOR`], as pbrt's
/// `OffsetRayOrigin` does. A floor 10 km from the origin moves by about 4 mm per 10 km of its
/// height coordinate, not by a fixed share of its distance from the origin: on such a floor the
/// old bound, 32 ulps of the largest coordinate, lifted shadow rays 4 cm and lit the contact
/// shadows under objects resting on it.
#[inline]
pub fn offset_origin(p: Vec3, ng: Vec3, p_err: Vec3) -> Vec3 {
    let d = ng.abs().dot(p_err) + OFFSET_FLOOR;
    // A non-finite error (non-finite input) leaves the point where it is rather than at NaN.
    if d.is_finite() { p + ng * d } else { p }
}

/// [`offset_origin`] for a point whose computation is not known: ~32 ulps of its largest
/// coordinate plus [`OFFSET_FLOOR`]. Used for light-sample points on emitters, where a larger
/// offset only ends a shadow ray a little earlier, and by the benches for points taken along
/// the ray (`org + t·dir`), whose rounding the interpolation bound does not cover.
#[inline]
pub fn offset_origin_coarse(p: Vec3, ng: Vec3) -> Vec3 {
    let err = p.abs().max_element() * (32.0 * f32::EPSILON) + OFFSET_FLOOR;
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
    fn coarse_offset_scales_with_magnitude() {
        let n = Vec3::Z;
        let near = offset_origin_coarse(Vec3::ZERO, n);
        assert!(near.z > 0.0 && near.z < 1e-4);
        let far = offset_origin_coarse(Vec3::new(1e4, 0.0, 0.0), n);
        // Float spacing at 1e4 is ~1e-3; the offset must clear it.
        assert!(far.z > 1e-3, "{}", far.z);
    }

    /// The interpolated point's true rounding, measured against f64, stays inside the bound, and
    /// the offset point lies strictly on the normal's side of the exact plane, also far from the
    /// origin and on triangles that straddle a coordinate plane.
    #[test]
    fn offset_clears_the_exact_plane_by_the_interpolation_bound() {
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        for &scale in &[1.0f32, 1e3, 1e4, 1e5, 1e6] {
            for i in 0..30_000 {
                let centre = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * (2.0 * scale);
                let mut corner = || centre + Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 4.0;
                let (mut v0, mut v1, mut v2) = (corner(), corner(), corner());
                if i % 3 == 1 {
                    // A long triangle from far away to near the origin: the point's own
                    // coordinates say nothing of the rounding its far vertex brings.
                    (v1, v2) = (v1 - centre, v2 - centre);
                } else if i % 3 == 2 {
                    v0 = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 4.0;
                }
                let (mut u, mut v) = (next(), next());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                if i % 5 == 0 {
                    // The weight of v0 next to zero, where 1 − u − v rounds absolutely.
                    v = (1.0 - u) * (1.0 - next() * 1e-6);
                }
                let p = v0 * (1.0 - u - v) + v1 * u + v2 * v;
                let err = interpolation_error(v0, v1, v2, u, v);
                let (d0, d1, d2) = (v0.as_dvec3(), v1.as_dvec3(), v2.as_dvec3());
                let exact = d0 * (1.0 - u as f64 - v as f64) + d1 * u as f64 + d2 * v as f64;
                let off = (p.as_dvec3() - exact).abs();
                // The rounding of 1 − u − v itself counts: u and v are exact inputs here.
                assert!(off.cmple(err.as_dvec3()).all(), "{scale}: {off} > {err}");
                let n64 = (d1 - d0).cross(d2 - d0);
                if n64.length() < 1e-3 {
                    continue;
                }
                let n64 = n64.normalize();
                let o = offset_origin(p, n64.as_vec3(), err);
                let height = (o.as_dvec3() - d0).dot(n64);
                assert!(height > 0.0, "{scale}: the offset point is {height} from the plane");
            }
        }
        // A horizontal floor 10 km out at height 3 km: its points round by ulps of 3000 in z, and
        // the offset follows that (~1.4 mm), not the 10 km of x (the coarse bound's 4 cm).
        let (v0, v1, v2) = (Vec3::new(1e4, 7e3, 3e3), Vec3::new(1e4 + 4.0, 7e3, 3e3), Vec3::new(1e4, 7e3 + 3.2, 3e3));
        let p = v0 * 0.5 + v1 * 0.25 + v2 * 0.25;
        let lift = offset_origin(p, Vec3::Z, interpolation_error(v0, v1, v2, 0.25, 0.25)).z - p.z;
        assert!(lift > 0.0 && lift < 2e-3, "{lift}");
        assert!(offset_origin_coarse(p, Vec3::Z).z - p.z > 3e-2);
        // Zero and non-finite errors: the floor alone, and no NaN.
        assert_eq!(offset_origin(Vec3::ZERO, Vec3::Z, Vec3::ZERO), Vec3::new(0.0, 0.0, OFFSET_FLOOR));
        let p = Vec3::new(1.0, 2.0, 3.0);
        assert_eq!(offset_origin(p, Vec3::Z, Vec3::splat(f32::INFINITY)), p);
    }
}
