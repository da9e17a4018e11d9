//! Emissive triangles as lights: power-proportional selection, uniform area sampling, and the
//! solid-angle pdf that MIS needs when a BSDF ray hits one.
//!
//! Used in `full` lighting (modelled rooms with lamps, ground truth and capture) and for
//! synthetic emitters in the map-lit modes. Emitters are two-sided by default, as Cycles'
//! are, or emit from their front (the side of `(v1 − v0) × (v2 − v0)`) only.

use glam::{Vec2, Vec3};

use crate::core::color::luminance;

/// A light sample on an emissive triangle.
#[derive(Clone, Copy, Debug)]
pub struct TriangleLightSample {
    pub position: Vec3,
    /// Unit geometric normal of the emitting triangle.
    pub normal: Vec3,
    pub radiance: Vec3,
    /// Unit direction from the receiver to the light.
    pub wi: Vec3,
    pub distance: f32,
    /// Solid-angle pdf at the receiver, including the triangle's selection probability.
    pub pdf: f32,
}

#[derive(Clone, Debug)]
struct Tri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    /// Unit normal `e1 × e2` (zero for a degenerate triangle).
    normal: Vec3,
    area: f32,
    /// Selection probability over area (the area pdf of a point on this triangle).
    pdf_area: f32,
    radiance: Vec3,
    two_sided: bool,
}

/// All emissive triangles of a scene.
#[derive(Clone, Debug, Default)]
pub struct TriangleLights {
    tris: Vec<Tri>,
    /// Cumulative selection probabilities, `tris.len() + 1` entries from 0 to 1.
    cdf: Vec<f32>,
    /// For each mesh, the index of its first triangle in `tris`, or `u32::MAX` if it emits nothing.
    mesh_offset: Vec<u32>,
}

