"""Issue 10: implausible input, poisoned state, silent QP failure, unclamped parameters.

Each finding of the issue is replayed on the generated C (double and float) and must now give
a flagged input or fault bit, a safe command (finite, |w| <= w_max, thrust near hover, never
zero), no flip, and a status that is OK again within a few clean ticks. The limits come from the
vehicle (codegen/config.py, bdq_common.h); the tests recompute them independently.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim.controller import BAD_INPUT_BITS as BAD
from sim.controller import FAULT_BITS as FAULT
from sim.controller import Controller

W_MAX = 1750.0
MG = 2.3 * 9.81
NOMINAL = dict(
    dt_s=0.002,
    q_wxyz=(1.0, 0.0, 0.0, 0.0),
    omega_rad_s=(0.0, 0.0, 0.0),
    pos_m=(0.0, 0.0, 1.0),
    vel_m_s=(0.0, 0.0, 0.0),
    pos_sp_m=(0.0, 0.0, 1.0),
)
HOVER_SPEED = math.sqrt(MG / 4 / 4.6e-6)
RECOVER_TICKS = 20  # bound on clean ticks to OK after any finding (position tick every 10)


def _ctl(precision="double") -> Controller:
    c = Controller(precision)
    c.params.force_eso_bandwidth_rad_s = 0.0  # frozen inputs: see test_controller_inputs
    for _ in range(50):
        c.step(**NOMINAL)
    return c


def _safe(out, *, thrust=True):
    w = np.asarray(out.motor_cmd_rad_s)
    assert np.all(np.isfinite(w)) and np.all(np.abs(w) <= W_MAX), w
    assert np.all(np.isfinite(out.u_applied))
    if thrust:  # never a zero-thrust command: near the hover collective
        assert 0.5 * MG < out.u_applied[3] < 1.5 * MG, out.u_applied
    assert out.flip == 0, "uncommanded flip"
    # the status and the bits agree: OK exactly when nothing was flagged
    if out.status == 0:
        assert out.bad_input == 0 and out.fault == 0
    elif out.status == 1:
        assert out.bad_input or out.fault
    else:
        assert out.status == 2 and out.bad_input & (BAD["gyro"] | BAD["attitude"])


def _ticks_to_ok(c, limit=RECOVER_TICKS) -> int:
    for k in range(1, limit + 1):
        out = c.step(**NOMINAL)
        _safe(out)
        if out.status == 0:
            # and it stays OK
            for _ in range(30):
                o = c.step(**NOMINAL)
                assert o.status == 0 and o.fault == 0 and o.bad_input == 0, o
            assert np.allclose(o.motor_cmd_rad_s, HOVER_SPEED, rtol=2e-2), o.motor_cmd_rad_s
            return k
    raise AssertionError(f"not OK after {limit} clean ticks")


PREC = ["double", "float"]


# ------------------------------------------------------------------ 1. plausibility of inputs
def test_limits_are_derived_from_the_vehicle(cfg):
    lib = Controller().lib
    # tilt acceleration: two rotors per side, c_t w_max^2 each way, arm 0.1485 m, I_xx 0.083
    h = 2 * 4.6e-6 * 1750.0**2
    assert pytest.approx(2 * 0.14849242404917498 * h / 0.083, rel=1e-12) == lib.BDQ_ANG_ACCEL_MAX_RAD_S2
    # 10 N s at the motor radius 0.21 m about I_min = 0.083
    assert pytest.approx(10.0 * 0.21 / 0.083, rel=1e-9) == lib.BDQ_GYRO_STEP_MAX_RAD_S
    assert pytest.approx(1.2 * 1750.0) == lib.BDQ_MOTOR_SPEED_PLAUSIBLE_RAD_S
    assert pytest.approx(math.radians(2000.0), rel=1e-3) == lib.BDQ_GYRO_RANGE_RAD_S


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize(
    "omega",
    [
        (40.0, 0, 0),
        (0, -40.0, 0),
        (1e200, 0, 0),
        (1e200, -1e197, 0),
        (1e38, 1e38, 0),
        (1e154, 0, 0),
        (1e15, 0, 0),
        (30.0, 0, 0),
    ],
)
def test_implausible_gyro_sample_is_flagged_not_flown(precision, omega):
    c = _ctl(precision)
    if precision == "float" and max(abs(x) for x in omega) > 3e38:
        omega = tuple(3e38 if x > 3e38 else x for x in omega)
    held = c.step(**NOMINAL).motor_cmd_rad_s
    out = c.step(**dict(NOMINAL, omega_rad_s=omega))
    assert out.bad_input & BAD["gyro"] and out.status == 2  # failsafe: last command held
    assert np.array_equal(out.motor_cmd_rad_s, held)
    _safe(out)
    assert _ticks_to_ok(c) == 1
    assert c.c.sw.flip_count == 0


@pytest.mark.parametrize("precision", PREC)
def test_persistent_rate_step_is_accepted_after_one_sample(precision):
    # a real step larger than the impact limit (25 + 101 dt rad/s) persists: flown from the second
    # sample on (a spike does not: previous test)
    c = _ctl(precision)
    c.params.switching.enabled = 0
    w = (28.0, 0.0, 0.0)
    outs = [c.step(**dict(NOMINAL, omega_rad_s=w)) for _ in range(3)]
    assert outs[0].bad_input & BAD["gyro"]
    assert not outs[1].bad_input & BAD["gyro"] and not outs[2].bad_input & BAD["gyro"]
    # a step within the limit is flown at once
    c = _ctl(precision)
    c.params.switching.enabled = 0
    assert not c.step(**dict(NOMINAL, omega_rad_s=(20.0, 0, 0))).bad_input & BAD["gyro"]


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize("speed", [2200.0, 6000.0, 1e5, 1e300, -1e38])
def test_implausible_motor_speed_is_flagged_and_not_used(precision, speed):
    c = _ctl(precision)
    if precision == "float":
        speed = float(np.clip(speed, -3e38, 3e38))
    for _ in range(5):  # even held for several ticks
        out = c.step(**dict(NOMINAL, motor_speed_rad_s=(speed, HOVER_SPEED, HOVER_SPEED, HOVER_SPEED)))
        assert out.bad_input & BAD["motor_speed"] and out.status == 1
        _safe(out)
        assert np.all(np.abs(out.eso_accel_rad_s2) < 1.0)  # the lag model fed the ESO
    assert _ticks_to_ok(c) == 1
    # a plausible measured speed (within 1.2 w_max) is used
    out = c.step(**dict(NOMINAL, motor_speed_rad_s=(HOVER_SPEED,) * 4))
    assert out.bad_input == 0


@pytest.mark.parametrize("precision", PREC)
def test_pose_jump_is_flagged_unless_it_persists(precision):
    c = _ctl(precision)
    out = c.step(**dict(NOMINAL, pos_m=(0.0, 0.0, 30.0)))  # 29 m in 2 ms
    assert out.bad_input & BAD["position"] and out.status == 1
    _safe(out)
    assert _ticks_to_ok(c) == 1
    # an estimator reset (the new position stays): flown from the second sample
    c = _ctl(precision)
    o1 = c.step(**dict(NOMINAL, pos_m=(5.0, 0.0, 1.0)))
    o2 = c.step(**dict(NOMINAL, pos_m=(5.0, 0.0, 1.0)))
    assert o1.bad_input & BAD["position"] and o2.bad_input == 0
    # absurd magnitudes and speeds
    for kw in (dict(pos_m=(0, 0, 1e300)), dict(vel_m_s=(0, 0, 1e6)), dict(vel_m_s=(60.0, 0, 0))):
        c = _ctl(precision)
        kw = {k: tuple(float(np.clip(x, -3e38, 3e38)) for x in v) for k, v in kw.items()}
        out = c.step(**dict(NOMINAL, **kw))
        assert out.bad_input & BAD["position"], kw
        _safe(out)
        assert _ticks_to_ok(c) <= 1


def _quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def test_attitude_limits_are_the_configs(cfg):
    lib = Controller().lib
    assert pytest.approx(math.radians(cfg.control.attitude_noise_deg), rel=1e-12) == lib.BDQ_ATT_NOISE_RAD
    assert lib.BDQ_ATT_RESET_S == cfg.control.attitude_reset_s == 0.02


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize("angle_deg", [15.0, 45.0, 90.0, 180.0])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, -1, 0.5)])
def test_attitude_spike_is_rejected_and_the_propagated_attitude_flown(precision, angle_deg, axis):
    """One sample off by more than noise + rate step x dt (5 + 2.9 deg): BAD_ATTITUDE_JUMP, the
    propagated attitude (level: the rate is zero) is flown, so the command is bit for bit that of
    a twin controller that saw no spike; no flip; OK on the next sample."""
    c, twin = _ctl(precision), _ctl(precision)
    out = c.step(**dict(NOMINAL, q_wxyz=_quat(axis, math.radians(angle_deg))))
    ref = twin.step(**NOMINAL)
    assert out.bad_input == BAD["attitude_jump"] and out.status == 1
    assert out.motor_cmd_rad_s == ref.motor_cmd_rad_s and out.flip == 0
    _safe(out)
    assert _ticks_to_ok(c) == 1
    assert c.c.sw.flip_count == 0


@pytest.mark.parametrize("precision", PREC)
def test_attitude_spike_while_rotating_flies_the_gyro_propagated_attitude(precision):
    """Yawing and rolling at 3 rad/s: the stream is consistent with the gyro (never flagged); a 90
    deg spike is replaced by the last attitude rotated by omega dt, which is the stream's own
    next sample: the command agrees with the twin's that got the true sample."""
    w = (3.0, 0.0, 3.0)
    dq = _quat(w, math.hypot(*w) * 0.002)
    c, twin = _ctl(precision), _ctl(precision)
    c.params.switching.enabled = twin.params.switching.enabled = 0
    q = (1.0, 0.0, 0.0, 0.0)
    for k in range(60):
        q = _qmul(q, dq)
        kw = dict(NOMINAL, q_wxyz=q, omega_rad_s=w)
        ref = twin.step(**kw)
        out = c.step(**(dict(kw, q_wxyz=_qmul(q, _quat((0, 1, 0), math.pi / 2))) if k == 40 else kw))
        assert ref.bad_input & BAD["attitude_jump"] == 0
        assert out.bad_input & BAD["attitude_jump"] == (BAD["attitude_jump"] if k == 40 else 0), k
        np.testing.assert_allclose(
            out.motor_cmd_rad_s, ref.motor_cmd_rad_s, rtol=2e-3 if precision == "float" else 1e-7
        )
        assert out.flip == 0


