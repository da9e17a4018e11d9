//! E0(p, n): the unoccluded irradiance a support point receives from the map's reconstructed
//! lights, the denominator of the support scale factor ES = M(p̂)/E0 (eq. 3).
//!
//! E0 is an exact sum over the map's texels, each a patch facing the receiver (solid angle
//! Ω·z²/|x − p|², directional texels Ω; with emitter cosines, times cos_p/cos_o), the model the
//! map's light samples are drawn in, with two
//! regularizations that the support estimator in the integrator applies identically (see
//! [`support_light_weight`]), so that eq. 3 converges to M(p̂) where nothing blocks:
//! * texels whose *centre* lies within a slab of the receiver's tangent plane (±[`SLAB`]·z, the
//!   precision of a half-float depth) are the plane's own texels seen edge-on and contribute
//!   nothing — without this, depth noise of ±0.4 mm on a floor makes E0 spike like 1/r³ near
//!   every texel. The test is per texel, not per sampled point: a sample drawn inside a floor
//!   pixel keeps the pixel's depth and so lies up to half a pixel's footprint off the floor;
//! * a patch subtends at most its own area: Ω·z²/max(|x − p|², Ω·z²).
//!
//! The sum is evaluated lazily at the nodes of a grid laid in each support plane (coplanar
//! support triangles share one) and interpolated bilinearly; the nodes lie *in* the plane,
//! because nodes off it would see the plane's own texels edge-on at short range. Texels are
//! merged in blocks for large maps (power summed, position power-weighted). Every cached value is
//! a pure function of its key, so the cache is deterministic under any thread count.

use std::collections::HashMap;
use std::sync::{OnceLock, RwLock};

use glam::{DVec3, Vec3};

use crate::core::trig;
use crate::core::visibility::PrimClass;
use crate::map::{LightDepthMap, MapLightSample};
use crate::method::map_surfaces::{MIN_COS_ORIGIN, MapSurfaces};
use crate::shading::bsdf::Frame;

/// Half-thickness of the receiver-plane slab, relative to the light's depth.
pub const SLAB: f32 = 2e-3;

/// Does a texel whose centre is `h_centre` above the receiver's tangent plane, at `depth` from
/// the map origin, light the receiver at all (is it outside the receiver-plane slab)?
#[inline]
pub fn outside_slab(h_centre: f32, depth: f32) -> bool {
    h_centre > SLAB * depth
}

/// Weight of a positioned map light at a support receiver, shared by E0 and the estimator, for a
/// texel outside the slab ([`outside_slab`]).
///
/// `h` is the light point's height above the receiver's tangent plane (`n·(x − p)`), `d2` its
/// squared distance and `area` its patch area Ω·z². Returns the factor
/// `cos θ · dω_p / (Ω z²) = (h/d) / max(d², area)` (0 for points below the plane).
#[inline]
pub fn support_light_weight(h: f32, d2: f32, area: f32) -> f32 {
    if !(h > 0.0) || !(d2 > 0.0) {
        return 0.0;
    }
    let w = (h / d2.sqrt()) / d2.max(area);
    if w.is_finite() { w } else { 0.0 }
}

/// [`support_light_weight`] times the emitter-cosine factor ([`crate::method::map_surfaces::cos_ratio`])
/// for one positioned texel at `x` with emitter normal `e` and `inv_co` = 1/cos_o (0: facing
/// model), branch-free.
#[inline(always)]
fn texel_term(p: Vec3, n: Vec3, x: [f32; 3], area: f32, slab: f32, e: [f32; 3], inv_co: f32) -> f32 {
    let (vx, vy, vz) = (x[0] - p.x, x[1] - p.y, x[2] - p.z);
    let h = n.x * vx + n.y * vy + n.z * vz;
    let d2 = vx * vx + vy * vy + vz * vz;
    let d = d2.sqrt();
    // h > slab > 0 implies d2 ≥ h² > 0: the quotients are finite where they are used.
    let g = h / (d * d2.max(area));
    let cp = -(e[0] * vx + e[1] * vy + e[2] * vz) / d;
    let factor = if inv_co > 0.0 { cp.max(0.0) * inv_co } else { 1.0 };
    if h > slab { g * factor } else { 0.0 }
}

