"""The disturbance the attitude MPC compensates (docs/design.md §10, "The disturbance the MPC
compensates").

The ESO's estimate tau_hat (bandwidth 30 rad/s) also answers unmodelled actuation: motors slower
than modelled, the ESC's rest before a reversal. Fed back at once it drove an attitude limit cycle
through the rotor reversals on such plants once the desired axis could lead the body by more than
9.3 deg. The MPC therefore compensates tau_hat through a first-order low-pass
(eso.compensation_time_constant_s), tau_hat itself above eso.compensation_fast_tilt_deg of tilt
error and within switching.lockout_s of a commanded flip; the switching rules use tau_hat as it is.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config
from sim.controller import Controller

DT = 0.002
SP = (0.0, 0.0, 5.0)


def _step(c, omega, q=(1.0, 0.0, 0.0, 0.0), **kw):
    return c.step(dt_s=DT, q_wxyz=q, omega_rad_s=omega, pos_m=SP, vel_m_s=(0.0, 0.0, 0.0), pos_sp_m=SP, **kw)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_compensation_is_tau_hat_through_a_first_order_lag(precision):
    """A roll rate ramping up at 20 rad/s^2 that the commanded torque does not explain: the ESO
    estimates a disturbance; the compensation follows it as comp += dt / (T + dt) (tau_hat - comp),
    recomputed here from the estimates the controller logged."""
    cfg = config.load()
    T = cfg.eso.compensation_time_constant_s
    assert T == 0.15
    c = Controller(precision)
    c.params.force_eso_bandwidth_rad_s = 0.0
    c.params.switching.enabled = 0  # (the estimate would flip it)
    for _ in range(20):
        _step(c, (0.0, 0.0, 0.0))
    comp = np.array(list(c.c.tau_comp_N_m))
    tol = 1e-12 if precision == "double" else 2e-6
    errs, seen = [], []
    for k in range(150):
        _step(c, (20.0 * DT * k, 0.0, 0.0))
        tau_hat = np.array(list(c.c.eso.tau_hat_N_m))
        assert math.degrees(c.c.tilt_error_rad) < cfg.eso.compensation_fast_tilt_deg
        comp = comp + DT / (T + DT) * (tau_hat - comp)
        errs.append(float(np.max(np.abs(np.array(list(c.c.tau_comp_N_m)) - comp))))
        seen.append(abs(tau_hat[0]))
    assert max(seen) > 0.5  # a real estimate, N m
    assert max(errs) <= tol * max(1.0, max(seen))
    # the lag is what it says: well behind the estimate after 0.1 s of a ramp
    assert abs(c.c.tau_comp_N_m[0]) < 0.8 * abs(c.c.eso.tau_hat_N_m[0])


def test_above_the_fast_tilt_the_compensation_is_the_estimate():
    """The body upright with the reversed mode's target (no flip command: not the flip window),
    180 deg of tilt error: the compensation is the estimate itself, tick by tick."""
    c = Controller()
    c.params.force_eso_bandwidth_rad_s = 0.0
    c.params.switching.enabled = 0
    for _ in range(20):
        _step(c, (0.0, 0.0, 0.0))
    c.c.sw.mode = 1
    assert c.c.flip_commanded == 0
    for k in range(60):
        _step(c, (10.0 * DT * k, 0.0, 0.0))
        assert math.degrees(c.c.tilt_error_rad) > 30.0
        np.testing.assert_array_equal(np.array(list(c.c.tau_comp_N_m)), np.array(list(c.c.eso.tau_hat_N_m)))
    assert abs(c.c.eso.tau_hat_N_m[0]) > 0.1


def test_a_commanded_flip_has_its_own_lateral_bound_for_the_lockout():
    """Within switching.lockout_s of a commanded flip the position box is +-m 4 m/s^2 laterally
    (position_mpc.flip_accel_max_body_xy_m_s2: at 8 the heavy and H-frame vehicles' flips overshot
    2.07 / 2.54 %), outside it +-m 8 m/s^2; a disturbance flip keeps the hit's 8."""
    cfg = config.load()
    m = cfg.vehicle.mass_kg
    c = Controller()
    for _ in range(20):
        _step(c, (0.0, 0.0, 0.0))

    def xy_bounds():
        lb, ub = np.array(list(c.c.pos.lb)), np.array(list(c.c.pos.ub))
        return float(np.max(ub.reshape(-1, 3)[:, :2])), float(np.min(lb.reshape(-1, 3)[:, :2]))

    assert xy_bounds() == pytest.approx((8.0 * m, -8.0 * m))
    out = _step(c, (0.0, 0.0, 0.0), mode_request=1)
    assert out.flip == 1
    for _ in range(int(0.9 * cfg.switching.lockout_s / DT)):
        _step(c, (0.0, 0.0, 0.0), mode_request=1)
    assert xy_bounds() == pytest.approx((4.0 * m, -4.0 * m))
    for _ in range(int(0.2 * cfg.switching.lockout_s / DT)):
        _step(c, (0.0, 0.0, 0.0), mode_request=1)
    assert xy_bounds() == pytest.approx((8.0 * m, -8.0 * m))


# the mismatch sweep's draw 87 at inertia x 1.25 (sweeps/mismatch.toml): 46 ms motors, a 49 ms ESC
# rest before each reversal, c_t- 24 % weak, wind 1.8 m/s with 1.3 m/s gusts
DRAW_87 = {
    "plant.esc_deadband_rad_s": "88.5352387813193",
    "plant.esc_zero_hold_s": "0.04877361897144977",
    "plant.inertia_kg_m2": "[[0.10375, 0.0, 0.0], [0.0, 0.10375, 0.0], [0.0, 0.0, 0.125]]",
    "plant.mass_kg": "2.292113256075529",
    "plant.thrust_coeff_neg_N_s2": "3.49232440938075e-06",
    "plant.thrust_coeff_pos_N_s2": "4.715863688537968e-06",
    "plant.time_constant_s": "0.04600505701132049",
    "sensors.gyro_noise_density_rad_s_sqrt_hz": "0.0002026999060643997",
    "sensors.mocap_latency_s": "0.006353549254066182",
    "wind.direction_deg": "166.1756434139636",
    "wind.gust_amplitude_m_s": "1.2819485718471118",
    "wind.speed_m_s": "1.7853172027959467",
}


def test_a_plant_with_slow_motors_and_esc_rests_recovers_with_the_filter_and_crashes_without(tmp_path):
    """The paper's 1 m hit on that plant: with the estimate compensated at once (time constant 0)
    the attitude limit-cycles through the reversals, the collective goes with it and the vehicle
    falls the 5 m; low-passed (the shipped 0.15 s) it recovers upright."""
    from sim.run import run

    shipped = run("impact", "proposed", seed=1, overrides=DRAW_87).metrics
    assert not shipped["crashed"] and shipped["recovered"] and shipped["recovery_time_s"] < 1.0
    text = (config.DEFAULT_CONFIG).read_text()
    assert "compensation_time_constant_s = 0.15" in text
    cfg0 = tmp_path / "no_filter.toml"
    cfg0.write_text(text.replace("compensation_time_constant_s = 0.15", "compensation_time_constant_s = 0.0", 1))
    at_once = run("impact", "proposed", seed=1, overrides=DRAW_87, config_path=cfg0).metrics
    assert at_once["crashed"]