@pytest.mark.parametrize("precision", PREC)
def test_small_attitude_changes_are_not_jumps(precision):
    c = _ctl(precision)
    for q in ((-1.0, 0.0, 0.0, 0.0), _quat((1, 0, 0), math.radians(4.0)), _quat((0, 0, 1), math.radians(-4.0))):
        out = c.step(**dict(NOMINAL, q_wxyz=q))  # -q is the same attitude; 4 deg is within the noise margin
        assert out.bad_input & BAD["attitude_jump"] == 0, q


@pytest.mark.parametrize("precision", PREC)
def test_attitude_reset_is_taken_within_the_reset_time(precision):
    """A 90 deg yaw reset (the stream stays at the new heading): flagged while the samples have
    agreed among themselves for less than attitude_reset_s = 20 ms, taken on the 11th sample at
    500 Hz; with bdq_input.attitude_reset (PX4: quat_reset_counter) on the first one."""
    lib = Controller().lib
    n_rejected = round(lib.BDQ_ATT_RESET_S / 0.002)
    assert n_rejected == 10
    yawed = dict(NOMINAL, q_wxyz=_quat((0, 0, 1), math.pi / 2))
    c = _ctl(precision)
    outs = [c.step(**yawed) for _ in range(n_rejected + 5)]
    assert [bool(o.bad_input & BAD["attitude_jump"]) for o in outs] == [True] * n_rejected + [False] * 5
    for o in outs:
        _safe(o)
    assert outs[-1].status == 0
    c = _ctl(precision)
    out = c.step(**dict(yawed, attitude_reset=True))
    assert out.bad_input == 0 and out.status == 0
    assert c.step(**yawed).status == 0


