/* Host stand-in for PX4's px4_platform_common/log.h: printf to stdout, as PX4's posix build. */
#pragma once

#include <cstdio>

#ifndef MODULE_NAME
#define MODULE_NAME "host"
#endif

#define PX4_LOG_NAMED_(level, fmt, ...) \
	do { std::printf(level " [%s] " fmt "\n", MODULE_NAME, ##__VA_ARGS__); std::fflush(stdout); } while (0)

#define PX4_INFO(fmt, ...) PX4_LOG_NAMED_("INFO ", fmt, ##__VA_ARGS__)
#define PX4_WARN(fmt, ...) PX4_LOG_NAMED_("WARN ", fmt, ##__VA_ARGS__)
#define PX4_ERR(fmt, ...) PX4_LOG_NAMED_("ERROR", fmt, ##__VA_ARGS__)
#define PX4_DEBUG(fmt, ...) do { } while (0)
#define PX4_INFO_RAW(fmt, ...) do { std::printf(fmt, ##__VA_ARGS__); std::fflush(stdout); } while (0)
