//! The map's own depth as geometry: where a map pixel lies on no modelled mesh, its depth
//! describes a real thing nobody modelled (a cabinet, a plant). This module turns those pixels
//! into a triangle mesh of class [`PrimClass::Captured`], so that camera, reflection and
//! refraction rays from anywhere meet the thing where it stands, and synthetic objects beside it
//! lose the map's lights behind it.
//!
//! The mesh joins the centres of neighbouring pixels (two triangles per quad of four, one where
//! only three qualify). An edge is kept only where the surface it spans would be seen from the
//! capture point at more than [`MIN_GRAZING_SIN`] (about 5.7°) off its own plane: across a
//! silhouette, where the depth jumps from a near object to the wall behind, the would-be
//! triangle is a rubber sheet seen edge-on, and it is cut. Pixels on modelled meshes, directional
//! pixels and pixels of zero depth take no part. Maps wider than [`MAX_COLUMNS`] are sampled
//! every few pixels (the radiance is still looked up at full resolution).
//!
//! Every vertex lies on its pixel's light point, so from the capture point the mesh is exactly
//! the photograph; from elsewhere it is the captured place with its parallax.

use glam::Vec3;

use crate::core::visibility::PrimClass;
use crate::map::LightDepthMap;
use crate::method::map_surfaces::{MIN_COS_ORIGIN, MapSurfaces};
use crate::scene::Mesh;

/// The widest grid the mesh is built on; wider maps are sampled every `ceil(width / MAX_COLUMNS)`
/// pixels.
pub const MAX_COLUMNS: usize = 2048;

/// The smallest sine, between a mesh edge and the ray from the capture point, of an edge that
/// is kept: the cosine from the surface's normal to the origin that the map's emitter normals
/// trust ([`MIN_COS_ORIGIN`]).
pub const MIN_GRAZING_SIN: f32 = MIN_COS_ORIGIN;

/// The name the mesh goes by (ID mattes, statistics).
pub const MESH_NAME: &str = "map depth surface";

/// The captured surface of a map and which map pixels it stands for.
#[derive(Clone, Debug, Default)]
pub struct DepthSurface {
    pub positions: Vec<Vec3>,
    pub indices: Vec<[u32; 3]>,
    width: usize,
    /// One bit per map pixel: part of a triangle's vertex block.
    covered: Vec<u64>,
}

