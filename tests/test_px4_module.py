"""The PX4 module bdq_control (firmware_shim/src/modules/bdq_control/BdqControl.cpp, unchanged)
built on the host stand-ins and driven through uORB (firmware_shim/host/sitl.py), against the
direct cffi controller (sim.controller.Controller) on the same input sequences.

Equivalence: the reference controller is fed exactly what the module's controller sees: the
inputs rounded to float32 uORB fields, converted NED/FRD -> ENU/FLU with frames.hpp's
formulas in the controller's precision, dt and ages in whole microseconds. The motor commands
then agree to the float32 quantisation of actuator_motors (one ulp of w / w_max, times w_max),
and bdq_status.motor_speed_cmd is float32(w) of the reference, bit for bit. Both builds:
bdq_real = double (against the double cffi build) and float (against the float one).

Input handling: stale or missing topics, NaN in every field of every input message, dt out of
range, disarmed / lockdown, no setpoint, lost gyro (watchdog): each gives the documented output
(README "Input handling"), and an armed module never publishes a NaN motor command.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from codegen import toolchain  # noqa: E402
from firmware_shim.host import build as hb  # noqa: E402
from firmware_shim.host.sitl import Px4ModuleInLoop  # noqa: E402
from sim import frames  # noqa: E402
from sim.controller import Controller  # noqa: E402

pytestmark = [pytest.mark.slow]

DT = 0.002
HOVER = (0.0, 0.0, 1.0)
BAD_DT, BAD_GYRO, BAD_ATT, BAD_POS, BAD_SP, BAD_SPEED, BAD_ATT_JUMP = 1, 2, 4, 8, 16, 32, 64
STEP_OK, STEP_DEGRADED, STEP_FAILSAFE, STEP_NOT_RUN = 0, 1, 2, 3
FLAG_NO_ATTITUDE, FLAG_LPOS_REJECTED, FLAG_NO_SETPOINT, FLAG_ESC, FLAG_WATCHDOG = 2, 8, 16, 32, 64
FLAG_NOT_IN_CHARGE, FLAG_NOT_READY, FLAG_LAND_DETECTOR = 256, 512, 1024
PRECISIONS = ("double", "float")


@pytest.fixture(scope="module")
def libs():
    # the reference is sim's cffi build of generated/; the host build always compiles the
    # current generated/: a stale cffi build would make every comparison fail obscurely
    newest = max(p.stat().st_mtime for p in hb.GENERATED_DIR.glob("bdq_*.[ch]"))
    for so in (REPO / "sim").glob("_bdq_ffi*.so"):
        if so.stat().st_mtime < newest:
            raise RuntimeError(f"{so.name} is older than generated/: run `make build` first")
    return {p: hb.build_host_module(p) for p in PRECISIONS}


def module(libs, precision="float", **kw) -> Px4ModuleInLoop:
    return Px4ModuleInLoop(precision, lib_path=libs[precision], **kw)


def reference(precision: str, m: Px4ModuleInLoop | None = None, **kw) -> Controller:
    """The direct controller with the module's parameter values (PX4 parameters are float32)."""
    c = Controller(precision, **kw)
    p = c.params
    if m is not None:
        f32 = lambda name: float(np.float32(m.get_param(name)))  # noqa: E731
        p.eso_enabled, p.reversible = m.get_param("BDQ_ESO_EN"), m.get_param("BDQ_REVERSIBLE")
        p.switching.enabled = m.get_param("BDQ_FLIP_EN")
        p.eso_bandwidth_rad_s, p.force_eso_bandwidth_rad_s = f32("BDQ_ESO_BW"), f32("BDQ_FESO_BW")
        p.switching.eso_threshold_rad_s2, p.switching.motor_speed_fraction = f32("BDQ_FLIP_ACC"), f32("BDQ_FLIP_WFRAC")
        p.switching.lockout_s = f32("BDQ_FLIP_LOCK")
        p.yaw_kp_1_s2, p.yaw_kd_1_s = f32("BDQ_YAW_KP"), f32("BDQ_YAW_KD")
    else:  # the config's defaults as float32 parameters
        for obj, name in (
            (p, "eso_bandwidth_rad_s"),
            (p, "force_eso_bandwidth_rad_s"),
            (p, "yaw_kp_1_s2"),
            (p, "yaw_kd_1_s"),
            (p.switching, "eso_threshold_rad_s2"),
            (p.switching, "motor_speed_fraction"),
            (p.switching, "lockout_s"),
        ):
            setattr(obj, name, float(np.float32(getattr(obj, name))))
    return c


# ------------------------------------------------------------------------------ what the module sees
class Seen:
    """Replicates the module's input path (uORB float32 fields, frames.hpp in bdq_real)."""

    def __init__(self, precision: str):
        self.t = np.float64 if precision == "double" else np.float32

    def q(self, q_enu):
        w, x, y, z = (self.t(v) for v in np.float32(frames.quat_flu_enu_to_frd_ned(np.asarray(q_enu, float))))
        s = self.t(math.sqrt(0.5))
        return [float(s * (w + z)), float(s * (x + y)), float(s * (x - y)), float(s * (w - z))]

    @staticmethod
    def body(v_flu):
        return [float(v) for v in frames.frd_to_flu(np.float32(frames.flu_to_frd(np.asarray(v_flu, float))))]

    @staticmethod
    def world(v_enu):
        return [float(v) for v in frames.ned_to_enu(np.float32(frames.enu_to_ned(np.asarray(v_enu, float))))]

    def yaw(self, yaw_enu):
        t = self.t
        ned = t(np.float32(math.remainder(math.pi / 2 - yaw_enu, 2 * math.pi)))
        pi = t(math.pi)
        a = pi / t(2) - ned
        while a > pi:
            a -= t(2) * pi
        while a < -pi:
            a += t(2) * pi
        return float(a)

    def seconds(self, us: int) -> float:
        return float(self.t(us) / self.t(1e6))

    def speeds(self, w):
        rpm = [int(round(float(x) * 60.0 / (2 * math.pi))) for x in w]
        t = self.t
        k = t(2) * t(math.pi) / t(60)
        return [float(t(r) * k) for r in rpm]

    def __call__(self, kw: dict) -> dict:
        out = dict(kw)
        out["dt_s"] = self.seconds(round(kw["dt_s"] * 1e6))
        out["q_wxyz"] = self.q(kw["q_wxyz"])
        out["omega_rad_s"] = self.body(kw["omega_rad_s"])
        for k in ("pos_m", "vel_m_s", "pos_sp_m", "vel_sp_m_s"):
            if k in kw:
                out[k] = self.world(kw[k])
        out["yaw_sp_rad"] = self.yaw(kw.get("yaw_sp_rad", 0.0))
        if "flip_axis" in kw:
            out["flip_axis"] = [float(np.float32(kw["flip_axis"][0])), float(np.float32(kw["flip_axis"][1]))]
        out["gyro_age_s"] = self.seconds(round(kw.get("gyro_age_s", 0.0) * 1e6))
        out["pose_age_s"] = self.seconds(round(kw.get("pose_age_s", 0.0) * 1e6))
        if kw.get("motor_speed_rad_s") is not None:
            out["motor_speed_rad_s"] = self.speeds(kw["motor_speed_rad_s"])
        # the module clamps dt to [0.125 ms, 20 ms] as mc_rate_control does; the controller's
        # own range [0.5 ms, 20 ms] lies inside, so the reference gets the raw dt (and the
        # module reports BAD_DT / degraded as the reference does)
        return out


