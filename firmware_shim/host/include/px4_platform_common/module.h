/* Host stand-in for PX4's px4_platform_common/module.h: ModuleBase<T> (CRTP, work-queue
 * modules), the module documentation printers. Same public/protected interface as PX4's
 * (v1.16); re-implemented for the host, single process, simulated clock. */
#pragma once

#include <pthread.h>
#include <cstring>

#include <px4_platform_common/atomic.h>
#include <px4_platform_common/defines.h>
#include <px4_platform_common/log.h>
#include <px4_platform_common/posix.h>

extern pthread_mutex_t px4_modules_mutex;

template<class T>
class ModuleBase
{
public:
	ModuleBase() : _task_should_exit{false} {}
	virtual ~ModuleBase() {}

	static int main(int argc, char *argv[])
	{
		if (argc <= 1 || std::strcmp(argv[1], "-h") == 0 || std::strcmp(argv[1], "help") == 0 ||
		    std::strcmp(argv[1], "info") == 0 || std::strcmp(argv[1], "usage") == 0) {
			return T::print_usage();
		}

		if (std::strcmp(argv[1], "start") == 0) {
			return start_command_base(argc - 1, argv + 1);
		}

		if (std::strcmp(argv[1], "status") == 0) {
			return status_command();
		}

		if (std::strcmp(argv[1], "stop") == 0) {
			return stop_command();
		}

		lock_module();
		const int ret = T::custom_command(argc - 1, argv + 1);
		unlock_module();
		return ret;
	}

	static int start_command_base(int argc, char *argv[])
	{
		int ret = 0;
		lock_module();

		if (is_running()) {
			ret = -1;
			PX4_ERR("Task already running");

		} else {
			ret = T::task_spawn(argc, argv);

			if (ret < 0) {
				PX4_ERR("Task start failed (%i)", ret);
			}
		}

		unlock_module();
		return ret;
	}

	static int stop_command()
	{
		int ret = 0;
		lock_module();

		if (is_running()) {
			T *object = _object.load();

			if (object) {
				object->request_stop();
				unsigned i = 0;

				do {
					unlock_module();
					px4_usleep(10000); // the host clock advances: the work item's watchdog runs it
					lock_module();

					if (++i > 500 && _task_id != -1) {
						PX4_ERR("timeout, forcing stop");
						_task_id = -1;
						delete _object.load();
						_object.store(nullptr);
						ret = -1;
						break;
					}
				} while (_task_id != -1);

			} else {
				_task_id = -1;
			}
		}

		unlock_module();
		return ret;
	}

	static int status_command()
	{
		int ret = -1;
		lock_module();

		if (is_running() && _object.load()) {
			ret = _object.load()->print_status();

		} else {
			PX4_INFO("not running");
		}

		unlock_module();
		return ret;
	}

	virtual int print_status()
	{
		PX4_INFO("running");
		return 0;
	}

	virtual void run() {}

	static bool is_running() { return _task_id != -1; }

protected:
	virtual void request_stop() { _task_should_exit.store(true); }

	bool should_exit() const { return _task_should_exit.load(); }

	static void exit_and_cleanup()
	{
		lock_module();
		delete _object.load();
		_object.store(nullptr);
		_task_id = -1;
		unlock_module();
	}

	static T *get_instance() { return _object.load(); }

	static px4::atomic<T *> _object;
	static int _task_id;
	static constexpr const int task_id_is_work_queue = -2;

private:
	static void lock_module() { pthread_mutex_lock(&px4_modules_mutex); }
	static void unlock_module() { pthread_mutex_unlock(&px4_modules_mutex); }

	px4::atomic_bool _task_should_exit{false};
};

template<class T>
px4::atomic<T *> ModuleBase<T>::_object{nullptr};

template<class T>
int ModuleBase<T>::_task_id = -1;

extern "C" {
void PRINT_MODULE_DESCRIPTION(const char *description);
void PRINT_MODULE_USAGE_NAME(const char *executable_name, const char *category);
void PRINT_MODULE_USAGE_SUBCATEGORY(const char *subcategory);
void PRINT_MODULE_USAGE_NAME_SIMPLE(const char *executable_name, const char *category);
void PRINT_MODULE_USAGE_COMMAND_DESCR(const char *name, const char *description);
void PRINT_MODULE_USAGE_ARG(const char *values, const char *description, bool is_optional);
void PRINT_MODULE_USAGE_PARAM_FLAG(char option_char, const char *description, bool is_optional);
}

#define PRINT_MODULE_USAGE_COMMAND(name) PRINT_MODULE_USAGE_COMMAND_DESCR(name, nullptr);
#define PRINT_MODULE_USAGE_DEFAULT_COMMANDS() \
	PRINT_MODULE_USAGE_COMMAND("stop"); \
	PRINT_MODULE_USAGE_COMMAND_DESCR("status", "print status info");