@pytest.mark.parametrize("precision", PREC)
def test_inconsistent_attitude_stream_is_taken_when_the_acceleration_bound_admits_it(precision):
    """Samples alternating between +90 and -90 deg roll never agree among themselves; the bound
    noise + step dt + alpha_max T^2 / 2 grows with the time T since the last accepted sample and
    admits one at the first T where it reaches 90 deg (0.17 s here: recomputed from the vehicle)."""
    alpha = 2 * 0.14849242404917498 * 2 * 4.6e-6 * 1750.0**2 / 0.083
    step = 10.0 * 0.21 / 0.083
    first = next(
        k for k in range(1, 1000) if math.radians(5.0) + step * 0.002 + 0.5 * alpha * (k * 0.002) ** 2 >= math.pi / 2
    )
    c = _ctl(precision)
    c.params.switching.enabled = 0
    flags = []
    for k in range(1, first + 3):
        out = c.step(**dict(NOMINAL, q_wxyz=_quat((1, 0, 0), (1 if k % 2 else -1) * math.pi / 2)))
        flags.append(bool(out.bad_input & BAD["attitude_jump"]))
        assert np.all(np.isfinite(out.motor_cmd_rad_s)) and out.flip == 0
    assert flags.index(False) + 1 in (first, first + 1), (flags.index(False) + 1, first)
    assert 80 <= first <= 90


