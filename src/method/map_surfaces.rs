//! The surfaces the map's lights lie on: for each map pixel, the unit normal of the environment
//! or support mesh its light point lies on (else of the surface the map's depths describe), and
//! whether that mesh is support.
//!
//! The facing model takes every map pixel to be a patch *facing the receiver*. That weights a pixel by
//! its area as seen from the capture point, which is wrong whenever the receiver sees the
//! surface at another angle. Example: a ceiling lamp seen obliquely from the capture point (cos
//! 0.53) but nearly head-on from the floor under an object (cos 0.85) gets about 0.6 of its
//! share of the floor's irradiance, so the shadows of synthetic objects come out far too light.
//! Where the room is modelled, the true patch is known. It is the pixel's footprint on that mesh,
//! of area Ω·z²/cos_o, seen from a receiver p at cos_p, so its solid angle at p is the facing-patch
//! one times [`cos_ratio`] = cos_p/cos_o. With `Options::emitter_cosines` (the scene's
//! `light_patches = "surface"`, the default), NEE, the MIS pdfs, E0 and the support estimator all
//! go through that one factor. Pixels on no modelled surface within tolerance take the normal
//! of the surface the map's depths describe (walls a user did not model); pixels with neither
//! (silhouettes, the poles) keep the facing model. The support bits are always used (see `Integrator::texel_on_support`).
//!
//! The scan casts one ray per map pixel from the map origin, once per render, looking past the
//! synthetic objects (the map was captured without them). At a silhouette, where the pixel's
//! depth (the nearest it saw) belongs to a near surface that its centre ray misses, 16 more rays
//! across the pixel find which surface that depth lies on.

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::RayEngine;
use crate::core::ray::Ray;
use crate::core::visibility::PrimClass;
use crate::map::{HIDDEN_MARGIN, LightDepthMap};

/// Smallest emitter cosine towards the map origin that is trusted: a surface seen more obliquely
/// than ~84° from the capture point has a footprint the map cannot resolve.
pub const MIN_COS_ORIGIN: f32 = 0.1;

/// Solid angle at `p` of a light patch at `x` on a surface with unit normal `n` (facing the map
/// `origin`), relative to the facing-patch model: cos_p / cos_o. Zero when the surface faces
/// away from `p`.
#[inline]
pub fn cos_ratio(n: Vec3, origin: Vec3, x: Vec3, p: Vec3) -> f32 {
    let cp = n.dot((p - x).normalize_or_zero());
    let co = n.dot((origin - x).normalize_or_zero()).max(MIN_COS_ORIGIN);
    let r = cp.max(0.0) / co;
    if r.is_finite() { r } else { 0.0 }
}

/// Largest relative depth step from a pixel to a neighbour that still counts as the same surface
/// for [`depth_gradient_normal`]: above the few percent a wall's depth changes between pixels at
/// grazing angles, below the jump from an object to the wall behind it.
const SAME_SURFACE: f32 = 0.1;

/// Per map pixel: the emitter normal and 1/cos_o, the cosine towards the map origin at the
/// pixel's centre (at least [`MIN_COS_ORIGIN`]), in 8 bytes (`encode`); whether its depth lies on
/// a modelled mesh (found by its centre ray, whose normal it then takes, or at a silhouette by
/// rays across the pixel); the support bit; the silhouette and crease bits; and, per bilinear
/// footprint, whether it shows one surface throughout.
#[derive(Clone, Debug)]
pub struct MapSurfaces {
    width: usize,
    origin: Vec3,
    emit: Vec<[i16; 4]>,
    modelled: Vec<u64>,
    support: Vec<u64>,
    /// Pixels with a neighbour more than [`HIDDEN_MARGIN`] deeper: their radiance blends the
    /// near surface with what lies behind its edge.
    silhouette: Vec<u64>,
    /// Pixels next to another surface (a neighbour's emitter normal more than
    /// [`SAME_SURFACE_ANGLE`] off their own): at a crease such as the foot of a wall there is no
    /// depth step, but the pixel's footprint may straddle it, so its radiance blends both sides.
    crease: Vec<u64>,
    /// Per pixel `(x0, y0)`, is the bilinear footprint it starts ([`uniform_footprint`]) one
    /// surface throughout?
    ///
    /// [`uniform_footprint`]: MapSurfaces::uniform_footprint
    uniform: Vec<u64>,
    agreement: DepthAgreement,
}

/// Bit `i` of bitset `b`.
#[inline]
fn bit(b: &[u64], i: usize) -> bool {
    b.get(i / 64).is_some_and(|w| w & (1 << (i % 64)) != 0)
}

/// The normal of the surface a positioned map pixel lies on, from the depths of its neighbours
/// (facing the map `origin`); `None` at the poles, for directional pixels and where no neighbour
/// across a row and a column lies within [`SAME_SURFACE`] of its depth (a silhouette).
fn depth_gradient_normal(map: &LightDepthMap, origin: Vec3, x: usize, y: usize) -> Option<Vec3> {
    let (w, h) = (map.width(), map.height());
    if y == 0 || y + 1 >= h || w < 3 {
        return None;
    }
    let at = |x: usize, y: usize| {
        let t = map.texel(x, y);
        t.position.map(|p| (p, t.depth))
    };
    let (p, z) = at(x, y)?;
    let near = |q: Option<(Vec3, f32)>| q.filter(|&(_, zq)| (zq - z).abs() <= SAME_SURFACE * z).map(|(q, _)| q);
    // Central difference where both neighbours are on the surface, one-sided where one is.
    let diff = |a: Option<Vec3>, b: Option<Vec3>| match (a, b) {
        (Some(a), Some(b)) => Some(b - a),
        (Some(a), None) => Some(p - a),
        (None, Some(b)) => Some(b - p),
        (None, None) => None,
    };
    let du = diff(near(at((x + w - 1) % w, y)), near(at((x + 1) % w, y)))?;
    let dv = diff(near(at(x, y - 1)), near(at(x, y + 1)))?;
    let mut n = du.cross(dv).normalize_or_zero();
    if n == Vec3::ZERO || !n.is_finite() {
        return None;
    }
    if n.dot(origin - p) < 0.0 {
        n = -n;
    }
    Some(n)
}