def assert_same(a, b, w_max: float, ctx: str = "") -> None:
    """Module output a vs reference b: equal up to actuator_motors' float32 quantisation."""
    ulp = np.spacing(np.float32(1.0)) * w_max  # one float32 ulp of |w / w_max| <= 1, in rad/s
    assert np.all(np.isfinite(a.motor_cmd_rad_s)), f"{ctx}: NaN motor command while armed"
    err = np.max(np.abs(a.motor_cmd_rad_s - b.motor_cmd_rad_s))
    assert err <= ulp, (
        f"{ctx}: motor commands differ by {err} rad/s (> {ulp})\n{a.motor_cmd_rad_s}\n{b.motor_cmd_rad_s}"
    )
    assert (a.status, a.mode, a.flip) == (b.status, b.mode, b.flip), ctx
    assert a.bad_input == b.bad_input, f"{ctx}: bad_input {a.bad_input:#x} vs {b.bad_input:#x}"
    np.testing.assert_allclose(a.eso_accel_rad_s2, b.eso_accel_rad_s2, rtol=1e-6, atol=1e-4, err_msg=ctx)
    np.testing.assert_allclose(a.u_request, b.u_request, rtol=1e-6, atol=1e-5, err_msg=ctx)
    assert abs(a.tilt_error_rad - b.tilt_error_rad) < 1e-5, ctx


def assert_status_speeds_exact(m: Px4ModuleInLoop, b) -> None:
    s = m.status()
    got = np.array([s.motor_speed_cmd[i] for i in range(4)], dtype=np.float32)
    assert np.array_equal(got, np.float32(b.motor_cmd_rad_s)), (got, b.motor_cmd_rad_s)


# ------------------------------------------------------------------------------ input sequences
def quat_axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def hover_sequence(n=250, seed=0):
    rng = np.random.default_rng(seed)
    for _k in range(n):
        q = frames.quat_normalize(np.array([1.0, *(rng.normal(size=3) * 0.01)]))
        yield dict(
            dt_s=DT,
            q_wxyz=q,
            omega_rad_s=rng.normal(size=3) * 0.05,
            pos_m=np.array(HOVER) + rng.normal(size=3) * 0.02,
            vel_m_s=rng.normal(size=3) * 0.05,
            pos_sp_m=HOVER,
            vel_sp_m_s=(0, 0, 0),
            yaw_sp_rad=0.3,
            mode_request=-1,
            flip_axis=(1.0, 0.0),
        )


def flip_sequence(n=400):
    """A commanded flip (mode request 0 -> 1 at 0.1 s, about body roll), with an attitude that
    rolls over within 0.5 s (open loop: the same sequence for both controllers)."""
    for k in range(n):
        t = k * DT
        phi = math.pi * min(1.0, max(0.0, (t - 0.1) / 0.5))
        rate = math.pi / 0.5 if 0.1 < t < 0.6 else 0.0
        yield dict(
            dt_s=DT,
            q_wxyz=quat_axis_angle((1, 0, 0), phi),
            omega_rad_s=(rate, 0.0, 0.0),
            pos_m=(0.0, 0.0, 1.0 - 0.3 * min(t, 0.6)),
            vel_m_s=(0.0, 0.0, -0.3 if t < 0.6 else 0.0),
            pos_sp_m=HOVER,
            vel_sp_m_s=(0, 0, 0),
            yaw_sp_rad=0.0,
            mode_request=0 if t < 0.1 else 1,
            flip_axis=(1.0, 0.0),
        )


def perturbation_sequence(n=300, seed=4, with_speeds=False):
    """Random rates, tilts up to ~0.8 rad and noisy positions; the attitude is a consistent
    stream (the gyro integrated, plus 0.2 deg of noise), so the controller's attitude-jump check
    takes every sample (an inconsistent one is BAD_ATTITUDE_JUMP: test_attitude_jump_*)."""
    rng = np.random.default_rng(seed)
    q_true = quat_axis_angle(rng.normal(size=3), rng.uniform(0, 1.2))
    drift = rng.normal(size=3) * 2.0  # a slowly varying rate: the tilt wanders over ~1 rad
    for k in range(n):
        omega = drift + rng.normal(size=3) * 2.0
        q_true = frames.quat_normalize(frames.quat_mul(q_true, quat_axis_angle(omega, np.linalg.norm(omega) * DT)))
        q = frames.quat_normalize(frames.quat_mul(q_true, np.array([1.0, *(rng.normal(size=3) * 0.0017)])))
        if k % 100 == 99:
            drift = -drift
        kw = dict(
            dt_s=DT,
            q_wxyz=q,
            omega_rad_s=omega,
            pos_m=rng.normal(size=3) * 0.5 + HOVER,
            vel_m_s=rng.normal(size=3) * 0.5,
            pos_sp_m=HOVER,
            vel_sp_m_s=rng.normal(size=3) * 0.1,
            yaw_sp_rad=float(rng.uniform(-1.4, 1.4)),
            mode_request=-1,
            flip_axis=(0.0, 1.0),
        )
        if with_speeds:
            kw["motor_speed_rad_s"] = rng.uniform(-1750, 1750, size=4) if k % 50 else None
        yield kw


def run_pair(m: Px4ModuleInLoop, c: Controller, seq, seen: Seen, ctx: str, exact_status=True):
    outs = []
    for k, kw in enumerate(seq):
        a = m.step(**kw)
        b = c.step(**seen(kw))
        assert_same(a, b, m.w_max, f"{ctx} step {k}")
        if exact_status:
            assert_status_speeds_exact(m, b)
        outs.append((a, b))
    return outs


