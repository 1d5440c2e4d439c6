"""Pythonic wrapper (numpy in, numpy out) over the generated C, through cffi.

The simulation and the tests call this: it is the C that flies, not a re-implementation.
`ffi_module("double")` is the default build; "float" is the same C with bdq_real = float.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from codegen.config import SWITCHING_RULES  # index = bdq_switch_rule

_MODULES = {"double": "sim._bdq_ffi", "float": "sim._bdq_ffi_float"}
_cache: dict = {}


def ffi_module(precision: str = "double", config=None):
    """(ffi, lib) of the built extension; a clear error if `make build` has not run.

    config (a ControllerConfig): the extension over the C generated from it; the default build
    (generated/) when its hash is the one generated/ was made from, else a cached build
    (sim.build_ffi.cached_module)."""
    if config is not None:
        key = (precision, config.hash())
        if key not in _cache:
            ffi, lib = ffi_module(precision)
            if ffi.string(lib.bdq_config_sha256).decode() == config.hash():
                _cache[key] = (ffi, lib)
            else:
                from sim.build_ffi import cached_module

                mod = cached_module(config, precision)
                _cache[key] = (mod.ffi, mod.lib)
        return _cache[key]
    if precision not in _cache:
        try:
            mod = importlib.import_module(_MODULES[precision])
        except ImportError as e:
            raise ImportError(
                f"the cffi extension {_MODULES[precision]} is not built: run `make build` ({e})"
            ) from None
        _cache[precision] = (mod.ffi, mod.lib)
    return _cache[precision]


class _C:
    """Helpers to move numpy arrays in and out of bdq_real buffers."""

    def __init__(self, precision: str = "double", config=None):
        self.precision = precision
        self.ffi, self.lib = ffi_module(precision) if config is None else ffi_module(precision, config)
        self.dtype = np.float32 if precision == "float" else np.float64

    @property
    def config_sha256(self) -> str:
        """The manifest's config_sha256 of the C this runs."""
        return self.ffi.string(self.lib.bdq_config_sha256).decode()

    def buf(self, values, n: int | None = None):
        a = np.ascontiguousarray(np.asarray(values, dtype=self.dtype).ravel())
        if n is not None and a.size != n:
            raise ValueError(f"expected {n} values, got {a.size}")
        return self.ffi.new("bdq_real[]", a.tolist()) if a.size else self.ffi.NULL

    def out(self, n: int):
        return self.ffi.new("bdq_real[]", n)

    def arr(self, cbuf, n: int) -> np.ndarray:
        return np.frombuffer(self.ffi.buffer(cbuf, n * self.ffi.sizeof("bdq_real")), dtype=self.dtype).copy()


