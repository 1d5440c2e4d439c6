"""The PX4 module bdq_control in the loop, on the host: a drop-in for sim.controller.Controller.

    from firmware_shim.host.sitl import Px4ModuleInLoop
    ctl = Px4ModuleInLoop()                    # float build, armed, default BDQ_* parameters
    out = ctl.step(dt_s=0.002, q_wxyz=..., omega_rad_s=..., pos_m=..., vel_m_s=...,
                   pos_sp_m=..., yaw_sp_rad=0.0, mode_request=-1)
    out.motor_cmd_rad_s                        # signed rad/s, PX4 motor order (= the controller's)

Each step converts the ENU/FLU inputs to NED/FRD uORB messages (through sim/frames.py, the
Python side's one conversion module), publishes them with timestamps on the simulated hrt
clock (the clock advances by dt_s; ages become timestamp offsets), publishes
vehicle_angular_velocity last (its callback schedules the module's work item, as on PX4),
runs the work queue once and reads actuator_motors (x w_max) and bdq_status back, converted
to ENU/FLU, as a sim.controller.StepOutput.

Every instance loads a private copy of the shared library, so several instances (and the
module's ModuleBase singleton, its uORB topics and parameters) are independent, like separate
PX4 processes.

Differences from Controller.step that follow from PX4 (documented in firmware_shim/README.md):
  * messages are float32: inputs are rounded to float32, the motor command is
    float32(w / w_max) * w_max;
  * ages and dt are whole microseconds (hrt time); dt_s must be finite and >= 0; a non-finite
    age becomes timestamp 0 (data from boot: older than any timeout; for the gyro, the dt of
    that tick is then clamped and flagged BAD_DT too);
  * disarmed (set_armed(False)): motors NaN (PX4's "stopped"), status STEP_NOT_RUN (3);
  * motor_speed_rad_s is sent as esc_status esc_rpm (int32 RPM: 0.105 rad/s steps).

Arming: set_armed() publishes what commander publishes once it has armed (actuator_armed), for
fault injection; arm() goes through the fake commander (firmware_shim/host/commander.py, PX4
v1.16's external arming checks), which refuses while the module's arming check says no. The
commander runs at the start of every step() (commander=False: not at all).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import shutil
import tempfile
from pathlib import Path

import cffi
import numpy as np

from firmware_shim.host.build import build_host_module
from firmware_shim.host.commander import FakeCommander
from sim import frames
from sim.controller import StepOutput

STEP_NOT_RUN = 3
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
T0_US = 1_000_000  # the simulated clock starts at 1 s (ages up to 1 s stay representable)


def _yaw_enu_to_ned(yaw: float) -> float:
    """ENU yaw (from east, CCW) -> NED heading (from north, CW), wrapped to [-pi, pi]."""
    return math.remainder(math.pi / 2.0 - yaw, 2.0 * math.pi)


class Px4ModuleInLoop:
    """bdq_control (BdqControl.cpp, unchanged) on the PX4 stand-ins, driven through uORB."""

    def __init__(
        self,
        precision: str = "float",
        *,
        eso: bool = True,
        flip: bool = True,
        reversible: bool | None = None,
        armed: bool = True,
        params: dict | None = None,
        lib_path: Path | None = None,
        commander: bool = True,
    ):
        self.precision = precision
        lib = Path(lib_path) if lib_path is not None else build_host_module(precision)
        cdef = (lib.parent / "gen" / "cdef.h").read_text()
        self.ffi = cffi.FFI()
        self.ffi.cdef(cdef)
        tmp = tempfile.mkdtemp(prefix="bdq_sitl_")
        try:  # a private copy: its own globals (topics, parameters, module singleton)
            private = Path(tmp) / lib.name
            shutil.copyfile(lib, private)
            self.lib = self.ffi.dlopen(str(private))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        self._closed = False
        for name in (
            "vehicle_angular_velocity",
            "vehicle_attitude",
            "vehicle_local_position",
            "trajectory_setpoint",
            "esc_status",
            "actuator_armed",
            "actuator_motors",
            "bdq_status",
            "bdq_command",
        ):
            c_size = getattr(self.lib, f"bdq_sitl_sizeof_{name}")()
            if c_size != self.ffi.sizeof(f"{name}_s"):
                raise RuntimeError(
                    f"{name}_s layout differs between C++ ({c_size}) and cffi ({self.ffi.sizeof(name + '_s')})"
                )
        if self.lib.bdq_sitl_real_is_float() != (1 if precision == "float" else 0):
            raise RuntimeError(f"{lib} is not a {precision} build")
        self.lib.bdq_sitl_create()
        self.w_max = float(self.lib.bdq_sitl_max_speed_rad_s())
        self.t_us = T0_US
        self.lib.bdq_sitl_set_time_us(self.t_us)
        p = dict(params or {})
        p.setdefault("BDQ_ESO_EN", int(eso))
        if not flip:
            p["BDQ_FLIP_EN"] = 0
        if reversible is not None:
            p.setdefault("BDQ_REVERSIBLE", int(reversible))
        for k, v in p.items():
            self.set_param(k, v)
        if self.lib.bdq_sitl_start() != 0:
            raise RuntimeError("bdq_control start failed")
        self._esc_published = False
        self.commander = FakeCommander(self) if commander else None
        #: vehicle_attitude.quat_reset_counter published with each pose (step(attitude_reset=True) adds 1)
        self.quat_reset_counter = 0
        self.set_armed(armed)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.lib.bdq_sitl_stop()
            self.ffi.dlclose(self.lib)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ parameters
    def set_param(self, name: str, value) -> None:
        """param set NAME VALUE (publishes parameter_update; the module applies it within 1 s
        of simulated time, as PX4's SubscriptionInterval does)."""
        b = name.encode()
        f = self.ffi.new("float *")
        if self.lib.bdq_sitl_param_get_float(b, f) == 0:
            rc = self.lib.bdq_sitl_param_set_float(b, float(value))
        else:
            rc = self.lib.bdq_sitl_param_set_int(b, int(value))
        if rc != 0:
            raise KeyError(f"no parameter {name}")

    def get_param(self, name: str):
        b = name.encode()
        f, i = self.ffi.new("float *"), self.ffi.new("int32_t *")
        if self.lib.bdq_sitl_param_get_float(b, f) == 0:
            return float(f[0])
        if self.lib.bdq_sitl_param_get_int(b, i) == 0:
            return int(i[0])
        raise KeyError(f"no parameter {name}")

    # ------------------------------------------------------------------ uORB and clock
    def set_time_us(self, t_us: int) -> None:
        self.t_us = int(t_us)
        self.lib.bdq_sitl_set_time_us(self.t_us)

    def publish(self, topic: str, **fields) -> None:
        """Publish a message: fields by PX4 name (arrays as sequences); the rest zero.
        timestamp defaults to now."""
        msg = self.ffi.new(f"{topic}_s *")
        fields.setdefault("timestamp", self.t_us)
        for k, v in fields.items():
            if isinstance(v, (list, tuple, np.ndarray)):
                arr = getattr(msg, k)
                for j, x in enumerate(v):
                    arr[j] = x
            else:
                setattr(msg, k, v)
        if getattr(self.lib, f"bdq_sitl_publish_{topic}")(msg) != 0:
            raise RuntimeError(f"publish {topic} failed")

    def read(self, topic: str):
        """(message as a cffi struct, or None if never published; generation counter)."""
        msg = self.ffi.new(f"{topic}_s *")
        gen = self.ffi.new("uint32_t *")
        ok = getattr(self.lib, f"bdq_sitl_read_{topic}")(msg, gen) == 0
        return (msg if ok else None), int(gen[0])

    def run(self) -> int:
        """One pass of the work queue (fires due timers): how many work items ran."""
        return int(self.lib.bdq_sitl_run())

    def command(self, *args: str) -> int:
        """`bdq_control <args>` as in the PX4 shell; returns its exit code (output on stdout)."""
        argv = [self.ffi.new("char[]", a.encode()) for a in ("bdq_control", *args)]
        return int(self.lib.bdq_sitl_command(len(argv), self.ffi.new("char *[]", argv)))

    def set_armed(self, armed: bool, lockdown: bool = False) -> None:
        """actuator_armed as commander publishes it after arming or disarming (no checks)."""
        if self.commander is not None:
            self.commander.armed = bool(armed)
        self.publish("actuator_armed", armed=bool(armed), ready_to_arm=True, lockdown=bool(lockdown))

    def arm(self, armed: bool = True, **control_mode) -> bool:
        """Arm (or disarm) through the fake commander: arming is refused (False, the reason in
        self.arming_refusal) while a registered arming check says can_arm_and_run = false, or when
        there is no commander. Then actuator_armed and vehicle_control_mode (flags as
        publish_control_mode, default rates=False, allocation=False: the module drives)."""
        self.arming_refusal = None
        if armed:
            self.arming_refusal = "no commander" if self.commander is None else self.commander.arming_refusal()
            if self.arming_refusal is not None:
                return False
        self.set_armed(armed)
        self.publish_control_mode(armed=armed, **{"rates": False, "allocation": False, **control_mode})
        return True

    def publish_land_detected(self, landed: bool) -> None:
        """vehicle_land_detected as PX4's land detector publishes it (landed implies the stages)."""
        self.publish(
            "vehicle_land_detected",
            landed=bool(landed),
            maybe_landed=bool(landed),
            ground_contact=bool(landed),
            at_rest=bool(landed),
        )

    def publish_control_mode(
        self, *, armed: bool = True, rates: bool = True, allocation: bool = True, termination: bool = False, **flags
    ) -> None:
        """vehicle_control_mode as commander publishes it (flags: the other flag_control_* fields)."""
        fields = {f"flag_control_{k}_enabled": bool(v) for k, v in flags.items()}
        self.publish(
            "vehicle_control_mode",
            flag_armed=bool(armed),
            flag_control_rates_enabled=bool(rates),
            flag_control_allocation_enabled=bool(allocation),
            flag_control_termination_enabled=bool(termination),
            **fields,
        )

    # ------------------------------------------------------------------ publishing the step inputs
    def _stamp(self, age_s: float) -> int:
        """hrt timestamp of data age_s old; a non-finite age (no data) becomes timestamp 0."""
        return max(0, self.t_us - round(age_s * 1e6)) if math.isfinite(age_s) else 0

    def publish_gyro(self, omega_rad_s, age_s: float = 0.0, timestamp_sample_us: int | None = None) -> None:
        ts = self._stamp(age_s) if timestamp_sample_us is None else timestamp_sample_us
        self.publish(
            "vehicle_angular_velocity",
            timestamp_sample=max(0, ts),
            xyz=frames.flu_to_frd(np.asarray(omega_rad_s, dtype=float)).tolist(),
        )

    def publish_pose(
        self,
        q_wxyz,
        pos_m,
        vel_m_s,
        age_s: float = 0.0,
        *,
        attitude: bool = True,
        local_position: bool = True,
        valid: bool = True,
        quat_reset_counter: int = 0,
    ) -> None:
        ts = self._stamp(age_s)
        if attitude:
            q = frames.quat_flu_enu_to_frd_ned(np.asarray(q_wxyz, dtype=float))
            self.publish(
                "vehicle_attitude",
                timestamp=ts,
                timestamp_sample=ts,
                q=q.tolist(),
                quat_reset_counter=quat_reset_counter,
            )
        if local_position:
            p = frames.enu_to_ned(np.asarray(pos_m, dtype=float))
            v = frames.enu_to_ned(np.asarray(vel_m_s, dtype=float))
            self.publish(
                "vehicle_local_position",
                timestamp=ts,
                timestamp_sample=ts,
                xy_valid=valid,
                z_valid=valid,
                v_xy_valid=valid,
                v_z_valid=valid,
                x=p[0],
                y=p[1],
                z=p[2],
                vx=v[0],
                vy=v[1],
                vz=v[2],
                heading=float("nan"),
            )

    def publish_setpoint(self, pos_sp_m=(0.0, 0.0, 0.0), vel_sp_m_s=(0.0, 0.0, 0.0), yaw_sp_rad: float = 0.0) -> None:
        nan3 = [float("nan")] * 3
        self.publish(
            "trajectory_setpoint",
            position=frames.enu_to_ned(np.asarray(pos_sp_m, dtype=float)).tolist(),
            velocity=frames.enu_to_ned(np.asarray(vel_sp_m_s, dtype=float)).tolist(),
            acceleration=nan3,
            jerk=nan3,
            yaw=_yaw_enu_to_ned(float(yaw_sp_rad)),
            yawspeed=float("nan"),
        )

    def publish_mode_request(self, mode_request: int = -1, flip_axis=(1.0, 0.0)) -> None:
        self.publish(
            "bdq_command", mode_request=int(mode_request), flip_axis=[float(flip_axis[0]), -float(flip_axis[1])]
        )  # body xy FLU -> FRD

    def publish_motor_speeds(self, motor_speed_rad_s) -> None:
        """esc_status: esc_rpm = round(w [rad/s] * 60 / 2 pi), signed; None: the ESCs offline."""
        esc = self.ffi.new("esc_status_s *")
        esc.timestamp = self.t_us
        esc.esc_count = 4
        esc.esc_connectiontype = 5  # DShot
        if motor_speed_rad_s is not None:
            esc.esc_online_flags = 0x0F
            for i in range(4):
                esc.esc[i].timestamp = self.t_us
                esc.esc[i].esc_rpm = int(round(float(motor_speed_rad_s[i]) * RPM_PER_RAD_S))
                esc.esc[i].actuator_function = 101 + i
        self.lib.bdq_sitl_publish_esc_status(esc)
        self._esc_published = True

    # ------------------------------------------------------------------ outputs
    def motors(self) -> np.ndarray:
        """actuator_motors.control[0:4] x w_max [rad/s] (NaN: stopped)."""
        m, _ = self.read("actuator_motors")
        if m is None:
            return np.full(4, np.nan)
        return np.array([float(m.control[i]) for i in range(4)]) * self.w_max

    def status(self):
        return self.read("bdq_status")[0]

    def output(self) -> StepOutput:
        """The last actuator_motors + bdq_status as a sim.controller.StepOutput (ENU/FLU)."""
        s = self.status()
        if s is None:
            raise RuntimeError("bdq_control has not published bdq_status yet")
        v3 = lambda a: np.array([float(a[0]), float(a[1]), float(a[2])])  # noqa: E731
        box = [float(s.torque_box[i]) for i in range(4)]
        values = dict(
            status=int(s.step_status),
            motor_cmd_rad_s=self.motors(),
            u_request=np.append(frames.frd_to_flu(v3(s.torque_request)), float(s.thrust_request)),
            u_applied=np.append(frames.frd_to_flu(v3(s.torque_applied)), float(s.thrust_applied)),
            eso_accel_rad_s2=frames.frd_to_flu(v3(s.eso_accel)),
            s=frames.frd_to_flu(v3(s.reduced_attitude)),
            tilt_error_rad=float(s.tilt_error),
            u_tran_N=frames.ned_to_enu(v3(s.force_sp)),
            f_xi_N=frames.ned_to_enu(v3(s.force_disturbance)),
            torque_box_N_m=np.array([box[0], box[1], -box[3], -box[2]]),
            mode=int(s.mode),
            flip=int(s.flip_cause),
            att_qp_status=int(s.att_qp_status),
            att_qp_iterations=int(s.att_qp_iterations),
            pos_qp_status=int(s.pos_qp_status),
            pos_qp_iterations=int(s.pos_qp_iterations),
            pos_solved=bool(s.pos_solved),
            bad_input=int(s.bad_input),
            ground=int(s.ground),
            fault=int(s.fault),
        )
        # StepOutput may grow fields the module does not publish yet: None for those
        names = [f.name for f in dataclasses.fields(StepOutput)]
        return StepOutput(**{n: values.get(n) for n in names})

    # ------------------------------------------------------------------ the drop-in step
    def step(
        self,
        *,
        dt_s: float,
        q_wxyz,
        omega_rad_s,
        pos_m,
        vel_m_s,
        pos_sp_m=(0, 0, 0),
        vel_sp_m_s=(0, 0, 0),
        yaw_sp_rad: float = 0.0,
        mode_request: int = -1,
        flip_axis=(1.0, 0.0),
        gyro_age_s: float = 0.0,
        pose_age_s: float = 0.0,
        motor_speed_rad_s=None,
        landed: int | None = None,
        attitude_reset: bool = False,
    ) -> StepOutput:
        """sim.controller.Controller.step through PX4: publish, run the work item once, read back.
        landed (sim.controller.LANDED_*): published as vehicle_land_detected (UNKNOWN: nothing is
        published, the module's controller detects the ground itself). attitude_reset: the
        estimator reset the attitude with this sample (vehicle_attitude.quat_reset_counter + 1)."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0 (hrt time cannot go back): {dt_s!r}")
        self.set_time_us(self.t_us + round(dt_s * 1e6))
        if self.commander is not None:
            self.commander.update()
        if attitude_reset:
            self.quat_reset_counter = (self.quat_reset_counter + 1) % 256
        self.publish_pose(q_wxyz, pos_m, vel_m_s, pose_age_s, quat_reset_counter=self.quat_reset_counter)
        self.publish_setpoint(pos_sp_m, vel_sp_m_s, yaw_sp_rad)
        self.publish_mode_request(mode_request, flip_axis)
        if landed is not None and landed != 0:
            self.publish_land_detected(landed == 1)
        if motor_speed_rad_s is not None or self._esc_published:
            self.publish_motor_speeds(motor_speed_rad_s)
        self.publish_gyro(omega_rad_s, gyro_age_s)
        if self.run() < 1:
            raise RuntimeError("bdq_control did not run on the gyro sample")
        return self.output()
