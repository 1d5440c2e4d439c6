"""Rotor model: eq. (3) thrust, motor lag, 3D-mode ESC deadband and zero-crossing hold.

References are the closed forms of the documented model (sim/rotors.py docstring), computed
here independently of the implementation.
"""

import math

import pytest

from codegen.config import load
from sim.rotors import RotorBank, thrust_N
from sim.sim_config import plant_params_from_config

TAU = 0.03
HOLD = 0.02
DEADBAND = 50.0
W_MAX = 1750.0


def params(**kw):
    base = dict(time_constant_s=TAU, esc_zero_hold_s=HOLD, esc_deadband_rad_s=DEADBAND)
    base.update(kw)
    return plant_params_from_config(load(), **base)


def run(bank, cmd, t_end, dt=0.0005):
    """Speeds of rotor 0 sampled after each dt, with the command held."""
    target = bank.command(cmd)
    out = []
    for k in range(round(t_end / dt)):
        bank.advance(target, dt)
        out.append(((k + 1) * dt, bank.speeds[0]))
    return out


def test_thrust_is_signed_with_separate_coefficients():
    assert thrust_N(1000.0, 3e-6, 2e-6) == pytest.approx(3.0)
    assert thrust_N(-1000.0, 3e-6, 2e-6) == pytest.approx(-2.0)
    assert thrust_N(0.0, 3e-6, 2e-6) == 0.0
    bank = RotorBank(params(thrust_coeff_pos_N_s2=3e-6, thrust_coeff_neg_N_s2=2e-6), [1000.0, -1000.0, 500.0, -500.0])
    assert bank.thrusts_N() == pytest.approx((3.0, -2.0, 0.75, -0.5), rel=1e-15)


def test_first_order_lag_from_rest():
    bank = RotorBank(params())
    for t, w in run(bank, [1000.0] * 4, 0.1):
        assert w == pytest.approx(1000.0 * (1.0 - math.exp(-t / TAU)), rel=1e-12, abs=1e-9)


def test_reversal_is_spin_down_then_hold_then_spin_up():
    w0, w1 = 1200.0, 800.0
    t_stop = TAU * math.log(1.0 + w0 / w1)  # lag from +w0 towards -w1 reaches zero here

    def reference(t):
        if t <= t_stop:
            return -w1 + (w0 + w1) * math.exp(-t / TAU)
        if t <= t_stop + HOLD:
            return 0.0
        return -w1 * (1.0 - math.exp(-(t - t_stop - HOLD) / TAU))

    bank = RotorBank(params(), [w0] * 4)
    samples = run(bank, [-w1] * 4, 0.25)
    for t, w in samples:
        assert w == pytest.approx(reference(t), abs=1e-9), t
    # the documented reversal time to 90 % of the new command
    t90 = next(t for t, w in samples if w <= -0.9 * w1)
    assert t90 == pytest.approx(t_stop + HOLD + TAU * math.log(10.0), abs=0.0005)


def test_reversal_is_exact_in_time_whatever_the_step():
    a, b = RotorBank(params(), [900.0] * 4), RotorBank(params(), [900.0] * 4)
    target = a.command([-600.0] * 4)
    for _ in range(100):
        a.advance(target, 0.0021)
    for _ in range(300):
        b.advance(target, 0.0007)
    assert a.speeds[0] == pytest.approx(b.speeds[0], abs=1e-9)
    assert a.speeds[0] < -100.0


def test_hold_ignores_the_command_and_restarts_from_rest():
    bank = RotorBank(params(), [500.0] * 4)
    run(bank, [-500.0] * 4, 0.0300)  # stop after TAU ln 2 = 20.8 ms, then inside the hold
    assert bank.speeds[0] == 0.0 and bank.hold_left_s[0] > 0.0
    # command flips back during the hold: the rotor still rests until the hold is over
    left = bank.hold_left_s[0]
    samples = run(bank, [500.0] * 4, left + 0.03)
    for t, w in samples:
        expect = 0.0 if t <= left else 500.0 * (1.0 - math.exp(-(t - left) / TAU))
        assert w == pytest.approx(expect, abs=1e-9)


def test_zero_hold_reduces_to_the_plain_lag_through_zero():
    bank = RotorBank(params(esc_zero_hold_s=0.0), [700.0] * 4)
    for t, w in run(bank, [-700.0] * 4, 0.1):
        assert w == pytest.approx(-700.0 + 1400.0 * math.exp(-t / TAU), abs=1e-9)


def test_deadband_commands_zero():
    bank = RotorBank(params(), [300.0] * 4)
    assert bank.command([0.9 * DEADBAND, -0.9 * DEADBAND, DEADBAND, -1.1 * DEADBAND]) == [
        0.0,
        0.0,
        DEADBAND,
        -1.1 * DEADBAND,
    ]
    # a command inside the deadband lets the rotor coast down without reversing
    for t, w in run(bank, [-0.5 * DEADBAND] * 4, 0.2):
        assert w == pytest.approx(300.0 * math.exp(-t / TAU), rel=1e-9)
        assert w > 0.0


def test_speed_and_direction_limits():
    bank = RotorBank(params(), [0.0] * 4)
    assert bank.command([2 * W_MAX, -2 * W_MAX, 100.0, -100.0]) == [W_MAX, -W_MAX, 100.0, -100.0]
    samples = run(bank, [2 * W_MAX] * 4, 0.3)
    assert max(w for _, w in samples) <= W_MAX
    assert samples[-1][1] == pytest.approx(W_MAX, rel=1e-4)
    one_way = RotorBank(params(reversible=False), [-300.0, 200.0, 0.0, 0.0])
    assert one_way.speeds[:2] == [0.0, 200.0]
    assert one_way.command([-1000.0, 1000.0, -1.0, 0.0]) == [0.0, 1000.0, 0.0, 0.0]
