//! Embree 3's query calls: every query passes an `RTCIntersectContext`; shadow rays pass one
//! extended by the origin class, which the per-geometry occlusion filter reads.

use super::{OcclusionMode, Valid8, Valid16, passes, sys};
use crate::core::visibility::PrimClass;

pub(super) const MAJOR: u32 = 3;

/// The intersect context of shadow rays: Embree's context followed by the origin class. Embree
/// passes the pointer to `base` to the filter callback, which casts it back to this struct.
#[repr(C)]
struct OcclusionContext {
    base: sys::RTCIntersectContext,
    origin: u32,
}

/// The occlusion filter: reject (set `valid` to 0) every hit the visibility table lets pass.
unsafe extern "C" fn occlusion_filter(args: *const sys::RTCFilterFunctionNArguments) {
    // SAFETY: Embree calls this with valid arguments for the duration of the call. The filter is
    // only installed as an *occlusion* filter, and every occlusion query of this module passes an
    // `OcclusionContext` (repr(C), Embree's context as first field), so the context pointer may be
    // read as one. `valid` has `N` entries.
    unsafe {
        let args = &*args;
        let ctx = &*(args.context as *const OcclusionContext);
        if passes(ctx.origin, args.geometryUserPtr) {
            std::slice::from_raw_parts_mut(args.valid, args.N as usize).fill(0);
        }
    }
}

/// The scene flags: none (the filter is per geometry).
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

/// A context initialised by `rtcInitIntersectContext`, copied for every query.
#[derive(Clone, Copy)]
pub(super) struct Queries {
    context: sys::RTCIntersectContext,
}

// Every method: `scene` must be a committed scene of this module's engine (its occlusion filters,
// if any, installed by `install_occlusion_filter`); the ray or packet lives for the call.
impl Queries {
    pub(super) fn new(_mode: OcclusionMode) -> Queries {
        let mut context = sys::RTCIntersectContext::default();
        // SAFETY: `context` is a valid, writable RTCIntersectContext.
        unsafe { sys::ld_rtc_init_intersect_context(&mut context) };
        Queries { context }
    }

    /// `rtcIntersect1`.
    #[inline]
    pub(super) unsafe fn intersect1(&self, scene: sys::RTCScene, rh: &mut sys::RTCRayHit) {
        let mut context = self.context;
        // SAFETY: see the impl; `context` is on this stack frame for the call.
        unsafe { sys::rtcIntersect1(scene, &mut context, rh) }
    }

    /// `rtcIntersect8` of a coherent packet.
    #[inline]
    pub(super) unsafe fn intersect8(&self, valid: &Valid8, scene: sys::RTCScene, packet: &mut sys::RTCRayHit8) {
        let mut context = self.context;
        context.flags = sys::RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        // SAFETY: see the impl; `valid` is aligned as Embree requires and marks the lanes that
        // hold rays to trace; `context` is on this stack frame for the call.
        unsafe { sys::rtcIntersect8(valid.0.as_ptr(), scene, &mut context, packet) }
    }

    /// `rtcIntersect16` of a coherent packet.
    #[inline]
    pub(super) unsafe fn intersect16(&self, valid: &Valid16, scene: sys::RTCScene, packet: &mut sys::RTCRayHit16) {
        let mut context = self.context;
        context.flags = sys::RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        // SAFETY: as in `intersect8`.
        unsafe { sys::rtcIntersect16(valid.0.as_ptr(), scene, &mut context, packet) }
    }

    /// `rtcOccluded1` of a shadow ray leaving a point of class `origin`, through the filter.
    #[inline]
    pub(super) unsafe fn occluded1_filtered(&self, scene: sys::RTCScene, ray: &mut sys::RTCRay, origin: PrimClass) {
        let mut context = OcclusionContext { base: self.context, origin: origin as u32 };
        // SAFETY: see the impl; `context` is an `OcclusionContext` (what the filter expects) on
        // this stack frame for the call.
        unsafe { sys::rtcOccluded1(scene, &mut context.base, ray) }
    }

    /// `rtcOccluded1` without a filter (mask mode).
    #[inline]
    pub(super) unsafe fn occluded1(&self, scene: sys::RTCScene, ray: &mut sys::RTCRay) {
        let mut context = self.context;
        // SAFETY: see the impl; no filter is installed in mask mode.
        unsafe { sys::rtcOccluded1(scene, &mut context, ray) }
    }
}
