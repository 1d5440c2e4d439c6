/* Host stand-in for PX4's parameter API (param_find/get/set) and px4::params. The enum and
 * the defaults are generated from the module's module.yaml by firmware_shim/host/build.py
 * (px4_parameters_host.hpp), as PX4 generates px4_parameters.hpp from it. */
#pragma once

#include <cstdint>

#include "px4_parameters_host.hpp"

typedef int16_t param_t;
#define PARAM_INVALID ((param_t)-1)

enum param_type_t : uint8_t {
	PARAM_TYPE_INT32 = 0,
	PARAM_TYPE_FLOAT = 1
};

param_t param_find(const char *name);
param_type_t param_type(param_t param);
int param_get(param_t param, void *val);
int param_set(param_t param, const void *val);
const char *param_name(param_t param);
int param_count();

static inline param_t param_handle(px4::params p) { return static_cast<param_t>(p); }