/// The support estimator's weight `M·cos·dω_p / pdf` of one map light sample `ls` at receiver
/// `p` with unit normal `n`, in the regularized patch model that E0 sums, so that its expectation
/// over any distribution of map lights whose pdf `ls` carries (`LightDepthMap::sample`, the
/// support guides of [`crate::method::support_lights`]) is exactly what [`IrradianceCache::exact`]
/// computes (up to the pixel-centre approximation). Zero below the horizon and for texels in the receiver's slab.
pub fn support_sample_weight(map: &LightDepthMap, p: Vec3, n: Vec3, ls: &MapLightSample) -> Vec3 {
    let cos = n.dot(ls.wi);
    if !(cos > 0.0) {
        return Vec3::ZERO;
    }
    let w = match ls.position {
        Some(x) => {
            let t = map.texel(ls.pixel.0 as usize, ls.pixel.1 as usize);
            let outside = t.position.is_some_and(|c| outside_slab(n.dot(c - p), t.depth));
            let d2 = ls.distance * ls.distance;
            let g = if outside { support_light_weight(n.dot(x - p), d2, ls.patch_area) } else { 0.0 };
            // pdf_p = q·d²/z² and patch_area = Ω·z², so M·Ωz²·g/(q·Ω) = M·g·d²/pdf_p.
            ls.radiance * (g * d2 / ls.pdf)
        }
        None => ls.radiance * (cos / ls.pdf),
    };
    if w.is_finite() { w } else { Vec3::ZERO }
}

/// Most texels kept for the sums; larger maps are merged in square blocks.
const MAX_TEXELS: usize = 32 * 1024;
/// Grid nodes along the diagonal of the support geometry's bounding box.
const GRID_PER_DIAGONAL: f32 = 192.0;
/// Side, in grid cells, of the tiles over which support-light tables are averaged
/// ([`IrradianceCache::plane_tiles`]): about a sixth of the support geometry's diagonal.
pub const TILE_CELLS: f32 = 32.0;
/// Most tiles per axis of one plane.
pub const MAX_TILES: usize = 4;

/// The tiles a plane's range `(ulo, uhi, vlo, vhi)` (grid cells) is cut into along its two axes:
/// tiles of about [`TILE_CELLS`] cells, at most [`MAX_TILES`] per axis, one for a range that is
/// not finite.
fn tiles_over((ulo, uhi, vlo, vhi): (f32, f32, f32, f32)) -> (usize, usize) {
    let n = |lo: f32, hi: f32| {
        let t = ((hi - lo) / TILE_CELLS).round();
        if t.is_finite() { (t as usize).clamp(1, MAX_TILES) } else { 1 }
    };
    (n(ulo, uhi), n(vlo, vhi))
}
const SHARDS: usize = 16;
/// Most nodes a plane side keeps in a dense array; larger grids (planes much larger than the
/// support geometry's bounding box cannot be, but a sliver plane's range might be) use the map.
const MAX_DENSE_NODES: usize = 1 << 20;

/// Texels as lights, structure-of-arrays (flat `f32` columns, so the sum vectorizes).
#[derive(Clone, Debug, Default)]
struct TexelSet {
    /// Positioned texels: world position, weight M·Ω·z² per channel (z in world units), patch
    /// area Ω·z² and the receiver-plane slab half-thickness SLAB·z.
    px: Vec<f32>,
    py: Vec<f32>,
    pz: Vec<f32>,
    wr: Vec<f32>,
    wg: Vec<f32>,
    wb: Vec<f32>,
    area: Vec<f32>,
    slab: Vec<f32>,
    /// Emitter normal (facing the map origin) and 1/cos_o, for the true-cosine patch of
    /// [`crate::method::map_surfaces`]; `inv_co = 0` keeps the facing model for that texel.
    ex: Vec<f32>,
    ey: Vec<f32>,
    ez: Vec<f32>,
    inv_co: Vec<f32>,
    /// Directional texels: unit world direction and weight M·Ω.
    dir: Vec<Vec3>,
    dir_w: Vec<Vec3>,
}

