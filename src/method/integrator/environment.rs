//! Environment look-ups (eq. 2): what a ray that reaches the captured room finds there. In
//! light-depth lighting the map is looked up at the point the ray meets (parallax-correct from
//! any camera, surface-aware where the room is modelled); in directional lighting by the ray's
//! direction alone. Also the pdf with which light sampling would have drawn the same light (for
//! MIS), the points the map cannot see, and the plate behind synthetic objects.

use glam::Vec3;

use super::{Integrator, Surf};
use crate::accel::RayEngine;
use crate::core::ray::{Hit, Ray};
use crate::core::visibility::PrimClass;
use crate::map::{LightDepthMap, MapPoint, Occlusion};
use crate::method::map_surfaces::MapSurfaces;
use crate::scene::Lighting;

/// M at room point `p` (bilinear), through its [`MapPoint`] when the path loop has made one.
#[inline]
pub(super) fn captured_m(m: &LightDepthMap, p: Vec3, view: Option<&MapPoint>) -> Vec3 {
    view.map_or_else(|| m.radiance_point(p), |v| m.radiance_at(v))
}

/// M at a room point viewed as `v` whose surface has unit normal `n` (facing the map origin):
/// the bilinear lookup over only those of its four pixels that show that surface
/// ([`MapSurfaces::shows_surface`]), so that a floor point next to a wall, or a table's edge,
/// does not take the other surface's colour, and without the silhouette pixels among them while
/// another shows the surface ([`MapSurfaces::on_silhouette`]: a table top's edge pixel holds
/// some of the floor beyond the edge), nor the pixels at a crease ([`MapSurfaces::on_crease`]:
/// a pixel at the foot of a wall holds some of the wall). `None` when none of the four shows the surface.
#[inline]
pub(super) fn surface_m(m: &LightDepthMap, surfaces: &MapSurfaces, v: &MapPoint, n: Vec3) -> Option<Vec3> {
    let taps = m.bilinear_taps(v);
    let (shows, clean) = surfaces.showing(&taps, n);
    // Silhouette and crease pixels blend the surface with what lies behind its edge or beside
    // it: left out while a clean pixel shows the surface.
    let use_mask = if clean != 0 { clean } else { shows };
    let (mut sum, mut w, mut flat, mut k) = (Vec3::ZERO, 0.0f32, Vec3::ZERO, 0u32);
    for (i, &(x, y, t)) in taps.iter().enumerate() {
        if use_mask & (1 << i) != 0 {
            let c = m.pixel_radiance(x, y);
            (sum, w, flat, k) = (sum + c * t, w + t, flat + c, k + 1);
        }
    }
    // Only pixels of zero weight show the surface (the point sits on a pixel centre's column or
    // row): their plain mean.
    let c = if w > 0.0 { sum / w } else { flat / k as f32 };
    (k > 0 && c.is_finite()).then_some(c)
}

/// Points of a camera ray tested by [`Integrator::crosses_unseen`]: a real object's unseen
/// volume (from its front to the wall behind, as the capture point sees it) spans tens of
/// centimetres, a camera ray a few metres.
pub(super) const UNSEEN_STEPS: u32 = 32;

/// Whether the map holds a photograph of a room point ([`Integrator::map_sight`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Sight {
    /// The map's pixels there show the point.
    Seen,
    /// The map shows something else there that is in the scene (a modelled mesh, the map's
    /// depth surface) or the point's other face: the point is shaded with its material.
    Hidden,
    /// The map shows a real object that is in no mesh in front of the point: the point keeps
    /// the map's colour, the best estimate there is (exact from the capture point).
    Covered,
}

