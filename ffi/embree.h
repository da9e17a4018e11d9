/* The C side of the Embree boundary, read by bindgen (see build.rs).
 *
 * Embree 3's or Embree 4's public API (LD_EMBREE_MAJOR, set by build.rs, picks one) plus the few
 * helpers of ffi/shim.c that stand in for what bindgen cannot bind (header-inline functions and
 * SSE control-register macros). */
#ifndef LIGHTDEPTH_FFI_EMBREE_H
#define LIGHTDEPTH_FFI_EMBREE_H

#ifndef LD_EMBREE_MAJOR
#define LD_EMBREE_MAJOR 3
#endif

#if LD_EMBREE_MAJOR == 4
#include <embree4/rtcore.h>

/* rtcInitRayQueryContext, rtcInitIntersectArguments and rtcInitOccludedArguments are
 * RTC_FORCEINLINE in the header: no symbols to link against. */
void ld_rtc_init_ray_query_context(struct RTCRayQueryContext* context);
void ld_rtc_init_intersect_arguments(struct RTCIntersectArguments* args);
void ld_rtc_init_occluded_arguments(struct RTCOccludedArguments* args);
#else
#include <embree3/rtcore.h>

/* rtcInitIntersectContext is RTC_FORCEINLINE in the header: no symbol to link against. */
void ld_rtc_init_intersect_context(struct RTCIntersectContext* context);
#endif

/* The Embree version the headers describe (RTC_VERSION, e.g. 40200). */
int ld_rtc_header_version(void);

/* Set flush-to-zero and denormals-are-zero in the calling thread's MXCSR (no-op off x86). */
void ld_rtc_set_ftz_daz(void);

/* 1 when both FTZ and DAZ are set in the calling thread (always 1 off x86). */
int ld_rtc_ftz_daz_enabled(void);

#endif