impl TexelSet {
    fn from_map(map: &LightDepthMap, surfaces: Option<&MapSurfaces>) -> TexelSet {
        let (w, h) = (map.width(), map.height());
        let f = ((w * h) as f64 / MAX_TEXELS as f64).sqrt().ceil().max(1.0) as usize;
        let mut set = TexelSet::default();
        for by in (0..h).step_by(f) {
            for bx in (0..w).step_by(f) {
                let (mut pw, mut pp, mut pl, mut pa, mut pz) = (DVec3::ZERO, DVec3::ZERO, 0.0f64, 0.0f64, 0.0f64);
                let (mut en, mut all_have_normals) = (DVec3::ZERO, true);
                let (mut dw, mut dd, mut dl) = (DVec3::ZERO, DVec3::ZERO, 0.0f64);
                for y in by..(by + f).min(h) {
                    for x_px in bx..(bx + f).min(w) {
                        let t = map.texel(x_px, y);
                        let m = t.radiance.as_dvec3() * t.solid_angle as f64;
                        let lum = crate::core::color::luminance(t.radiance) as f64 * t.solid_angle as f64 + 1e-30;
                        match t.position {
                            Some(x) => {
                                let z = t.depth as f64;
                                pw += m * z * z;
                                pa += t.solid_angle as f64 * z * z;
                                pz += z * lum;
                                pp += x.as_dvec3() * lum;
                                pl += lum;
                                match surfaces.and_then(|s| s.normal(x_px as u32, y as u32)) {
                                    Some(n) => en += n.as_dvec3() * lum,
                                    None => all_have_normals = false,
                                }
                            }
                            None => {
                                dw += m;
                                dd += t.dir_world.as_dvec3() * lum;
                                dl += lum;
                            }
                        }
                    }
                }
                if pl > 0.0 && pw.max_element() > 0.0 {
                    let x = (pp / pl).as_vec3();
                    set.px.push(x.x);
                    set.py.push(x.y);
                    set.pz.push(x.z);
                    set.wr.push(pw.x as f32);
                    set.wg.push(pw.y as f32);
                    set.wb.push(pw.z as f32);
                    set.area.push(pa as f32);
                    set.slab.push(SLAB * (pz / pl) as f32);
                    let n = en.normalize_or_zero().as_vec3();
                    let co = surfaces.map_or(0.0, |s| n.dot((s.origin() - x).normalize_or_zero()));
                    let use_normal = all_have_normals && n != Vec3::ZERO && surfaces.is_some();
                    set.ex.push(n.x);
                    set.ey.push(n.y);
                    set.ez.push(n.z);
                    set.inv_co.push(if use_normal { 1.0 / co.max(MIN_COS_ORIGIN) } else { 0.0 });
                }
                if dl > 0.0 && dw.max_element() > 0.0 {
                    set.dir.push((dd / dl).normalize_or_zero().as_vec3());
                    set.dir_w.push(dw.as_vec3());
                }
            }
        }
        set
    }

    /// The irradiance sum at `p` with unit normal `n`, in a fixed order. The positioned part is
    /// [`support_light_weight`] written branch-free over the columns, in chunks whose partial
    /// sums are added in f64.
    fn irradiance(&self, p: Vec3, n: Vec3) -> Vec3 {
        let mut total = positioned_sum(self, p, n);
        for (d, w) in self.dir.iter().zip(&self.dir_w) {
            let c = n.dot(*d);
            if c > 0.0 {
                total += (*w * c).as_dvec3();
            }
        }
        let e = total.as_vec3();
        if e.is_finite() { e } else { Vec3::ZERO }
    }
}