impl DepthSurface {
    /// Build the surface of `map`'s pixels that lie on no modelled mesh (`surfaces`: the scan of
    /// the modelled room; `None` when nothing is modelled).
    pub fn build(map: &LightDepthMap, surfaces: Option<&MapSurfaces>) -> DepthSurface {
        let (w, h) = (map.width(), map.height());
        let mut out = DepthSurface { width: w, covered: vec![0; (w * h).div_ceil(64)], ..Default::default() };
        if !map.has_depth() || w < 2 || h < 2 {
            return out;
        }
        let step = w.div_ceil(MAX_COLUMNS).max(1);
        let (gw, gh) = (w / step, h / step);
        if gw < 2 || gh < 2 {
            return out;
        }
        let pixel = |g: usize, n: usize| (g * step + step / 2).min(n - 1);
        // Per grid point: its vertex (index into `positions`), its unit direction from the
        // origin and its depth, for the points that qualify.
        let origin = map.transform().origin;
        let mut grid: Vec<Option<(u32, Vec3, f32)>> = Vec::with_capacity(gw * gh);
        for gy in 0..gh {
            for gx in 0..gw {
                let (x, y) = (pixel(gx, w), pixel(gy, h));
                let t = map.texel(x, y);
                let on_mesh = surfaces.is_some_and(|s| s.on_modelled(x as u32, y as u32));
                let p = t.position.filter(|_| !on_mesh && t.depth > 0.0);
                let d = p.map(|p| (p - origin).length()).filter(|d| d.is_finite() && *d > 0.0);
                grid.push(p.zip(d).map(|(p, d)| {
                    out.positions.push(p);
                    ((out.positions.len() - 1) as u32, (p - origin) / d, d)
                }));
            }
        }
        let at = |gx: usize, gy: usize| grid[gy * gw + gx % gw];
        let mut used = vec![false; gw * gh];
        // The quads, wrapping across the map's seam.
        for gy in 0..gh - 1 {
            for gx in 0..gw {
                let (a, b, c, d) = (at(gx, gy), at(gx + 1, gy), at(gx, gy + 1), at(gx + 1, gy + 1));
                // The diagonal across the smaller depth change (a crease bends along it).
                let ad = matches!((a, d), (Some(a), Some(d)) if (a.2 - d.2).abs() <= b.zip(c).map_or(f32::INFINITY, |(b, c)| (b.2 - c.2).abs()));
                let tris = if ad { [[a, b, d], [a, d, c]] } else { [[a, b, c], [b, d, c]] };
                let ids = [(gx, gy), ((gx + 1) % gw, gy), (gx, gy + 1), ((gx + 1) % gw, gy + 1)];
                let id_of = |k: usize| ids[k].1 * gw + ids[k].0;
                let which: [[usize; 3]; 2] = if ad { [[0, 1, 3], [0, 3, 2]] } else { [[0, 1, 2], [1, 3, 2]] };
                for (tri, corners) in tris.iter().zip(which) {
                    let [Some(p), Some(q), Some(r)] = *tri else { continue };
                    if !(same_surface(p, q) && same_surface(q, r) && same_surface(r, p)) {
                        continue;
                    }
                    let (vp, vq, vr) =
                        (out.positions[p.0 as usize], out.positions[q.0 as usize], out.positions[r.0 as usize]);
                    let n = (vq - vp).cross(vr - vp);
                    if !(n.length_squared() > 0.0 && n.is_finite()) {
                        continue;
                    }
                    // Wound to face the capture point, from which every vertex is seen.
                    let tri = if n.dot(origin - vp) >= 0.0 { [p.0, q.0, r.0] } else { [p.0, r.0, q.0] };
                    out.indices.push(tri);
                    for k in corners {
                        used[id_of(k)] = true;
                    }
                }
            }
        }
        for gy in 0..gh {
            for gx in 0..gw {
                if !used[gy * gw + gx] {
                    continue;
                }
                // The block of pixels the grid point stands for.
                let (x0, y0) = (gx * step, gy * step);
                let x1 = if gx + 1 == gw { w } else { x0 + step };
                let y1 = if gy + 1 == gh { h } else { y0 + step };
                for y in y0..y1 {
                    for x in x0..x1 {
                        let i = y * w + x;
                        out.covered[i / 64] |= 1 << (i % 64);
                    }
                }
            }
        }
        out
    }

    /// No triangle at all (every positioned pixel lies on a modelled mesh).
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// Does map pixel `(x, y)` stand on the surface?
    #[inline]
    pub fn covers(&self, x: usize, y: usize) -> bool {
        let i = y * self.width + x;
        self.covered.get(i / 64).is_some_and(|w| w & (1 << (i % 64)) != 0)
    }

    /// The surface as a scene mesh of class captured, with no material (it is never shaded).
    pub fn to_mesh(&self) -> Mesh {
        Mesh {
            name: MESH_NAME.to_string(),
            class: PrimClass::Captured,
            material: u32::MAX,
            positions: self.positions.clone(),
            normals: None,
            uvs: None,
            indices: self.indices.clone(),
        }
    }

    /// Bytes held (the mesh and the pixel bits).
    pub fn heap_bytes(&self) -> usize {
        self.positions.len() * 12 + self.indices.len() * 12 + self.covered.len() * 8
    }
}