/// The normal (facing the map `origin`) of the environment or support mesh that the light of
/// positioned texel `t` lies on, looking past synthetic geometry (the map was captured without
/// it), and whether that mesh is support; `None` where the first such hit is not within
/// tolerance of the texel's depth; and the distance to that first hit, if there is one (for
/// [`DepthAgreement`]).
fn modelled_normal<E: RayEngine>(
    engine: &E,
    class_of: &(impl Fn(u32) -> PrimClass + Sync),
    origin: Vec3,
    t: &crate::map::Texel,
) -> (Option<Vec3>, bool, Option<(f32, Vec3)>) {
    let Some(hit) = first_modelled_hit(engine, class_of, Ray::new(origin, t.dir_world)) else {
        return (None, false, None);
    };
    let mut n = hit.ng.normalize_or_zero();
    if n.dot(t.dir_world) > 0.0 {
        n = -n;
    }
    if (hit.t - t.depth).abs() >= depth_tolerance(t) {
        return (None, false, Some((hit.t, n)));
    }
    ((n != Vec3::ZERO).then_some(n), class_of(hit.geom_id) == PrimClass::Support, Some((hit.t, n)))
}

/// How the map's depths agree with the modelled meshes around its origin: a map whose depth is
/// in other units than the scene (`[map] scale`), or placed or turned otherwise than the room
/// (`origin`, `rotation`, `up`), finds almost none of its pixels on the meshes; then the room's
/// points the map cannot see, its support pixels and its lights' surfaces are all taken wrongly
/// (with `scale = 100` on the default scene the table top is painted onto the floor), with
/// nothing else to tell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthAgreement {
    /// Positioned pixels (those with a finite depth).
    pub scanned: usize,
    /// Positioned pixels whose centre ray from the map origin meets a modelled mesh.
    pub seen: usize,
    /// Of those, the pixels whose depth is that hit's distance (within the scan's tolerance).
    pub agreeing: usize,
    /// The median, over `seen`, of the pixel's depth over the hit's distance.
    pub median_ratio: f32,
    /// Which of the placement's parts most likely makes the depths disagree, where fewer than
    /// [`Misfit::CHECK_BELOW`] of the seen pixels agree ([`Misfit::diagnose`]).
    pub misfit: Option<Misfit>,
}

impl DepthAgreement {
    /// Nothing scanned (maps built in tests).
    pub const NONE: DepthAgreement =
        DepthAgreement { scanned: 0, seen: 0, agreeing: 0, median_ratio: f32::NAN, misfit: None };

    /// Fewer agreeing pixels than this share of those seen is a map that does not fit the room.
    /// On the default scene a capture of the modelled room agrees at 99.8% of them; the same map
    /// with its origin moved by 20 cm agrees at 82%, by 1 m at 67%, turned by 10° at 75% and by
    /// 90° at 55% (a box room is nearly symmetric), and with `scale = 100` at none. Unmodelled
    /// real objects (furniture left out) and a rough model take a share too, so the test is for
    /// gross mistakes: depth in other units above all.
    pub const MIN_SHARE: f64 = 0.5;

    /// A sentence for the user when the map, whose origin is `origin` (world space), does not
    /// fit the modelled meshes; `None` when it does, or when too few pixels see a mesh to tell
    /// (1 to 63). When no pixel at all sees one, the origin is not in the modelled place (a capture point in other units or axes
    /// than the scene, or mistyped): every light is then placed around the wrong point, and
    /// the scan has nothing to compare.
    pub fn warning(&self, origin: Vec3) -> Option<String> {
        if self.seen == 0 && self.scanned >= 64 {
            // Short forms for far-off values: 1e30, not 31 digits.
            let num =
                |v: f32| if v != 0.0 && !(1e-3..1e6).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") };
            let o = origin;
            return Some(format!(
                "none of the map's {} pixels with a depth sees a modelled (support or environment) mesh from the map origin [{}, {}, {}]: check [map] origin (the capture point, in the scene's units), up and rotation",
                self.scanned,
                num(o.x),
                num(o.y),
                num(o.z)
            ));
        }
        if self.seen < 64 {
            return None;
        }
        let share = self.agreeing as f64 / self.seen as f64;
        let r = self.median_ratio;
        // A placement a little off (an origin some centimetres away, a rotation of a few degrees)
        // leaves most pixels within the scan's tolerance: it is told when the diagnosis is clear.
        let clear = self.misfit.filter(|m| m.significant());
        if share >= Self::MIN_SHARE && clear.is_none() {
            return None;
        }
        let hint = if let Some(m) = clear.filter(|_| (0.8..=1.25).contains(&r)) {
            m.hint(origin)
        } else if (0.8..=1.25).contains(&r) {
            "the distances match, so check [map] origin, rotation and up".to_string()
        } else {
            format!(
                "the map's depth is a median {} times the meshes' distance there: check [map] scale (world units per map depth unit) and origin",
                if (1e-3..1e4).contains(&r) { format!("{r:.3}") } else { format!("{r:.2e}") }
            )
        };
        Some(format!(
            "the map's depth lies on the modelled meshes at only {} of the {} pixels that see one from the map origin ({:.0}%); {hint}",
            self.agreeing,
            self.seen,
            100.0 * self.agreeing as f64 / self.seen as f64
        ))
    }
}

/// One map pixel's disagreement with the meshes, for [`Misfit::diagnose`]: its world direction
/// from the origin, its depth and the distance to the modelled hit along it (world units), and
/// the hit's unit normal (facing the origin).
#[derive(Clone, Copy, Debug)]
pub struct MisfitSample {
    pub dir: Vec3,
    pub depth: f32,
    pub hit: f32,
    pub normal: Vec3,
}

/// Which part of the map's placement is most likely off, and by how much: the depths' disagreement
/// with the meshes fitted, one cause at a time, to first order. For a pixel in direction ω whose
/// ray from the origin meets a plane of normal n at distance t, a map depth z off from t by
/// `e = z − t` is, for
///
/// - a scale off by a factor `1 + a`: `e = a·t`;
/// - an origin off by δ (the capture point was at `origin − δ`): `e = n·δ / n·ω`;
/// - a rotation off by the small rotation vector ε (the map turned by ε too far):
///   `e = t·(ω × n)·ε / n·ω`.
///
/// Each is fitted by least squares over the pixels whose disagreement is below 30 % of their
/// distance (beyond, the ray met another surface than the map saw) and not grazing, trimmed
/// twice of its worst fifth; the cause whose fit leaves the smallest mean absolute residual is
/// the likely one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Misfit {
    pub cause: MisfitCause,
    /// The scale the depths fit (`[map] scale` over `1 + a`).
    pub scale: f32,
    /// The origin's offset δ: the depths fit a capture point at `origin − δ`.
    pub offset: Vec3,
    /// The rotation vector ε (radians): the depths fit the map turned back by it.
    pub rotation: Vec3,
    /// The mean absolute disagreement left by the likely cause's fit over the mean absolute
    /// disagreement, in [0, 1] (small: the cause explains it).
    pub left: f32,
    /// The median distance of the pixels fitted (world units).
    pub median_distance: f32,
}

