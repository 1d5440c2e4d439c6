"""Bad input to the step never yields a NaN or out-of-range motor command; the step says which
input was bad and what it did (bdq_controller.h)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.controller import BAD_INPUT_BITS, Controller

W_MAX = 1750.0
NOMINAL = dict(
    dt_s=0.002,
    q_wxyz=(1.0, 0.0, 0.0, 0.0),
    omega_rad_s=(0.0, 0.0, 0.0),
    pos_m=(0.0, 0.0, 1.0),
    vel_m_s=(0.0, 0.0, 0.0),
    pos_sp_m=(0.0, 0.0, 1.0),
)


def _warm(c: Controller, n=50):
    for _ in range(n):
        out = c.step(**NOMINAL)
    return out


def _assert_safe(out):
    w = out.motor_cmd_rad_s
    assert np.all(np.isfinite(w)) and np.all(np.abs(w) <= W_MAX)
    assert np.all(np.isfinite(out.u_applied))


def test_nominal_hover_is_ok():
    c = Controller()
    # the inputs here are frozen (no plant closes the loop): the force ESO would read the
    # start-up thrust transient as an external force forever, so it is off for this check
    c.params.force_eso_bandwidth_rad_s = 0.0
    out = _warm(c, 200)
    assert out.status == 0 and out.bad_input == 0
    # hover: every motor at sqrt(m g / 4 / c_t)
    assert np.allclose(out.motor_cmd_rad_s, math.sqrt(2.3 * 9.81 / 4 / 4.6e-6), rtol=1e-3)


FIELDS = {
    "dt_s": ("dt", [math.nan, math.inf, -1.0, 0.0, 1.0]),
    "q_wxyz": ("attitude", [(math.nan, 0, 0, 0), (1, math.inf, 0, 0), (2.0, 0, 0, 0), (0, 0, 0, 0)]),
    "omega_rad_s": ("gyro", [(math.nan, 0, 0), (0, -math.inf, 0)]),
    "pos_m": ("position", [(math.nan, 0, 1), (0, math.inf, 1)]),
    "vel_m_s": ("position", [(0, 0, math.nan)]),
    "pos_sp_m": ("setpoint", [(math.nan, 0, 1)]),
    "vel_sp_m_s": ("setpoint", [(0, math.inf, 0)]),
    "yaw_sp_rad": ("setpoint", [math.nan]),
    "gyro_age_s": ("gyro", [1.0, math.nan, -1.0]),
    "pose_age_s": ("attitude", [5.0, math.nan]),
    "motor_speed_rad_s": ("motor_speed", [(math.nan, 0, 0, 0)]),
}


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_bad_field(field):
    bit_name, values = FIELDS[field]
    for v in values:
        c = Controller()
        _warm(c)
        kw = dict(NOMINAL)
        kw[field] = v
        out = c.step(**kw)
        _assert_safe(out)
        assert out.bad_input & BAD_INPUT_BITS[bit_name], (field, v, out.bad_input)
        if bit_name in ("gyro", "attitude"):
            assert out.status == 2  # failsafe
        else:
            assert out.status == 1  # degraded, handled
        # and recovers when the input is good again
        out = c.step(**NOMINAL)
        assert out.bad_input == 0 and out.status == 0


def test_failsafe_holds_then_descends():
    c = Controller()
    held = _warm(c).motor_cmd_rad_s
    bad = dict(NOMINAL, omega_rad_s=(math.nan, 0, 0))
    outs = [c.step(**bad) for _ in range(200)]  # 0.4 s
    hold_ticks = int(round(0.1 / 0.002))
    for o in outs[: hold_ticks - 1]:
        assert np.array_equal(o.motor_cmd_rad_s, held)
    last = outs[-1]
    _assert_safe(last)
    assert last.u_applied[3] == pytest.approx(0.8 * 2.3 * 9.81, rel=1e-9)  # zero torque, 80 % weight
    assert np.allclose(last.u_applied[:3], 0, atol=1e-9)


def test_stale_pose_keeps_attitude_loop():
    c = Controller()
    _warm(c)
    out = c.step(**dict(NOMINAL, pose_age_s=0.05, gyro_age_s=0.001))
    assert out.status == 0
    out = c.step(**dict(NOMINAL, pos_m=(math.nan,) * 3))
    assert out.status == 1 and out.bad_input == BAD_INPUT_BITS["position"]
    _assert_safe(out)


def test_non_unit_quaternion_is_normalised_within_tolerance():
    c = Controller()
    _warm(c)
    out = c.step(**dict(NOMINAL, q_wxyz=(1.02, 0.0, 0.0, 0.0)))
    assert out.status == 0
    _assert_safe(out)


def test_random_garbage_never_nan():
    rng = np.random.default_rng(0)
    specials = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0]
    c = Controller()
    _warm(c)
    for _ in range(2000):
        kw = dict(NOMINAL)
        f = rng.choice(sorted(FIELDS))
        defaults = {
            "vel_sp_m_s": (0.0, 0.0, 0.0),
            "yaw_sp_rad": 0.0,
            "gyro_age_s": 0.0,
            "pose_age_s": 0.0,
            "motor_speed_rad_s": (1000.0,) * 4,
        }
        base = kw.get(f, defaults.get(f))
        if isinstance(base, tuple):
            v = list(base)
            v[rng.integers(len(v))] = rng.choice(specials)
            kw[f] = tuple(v)
        else:
            kw[f] = rng.choice(specials)
        _assert_safe(c.step(**kw))