impl TriangleLights {
    /// Build from `(positions, indices, emission)` per mesh, in mesh order, with emission
    /// `Some((radiance, two_sided))`; a mesh with `None` (or black) radiance emits nothing.
    /// Zero-area triangles are kept (so indices stay aligned with the mesh) but never selected.
    pub fn build<'a>(
        meshes: impl IntoIterator<Item = (&'a [Vec3], &'a [[u32; 3]], Option<(Vec3, bool)>)>,
    ) -> TriangleLights {
        let mut tris = Vec::new();
        let mut mesh_offset = Vec::new();
        for (pos, idx, radiance) in meshes {
            match radiance.filter(|(r, _)| luminance(*r) > 0.0 && r.is_finite()) {
                None => mesh_offset.push(u32::MAX),
                Some((radiance, two_sided)) => {
                    mesh_offset.push(tris.len() as u32);
                    for t in idx {
                        let get = |i: u32| pos.get(i as usize).copied().unwrap_or(Vec3::ZERO);
                        let (v0, v1, v2) = (get(t[0]), get(t[1]), get(t[2]));
                        let (e1, e2) = (v1 - v0, v2 - v0);
                        let area = 0.5 * e1.cross(e2).length();
                        let area = if area.is_finite() { area } else { 0.0 };
                        let normal = e1.cross(e2).normalize_or_zero();
                        tris.push(Tri { v0, e1, e2, normal, area, pdf_area: 0.0, radiance, two_sided });
                    }
                }
            }
        }
        let mut cdf = Vec::with_capacity(tris.len() + 1);
        cdf.push(0.0f32);
        let mut acc = 0.0f64;
        for t in &tris {
            acc += (t.area * luminance(t.radiance)) as f64;
            cdf.push(acc as f32);
        }
        if acc > 0.0 {
            cdf.iter_mut().for_each(|c| *c = (*c as f64 / acc) as f32);
            for (i, t) in tris.iter_mut().enumerate() {
                let p = (cdf[i + 1] - cdf[i]) / t.area;
                t.pdf_area = if p.is_finite() { p } else { 0.0 };
            }
        } else {
            tris.clear();
            cdf = vec![0.0];
        }
        TriangleLights { tris, cdf, mesh_offset }
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Sample a point on an emitter for the receiver `p`.
    #[inline(always)]
    pub fn sample(&self, uc: f32, u: Vec2, p: Vec3) -> Option<TriangleLightSample> {
        if self.tris.is_empty() {
            return None;
        }
        let i = (self.cdf.partition_point(|&c| c <= uc).max(1) - 1).min(self.tris.len() - 1);
        let t = &self.tris[i];
        if !(t.pdf_area > 0.0) {
            return None;
        }
        // Uniform point on the triangle.
        let su = u.x.sqrt();
        let (b1, b2) = (1.0 - su, u.y * su);
        let position = t.v0 + t.e1 * b1 + t.e2 * b2;
        let normal = t.normal;
        let v = position - p;
        let d2 = v.length_squared();
        if !(d2 > 0.0) || normal == Vec3::ZERO {
            return None;
        }
        let distance = d2.sqrt();
        let wi = v * (1.0 / distance);
        // A one-sided emitter lights only the side its normal faces (wi points at the light).
        if !t.two_sided && normal.dot(wi) >= 0.0 {
            return None;
        }
        let cos_l = normal.dot(wi).abs();
        if !(cos_l > 1e-7) {
            return None;
        }
        let pdf = t.pdf_area * d2 / cos_l;
        (pdf.is_finite() && pdf > 0.0).then_some(TriangleLightSample {
            position,
            normal,
            radiance: t.radiance,
            wi,
            distance,
            pdf,
        })
    }

    /// Pdf (solid angle at `p`) of sampling point `q` on triangle `prim` of mesh `mesh`, for a
    /// ray from `p` arriving along unit `wi`. Zero if that triangle is no light.
    pub fn pdf(&self, mesh: u32, prim: u32, p: Vec3, q: Vec3, wi: Vec3) -> f32 {
        let Some(&off) = self.mesh_offset.get(mesh as usize) else { return 0.0 };
        if off == u32::MAX {
            return 0.0;
        }
        let i = off as usize + prim as usize;
        let Some(t) = self.tris.get(i) else { return 0.0 };
        if !(t.pdf_area > 0.0) {
            return 0.0;
        }
        let n = t.normal;
        if !t.two_sided && n.dot(wi) >= 0.0 {
            return 0.0;
        }
        let cos_l = n.dot(wi).abs();
        let d2 = (q - p).length_squared();
        if !(cos_l > 1e-7) {
            return 0.0;
        }
        let pdf = t.pdf_area * d2 / cos_l;
        if pdf.is_finite() { pdf } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_pdf_matches_pdf_query_and_integrates() {
        // A unit square lamp at z = 1 (two triangles), receiver at the origin.
        let pos = [
            Vec3::new(-0.5, -0.5, 1.0),
            Vec3::new(0.5, -0.5, 1.0),
            Vec3::new(0.5, 0.5, 1.0),
            Vec3::new(-0.5, 0.5, 1.0),
        ];
        let idx = [[0u32, 1, 2], [0, 2, 3]];
        let none: [[u32; 3]; 0] = [];
        let lights =
            TriangleLights::build([(&pos[..], &none[..], None), (&pos[..], &idx[..], Some((Vec3::ONE, true)))]);
        assert_eq!(lights.len(), 2);
        let p = Vec3::ZERO;
        // E[1/pdf] = solid angle of the square seen from p.
        let n = 20_000;
        let mut omega = 0.0f64;
        for i in 0..n {
            let u = Vec2::new((i as f32 + 0.5) / n as f32, ((i * 7919 % n) as f32 + 0.5) / n as f32);
            let s = lights.sample(((i * 104_729) % n) as f32 / n as f32, u, p).unwrap();
            let prim = if (s.position.x - s.position.y) >= 0.0 { 0 } else { 1 };
            let q = lights.pdf(1, prim, p, s.position, s.wi);
            assert!((q - s.pdf).abs() <= 1e-4 * s.pdf, "{q} vs {}", s.pdf);
            omega += 1.0 / s.pdf as f64;
        }
        let omega = omega / n as f64;
        // Exact solid angle of a unit square at distance 1: 4·asin(1/3)... for a square of side a at
        // distance d: 4·atan(a²/(4d·sqrt(a²/2 + d²))) with a = 1, d = 1.
        let exact = 4.0 * (1.0f64 / (4.0 * (0.5f64 + 1.0).sqrt())).atan();
        assert!((omega - exact).abs() < 0.01 * exact, "{omega} vs {exact}");
        assert_eq!(lights.pdf(0, 0, p, Vec3::Z, Vec3::Z), 0.0);

        // One-sided, facing down (normal -Z: corners clockwise seen from below): lights the
        // receiver below, not one above.
        let down = [Vec3::new(-0.5, -0.5, 1.0), Vec3::new(-0.5, 0.5, 1.0), Vec3::new(0.5, 0.5, 1.0)];
        let tri = [[0u32, 1, 2]];
        let one = TriangleLights::build([(&down[..], &tri[..], Some((Vec3::ONE, false)))]);
        let u = Vec2::new(0.3, 0.3);
        assert!(one.sample(0.5, u, Vec3::ZERO).is_some());
        assert!(one.sample(0.5, u, Vec3::new(0.0, 0.0, 2.0)).is_none());
        assert_eq!(one.pdf(0, 0, Vec3::new(0.0, 0.0, 2.0), Vec3::new(-0.2, 0.1, 1.0), -Vec3::Z), 0.0);
    }
}
