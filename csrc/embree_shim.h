/* Out-of-line copies of Embree's RTC_FORCEINLINE helpers, which exist only in the
 * header and so cannot be linked from Rust. Compiled by build.rs with the cc crate. */
#ifndef RAYVIS_EMBREE_SHIM_H
#define RAYVIS_EMBREE_SHIM_H
#include <embree3/rtcore.h>

/* rtcInitIntersectContext(context), callable through FFI. */
void rayvis_init_intersect_context(struct RTCIntersectContext* context);

#endif