# ------------------------------------------------------------------------------ equivalence
@pytest.mark.parametrize("precision", PRECISIONS)
def test_hover_matches_direct_controller(libs, precision):
    m = module(libs, precision)
    c = reference(precision, m)
    outs = run_pair(m, c, hover_sequence(), Seen(precision), f"hover/{precision}")
    assert sum(a.pos_solved for a, _ in outs) == 25  # the position MPC ran every 10th tick
    assert all(a.status == STEP_OK for a, _ in outs)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_commanded_flip_matches_direct_controller(libs, precision):
    m = module(libs, precision)
    c = reference(precision, m)
    outs = run_pair(m, c, flip_sequence(), Seen(precision), f"flip/{precision}")
    flips = [k for k, (a, _) in enumerate(outs) if a.flip]
    assert flips == [50] and outs[50][0].flip == 1  # FLIP_COMMAND on the request's tick
    assert outs[-1][0].mode == 1
    # reversed flight: the collective is along -b3 (open loop: the ESO sees the torque that the
    # replayed attitude did not follow as a disturbance, so single motors may still run positive)
    assert outs[-1][0].u_applied[3] < 0 and np.sum(np.asarray(outs[-1][0].motor_cmd_rad_s) < 0) >= 2
    s = m.status()
    assert s.mode == 1 and s.flip_count == 1


@pytest.mark.parametrize("precision", PRECISIONS)
def test_random_perturbations_match_direct_controller(libs, precision):
    m = module(libs, precision)
    c = reference(precision, m)
    run_pair(m, c, perturbation_sequence(), Seen(precision), f"perturb/{precision}")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_attitude_jump_and_estimator_reset(libs, precision):
    """A 90 deg attitude spike is BAD_ATTITUDE_JUMP (degraded, the gyro-propagated attitude flown,
    no flip); a 90 deg yaw reset with vehicle_attitude.quat_reset_counter changed is taken at
    once (no flag); the same reset without the counter after control.attitude_reset_s (20 ms =
    the 11th sample at 500 Hz). Module and direct controller agree on every tick."""
    m = module(libs, precision)
    c = reference(precision, m)
    seen = Seen(precision)
    level = dict(next(hover_sequence()), q_wxyz=(1.0, 0.0, 0.0, 0.0), omega_rad_s=(0.0, 0.0, 0.0))
    run_pair(m, c, [level] * 30, seen, "settle")
    spike = dict(level, q_wxyz=quat_axis_angle((1, 0, 0), math.pi / 2))
    (a, _), (a2, _) = run_pair(m, c, [spike, level], seen, "spike")
    assert a.bad_input == BAD_ATT_JUMP and a.status == STEP_DEGRADED and a.flip == 0
    assert a2.bad_input == 0 and a2.status == STEP_OK
    yawed = dict(level, q_wxyz=quat_axis_angle((0, 0, 1), math.pi / 2))
    ((a, _),) = run_pair(m, c, [dict(yawed, attitude_reset=True)], seen, "reset counter")
    assert a.bad_input == 0 and a.status == STEP_OK and m.quat_reset_counter == 1
    outs = run_pair(m, c, [level] * 12, seen, "reset without the counter")
    assert [bool(a.bad_input & BAD_ATT_JUMP) for a, _ in outs] == [True] * 10 + [False] * 2
    assert all(a.flip == 0 for a, _ in outs)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_measured_motor_speeds_from_esc_status(libs, precision):
    m = module(libs, precision)
    c = reference(precision, m)
    seq = list(perturbation_sequence(200, seed=9, with_speeds=True))
    seen = Seen(precision)
    used = 0
    for k, kw in enumerate(seq):
        run_pair(m, c, [kw], seen, f"esc/{precision} step {k}")
        esc = bool(m.status().flags & FLAG_ESC)
        assert esc == (kw["motor_speed_rad_s"] is not None), k  # every 50th tick the ESCs are offline
        used += esc
    assert used == 196
    # stale esc_status (older than BDQ_ESC_TMO = 20 ms) is ignored: the lag model again
    kw = dict(seq[0], motor_speed_rad_s=None)
    m.publish_motor_speeds([100.0, 100.0, 100.0, 100.0])
    m.set_time_us(m.t_us + 25000)
    m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
    m.publish_gyro(kw["omega_rad_s"])
    m.run()
    assert not m.status().flags & FLAG_ESC


def test_parameters_map_onto_bdq_params(libs):
    """BDQ_ESO_EN / BDQ_FLIP_EN / BDQ_REVERSIBLE: the same as the ablation constructors."""
    for kw in (dict(eso=False), dict(flip=False), dict(reversible=False)):
        m = module(libs, "double", **kw)
        c = reference("double", None, **kw)  # the ablation constructor, not the module's values
        run_pair(m, c, perturbation_sequence(60, seed=2), Seen("double"), f"params {kw}")
    m = module(
        libs,
        "double",
        params={
            "BDQ_FLIP_ACC": 30.0,
            "BDQ_FLIP_WFRAC": 0.5,
            "BDQ_FLIP_LOCK": 0.25,
            "BDQ_ESO_BW": 40.0,
            "BDQ_FESO_BW": 0.0,
            "BDQ_YAW_KP": 9.0,
            "BDQ_YAW_KD": 3.0,
        },
    )
    c = reference("double", m)
    p = c.params
    assert (p.switching.eso_threshold_rad_s2, p.switching.lockout_s, p.eso_bandwidth_rad_s) == (30.0, 0.25, 40.0)
    assert (p.force_eso_bandwidth_rad_s, p.yaw_kp_1_s2, p.yaw_kd_1_s) == (0.0, 9.0, 3.0)
    assert p.switching.motor_speed_fraction == float(np.float32(0.5))
    run_pair(m, c, perturbation_sequence(60, seed=3), Seen("double"), "params custom")


def test_parameter_update_at_run_time(libs):
    """param set during flight reaches the controller through parameter_update (1 s interval)."""
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(perturbation_sequence(700, seed=5))
    run_pair(m, c, seq[:10], seen, "before")
    m.set_param("BDQ_ESO_EN", 0)  # within 1 s of the last parameter_update (at start): not yet
    run_pair(m, c, seq[10:500], seen, "pending")
    c.params.eso_enabled = 0  # 1 s after the start's update: applied on this tick
    run_pair(m, c, seq[500:520], seen, "applied")


# ------------------------------------------------------------------------------ actuator_motors
def test_actuator_motors_message(libs):
    m = module(libs)
    kw = next(hover_sequence())
    m.step(**kw)
    msg, gen = m.read("actuator_motors")
    assert gen == 1 and msg.reversible_flags == 0x0F
    assert msg.timestamp_sample == m.t_us  # the gyro sample the tick ran on
    assert all(-1.0 <= msg.control[i] <= 1.0 for i in range(4))
    assert all(math.isnan(msg.control[i]) for i in range(4, 12))