# ------------------------------------------------------------------------------ components
class Components(_C):
    """Each generated component on its own (for tests and analysis)."""

    @property
    def dims(self) -> dict:
        L = self.lib
        return {
            "att": (L.BDQ_ATT_NX, L.BDQ_ATT_NU, L.BDQ_ATT_N, L.BDQ_ATT_NZ, L.BDQ_ATT_NTHETA, L.BDQ_ATT_NP),
            "pos": (L.BDQ_POS_NX, L.BDQ_POS_NU, L.BDQ_POS_N, L.BDQ_POS_NZ, L.BDQ_POS_NTHETA, L.BDQ_POS_NP),
        }

    # ESO
    def eso_run(self, omega_seq, torque_seq, dt_s: float, bandwidth: float, omega0=None):
        e = self.ffi.new("bdq_eso *")
        self.lib.bdq_eso_init(e, self.buf(omega0 if omega0 is not None else omega_seq[0], 3))
        acc = self.out(3)
        hist_tau, hist_acc = [], []
        for w, t in zip(omega_seq, torque_seq, strict=True):
            self.lib.bdq_eso_update(e, self.buf(w, 3), self.buf(t, 3), dt_s, bandwidth)
            self.lib.bdq_eso_accel(e, acc)
            hist_tau.append(list(e.tau_hat_N_m))
            hist_acc.append(self.arr(acc, 3))
        return np.array(hist_tau), np.array(hist_acc)

    # LKT
    def fhan(self, x1, x2, r, h0) -> float:
        return float(self.lib.bdq_lkt_fhan(x1, x2, r, h0))

    def lkt_default(self) -> dict:
        t = self.lib.bdq_lkt_default
        return self._lkt_dict(t)

    def _lkt_dict(self, t) -> dict:
        n = t.n
        u = self.ffi.unpack
        return {
            "n": n,
            "step_s": float(t.step_s),
            "tilt": np.array(u(t.tilt_rad, n)),
            "rate": np.array(u(t.rate_rad_s, n)),
            "sin": np.array(u(t.sin_tilt, n)),
            "cos": np.array(u(t.cos_tilt, n)),
        }

    def lkt_generate(self, r: float, h0: float, step: float):
        t = self.ffi.new("bdq_lkt *")
        st = self.lib.bdq_lkt_generate(t, r, h0, step)
        return st, (self._lkt_dict(t) if st == 0 else None), t

    def lkt_segment(self, s, torsion, n_points: int, stride: int, table=None):
        tors = self.buf(torsion, 2)
        rs, rw = self.out(3 * n_points), self.out(2 * n_points)
        t = table if table is not None else self.ffi.addressof(self.lib.bdq_lkt_default)
        i0 = self.lib.bdq_lkt_segment(t, self.buf(s, 3), tors, n_points, stride, rs, rw)
        return (
            i0,
            self.arr(rs, 3 * n_points).reshape(n_points, 3),
            self.arr(rw, 2 * n_points).reshape(n_points, 2),
            self.arr(tors, 2),
        )

    # allocation
    def alloc(self, u_req, reversible: bool = True):
        w, ua = self.out(4), self.out(4)
        al, be = self.ffi.new("bdq_real *"), self.ffi.new("bdq_real *")
        st = self.lib.bdq_alloc(self.buf(u_req, 4), int(reversible), w, ua, al, be)
        return st, self.arr(w, 4), self.arr(ua, 4), float(al[0]), float(be[0])

    def wrench(self, w) -> np.ndarray:
        u = self.out(4)
        self.lib.bdq_alloc_wrench(self.buf(w, 4), u)
        return self.arr(u, 4)

    def thrust_limits(self, reversible: bool = True) -> tuple[float, float]:
        lo, hi = self.ffi.new("bdq_real *"), self.ffi.new("bdq_real *")
        self.lib.bdq_alloc_limits(int(reversible), lo, hi)
        return float(lo[0]), float(hi[0])

    # condensing and QP
    def condense(self, problem: str, x0, theta, P):
        nx, nu, N, nz, nth, nP = self.dims[problem]
        w = self.ffi.new(f"bdq_{problem}_condense_work *")
        H, g = self.out(nz * nz), self.out(nz)
        fn = getattr(self.lib, f"bdq_{problem}_condense")
        st = fn(self.buf(x0, nx), self.buf(np.asarray(theta).ravel(), (N + 1) * nth), self.buf(P, nP), w, H, g)
        return st, self.arr(H, nz * nz).reshape(nz, nz), self.arr(g, nz)

    def pos_factor(self, P, forward: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """bdq_pos_condense_factor: (L lower, in the reversed variable order or the forward one;
        1 / diag(L))."""
        nz = self.dims["pos"][3]
        L, dinv = self.out(nz * nz), self.out(nz)
        self.lib.bdq_pos_condense_factor(self.buf(P, self.dims["pos"][5]), int(forward), L, dinv)
        return np.tril(self.arr(L, nz * nz).reshape(nz, nz)), self.arr(dinv, nz)

    def factored_order(self, problem: str, W) -> bool:
        """bdq_qp_<problem>_factored_order: True when the forward factor order is the cheaper start."""
        fn = getattr(self.lib, f"bdq_qp_{problem}_factored_order")
        return bool(fn(self.ffi.new("signed char[]", [int(x) for x in W])))

    def qp_solve(
        self, problem: str, H, g, lb, ub, z0=None, W0=None, max_iter: int = 1000, factor=None, forward: bool = False
    ):
        """bdq_qp_<problem>_solve; with factor = (L, dinv) (every variable free, order n - 1, ..., 0, or
        0, ..., n - 1 with forward): bdq_qp_<problem>_solve_factored."""
        nz = self.dims[problem][3]
        z = self.buf(np.zeros(nz) if z0 is None else z0, nz)
        W = self.ffi.new("signed char[]", [0] * nz if W0 is None else [int(x) for x in W0])
        w = self.ffi.new(f"bdq_qp_{problem}_work *")
        it = self.ffi.new("int *")
        fn = getattr(self.lib, f"bdq_qp_{problem}_solve")
        if factor is not None:
            L, dinv = factor
            self.ffi.memmove(w.L, self.buf(np.asarray(L).ravel(), nz * nz), self.ffi.sizeof(w.L))
            self.ffi.memmove(w.dinv, self.buf(dinv, nz), self.ffi.sizeof(w.dinv))
            solve = getattr(self.lib, f"bdq_qp_{problem}_solve_factored")

            def fn(*a):
                return solve(*a[:7], int(forward), *a[7:])

        st = fn(
            self.buf(np.asarray(H).ravel(), nz * nz),
            self.buf(g, nz),
            self.buf(lb, nz),
            self.buf(ub, nz),
            z,
            W,
            max_iter,
            w,
            it,
        )
        return int(st), self.arr(z, nz), np.array([W[i] for i in range(nz)], dtype=int), int(it[0])

    # yaw and switching
    def desired_rotation(self, b3d, yaw: float, reversed_: bool) -> np.ndarray:
        Rd = self.out(9)
        self.lib.bdq_yaw_desired_rotation(self.buf(b3d, 3), yaw, int(reversed_), Rd)
        return self.arr(Rd, 9).reshape(3, 3)

    def yaw_torque(self, R, Rd, omega, tau_hat_z: float, kp: float, kd: float) -> float:
        return float(
            self.lib.bdq_yaw_torque(
                self.buf(np.asarray(R).ravel(), 9),
                self.buf(np.asarray(Rd).ravel(), 9),
                self.buf(omega, 3),
                tau_hat_z,
                kp,
                kd,
            )
        )

    def new_switch(self):
        sw = self.ffi.new("bdq_switch *")
        self.lib.bdq_switch_init(sw)
        return sw

    def switch_params(
        self,
        enabled=True,
        threshold=60.0,
        fraction=0.9,
        lockout=1.0,
        rule="paper",
        authority_fraction=1.0,
        tilt_limit_rad=math.pi / 2,
        window_s=0.02,
        sink_limit_m=2.0,
        lift_window_s=0.2,
    ):
        p = self.ffi.new("bdq_switch_params *")
        p.enabled, p.eso_threshold_rad_s2, p.motor_speed_fraction, p.lockout_s = (
            int(enabled),
            threshold,
            fraction,
            lockout,
        )
        p.rule = {"paper": 0, "authority": 1}[rule]
        p.authority_fraction, p.authority_tilt_limit_rad, p.authority_window_s = (
            authority_fraction,
            tilt_limit_rad,
            window_s,
        )
        p.authority_sink_limit_m, p.authority_lift_window_s = sink_limit_m, lift_window_s
        return p

    def switch_lift_lost(self, params, vz_up_m_s: float, a_up_m_s2: float) -> bool:
        return bool(self.lib.bdq_switch_lift_lost(params, vz_up_m_s, a_up_m_s2))

    def switch_authority(self, params, tau_hat_xy, tau_av, inertia_xy, tilt_rad, tilt_rate) -> bool:
        return bool(
            self.lib.bdq_switch_authority(
                params, self.buf(tau_hat_xy, 2), tau_av, self.buf(inertia_xy, 2), tilt_rad, tilt_rate
            )
        )

    def tilt_max_along(self, direction, T: float | None, reversible: bool = True) -> float:
        """T None: maximised over every collective the rotors can give."""
        if T is None:
            return float(self.lib.bdq_alloc_tilt_max_along_any(self.buf(direction, 2), int(reversible)))
        return float(self.lib.bdq_alloc_tilt_max_along(self.buf(direction, 2), T, int(reversible)))

    def switch_update(
        self,
        sw,
        params,
        eso_accel,
        max_speed,
        mode_request=-1,
        flip_axis=(1.0, 0.0),
        dt=0.002,
        torsion=(0.0, 1.0),
        authority_lost=False,
        lift_lost=False,
    ):
        tors = self.buf(torsion, 2)
        cause = self.lib.bdq_switch_update(
            sw,
            params,
            self.buf(eso_accel, 3),
            max_speed,
            mode_request,
            self.buf(flip_axis, 2),
            dt,
            tors,
            int(authority_lost),
            int(lift_lost),
        )
        return int(cause), self.arr(tors, 2)


# ------------------------------------------------------------------------------ the controller
@dataclass(frozen=True)
class StepOutput:
    """One step's output; vectors are sequences of floats (lists from the C, or arrays)."""

    status: int
    motor_cmd_rad_s: Sequence[float]
    u_request: Sequence[float]
    u_applied: Sequence[float]
    eso_accel_rad_s2: Sequence[float]
    s: Sequence[float]
    tilt_error_rad: float
    u_tran_N: Sequence[float]
    f_xi_N: Sequence[float]
    torque_box_N_m: Sequence[float]
    mode: int
    flip: int
    att_qp_status: int
    att_qp_iterations: int
    pos_qp_status: int
    pos_qp_iterations: int
    pos_solved: bool
    bad_input: int
    ground: int = 0  # BDQ_GROUND_*: 0 flying, 1 landed, 2 takeoff
    fault: int = 0  # BDQ_FAULT_* bits


BAD_INPUT_BITS = {
    "dt": 1,
    "gyro": 2,
    "attitude": 4,
    "position": 8,
    "setpoint": 16,
    "motor_speed": 32,
    "attitude_jump": 64,
    "mode_request": 128,
}
FAULT_BITS = {
    "eso": 1,
    "force_eso": 2,
    "motor_lag": 4,
    "state": 8,
    "att_qp": 16,
    "pos_qp": 32,
    "qp_max_iter": 64,
    "params": 128,
}
LANDED_UNKNOWN, LANDED_YES, LANDED_NO = 0, 1, 2  # bdq_input.landed
GROUND_FLYING, GROUND_LANDED, GROUND_TAKEOFF = 0, 1, 2  # bdq_output.ground


def _seq(x):
    """What a cffi array field takes: a list or tuple as it is, anything else (an array) as a list."""
    return x if type(x) is tuple or type(x) is list else list(x)


def _step_output(**fields) -> StepOutput:
    """StepOutput(**fields) for all its fields at once, without the frozen dataclass's per-field
    __setattr__ (made at every tick; the same object as the constructor's)."""
    out = object.__new__(StepOutput)
    out.__dict__.update(fields)
    return out


class Controller(_C):
    """The generated controller step. One instance = one caller-owned bdq_controller."""

    def __init__(
        self,
        precision: str = "double",
        *,
        eso: bool = True,
        flip: bool = True,
        reversible: bool | None = None,
        config=None,
        rule: str | None = None,
    ):
        """config: fly the C generated from it (default: generated/); rule: "paper" or
        "authority" overrides the config's switching.rule (a run-time parameter)."""
        super().__init__(precision, config)
        self.c = self.ffi.new("bdq_controller *")
        if self.lib.bdq_controller_init(self.c) != 0:
            raise RuntimeError("bdq_controller_init failed")
        self.c.params.eso_enabled = int(eso)
        self.c.params.switching.enabled = int(flip and bool(self.c.params.switching.enabled))
        if reversible is not None:
            self.c.params.reversible = int(reversible)
        if rule is not None:
            if rule not in SWITCHING_RULES:
                raise ValueError(f"rule: {rule!r} is not one of {', '.join(SWITCHING_RULES)}")
            self.c.params.switching.rule = SWITCHING_RULES.index(rule)
        self._in = self.ffi.new("bdq_input *")
        self._sp = self.ffi.new("bdq_setpoint *")
        self._out = self.ffi.new("bdq_output *")
        self._sp.mode_request = -1
        self._sp.flip_axis[0] = 1.0

    @property
    def params(self):
        return self.c.params

    def set_lkt(self, table) -> None:
        self._lkt_keepalive = table
        if self.lib.bdq_controller_set_lkt(self.c, table) != 0:
            raise ValueError("bad LKT")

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
        landed: int = LANDED_UNKNOWN,
        attitude_reset: bool = False,
    ) -> StepOutput:
        i, sp, o = self._in, self._sp, self._out
        i.landed = landed
        i.attitude_reset = int(attitude_reset)
        i.dt_s = dt_s
        i.q_wxyz = _seq(q_wxyz)
        i.omega_rad_s = _seq(omega_rad_s)
        i.pos_m = _seq(pos_m)
        i.vel_m_s = _seq(vel_m_s)
        sp.pos_m = _seq(pos_sp_m)
        sp.vel_m_s = _seq(vel_sp_m_s)
        i.gyro_age_s = gyro_age_s
        i.pose_age_s = pose_age_s
        if motor_speed_rad_s is None:
            i.motor_speed_valid = 0
        else:
            i.motor_speed_valid = 1
            i.motor_speed_rad_s = _seq(motor_speed_rad_s)
        sp.yaw_rad = yaw_sp_rad
        sp.mode_request = mode_request
        sp.flip_axis[0], sp.flip_axis[1] = flip_axis
        st = self.lib.bdq_controller_step(self.c, i, sp, o)
        u = self.ffi.unpack  # plain lists: this runs every tick (numpy accepts them as they are)
        return _step_output(
            status=st,
            motor_cmd_rad_s=u(o.motor_cmd_rad_s, 4),
            u_request=u(o.u_request, 4),
            u_applied=u(o.u_applied, 4),
            eso_accel_rad_s2=u(o.eso_accel_rad_s2, 3),
            s=u(o.s, 3),
            tilt_error_rad=o.tilt_error_rad,
            u_tran_N=u(o.u_tran_N, 3),
            f_xi_N=u(o.f_xi_N, 3),
            torque_box_N_m=u(o.torque_box_N_m, 4),
            mode=o.mode,
            flip=o.flip,
            att_qp_status=o.att_qp_status,
            att_qp_iterations=o.att_qp_iterations,
            pos_qp_status=o.pos_qp_status,
            pos_qp_iterations=o.pos_qp_iterations,
            pos_solved=bool(o.pos_solved),
            bad_input=o.bad_input,
            ground=o.ground,
            fault=o.fault,
        )