REAL_LOG = Path("/work/shared/real-logs/px4_auav_x21_handheld.ulg")


@pytest.mark.parametrize("precision", PREC)
def test_real_ulog_gives_no_false_rejections(precision):
    """The real PX4 log (69 s handheld, rates to 2.8 rad/s, attitude at ~90 Hz, gyro at 248 Hz)
    replayed through the controller's input handling at the gyro rate, converted NED/FRD ->
    ENU/FLU as the PX4 module does: no sample is flagged bad except the ticks whose dt is beyond
    dt_max (the log's own gaps > 20 ms)."""
    if not REAL_LOG.exists():
        pytest.skip(f"{REAL_LOG} is not on this machine")
    from pyulog import ULog

    from sim import frames

    log = {
        d.name: d.data
        for d in ULog(str(REAL_LOG), ["sensor_combined", "vehicle_attitude", "vehicle_local_position"]).data_list
    }
    g, a, p = log["sensor_combined"], log["vehicle_attitude"], log["vehicle_local_position"]
    tg, ta, tp = g["timestamp"], a["timestamp"], p["timestamp"]
    ia = np.searchsorted(ta, tg, side="right") - 1
    ip = np.searchsorted(tp, tg, side="right") - 1
    c = Controller(precision)
    ticks = flagged = 0
    worst, q_prev = 0.0, None  # an independent measure: the attitude vs the last one propagated by the gyro

    def turn(q, w, t):
        th = np.asarray(w) * t
        n = float(np.linalg.norm(th))
        return q if n == 0 else frames.quat_mul(q, np.concatenate([[math.cos(n / 2)], math.sin(n / 2) * th / n]))

    for k in range(1, len(tg)):
        if ia[k] < 0 or ip[k] < 0:
            continue
        j, i = ia[k], ip[k]
        dt = (tg[k] - tg[k - 1]) * 1e-6
        pos = frames.ned_to_enu([p["x"][i], p["y"][i], p["z"][i]])
        q = frames.quat_frd_ned_to_flu_enu([a[f"q[{n}]"][j] for n in range(4)])
        w = frames.frd_to_flu([g[f"gyro_rad[{n}]"][k] for n in range(3)])
        q_now = turn(q, w, (tg[k] - ta[j]) * 1e-6)
        if q_prev is not None and dt <= 0.02:
            worst = max(worst, 2 * math.acos(min(1.0, abs(float(np.dot(q_now, turn(q_prev, w, dt)))))))
        q_prev = q_now
        out = c.step(
            dt_s=dt,
            q_wxyz=q,
            omega_rad_s=w,
            pos_m=pos,
            vel_m_s=frames.ned_to_enu([p["vx"][i], p["vy"][i], p["vz"][i]]),
            pos_sp_m=pos,
            pose_age_s=(tg[k] - ta[j]) * 1e-6,
        )
        ticks += 1
        expected = BAD["dt"] if dt > 0.02 else 0
        flagged += out.bad_input != 0
        assert out.bad_input == expected, (k, out.bad_input, dt)
    assert ticks > 17000 and flagged == int(np.sum(np.diff(tg[ia >= 0]) > 20000))
    # the real stream disagrees with the gyro by at most ~0.5 deg: a tenth of the 5 deg margin
    assert 0.1 < math.degrees(worst) < 1.0, math.degrees(worst)


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize(
    "sp",
    [
        dict(pos_sp_m=(0, 0, 1e305)),
        dict(pos_sp_m=(0, 0, 1e37)),
        dict(pos_sp_m=(1001.0, 0, 1)),
        dict(vel_sp_m_s=(0, 0, 51.0)),
        dict(yaw_sp_rad=1e30),
    ],
)
def test_setpoint_outside_the_flight_box_is_held(precision, sp):
    c = _ctl(precision)
    if precision == "float":
        sp = {
            k: (
                tuple(float(np.clip(x, -3e38, 3e38)) for x in v)
                if isinstance(v, tuple)
                else float(np.clip(v, -3e38, 3e38))
            )
            for k, v in sp.items()
        }
    for _ in range(40):  # across several position ticks: the held setpoint flies, not zero thrust
        out = c.step(**dict(NOMINAL, **sp))
        assert out.bad_input == BAD["setpoint"] and out.status == 1
        _safe(out)
    assert out.u_tran_N[2] == pytest.approx(MG, rel=0.05)
    assert _ticks_to_ok(c) == 1