def test_disarmed_and_lockdown_publish_nan_and_rearm_resets(libs):
    m = module(libs, "double", armed=False)
    seq = list(perturbation_sequence(60, seed=8))
    for kw in seq[:10]:
        out = m.step(**kw)
        assert np.all(np.isnan(out.motor_cmd_rad_s)) and out.status == STEP_NOT_RUN
        msg, _ = m.read("actuator_motors")
        assert msg.reversible_flags == 0x0F and all(math.isnan(msg.control[i]) for i in range(12))
    assert not m.status().armed
    # arming starts a fresh controller: the same as a new direct controller from this tick on
    m.set_armed(True)
    run_pair(m, reference("double", m), seq[10:40], Seen("double"), "re-armed")
    m.set_armed(True, lockdown=True)
    out = m.step(**seq[40])
    assert np.all(np.isnan(out.motor_cmd_rad_s)) and out.status == STEP_NOT_RUN
    m.set_armed(True)
    run_pair(m, reference("double", m), seq[41:], Seen("double"), "re-armed after lockdown")


# ------------------------------------------------------------------------------ stale / missing
def test_no_attitude_at_arming_is_refused(libs):
    """Gyro, position and setpoint, but no vehicle_attitude when armed: the module refuses to
    fly (motors NaN = stopped, the controller does not run, FLAG_NOT_READY) until disarmed;
    armed again with a fresh attitude it flies like the direct controller."""
    m = module(libs, "double")
    seq = list(hover_sequence(60))
    for k, kw in enumerate(seq[:30]):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"], attitude=False)
        m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
        m.publish_gyro(kw["omega_rad_s"])
        assert m.run() == 1
        st = m.status()
        assert np.all(np.isnan(m.motors())) and st.step_status == STEP_NOT_RUN, k
        assert st.flags & FLAG_NO_ATTITUDE and st.flags & FLAG_NOT_READY and not st.ready
    # the attitude arrives: still refused while this arming lasts
    kw = seq[30]
    m.set_time_us(m.t_us + 2000)
    m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
    m.publish_gyro(kw["omega_rad_s"])
    m.run()
    assert np.all(np.isnan(m.motors())) and m.status().flags & FLAG_NOT_READY
    m.set_armed(False)
    m.set_time_us(m.t_us + 2000)
    m.publish_gyro(kw["omega_rad_s"])
    m.run()
    m.set_armed(True)
    c = reference("double", m)
    seen = Seen("double")
    for k, kw in enumerate(seq[31:]):
        a = m.step(**kw)
        b = c.step(**seen(kw))
        assert_same(a, b, m.w_max, f"re-armed, step {k}")
        assert not m.status().flags & FLAG_NOT_READY and m.status().ready


def test_attitude_lost_in_flight_is_failsafe(libs):
    """Armed and flying, then vehicle_attitude stops: the controller's failsafe (hold the last
    command for 0.1 s, then zero torque and 0.8 of the weight), like the direct controller given
    a NaN attitude."""
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(hover_sequence(200))
    for kw in seq[:20]:
        assert_same(m.step(**kw), c.step(**seen(kw)), m.w_max, "before")
    for k, kw in enumerate(seq[20:]):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"], attitude=False)
        m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
        m.publish_gyro(kw["omega_rad_s"])
        assert m.run() == 1
        a = m.output()
        if k >= 60:  # older than BDQ_POSE_TIMEOUT_S (0.1 s) -> failsafe, past the hold -> descend
            assert a.status == STEP_FAILSAFE and a.bad_input & BAD_ATT
    assert np.ptp(a.motor_cmd_rad_s) < 1e-3 and np.all(a.motor_cmd_rad_s > 0)


def test_gyro_timestamps_not_advancing(libs):
    """The gyro keeps publishing the same sample: dt 0 (BAD_DT, clamped), the gyro ages past
    20 ms (BAD_GYRO, failsafe)."""
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(hover_sequence(120, seed=3))
    run_pair(m, c, seq[:20], seen, "before")
    frozen = m.t_us
    for k, kw in enumerate(seq[20:]):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
        m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
        m.publish_mode_request(-1)
        m.publish_gyro(kw["omega_rad_s"], timestamp_sample_us=frozen)
        assert m.run() == 1
        a = m.output()
        ref = seen(dict(kw, dt_s=0.0))
        ref["gyro_age_s"] = seen.seconds(m.t_us - frozen)
        b = c.step(**ref)
        assert_same(a, b, m.w_max, f"frozen gyro, step {k}")
        assert a.bad_input & BAD_DT
        if m.t_us - frozen > 20000:
            assert a.status == STEP_FAILSAFE and a.bad_input & BAD_GYRO


def test_pose_older_than_timeout(libs):
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(hover_sequence(80, seed=6))
    run_pair(m, c, seq[:20], seen, "fresh")
    old = [dict(kw, pose_age_s=0.15) for kw in seq[20:40]]
    outs = run_pair(m, c, old, seen, "pose 150 ms old")
    assert all(a.status == STEP_FAILSAFE and a.bad_input & BAD_ATT for a, _ in outs)
    run_pair(m, c, seq[40:], seen, "fresh again")


def test_local_position_stale_or_invalid_degrades_to_hover_force(libs):
    """vehicle_local_position old (attitude fresh) or flagged invalid: passed as NaN, the
    controller flies a level hover force (degraded), like the direct one given NaN pos/vel."""
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    for k, kw in enumerate(hover_sequence(60, seed=12)):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"], local_position=False)
        if k < 30:
            m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"], age_s=0.2, attitude=False)
        else:
            m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"], attitude=False, valid=False)
        m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
        m.publish_gyro(kw["omega_rad_s"])
        assert m.run() == 1
        a = m.output()
        ref = seen(kw)
        ref["pos_m"] = ref["vel_m_s"] = [math.nan] * 3
        b = c.step(**ref)
        assert_same(a, b, m.w_max, f"lpos rejected, step {k}")
        assert a.status == STEP_DEGRADED and a.bad_input == BAD_POS
        assert m.status().flags & FLAG_LPOS_REJECTED