/// A sample's disagreement `e`, its distance `t`, and its rows of the origin and the rotation
/// models ([`Misfit`]).
type MisfitRow = (f64, f64, [f64; 3], [f64; 3]);

/// The part of the placement [`Misfit`] points at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MisfitCause {
    Scale,
    Origin,
    Rotation,
}

impl Misfit {
    /// The diagnosis is made where fewer than this share of the seen pixels agree: a capture of
    /// the modelled room agrees at 99.8 %.
    pub const CHECK_BELOW: f64 = 0.95;

    /// The fit of the likely cause to `samples`, `scale` being the map's `[map] scale`; `None`
    /// with too few usable samples.
    pub fn diagnose(samples: &[MisfitSample], scale: f32) -> Option<Misfit> {
        // Per sample: e, t, the origin row g and the rotation row h (f64).
        let rows: Vec<MisfitRow> = samples
            .iter()
            .filter_map(|s| {
                let (t, e) = (s.hit as f64, (s.depth - s.hit) as f64);
                let nw = s.normal.dot(s.dir) as f64;
                if !(e.abs() < 0.3 * t && nw < -0.25 && t > 0.0) {
                    return None;
                }
                let g = (s.normal.as_dvec3() / nw).to_array();
                let h = (s.dir.cross(s.normal).as_dvec3() * (t / nw)).to_array();
                Some((e, t, g, h))
            })
            .collect();
        if rows.len() < 64 {
            return None;
        }
        let median = |mut v: Vec<f64>| {
            let k = v.len() / 2;
            *v.select_nth_unstable_by(k, f64::total_cmp).1
        };
        // Mean absolute disagreements: pixels a cause leaves in agreement (the floor and the
        // ceiling, for an origin off along a wall's normal) weigh nothing in any fit, where a
        // median would be theirs.
        fn mean(v: impl Iterator<Item = f64>) -> f64 {
            let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
            s / n.max(1) as f64
        }
        let base = mean(rows.iter().map(|r| r.0.abs()));
        if !(base > 0.0) {
            return None;
        }
        let mut distances: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let median_distance = median(std::mem::take(&mut distances));
        // A 3-parameter trimmed least-squares fit of e to the rows `pick` gives.
        let fit3 = |pick: &dyn Fn(&MisfitRow) -> [f64; 3]| {
            let mut keep: Vec<bool> = vec![true; rows.len()];
            let mut x = glam::DVec3::ZERO;
            for _ in 0..3 {
                let (mut a, mut b) = (glam::DMat3::ZERO, glam::DVec3::ZERO);
                for (r, _) in rows.iter().zip(&keep).filter(|(_, k)| **k) {
                    let g = glam::DVec3::from_array(pick(r));
                    a += glam::DMat3::from_cols(g * g.x, g * g.y, g * g.z);
                    b += g * r.0;
                }
                if a.determinant().abs() < 1e-12 * a.col(0).length().max(1e-300).powi(3) {
                    return None;
                }
                x = a.inverse() * b;
                let res: Vec<f64> =
                    rows.iter().map(|r| (r.0 - glam::DVec3::from_array(pick(r)).dot(x)).abs()).collect();
                let cut = {
                    let mut v = res.clone();
                    let k = v.len() * 4 / 5;
                    *v.select_nth_unstable_by(k, f64::total_cmp).1
                };
                keep = res.iter().map(|&v| v <= cut).collect();
            }
            let left = mean(rows.iter().map(|r| (r.0 - glam::DVec3::from_array(pick(r)).dot(x)).abs()));
            Some((x, left))
        };
        let scale_fit = {
            // e = a·t, trimmed the same way.
            let mut a = 0.0;
            let mut keep: Vec<bool> = vec![true; rows.len()];
            for _ in 0..3 {
                let (num, den) = rows
                    .iter()
                    .zip(&keep)
                    .filter(|(_, k)| **k)
                    .fold((0.0, 0.0), |(n, d), (r, _)| (n + r.0 * r.1, d + r.1 * r.1));
                a = num / den.max(1e-300);
                let res: Vec<f64> = rows.iter().map(|r| (r.0 - a * r.1).abs()).collect();
                let mut v = res.clone();
                let k = v.len() * 4 / 5;
                let cut = *v.select_nth_unstable_by(k, f64::total_cmp).1;
                keep = res.iter().map(|&v| v <= cut).collect();
            }
            (a, mean(rows.iter().map(|r| (r.0 - a * r.1).abs())))
        };
        let origin_fit = fit3(&|r| r.2);
        let rotation_fit = fit3(&|r| r.3);
        let mut best = (MisfitCause::Scale, scale_fit.1);
        if let Some((_, l)) = origin_fit
            && l < best.1
        {
            best = (MisfitCause::Origin, l);
        }
        if let Some((_, l)) = rotation_fit
            && l < best.1
        {
            best = (MisfitCause::Rotation, l);
        }
        Some(Misfit {
            cause: best.0,
            scale: (scale as f64 / (1.0 + scale_fit.0)) as f32,
            offset: origin_fit.map_or(Vec3::ZERO, |f| f.0.as_vec3()),
            rotation: rotation_fit.map_or(Vec3::ZERO, |f| f.0.as_vec3()),
            left: (best.1 / base) as f32,
            median_distance: median_distance as f32,
        })
    }

    /// Is the diagnosis clear enough to tell: the likely cause leaves at most half the
    /// disagreement, and its size matters (a scale 2 % off, an origin 1.5 % of the distances
    /// off, a rotation of 1°)?
    pub fn significant(&self) -> bool {
        let size = match self.cause {
            MisfitCause::Scale => true,
            MisfitCause::Origin => self.offset.length() > 0.015 * self.median_distance,
            MisfitCause::Rotation => self.rotation.length() > 1f32.to_radians(),
        };
        self.left <= 0.5 && size
    }

    /// What to tell the user, for a map whose origin is `origin`.
    pub fn hint(&self, origin: Vec3) -> String {
        match self.cause {
            MisfitCause::Scale => format!(
                "most likely the scale is off: the depths fit [map] scale = {:.4} (check the map's depth units)",
                self.scale
            ),
            MisfitCause::Origin => {
                let o = origin - self.offset;
                format!(
                    "most likely the origin is off: the depths fit a capture point {:.3} away, at [{:.3}, {:.3}, {:.3}] (check [map] origin)",
                    self.offset.length(),
                    o.x,
                    o.y,
                    o.z
                )
            }
            MisfitCause::Rotation => {
                let (angle, axis) = (self.rotation.length(), self.rotation.normalize_or_zero());
                format!(
                    "most likely the rotation is off: the depths fit the map turned back by {:.1}° about [{:.2}, {:.2}, {:.2}] (check [map] rotation and up)",
                    angle.to_degrees(),
                    axis.x,
                    axis.y,
                    axis.z
                )
            }
        }
    }
}