@pytest.mark.parametrize("precision", PREC)
def test_bad_flip_axis_does_not_poison_later_ticks_nor_the_position_setpoint(precision):
    c = _ctl(precision)
    out = c.step(**dict(NOMINAL, pos_sp_m=(0.0, 0.0, 1.5), flip_axis=(math.nan, 0.0), mode_request=1))
    assert out.bad_input == BAD["setpoint"] and out.flip == 0 and c.c.sw.mode == 0
    assert c.c.sp.pos_m[2] == pytest.approx(1.5)  # the position part was taken
    out = c.step(**dict(NOMINAL, pos_sp_m=(0.0, 0.0, 1.5)))
    assert out.bad_input == 0 and out.status == 0  # the next tick is clean
    for axis, req in (((1e300, 0.0), 1), ((0.0, 0.0), 5)):
        out = c.step(**dict(NOMINAL, flip_axis=axis, mode_request=req))
        assert out.bad_input == BAD["setpoint"] and out.flip == 0


@pytest.mark.parametrize("precision", PREC)
def test_landed_status_agrees_with_the_bits(precision):
    """A fuzz finding: on the ground (LANDED) the step returned OK with BAD_DT set (its early
    return skipped the status rule). Every flagged input on the ground is DEGRADED now."""
    from sim.controller import GROUND_LANDED, LANDED_YES

    c = Controller(precision)
    ground = dict(NOMINAL, pos_m=(0.0, 0.0, 0.0), pos_sp_m=(0.0, 0.0, 0.0), landed=LANDED_YES)
    for _ in range(10):
        assert c.step(**ground).ground == GROUND_LANDED
    for kw, bit in (
        (dict(dt_s=0.3), BAD["dt"]),
        (dict(motor_speed_rad_s=(1e5, 0.0, 0.0, 0.0)), BAD["motor_speed"]),
        (dict(pos_sp_m=(0.0, 0.0, 1e305)), BAD["setpoint"]),
        (dict(q_wxyz=_quat((1, 0, 0), math.pi / 2)), BAD["attitude_jump"]),
    ):
        out = c.step(**dict(ground, **kw))
        assert out.ground == GROUND_LANDED and out.bad_input == bit and out.status == 1, (kw, out)
        assert c.step(**ground).status == 0


# ------------------------------------------------------------------ 2. no poisoned state
POISON = {
    "eso": (lambda c: c.c.eso.tau_hat_N_m.__setitem__(0, math.nan), "eso"),
    "eso_absurd": (lambda c: c.c.eso.tau_hat_N_m.__setitem__(1, 1e30), "eso"),
    "eso_omega": (lambda c: c.c.eso.omega_hat_rad_s.__setitem__(2, math.inf), "eso"),
    "motor_lag": (lambda c: c.c.tau_act_N_m.__setitem__(0, 1e300), "motor_lag"),
    "thrust_lag": (lambda c: setattr(c.c, "thrust_act_N", math.nan), "motor_lag"),
    "switch": (lambda c: setattr(c.c.sw, "since_flip_s", math.nan), "state"),
    "switch_mode": (lambda c: setattr(c.c.sw, "mode", 7), "state"),
    "u_tran": (lambda c: c.c.u_tran_N.__setitem__(2, math.nan), "state"),
    "command": (lambda c: c.c.motor_cmd_rad_s.__setitem__(1, math.nan), "state"),
    "thrust_nominal_lag": (lambda c: setattr(c.c, "thrust_nom_N", math.inf), "motor_lag"),
    "lift_timer": (lambda c: setattr(c.c.sw, "lift_lost_s", math.nan), "state"),
    "lift_filter": (lambda c: setattr(c.c, "vz_lp_m_s", math.nan), "state"),
    "lift_filter_thrust": (lambda c: setattr(c.c, "thrust_z_lp_N", 1e300), "state"),
    "lift_filter_flag": (lambda c: setattr(c.c, "vz_seen", 5), "state"),
    "ground_state": (lambda c: setattr(c.c, "ground", 7), "state"),
    "ground_timer": (lambda c: setattr(c.c, "ground_s", math.nan), "state"),
    "ground_contact_timer": (lambda c: setattr(c.c, "contact_s", math.nan), "state"),
    "ground_touch_timer": (lambda c: setattr(c.c, "touch_s", -math.inf), "state"),
    "ground_takeoff_altitude": (lambda c: setattr(c.c, "takeoff_z_m", math.nan), "state"),
    "ground_detector_flag": (lambda c: setattr(c.c, "detector_airborne", 3), "state"),
    "compensation": (lambda c: c.c.tau_comp_N_m.__setitem__(0, math.nan), "eso"),
    "compensation_absurd": (lambda c: c.c.tau_comp_N_m.__setitem__(1, -1e30), "eso"),
    "flip_commanded_flag": (lambda c: setattr(c.c, "flip_commanded", 9), "state"),
}


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize("name", sorted(POISON))
def test_poisoned_state_is_reinitialised_and_reported(precision, name):
    poison, bit = POISON[name]
    c = _ctl(precision)
    poison(c)
    out = c.step(**NOMINAL)
    assert out.fault & FAULT[bit] and out.status == 1 and out.bad_input == 0, out
    _safe(out)
    assert _ticks_to_ok(c) <= 2