/// The positioned part of [`TexelSet::irradiance`]: [`support_light_weight`] written branch-free
/// over the columns in chunks whose partial sums are added in f64; compiled for AVX2 as well
/// and picked at run time.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx"))]
fn positioned_sum(set: &TexelSet, p: Vec3, n: Vec3) -> DVec3 {
    const CHUNK: usize = 512;
    let mut total = DVec3::ZERO;
    let t = set;
    let len = t.px.len();
    let mut start = 0;
    while start < len {
        let end = (start + CHUNK).min(len);
        let (px, py, pz) = (&t.px[start..end], &t.py[start..end], &t.pz[start..end]);
        let (wr, wg, wb) = (&t.wr[start..end], &t.wg[start..end], &t.wb[start..end]);
        let (area, slab) = (&t.area[start..end], &t.slab[start..end]);
        let (ex, ey, ez, ic) = (&t.ex[start..end], &t.ey[start..end], &t.ez[start..end], &t.inv_co[start..end]);
        // Eight independent lanes (a fixed summation order) so that the loop vectorizes.
        const L: usize = 8;
        let (mut ar, mut ag, mut ab) = ([0.0f32; L], [0.0f32; L], [0.0f32; L]);
        let lanes = px.len() / L * L;
        let arr = |v: &[f32], b: usize| -> [f32; L] { v[b..b + L].try_into().unwrap_or([0.0; L]) };
        for base in (0..lanes).step_by(L) {
            let (x, y, z) = (arr(px, base), arr(py, base), arr(pz, base));
            let (a, sl) = (arr(area, base), arr(slab, base));
            let (r, gg, b) = (arr(wr, base), arr(wg, base), arr(wb, base));
            let (e0, e1, e2, ic8) = (arr(ex, base), arr(ey, base), arr(ez, base), arr(ic, base));
            for lane in 0..L {
                let g = texel_term(
                    p,
                    n,
                    [x[lane], y[lane], z[lane]],
                    a[lane],
                    sl[lane],
                    [e0[lane], e1[lane], e2[lane]],
                    ic8[lane],
                );
                ar[lane] += r[lane] * g;
                ag[lane] += gg[lane] * g;
                ab[lane] += b[lane] * g;
            }
        }
        for i in lanes..px.len() {
            let g = texel_term(p, n, [px[i], py[i], pz[i]], area[i], slab[i], [ex[i], ey[i], ez[i]], ic[i]);
            ar[0] += wr[i] * g;
            ag[0] += wg[i] * g;
            ab[0] += wb[i] * g;
        }
        let (ar, ag, ab) = (ar.iter().sum::<f32>(), ag.iter().sum::<f32>(), ab.iter().sum::<f32>());
        total += DVec3::new(ar as f64, ag as f64, ab as f64);
        start = end;
    }
    total
}

#[derive(Clone, Copy, Debug)]
struct Plane {
    frame: Frame,
    /// Signed offset of the plane along `frame.n`.
    offset: f32,
}

/// A grid node: plane, side (front?) and integer coordinates in the plane.
type NodeKey = (u32, bool, i32, i32);

/// The nodes of one side of one plane that its triangles can touch, filled on first use:
/// node `(i, j)` is `nodes[(i − i0) + (j − j0)·ni]`.
#[derive(Debug)]
struct DenseNodes {
    i0: i32,
    j0: i32,
    ni: i32,
    nj: i32,
    nodes: Vec<OnceLock<Vec3>>,
}

impl DenseNodes {
    #[inline]
    fn slot(&self, i: i32, j: i32) -> Option<&OnceLock<Vec3>> {
        let (di, dj) = (i.wrapping_sub(self.i0), j.wrapping_sub(self.j0));
        if di < 0 || dj < 0 || di >= self.ni || dj >= self.nj {
            return None;
        }
        self.nodes.get(di as usize + dj as usize * self.ni as usize)
    }
}

/// Lazily filled E0 on a grid in every support plane.
#[derive(Debug)]
pub struct IrradianceCache {
    texels: TexelSet,
    planes: Vec<Plane>,
    /// Per mesh, per triangle: its plane, or `u32::MAX` (not support / degenerate).
    tri_plane: Vec<Vec<u32>>,
    cell: f32,
    /// Per plane, `[back, front]` node arrays (`None`: that plane's range is too large).
    dense: Vec<[Option<DenseNodes>; 2]>,
    /// Per plane, the range of its triangles' in-plane coordinates (cell units): u min, u max,
    /// v min, v max.
    extent: Vec<(f32, f32, f32, f32)>,
    /// Per plane, its tiles along its two axes ([`Self::plane_tiles`]).
    tiles: Vec<(usize, usize)>,
    /// Per plane, the total area of its triangles.
    area: Vec<f64>,
    /// Nodes outside the dense arrays.
    shards: Vec<RwLock<HashMap<NodeKey, Vec3>>>,
}