def test_no_trajectory_setpoint_holds_position_at_arming(libs):
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(perturbation_sequence(40, seed=13))
    first = seen(seq[0])
    hold_pos = first["pos_m"]
    hold_yaw = frames.euler_zyx_from_quat(np.array(first["q_wxyz"]))[2]
    for k, kw in enumerate(seq):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
        m.publish_gyro(kw["omega_rad_s"])
        assert m.run() == 1
        a = m.output()
        b = c.step(
            **dict(
                seen(kw),
                pos_sp_m=hold_pos,
                vel_sp_m_s=(0, 0, 0),
                yaw_sp_rad=hold_yaw,
                mode_request=-1,
                flip_axis=(1.0, 0.0),
            )
        )
        # the hold yaw is computed in C++ (atan2 of the quaternion): allow its rounding
        assert np.max(np.abs(a.motor_cmd_rad_s - b.motor_cmd_rad_s)) < 1e-3, k
        assert (a.status, a.mode, a.bad_input) == (b.status, b.mode, b.bad_input)
        assert m.status().flags & FLAG_NO_SETPOINT


@pytest.mark.parametrize("dt_s", [0.05, 0.0001, 0.0, 0.021])
def test_dt_out_of_range(libs, dt_s):
    """dt from the gyro timestamps is clamped to [0.125 ms, 20 ms] as mc_rate_control does;
    outside the controller's own range BAD_DT is reported either way, and the output equals
    the direct controller's (which clamps to its range) for the same dt."""
    m = module(libs, "double")
    c = reference("double", m)
    seen = Seen("double")
    seq = list(hover_sequence(40, seed=14))
    run_pair(m, c, seq[:10], seen, "before")
    outs = run_pair(m, c, [dict(kw, dt_s=dt_s) for kw in seq[10:15]], seen, f"dt {dt_s}")
    assert all(a.bad_input & BAD_DT for a, _ in outs)
    run_pair(m, c, seq[15:], seen, "after")


def test_lost_gyro_watchdog_runs_failsafe(libs):
    """No gyro sample at all: after 20 ms the watchdog runs ticks (every 2 ms) on the stale
    sample, and the controller's failsafe commands the motors instead of freezing them."""
    m = module(libs, "double")
    for kw in hover_sequence(20, seed=15):
        m.step(**kw)
    last = m.motors()
    m.set_time_us(m.t_us + 10000)
    assert m.run() == 0  # not due yet
    m.set_time_us(m.t_us + 10001)
    assert m.run() == 1
    s = m.status()
    assert s.flags & FLAG_WATCHDOG and s.step_status == STEP_FAILSAFE and s.bad_input & BAD_GYRO
    np.testing.assert_allclose(m.motors(), last, atol=1e-9)  # within the hold time: the last command
    for _ in range(60):  # 120 ms of watchdog ticks: past the hold, the descend thrust
        m.set_time_us(m.t_us + 2000)
        assert m.run() == 1
        assert np.all(np.isfinite(m.motors()))
    w = m.motors()
    assert np.ptp(w) < 1e-3 and m.status().step_status == STEP_FAILSAFE


# ------------------------------------------------------------------------------ NaN in every field
def _float_fields(m: Px4ModuleInLoop, topic: str):
    """(field, index or None) of every float field of a topic struct."""
    out = []
    for name, f in m.ffi.typeof(f"{topic}_s").fields:
        t = f.type
        if t.kind == "array" and t.item.cname in ("float", "double"):
            out += [(name, i) for i in range(t.length)]
        elif t.kind == "primitive" and t.cname in ("float", "double"):
            out.append((name, None))
    return out


def _nan_cases():
    """(topic, field, index, how the direct controller sees it)."""
    return (
        [("vehicle_angular_velocity", "xyz", i, ("omega_rad_s", i)) for i in range(3)]
        + [("vehicle_angular_velocity", "xyz_derivative", i, None) for i in range(3)]
        + [("vehicle_attitude", "q", i, ("q_wxyz", i)) for i in range(4)]
        + [("vehicle_attitude", "delta_q_reset", i, None) for i in range(4)]
        # position NaN: that axis follows the velocity setpoint (0 here) from where the vehicle was
        + [("trajectory_setpoint", "position", i, ("pos_sp_m", ("follow", [1, 0, 2][i]))) for i in range(3)]
        + [("trajectory_setpoint", "velocity", i, ("vel_sp_m_s", "zero")) for i in range(3)]
        + [
            ("trajectory_setpoint", "yaw", None, ("yaw_sp_rad", "hold")),
            ("trajectory_setpoint", "yawspeed", None, None),
        ]
        + [("trajectory_setpoint", f, i, None) for f in ("acceleration", "jerk") for i in range(3)]
        + [("bdq_command", "flip_axis", i, ("flip_axis", "ignored")) for i in range(2)]
    )


def _publish_step(m: Px4ModuleInLoop, kw: dict, nan: tuple | None):
    """One step through uORB with one field of one message set to NaN."""
    m.set_time_us(m.t_us + round(kw["dt_s"] * 1e6))
    topic, field, idx = nan if nan else (None, None, None)
    msgs = {}
    q = frames.quat_flu_enu_to_frd_ned(np.asarray(kw["q_wxyz"], float))
    p, v = frames.enu_to_ned(np.asarray(kw["pos_m"], float)), frames.enu_to_ned(np.asarray(kw["vel_m_s"], float))
    msgs["vehicle_attitude"] = dict(timestamp=m.t_us, timestamp_sample=m.t_us, q=list(q), delta_q_reset=[0.0] * 4)
    lpos = dict(
        timestamp=m.t_us,
        timestamp_sample=m.t_us,
        xy_valid=True,
        z_valid=True,
        v_xy_valid=True,
        v_z_valid=True,
        x=p[0],
        y=p[1],
        z=p[2],
        vx=v[0],
        vy=v[1],
        vz=v[2],
    )
    msgs["vehicle_local_position"] = lpos
    sp = frames.enu_to_ned(np.asarray(kw["pos_sp_m"], float))
    msgs["trajectory_setpoint"] = dict(
        position=list(sp),
        velocity=[0.0] * 3,
        acceleration=[0.0] * 3,
        jerk=[0.0] * 3,
        yaw=math.remainder(math.pi / 2 - kw["yaw_sp_rad"], 2 * math.pi),
        yawspeed=0.0,
    )
    msgs["bdq_command"] = dict(mode_request=kw["mode_request"], flip_axis=[kw["flip_axis"][0], -kw["flip_axis"][1]])
    msgs["vehicle_angular_velocity"] = dict(
        timestamp_sample=m.t_us,
        xyz=list(frames.flu_to_frd(np.asarray(kw["omega_rad_s"], float))),
        xyz_derivative=[0.0] * 3,
    )
    if topic:
        msg = msgs[topic]
        if idx is None:
            msg[field] = math.nan
        else:
            arr = list(msg.get(field, [0.0] * (idx + 1)))
            arr[idx] = math.nan
            msg[field] = arr
    for t in (
        "vehicle_attitude",
        "vehicle_local_position",
        "trajectory_setpoint",
        "bdq_command",
        "vehicle_angular_velocity",
    ):
        m.publish(t, **msgs[t])
    assert m.run() == 1
    return m.output()


