# Status of the bdq_control module (bidirectional-thrust quadrotor controller), one per tick.
# Vectors are in PX4 frames: body FRD, world NED (the controller itself works in FLU/ENU).

uint64 timestamp                # time since system start (microseconds)
uint64 timestamp_sample         # timestamp_sample of the vehicle_angular_velocity this tick ran on

uint8 MODE_NORMAL = 0
uint8 MODE_REVERSED = 1         # flying inverted: collective thrust negative, R_d <- R_d diag(1,-1,-1)
uint8 mode

uint8 FLIP_NONE = 0
uint8 FLIP_COMMAND = 1          # a bdq_command mode request changed the mode
uint8 FLIP_DISTURBANCE = 2      # compliant flip: ESO estimate and motor speed thresholds both crossed
uint8 flip_cause                # flip started on this tick
uint16 flip_count               # flips since the controller was last reset (arming)

int8 STEP_OK = 0
int8 STEP_DEGRADED = 1          # some input was bad and was replaced (see bad_input)
int8 STEP_FAILSAFE = 2          # rate or attitude unusable: last command held, then descend thrust
int8 STEP_NOT_RUN = 3           # disarmed: the controller did not run, motors NaN (stopped)
int8 step_status

bool armed                      # actuator_armed.armed and not lockdown

# bad_input: the controller's BDQ_BAD_* bits (bdq_controller.h) plus BAD_DT when the raw
# gyro dt was outside the controller's range before the module's PX4-style clamp
uint32 BAD_DT = 1
uint32 BAD_GYRO = 2
uint32 BAD_ATTITUDE = 4
uint32 BAD_POSITION = 8
uint32 BAD_SETPOINT = 16
uint32 BAD_MOTOR_SPEED = 32
uint32 BAD_ATTITUDE_JUMP = 64   # an attitude the gyro cannot explain: the propagated one flown
uint32 BAD_MODE_REQUEST = 128   # reversed mode requested on a vehicle that cannot fly it: refused
uint32 bad_input

# module-level flags
uint16 FLAG_NO_GYRO = 1           # no vehicle_angular_velocity ever received
uint16 FLAG_NO_ATTITUDE = 2       # no vehicle_attitude received yet
uint16 FLAG_NO_LOCAL_POSITION = 4 # no vehicle_local_position received yet
uint16 FLAG_LPOS_REJECTED = 8     # local position stale or flagged invalid: passed as NaN
uint16 FLAG_NO_SETPOINT = 16      # no trajectory_setpoint yet: holding the position at arming
uint16 FLAG_ESC_FEEDBACK = 32     # measured motor speeds (esc_status) used this tick
uint16 FLAG_WATCHDOG = 64         # tick run by the watchdog (no new gyro sample)
uint16 FLAG_OUTPUT_REPLACED = 128 # a non-finite motor command was replaced by 0 (never expected)
uint16 FLAG_NOT_IN_CHARGE = 256   # armed, but vehicle_control_mode gives the actuators to PX4's own controllers
uint16 FLAG_NOT_READY = 512       # armed with stale gyro/attitude or a failing controller: refused to fly
uint16 FLAG_LAND_DETECTOR = 1024  # vehicle_land_detected received: its verdict is the controller's landed input
uint16 FLAG_COMMAND_STALE = 2048   # the last bdq_command is older than 1 s (or from the future): ignored
uint16 FLAG_COMMAND_REJECTED = 4096 # the last bdq_command had a bad field (request, NaN axis): ignored
uint16 FLAG_VELOCITY_SETPOINT = 8192 # trajectory_setpoint.position has a NaN axis: it follows the velocity setpoint
uint16 flags

uint8 GROUND_FLYING = 0
uint8 GROUND_LANDED = 1         # on the ground: idle spin, observers reset
uint8 GROUND_TAKEOFF = 2        # collective ramping up from idle
uint8 ground                    # the controller's ground state (bdq_output.ground)
bool ready                      # the controller may fly now: fresh gyro and attitude, no failsafe

# arm_denied: why the module's external arming check (arming_check_reply.can_arm_and_run) says
# no while disarmed; 0 = it may arm. Judged on the live inputs and on the controller's self-test
# step, which runs on every tick while disarmed (landed, output discarded, reset at arming).
uint16 ARM_DENIED_GYRO = 1         # no vehicle_angular_velocity, or older than BDQ_GYRO_TIMEOUT_S
uint16 ARM_DENIED_ATTITUDE = 2     # no vehicle_attitude, older than BDQ_POSE_TIMEOUT_S, or non-finite
uint16 ARM_DENIED_POSITION = 4     # vehicle_local_position missing, stale or flagged invalid
uint16 ARM_DENIED_STEP_LATE = 8    # no controller step on a fresh gyro sample for BDQ_GYRO_TIMEOUT_S
uint16 ARM_DENIED_CONTROLLER = 16  # the last self-test step was not STEP_OK (degraded, failsafe, a state fault)
uint16 ARM_DENIED_QP = 32          # the last self-test step had a QP fault (BAD_INPUT/NOT_CONVEX/MAX_ITER)
uint16 ARM_DENIED_PARAMS = 64      # a BDQ_* parameter was rejected (out of range, non-finite): clamped
uint16 arm_denied
int8 arming_check_id            # commander's registration id of the check (-1: not registered)

# fault: the controller's BDQ_FAULT_* bits (bdq_controller.h): a state it found broken and
# re-initialised, a QP without a usable answer (fallback flown), a parameter it clamped
uint32 fault

float32 dt                      # [s] dt passed to the controller (PX4 clamp [0.000125, 0.02])
float32 gyro_age                # [s] now - vehicle_angular_velocity.timestamp_sample
float32 pose_age                # [s] now - vehicle_attitude.timestamp

float32[3] eso_accel            # [rad/s^2] ESO disturbance estimate I^-1 tau_hat, body FRD
float32 tilt_error              # [rad] angle between body z and the desired axis
float32[3] reduced_attitude     # desired axis seen from the body (s), body FRD

float32[3] torque_request       # [N m] torque asked of the allocator, body FRD
float32 thrust_request          # [N] collective thrust asked, positive = along body up (-z FRD)
float32[3] torque_applied       # [N m] torque the commanded motor speeds give, body FRD
float32 thrust_applied          # [N] collective the commanded speeds give, positive = body up
float32[3] force_sp             # [N] position MPC force, world NED
float32[3] force_disturbance    # [N] external force estimate f_xi used by the position MPC, world NED
float32[4] torque_box           # [N m] attitude MPC torque box, body FRD: lo_x, hi_x, lo_y, hi_y
float32[4] motor_speed_cmd      # [rad/s] signed motor speeds commanded (PX4 motor order 1..4)

int8 att_qp_status              # bdq_qp_status of the attitude QP (0 optimal, 1 max iterations, ...)
uint8 att_qp_iterations
int8 pos_qp_status
uint8 pos_qp_iterations
bool pos_solved                 # the position MPC ran on this tick

uint32 tick_cost_us             # [us] hrt time spent in bdq_controller_step on this tick