@pytest.mark.parametrize("precision", PREC)
def test_poisoned_force_eso_is_restarted(precision):
    c = Controller(precision)
    for _ in range(50):
        c.step(**NOMINAL)
    c.c.force_eso.f_hat_N[2] = math.nan
    outs = [c.step(**NOMINAL) for _ in range(10)]  # one position tick among them
    assert any(o.fault & FAULT["force_eso"] for o in outs)
    for o in outs:
        _safe(o)
    assert np.all(np.isfinite(list(c.c.force_eso.f_hat_N)))


@pytest.mark.parametrize("precision", PREC)
def test_gyroscopic_overflow_no_longer_poisons_the_eso(precision):
    # the issue: (1e200, -1e197, 0) overflowed Omega x I Omega to NaN, 50,000 later clean ticks DEGRADED
    c = _ctl(precision)
    big = (1e200, -1e197, 0.0) if precision == "double" else (1e38, 1e38, 0.0)
    c.step(**dict(NOMINAL, omega_rad_s=big))
    outs = [c.step(**NOMINAL) for _ in range(500)]
    assert all(o.status == 0 for o in outs)
    assert np.all(np.isfinite(list(c.c.eso.tau_hat_N_m)))


# ------------------------------------------------------------------ 3. QP failure is a status
@pytest.mark.parametrize("precision", PREC)
def test_position_qp_failure_flies_the_hover_force(precision):
    c = _ctl(precision)
    c.c.pos.lb[2] = math.nan  # the next position solve gets BAD_INPUT (a z bound: x, y are set per solve)
    outs = [c.step(**NOMINAL) for _ in range(10)]
    bad = [o for o in outs if o.fault & FAULT["pos_qp"]]
    assert bad and all(o.status == 1 for o in bad)
    for o in bad:
        _safe(o)
        assert o.u_tran_N[2] == pytest.approx(MG, rel=1e-6)  # hover force, never zero
    assert _ticks_to_ok(c) <= 11  # the next position tick solves again


@pytest.mark.parametrize("precision", PREC)
def test_attitude_qp_failure_keeps_the_last_good_torque(precision):
    c = _ctl(precision)
    c.params.switching.enabled = 0
    # tilt the vehicle so the good torque is not zero
    tilted = dict(NOMINAL, q_wxyz=(math.cos(0.05), math.sin(0.05), 0.0, 0.0))
    good = c.step(**tilted)
    # a table of NaN behind the validation's back: the reference and so the QP data are NaN
    bad_lkt = c.ffi.new("bdq_lkt *")
    bad_lkt.n, bad_lkt.step_s = 10, 0.002
    for k in range(10):
        bad_lkt.tilt_rad[k] = bad_lkt.rate_rad_s[k] = bad_lkt.sin_tilt[k] = bad_lkt.cos_tilt[k] = math.nan
    keep = c.c.lkt
    c.c.lkt = bad_lkt
    out = c.step(**tilted)
    assert out.att_qp_status == 3 and out.fault & FAULT["att_qp"] and out.status == 1
    assert out.u_request[:2] == pytest.approx(good.u_request[:2], rel=1e-5)  # last good torque
    _safe(out)
    c.c.lkt = keep
    assert _ticks_to_ok(c) <= 2


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize("problem", ["att", "pos"])
def test_qp_rejects_non_finite_iterates(precision, problem):
    from sim.controller import Components

    C = Components(precision)
    n = C.dims[problem][3]
    big = 1.7e308 if precision == "double" else 3.4e38
    rng = np.random.default_rng(5)
    statuses = []
    for _ in range(50):  # g near the largest finite number: H z + g overflows to inf - inf = NaN
        A = rng.standard_normal((n, n))
        H = A @ A.T / n + 1e-3 * np.eye(n)
        g = rng.choice([-big, big], n) * rng.uniform(0.5, 1.0, n)
        st, z, _, _ = C.qp_solve(problem, H, g, -np.full(n, big), np.full(n, big))
        assert np.all(np.isfinite(z)), st
        statuses.append(st)
    assert statuses.count(3) >= 45, statuses  # BAD_INPUT, not OPTIMAL with NaN
    st, z, _, _ = C.qp_solve(problem, 2.0 * np.eye(n), -np.ones(n), -np.ones(n), np.ones(n))
    assert st == 0 and np.allclose(z, 0.5, atol=1e-6)  # an ordinary problem still solves