@pytest.mark.parametrize("precision", PRECISIONS)
def test_nan_in_any_field_of_each_input_message(libs, precision):
    seen = Seen(precision)
    seq = list(hover_sequence(30, seed=21))
    probe = module(libs, precision)
    lpos_cases = []
    enu_index = {
        "x": ("pos_m", 1),
        "y": ("pos_m", 0),
        "z": ("pos_m", 2),
        "vx": ("vel_m_s", 1),
        "vy": ("vel_m_s", 0),
        "vz": ("vel_m_s", 2),
    }
    for f, i in _float_fields(probe, "vehicle_local_position"):
        lpos_cases.append(("vehicle_local_position", f, i, enu_index.get(f)))
    probe.close()
    cases = _nan_cases() + lpos_cases
    assert len(cases) > 60
    for topic, field, idx, effect in cases:
        m = module(libs, precision)
        c = reference(precision, m)
        ctx = f"NaN in {topic}.{field}{'' if idx is None else f'[{idx}]'} ({precision})"
        last_yaw = None
        for k, kw in enumerate(seq):
            nan_now = 10 <= k < 14
            a = _publish_step(m, kw, (topic, field, idx) if nan_now else None)
            ref = seen(dict(kw, vel_sp_m_s=(0, 0, 0)))
            if nan_now and effect is not None:
                key, j = effect
                if j == "zero":
                    ref[key] = [0.0, 0.0, 0.0]  # velocity not controlled: no feed-forward
                elif j == "hold":
                    ref[key] = last_yaw  # yaw not controlled: the last yaw setpoint
                elif isinstance(j, tuple):  # follow the velocity: from the position at the first NaN tick
                    if k == 10:
                        held = ref["pos_m"][j[1]]
                    vals = list(ref[key])
                    vals[j[1]] = held
                    ref[key] = vals
                elif j == "ignored":
                    ref[key] = [1.0, 0.0]  # a bdq_command with a bad field is ignored as a whole
                    ref["mode_request"] = -1
                else:
                    vals = list(ref[key])
                    vals[j] = math.nan
                    ref[key] = vals
            elif not nan_now:
                last_yaw = ref["yaw_sp_rad"]
            b = c.step(**ref)
            assert_same(a, b, m.w_max, f"{ctx} step {k}")
        m.close()


# ------------------------------------------------------------------------------ shell commands
def test_shell_commands(libs, capfd):
    m = module(libs)
    seq = list(hover_sequence(30, seed=30))
    for kw in seq[:5]:
        m.step(**kw)
    assert m.command("status") == 0
    out = capfd.readouterr().out
    assert "Running, armed, mode normal" in out and "bdq_control: cycle" in out and "interval" in out
    # a mode request from the shell: the next tick flips (the sim passes mode_request=-1)
    assert m.command("mode", "reversed", "pitch") == 0
    cmd, _ = m.read("bdq_command")
    assert cmd.mode_request == 1 and (cmd.flip_axis[0], cmd.flip_axis[1]) == (0.0, 1.0)
    m.set_time_us(m.t_us + 2000)
    kw = seq[5]
    m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
    m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
    m.publish_gyro(kw["omega_rad_s"])
    m.run()
    assert m.output().flip == 1 and m.output().mode == 1
    assert m.command("flip") == 0
    cmd, _ = m.read("bdq_command")
    assert cmd.mode_request == 0
    assert m.command("bogus") != 0
    assert m.command() == 0  # usage
    out = capfd.readouterr().out
    assert "unknown command" in out and "Usage: bdq_control" in out
    m.close()
    assert "not running" not in capfd.readouterr().out


def test_instances_are_independent(libs):
    a, b = module(libs), module(libs, armed=False)
    kw = next(hover_sequence())
    assert np.all(np.isfinite(a.step(**kw).motor_cmd_rad_s))
    assert np.all(np.isnan(b.step(**kw).motor_cmd_rad_s))
    a.close()
    b.close()


# ------------------------------------------------------------------------------ module.yaml, msgs, build
ALLOWED_UNITS = {
    "%",
    "Hz",
    "mAh",
    "rad",
    "%/rad",
    "rad/s",
    "rad/s^2",
    "%/rad/s",
    "rad s^2/m",
    "rad s/m",
    "bit/s",
    "B/s",
    "deg",
    "deg*1e7",
    "deg/s",
    "celcius",
    "gauss",
    "gauss/s",
    "mgauss",
    "mgauss^2",
    "hPa",
    "kg",
    "kg/m^2",
    "kg m^2",
    "mm",
    "m",
    "m/s",
    "m^2",
    "m/s^2",
    "m/s^3",
    "m/s^2/sqrt(Hz)",
    "m/s/rad",
    "Ohm",
    "V",
    "us",
    "ms",
    "s",
    "S",
    "A/%",
    "(m/s^2)^2",
    "m/m",
    "tan(rad)^2",
    "(m/s)^2",
    "m/rad",
    "m/s^3/sqrt(Hz)",
    "m/s/sqrt(Hz)",
    "s/(1000*PWM)",
    "%m/s",
    "min",
    "us/C",
    "N/(m/s)",
    "Nm/(rad/s)",
    "Nm",
    "N",
}  # PX4 validation/module_schema.yaml