/// Up to about 65 536 pixels of `map`, on a regular grid, that see a modelled mesh from the map
/// origin, as [`MisfitSample`]s.
fn misfit_samples<E: RayEngine>(
    map: &LightDepthMap,
    engine: &E,
    class_of: &(impl Fn(u32) -> PrimClass + Sync),
) -> Vec<MisfitSample> {
    let (w, h) = (map.width(), map.height());
    let stride = ((w * h) as f64 / 65536.0).sqrt().ceil().max(1.0) as usize;
    let origin = map.transform().origin;
    (0..h.div_ceil(stride))
        .into_par_iter()
        .flat_map_iter(|j| (0..w.div_ceil(stride)).map(move |i| (i * stride, j * stride)))
        .filter_map(|(x, y)| {
            let t = map.texel(x, y);
            t.position?;
            let hit = first_modelled_hit(engine, class_of, Ray::new(origin, t.dir_world))?;
            let mut n = hit.ng.normalize_or_zero();
            if n.dot(t.dir_world) > 0.0 {
                n = -n;
            }
            Some(MisfitSample { dir: t.dir_world, depth: t.depth, hit: hit.t, normal: n })
        })
        .collect()
}

/// Per scanned pixel, its flag bits and its depth over the distance to its modelled hit.
type FlagsAndRatios = (Vec<u8>, Vec<f32>);

/// [`DepthAgreement`] over the scanned pixels: per pixel, does the centre ray's hit agree, and
/// its depth over the hit's distance (NaN without a hit).
fn depth_agreement(agrees: impl Iterator<Item = (bool, bool)>, mut ratios: Vec<f32>) -> DepthAgreement {
    let (mut agreeing, mut scanned) = (0, 0);
    for ((positioned, a), r) in agrees.zip(&ratios) {
        agreeing += (a && r.is_finite()) as usize;
        scanned += positioned as usize;
    }
    ratios.retain(|r| r.is_finite());
    let seen = ratios.len();
    let median_ratio = if seen == 0 { f32::NAN } else { *ratios.select_nth_unstable_by(seen / 2, f32::total_cmp).1 };
    DepthAgreement { scanned, seen, agreeing, median_ratio, misfit: None }
}

/// Largest angle between a receiver's normal and a map pixel's emitter normal for the pixel to
/// count as showing the receiver's surface ([`MapSurfaces::shows_surface`]), in degrees: well
/// above the quantization and depth-gradient noise of the normals (about 1°), well below the
/// 90° between a floor and a wall.
pub const SAME_SURFACE_ANGLE: f32 = 30.0;
/// cos([`SAME_SURFACE_ANGLE`]).
const SAME_SURFACE_COS: f32 = 0.866_025_4;

/// Sub-pixel positions per axis at which [`footprint_on_modelled`] looks into a pixel.
const FOOTPRINT_GRID: usize = 4;

/// Does pixel `(x, y)` of depth `depth` have one of its 8 neighbours more than [`HIDDEN_MARGIN`]
/// deeper (or directional)? Only such a silhouette pixel blends two surfaces.
fn has_deeper_neighbour(map: &LightDepthMap, x: usize, y: usize, depth: f32) -> bool {
    let (w, h) = (map.width(), map.height());
    (0..9).any(|k| {
        let (dx, dy) = (k % 3, k / 3);
        let yy = (y + dy).checked_sub(1).filter(|&yy| yy < h);
        k != 4 && yy.is_some_and(|yy| map.texel((x + w + dx - 1) % w, yy).depth > depth * (1.0 + HIDDEN_MARGIN))
    })
}

/// The class of the modelled environment or support mesh that the depth of positioned texel
/// `(x, y)` (`t`) lies on somewhere in the pixel's footprint, if any. A capture records the
/// nearest depth seen in each pixel, so at a silhouette the depth is the near surface's (the
/// table top's edge) while the centre ray may pass it and reach the floor behind. Rays through a
/// grid of sub-pixel positions find the near surface (the scan asks only at silhouettes).
/// Without this, such pixels counted as an unmodelled real object, and the floor behind a
/// table's edge kept the map's blend of table and floor: a dotted line of the table's colour
/// along the edge of what the capture point cannot see.
fn footprint_on_modelled<E: RayEngine>(
    engine: &E,
    class_of: &(impl Fn(u32) -> PrimClass + Sync),
    map: &LightDepthMap,
    x: usize,
    y: usize,
    t: &crate::map::Texel,
) -> Option<PrimClass> {
    let (w, h) = (map.width() as f32, map.height() as f32);
    let transform = map.transform();
    let tol = depth_tolerance(t);
    (0..FOOTPRINT_GRID * FOOTPRINT_GRID).find_map(|k| {
        let f = |i: usize| (i as f32 + 0.5) / FOOTPRINT_GRID as f32;
        let uv = glam::Vec2::new((x as f32 + f(k % FOOTPRINT_GRID)) / w, (y as f32 + f(k / FOOTPRINT_GRID)) / h);
        let dir = transform.ltw_dir(crate::map::equirect::uv_to_dir(uv));
        first_modelled_hit(engine, class_of, Ray::new(transform.origin, dir))
            .filter(|hit| (hit.t - t.depth).abs() < tol)
            .map(|hit| class_of(hit.geom_id))
    })
}

/// The first hit along `ray` on a mesh that is not synthetic (the map was captured without the
/// synthetic objects).
fn first_modelled_hit<E: RayEngine>(
    engine: &E,
    class_of: &(impl Fn(u32) -> PrimClass + Sync),
    mut ray: Ray,
) -> Option<crate::core::ray::Hit> {
    for _ in 0..64 {
        let h = engine.intersect(&ray)?;
        if class_of(h.geom_id) != PrimClass::Synthetic {
            return Some(h);
        }
        ray.tnear = h.t * (1.0 + 1e-5) + 1e-5;
    }
    None
}

/// How far a modelled hit may lie from texel `t`'s depth and still be its surface: 2% of the
/// depth (half-float depth, capture noise) plus twice the pixel's footprint size.
fn depth_tolerance(t: &crate::map::Texel) -> f32 {
    let area = t.solid_angle * t.depth * t.depth;
    0.02 * t.depth + 2.0 * area.max(0.0).sqrt()
}

/// Largest 1/cos_o stored: 1/[`MIN_COS_ORIGIN`].
const MAX_INV_CO: f32 = 1.0 / MIN_COS_ORIGIN;

