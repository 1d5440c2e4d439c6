/* The SITL C ABI over the host build of bdq_control (firmware_shim/host/sitl.py drives it):
 * lifecycle, simulated clock, parameters, topic publish/read, one work-queue pass.
 * The typed bdq_sitl_publish_<topic>/bdq_sitl_read_<topic> functions are generated
 * (sitl_topics.cpp, see build.py). */
#include <drivers/drv_hrt.h>
#include <px4_platform_common/defines.h>
#include <px4_platform_common/param.h>

#include "px4_host.hpp"

extern "C" {
#include "bdq_controller.h"
}

#include <cstring>

extern "C" int bdq_control_main(int argc, char *argv[]);

extern "C" {

__EXPORT int bdq_sitl_command(int argc, const char *const *argv)
{
	char *args[16] {};
	char storage[16][64] {};

	if (argc < 1 || argc > 16) {
		return -1;
	}

	for (int i = 0; i < argc; ++i) {
		std::strncpy(storage[i], argv[i], sizeof(storage[i]) - 1);
		args[i] = storage[i];
	}

	return bdq_control_main(argc, args);
}

__EXPORT int bdq_sitl_create(void)
{
	hrt_host_set_time(0);
	return 0;
}

__EXPORT int bdq_sitl_start(void)
{
	const char *argv[] = {"bdq_control", "start"};
	return bdq_sitl_command(2, argv);
}

__EXPORT int bdq_sitl_stop(void)
{
	const char *argv[] = {"bdq_control", "stop"};
	return bdq_sitl_command(2, argv);
}

__EXPORT void bdq_sitl_set_time_us(uint64_t t) { hrt_host_set_time(t); }
__EXPORT uint64_t bdq_sitl_time_us(void) { return hrt_absolute_time(); }
__EXPORT int bdq_sitl_run(void) { return px4_host_run_work_items(); }

__EXPORT int bdq_sitl_param_set_float(const char *name, float value)
{
	const param_t p = param_find(name);
	return (p != PARAM_INVALID && param_type(p) == PARAM_TYPE_FLOAT) ? param_set(p, &value) : -1;
}

__EXPORT int bdq_sitl_param_set_int(const char *name, int32_t value)
{
	const param_t p = param_find(name);
	return (p != PARAM_INVALID && param_type(p) == PARAM_TYPE_INT32) ? param_set(p, &value) : -1;
}

__EXPORT int bdq_sitl_param_get_float(const char *name, float *value)
{
	const param_t p = param_find(name);
	return (p != PARAM_INVALID && param_type(p) == PARAM_TYPE_FLOAT) ? param_get(p, value) : -1;
}

__EXPORT int bdq_sitl_param_get_int(const char *name, int32_t *value)
{
	const param_t p = param_find(name);
	return (p != PARAM_INVALID && param_type(p) == PARAM_TYPE_INT32) ? param_get(p, value) : -1;
}

__EXPORT int bdq_sitl_real_is_float(void) { return BDQ_REAL_IS_FLOAT; }
__EXPORT uint32_t bdq_sitl_controller_size(void) { return static_cast<uint32_t>(sizeof(bdq_controller)); }
__EXPORT double bdq_sitl_max_speed_rad_s(void) { return static_cast<double>(BDQ_MAX_SPEED_RAD_S); }

} // extern "C"
