/* Host stand-in for PX4's px4_platform_common/defines.h (the parts bdq_control uses).
 * Not PX4 code: a minimal re-implementation of the interface for the host build. */
#pragma once

#include <cmath>
#include <cstdint>

#ifndef __EXPORT
#define __EXPORT __attribute__((visibility("default")))
#endif

#define PX4_OK 0
#define PX4_ERROR (-1)
#define PX4_ISFINITE(x) std::isfinite(x)

#ifndef M_PI_F
#define M_PI_F 3.14159265358979323846f
#endif
#ifndef M_TWOPI_F
#define M_TWOPI_F 6.28318530717958647692f
#endif