/// A unit normal and 1/cos_o in [1, 1/[`MIN_COS_ORIGIN`]] in 8 bytes: the normal's components
/// to 1/32767, 1/cos_o to 1/65535 of its range. A zero normal means "none".
fn encode(n: Vec3, inv_co: f32) -> [i16; 4] {
    let q = |v: f32| (v.clamp(-1.0, 1.0) * 32767.0).round() as i16;
    let c = ((inv_co.clamp(1.0, MAX_INV_CO) - 1.0) / (MAX_INV_CO - 1.0) * 65535.0).round() as u16;
    [q(n.x), q(n.y), q(n.z), c as i16]
}

/// [`encode`] undone; `None` for "none".
#[inline]
fn decode(e: [i16; 4]) -> Option<(Vec3, f32)> {
    if e[0] == 0 && e[1] == 0 && e[2] == 0 {
        return None;
    }
    let n = Vec3::new(e[0] as f32, e[1] as f32, e[2] as f32) * (1.0 / 32767.0);
    Some((n, 1.0 + (e[3] as u16) as f32 * ((MAX_INV_CO - 1.0) / 65535.0)))
}

impl MapSurfaces {
    /// Cast a ray from the map origin through every pixel centre; where it hits an environment or
    /// support mesh (`class_of` a geometry id) within tolerance of the pixel's depth, record the
    /// hit's normal (facing the origin) and whether it is support. Synthetic meshes and the map's
    /// own depth surface (class captured) are looked past.
    pub fn scan<E: RayEngine>(
        map: &LightDepthMap,
        engine: &E,
        class_of: impl Fn(u32) -> PrimClass + Sync,
    ) -> MapSurfaces {
        let class_of = |g: u32| match class_of(g) {
            PrimClass::Captured => PrimClass::Synthetic,
            c => c,
        };
        let (w, h) = (map.width(), map.height());
        let origin = map.transform().origin;
        // One pass per pixel: the modelled mesh its light lies on (normal, support bit), else
        // the normal of the surface the map's depths describe (walls a user did not model),
        // then that normal's 1/cos_o at the pixel centre, packed.
        let (emit, (flags, ratios)): (Vec<[i16; 4]>, FlagsAndRatios) = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let t = map.texel(x, y);
                let Some(c) = t.position else { return ([0; 4], (0, f32::NAN)) };
                let (modelled, support, hit) = modelled_normal(engine, &class_of, origin, &t);
                let ratio = hit.map_or(f32::NAN, |(d, _)| t.depth / d);
                let edge = has_deeper_neighbour(map, x, y, t.depth);
                // A silhouette pixel's depth may lie on a mesh its centre ray missed; then that
                // mesh decides whether the pixel is support too.
                let near = (modelled.is_none() && edge)
                    .then(|| footprint_on_modelled(engine, &class_of, map, x, y, &t))
                    .flatten();
                let on_modelled = modelled.is_some() || near.is_some();
                let support = support || near == Some(PrimClass::Support);
                let bits = on_modelled as u8 | (support as u8) << 1 | (edge as u8) << 2;
                // The agreement counts the centre ray's own verdict (`modelled`), not the
                // footprint's.
                let bits = bits | (modelled.is_some() as u8) << 3 | 1 << 4;
                let Some(n) = modelled.or_else(|| depth_gradient_normal(map, origin, x, y)) else {
                    return ([0; 4], (bits, ratio));
                };
                let co = n.dot((origin - c).normalize_or_zero()).max(MIN_COS_ORIGIN);
                (encode(n, 1.0 / co), (bits, ratio))
            })
            .unzip();
        let mut agreement = depth_agreement(flags.iter().map(|f| (f >> 4 & 1 != 0, f >> 3 & 1 != 0)), ratios);
        if agreement.seen >= 64 && (agreement.agreeing as f64) < Misfit::CHECK_BELOW * agreement.seen as f64 {
            agreement.misfit = Misfit::diagnose(&misfit_samples(map, engine, &class_of), map.transform().scale);
        }
        let flag = |k: u8| pack_bits(w * h, |i| flags[i] >> k & 1 != 0);
        let (modelled, support, silhouette) = (flag(0), flag(1), flag(2));
        let crease = creases(w, h, &emit);
        let uniform = uniform_footprints(w, h, &emit, &modelled, &silhouette, &crease);
        MapSurfaces { width: w, origin, emit, modelled, support, silhouette, crease, uniform, agreement }
    }

    /// How the map's depths agree with the modelled meshes ([`DepthAgreement`]).
    pub fn agreement(&self) -> DepthAgreement {
        self.agreement
    }

    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// The emitter normal of pixel `(x, y)`: of the modelled mesh its light lies on, else from
    /// the map's depth gradient; `None` where neither is known (silhouettes, poles, directional
    /// pixels).
    #[inline]
    pub fn normal(&self, x: u32, y: u32) -> Option<Vec3> {
        self.emitter(x, y).map(|(n, _)| n)
    }

    /// The emitter normal of pixel `(x, y)` and 1/cos_o at its centre ([`MapSurfaces::ratio`]'s
    /// terms); `None` where it has no normal.
    #[inline]
    pub fn emitter(&self, x: u32, y: u32) -> Option<(Vec3, f32)> {
        decode(*self.emit.get(y as usize * self.width + x as usize)?)
    }

    /// Can pixel `(x, y)` show a surface whose unit normal is `n` (facing the map origin)? Yes
    /// unless the pixel's emitter normal is known and more than [`SAME_SURFACE_ANGLE`] off `n`:
    /// the pixel then shows another surface (the table top's, next to the edge of its front
    /// face; the wall's, next to the floor).
    #[inline]
    pub fn shows_surface(&self, x: u32, y: u32, n: Vec3) -> bool {
        self.emitter(x, y).is_none_or(|(ne, _)| ne.dot(n) > SAME_SURFACE_COS)
    }

    /// Pixel `(x, y)`'s bit in `bits`, one of this map's bitsets.
    #[inline]
    fn bit_at(&self, bits: &[u64], x: u32, y: u32) -> bool {
        bit(bits, y as usize * self.width + x as usize)
    }

    /// Does pixel `(x, y)`'s light lie on a modelled environment or support mesh?
    #[inline]
    pub fn on_modelled(&self, x: u32, y: u32) -> bool {
        self.bit_at(&self.modelled, x, y)
    }

    /// Do the four pixels of the bilinear footprint whose first pixel is `(x0, y0)` (the
    /// footprint [`LightDepthMap::bilinear_taps`] gives: `x0` and the next column, wrapping; `y0`
    /// and the next row, clamped) show one surface? That is: the same emitter normal (or none),
    /// none at a silhouette or a crease, all on a modelled mesh or none. [`Self::shows_surface`] and
    /// [`Self::on_modelled`] then answer alike for all four, so one pixel's answer is the
    /// footprint's.
    #[inline]
    pub fn uniform_footprint(&self, x0: u32, y0: u32) -> bool {
        self.bit_at(&self.uniform, x0, y0)
    }

    /// Which of the four pixels `taps` of a bilinear lookup ([`LightDepthMap::bilinear_taps`])
    /// show the surface of unit normal `n` ([`Self::shows_surface`]), and which of those are
    /// clean (not [`Self::blends_surfaces`]), as bit masks (bit `i` for `taps[i]`). On a
    /// [uniform footprint](Self::uniform_footprint) the first pixel answers for all four.
    #[inline(always)]
    pub fn showing(&self, taps: &[(usize, usize, f32); 4], n: Vec3) -> (u8, u8) {
        let (x0, y0) = (taps[0].0 as u32, taps[0].1 as u32);
        if self.uniform_footprint(x0, y0) {
            let shows = if self.shows_surface(x0, y0, n) { 0b1111 } else { 0 };
            return (shows, shows);
        }
        let (mut shows, mut clean) = (0u8, 0u8);
        for (i, &(x, y, _)) in taps.iter().enumerate() {
            let (x, y) = (x as u32, y as u32);
            if self.shows_surface(x, y, n) {
                shows |= 1 << i;
                clean |= (!self.blends_surfaces(x, y) as u8) << i;
            }
        }
        (shows, clean)
    }

    /// Does none of the four pixels `taps` of a bilinear lookup show the surface of unit normal
    /// `n`, with one of them on a modelled mesh (what they show is that mesh)? On a
    /// [uniform footprint](Self::uniform_footprint) the first pixel answers for all four.
    #[inline(always)]
    pub fn shows_only_another_mesh(&self, taps: &[(usize, usize, f32); 4], n: Vec3) -> bool {
        let (x0, y0) = (taps[0].0 as u32, taps[0].1 as u32);
        if self.uniform_footprint(x0, y0) {
            return !self.shows_surface(x0, y0, n) && self.on_modelled(x0, y0);
        }
        taps.iter().all(|&(x, y, _)| !self.shows_surface(x as u32, y as u32, n))
            && taps.iter().any(|&(x, y, _)| self.on_modelled(x as u32, y as u32))
    }

    /// Is pixel `(x, y)` at a silhouette (a neighbour lies more than [`HIDDEN_MARGIN`] deeper)?
    /// Its radiance then blends the near surface with what lies behind its edge.
    #[inline]
    pub fn on_silhouette(&self, x: u32, y: u32) -> bool {
        self.bit_at(&self.silhouette, x, y)
    }

    /// Is pixel `(x, y)` at a crease (a neighbour's emitter normal more than
    /// [`SAME_SURFACE_ANGLE`] off its own)? Its footprint may straddle the crease, and its
    /// radiance then blends the two surfaces.
    #[inline]
    pub fn on_crease(&self, x: u32, y: u32) -> bool {
        self.bit_at(&self.crease, x, y)
    }

    /// Does pixel `(x, y)`'s radiance blend its surface with another ([`Self::on_silhouette`] or
    /// [`Self::on_crease`])? Lookups leave such pixels out while a clean one shows the surface.
    #[inline]
    pub fn blends_surfaces(&self, x: u32, y: u32) -> bool {
        self.on_silhouette(x, y) || self.on_crease(x, y)
    }

    /// Does pixel `(x, y)` lie on a support mesh?
    #[inline]
    pub fn on_support(&self, x: u32, y: u32) -> bool {
        self.bit_at(&self.support, x, y)
    }

    /// [`cos_ratio`] for a light of pixel `(x, y)` reached along unit `wi` (from the receiver
    /// towards the light), with cos_o taken at the pixel's centre as E0 takes it; 1 (the facing
    /// model) where the pixel has no normal.
    #[inline(always)]
    pub fn ratio(&self, x: u32, y: u32, wi: Vec3) -> f32 {
        let Some((n, inv_co)) = self.emitter(x, y) else { return 1.0 };
        let r = (-n.dot(wi)).max(0.0) * inv_co;
        if r.is_finite() { r } else { 0.0 }
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.emit.len() * 8
            + (self.modelled.len()
                + self.support.len()
                + self.silhouette.len()
                + self.crease.len()
                + self.uniform.len())
                * 8
    }
}

