//! Embree 4's query calls: `RTCIntersectArguments` / `RTCOccludedArguments` with feature masks;
//! shadow rays point the arguments' context at an `RTCRayQueryContext` extended by the origin
//! class, which the occlusion filter reads.
//!
//! The filter is a per-geometry occlusion filter (`rtcSetGeometryOccludedFilterFunction`), as on
//! Embree 3. The other placement Embree 4 offers, `RTCOccludedArguments::filter` with
//! `RTC_SCENE_FLAG_FILTER_FUNCTION_IN_ARGUMENTS` and the filter enabled on the geometries that may
//! let rays pass, was measured against it on the dragon (support dragon beside a synthetic ball,
//! single thread, paired runs): 0.87× and 0.95× the per-geometry filter's rate where the filter
//! rejects most hits, 1.02× and 0.97× where it rejects none. The feature masks name what the
//! queries use (triangles; the geometry filter on shadow rays only); Embree documents them for
//! its SYCL devices, and its CPU kernels may ignore them.

use super::{OcclusionMode, Valid8, Valid16, passes, sys};
use crate::core::visibility::PrimClass;

pub(super) const MAJOR: u32 = 4;

/// The query context of shadow rays: Embree's context followed by the origin class. Embree
/// passes `RTCOccludedArguments::context` (a pointer to `base`) to the filter callback, which
/// casts it back to this struct.
#[repr(C)]
struct OcclusionContext {
    base: sys::RTCRayQueryContext,
    origin: u32,
}

/// The occlusion filter: reject (set `valid` to 0) every hit the visibility table lets pass.
unsafe extern "C" fn occlusion_filter(args: *const sys::RTCFilterFunctionNArguments) {
    // SAFETY: Embree calls this with valid arguments for the duration of the call. The filter is
    // only installed for *occlusion* queries, and every occlusion query of this module that can
    // reach it passes arguments whose context is an `OcclusionContext` (repr(C), Embree's
    // context as first field), so the context pointer may be read as one. `valid` has `N`
    // entries.
    unsafe {
        let args = &*args;
        let ctx = &*(args.context as *const OcclusionContext);
        if passes(ctx.origin, args.geometryUserPtr) {
            std::slice::from_raw_parts_mut(args.valid, args.N as usize).fill(0);
        }
    }
}

/// The scene flags: none (the filter is per geometry, not in the arguments).
pub(super) fn scene_flags(_mode: OcclusionMode) -> sys::RTCSceneFlags {
    sys::RTC_SCENE_FLAG_NONE
}

/// Install the occlusion filter on a geometry whose hits the visibility table may let pass.
///
/// # Safety
/// `geom` must be a live, uncommitted geometry.
pub(super) unsafe fn install_occlusion_filter(geom: sys::RTCGeometry) {
    // SAFETY: the caller passes a live geometry.
    unsafe { sys::rtcSetGeometryOccludedFilterFunction(geom, Some(occlusion_filter)) }
}

/// The arguments of every kind of query, initialised by `rtcInit*Arguments` and narrowed to the
/// features this engine uses; copied for every query.
#[derive(Clone, Copy)]
pub(super) struct Queries {
    incoherent: sys::RTCIntersectArguments,
    coherent: sys::RTCIntersectArguments,
    /// Shadow rays through the filter (the context is set per query).
    filtered: sys::RTCOccludedArguments,
    /// Shadow rays without a filter (mask mode).
    plain: sys::RTCOccludedArguments,
    context: sys::RTCRayQueryContext,
}

// Every method: `scene` must be a committed scene of this module's engine (its occlusion filters,
// if any, installed by `install_occlusion_filter`); the ray or packet
// lives for the call.
impl Queries {
    pub(super) fn new(_mode: OcclusionMode) -> Queries {
        let mut incoherent = sys::RTCIntersectArguments::default();
        let mut filtered = sys::RTCOccludedArguments::default();
        let mut context = sys::RTCRayQueryContext::default();
        // SAFETY: each pointer is to a valid, writable struct of the type the function fills.
        unsafe {
            sys::ld_rtc_init_intersect_arguments(&mut incoherent);
            sys::ld_rtc_init_occluded_arguments(&mut filtered);
            sys::ld_rtc_init_ray_query_context(&mut context);
        }
        // Triangles only; no filter on closest hits.
        incoherent.feature_mask = sys::RTC_FEATURE_FLAG_TRIANGLE;
        let coherent = sys::RTCIntersectArguments { flags: sys::RTC_RAY_QUERY_FLAG_COHERENT, ..incoherent };
        let plain = sys::RTCOccludedArguments { feature_mask: sys::RTC_FEATURE_FLAG_TRIANGLE, ..filtered };
        filtered.feature_mask = sys::RTC_FEATURE_FLAG_TRIANGLE | sys::RTC_FEATURE_FLAG_FILTER_FUNCTION_IN_GEOMETRY;
        Queries { incoherent, coherent, filtered, plain, context }
    }

    /// `rtcIntersect1`.
    #[inline]
    pub(super) unsafe fn intersect1(&self, scene: sys::RTCScene, rh: &mut sys::RTCRayHit) {
        let mut args = self.incoherent;
        // SAFETY: see the impl; `args` (no context, no filter) is on this stack frame.
        unsafe { sys::rtcIntersect1(scene, rh, &mut args) }
    }

    /// `rtcIntersect8` of a coherent packet.
    #[inline]
    pub(super) unsafe fn intersect8(&self, valid: &Valid8, scene: sys::RTCScene, packet: &mut sys::RTCRayHit8) {
        let mut args = self.coherent;
        // SAFETY: see the impl; `valid` is aligned as Embree requires and marks the lanes that
        // hold rays to trace; `args` is on this stack frame.
        unsafe { sys::rtcIntersect8(valid.0.as_ptr(), scene, packet, &mut args) }
    }

    /// `rtcIntersect16` of a coherent packet.
    #[inline]
    pub(super) unsafe fn intersect16(&self, valid: &Valid16, scene: sys::RTCScene, packet: &mut sys::RTCRayHit16) {
        let mut args = self.coherent;
        // SAFETY: as in `intersect8`.
        unsafe { sys::rtcIntersect16(valid.0.as_ptr(), scene, packet, &mut args) }
    }

    /// `rtcOccluded1` of a shadow ray leaving a point of class `origin`, through the filter.
    #[inline]
    pub(super) unsafe fn occluded1_filtered(&self, scene: sys::RTCScene, ray: &mut sys::RTCRay, origin: PrimClass) {
        let mut context = OcclusionContext { base: self.context, origin: origin as u32 };
        let mut args = self.filtered;
        args.context = &mut context.base;
        // SAFETY: see the impl; `args.context` points to an `OcclusionContext` (what the filter
        // expects); both are on this stack frame for the call.
        unsafe { sys::rtcOccluded1(scene, ray, &mut args) }
    }

    /// `rtcOccluded1` without a filter (mask mode).
    #[inline]
    pub(super) unsafe fn occluded1(&self, scene: sys::RTCScene, ray: &mut sys::RTCRay) {
        let mut args = self.plain;
        // SAFETY: see the impl; no filter is installed in mask mode and `args` has none.
        unsafe { sys::rtcOccluded1(scene, ray, &mut args) }
    }
}