def test_module_yaml_follows_px4_schema_and_generated_defaults():
    doc = hb.load_module_yaml()
    assert doc["module_name"] == "bdq_control"
    seen = set()
    for group in doc["parameters"]:
        assert isinstance(group["group"], str)
        for name, d in group["definitions"].items():
            assert re.fullmatch(r"BDQ_[0-9A-Z_]+", name) and len(name) <= 16, name
            assert name not in seen
            seen.add(name)
            assert d["description"]["short"] and d["description"]["long"].strip(), name
            assert d["type"] in ("int32", "float", "boolean", "enum", "bitmask"), name
            if "unit" in d:
                assert d["unit"] in ALLOWED_UNITS, (name, d["unit"])
            if "min" in d:
                assert d["default"] >= d["min"], name
            if "max" in d:
                assert d["default"] <= d["max"], name
            if d["type"] == "enum":
                assert int(d["default"]) in [int(k) for k in d["values"]], name
    assert {
        "BDQ_ESO_BW",
        "BDQ_FLIP_EN",
        "BDQ_FLIP_ACC",
        "BDQ_FLIP_WFRAC",
        "BDQ_FLIP_LOCK",
        "BDQ_REVERSIBLE",
        "BDQ_ESO_EN",
    } <= seen
    # the defaults are what bdq_params_default gives the generated controller (codegen renders both)
    p = Controller("double").params
    g = {name: d["default"] for group in doc["parameters"] for name, d in group["definitions"].items()}
    assert (g["BDQ_ESO_EN"], g["BDQ_REVERSIBLE"], g["BDQ_FLIP_EN"]) == (
        p.eso_enabled,
        p.reversible,
        p.switching.enabled,
    )
    for name, v in (
        ("BDQ_ESO_BW", p.eso_bandwidth_rad_s),
        ("BDQ_FESO_BW", p.force_eso_bandwidth_rad_s),
        ("BDQ_FLIP_ACC", p.switching.eso_threshold_rad_s2),
        ("BDQ_FLIP_WFRAC", p.switching.motor_speed_fraction),
        ("BDQ_FLIP_LOCK", p.switching.lockout_s),
        ("BDQ_YAW_KP", p.yaw_kp_1_s2),
        ("BDQ_YAW_KD", p.yaw_kd_1_s),
    ):
        assert g[name] == pytest.approx(v), name
    # every parameter is read by the module
    src = (hb.MODULE_DIR / "BdqControl.hpp").read_text()
    for name in seen:
        assert f"px4::params::{name}>" in src, name


def test_module_yaml_mini_parser_agrees_with_pyyaml():
    yaml = pytest.importorskip("yaml")
    path = hb.GENERATED_DIR / "module.yaml"
    ref = yaml.safe_load(path.read_text())
    mine = hb.load_module_yaml(path)

    def norm(x):
        if isinstance(x, dict):
            return {str(k): norm(v) for k, v in x.items()}
        if isinstance(x, list):
            return [norm(v) for v in x]
        return x

    assert norm(mine) == norm(ref)


def test_messages_and_module_layout():
    for name in ("BdqStatus.msg", "BdqCommand.msg"):
        m = hb.parse_msg(hb.MSG_DIR / name)
        assert m.fields[0].name == "timestamp"
        assert all(re.fullmatch(r"[a-z][a-z0-9_]*", f.name) for f in m.fields)
        assert all(re.fullmatch(r"[A-Z][A-Z0-9_]*", c.name) for c in m.consts)
    msg_cmake = (hb.MSG_DIR / "CMakeLists.txt").read_text()
    assert "config_msg_list_external" in msg_cmake and "BdqStatus.msg" in msg_cmake
    src_cmake = (hb.SHIM_DIR / "src" / "CMakeLists.txt").read_text()
    assert "config_module_list_external" in src_cmake and "modules/bdq_control" in src_cmake
    assert "BDQ_GENERATED_DIR" in src_cmake
    mod_cmake = (hb.MODULE_DIR / "CMakeLists.txt").read_text()
    for word in ("px4_add_module", "MAIN bdq_control", "EXTERNAL", "bdq_generated"):
        assert word in mod_cmake
    # the parameters come from the generated folder the C comes from
    assert 'PX4_MODULE_CONFIG_FILES "${BDQ_GENERATED_DIR_ABS}/module.yaml"' in src_cmake
    cpp = (hb.MODULE_DIR / "BdqControl.cpp").read_text() + (hb.MODULE_DIR / "BdqControl.hpp").read_text()
    assert "px4::wq_configurations::rate_ctrl" in cpp and "SubscriptionCallbackWorkItem" in cpp
    assert "math::constrain(dt_raw, BDQ_R(0.000125), BDQ_R(0.02))" in cpp
    # the module converts frames only through frames.hpp
    assert cpp.count('#include "frames.hpp"') == 1
    assert not re.search(r"\bned\b.*=.*-\s*\w+\.z\b", cpp)


ARM = [*toolchain.M7_ARCH, "-O2", *toolchain.NO_FP_CONTRACT, "-ffunction-sections", "-fdata-sections", "-fstack-usage"]
PX4_C_WARNINGS = [
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wdouble-promotion",
    "-Wshadow",
    "-Wfloat-equal",
    "-Wbad-function-cast",
    "-Wmissing-prototypes",
    "-Wstrict-prototypes",
    "-Wnested-externs",
]


