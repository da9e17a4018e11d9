//! Light sampling for support points: for each side of each support plane, and for each tile of
//! a large plane, a distribution over the map's pixels in proportion to what each pixel adds to
//! E0 there, mixed with the map's own distribution.
//!
//! The support estimators weigh a light sample by its share of E0 at the receiver, `w/E0`. The
//! map's own distribution (luminance × solid angle seen from the capture point) can give a
//! light a small fraction of the samples and a large fraction of a receiver's E0: a ceiling lamp
//! seen obliquely from the capture point but head-on from the floor below it. Where a synthetic
//! object blocks that light, the control variate then swings between M and large negative
//! values from sample to sample. Drawing pixels in proportion to their E0 terms averaged over the
//! plane (the facing or surface patch model, as E0 uses) makes `w/E0` close to 1 for every
//! pixel, so a blocked sample takes the estimate near 0 and an unblocked one leaves it at M.
//!
//! The table mixes in the map's distribution at [`MAP_FRACTION`] of its probability, so that
//! every pixel the map can draw keeps a positive probability wherever the plane's points missed
//! it (up to the f32 rounding of the table's CDF steps, which the map's own table shares). Any pdf
//! leaves the estimators' expectations unchanged; this one only lowers their variance.
//!
//! One average for a whole floor is dominated by the light most of the floor gets (the lamp),
//! and serves badly the points that get theirs from nearby walls or table legs: in a corner of
//! a box room `w/E0` had a variance of 23.5, and the control variate swung far below 0 where a
//! synthetic object blocked such a light (black speckles in contact shadows). So a plane is cut
//! along each axis into tiles of about [`TILE_CELLS`] grid cells (at most [`MAX_TILES`]), each
//! with its own table averaged over [`TILE_K`]² points of the tile: 0.82 in that corner.
//!
//! A table is built on first use, on the thread that first needs it (a pure function of the
//! plane, the tile, the map and the emitter normals, so it is the same under any thread count),
//! and holds about 5 bytes per map pixel (the conditional CDFs and their guide tables). Which
//! planes get tables is decided up front within [`BUDGET`] bytes: one table per side for the
//! largest planes first, then tiles for the largest of those with what is left; the others
//! sample by the map's own distribution. A scanned floor that splits into thousands of
//! near-coplanar planes therefore keeps its memory bounded.

use std::sync::OnceLock;

use glam::{Vec2, Vec3};

use crate::core::color::luminance;
use crate::map::distribution::{CellSample, Distribution2D};
use crate::map::{LightDepthMap, MapLightSample};
use crate::method::irradiance::{IrradianceCache, outside_slab, support_light_weight};
#[cfg(doc)]
use crate::method::irradiance::{MAX_TILES, TILE_CELLS};
use crate::method::map_surfaces::MapSurfaces;

/// Share of each table's probability that follows the map's own distribution.
pub const MAP_FRACTION: f32 = 0.25;
/// Points per side of the `K × K` grid over an untiled plane at which the pixels' E0 terms are
/// averaged.
const K: usize = 3;
/// Points per side of the grid over a tile: a tile is small, and 3 × 3 points there gave the
/// same noise as 2 × 2 at 2.25 times the build cost.
pub const TILE_K: usize = 2;
/// Most bytes the tables of all planes may take (both sides of each eligible plane counted).
pub const BUDGET: usize = 256 << 20;
/// Most cells a table has: larger maps are tabled over square blocks of pixels (cells), and a
/// pixel is then drawn inside its cell by its luminance × solid angle, so that a table's build
/// (9 weight evaluations per cell) and size stay bounded for 8k panoramas.
pub const MAX_CELLS: usize = 1 << 18;

/// Per support plane and side, the pixel distribution (`None`: nothing on that side receives
/// light); `None` for the planes without tables.
pub struct SupportLights {
    /// Per plane and side, one table per tile of the plane ([`IrradianceCache::tile_of`]).
    sides: Vec<Option<[Tables; 2]>>,
    /// The map's cells as the builds read them, gathered by the first build.
    texels: OnceLock<Texels>,
    /// Map pixels along a cell's side (1: the tables are over pixels).
    f: usize,
}