# ------------------------------------------------------------------ 4. gains x steps, parameters
@pytest.mark.parametrize("precision", PREC)
def test_eso_is_stable_for_every_accepted_dt(precision):
    from sim.controller import Components

    C = Components(precision)
    # forward Euler with l dt clamped to 0.25: bounded for any l and dt (unclamped, l dt > 2 diverges)
    for l in (30.0, 600.0, 2000.0):
        for dt in (0.0005, 0.002, 0.02, 1.0):
            n = 400
            omega = [(0.1 * math.sin(0.3 * k), 0.0, 0.0) for k in range(n)]
            tau, _ = C.eso_run(omega, [(0.0, 0.0, 0.0)] * n, dt, l)
            assert np.all(np.isfinite(tau)) and np.max(np.abs(tau)) < 10.0, (l, dt)


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize("dt", [4e-320, 1e-300, 1e-45, 1e-30])
def test_eso_gain_stays_finite_for_a_subnormal_dt(precision, dt):
    """A fuzz finding: dt = 3.9e-320 made l_max = 0.25 / dt infinite, l = 1e200 then gave l^2 = inf
    and inf x 0 = NaN in both ESOs at zero error. The gain is also capped absolutely now."""
    from sim.controller import Components

    C = Components(precision)
    if precision == "float":
        dt = max(dt, 1.4e-45)
    for l in (1e200, 3e38, 1e30, 2000.0):
        n = 50
        tau, _ = C.eso_run([(0.0, 0.0, 0.0)] * n, [(0.0, 0.0, 0.0)] * n, dt, l)
        assert np.all(np.isfinite(tau)) and np.all(np.asarray(tau) == 0.0), (l, dt)
        w = [(1.0, -2.0, 0.5)] * n  # a bounded error: the estimate moves, and stays finite
        tau, _ = C.eso_run(w, [(0.0, 0.0, 0.0)] * n, dt, l)
        assert np.all(np.isfinite(tau)), (l, dt)


@pytest.mark.parametrize("precision", PREC)
@pytest.mark.parametrize(
    "field, value, clamped",
    [
        ("eso_bandwidth_rad_s", 600.0, 125.0),
        ("eso_bandwidth_rad_s", 5000.0, 125.0),
        ("eso_bandwidth_rad_s", math.nan, 30.0),
        ("eso_bandwidth_rad_s", -30.0, 0.1),
        ("force_eso_bandwidth_rad_s", 50.0, 12.5),
        ("force_eso_bandwidth_rad_s", math.nan, 4.0),
        ("yaw_kp_1_s2", math.nan, 16.0),
        ("yaw_kd_1_s", -30.0, 0.0),
    ],
)
def test_params_are_clamped_and_reported(precision, field, value, clamped):
    c = _ctl(precision)
    setattr(c.params, field, value)
    out = c.step(**NOMINAL)
    assert out.fault & FAULT["params"] and out.status == 1
    _safe(out)
    assert getattr(c.params, field) == pytest.approx(clamped, rel=1e-6)
    assert _ticks_to_ok(c) == 1


@pytest.mark.parametrize("precision", PREC)
def test_switching_params_are_clamped(precision):
    c = _ctl(precision)
    c.params.switching.eso_threshold_rad_s2 = -30.0  # would flip on any estimate
    c.params.switching.motor_speed_fraction = math.nan
    c.params.switching.lockout_s = 5000.0
    out = c.step(**NOMINAL)
    assert out.fault & FAULT["params"] and out.flip == 0
    assert c.params.switching.motor_speed_fraction == pytest.approx(0.9)
    assert c.params.switching.lockout_s == 100.0
    assert _ticks_to_ok(c) == 1


