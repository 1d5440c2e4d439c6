"""What the baselines share: the vehicle they know (VehicleModel, from the controller config),
input checks, failsafe, the generated allocator and the StepOutput (BaselineController).

Both baselines have the step(...) signature of `sim.controller.Controller` and return its
`StepOutput` (eso_accel_rad_s2 = 0, mode = 0, flip = 0, no QPs), so the scenario runner swaps
them in (sim/controllers/registry.py). They compute u_flat = [tau_x, tau_y, tau_z, T] in Python and hand it
to the generated allocator `bdq_alloc` (eqs. 3-7, tilt > thrust > yaw), exactly like the
proposed controller: same plant, same allocator, same saturation priority. PX4's own mixer
(control_allocator + its desaturation) is deliberately NOT reproduced.

Frames as everywhere in sim/: world ENU z-up, body FLU, q w-first Hamilton body->world.

Bad input is handled like the generated step (bdq_controller.c): same bad_input bits and status
codes; no usable gyro/attitude: hold the last command for failsafe.hold_s, then level, zero
torque, failsafe.thrust_fraction_of_weight of m g; bad position: the last position-loop output;
bad set point: the last good one; bad dt: clamped. No NaN ever reaches the motors.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.controller import BAD_INPUT_BITS, Components, StepOutput
from sim.frames import norm, quat_to_rotmat

QUAT_NORM_TOL = 0.05  # as BDQ_QUAT_NORM_TOL in the generated step
E3 = np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------------------ the vehicle
@dataclass(frozen=True)
class VehicleModel:
    """What a baseline knows of the vehicle (from the controller config, like codegen)."""

    mass_kg: float
    inertia: np.ndarray
    max_rotor_thrust_N: float  # h_max = c_t+ w_max^2
    arm_m: float  # largest horizontal motor distance
    yaw_moment_per_thrust_m: float
    reversible: bool
    dt_s: float
    dt_min_s: float
    dt_max_s: float
    gyro_timeout_s: float
    pose_timeout_s: float
    position_every_n_ticks: int
    failsafe_hold_s: float
    failsafe_thrust_fraction: float

    @staticmethod
    def from_config(cfg, reversible: bool | None = None) -> VehicleModel:
        d = np.array(cfg.vehicle.motor_positions_m)
        return VehicleModel(
            mass_kg=cfg.vehicle.mass_kg,
            inertia=cfg.vehicle.inertia,
            max_rotor_thrust_N=cfg.max_thrust_pos_N(),
            arm_m=float(np.max(np.hypot(d[:, 0], d[:, 1]))),
            yaw_moment_per_thrust_m=cfg.rotor.yaw_moment_per_thrust_m,
            reversible=cfg.rotor.reversible if reversible is None else bool(reversible),
            dt_s=cfg.control.dt_s,
            dt_min_s=cfg.control.dt_min_s,
            dt_max_s=cfg.control.dt_max_s,
            gyro_timeout_s=cfg.control.gyro_timeout_s,
            pose_timeout_s=cfg.control.pose_timeout_s,
            position_every_n_ticks=cfg.control.position_every_n_ticks,
            failsafe_hold_s=cfg.failsafe.hold_s,
            failsafe_thrust_fraction=cfg.failsafe.thrust_fraction_of_weight,
        )

    @property
    def weight_N(self) -> float:
        return self.mass_kg * GRAVITY_M_S2


def _finite(x, n: int) -> bool:
    if type(x) is tuple or type(x) is list or (type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64):
        v = x.tolist() if type(x) is np.ndarray else x
        try:  # a flat vector of numbers (every input, every tick): no numpy
            return len(v) == n and all(map(math.isfinite, v))
        except TypeError:
            pass  # e.g. nested or strings: as numpy reads them
    try:
        a = np.asarray(x, dtype=float).ravel()
    except (TypeError, ValueError):
        return False
    return a.size == n and bool(np.all(np.isfinite(a)))


def _age_ok(age, timeout: float) -> bool:
    return age is not None and math.isfinite(age) and 0.0 <= age <= timeout


class BaselineController:
    """Input checks, failsafe, allocation and the StepOutput, shared by the baselines.

    step(...) takes the arguments of sim.controller.Controller.step; mode_request and flip_axis
    are accepted and ignored (no flips), motor_speed_rad_s is checked but not used."""

    def __init__(self, vehicle: VehicleModel, precision: str = "double", config=None):
        self.vehicle = vehicle
        self.reversible = vehicle.reversible
        self.alloc = Components(precision, config)  # the allocator generated from `config`
        self._tick = 0
        self._unusable_s = 0.0
        self._sp = (np.zeros(3), np.zeros(3), 0.0)
        self._have_sp = False
        self.motor_cmd_rad_s = np.zeros(4)
        self.u_applied = np.zeros(4)
        self.u_request = np.zeros(4)
        self.alloc_alpha = 1.0
        self.alloc_beta = 1.0

    # --- to implement
    def _control(self, dt, q, R, omega, pos, vel, pos_ok, pos_sp, vel_sp, yaw_sp, position_tick):
        """-> (u_flat_request, b3_d, u_tran_N, pos_solved)"""
        raise NotImplementedError

    def _after_alloc(self, u_req: np.ndarray, u_app: np.ndarray) -> None:
        """Saturation feedback hook."""

    # --- the step
    def _command(self, u_req) -> None:
        u_req = np.asarray(u_req, float)
        st, w, ua, al, be = self.alloc.alloc(u_req, self.reversible)
        if not (all(map(math.isfinite, w.tolist())) and all(map(math.isfinite, ua.tolist()))):
            w, ua = self.motor_cmd_rad_s.copy(), self.u_applied.copy()  # never send NaN
        self.motor_cmd_rad_s, self.u_applied, self.u_request = w, ua, u_req.copy()
        self.alloc_alpha, self.alloc_beta = al, be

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
    ) -> StepOutput:
        veh = self.vehicle
        bad = 0
        try:
            dt = float(dt_s)
        except (TypeError, ValueError):
            dt = math.nan
        if not (math.isfinite(dt) and veh.dt_min_s <= dt <= veh.dt_max_s):
            bad |= BAD_INPUT_BITS["dt"]
            dt = min(max(dt, veh.dt_min_s), veh.dt_max_s) if math.isfinite(dt) else veh.dt_s
        if _finite(pos_sp_m, 3) and _finite(vel_sp_m_s, 3) and _finite([yaw_sp_rad], 1):
            self._sp = (np.asarray(pos_sp_m, float).copy(), np.asarray(vel_sp_m_s, float).copy(), float(yaw_sp_rad))
            self._have_sp = True
        else:
            bad |= BAD_INPUT_BITS["setpoint"]
        rate_ok = _finite(omega_rad_s, 3) and _age_ok(gyro_age_s, veh.gyro_timeout_s)
        att_ok = _finite(q_wxyz, 4) and _age_ok(pose_age_s, veh.pose_timeout_s)
        qn = norm(np.asarray(q_wxyz, float)) if att_ok else 0.0
        att_ok = att_ok and abs(qn - 1.0) < QUAT_NORM_TOL
        pos_ok = att_ok and _finite(pos_m, 3) and _finite(vel_m_s, 3)
        if not rate_ok:
            bad |= BAD_INPUT_BITS["gyro"]
        if not att_ok:
            bad |= BAD_INPUT_BITS["attitude"]
        if not pos_ok:
            bad |= BAD_INPUT_BITS["position"]
        if motor_speed_rad_s is not None and not _finite(motor_speed_rad_s, 4):
            bad |= BAD_INPUT_BITS["motor_speed"]

        if not (rate_ok and att_ok):
            self._unusable_s += dt
            if self._unusable_s > veh.failsafe_hold_s:
                self._command([0.0, 0.0, 0.0, veh.failsafe_thrust_fraction * veh.weight_N])
            self._tick += 1
            return self._output(2, bad, np.zeros(3), 0.0, np.zeros(3), False)
        self._unusable_s = 0.0
        status = 1 if bad else 0
        q = np.asarray(q_wxyz, float) / qn
        R = quat_to_rotmat(q, normalize=False)
        omega = np.asarray(omega_rad_s, float)
        pos_sp, vel_sp, yaw_sp = self._sp if self._have_sp else (np.asarray(pos_m, float), np.zeros(3), 0.0)
        position_tick = self._tick % max(1, self.position_every_n_ticks) == 0
        u_req, b3_d, u_tran, solved = self._control(
            dt,
            q,
            R,
            omega,
            np.asarray(pos_m, float) if pos_ok else None,
            np.asarray(vel_m_s, float) if pos_ok else None,
            pos_ok,
            pos_sp,
            vel_sp,
            yaw_sp,
            position_tick,
        )
        u_req = np.where(np.isfinite(u_req), u_req, 0.0)
        self._command(u_req)
        self._after_alloc(self.u_request, self.u_applied)
        self._tick += 1
        s = self.R_d.T @ R[:, 2]
        tilt = math.atan2(math.hypot(s[0], s[1]), s[2])
        return self._output(status, bad, s, tilt, u_tran, solved)

    def _output(self, status, bad, s, tilt, u_tran, solved) -> StepOutput:
        return make_step_output(
            status=int(status),
            motor_cmd_rad_s=self.motor_cmd_rad_s.copy(),
            u_request=self.u_request.copy(),
            u_applied=self.u_applied.copy(),
            eso_accel_rad_s2=np.zeros(3),
            s=np.asarray(s, float),
            tilt_error_rad=float(tilt),
            u_tran_N=np.asarray(u_tran, float),
            mode=0,
            flip=0,
            att_qp_status=0,
            att_qp_iterations=0,
            pos_qp_status=0,
            pos_qp_iterations=0,
            pos_solved=bool(solved),
            bad_input=int(bad),
        )


# sizes of StepOutput's array fields a baseline has no value for (filled with zeros)
_ZERO_FIELD_SIZES = {"f_xi_N": 3, "torque_box_N_m": 4}


def _defaults() -> dict:
    """Each StepOutput field's "none" value by its annotation: ("zeros", size), False, 0.0 or 0."""
    out = {}
    for f in dataclasses.fields(StepOutput):
        t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        if "ndarray" in t:
            out[f.name] = ("zeros", _ZERO_FIELD_SIZES.get(f.name, 3))
        elif "bool" in t:
            out[f.name] = False
        elif "float" in t:
            out[f.name] = 0.0
        else:
            out[f.name] = 0
    return out


_DEFAULTS: dict | None = None  # made once (dataclasses.fields is slow; this runs every tick)


def make_step_output(**values) -> StepOutput:
    """A sim.controller.StepOutput from the fields given; any other field of StepOutput (the
    generated controller's internals a baseline does not have) is 0 / False / zeros."""
    global _DEFAULTS
    if _DEFAULTS is None:
        _DEFAULTS = _defaults()
    kw = {}
    for name, d in _DEFAULTS.items():
        if name in values:
            kw[name] = values[name]
        else:
            kw[name] = np.zeros(d[1]) if type(d) is tuple else d
    return StepOutput(**kw)
