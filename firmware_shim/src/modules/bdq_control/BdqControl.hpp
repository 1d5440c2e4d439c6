/**
 * @file BdqControl.hpp
 * PX4 module around the generated bidirectional-thrust quadrotor controller (generated/).
 *
 * Runs on the rate_ctrl work queue, one controller step per vehicle_angular_velocity sample
 * (the same trigger and dt handling as mc_rate_control), and publishes actuator_motors
 * directly (w_i / w_max in [-1, 1], reversible_flags = 0xF) plus bdq_status.
 * All math is in generated/ (C99); this class only moves data between uORB and the
 * controller's structs, through frames.hpp for NED/FRD <-> ENU/FLU.
 *
 * Targets the PX4 v1.16 API (see firmware_shim/README.md).
 */
#pragma once

#include <px4_platform_common/defines.h>
#include <px4_platform_common/module.h>
#include <px4_platform_common/module_params.h>
#include <px4_platform_common/px4_work_queue/ScheduledWorkItem.hpp>

#include <drivers/drv_hrt.h>
#include <lib/mathlib/mathlib.h>
#include <lib/perf/perf_counter.h>

#include <uORB/Publication.hpp>
#include <uORB/Subscription.hpp>
#include <uORB/SubscriptionCallback.hpp>
#include <uORB/SubscriptionInterval.hpp>
#include <uORB/topics/actuator_armed.h>
#include <uORB/topics/actuator_motors.h>
#include <uORB/topics/arming_check_reply.h>
#include <uORB/topics/arming_check_request.h>
#include <uORB/topics/bdq_command.h>
#include <uORB/topics/bdq_status.h>
#include <uORB/topics/esc_status.h>
#include <uORB/topics/parameter_update.h>
#include <uORB/topics/register_ext_component_reply.h>
#include <uORB/topics/register_ext_component_request.h>
#include <uORB/topics/trajectory_setpoint.h>
#include <uORB/topics/unregister_ext_component.h>
#include <uORB/topics/vehicle_angular_velocity.h>
#include <uORB/topics/vehicle_attitude.h>
#include <uORB/topics/vehicle_local_position.h>
#include <uORB/topics/vehicle_control_mode.h>
#include <uORB/topics/vehicle_land_detected.h>
#include <uORB/topics/vehicle_thrust_setpoint.h>
#include <uORB/topics/vehicle_torque_setpoint.h>

extern "C" {
#include "bdq_controller.h"
}

using namespace time_literals;

class BdqControl : public ModuleBase<BdqControl>, public ModuleParams, public px4::ScheduledWorkItem
{
public:
	BdqControl();
	~BdqControl() override;

	/** @see ModuleBase */
	static int task_spawn(int argc, char *argv[]);

	/** @see ModuleBase */
	static int custom_command(int argc, char *argv[]);

	/** @see ModuleBase */
	static int print_usage(const char *reason = nullptr);

	/** @see ModuleBase::print_status() */
	int print_status() override;

	bool init();

	/** Maximum motor speed of the generated config [rad/s]: actuator_motors 1.0. */
	static constexpr float MOTOR_SPEED_MAX_RAD_S = static_cast<float>(BDQ_MAX_SPEED_RAD_S);

	/** Without a new gyro sample for this long, the watchdog runs a (failsafe) tick. */
	static constexpr uint32_t WATCHDOG_TIMEOUT_US = static_cast<uint32_t>(BDQ_GYRO_TIMEOUT_S * BDQ_R(1e6) + BDQ_R(0.5));
	/** Period of watchdog ticks once the gyro is lost. */
	/// a bdq_command older than this is ignored (FLAG_COMMAND_STALE)
	static constexpr uint32_t COMMAND_TIMEOUT_US = 1000000;
	/// a velocity-only setpoint axis: how far its moving position setpoint may lead the vehicle
	static constexpr bdq_real VEL_SP_LEAD_M = BDQ_R(1.0);
	static constexpr uint32_t WATCHDOG_PERIOD_US = static_cast<uint32_t>(BDQ_TICK_DT_S * BDQ_R(1e6) + BDQ_R(0.5));

