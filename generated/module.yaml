# PX4 parameters of bdq_control, rendered by codegen from paper.toml: defaults from the config,
# ranges from codegen/px4_params.py (do not edit: codegen/templates/module.yaml.j2).
module_name: bdq_control
parameters:
    - group: BDQ Control
      definitions:
        BDQ_ESO_EN:
            description:
                short: Enable the ESO disturbance compensation
                long: |
                    1: the attitude MPC compensates the extended state observer's disturbance
                    torque estimate and the flip logic sees it. 0: ablation "no ESO" (the
                    estimate is still computed and logged in bdq_status, but not used).
                    Maps to bdq_params.eso_enabled.
            type: boolean
            default: 1
        BDQ_ESO_BW:
            description:
                short: ESO bandwidth
                long: |
                    Observer bandwidth l of eq. (8) of the paper. About 25 rad/s makes a 1 kg
                    sphere dropped from 1 m read about 50 rad/s^2. Maps to
                    bdq_params.eso_bandwidth_rad_s. At most 100: the forward-Euler observer
                    needs l dt <= 0.25 (the controller also clamps l to 0.25 / dt per tick).
                    Out of range or NaN is clamped (NaN: the default).
            type: float
            unit: rad/s
            min: 1.0
            max: 100.0
            decimal: 1
            increment: 1.0
            default: 30.0
        BDQ_FESO_BW:
            description:
                short: Force ESO bandwidth
                long: |
                    Bandwidth of the translational extended state observer whose external
                    force estimate f_xi feeds the position MPC. 0: off, f_xi = 0 (the paper).
                    Maps to bdq_params.force_eso_bandwidth_rad_s. At most 12: l dt <= 0.25 at
                    the 50 Hz position tick (50 crashed the vehicle).
            type: float
            unit: rad/s
            min: 0.0
            max: 12.0
            decimal: 1
            increment: 0.5
            default: 4.0
        BDQ_FLIP_EN:
            description:
                short: Enable disturbance-triggered (compliant) flips
                long: |
                    1: flip into the other mode when the disturbance estimate exceeds
                    BDQ_FLIP_ACC while a motor runs above BDQ_FLIP_WFRAC of its maximum
                    speed. 0: ablation "no flip" (commanded flips through bdq_command still
                    work). Maps to bdq_params.switching.enabled.
            type: boolean
            default: 1
        BDQ_FLIP_ACC:
            description:
                short: Disturbance flip threshold
                long: |
                    Horizontal ESO disturbance |I^-1 tau_hat_xy| above which a flip is
                    considered (paper: 60 rad/s^2). Maps to
                    bdq_params.switching.eso_threshold_rad_s2.
            type: float
            unit: rad/s^2
            min: 1.0
            max: 1000.0
            decimal: 1
            increment: 1.0
            default: 59.98423032080422
        BDQ_FLIP_WFRAC:
            description:
                short: Disturbance flip motor speed fraction
                long: |
                    A flip also needs max_i |w_i| above this fraction of the maximum motor
                    speed on the same tick (paper: 0.9). Maps to
                    bdq_params.switching.motor_speed_fraction.
            type: float
            min: 0.1
            max: 1.0
            decimal: 2
            increment: 0.01
            default: 0.9
        BDQ_FLIP_LOCK:
            description:
                short: Flip lockout time
                long: |
                    Minimum time between two disturbance flips (prevents chattering), at least
                    the flip reference's time to 98 % of its turn (a flip inside a flip undoes it).
                    Maps to bdq_params.switching.lockout_s.
            type: float
            unit: s
            min: 0.538
            max: 10.0
            decimal: 2
            increment: 0.1
            default: 1.0
        BDQ_REVERSIBLE:
            description:
                short: Use reversed (negative) motor thrust
                long: |
                    1: the allocator may command negative motor speeds (3D-mode ESCs).
                    0: ablation "one-way thrust" (w >= 0). The ESCs stay configured as
                    reversible either way (actuator_motors.reversible_flags = 0xF).
                    Maps to bdq_params.reversible.
            type: boolean
            default: 1
        BDQ_YAW_KP:
            description:
                short: Yaw law proportional gain
                long: |
                    Geometric yaw law about b3, in 1/s^2. Maps to bdq_params.yaw_kp_1_s2.
            type: float
            min: 0.0
            max: 100.0
            decimal: 2
            increment: 0.5
            default: 16.0
        BDQ_YAW_KD:
            description:
                short: Yaw law derivative gain
                long: |
                    Geometric yaw law about b3, in 1/s. Maps to bdq_params.yaw_kd_1_s.
            type: float
            min: 0.0
            max: 50.0
            decimal: 2
            increment: 0.5
            default: 8.0
        BDQ_ESC_FB:
            description:
                short: Use measured motor speeds from esc_status
                long: |
                    0: never (the ESO is fed with the commanded torque through the motor lag
                    model). 1: use esc_status esc_rpm as a signed speed (negative = reversed,
                    as EscReport defines it). 2: use |esc_rpm| with the sign of the last
                    command (for ESCs that report unsigned eRPM, e.g. bidirectional DShot).
                    Used only when all four motors report, online, within BDQ_ESC_TMO.
                    A wrong sign makes the ESO see a large disturbance: check on the bench.
            type: enum
            values:
                0: "Off"
                1: Signed esc_rpm
                2: Unsigned esc_rpm, sign of the command
            default: 1
        BDQ_ESC_TMO:
            description:
                short: Maximum age of esc_status
                long: |
                    esc_status older than this is ignored (the lag model is used instead).
            type: float
            unit: s
            min: 0.001
            max: 1.0
            decimal: 3
            increment: 0.001
            default: 0.02
        BDQ_TAKEOVER:
            description:
                short: When bdq_control drives the motors
                long: |
                    0: only while vehicle_control_mode hands the actuators over
                    (flag_control_rates_enabled and flag_control_allocation_enabled both
                    false: an external or offboard mode with direct actuator setpoints);
                    PX4's own controllers fly every other mode, failsafes included, and
                    need not be stopped. 1: always while armed (mc_rate_control,
                    mc_att_control and control_allocator must not run).
            type: enum
            values:
                0: When PX4 hands the actuators over
                1: Always (stock controllers stopped)
            default: 1