/// One side's tables, one per tile, each built on first use (`None`: nothing there receives light).
type Tables = Vec<OnceLock<Option<Distribution2D>>>;

/// Per cell (`f × f` map pixels; one pixel for `f = 1`): its luminance (per unit solid angle:
/// Σ luminance·Ω / ΣΩ over its pixels), its patch area ΣΩ·z² with the centre pixel's depth (ΣΩ
/// for a directional centre), the centre pixel's light position and depth (direction and +∞ if
/// directional), and Σ luminance·Ω, by which a pixel is drawn inside the cell.
struct Texels {
    map_size: (usize, usize),
    f: usize,
    cells: (usize, usize),
    lum: Vec<f32>,
    area: Vec<f32>,
    light: Vec<[f32; 4]>,
    power: Vec<f64>,
}

/// The pixel of cell `(cx, cy)` (of `f × f` pixels of a `w × h` map) whose geometry the cell takes.
#[inline]
fn centre_pixel(w: usize, h: usize, f: usize, cx: usize, cy: usize) -> (usize, usize) {
    ((cx * f + f / 2).min(w - 1), (cy * f + f / 2).min(h - 1))
}

/// A pixel's luminance × solid angle, the weight it is drawn by inside its cell: its weight in
/// the map's own distribution, so that the tables' map share is that distribution exactly.
#[inline]
fn pixel_power(map: &LightDepthMap, x: usize, y: usize) -> f64 {
    map.sampling_weight(x, y)
}

impl Texels {
    fn gather(map: &LightDepthMap, f: usize) -> Texels {
        let (w, h) = (map.width(), map.height());
        let (cw, ch) = (w.div_ceil(f), h.div_ceil(f));
        let n = cw * ch;
        let mut t = Texels {
            map_size: (w, h),
            f,
            cells: (cw, ch),
            lum: Vec::with_capacity(n),
            area: Vec::with_capacity(n),
            light: Vec::with_capacity(n),
            power: Vec::with_capacity(n),
        };
        for cy in 0..ch {
            for cx in 0..cw {
                let (x0, y0) = (cx * f, cy * f);
                let (xc, yc) = centre_pixel(w, h, f, cx, cy);
                let c = map.texel(xc, yc);
                let (mut power, mut omega) = (0.0f64, 0.0f64);
                for y in y0..(y0 + f).min(h) {
                    for x in x0..(x0 + f).min(w) {
                        power += pixel_power(map, x, y);
                        omega += map.row_solid_angle(y);
                    }
                }
                // One pixel: exactly its own values.
                let (lum, omega) = if f == 1 {
                    (luminance(c.radiance), c.solid_angle)
                } else {
                    ((power / omega) as f32, omega as f32)
                };
                t.lum.push(lum);
                match c.position {
                    Some(p) => {
                        t.area.push(omega * c.depth * c.depth);
                        t.light.push([p.x, p.y, p.z, c.depth]);
                    }
                    None => {
                        t.area.push(omega);
                        t.light.push([c.dir_world.x, c.dir_world.y, c.dir_world.z, f32::INFINITY]);
                    }
                }
                t.power.push(power);
            }
        }
        t
    }
}

impl SupportLights {
    /// Tables for the planes of `cache` over `map`'s pixels, none built yet: the largest planes
    /// (by area, ties by index) whose two sides fit in [`BUDGET`] together.
    pub fn new(cache: &IrradianceCache, map: &LightDepthMap) -> SupportLights {
        Self::with_budget(cache, map, BUDGET)
    }

    /// [`new`](Self::new) within `budget` bytes instead of [`BUDGET`].
    pub fn with_budget(cache: &IrradianceCache, map: &LightDepthMap, budget: usize) -> SupportLights {
        Self::with_limits(cache, map, budget, MAX_CELLS)
    }

