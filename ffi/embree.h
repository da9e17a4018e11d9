/* The C side of the Embree boundary, read by bindgen (see build.rs).
 *
 * Embree 3's public API plus the few helpers of ffi/shim.c that stand in for what bindgen
 * cannot bind (header-inline functions and SSE control-register macros). */
#ifndef LIGHTDEPTH_FFI_EMBREE_H
#define LIGHTDEPTH_FFI_EMBREE_H

#include <embree3/rtcore.h>

/* rtcInitIntersectContext is RTC_FORCEINLINE in the header: no symbol to link against. */
void ld_rtc_init_intersect_context(struct RTCIntersectContext* context);

/* Set flush-to-zero and denormals-are-zero in the calling thread's MXCSR (no-op off x86). */
void ld_rtc_set_ftz_daz(void);

/* 1 when both FTZ and DAZ are set in the calling thread (always 1 off x86). */
int ld_rtc_ftz_daz_enabled(void);

#endif
