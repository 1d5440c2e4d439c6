"""The built-in plant with its hot loop in C (sim/plant_core.c through cffi, `make build`).

`CPlant` is `sim.plant.Plant` (same equations, same interface, same results to round-off:
tests/test_plant_core.py holds them equal to 1e-9) whose state lives in a C struct: the RK4
substeps, the rotor/ESC bank, the external load and the ground contact run in C, a whole
`step` in one call when the load is held (or absent); with a `Disturbance` the substeps are
still C calls but its `wrench`/`after_substep` run in Python between them, as in Plant.step.
Everything else (impulses, attached point masses, state snapshots, point accelerations) is
Plant's Python code, reading and writing the C state through the attributes below.

`make_plant(params, state0)` gives a CPlant, or the Python Plant if the extension is missing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.frames import quat_to_rotmat
from sim.plant import ExternalWrench, Plant, PlantState
from sim.sim_config import PlantParams


def _lib():
    from sim import _bdq_plant

    return _bdq_plant.ffi, _bdq_plant.lib


def available() -> bool:
    try:
        _lib()
    except ImportError:
        return False
    return True


def _scalar(field: str):
    return property(lambda self: getattr(self._s, field), lambda self, v: setattr(self._s, field, v))


def _item(field: str, i: int):
    def get(self):
        return getattr(self._s, field)[i]

    def put(self, v):
        getattr(self._s, field)[i] = v

    return property(get, put)


class _CRotors:
    """RotorBank's state as the Python plant reads it (speeds, hold timers, thrusts)."""

    def __init__(self, plant: CPlant):
        self._p = plant

    @property
    def speeds(self) -> list[float]:
        return list(self._p._s.speed)

    @speeds.setter
    def speeds(self, w: Sequence[float]) -> None:
        self._p._s.speed = [float(x) for x in w]

    @property
    def hold_left_s(self) -> list[float]:
        return list(self._p._s.hold)

    def thrusts_N(self) -> tuple[float, float, float, float]:
        pp = self._p._pp
        if pp.linear_w_max > 0.0:
            return tuple((pp.c_pos if w >= 0.0 else pp.c_neg) * pp.linear_w_max * w for w in self._p._s.speed)
        return tuple(pp.c_pos * w * w if w >= 0.0 else -pp.c_neg * w * w for w in self._p._s.speed)

    def command(self, w_cmd_rad_s: Sequence[float]) -> list[float]:
        ffi, lib = self._p._ffi, self._p._lib
        out = ffi.new("double[4]")
        lib.bdq_plant_command(self._p._pp, [float(w) for w in w_cmd_rad_s], out)
        return list(out)