	/// name of the external arming check (register_ext_component_request.name, 25 chars)
	static constexpr const char *ARMING_CHECK_NAME = "bdq_control";
	/// registration retry while commander has not answered (or refused)
	static constexpr uint32_t REGISTER_RETRY_US = 1000000;
	/// commander (v1.16 ExternalChecks) asks every 300 ms and drops a check without a mode after
	/// 3 unanswered requests: without a request for this long, or with 4 or more missed, register again
	static constexpr uint32_t REQUEST_LOST_US = 1500000;
	static constexpr unsigned REQUESTS_MISSED_LOST = 4;
	/// commander's reply timeout (ExternalChecks REQUEST_TIMEOUT)
	static constexpr uint32_t REQUEST_TIMEOUT_US = 50000;

private:
	void Run() override;

	void parameters_updated();
	void reset_controller();
	void fill_input(hrt_abstime now, bool new_gyro, bdq_input &in, uint16_t &flags);
	void fill_setpoint(hrt_abstime now, const bdq_input &in, bdq_setpoint &sp, uint16_t &flags);
	bool fill_motor_speeds(hrt_abstime now, bdq_input &in);
	bool stopped_by_commander() const;
	bool px4_in_charge() const;
	bool ready(hrt_abstime now) const;
	uint16_t arm_denied(hrt_abstime now) const;
	void selftest_step(hrt_abstime now, bool new_gyro, bdq_input &in);
	void arming_check_update(hrt_abstime now, bool armed_raw);
	void arming_check_unregister();
	void publish(hrt_abstime now, bool armed, int8_t step_status, const bdq_output &out, uint32_t bad_input,
		     uint16_t flags, float dt, const bdq_input &in, uint32_t cost_us, bool motors_out);

	// inputs
	uORB::SubscriptionCallbackWorkItem _vehicle_angular_velocity_sub{this, ORB_ID(vehicle_angular_velocity)};
	uORB::Subscription _vehicle_attitude_sub{ORB_ID(vehicle_attitude)};
	uORB::Subscription _vehicle_local_position_sub{ORB_ID(vehicle_local_position)};
	uORB::Subscription _trajectory_setpoint_sub{ORB_ID(trajectory_setpoint)};
	uORB::Subscription _esc_status_sub{ORB_ID(esc_status)};
	uORB::Subscription _actuator_armed_sub{ORB_ID(actuator_armed)};
	uORB::Subscription _bdq_command_sub{ORB_ID(bdq_command)};
	uORB::Subscription _vehicle_land_detected_sub{ORB_ID(vehicle_land_detected)};
	uORB::Subscription _vehicle_control_mode_sub{ORB_ID(vehicle_control_mode)};
	uORB::SubscriptionInterval _parameter_update_sub{ORB_ID(parameter_update), 1_s};
	uORB::Subscription _arming_check_request_sub{ORB_ID(arming_check_request)};
	uORB::Subscription _register_ext_component_reply_sub{ORB_ID(register_ext_component_reply)};

	// outputs
	uORB::Publication<actuator_motors_s> _actuator_motors_pub{ORB_ID(actuator_motors)};
	uORB::Publication<bdq_status_s> _bdq_status_pub{ORB_ID(bdq_status)};
	// the external arming check (commander: HealthAndArmingChecks/checks/externalChecks.cpp)
	uORB::Publication<register_ext_component_request_s> _register_ext_component_request_pub{ORB_ID(register_ext_component_request)};
	uORB::Publication<unregister_ext_component_s> _unregister_ext_component_pub{ORB_ID(unregister_ext_component)};
	uORB::Publication<arming_check_reply_s> _arming_check_reply_pub{ORB_ID(arming_check_reply)};
	// what mc_rate_control would publish (normalised), for the land detector, the hover thrust
	// estimator and the log: only while bdq_control drives the motors
	uORB::Publication<vehicle_thrust_setpoint_s> _vehicle_thrust_setpoint_pub{ORB_ID(vehicle_thrust_setpoint)};
	uORB::Publication<vehicle_torque_setpoint_s> _vehicle_torque_setpoint_pub{ORB_ID(vehicle_torque_setpoint)};

