#include "embree_shim.h"

void rayvis_init_intersect_context(struct RTCIntersectContext* context)
{
    rtcInitIntersectContext(context);
}