class CPlant(Plant):
    """Plant with the state in C and step() in C (see the module docstring)."""

    t_s = _scalar("t_s")
    _px, _py, _pz = (_item("p", i) for i in range(3))
    _vx, _vy, _vz = (_item("v", i) for i in range(3))
    _qw, _qx, _qy, _qz = (_item("q", i) for i in range(4))
    _wx, _wy, _wz = (_item("w", i) for i in range(3))

    def __init__(self, params: PlantParams, state0: PlantState):
        self._ffi, self._lib = _lib()
        ffi = self._ffi
        self._pp = ffi.new("bdq_plant_params *")
        self._s = ffi.new("bdq_plant_state *")
        self._ld = ffi.new("bdq_plant_load *")
        self._cmd = ffi.new("double[4]")
        self._acc = ffi.new("double[3]")
        self._target = ffi.new("double[4]")
        self._snap = ffi.new("double[18]")
        self._snap_np = np.frombuffer(ffi.buffer(self._snap), dtype=np.float64)
        pp = self._pp
        pp.c_pos, pp.c_neg = params.thrust_coeff_pos_N_s2, params.thrust_coeff_neg_N_s2
        pp.tau_s, pp.hold_s = params.time_constant_s, params.esc_zero_hold_s
        pp.w_max = params.max_speed_rad_s
        pp.linear_w_max = params.max_speed_rad_s if params.thrust_model == "linear" else 0.0
        pp.w_min = -params.max_speed_rad_s if params.reversible else 0.0
        pp.deadband = params.esc_deadband_rad_s
        pp.ground_z_m, pp.ground_friction = params.ground_z_m, params.ground_friction
        pp.crash_speed_m_s = params.crash_speed_m_s
        pp.cos_crash_tilt = math.cos(math.radians(params.crash_tilt_deg))
        pp.gravity = GRAVITY_M_S2
        self._s.decay_dt = -1.0
        self._s.decay = 1.0
        self._crash_reason = ""
        super().__init__(params, state0)
        self._substep_h = params.max_substep_s

    # ---------------------------------------------------------------- state in C
    @property
    def rotors(self):
        return _CRotors(self)

    @rotors.setter
    def rotors(self, bank) -> None:  # Plant.__init__ builds a RotorBank: take its (clamped) state
        self._s.speed = list(bank.speeds)
        self._s.hold = list(bank.hold_left_s)

    @property
    def motor_speeds(self) -> np.ndarray:
        return np.array(list(self._s.speed))

    @property
    def state(self) -> PlantState:
        """Plant.state from one C call (O = C - R c as there)."""
        self._lib.bdq_plant_snapshot(self._pp, self._s, self._snap)
        a = self._snap_np.copy()
        st = object.__new__(PlantState)  # the frozen dataclass's fields, without its per-field __init__
        st.__dict__.update(
            t_s=self._s.t_s, p_m=a[1:4], v_m_s=a[4:7], q_wxyz=a[7:11], omega_rad_s=a[11:14], motor_speed_rad_s=a[14:18]
        )
        return st

    @property
    def crashed(self) -> bool:
        return bool(self._s.crashed)

    @crashed.setter
    def crashed(self, v: bool) -> None:
        self._s.crashed = int(v)

    @property
    def resting(self) -> bool:
        return bool(self._s.resting)

    @resting.setter
    def resting(self, v: bool) -> None:
        self._s.resting = int(v)

    @property
    def crash_reason(self) -> str:
        s = self._s
        if self._crash_reason or not s.crashed:
            return self._crash_reason
        if s.crash_kind == 1:
            return f"touchdown at {s.crash_value:.2f} m/s"
        return f"touchdown tilted {math.degrees(math.acos(max(-1.0, s.crash_value))):.1f} deg"

    @crash_reason.setter
    def crash_reason(self, v: str) -> None:
        self._crash_reason = v

    @property
    def _last_load(self) -> tuple:
        return tuple(self._s.last_load)

    @_last_load.setter
    def _last_load(self, v) -> None:
        self._s.last_load = list(v)

    def _set_mass_properties(self) -> None:
        super()._set_mass_properties()
        pp = self._pp
        pp.mass_kg = self._mass
        pp.J = self._inertia_c.ravel().tolist()
        pp.Jinv = self._inertia_c_inv.ravel().tolist()
        pp.arm_x, pp.arm_y, pp.arm_z = self._arm_x, self._arm_y, self._arm_z
        pp.c_body = self._c.tolist()

    def rotation(self) -> np.ndarray:
        return quat_to_rotmat(self._ffi.unpack(self._s.q, 4), normalize=False)

    def point_acceleration(self, point_body_m: Sequence[float]) -> np.ndarray:
        """Plant.point_acceleration in one C call (a captured sphere asks every substep)."""
        x, y, z = point_body_m.tolist() if isinstance(point_body_m, np.ndarray) else point_body_m
        self._lib.bdq_plant_point_accel(self._pp, self._s, (x, y, z), self._acc)
        return np.array(self._ffi.unpack(self._acc, 3))

    # ---------------------------------------------------------------- stepping in C
    def _c_load(self, load: ExternalWrench | None):
        if load is None:
            return self._ffi.NULL
        ld = self._ld
        ld.force_world = load.force_world_N
        ld.torque_body = load.torque_body_N_m
        ld.point_force_world = load.point_force_world_N
        ld.point_body = load.point_body_m
        return ld

    def step(self, w_cmd_rad_s: Sequence[float], dt_s: float, ext=None) -> None:
        s = self._s
        if s.crashed:
            return
        cmd = self._cmd
        cmd[0], cmd[1], cmd[2], cmd[3] = w_cmd_rad_s
        if ext is None or isinstance(ext, ExternalWrench) or getattr(ext, "idle", False):
            if ext is not None and not isinstance(ext, ExternalWrench):
                ext = None  # a disturbance that is done (`idle`): the same substeps, no call back
            self._lib.bdq_plant_step(
                self._pp, s, cmd, dt_s, self._substep_h, self._ffi.NULL if ext is None else self._c_load(ext)
            )
            return
        lib, pp = self._lib, self._pp
        n = max(1, math.ceil(dt_s / self._substep_h - 1e-9))
        h = dt_s / n
        target = self._target
        lib.bdq_plant_command(pp, cmd, target)
        wrench_of, after = ext.wrench, ext.after_substep
        for _ in range(n):
            lib.bdq_plant_substep(pp, s, target, h, self._c_load(wrench_of(self)))
            s.t_s += h
            after(self)
            lib.bdq_plant_ground_check(pp, s)
            if s.crashed:
                return


def make_plant(params: PlantParams, state0: PlantState) -> Plant:
    """The built-in plant: in C if the extension is built, else the Python reference."""
    return CPlant(params, state0) if available() else Plant(params, state0)