/// May the points `a` and `b` (vertex, unit direction from the origin, distance) be joined? Yes
/// unless the segment between them is seen from the origin within [`MIN_GRAZING_SIN`] of
/// edge-on: the sine between the segment and the ray to its nearer end is at least that.
#[inline]
fn same_surface(a: (u32, Vec3, f32), b: (u32, Vec3, f32)) -> bool {
    let (pa, pb) = (a.1 * a.2, b.1 * b.2);
    let e = pb - pa;
    let len = e.length();
    if !(len > 0.0 && len.is_finite()) {
        return false;
    }
    let near_dir = if a.2 <= b.2 { a.1 } else { b.1 };
    let sin = e.cross(near_dir).length() / len;
    sin >= MIN_GRAZING_SIN
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapTransform;

    /// A box room (walls at ±`r`) with an object nearer the origin in a patch of directions.
    fn map_with_object(w: usize, h: usize, r: f32, near: f32) -> LightDepthMap {
        let mut rad = Vec::new();
        let mut depth = Vec::new();
        let m0 = LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], None, MapTransform::default(), None).unwrap();
        for y in 0..h {
            for x in 0..w {
                let d = m0.texel(x, y).dir_world;
                let box_t = r / d.abs().max_element();
                let object = (w / 8..w / 4).contains(&x) && (h / 3..h / 2).contains(&y);
                depth.push(if object { near } else { box_t });
                rad.push(if object { Vec3::new(1.0, 0.0, 0.0) } else { Vec3::ONE });
            }
        }
        LightDepthMap::from_pixels(w, h, rad, Some(depth), MapTransform::default(), None).unwrap()
    }

    #[test]
    fn a_depth_step_is_cut_and_smooth_surfaces_are_joined() {
        let (w, h) = (128, 64);
        let m = map_with_object(w, h, 3.0, 1.0);
        let s = DepthSurface::build(&m, None);
        assert!(!s.is_empty());
        // No triangle joins the object (distance 1) to the room (distance >= 3).
        for t in &s.indices {
            let d: Vec<f32> = t.iter().map(|&i| s.positions[i as usize].length()).collect();
            let (lo, hi) = (d.iter().cloned().fold(f32::INFINITY, f32::min), d.iter().cloned().fold(0.0, f32::max));
            assert!(!(lo < 1.5 && hi > 2.5), "a triangle spans the silhouette: depths {d:?}");
        }
        // Both the object and the room are covered, away from the silhouette.
        assert!(s.covers(w * 3 / 16, h * 5 / 12), "the object's middle");
        assert!(s.covers(w * 5 / 8, h / 2), "a wall");
        // The room's walls are joined across the seam.
        assert!(s.covers(0, h / 2) && s.covers(w - 1, h / 2));
        // Every vertex is its pixel's light point: no more than the pixel count of vertices.
        assert!(s.positions.len() <= w * h);
        for t in &s.indices {
            let [a, b, c] = t.map(|i| s.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.dot(-a) > 0.0, "a triangle faces away from the capture point");
        }
    }

    #[test]
    fn directional_and_zero_depth_pixels_take_no_part() {
        let (w, h) = (64, 32);
        let mut depth = vec![2.0f32; w * h];
        for (i, d) in depth.iter_mut().enumerate() {
            match i % 7 {
                0 => *d = f32::INFINITY,
                1 => *d = 0.0,
                2 => *d = f32::NAN,
                _ => {}
            }
        }
        let m = LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], Some(depth), MapTransform::default(), None)
            .unwrap();
        let s = DepthSurface::build(&m, None);
        for p in &s.positions {
            assert!(p.is_finite() && (p.length() - 2.0).abs() < 1e-3, "{p}");
        }
        // Without depth at all: nothing.
        let m = LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], None, MapTransform::default(), None).unwrap();
        assert!(DepthSurface::build(&m, None).is_empty());
    }

    #[test]
    fn far_from_the_world_origin_the_mesh_stays_on_the_pixels() {
        let (w, h) = (64, 32);
        let t = MapTransform::new(Vec3::new(1e5, -2e5, 3e4), Vec3::ZERO, 1.0, crate::map::Up::Z);
        let m = LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], Some(vec![4.0; w * h]), t, None).unwrap();
        let s = DepthSurface::build(&m, None);
        assert!(s.indices.len() > w * (h - 4));
        for p in &s.positions {
            assert!(((*p - t.origin).length() - 4.0).abs() < 0.05);
        }
    }

    #[test]
    fn a_wide_map_is_sampled_on_a_grid_of_at_most_max_columns() {
        let (w, h) = (MAX_COLUMNS * 2 + 2, 64);
        let m = LightDepthMap::from_pixels(
            w,
            h,
            vec![Vec3::ONE; w * h],
            Some(vec![3.0; w * h]),
            MapTransform::default(),
            None,
        )
        .unwrap();
        let s = DepthSurface::build(&m, None);
        assert!(s.positions.len() <= MAX_COLUMNS * h);
        assert!(s.covers(w - 1, h / 2) && s.covers(0, 0));
    }
}
