/* Headers that bindgen turns into src/accel/embree/sys.rs (written to OUT_DIR). */
#include <embree3/rtcore.h>
#include "csrc/embree_shim.h"
