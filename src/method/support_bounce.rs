//! Where a support vertex's path goes next. A support point's bounce only brings the light that
//! synthetic objects add: light from the room is already in its M(p̂), and a bounce ray that finds
//! the room ends the path with nothing. So the bounce direction is drawn towards the synthetic
//! objects: one of their bounding spheres is picked by its projected solid angle at the point, and
//! the direction is uniform in the cone that sphere subtends. Every direction in which a synthetic
//! object can be seen lies in some cone, so the estimate stays unbiased; a point inside a bounding
//! sphere draws that sphere's share from the cosine hemisphere instead. Scenes with many
//! synthetic meshes get at most [`MAX_SPHERES`] spheres, each bounding a group of nearby meshes.

use std::f32::consts::PI;

use glam::{BVec4A, Vec2, Vec3, Vec4};

use crate::shading::bsdf::{Frame, cosine_hemisphere};

/// Most bounding spheres kept: the sample and its pdf visit every one.
pub const MAX_SPHERES: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq)]
struct Sphere {
    c: Vec3,
    r: f32,
}

impl Sphere {
    /// The sphere around a set of points (centre of their box; not minimal, but it bounds them).
    fn around(points: &[Vec3]) -> Option<Sphere> {
        let finite = points.iter().filter(|p| p.is_finite());
        let (lo, hi) = finite.clone().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        if !(lo.cmple(hi).all()) {
            return None;
        }
        let c = (lo + hi) * 0.5;
        let r = finite.map(|&p| p.distance(c)).fold(0.0f32, f32::max);
        Some(Sphere { c, r })
    }

    /// The sphere around a set of spheres.
    fn around_spheres(s: &[Sphere]) -> Sphere {
        let (lo, hi) = s.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s.c - Vec3::splat(s.r)), hi.max(s.c + Vec3::splat(s.r)))
        });
        let c = (lo + hi) * 0.5;
        let r = s.iter().map(|s| s.c.distance(c) + s.r).fold(0.0f32, f32::max);
        Sphere { c, r }
    }
}

/// Split `s` into `groups` groups of nearby spheres (median splits along the widest axis of the
/// centres) and return each group's bounding sphere.
fn grouped(s: &mut [Sphere], groups: usize, out: &mut Vec<Sphere>) {
    if groups <= 1 || s.len() <= 1 {
        if !s.is_empty() {
            out.push(Sphere::around_spheres(s));
        }
        return;
    }
    let (lo, hi) = s.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), s| (lo.min(s.c), hi.max(s.c)));
    let axis = (hi - lo).max_position();
    s.sort_by(|a, b| a.c[axis].total_cmp(&b.c[axis]));
    let mid = s.len() / 2;
    let (a, b) = s.split_at_mut(mid);
    grouped(a, groups / 2, out);
    grouped(b, groups - groups / 2, out);
}

/// A vector's components, each in all four lanes.
#[inline(always)]
fn splat(v: Vec3) -> [Vec4; 3] {
    [Vec4::splat(v.x), Vec4::splat(v.y), Vec4::splat(v.z)]
}

/// Lanes of four spheres (one SSE register each).
const GROUPS: usize = MAX_SPHERES / 4;

/// The mixture's strategies at one point, one lane per sphere: its weight (0: never drawn), and
/// what its pdf needs. A cone's pdf is `inv_omega` where `v·wi > 0` and `|v × wi|² ≤ r²` (`v` =
/// centre − p: the ray's line passes within r of the centre, without the cancellation of
/// comparing cosines of a narrow cone); a sphere around the point
/// (`inside`) is the cosine hemisphere. Lanes past the spheres have weight 0.
struct Mixture {
    total: f32,
    weight: [Vec4; GROUPS],
    inside: [BVec4A; GROUPS],
    inv_omega: [Vec4; GROUPS],
    cos_max: [Vec4; GROUPS],
}

/// The synthetic objects' bounding spheres, as the support bounce samples them: structure of
/// arrays in groups of four lanes, so that each step handles four spheres at once.
#[derive(Clone, Debug)]
pub struct SyntheticBounds {
    /// Groups of four lanes in use.
    groups: usize,
    count: usize,
    cx: [Vec4; GROUPS],
    cy: [Vec4; GROUPS],
    cz: [Vec4; GROUPS],
    /// Squared radii, padded by 1e-4 of the radius so that the cones strictly contain their
    /// spheres; −1 in unused lanes (never around a point, weight 0).
    radius2: [Vec4; GROUPS],
}

