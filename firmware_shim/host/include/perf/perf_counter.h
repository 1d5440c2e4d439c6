#pragma once
#include <lib/perf/perf_counter.h>
