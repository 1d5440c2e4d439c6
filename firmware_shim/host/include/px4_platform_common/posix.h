/* Host stand-in: px4_usleep advances the simulated clock and runs due work items. */
#pragma once

#include <cstdint>

int px4_usleep(uint32_t usec);