impl SyntheticBounds {
    /// Bounds of the synthetic meshes whose vertex positions `meshes` yields (empty meshes and
    /// non-finite vertices are skipped).
    pub fn new<'m>(meshes: impl IntoIterator<Item = &'m [Vec3]>) -> SyntheticBounds {
        let mut all: Vec<Sphere> = meshes.into_iter().filter_map(Sphere::around).collect();
        let spheres = if all.len() <= MAX_SPHERES {
            all
        } else {
            let mut out = Vec::with_capacity(MAX_SPHERES);
            grouped(&mut all, MAX_SPHERES, &mut out);
            out
        };
        let mut lanes = [[0.0f32, 0.0, 0.0, -1.0]; MAX_SPHERES];
        for (l, s) in lanes.iter_mut().zip(&spheres) {
            let r = s.r * (1.0 + 1e-4);
            *l = [s.c.x, s.c.y, s.c.z, r * r];
        }
        let column = |k: usize| std::array::from_fn(|g| Vec4::from_array(std::array::from_fn(|j| lanes[4 * g + j][k])));
        SyntheticBounds {
            groups: spheres.len().div_ceil(4),
            count: spheres.len(),
            cx: column(0),
            cy: column(1),
            cz: column(2),
            radius2: column(3),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Centre − `p` for the four spheres of group `g`, by component (`p` splatted by [`splat`]).
    #[inline(always)]
    fn to_centres(&self, g: usize, [px, py, pz]: [Vec4; 3]) -> [Vec4; 3] {
        [self.cx[g] - px, self.cy[g] - py, self.cz[g] - pz]
    }

    fn centre(&self, i: usize) -> Vec3 {
        let (g, j) = (i / 4, i % 4);
        Vec3::new(self.cx[g][j], self.cy[g][j], self.cz[g][j])
    }

    /// The mixture at finite `p` (unit normal `n`). A sphere's weight is an upper bound of its
    /// cone's projected solid angle: its solid angle times the largest cosine a direction in the
    /// cone makes with `n`, cos(max(0, α − θmax)) for a cone axis at α from `n` (π for a sphere
    /// around `p`). Spheres wholly below the surface get
    /// none: nothing they bound can be seen from above it; nor do spheres too small or far for
    /// an f32 solid angle. Any positive weights keep the estimate unbiased; these only decide
    /// where the rays go. (Weighting by the projected area of each mesh's box instead, so that a
    /// flat rug seen edge-on asks for fewer rays, was measured and not kept: on the default scene
    /// it cost 5% more instructions for no less noise.)
    #[inline(always)]
    fn mixture(&self, p: Vec3, n: Vec3) -> Mixture {
        let zero = Vec4::ZERO;
        let mut m = Mixture {
            total: 0.0,
            weight: [zero; GROUPS],
            inside: [BVec4A::FALSE; GROUPS],
            inv_omega: [zero; GROUPS],
            cos_max: [zero; GROUPS],
        };
        let (p4, [nx, ny, nz]) = (splat(p), splat(n));
        let mut total = zero;
        for g in 0..self.groups.min(GROUPS) {
            let [vx, vy, vz] = self.to_centres(g, p4);
            let d2 = vx * vx + vy * vy + vz * vz;
            let r2 = self.radius2[g];
            let inside = d2.cmple(r2);
            let sin2 = r2 / d2;
            let cos_max = (Vec4::ONE - sin2).max(zero).sqrt();
            let omega = Vec4::splat(2.0 * PI) * sin2 / (Vec4::ONE + cos_max);
            // The largest cosine with n in the cone: 1 if n is in it, else cos(α − θmax).
            let cos_a = ((vx * nx + vy * ny + vz * nz) / d2.sqrt()).clamp(-Vec4::ONE, Vec4::ONE);
            let sin_a = (Vec4::ONE - cos_a * cos_a).max(zero).sqrt();
            let top = Vec4::select(cos_a.cmpge(cos_max), Vec4::ONE, cos_a * cos_max + sin_a * sin2.max(zero).sqrt());
            let w = Vec4::select(inside, Vec4::splat(PI), omega * top);
            let inv_omega = omega.recip();
            let inf = Vec4::splat(f32::INFINITY);
            let cone_ok = omega.cmpgt(zero) & inv_omega.cmplt(inf);
            let ok = w.cmpgt(zero) & w.cmplt(inf) & (inside | cone_ok);
            m.weight[g] = Vec4::select(ok, w, zero);
            m.inside[g] = inside;
            m.inv_omega[g] = Vec4::select(ok & !inside, inv_omega, zero);
            m.cos_max[g] = cos_max;
            total += m.weight[g];
        }
        m.total = total.element_sum();
        m
    }

    /// Σ weight · pdf of each strategy at unit `wi`, over the total weight; strategy `own` (if
    /// any) counts as a cone containing `wi` whatever rounding says.
    #[inline(always)]
    fn mixture_pdf(&self, m: &Mixture, p: Vec3, n: Vec3, wi: Vec3, own: Option<usize>) -> f32 {
        let zero = Vec4::ZERO;
        let cos_n = Vec4::splat(n.dot(wi).max(0.0) * (1.0 / PI));
        let own = own.unwrap_or(MAX_SPHERES);
        let (p4, [wx, wy, wz]) = (splat(p), splat(wi));
        let mut sum = zero;
        for g in 0..self.groups.min(GROUPS) {
            let [vx, vy, vz] = self.to_centres(g, p4);
            let t = vx * wx + vy * wy + vz * wz;
            let (ex, ey, ez) = (vy * wz - vz * wy, vz * wx - vx * wz, vx * wy - vy * wx);
            let mine = BVec4A::new(own == 4 * g, own == 4 * g + 1, own == 4 * g + 2, own == 4 * g + 3);
            let in_cone = mine | (t.cmpgt(zero) & (ex * ex + ey * ey + ez * ez).cmple(self.radius2[g]));
            let q = Vec4::select(m.inside[g], cos_n, Vec4::select(in_cone, m.inv_omega[g], zero));
            sum += m.weight[g] * q;
        }
        sum.element_sum() / m.total
    }

    /// A bounce direction from support point `p` with unit normal `n`, and its solid-angle pdf
    /// (`uc` picks the sphere, `u` the direction). `None` when no synthetic object can be seen
    /// from above the surface at `p` (the bounce would bring nothing), or `p` is not finite.
    #[inline]
    pub fn sample(&self, p: Vec3, n: Vec3, uc: f32, u: Vec2) -> Option<(Vec3, f32)> {
        if !p.is_finite() {
            return None;
        }
        let m = self.mixture(p, n);
        if !(m.total > 0.0) {
            return None;
        }
        let target = uc * m.total;
        let (mut acc, mut pick) = (0.0, None);
        let weights: [f32; MAX_SPHERES] = std::array::from_fn(|i| m.weight[i / 4].to_array()[i % 4]);
        for (i, &w) in weights.iter().enumerate().take(self.count) {
            if w > 0.0 {
                acc += w;
                pick = Some(i);
                if target < acc {
                    break;
                }
            }
        }
        let pick = pick?;
        let (g, j) = (pick / 4, pick % 4);
        let (wi, own) = if m.inside[g].test(j) {
            (Frame::from_normal(n).to_world(cosine_hemisphere(u)), None)
        } else {
            let v = self.centre(pick) - p;
            let d2 = v.length_squared();
            let axis = v / d2.sqrt();
            // 1 − cos θ uniform on [0, 1 − cos θmax] (= Ω/2π): exact for tiny cones too.
            let one_minus = u.x * (1.0 / (2.0 * PI)) / m.inv_omega[g][j];
            let cos_max = m.cos_max[g][j];
            let cos_t = (1.0 - one_minus).max(cos_max);
            let sin_t = (one_minus * (2.0 - one_minus)).max(0.0).sqrt();
            let (sp, cp) = crate::core::trig::sin_cos_turns(u.y);
            (Frame::from_normal(axis).to_world(Vec3::new(sin_t * cp, sin_t * sp, cos_t)), Some(pick))
        };
        let pdf = self.mixture_pdf(&m, p, n, wi, own);
        (pdf > 0.0 && pdf.is_finite() && wi.is_finite()).then_some((wi, pdf))
    }

    /// The solid-angle pdf with which [`Self::sample`] at `p` (normal `n`) draws unit `wi`.
    #[inline]
    pub fn pdf(&self, p: Vec3, n: Vec3, wi: Vec3) -> f32 {
        if !p.is_finite() {
            return 0.0;
        }
        let m = self.mixture(p, n);
        if !(m.total > 0.0) {
            return 0.0;
        }
        self.mixture_pdf(&m, p, n, wi, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::hash::mix64;

    fn uniforms(seed: u64) -> impl FnMut() -> f32 {
        let mut s = seed;
        move || {
            s = mix64(s.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (s >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    fn ball(c: Vec3, r: f32) -> Vec<Vec3> {
        [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z].iter().map(|&d| c + d * r).collect()
    }

    /// Every sampled direction inside a cone, the pdf it returns is the one [`SyntheticBounds::pdf`] gives, and
    /// the estimate of a cone's solid angle (∫ 1 over the directions that see the sphere) is
    /// right: the mixture covers what it must, once.
    #[test]
    fn sampled_pdf_matches_and_estimates_are_unbiased() {
        // The last sphere stands behind the first as seen from p: their cones overlap, so the pdf
        // must sum both strategies there.
        let meshes = [
            ball(Vec3::new(0.0, 0.0, 1.0), 0.3),
            ball(Vec3::new(2.0, 0.5, 0.4), 0.4),
            ball(Vec3::new(-1.0, -3.0, 0.2), 0.2),
            ball(Vec3::new(0.2, 0.4, 2.2), 0.5),
            // Centre below the surface, top above it: it must still be drawn.
            ball(Vec3::new(1.2, -0.8, -0.15), 0.35),
        ];
        let b = SyntheticBounds::new(meshes.iter().map(|m| &m[..]));
        assert_eq!(b.count, 5);
        let (p, n) = (Vec3::new(0.1, 0.2, 0.0), Vec3::Z);
        let mut next = uniforms(7);
        let count = 400_000;
        let (mut est, mut sq) = ([0.0f64; 5], [0.0f64; 5]);
        for _ in 0..count {
            let (uc, u) = (next(), Vec2::new(next(), next()));
            let (wi, pdf) = b.sample(p, n, uc, u).expect("a sample");
            assert!((wi.length() - 1.0).abs() < 1e-5);
            let again = b.pdf(p, n, wi);
            assert!((again - pdf).abs() <= 1e-4 * pdf, "pdf {pdf} against {again}");
            for (k, (c, r2)) in (0..b.count).map(|i| (b.centre(i), b.radius2[i / 4][i % 4])).enumerate() {
                // Does the ray hit sphere k?
                let v = c - p;
                let t = v.dot(wi);
                if t > 0.0 && v.length_squared() - t * t <= r2 {
                    est[k] += 1.0 / pdf as f64;
                    sq[k] += 1.0 / (pdf as f64 * pdf as f64);
                }
            }
        }
        for (k, (c, r2)) in (0..b.count).map(|i| (b.centre(i), b.radius2[i / 4][i % 4])).enumerate() {
            let d2 = (c - p).length_squared() as f64;
            let sin2 = r2 as f64 / d2;
            let exact = 2.0 * std::f64::consts::PI * (1.0 - (1.0 - sin2).sqrt());
            let got = est[k] / count as f64;
            // Within four standard errors, which are small enough to see a missing strategy.
            let se = ((sq[k] / count as f64 - got * got) / count as f64).sqrt();
            assert!(se < 0.04 * exact, "sphere {k}: standard error {se} of {exact}");
            assert!((got - exact).abs() < 4.0 * se, "sphere {k}: {got} ± {se} against {exact}");
        }
    }

    /// Inside a bounding sphere the point falls back to the cosine hemisphere, and a sphere wholly
    /// below the surface is never drawn.
    #[test]
    fn inside_and_below() {
        let inside = [ball(Vec3::ZERO, 1.0)];
        let b = SyntheticBounds::new(inside.iter().map(|m| &m[..]));
        let (wi, pdf) = b.sample(Vec3::new(0.1, 0.0, 0.0), Vec3::Z, 0.5, Vec2::new(0.3, 0.6)).unwrap();
        assert!((pdf - wi.z / PI).abs() < 1e-6);
        let below = [ball(Vec3::new(0.0, 0.0, -5.0), 1.0)];
        let b = SyntheticBounds::new(below.iter().map(|m| &m[..]));
        assert!(b.sample(Vec3::ZERO, Vec3::Z, 0.5, Vec2::splat(0.5)).is_none());
        assert_eq!(b.pdf(Vec3::ZERO, Vec3::Z, Vec3::Z), 0.0);
    }

    /// Lanes past the spheres are never drawn, whether their centres (the origin) lie above or
    /// below the surface: with one sphere straight above the point at distance 2, every
    /// direction lies in that sphere's cone and has its cone's pdf.
    #[test]
    fn unused_lanes_are_never_drawn() {
        for (c, p) in [
            (Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -1.0)),
            (Vec3::new(0.0, 0.0, 3.0), Vec3::new(0.0, 0.0, 1.0)),
        ] {
            let one = [ball(c, 0.5)];
            let b = SyntheticBounds::new(one.iter().map(|m| &m[..]));
            assert_eq!((b.count, b.groups), (1, 1));
            let r2 = b.radius2[0][0];
            let omega = 2.0 * PI * (1.0 - (1.0 - r2 / 4.0).sqrt());
            let mut next = uniforms(5);
            for _ in 0..10_000 {
                let (wi, pdf) = b.sample(p, Vec3::Z, next(), Vec2::new(next(), next())).unwrap();
                let t = (b.centre(0) - p).dot(wi);
                assert!(t > 0.0 && t * t >= 4.0 - r2 - 1e-5, "{wi} outside the cone");
                assert!((pdf * omega - 1.0).abs() < 1e-3, "pdf {pdf} against {}", 1.0 / omega);
            }
        }
    }

    /// Hard cases give a finite direction and pdf every time an object can be seen: a small
    /// sphere 1e4 units out seen from 1.7 units away, a sphere whose cone is a 1e-3 rad sliver,
    /// points on a sphere's surface and at its centre. A point that is not finite gets none,
    /// and a one-vertex mesh (nothing to see) is never drawn.
    #[test]
    fn hard_cases_stay_finite() {
        let m =
            [ball(Vec3::splat(1e4), 0.05), ball(Vec3::new(0.0, 0.0, 1.0), 1.0), ball(Vec3::new(0.0, 100.0, 50.0), 0.1)];
        let b = SyntheticBounds::new(m.iter().map(|m| &m[..]));
        let mut next = uniforms(3);
        for p in [
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::splat(1e4 - 1.0),
            Vec3::new(0.0, 0.0, -0.5),
        ] {
            for _ in 0..1000 {
                let got = b.sample(p, Vec3::Z, next(), Vec2::new(next(), next()));
                let (wi, pdf) = got.unwrap_or_else(|| panic!("no sample at {p}"));
                assert!(wi.is_finite() && pdf.is_finite() && pdf > 0.0, "{p} {wi} {pdf}");
                assert!(
                    (b.pdf(p, Vec3::Z, wi) / pdf - 1.0).abs() < 1e-3,
                    "{p}: pdf {pdf} against {}",
                    b.pdf(p, Vec3::Z, wi)
                );
            }
        }
        assert!(b.sample(Vec3::splat(f32::NAN), Vec3::Z, 0.5, Vec2::splat(0.5)).is_none());
        let point = [vec![Vec3::new(0.0, 0.0, 3.0)]];
        let b = SyntheticBounds::new(point.iter().map(|m| &m[..]));
        assert!(b.sample(Vec3::ZERO, Vec3::Z, 0.5, Vec2::splat(0.5)).is_none());
    }

    /// Many meshes are grouped into at most MAX_SPHERES spheres that still bound every mesh.
    #[test]
    fn many_meshes_are_grouped_and_still_bounded() {
        let meshes: Vec<Vec<Vec3>> =
            (0..100).map(|i| ball(Vec3::new(i as f32 * 0.7, (i % 7) as f32, 0.0), 0.1)).collect();
        let b = SyntheticBounds::new(meshes.iter().map(|m| &m[..]));
        assert!(b.count <= MAX_SPHERES && !b.is_empty());
        for m in &meshes {
            for v in m {
                assert!(
                    (0..b.count).any(|i| b.centre(i).distance(*v) <= b.radius2[i / 4][i % 4].sqrt()),
                    "{v} unbounded"
                );
            }
        }
    }
}