impl<E: RayEngine> Integrator<'_, E> {
    /// Does the map hold a photograph of the room point `s` (viewed as `v`)? [`Sight::Hidden`]
    /// when the map origin is behind the face being looked at, or when a nearer pixel that lies
    /// on a modelled room mesh or on the map's depth surface fills the map in its direction
    /// (the table in front of the floor under it, a cabinet nobody modelled in front of the
    /// wall). A nearer pixel on neither is a real object left out of the scene altogether (the
    /// depth surface turned off, or its pixels too ragged to join): [`Sight::Covered`].
    pub(super) fn map_sight(&self, m: &LightDepthMap, v: &MapPoint, s: &Surf) -> Sight {
        let hidden = |yes: bool| if yes { Sight::Hidden } else { Sight::Covered };
        match m.hides(v, s.p, s.ng) {
            // None of its four pixels shows this surface, and one of them lies on a modelled
            // mesh (the thin front face of a table top, seen edge-on from the capture point):
            // what they show is that mesh.
            Occlusion::Visible => {
                if self.surfaces.as_ref().is_some_and(|f| f.shows_only_another_mesh(&m.bilinear_taps(v), s.ng)) {
                    Sight::Hidden
                } else {
                    Sight::Seen
                }
            }
            Occlusion::BackFacing => Sight::Hidden,
            // A nearer pixel on the map's depth surface is a real object now in the scene too.
            Occlusion::Behind { pixel: (x, y) } => hidden(
                self.surfaces.as_ref().is_some_and(|f| f.on_modelled(x as u32, y as u32))
                    || self.depth_surface.as_ref().is_some_and(|d| d.covers(x, y)),
            ),
        }
    }

    /// Does the camera ray from `org` along `dir` pass, before its first hit at parameter `t`,
    /// through space the capture point never saw: behind a map pixel that lies on no modelled
    /// mesh, farther from the map origin than that pixel's depth
    /// ([`LightDepthMap::behind_pixel`])? The sides and back of a real object that the capture
    /// saw only from the front may stand there, so whatever the ray meets beyond is a guess.
    /// Tested at [`UNSEEN_STEPS`] points of the segment, and only with a depth surface (the map
    /// shows something unmodelled; behind modelled meshes the room is what they model).
    pub(super) fn crosses_unseen(&self, m: &LightDepthMap, org: Vec3, dir: Vec3, t: f32) -> bool {
        if self.depth_surface.is_none() {
            return false;
        }
        let modelled = |x: usize, y: usize| self.surfaces.as_ref().is_some_and(|f| f.on_modelled(x as u32, y as u32));
        m.segment_behind(org, org + dir * t, UNSEEN_STEPS, |x, y| !modelled(x, y))
    }

    /// Does a camera ray from `org` that met nothing along `dir` show what the map holds in
    /// that direction? Not when the map's pixel there is positioned and the camera stands away
    /// from the map origin (by more than a thousandth of that pixel's depth): the ray has
    /// passed through a gap in the room (a cut in the depth surface, beside a real object the
    /// capture point saw only from the front), and the map along its direction is a guess.
    pub(super) fn escape_seen(&self, m: &LightDepthMap, org: Vec3, dir: Vec3) -> bool {
        if !m.has_depth() || self.opts.lighting != Lighting::LightDepth {
            return true;
        }
        let (x, y) = m.pixel_of_dir(dir);
        let depth = m.depth_light()[y * m.width() + x];
        !(depth.is_finite() && depth > 0.0) || m.transform().wtl_point(org).length() <= 1e-3 * depth
    }

    /// M at room point `s` (its [`MapPoint`] set): the surface-aware lookup ([`surface_m`]) when
    /// the room is modelled, else the bilinear one.
    #[inline]
    pub(super) fn m_of(&self, m: &LightDepthMap, s: &Surf) -> Vec3 {
        match (&self.surfaces, s.view.as_ref()) {
            (Some(f), Some(v)) => surface_m(m, f, v, s.ng).unwrap_or_else(|| m.radiance_at(v)),
            _ => captured_m(m, s.p, s.view.as_ref()),
        }
    }

    /// Radiance of the map along an escaped ray (zero in full mode or without a map).
    /// `seen` (a camera ray) gets the bilinear lookup; rays that MIS against light sampling get
    /// the piecewise-constant pixel that light sampling itself uses, or a bright pixel would leak
    /// into its neighbours' footprint with a BSDF-side MIS weight near 1 (fireflies).
    #[inline]
    pub(super) fn escaped(&self, dir: Vec3, seen: bool) -> Vec3 {
        match self.map {
            Some(m) if seen => m.radiance_dir(dir),
            Some(m) => m.radiance_dir_nearest(dir),
            None => Vec3::ZERO,
        }
    }

    /// Captured radiance of an environment (or support) point q reached along `dir`; `seen` as
    /// for [`Self::escaped`].
    #[inline]
    pub(super) fn captured(&self, q: Vec3, view: Option<&MapPoint>, dir: Vec3, seen: bool) -> Vec3 {
        match (self.map, self.opts.lighting) {
            (Some(m), Lighting::LightDepth) if seen => captured_m(m, q, view),
            (Some(m), Lighting::LightDepth) => m.radiance_point_nearest(q),
            (Some(m), Lighting::Directional) if seen => m.radiance_dir(dir),
            (Some(m), Lighting::Directional) => m.radiance_dir_nearest(dir),
            // Full lighting has no map (`Integrator::new` drops one).
            (Some(_), Lighting::Full) | (None, _) => Vec3::ZERO,
        }
    }

    /// What a BSDF ray from `p` that reaches environment/support point `q` along `dir` finds:
    /// the captured radiance there as light sampling sees it (the piecewise-constant pixel), and
    /// the pdf with which NEE at `p` would have produced that map light (0 for lights NEE never
    /// draws). One pixel lookup serves both.
    #[inline]
    pub(super) fn map_light_at(&self, p: Vec3, q: Vec3, view: Option<&MapPoint>, dir: Vec3) -> (Vec3, f32) {
        match (self.map, self.opts.lighting) {
            (Some(m), Lighting::LightDepth) => {
                let (pdf, (x, y)) = match view {
                    Some(v) => m.pdf_at(p, v),
                    None => m.pdf_point_pixel(p, q),
                };
                let le = m.pixel_radiance(x, y);
                let pdf = self.map_select * pdf;
                if self.surfaces.is_none() {
                    return (le, pdf);
                }
                let (x, y) = (x as u32, y as u32);
                if self.texel_on_support(x, y) {
                    return (le, 0.0);
                }
                let r = self.emitter_ratio(x, y, (q - p).normalize_or_zero());
                (le, if r > 0.0 { pdf / r } else { 0.0 })
            }
            (Some(m), Lighting::Directional) => (m.radiance_dir_nearest(dir), self.map_select * m.pdf_dir(p, dir)),
            (Some(_), Lighting::Full) | (None, _) => (Vec3::ZERO, 0.0),
        }
    }

    /// What a BSDF ray from `p` that escapes every mesh along `dir` finds: the map pixel seen from
    /// the map origin along `dir` (piecewise constant, as light sampling draws it), and the pdf
    /// with which NEE at `p` draws that pixel's light: 0 for a pixel on a support mesh, which
    /// [`Self::nee_sample`] never draws (so the BSDF ray takes that light whole). The pixel's
    /// positioned light lies along `dir` from the map origin, not from `p`, so the pairing is the
    /// method's approximation anyway; NEE's emitter-cosine ratio, evaluated towards the pixel's
    /// centre, moved a shadow catcher's mean by −0.09% and is left out.
    #[inline]
    pub(super) fn escaped_map_light(&self, m: &LightDepthMap, p: Vec3, dir: Vec3) -> (Vec3, f32) {
        let (lp, (x, y)) = m.pdf_dir_pixel(p, dir);
        let (le, pdf) = (m.pixel_radiance(x, y), self.map_select * lp);
        (le, if self.texel_on_support(x as u32, y as u32) { 0.0 } else { pdf })
    }

    /// Does a camera ray whose closest hit is `hit` need the plate behind it (the captured
    /// radiance of the real place the synthetic objects cover)? Yes when `hit` is shaded as
    /// synthetic outside full mode: the caller then traces the camera ray among the real classes
    /// and hands the result to [`Self::li_traced`].
    #[inline]
    pub fn wants_plate(&self, hit: &Hit) -> bool {
        self.opts.lighting != Lighting::Full && self.scene.meshes[hit.geom_id as usize].class == PrimClass::Synthetic
    }

    /// The plate along camera ray `ray` from its closest hit among the real classes (`None`:
    /// the ray leaves the modelled place).
    pub(super) fn plate(&self, ray: &Ray, behind: Option<Hit>) -> Vec3 {
        let Some(h) = behind else { return self.escaped(ray.dir, true) };
        let mut s = self.surface(ray, &h);
        match (self.map, self.opts.lighting) {
            // As the beauty's own lookups take it where the camera sees the room directly, so that
            // the delta pass is what the objects change.
            (Some(m), Lighting::LightDepth) => {
                s.view = Some(m.view_point(s.p));
                self.m_of(m, &s)
            }
            // The directional baseline: a support point keeps its photographed colour, looked
            // up at its position; the rest of the room is the map along the ray.
            (Some(m), Lighting::Directional) => match s.class {
                PrimClass::Support => m.radiance_point(s.p),
                PrimClass::Environment | PrimClass::Captured | PrimClass::Synthetic => {
                    self.captured(s.p, None, ray.dir, true)
                }
            },
            (Some(_), Lighting::Full) | (None, _) => self.captured(s.p, None, ray.dir, true),
        }
    }
}