    /// [`new`](Self::new) within `budget` bytes and `max_cells` cells per table.
    pub fn with_limits(cache: &IrradianceCache, map: &LightDepthMap, budget: usize, max_cells: usize) -> SupportLights {
        let pixels = map.width() * map.height();
        let f = ((pixels as f64 / max_cells.max(1) as f64).sqrt().ceil() as usize).max(1);
        let per_table = map.width().div_ceil(f) * map.height().div_ceil(f) * 5 + 4096;
        let mut order: Vec<u32> = (0..cache.plane_count() as u32).collect();
        order.sort_by(|&a, &b| cache.plane_area(b).total_cmp(&cache.plane_area(a)).then(a.cmp(&b)));
        let mut sides: Vec<Option<[Tables; 2]>> = (0..cache.plane_count()).map(|_| None).collect();
        // First one table per side for as many planes as fit, largest first (what the planes had
        // before tiles); then, with what is left, tiles for the largest planes of those.
        let mut left = budget;
        let mut tiles = vec![0usize; cache.plane_count()];
        for &p in &order {
            if 2 * per_table > left {
                break;
            }
            left -= 2 * per_table;
            tiles[p as usize] = 1;
        }
        for &p in &order {
            let (tu, tv) = cache.plane_tiles(p);
            let extra = 2 * (tu * tv).saturating_sub(1) * per_table;
            if tiles[p as usize] == 1 && extra > 0 && extra <= left {
                left -= extra;
                tiles[p as usize] = tu * tv;
            }
        }
        for (p, &t) in tiles.iter().enumerate().filter(|&(_, &t)| t > 0) {
            let side = || (0..t).map(|_| OnceLock::new()).collect::<Vec<_>>();
            sides[p] = Some([side(), side()]);
        }
        SupportLights { sides, texels: OnceLock::new(), f }
    }

    /// Number of planes with tables (built or not).
    pub fn guided_planes(&self) -> usize {
        self.sides.iter().filter(|s| s.is_some()).count()
    }

    /// Draw a map light for receiver `p` on side `front` of support plane `plane` from three
    /// uniform numbers (`u` picks the cell and the position in it, `uc` the pixel in a cell of
    /// several). `surfaces` gives the emitter normals when the surface patch model is on (it must
    /// be the one E0 was built with).
    #[allow(clippy::too_many_arguments)]
    pub fn sample(
        &self,
        cache: &IrradianceCache,
        map: &LightDepthMap,
        surfaces: Option<&MapSurfaces>,
        (plane, front): (u32, bool),
        uc: f32,
        u: Vec2,
        p: Vec3,
    ) -> Option<MapLightSample> {
        let texels = || self.texels.get_or_init(|| Texels::gather(map, self.f));
        let table = match self.sides.get(plane as usize) {
            Some(Some(s)) => {
                let tiles = &s[front as usize];
                // A plane kept untiled (the budget) has one table for all its points.
                let tile = if tiles.len() > 1 { cache.tile_of(plane, p) } else { 0 };
                tiles.get(tile).and_then(|t| {
                    t.get_or_init(|| build(texels(), cache, surfaces, plane, front, (tiles.len() > 1).then_some(tile)))
                        .as_ref()
                })
            }
            _ => None,
        };
        let Some(table) = table else { return map.sample(u, p) };
        let c = table.sample(u)?;
        if self.f == 1 {
            return map.sample_in_cell(&c, c.prob, p);
        }
        // The pixel inside the cell from `uc`: an independent uniform, so the position in the
        // pixel (the cell's `frac`) stays independent of it. Its 24 bits resolve shares of a
        // cell down to 2^-24: a pixel holding less of its cell's power than that may be drawn
        // at a rate off from its `prob` (an error below 2^-24 of the cell's light).
        let texels = texels();
        let v = if uc.is_finite() { uc.clamp(0.0, 1.0 - f32::EPSILON / 2.0) } else { 0.0 };
        let px = self.pixel_in_cell(map, texels, &c, v)?;
        let total = texels.power[c.y * texels.cells.0 + c.x];
        let prob = c.prob * pixel_power(map, px.x, px.y) / total;
        map.sample_in_cell(&px, prob, p)
    }

