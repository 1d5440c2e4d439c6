/* Host stand-in for PX4's drivers/drv_hrt.h: a settable simulated clock (microseconds). */
#pragma once

#include <cstdint>

typedef uint64_t hrt_abstime;

hrt_abstime hrt_absolute_time();
void hrt_host_set_time(hrt_abstime t);

inline hrt_abstime hrt_elapsed_time(const hrt_abstime *then) { return hrt_absolute_time() - *then; }

namespace time_literals
{
constexpr hrt_abstime operator "" _s(unsigned long long seconds) { return hrt_abstime(seconds * 1000000ULL); }
constexpr hrt_abstime operator "" _ms(unsigned long long ms) { return hrt_abstime(ms * 1000ULL); }
constexpr hrt_abstime operator "" _us(unsigned long long us) { return hrt_abstime(us); }
} // namespace time_literals