	// last copies of the inputs
	vehicle_angular_velocity_s _gyro{};
	vehicle_attitude_s _attitude{};
	vehicle_local_position_s _local_position{};
	trajectory_setpoint_s _trajectory_setpoint{};
	esc_status_s _esc_status{};
	actuator_armed_s _actuator_armed{};
	bdq_command_s _bdq_command{};
	vehicle_land_detected_s _land_detected{};
	vehicle_control_mode_s _control_mode{};
	bool _have_land_detected{false};
	bool _have_control_mode{false};
	bool _refused{false};              ///< armed while not ready: motors kept stopped until disarmed
	bool _have_gyro{false};
	bool _have_attitude{false};
	uint8_t _att_reset_counter{0};        ///< vehicle_attitude.quat_reset_counter seen last tick
	bool _att_reset_counter_valid{false};
	bool _have_local_position{false};
	bool _have_setpoint{false};
	bool _have_command{false};

	// the controller: caller-owned state of generated/ (about 61 KB with float, 122 KB with double)
	bdq_controller _ctrl{};
	bdq_params _params{};              ///< the BDQ_* parameters, applied on every reset
	bdq_output _out{};
	bool _armed{false};
	hrt_abstime _last_gyro_sample{0};  ///< timestamp_sample of the gyro of the last tick
	hrt_abstime _last_run{0};          ///< hrt time of the last tick
	bool _hold_valid{false};           ///< hold setpoint (no trajectory_setpoint yet) latched
	bdq_real _hold_pos[3] {};
	bdq_real _hold_yaw{0};
	bdq_real _last_yaw_sp{0};
	bool _vel_sp_active[3] {};         ///< trajectory_setpoint.position[i] NaN: that axis follows the velocity
	bdq_real _vel_sp_pos[3] {};        ///< the moving position setpoint of such an axis (FLU/ENU)
	bool _last_yaw_sp_valid{false};
	int8_t _last_step_status{bdq_status_s::STEP_NOT_RUN};
	uint32_t _last_bad_input{0};
	uint16_t _last_flags{0};

	// external arming check
	int8_t _arming_check_id{-1};       ///< commander's registration id, -1: not registered
	uint64_t _registration_request_id{0};
	hrt_abstime _registration_sent{0};
	bool _registration_pending{false};
	hrt_abstime _last_request_time{0}; ///< when the last arming_check_request arrived
	uint8_t _last_request_id{0};
	bool _have_request_id{false};
	uint16_t _arm_denied_logged{0};
	bool _params_rejected{false};      ///< a BDQ_* parameter was out of range or non-finite
	// the self-test step while disarmed: the controller on the live inputs, output discarded
	hrt_abstime _last_step_time{0};    ///< last bdq_controller_step on a fresh gyro sample
	int8_t _selftest_status{bdq_status_s::STEP_NOT_RUN};
	uint32_t _selftest_fault{0};
	uint32_t _selftest_bad_input{0};
	uint16_t _arm_denied_now{0};       ///< arm_denied() of this tick (bdq_status.arm_denied)

	perf_counter_t _cycle_perf;
	perf_counter_t _interval_perf;
	perf_counter_t _step_perf;

	DEFINE_PARAMETERS(
		(ParamBool<px4::params::BDQ_ESO_EN>) _param_bdq_eso_en,
		(ParamFloat<px4::params::BDQ_ESO_BW>) _param_bdq_eso_bw,
		(ParamFloat<px4::params::BDQ_FESO_BW>) _param_bdq_feso_bw,
		(ParamBool<px4::params::BDQ_FLIP_EN>) _param_bdq_flip_en,
		(ParamFloat<px4::params::BDQ_FLIP_ACC>) _param_bdq_flip_acc,
		(ParamFloat<px4::params::BDQ_FLIP_WFRAC>) _param_bdq_flip_wfrac,
		(ParamFloat<px4::params::BDQ_FLIP_LOCK>) _param_bdq_flip_lock,
		(ParamBool<px4::params::BDQ_REVERSIBLE>) _param_bdq_reversible,
		(ParamFloat<px4::params::BDQ_YAW_KP>) _param_bdq_yaw_kp,
		(ParamFloat<px4::params::BDQ_YAW_KD>) _param_bdq_yaw_kd,
		(ParamInt<px4::params::BDQ_ESC_FB>) _param_bdq_esc_fb,
		(ParamFloat<px4::params::BDQ_ESC_TMO>) _param_bdq_esc_tmo,
		(ParamInt<px4::params::BDQ_TAKEOVER>) _param_bdq_takeover
	)
};