    /// The pixel of cell `cell` that uniform `v` lands on by luminance × solid angle, with the
    /// cell's `frac` as the position inside it.
    fn pixel_in_cell(&self, map: &LightDepthMap, texels: &Texels, cell: &CellSample, v: f32) -> Option<CellSample> {
        let (w, h, f) = (map.width(), map.height(), self.f);
        let total = texels.power[cell.y * texels.cells.0 + cell.x];
        if !(total > 0.0) {
            return None;
        }
        let target = v as f64 * total;
        let (mut acc, mut last) = (0.0f64, None);
        for y in cell.y * f..((cell.y + 1) * f).min(h) {
            for x in cell.x * f..((cell.x + 1) * f).min(w) {
                let pw = pixel_power(map, x, y);
                if !(pw > 0.0) {
                    continue;
                }
                if target < acc + pw {
                    return Some(CellSample { x, y, frac: cell.frac, prob: 0.0 });
                }
                acc += pw;
                last = Some((x, y));
            }
        }
        // Rounding at the cell's end: its last pixel with light.
        last.map(|(x, y)| CellSample { x, y, frac: cell.frac, prob: 0.0 })
    }

    /// Heap bytes of the tables built so far, and of the cells they read.
    pub fn heap_bytes(&self) -> usize {
        let cells = self.texels.get().map_or(0, |t| t.lum.len() * (4 + 4 + 16 + 8));
        cells
            + self
                .sides
                .iter()
                .flatten()
                .flatten()
                .flatten()
                .filter_map(|s| s.get().and_then(|d| d.as_ref()))
                .map(|d| d.heap_bytes())
                .sum::<usize>()
    }
}