/// One mesh as the cache sees it.
pub struct CacheMesh<'a> {
    pub class: PrimClass,
    pub positions: &'a [Vec3],
    pub indices: &'a [[u32; 3]],
}

impl IrradianceCache {
    /// Build for the support meshes among `meshes` (all meshes, in engine geometry order).
    /// `surfaces` gives the texels' emitter normals ([`crate::method::map_surfaces`]); `None` keeps the
    /// facing-patch model for all of them.
    pub fn new<'a>(
        map: &LightDepthMap,
        meshes: impl IntoIterator<Item = CacheMesh<'a>>,
        surfaces: Option<&MapSurfaces>,
    ) -> IrradianceCache {
        let mut planes = Vec::new();
        let mut plane_ids: HashMap<(i32, i32, i32, i64), u32> = HashMap::new();
        let mut tri_plane = Vec::new();
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let mut all: Vec<(Vec3, f32, [Vec3; 3])> = Vec::new();
        for m in meshes {
            let mut ids = Vec::new();
            if m.class == PrimClass::Support {
                ids.reserve(m.indices.len());
                for t in m.indices {
                    let get = |i: u32| m.positions.get(i as usize).copied();
                    let (Some(a), Some(b), Some(c)) = (get(t[0]), get(t[1]), get(t[2])) else {
                        ids.push(u32::MAX);
                        continue;
                    };
                    let n = (b - a).cross(c - a).normalize_or_zero();
                    if n == Vec3::ZERO || !n.is_finite() {
                        ids.push(u32::MAX);
                        continue;
                    }
                    lo = lo.min(a.min(b).min(c));
                    hi = hi.max(a.max(b).max(c));
                    all.push((n, n.dot(a), [a, b, c]));
                    ids.push(0);
                }
            }
            tri_plane.push(ids);
        }
        let diag = (hi - lo).length();
        let cell = if diag.is_finite() && diag > 0.0 { diag / GRID_PER_DIAGONAL } else { 1.0 };
        // Group coplanar triangles: normal quantized to 1e-4, offset to a tenth of a cell. Track
        // each plane's range of node coordinates.
        let mut ranges: Vec<(f32, f32, f32, f32)> = Vec::new();
        let mut k = 0;
        let mut areas: Vec<f64> = Vec::new();
        for ids in tri_plane.iter_mut() {
            for id in ids.iter_mut() {
                if *id == u32::MAX {
                    continue;
                }
                let (n, d, verts) = all[k];
                k += 1;
                let q = |x: f32| (x * 1e4).round() as i32;
                let key = (q(n.x), q(n.y), q(n.z), (d / (0.1 * cell)).round() as i64);
                *id = *plane_ids.entry(key).or_insert_with(|| {
                    planes.push(Plane { frame: Frame::from_normal(n), offset: d });
                    ranges.push((f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY));
                    areas.push(0.0);
                    planes.len() as u32 - 1
                });
                areas[*id as usize] += 0.5 * (verts[1] - verts[0]).cross(verts[2] - verts[0]).length() as f64;
                let (pl, r) = (&planes[*id as usize], &mut ranges[*id as usize]);
                for v in verts {
                    let (u, w) = (pl.frame.t.dot(v) / cell, pl.frame.b.dot(v) / cell);
                    *r = (r.0.min(u), r.1.max(u), r.2.min(w), r.3.max(w));
                }
            }
        }
        // Dense node arrays over each plane's range, one cell of margin (rounding at the edges).
        let dense = ranges
            .iter()
            .map(|&(ulo, uhi, vlo, vhi)| {
                let side = || {
                    let (i0, i1) = (ulo.floor() - 1.0, uhi.floor() + 2.0);
                    let (j0, j1) = (vlo.floor() - 1.0, vhi.floor() + 2.0);
                    let (ni, nj) = (i1 - i0 + 1.0, j1 - j0 + 1.0);
                    let ok = [i0, i1, j0, j1].iter().all(|x| x.is_finite() && x.abs() < 1e8)
                        && (ni as f64) * (nj as f64) <= MAX_DENSE_NODES as f64;
                    ok.then(|| DenseNodes {
                        i0: i0 as i32,
                        j0: j0 as i32,
                        ni: ni as i32,
                        nj: nj as i32,
                        nodes: (0..(ni * nj) as usize).map(|_| OnceLock::new()).collect(),
                    })
                };
                [side(), side()]
            })
            .collect();
        IrradianceCache {
            texels: TexelSet::from_map(map, surfaces),
            planes,
            tri_plane,
            cell,
            dense,
            tiles: ranges.iter().map(|&r| tiles_over(r)).collect(),
            extent: ranges,
            area: areas,
            shards: (0..SHARDS).map(|_| RwLock::new(HashMap::new())).collect(),
        }
    }

    /// Number of support planes found.
    pub fn plane_count(&self) -> usize {
        self.planes.len()
    }

    /// Total area of `plane`'s triangles (0 for an unknown plane).
    pub fn plane_area(&self, plane: u32) -> f64 {
        self.area.get(plane as usize).copied().unwrap_or(0.0)
    }

    /// The support plane of triangle `prim` of mesh `mesh` and its side that unit `toward` points
    /// to (`true`: the front); `None` if the triangle is not a support triangle.
    #[inline]
    pub fn plane_side(&self, mesh: u32, prim: u32, toward: Vec3) -> Option<(u32, bool)> {
        let plane = *self.tri_plane.get(mesh as usize)?.get(prim as usize)?;
        let pl = self.planes.get(plane as usize)?;
        Some((plane, pl.frame.n.dot(toward) >= 0.0))
    }

    /// `k × k` points spread over the range of `plane`'s triangles, and the unit normal of its
    /// side `front`.
    pub fn plane_points(&self, plane: u32, front: bool, k: usize) -> (Vec<Vec3>, Vec3) {
        self.points_in(plane, front, k, self.extent[plane as usize])
    }

    /// The tiles `plane`'s range is cut into along its two axes: tiles of about [`TILE_CELLS`]
    /// grid cells, at most [`MAX_TILES`] per axis, and one for a plane without a finite range.
    pub fn plane_tiles(&self, plane: u32) -> (usize, usize) {
        self.tiles.get(plane as usize).copied().unwrap_or((1, 1))
    }

    /// The tile of `plane` ([`Self::plane_tiles`], numbered along the first axis first) that
    /// holds point `p`; points off the range take the nearest tile.
    #[inline]
    pub fn tile_of(&self, plane: u32, p: Vec3) -> usize {
        let (tu, tv) = self.plane_tiles(plane);
        if tu * tv == 1 {
            return 0;
        }
        let pl = &self.planes[plane as usize];
        let (ulo, uhi, vlo, vhi) = self.extent[plane as usize];
        // NaN casts to 0: the first tile.
        let at = |x: f32, lo: f32, hi: f32, n: usize| (((x - lo) / (hi - lo) * n as f32) as usize).min(n - 1);
        at(pl.frame.t.dot(p) / self.cell, ulo, uhi, tu) + tu * at(pl.frame.b.dot(p) / self.cell, vlo, vhi, tv)
    }

    /// [`Self::plane_points`] over tile `tile` of `plane` only.
    pub fn tile_points(&self, plane: u32, front: bool, tile: usize, k: usize) -> (Vec<Vec3>, Vec3) {
        let (tu, tv) = self.plane_tiles(plane);
        let (ulo, uhi, vlo, vhi) = self.extent[plane as usize];
        let (iu, iv) = ((tile % tu) as f32, ((tile / tu) % tv) as f32);
        let (du, dv) = ((uhi - ulo) / tu as f32, (vhi - vlo) / tv as f32);
        self.points_in(plane, front, k, (ulo + du * iu, ulo + du * (iu + 1.0), vlo + dv * iv, vlo + dv * (iv + 1.0)))
    }

    /// `k × k` points spread over the range `(ulo, uhi, vlo, vhi)` (in grid cells) of `plane`.
    fn points_in(
        &self,
        plane: u32,
        front: bool,
        k: usize,
        (ulo, uhi, vlo, vhi): (f32, f32, f32, f32),
    ) -> (Vec<Vec3>, Vec3) {
        let pl = &self.planes[plane as usize];
        let at = |lo: f32, hi: f32, i: usize| (lo + (hi - lo) * (i as f32 + 0.5) / k as f32) * self.cell;
        let points = (0..k * k)
            .map(|i| pl.frame.n * pl.offset + pl.frame.t * at(ulo, uhi, i % k) + pl.frame.b * at(vlo, vhi, i / k))
            .filter(|p| p.is_finite())
            .collect();
        (points, if front { pl.frame.n } else { -pl.frame.n })
    }

    /// Exact (uncached) E0 at `p` with unit normal `n`.
    pub fn exact(&self, p: Vec3, n: Vec3) -> Vec3 {
        self.texels.irradiance(p, n)
    }

    /// The value at node `(i, j)` of `plane`'s grid on side `front`.
    fn node_value(&self, plane: u32, front: bool, i: i32, j: i32) -> Vec3 {
        let pl = &self.planes[plane as usize];
        let n = if front { pl.frame.n } else { -pl.frame.n };
        let p = pl.frame.n * pl.offset + pl.frame.t * (i as f32 * self.cell) + pl.frame.b * (j as f32 * self.cell);
        self.texels.irradiance(p, n)
    }

    #[inline]
    fn node(&self, plane: u32, front: bool, i: i32, j: i32) -> Vec3 {
        if let Some(slot) = self.dense[plane as usize][front as usize].as_ref().and_then(|d| d.slot(i, j)) {
            return *slot.get_or_init(|| self.node_value(plane, front, i, j));
        }
        let key: NodeKey = (plane, front, i, j);
        let h = (plane as usize).wrapping_mul(31)
            ^ (i as usize).wrapping_mul(73_856_093)
            ^ (j as usize).wrapping_mul(19_349_663);
        let shard = &self.shards[h % SHARDS];
        if let Some(v) = shard.read().ok().and_then(|m| m.get(&key).copied()) {
            return v;
        }
        let v = self.node_value(plane, front, i, j);
        if let Ok(mut m) = shard.write() {
            m.insert(key, v);
        }
        v
    }

    /// E0 at point `p` of triangle `prim` of mesh `mesh`, on the side of the triangle that
    /// unit `toward` points to. Returns E0 and the unit normal it was computed for; `None` if the
    /// triangle is not a support triangle.
    pub fn e0(&self, mesh: u32, prim: u32, p: Vec3, toward: Vec3) -> Option<(Vec3, Vec3)> {
        Some(self.e0_on(self.plane_side(mesh, prim, toward)?, p))
    }

    /// E0 at point `p` on side `(plane, front)`, as [`Self::plane_side`] gives it, and that
    /// side's normal.
    pub fn e0_on(&self, (plane, front): (u32, bool), p: Vec3) -> (Vec3, Vec3) {
        let pl = &self.planes[plane as usize];
        let n = if front { pl.frame.n } else { -pl.frame.n };
        let u = pl.frame.t.dot(p) / self.cell;
        let v = pl.frame.b.dot(p) / self.cell;
        if !(u.is_finite() && v.is_finite()) || u.abs() > 1e9 || v.abs() > 1e9 {
            return (self.exact(p, n), n);
        }
        let (i0, j0) = (trig::floor(u), trig::floor(v));
        let (fu, fv) = (u - i0, v - j0);
        let (i0, j0) = (i0 as i32, j0 as i32);
        let e00 = self.node(plane, front, i0, j0);
        let e10 = self.node(plane, front, i0 + 1, j0);
        let e01 = self.node(plane, front, i0, j0 + 1);
        let e11 = self.node(plane, front, i0 + 1, j0 + 1);
        let e = (e00 * (1.0 - fu) + e10 * fu) * (1.0 - fv) + (e01 * (1.0 - fu) + e11 * fu) * fv;
        (e, n)
    }
}