@pytest.mark.parametrize("precision", PREC)
def test_long_external_position_period_does_not_destabilise_the_force_eso(precision):
    c = Controller(precision)
    c.params.position_external = 1
    for _ in range(20):
        c.step(**NOMINAL)
    c.lib.bdq_controller_position_update(c.c, c._in)
    for gap_ticks in (150, 500, 5000):  # 0.3 s, 1 s, 10 s without a position tick
        for _ in range(gap_ticks):
            out = c.step(**NOMINAL)
        assert c.c.since_pos_s == pytest.approx(gap_ticks * 0.002, rel=1e-2)
        st = c.lib.bdq_controller_position_update(c.c, c._in)
        assert st == 0
        assert np.all(np.isfinite(list(c.c.force_eso.f_hat_N)))
        assert np.all(np.abs(list(c.c.force_eso.f_hat_N)) < 5.0)
        out = c.step(**NOMINAL)
        _safe(out)


def test_set_lkt_rejects_bad_tables(C):
    from sim.controller import Controller as Ctl

    c = Ctl()
    st, _, t = C.lkt_generate(34.0, 0.002, 0.002)
    assert st == 0
    c.set_lkt(t)  # a good one is taken
    for k, field, v in (
        (5, "tilt_rad", math.nan),
        (5, "rate_rad_s", math.nan),
        (5, "sin_tilt", math.inf),
        (3, "tilt_rad", 3.5),
        (7, "rate_rad_s", 20.0),
        (8, "tilt_rad", 3.0),
    ):
        st, _, t = C.lkt_generate(34.0, 0.002, 0.002)
        getattr(t, field)[k] = v
        with pytest.raises(ValueError):
            c.set_lkt(t)
    st, _, t = C.lkt_generate(8000.0, 0.002, 0.002)  # peaks at 158 rad/s: beyond half the gyro range
    assert st == 0
    with pytest.raises(ValueError):
        c.set_lkt(t)
    st, _, t = C.lkt_generate(34.0, 0.002, 0.001)  # a valid table of another step
    assert st == 0
    with pytest.raises(ValueError):
        c.set_lkt(t)


def test_lkt_generate_rejects_steps_outside_the_validated_range(C, cfg):
    _, _, t = C.lkt_generate(cfg.lkt.r_rad_s2, cfg.lkt.h0_s, cfg.lkt.step_s)
    for r, h0, step in (
        (34.0, 0.5, 0.5),
        (34.0, 0.03, 0.021),
        (34.0, 0.002, 1e-6),
        (1e5, 0.002, 0.002),
        (0.01, 0.002, 0.002),
        (34.0, 2.0, 0.002),
    ):
        assert C.lib.bdq_lkt_generate(t, r, h0, step) != 0, (r, h0, step)
    assert C.lib.bdq_lkt_generate(t, 34.0, 0.02, 0.02) == 0  # the range's edge


# ------------------------------------------------------------------ closed loop
def test_closed_loop_spikes_do_not_flip_or_crash(monkeypatch):
    """Hover in the simulation with the issue's inputs injected for one tick each."""
    from sim import controller as ctl_mod
    from sim import run as R

    orig = ctl_mod.Controller.step
    events = {
        300: dict(omega_rad_s=(40.0, 0.0, 0.0)),
        400: dict(omega_rad_s=(1e200, -1e197, 0.0)),
        500: dict(motor_speed_rad_s=(6000.0, 1000.0, 1000.0, 1000.0)),
        600: dict(motor_speed_rad_s=(1e300,) * 4),
        700: dict(pos_sp_m=(0.0, 0.0, 1e305)),
        800: dict(flip_axis=(math.nan, 0.0), mode_request=1),
        900: dict(q_wxyz=_quat((1, 0, 0), math.pi / 2)),  # a 90 deg attitude spike
        1000: dict(q_wxyz=_quat((0, 1, 0), math.pi)),  # and a 180 deg one
    }
    seen = {"n": 0, "status": []}

    def step(self, **kw):
        k = seen["n"]
        seen["n"] += 1
        kw = dict(kw, **events.get(k, {}))
        out = orig(self, **kw)
        seen["status"].append((k, out.status, out.bad_input, out.fault, out.flip))
        return out

    monkeypatch.setattr(ctl_mod.Controller, "step", step)
    res = R.run("hover", "proposed", duration_s=2.5, tick_loop="python")  # the inputs go through step
    assert res.metrics["crashed"] is False
    assert not any(f for *_, f in seen["status"])  # no flip at all
    flagged = {k for k, st, b, f, _ in seen["status"] if b or f}
    assert set(events) <= flagged
    # OK again right after each event (the startup ticks before the first gyro sample aside)
    late = [(k, st) for k, st, *_ in seen["status"] if k > 250 and k - 1 not in events and k not in events]
    assert all(st == 0 for _, st in late), [x for x in late if x[1]][:5]