/// The distribution of side `front` of `plane`: the mixture, in one table, of the map's own
/// distribution ([`MAP_FRACTION`] of the probability, over cells by their luminance × solid
/// angle) and the guide, which weights each cell by its luminance times its E0 term (patch
/// model of [`support_light_weight`], emitter cosines when `surfaces` is given) averaged over
/// points spread over the plane. One table means one CDF walk and one probability lookup per
/// sample. `None` when every guide weight is zero or the map is black. Runs on the calling
/// thread only (see [`Distribution2D::build_serial`]).
fn build(
    texels: &Texels,
    cache: &IrradianceCache,
    surfaces: Option<&MapSurfaces>,
    plane: u32,
    front: bool,
    tile: Option<usize>,
) -> Option<Distribution2D> {
    let (points, n) = match tile {
        Some(t) => cache.tile_points(plane, front, t, TILE_K),
        None => cache.plane_points(plane, front, K),
    };
    if points.is_empty() {
        return None;
    }
    let inv_k = 1.0 / points.len() as f32;
    let guide: Vec<f32> = (0..texels.lum.len())
        .map(|i| {
            let lum = texels.lum[i];
            if !(lum > 0.0) {
                return 0.0;
            }
            let [lx, ly, lz, depth] = texels.light[i];
            let l = Vec3::new(lx, ly, lz);
            let area = texels.area[i];
            let g = if depth.is_finite() {
                // The height above the plane is the same from every point on it.
                let hgt = n.dot(l - points[0]);
                if !outside_slab(hgt, depth) {
                    return 0.0;
                }
                // The emitter-cosine factor as `MapSurfaces::ratio` gives it, from the
                // receiver's direction to the texel centre; 1 for facing patches.
                let (x, y) = centre_pixel(
                    texels.map_size.0,
                    texels.map_size.1,
                    texels.f,
                    i % texels.cells.0,
                    i / texels.cells.0,
                );
                let (ne, inv_co) = surfaces.and_then(|s| s.emitter(x as u32, y as u32)).unwrap_or((Vec3::ZERO, 0.0));
                let sum: f32 = points
                    .iter()
                    .map(|&q| {
                        let v = l - q;
                        let d2 = v.length_squared();
                        let r = if inv_co > 0.0 { (-ne.dot(v)).max(0.0) * inv_co / d2.sqrt() } else { 1.0 };
                        support_light_weight(hgt, d2, area) * area * r
                    })
                    .sum();
                sum * inv_k
            } else {
                n.dot(l).max(0.0) * area
            };
            let v = lum * g;
            if v.is_finite() { v } else { 0.0 }
        })
        .collect();
    let guide_total: f64 = guide.iter().map(|&v| v as f64).sum();
    let own_total: f64 = texels.power.iter().filter(|&&v| v > 0.0 && v.is_finite()).sum();
    if !(guide_total > 0.0 && guide_total.is_finite() && own_total > 0.0 && own_total.is_finite()) {
        return None;
    }
    let (a, cw, ch) = (MAP_FRACTION as f64, texels.cells.0, texels.cells.1);
    let (to_guide, to_own) = ((1.0 - a) / guide_total, a / own_total);
    Some(Distribution2D::build_serial(cw, ch, |x, y| {
        let i = y * cw + x;
        guide[i] as f64 * to_guide + texels.power[i] * to_own
    }))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::core::visibility::PrimClass;
    use crate::map::MapTransform;
    use crate::method::irradiance::{CacheMesh, support_sample_weight};

    /// A 4 × 4 × 3 m box room captured at (−1.2, 0, 1.5), lit by a small bright lamp on the
    /// ceiling at (1.2, 0, 3): seen obliquely from the capture point, head-on from the floor
    /// under it.
    pub(crate) fn room() -> LightDepthMap {
        let o = Vec3::new(-1.2, 0.0, 1.5);
        let (w, h) = (128usize, 64usize);
        let (mut rad, mut depth) = (Vec::new(), Vec::new());
        for y in 0..h {
            for x in 0..w {
                let d = crate::map::equirect::uv_to_dir(Vec2::new(
                    (x as f32 + 0.5) / w as f32,
                    (y as f32 + 0.5) / h as f32,
                ));
                let t = |lo: f32, hi: f32, o: f32, d: f32| {
                    if d > 0.0 {
                        (hi - o) / d
                    } else if d < 0.0 {
                        (lo - o) / d
                    } else {
                        f32::INFINITY
                    }
                };
                let z = t(-2.0, 2.0, o.x, d.x).min(t(-2.0, 2.0, o.y, d.y)).min(t(0.0, 3.0, o.z, d.z));
                let q = o + d * z;
                let lamp = q.z > 2.99 && (q.x - 1.2).abs() < 0.25 && q.y.abs() < 0.25;
                rad.push(if lamp { Vec3::splat(200.0) } else { Vec3::splat(0.3) });
                depth.push(z);
            }
        }
        LightDepthMap::from_pixels(w, h, rad, Some(depth), MapTransform::at(o), None).expect("map")
    }

    /// Over many samples the guided draws give each receiver E0 exactly as the map's own draws
    /// do (the pdf cancels in the weight), with far less spread under the lamp: with tables over
    /// the pixels, and over 3×3-pixel cells (as for maps above [`MAX_CELLS`] pixels).
    #[test]
    fn guided_samples_keep_e0_and_cut_the_spread() {
        let map = room();
        for max_cells in [MAX_CELLS, map.width() * map.height() / 9 + 16] {
            guided_e0_and_spread(&map, max_cells);
        }
    }

    fn guided_e0_and_spread(map: &LightDepthMap, max_cells: usize) {
        let map = map.clone();
        let positions = [
            Vec3::new(-2.0, -2.0, 0.0),
            Vec3::new(2.0, -2.0, 0.0),
            Vec3::new(2.0, 2.0, 0.0),
            Vec3::new(-2.0, 2.0, 0.0),
        ];
        let indices = [[0u32, 1, 2], [0, 2, 3]];
        let cache = IrradianceCache::new(
            &map,
            [CacheMesh { class: PrimClass::Support, positions: &positions, indices: &indices }],
            None,
        );
        let lights = SupportLights::with_limits(&cache, &map, BUDGET, max_cells);
        eprintln!("cells of {0}×{0} pixels", lights.f);
        assert_eq!(lights.f, if max_cells == MAX_CELLS { 1 } else { 3 });
        let side = cache.plane_side(0, 0, Vec3::Z).expect("support triangle");
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        for p in [Vec3::new(1.2, 0.0, 0.0), Vec3::new(-1.0, 1.0, 0.0), Vec3::new(0.5, -1.5, 0.0)] {
            let e0 = cache.exact(p, Vec3::Z).x as f64;
            let n = 200_000;
            let (mut own, mut guided) = ([0.0f64; 2], [0.0f64; 2]);
            for _ in 0..n {
                let (u, uc) = (Vec2::new(next(), next()), next());
                let a = map.sample(u, p).map_or(0.0, |ls| support_sample_weight(&map, p, Vec3::Z, &ls).x as f64 / e0);
                let b = lights
                    .sample(&cache, &map, None, side, uc, u, p)
                    .map_or(0.0, |ls| support_sample_weight(&map, p, Vec3::Z, &ls).x as f64 / e0);
                own = [own[0] + a, own[1] + a * a];
                guided = [guided[0] + b, guided[1] + b * b];
            }
            let stats = |s: [f64; 2]| (s[0] / n as f64, s[1] / n as f64 - (s[0] / n as f64).powi(2));
            let ((m_own, v_own), (m_g, v_g)) = (stats(own), stats(guided));
            eprintln!("{p}: E[w/E0] map {m_own:.4} (var {v_own:.3}), guided {m_g:.4} (var {v_g:.3})");
            // Within the pixel-centre approximation (and 200k samples' noise) both are 1.
            assert!((m_own - 1.0).abs() < 0.01 && (m_g - 1.0).abs() < 0.01, "{p}: {m_own} {m_g}");
            assert!(v_g < v_own, "{p}: guided variance {v_g} vs {v_own}");
            if p.x > 1.0 {
                // Under the lamp: the map draws the lamp far less often than it matters here.
                assert!(v_g < 0.5 * v_own, "{p}: guided variance {v_g} vs {v_own}");
            }
        }
    }

    /// Mean and variance of `w/E0` over `n` draws of `lights` at floor point `p` (normal +Z).
    fn w_over_e0(
        lights: &SupportLights,
        cache: &IrradianceCache,
        map: &LightDepthMap,
        p: Vec3,
        n: usize,
    ) -> (f64, f64) {
        let side = cache.plane_side(0, 0, Vec3::Z).expect("support triangle");
        let e0 = cache.exact(p, Vec3::Z).x as f64;
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x2545_f491_4f6c_dd1d));
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let (u, uc) = (Vec2::new(next(), next()), next());
            let r = lights
                .sample(cache, map, None, side, uc, u, p)
                .map_or(0.0, |ls| support_sample_weight(map, p, Vec3::Z, &ls).x as f64 / e0);
            (s1, s2) = (s1 + r, s2 + r * r);
        }
        let m = s1 / n as f64;
        (m, s2 / n as f64 - m * m)
    }

    fn floor_cache(map: &LightDepthMap) -> IrradianceCache {
        const POSITIONS: [Vec3; 4] = [
            Vec3::new(-2.0, -2.0, 0.0),
            Vec3::new(2.0, -2.0, 0.0),
            Vec3::new(2.0, 2.0, 0.0),
            Vec3::new(-2.0, 2.0, 0.0),
        ];
        let indices = [[0u32, 1, 2], [0, 2, 3]];
        IrradianceCache::new(
            map,
            [CacheMesh { class: PrimClass::Support, positions: &POSITIONS, indices: &indices }],
            None,
        )
    }

    /// A plane's tiles cover its range: each tile's points fall in that tile, the floor's 4 m
    /// make 4 × 4 tiles, and points off the range take the nearest tile.
    #[test]
    fn tiles_cover_the_plane() {
        let map = room();
        let cache = floor_cache(&map);
        assert_eq!(cache.plane_tiles(0), (4, 4));
        let mut seen = [false; 16];
        for (t, seen_t) in seen.iter_mut().enumerate() {
            let (points, n) = cache.tile_points(0, true, t, 3);
            assert_eq!((points.len(), n), (9, Vec3::Z));
            for q in points {
                assert_eq!(cache.tile_of(0, q), t, "{q} of tile {t}");
                assert!(q.x.abs() < 2.0 && q.y.abs() < 2.0 && q.z.abs() < 1e-6);
                *seen_t = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(cache.tile_of(0, Vec3::new(-9.0, -9.0, 0.0)), 0);
        assert_eq!(cache.tile_of(0, Vec3::new(9.0, 9.0, 0.0)), 15);
        assert_eq!(cache.tile_of(0, Vec3::NAN), 0);
    }

    /// Tables averaged over a tile of the floor follow each receiver's own weights more closely
    /// than one table for the whole floor: `w/E0` keeps its mean of 1 and spreads less, most of
    /// all away from the lamp, whose light the whole-floor table is dominated by.
    #[test]
    fn tiled_tables_cut_the_spread_further() {
        let map = room();
        let cache = floor_cache(&map);
        let tiled = SupportLights::new(&cache, &map);
        // A budget for one untiled plane only.
        let per_table = map.width() * map.height() * 5 + 4096;
        let whole = SupportLights::with_budget(&cache, &map, 2 * per_table);
        assert_eq!((tiled.guided_planes(), whole.guided_planes()), (1, 1));
        for p in [Vec3::new(1.2, 0.0, 0.0), Vec3::new(-1.8, -1.8, 0.0), Vec3::new(-1.5, 1.0, 0.0)] {
            let ((m_t, v_t), (m_w, v_w)) =
                (w_over_e0(&tiled, &cache, &map, p, 200_000), w_over_e0(&whole, &cache, &map, p, 200_000));
            eprintln!("{p}: E[w/E0] tiled {m_t:.4} (var {v_t:.4}), whole plane {m_w:.4} (var {v_w:.4})");
            // Within four standard errors (the whole-plane table's spread near the corner is
            // heavy-tailed), plus the pixel-centre approximation's 0.5%.
            let tol = |v: f64| 4.0 * (v / 200_000.0).sqrt() + 0.005;
            assert!((m_t - 1.0).abs() < tol(v_t) && (m_w - 1.0).abs() < tol(v_w), "{p}: {m_t} {m_w}");
            assert!(v_t < 0.8 * v_w, "{p}: tiled variance {v_t} vs {v_w}");
        }
    }

    /// Within a budget for one plane's tables only the largest plane gets them; the other's
    /// samples are exactly the map's own.
    #[test]
    fn the_budget_goes_to_the_largest_planes() {
        let map = room();
        // A 4 × 4 floor and a 1 × 1 table top at height 0.7.
        let positions = [
            Vec3::new(-2.0, -2.0, 0.0),
            Vec3::new(2.0, -2.0, 0.0),
            Vec3::new(2.0, 2.0, 0.0),
            Vec3::new(-2.0, 2.0, 0.0),
            Vec3::new(0.0, 0.0, 0.7),
            Vec3::new(1.0, 0.0, 0.7),
            Vec3::new(1.0, 1.0, 0.7),
            Vec3::new(0.0, 1.0, 0.7),
        ];
        let indices = [[4u32, 5, 6], [4, 6, 7], [0, 1, 2], [0, 2, 3]];
        let cache = IrradianceCache::new(
            &map,
            [CacheMesh { class: PrimClass::Support, positions: &positions, indices: &indices }],
            None,
        );
        let per_plane = 2 * (map.width() * map.height() * 5 + 4096);
        let lights = SupportLights::with_budget(&cache, &map, per_plane);
        assert_eq!((cache.plane_count(), lights.guided_planes()), (2, 1));
        let table = cache.plane_side(0, 0, Vec3::Z).unwrap();
        let floor = cache.plane_side(0, 2, Vec3::Z).unwrap();
        assert_ne!(table.0, floor.0);
        let (p, u) = (Vec3::new(0.5, 0.5, 0.7), Vec2::new(0.3, 0.8));
        assert_eq!(lights.sample(&cache, &map, None, table, 0.9, u, p), map.sample(u, p));
        assert!(lights.sample(&cache, &map, None, floor, 0.9, u, Vec3::new(0.5, 0.5, 0.0)).is_some());
        // One side's table and the cells it read (under 40 bytes each).
        assert!(lights.heap_bytes() > 0 && lights.heap_bytes() <= per_plane / 2 + map.width() * map.height() * 40);
        assert_eq!(SupportLights::with_budget(&cache, &map, 0).guided_planes(), 0);
        // Enough for the floor's 16 tiles alone: both planes get one table first, and what is
        // left does not pay for the floor's other 15 tiles.
        let one_tiled = 16 * per_plane;
        let lights = SupportLights::with_budget(&cache, &map, one_tiled);
        assert_eq!(cache.plane_tiles(floor.0), (4, 4));
        assert_eq!(lights.guided_planes(), 2);
        assert!(lights.sides.iter().flatten().all(|s| s[0].len() == 1 && s[1].len() == 1));
        // With room for both, the floor is tiled.
        let lights = SupportLights::with_budget(&cache, &map, 17 * per_plane);
        assert_eq!(lights.sides[floor.0 as usize].as_ref().map(|s| s[0].len()), Some(16));
    }
}