/// [`MapSurfaces::on_crease`]'s bits for a `w × h` map: pixels with an emitter normal one of
/// whose 8 neighbours (columns wrapping, rows clamped) has one more than [`SAME_SURFACE_ANGLE`]
/// off it.
fn creases(w: usize, h: usize, emit: &[[i16; 4]]) -> Vec<u64> {
    let normal = |x: usize, y: usize| decode(emit[y * w + x]).map(|(n, _)| n);
    pack_bits(w * h, |i| {
        let (x, y) = (i % w, i / w);
        let Some(n) = normal(x, y) else { return false };
        (-1i64..=1).any(|dy| {
            (-1i64..=1).any(|dx| {
                let ny = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                let nx = (x as i64 + dx).rem_euclid(w as i64) as usize;
                normal(nx, ny).is_some_and(|m| m.dot(n) <= SAME_SURFACE_COS)
            })
        })
    })
}

/// Bits `0..n` of `f`, packed 64 to a word, evaluated in parallel (a word per task).
fn pack_bits(n: usize, f: impl Fn(usize) -> bool + Sync) -> Vec<u64> {
    (0..n.div_ceil(64))
        .into_par_iter()
        .map(|k| (64 * k..(64 * k + 64).min(n)).fold(0u64, |word, i| word | (f(i) as u64) << (i % 64)))
        .collect()
}

/// [`MapSurfaces::uniform_footprint`]'s bits for a `w × h` map: per pixel `(x0, y0)`, whether the
/// footprint `{x0, x1} × {y0, y1}` (`x1` the next column, wrapping; `y1` the next row, clamped)
/// has one emitter normal (the 1/cos_o part may differ), no silhouette or crease pixel, and one
/// modelled bit.
fn uniform_footprints(
    w: usize,
    h: usize,
    emit: &[[i16; 4]],
    modelled: &[u64],
    silhouette: &[u64],
    crease: &[u64],
) -> Vec<u64> {
    pack_bits(w * h, |i| {
        let (x0, y0) = (i % w, i / w);
        let y1 = (y0 + 1).min(h - 1);
        let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
        let taps = [y0 * w + x0, y0 * w + x1, y1 * w + x0, y1 * w + x1];
        let normal = |i: usize| &emit[i][..3];
        taps.iter().all(|&i| {
            normal(i) == normal(taps[0])
                && !bit(silhouette, i)
                && !bit(crease, i)
                && bit(modelled, i) == bit(modelled, taps[0])
        })
    })
}

