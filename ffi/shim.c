/* Helpers bindgen cannot bind: Embree's header-inline functions and the SSE MXCSR macros. */
#include "embree.h"

#if defined(__SSE__) || defined(__x86_64__) || defined(_M_X64)
#include <xmmintrin.h>
#include <pmmintrin.h>
#define LD_HAVE_MXCSR 1
#else
#define LD_HAVE_MXCSR 0
#endif

#if LD_EMBREE_MAJOR == 4
void ld_rtc_init_ray_query_context(struct RTCRayQueryContext* context)
{
    rtcInitRayQueryContext(context);
}

void ld_rtc_init_intersect_arguments(struct RTCIntersectArguments* args)
{
    rtcInitIntersectArguments(args);
}

void ld_rtc_init_occluded_arguments(struct RTCOccludedArguments* args)
{
    rtcInitOccludedArguments(args);
}
#else
void ld_rtc_init_intersect_context(struct RTCIntersectContext* context)
{
    rtcInitIntersectContext(context);
}
#endif

int ld_rtc_header_version(void)
{
    return RTC_VERSION;
}

void ld_rtc_set_ftz_daz(void)
{
#if LD_HAVE_MXCSR
    _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
    _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
#endif
}

int ld_rtc_ftz_daz_enabled(void)
{
#if LD_HAVE_MXCSR
    return _MM_GET_FLUSH_ZERO_MODE() == _MM_FLUSH_ZERO_ON
        && _MM_GET_DENORMALS_ZERO_MODE() == _MM_DENORMALS_ZERO_ON;
#else
    return 1;
#endif
}