def test_module_cross_compiles_for_cortex_m7(libs, tmp_path):
    """The same sources for the Pixhawk 6X core (arm-none-eabi, hard float), with
    -Wframe-larger-than=2048 as px4_add_module sets on NuttX: no double promotion in the float
    build, and a tick's frames (Run + controller step chain) well inside rate_ctrl's stack.
    Skipped without arm-none-eabi-g++ and its libstdc++ headers (Debian:
    gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib)."""
    import shutil
    import subprocess

    if shutil.which("arm-none-eabi-g++") is None:
        pytest.skip("arm-none-eabi-g++ not installed")
    probe = subprocess.run(
        ["arm-none-eabi-g++", "-x", "c++", "-E", "-", "-o", "/dev/null"],
        input="#include <cmath>\n",
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        pytest.skip("arm-none-eabi libstdc++ headers missing (libstdc++-arm-none-eabi-newlib)")
    gen = libs["float"].parent / "gen" / "include"
    stub = tmp_path / "stub"
    stub.mkdir()
    # newlib has no POSIX threads: ModuleBase's host lock only needs the type to compile
    (stub / "pthread.h").write_text(
        "#pragma once\ntypedef int pthread_mutex_t;\n"
        "static inline int pthread_mutex_lock(pthread_mutex_t *m) { (void)m; return 0; }\n"
        "static inline int pthread_mutex_unlock(pthread_mutex_t *m) { (void)m; return 0; }\n"
    )
    frames_by_fn = {}
    for is_float in (1, 0):
        d = tmp_path / f"f{is_float}"
        d.mkdir()
        subprocess.run(
            [
                "arm-none-eabi-g++",
                *ARM,
                *hb.CXX_STRICT,
                "-Wframe-larger-than=2048",
                f"-DBDQ_REAL_IS_FLOAT={is_float}",
                '-DMODULE_NAME="bdq_control"',
                "-I",
                str(stub),
                "-I",
                str(hb.HOST_DIR / "include"),
                "-I",
                str(gen),
                "-I",
                str(hb.MODULE_DIR),
                "-I",
                str(hb.GENERATED_DIR),
                "-c",
                str(hb.MODULE_DIR / "BdqControl.cpp"),
                "-o",
                "m.o",
            ],
            cwd=d,
            check=True,
            capture_output=True,
            text=True,
        )
        for src in sorted(hb.GENERATED_DIR.glob("bdq_*.c")):
            subprocess.run(
                [
                    "arm-none-eabi-gcc",
                    *ARM,
                    "-std=c99",
                    *PX4_C_WARNINGS,
                    "-Wno-bad-function-cast",
                    f"-DBDQ_REAL_IS_FLOAT={is_float}",
                    "-I",
                    str(hb.GENERATED_DIR),
                    "-c",
                    str(src),
                    "-o",
                    f"{src.stem}.o",
                ],
                cwd=d,
                check=True,
                capture_output=True,
                text=True,
            )
        if is_float:
            for su in d.glob("*.su"):
                for line in su.read_text().splitlines():
                    where, size, _ = line.split("\t")
                    frames_by_fn[re.sub(r"^.*?:\d+:\d+:", "", where)] = int(size)
    run = next(v for k, v in frames_by_fn.items() if "BdqControl::Run" in k)
    chain = run + sum(frames_by_fn[f] for f in ("bdq_controller_step", "bdq_att_mpc_solve", "bdq_att_condense"))
    assert chain < 3150 // 2, f"tick stack {chain} B: too close to rate_ctrl's 3150 B"


def test_build_is_cached(libs):
    again = hb.build_host_module("float")
    assert again == libs["float"]


# ------------------------------------------------------------------------------ hardening
FLAG_COMMAND_STALE, FLAG_COMMAND_REJECTED = 2048, 4096
FAULT_PARAMS = 128


def test_param_ranges_in_the_module_are_module_yaml_s():
    """BdqControl.cpp clamps each float parameter to module.yaml's min/max (PX4 does not)."""
    src = (hb.MODULE_DIR / "BdqControl.cpp").read_text()
    common = (REPO / "generated" / "bdq_common.h").read_text()

    def bound(tok: str) -> float:  # a float literal, or a bdq_common.h macro through its _F constant
        if tok.endswith("_F"):
            return float(re.search(rf"#define {tok[:-2]} BDQ_R\(([-0-9.e]+)\)", common).group(1))
        return float(tok.rstrip("f"))

    found = dict(
        (m.group(3), (bound(m.group(1)), bound(m.group(2))))
        for m in re.finditer(
            r"param_in_range\([^,]+,\s*([-0-9.e]+f|BDQ_[A-Z_]+_F),\s*([-0-9.e]+f),.*?PARAM_RANGE (BDQ_[A-Z_]+)",
            src,
            re.S,
        )
    )
    floats = {p.name: p for p in hb.module_params() if p.is_float}
    assert set(found) == set(floats)
    for name, (lo, hi) in found.items():
        assert (lo, hi) == (floats[name].min, floats[name].max), name


@pytest.mark.parametrize("precision", PRECISIONS)
def test_out_of_range_and_nan_parameters_are_clamped(libs, precision):
    """The issue: BDQ_* values of 5000, NaN, -30 were copied unclamped and flown."""
    bad = {
        "BDQ_ESO_BW": 5000.0,
        "BDQ_FESO_BW": float("nan"),
        "BDQ_YAW_KP": -30.0,
        "BDQ_FLIP_ACC": -30.0,
        "BDQ_FLIP_WFRAC": float("nan"),
        "BDQ_FLIP_LOCK": 5000.0,
        "BDQ_YAW_KD": float("inf"),
    }
    m = module(libs, precision, params=bad)
    c = reference(precision, None)
    p = c.params
    f32 = lambda x: float(np.float32(x))  # noqa: E731
    p.eso_bandwidth_rad_s, p.force_eso_bandwidth_rad_s, p.yaw_kp_1_s2 = 100.0, f32(4.0), 0.0
    p.switching.eso_threshold_rad_s2, p.switching.lockout_s = 1.0, 10.0
    p.switching.motor_speed_fraction = f32(0.9) if precision == "float" else 0.9
    p.yaw_kd_1_s = f32(8.0) if precision == "float" else 8.0
    seq = list(hover_sequence(80, seed=9))
    outs = run_pair(m, c, seq, Seen(precision), "clamped params", exact_status=False)
    for o in outs:
        assert np.all(np.isfinite(o[0].motor_cmd_rad_s))
        assert o[0].status in (STEP_OK, STEP_DEGRADED)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_bdq_command_with_nan_axis_is_ignored_and_does_not_stick(libs, precision):
    m = module(libs, precision)
    c = reference(precision, m)
    seen = Seen(precision)
    seq = list(hover_sequence(60, seed=4))
    run_pair(m, c, seq[:20], seen, "before")
    a = m.step(**dict(seq[20], mode_request=1, flip_axis=(math.nan, 0.0)))
    b = c.step(**seen(dict(seq[20], mode_request=-1, flip_axis=(1.0, 0.0))))  # ignored as a whole
    assert_same(a, b, m.w_max, "nan axis")
    assert m.status().flags & FLAG_COMMAND_REJECTED and not a.bad_input & BAD_SP and a.flip == 0
    run_pair(m, c, seq[21:], seen, "after")  # every later tick is clean again
    assert not m.status().flags & FLAG_COMMAND_REJECTED and m.status().step_status == STEP_OK


def test_bdq_command_times_out(libs):
    m = module(libs, "double")
    seq = list(hover_sequence(700, seed=6))
    for kw in seq[:10]:
        m.step(**kw)
    m.publish_mode_request(-1)  # published once, then never again
    for k, kw in enumerate(seq[10:]):
        m.set_time_us(m.t_us + 2000)
        m.publish_pose(kw["q_wxyz"], kw["pos_m"], kw["vel_m_s"])
        m.publish_setpoint(kw["pos_sp_m"], kw["vel_sp_m_s"], kw["yaw_sp_rad"])
        m.publish_gyro(kw["omega_rad_s"])
        assert m.run() == 1
        stale = bool(m.status().flags & FLAG_COMMAND_STALE)
        assert stale == ((k + 1) * 2000 > 1_000_000), k


@pytest.mark.parametrize("precision", PRECISIONS)
def test_trajectory_setpoint_far_outside_the_flight_box_is_held(libs, precision):
    """The issue: a trajectory_setpoint z of 1e37 flew zero thrust with status OK."""
    m = module(libs, precision)
    seq = list(hover_sequence(80, seed=8))
    for kw in seq[:30]:
        m.step(**kw)
    for kw in seq[30:]:
        a = m.step(**dict(kw, pos_sp_m=(0.0, 0.0, 1e37)))
        assert a.status == STEP_DEGRADED and a.bad_input == BAD_SP
        assert 0.8 * 2.3 * 9.81 < a.u_applied[3] < 1.2 * 2.3 * 9.81, a.u_applied  # hover, never zero