/// A `w × h` [`MapSurfaces`] with random emitter normals (mostly +Z, some 37° and 90° off, some
/// none) and random modelled, silhouette and crease bits, for tests of the lookups' fast paths.
#[cfg(test)]
pub(crate) fn random_surfaces(w: usize, h: usize, seed: u64) -> MapSurfaces {
    let normals = [Vec3::Z, Vec3::new(0.6, 0.0, 0.8), Vec3::X];
    let mut rng = seed;
    let mut next = |k: u64| {
        rng = crate::core::hash::mix64(rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
        rng % k
    };
    // Mostly one normal, so that uniform footprints occur; some pixels without a normal.
    let emit: Vec<[i16; 4]> = (0..w * h)
        .map(|_| match next(16) {
            0 => [0; 4],
            1 => encode(normals[1], 1.5),
            2 => encode(normals[2], 2.0),
            k => encode(normals[0], 1.0 + k as f32 / 16.0),
        })
        .collect();
    // Each bit set with probability `p`.
    let mut random_bits = |p: f64| {
        let mut b = vec![0u64; (w * h).div_ceil(64)];
        for i in 0..w * h {
            b[i / 64] |= (((next(1 << 20) as f64) < p * (1 << 20) as f64) as u64) << (i % 64);
        }
        b
    };
    let modelled = random_bits(0.85);
    let silhouette = random_bits(0.04);
    let crease = random_bits(0.04);
    let uniform = uniform_footprints(w, h, &emit, &modelled, &silhouette, &crease);
    MapSurfaces {
        width: w,
        origin: Vec3::ZERO,
        emit,
        modelled,
        support: vec![0; (w * h).div_ceil(64)],
        silhouette,
        crease,
        uniform,
        agreement: DepthAgreement::NONE,
    }
}

#[cfg(test)]
impl MapSurfaces {
    /// The same surfaces with no footprint marked uniform: every lookup takes the general path.
    pub(crate) fn without_uniform(&self) -> MapSurfaces {
        MapSurfaces { uniform: vec![0; self.uniform.len()], ..self.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// In a box room captured off-centre, the depth gradient gives each wall's normal (facing
    /// the capture point) away from the room's edges, and nothing at the poles.
    #[test]
    fn depth_gradient_gives_the_walls_normals() {
        let map = crate::method::support_lights::tests::room();
        let o = map.transform().origin;
        let (w, h) = (map.width(), map.height());
        let mut checked = 0;
        for y in 0..h {
            for x in 0..w {
                let n = depth_gradient_normal(&map, o, x, y);
                if y == 0 || y == h - 1 {
                    assert_eq!(n, None);
                    continue;
                }
                let p = map.texel(x, y).position.unwrap();
                // The face the pixel's light lies on, if it is three pixel footprints or more from
                // every other face (nearer, the differences straddle the room's edge).
                let t = map.texel(x, y);
                let footprint = t.depth * std::f32::consts::TAU / w as f32;
                let mut d = [
                    (2.0 - p.x, Vec3::NEG_X),
                    (p.x + 2.0, Vec3::X),
                    (2.0 - p.y, Vec3::NEG_Y),
                    (p.y + 2.0, Vec3::Y),
                    (3.0 - p.z, Vec3::NEG_Z),
                    (p.z, Vec3::Z),
                ];
                d.sort_by(|a, b| a.0.abs().total_cmp(&b.0.abs()));
                if d[1].0.abs() < 3.0 * footprint {
                    continue;
                }
                let n = n.unwrap_or_else(|| panic!("pixel {x},{y} at {p}: no normal"));
                assert!(n.dot(d[0].1) > 0.999, "pixel {x},{y} at {p}: {n} vs {}", d[0].1);
                checked += 1;
            }
        }
        assert!(checked > w * h / 2, "{checked} pixels checked");
    }

    /// A pixel is at a crease when one of its 8 neighbours (across the seam too, clamped at the
    /// poles) has a normal more than 30° off its own; pixels without a normal never are, and a
    /// neighbour without one does not make a crease.
    #[test]
    fn creases_are_where_a_neighbour_shows_another_surface() {
        let (w, h) = (6usize, 4usize);
        let (floor, wall, tilted) =
            (encode(Vec3::Z, 1.0), encode(Vec3::X, 1.0), encode(Vec3::new(0.0, 0.34, 0.94).normalize(), 1.0));
        // Row 0: wall; rows 1-3: floor, but (5, 3) tilted by 20° and (2, 3) without a normal.
        let mut emit = vec![floor; w * h];
        emit[..w].fill(wall);
        emit[3 * w + 5] = tilted;
        emit[3 * w + 2] = [0; 4];
        let c = creases(w, h, &emit);
        let at = |x: usize, y: usize| bit(&c, y * w + x);
        for x in 0..w {
            assert!(at(x, 0) && at(x, 1), "column {x}: both sides of the wall's foot");
            assert!(!at(x, 2) && !at(x, 3), "column {x}: 20° is the same surface, and no normal is no crease");
        }
        // Across the seam: a wall pixel at x = 0 in the floor's row 2 marks x = 5 there.
        emit[2 * w] = wall;
        let c = creases(w, h, &emit);
        assert!(bit(&c, 2 * w + 5) && bit(&c, 3 * w + 1) && !bit(&c, 3 * w + 3));
    }

    /// Where a footprint is marked uniform, its first pixel's [`MapSurfaces::shows_surface`] and
    /// [`MapSurfaces::on_modelled`] are those of all four pixels that
    /// [`LightDepthMap::bilinear_taps`] blends, including the footprints that wrap around the
    /// seam and those clamped at the bottom row; and a footprint with two normals, a silhouette
    /// pixel or mixed modelled bits is not marked.
    #[test]
    fn a_uniform_footprint_answers_as_its_four_pixels() {
        let (w, h) = (7usize, 5usize);
        let normals = [Vec3::Z, Vec3::new(0.6, 0.0, 0.8), Vec3::X];
        let s = random_surfaces(w, h, 0x2545_f491_4f6c_dd1d);
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |k: u64| {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x2545_f491_4f6c_dd1d));
            rng % k
        };
        let map =
            LightDepthMap::from_pixels(w, h, vec![Vec3::ONE; w * h], Some(vec![1.0; w * h]), Default::default(), None)
                .unwrap();
        let (mut marked, mut unmarked) = (0, 0);
        for k in 0..4000 {
            // Directions over the whole sphere, some exactly on pixel centres' rows and columns.
            let uv = glam::Vec2::new(
                (next(1 << 20) as f32 + 0.5) / (1 << 20) as f32,
                next(1 << 20) as f32 / (1 << 20) as f32,
            );
            let uv = if k % 5 == 0 {
                crate::map::equirect::pixel_center_uv(next(w as u64) as usize, next(h as u64) as usize, w, h)
            } else {
                uv
            };
            let v = map.view_point(crate::map::equirect::uv_to_dir(uv));
            let taps = map.bilinear_taps(&v);
            let (x0, y0) = (taps[0].0 as u32, taps[0].1 as u32);
            let px = |i: usize| (taps[i].0 as u32, taps[i].1 as u32);
            let same_normal = (1..4).all(|i| {
                s.emit[px(i).1 as usize * w + px(i).0 as usize][..3] == s.emit[y0 as usize * w + x0 as usize][..3]
            });
            let clean = (0..4).all(|i| !s.blends_surfaces(px(i).0, px(i).1));
            let one_modelled = (1..4).all(|i| s.on_modelled(px(i).0, px(i).1) == s.on_modelled(x0, y0));
            assert_eq!(s.uniform_footprint(x0, y0), same_normal && clean && one_modelled, "footprint at {x0},{y0}");
            if !s.uniform_footprint(x0, y0) {
                unmarked += 1;
                continue;
            }
            marked += 1;
            for n in normals.iter().chain(&[Vec3::new(0.0, 0.8, 0.6), Vec3::NEG_Z]) {
                let first = s.shows_surface(x0, y0, *n);
                assert!(
                    (0..4).all(|i| s.shows_surface(px(i).0, px(i).1, *n) == first),
                    "footprint at {x0},{y0}, normal {n}"
                );
            }
            assert!((0..4).all(|i| s.on_modelled(px(i).0, px(i).1) == s.on_modelled(x0, y0)));
        }
        assert!(marked > 100 && unmarked > 100, "{marked} marked, {unmarked} not");
    }

    /// The per-pixel ratio (from the light direction, cos_o at the centre) is `cos_ratio` at the
    /// centre; 1 for a pixel without a normal; 0 for a receiver behind the surface.
    #[test]
    fn pixel_ratio_is_cos_ratio_at_the_centre() {
        let (origin, c, n) = (Vec3::new(1.0, 0.5, 1.5), Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z);
        let co = n.dot((origin - c).normalize());
        let s = MapSurfaces {
            width: 2,
            origin,
            emit: vec![encode(n, 1.0 / co), [0; 4]],
            modelled: vec![1],
            support: vec![0],
            silhouette: vec![0],
            crease: vec![0],
            uniform: vec![0],
            agreement: DepthAgreement::NONE,
        };
        for p in [Vec3::new(0.2, -0.3, 0.0), Vec3::new(-1.5, 1.0, 1.0), Vec3::new(3.0, 0.0, 2.9)] {
            let wi = (c - p).normalize();
            let (r, want) = (s.ratio(0, 0, wi), cos_ratio(n, origin, c, p));
            assert!((r - want).abs() < 2e-4 * want.max(1.0), "{p}: {r} vs {want}");
            assert_eq!(s.ratio(1, 0, wi), 1.0);
        }
        assert_eq!(s.ratio(0, 0, (c - Vec3::new(0.0, 0.0, 4.0)).normalize()), 0.0);
        assert_eq!(s.emitter(1, 0), None);
        assert!(s.on_modelled(0, 0) && !s.on_modelled(1, 0));
    }

    #[test]
    fn ratio_is_one_when_receiver_and_origin_see_the_patch_alike() {
        let (n, x) = (Vec3::NEG_Z, Vec3::new(0.0, 0.0, 2.0));
        assert!((cos_ratio(n, Vec3::ZERO, x, Vec3::ZERO) - 1.0).abs() < 1e-6);
        // Seen head-on from p but at 60° from the origin: twice the facing model's solid angle.
        let origin = x + Vec3::new(3f32.sqrt(), 0.0, -1.0);
        assert!((cos_ratio(n, origin, x, Vec3::new(0.0, 0.0, 1.0)) - 2.0).abs() < 1e-5);
        // The surface faces away from p.
        assert_eq!(cos_ratio(n, Vec3::ZERO, x, Vec3::new(0.0, 0.0, 3.0)), 0.0);
    }
}

#[cfg(test)]
mod agreement_tests {
    use super::*;

    /// The warning comes below half the seen pixels agreeing, points at the scale when the
    /// distances differ and at the placement when they match, stays quiet with too few pixels
    /// to tell, and names the origin when no pixel sees a modelled mesh at all.
    #[test]
    fn a_map_that_does_not_fit_the_room_is_told() {
        let a =
            |seen, agreeing, median_ratio| DepthAgreement { scanned: 2000, seen, agreeing, median_ratio, misfit: None };
        assert_eq!(a(1000, 998, 1.0).warning(Vec3::ZERO), None);
        assert_eq!(a(1000, 500, 1.0).warning(Vec3::ZERO), None);
        let w = a(1000, 0, 100.0).warning(Vec3::ZERO).unwrap();
        assert!(w.contains("0 of the 1000") && w.contains("100.000 times") && w.contains("[map] scale"), "{w}");
        let w = a(1000, 300, 1.01).warning(Vec3::ZERO).unwrap();
        assert!(w.contains("(30%)") && w.contains("origin, rotation and up") && !w.contains("scale"), "{w}");
        assert!(a(1000, 10, 1e-6).warning(Vec3::ZERO).unwrap().contains("1.00e-6 times"));
        assert_eq!(a(63, 0, 100.0).warning(Vec3::ZERO), None);
        assert_eq!(a(1, 0, 100.0).warning(Vec3::ZERO), None);
        let far = a(0, 0, f32::NAN);
        let w = far.warning(Vec3::new(1e30, 0.0, 2.5)).unwrap();
        assert!(
            w.contains("none of the map's 2000 pixels") && w.contains("[1e30, 0, 2.5]") && w.contains("[map] origin"),
            "{w}"
        );
        // A map with too few pixels with a depth tells nothing.
        assert_eq!(DepthAgreement { scanned: 63, ..far }.warning(Vec3::new(1e30, 0.0, 2.5)), None);
    }

    #[test]
    fn the_agreement_counts_only_pixels_whose_ray_meets_a_mesh() {
        // (positioned, agrees) per pixel; the last is not positioned.
        let agrees = [(true, true), (true, false), (true, false), (true, true), (true, false), (false, false)];
        let ratios = vec![1.0, 3.0, f32::NAN, 0.98, 50.0, f32::NAN];
        assert_eq!(
            depth_agreement(agrees.into_iter(), ratios),
            DepthAgreement { scanned: 5, seen: 4, agreeing: 2, median_ratio: 3.0, misfit: None }
        );
        assert!(depth_agreement(std::iter::empty(), Vec::new()).median_ratio.is_nan());
    }
}
