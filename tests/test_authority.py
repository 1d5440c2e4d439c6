"""Vehicle-relative limits and the authority switching rule, against independent references:
the torque envelope and the directional torque against LPs over the rotor thrusts (scipy), the
authority condition against its closed form, the window against single absurd samples."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from codegen import config

ROOT = Path(__file__).resolve().parent.parent
VEHICLES = ("paper", "fpv_3d", "heavy", "hframe")


def _rotor_lp(cfg, c_obj, T=None, fix_other=None):
    """max c_obj . (tau_x, tau_y) over rotor thrusts h in [-h_neg, h_pos] with tau_z = 0
    (and T, the collective, fixed if given; the other tilt axis fixed if given)."""
    M = cfg.allocation_matrix()
    bounds = [(-cfg.max_thrust_neg_N(), cfg.max_thrust_pos_N())] * 4
    A_eq, b_eq = [M[2]], [0.0]
    if T is not None:
        A_eq.append(M[3])
        b_eq.append(T)
    if fix_other is not None:
        A_eq.append(M[fix_other[0]])
        b_eq.append(fix_other[1])
    c = -(c_obj[0] * M[0] + c_obj[1] * M[1])
    r = linprog(c, A_eq=np.array(A_eq), b_eq=np.array(b_eq), bounds=bounds, method="highs")
    assert r.status == 0
    return -r.fun


@pytest.mark.parametrize("name", VEHICLES)
def test_torque_envelope_is_the_rotor_lp(name):
    cfg = config.load(ROOT / "configs" / f"{name}.toml")
    env = cfg.tilt_torque_envelope_N_m()
    for ax in range(2):
        e = np.eye(2)[ax]
        up, down = _rotor_lp(cfg, e), _rotor_lp(cfg, -e)
        assert env[ax] == pytest.approx(min(up, down), rel=1e-9)
    # the paper vehicle: 4 x 0.1485 m x 14.09 N = 8.37 N m (the issue's ~8.4, not the old 4)
    if name == "paper":
        assert env[0] == pytest.approx(8.3675, abs=1e-3)
    # asymmetric 3D props: the envelope is set by the weaker reverse thrust on half the rotors
    if name == "fpv_3d":
        d = abs(cfg.vehicle.motor_positions_m[0][1])
        assert env[0] == pytest.approx(2 * d * (cfg.max_thrust_pos_N() + cfg.max_thrust_neg_N()), rel=1e-9)


@pytest.mark.parametrize("name", VEHICLES)
def test_derived_limits_follow_the_vehicle(name):
    cfg = config.load(ROOT / "configs" / f"{name}.toml")
    lo, hi = cfg.position_force_bounds_N()
    assert hi[2] == pytest.approx(4 * cfg.position_mpc.collective_fraction * cfg.max_thrust_pos_N())
    assert lo[2] == pytest.approx(-4 * cfg.position_mpc.collective_fraction * cfg.max_thrust_neg_N())
    J = cfg.vehicle.inertia
    assert cfg.tilt_accel_authority_rad_s2() == pytest.approx(min(cfg.tilt_torque_envelope_N_m() / np.diag(J)[:2]))


def test_paper_rule_threshold_is_the_papers_60(cfg):
    assert cfg.eso_threshold_rad_s2() == pytest.approx(60.0, abs=0.1)


def test_input_weights_are_inertia_relative():
    """Same weights on two vehicles whose inertia differs by k: the torque weight scales 1/k^2,
    so the condensed attitude QP in angular-acceleration units is the same."""
    from codegen import ocp

    a = config.load(ROOT / "configs" / "paper.toml")
    b = config.load(ROOT / "configs" / "fpv_3d.toml")
    for c in (a, b):
        o = ocp.attitude_ocp(c)
        _, _, _, _, R, _, _ = o.stage_matrices()(np.zeros(5), np.zeros(8))
        R = np.array(R)
        J = c.vehicle.inertia
        assert R[0, 0] == pytest.approx(2 * c.attitude_mpc.r_accel[0] / J[0, 0] ** 2)


@pytest.mark.parametrize("T", [0.0, 10.0, 22.563, 40.0, 56.35, 80.0])
@pytest.mark.parametrize("deg", [0.0, 30.0, 45.0, 90.0, 135.0, 200.0, 315.0])
def test_tilt_max_along_is_the_rotor_lp(C, cfg, T, deg):
    """bdq_alloc_tilt_max_along: the largest lambda with lambda * dir given by the rotors at the
    collective (clamped to what they can give), yaw zero: an LP with the orthogonal torque 0."""
    u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
    lam = C.tilt_max_along(u, T)
    T_max = 4 * cfg.max_thrust_pos_N()
    Tc = min(T, T_max)
    M = cfg.allocation_matrix()
    # maximise lambda: variables (h1..h4, lambda); M[0:2] h = lambda u, M[2] h = 0, M[3] h = T
    A_eq = np.zeros((4, 5))
    b_eq = np.zeros(4)
    A_eq[0, :4], A_eq[0, 4] = M[0], -u[0]
    A_eq[1, :4], A_eq[1, 4] = M[1], -u[1]
    A_eq[2, :4] = M[2]
    A_eq[3, :4], b_eq[3] = M[3], Tc
    bounds = [(-cfg.max_thrust_neg_N(), cfg.max_thrust_pos_N())] * 4 + [(0, None)]
    r = linprog(np.r_[0, 0, 0, 0, -1.0], A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    ref = -r.fun if r.status == 0 else 0.0
    assert lam == pytest.approx(ref, rel=1e-9, abs=1e-9)
    if deg == 45.0 and T == 0.0:  # quad-X: the diagonal gets 1/sqrt(2) of the on-axis envelope
        assert lam == pytest.approx(cfg.tilt_torque_envelope_N_m()[0] / math.sqrt(2), rel=1e-9)


def _closed_form(frac, limit, d, tau_av, J, tilt, rate):
    dn = float(np.hypot(*d))
    if rate <= 0 or dn == 0:
        return False
    Jd = (d[0] ** 2 * J[0] + d[1] ** 2 * J[1]) / dn**2
    a = (frac * tau_av - dn) / Jd
    return a <= 0 or tilt + rate**2 / (2 * a) > limit


def test_authority_condition_is_the_closed_form(C):
    rng = np.random.default_rng(3)
    J = (0.083, 0.09)
    for _ in range(3000):
        frac, limit = rng.uniform(0.3, 1.0), rng.uniform(0.3, 3.0)
        p = C.switch_params(rule="authority", authority_fraction=frac, tilt_limit_rad=limit)
        d = rng.normal(0, 4, 2)
        tau_av, tilt, rate = rng.uniform(0, 10), rng.uniform(0, 3), rng.normal(0, 5)
        got = C.switch_authority(p, d, tau_av, J, tilt, rate)
        ref = _closed_form(frac, limit, d, tau_av, J, tilt, rate)
        # skip the measure-zero boundary
        dn = float(np.hypot(*d))
        Jd = (d[0] ** 2 * J[0] + d[1] ** 2 * J[1]) / dn**2
        a = (frac * tau_av - dn) / Jd
        if a > 0 and abs(tilt + rate**2 / (2 * a) - limit) < 1e-9:
            continue
        assert got == ref
    # a disturbance exactly at the available torque leaves no deceleration: lost while tilting
    p = C.switch_params(rule="authority", authority_fraction=1.0)
    assert C.switch_authority(p, (5.0, 0.0), 5.0, J, 0.1, 0.01)
    assert not C.switch_authority(p, (5.0, 0.0), 5.0, J, 0.1, -0.01)  # returning: not lost
    for bad in (math.nan, math.inf):
        assert not C.switch_authority(p, (bad, 0.0), 5.0, J, 0.1, 1.0)
        assert not C.switch_authority(p, (1.0, 0.0), 5.0, J, bad, 1.0)


def test_authority_rule_needs_the_window_not_a_sample(C):
    dt = 0.002
    p = C.switch_params(rule="authority", window_s=0.019, lockout=0.0)
    sw = C.new_switch()
    # one absurd tick of lost authority (or an ESO spike) among normal ones never flips
    for k in range(200):
        lost = k == 50
        acc = (1e6, 0, 0) if k == 50 else (1.0, 0, 0)
        assert C.switch_update(sw, p, acc, 1750.0, dt=dt, authority_lost=lost)[0] == 0
    # the condition held without a break for the window flips, in the disturbance's direction
    causes = [C.switch_update(sw, p, (0.0, -30.0, 0), 100.0, dt=dt, authority_lost=True) for _ in range(12)]
    first = next(i for i, (c, _) in enumerate(causes) if c == 2)
    assert first == 9  # the 10th tick in a row: 10 x 2 ms >= 19 ms > 9 x 2 ms
    assert np.allclose(causes[first][1], [-1.0, 0.0])
    # the paper rule ignores the authority signal
    q = C.switch_params(rule="paper")
    sw = C.new_switch()
    assert all(C.switch_update(sw, q, (1.0, 0, 0), 100.0, dt=dt, authority_lost=True)[0] == 0 for _ in range(100))


def test_configs_pick_the_rule(cfg):
    from sim.controller import Controller

    c = Controller()
    assert c.params.switching.rule == (1 if cfg.switching.rule == "authority" else 0)
    assert c.params.switching.eso_threshold_rad_s2 == pytest.approx(cfg.eso_threshold_rad_s2())
    assert c.config_sha256 == cfg.hash()


@pytest.mark.parametrize("reversible", [True, False])
@pytest.mark.parametrize("deg", [0.0, 20.0, 45.0, 90.0, 160.0, 250.0])
def test_tilt_max_along_any_collective_is_the_rotor_lp(C, cfg, reversible, deg):
    """Maximised over the collective too (what tilt priority can take): the LP with T free;
    one-way rotors (the run-time ablation) get theirs at half the collective range."""
    u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
    M = cfg.allocation_matrix()
    A_eq = np.zeros((3, 5))
    A_eq[0, :4], A_eq[0, 4] = M[0], -u[0]
    A_eq[1, :4], A_eq[1, 4] = M[1], -u[1]
    A_eq[2, :4] = M[2]
    lo = -cfg.max_thrust_neg_N() if reversible else 0.0
    bounds = [(lo, cfg.max_thrust_pos_N())] * 4 + [(0, None)]
    r = linprog(np.r_[0, 0, 0, 0, -1.0], A_eq=A_eq, b_eq=np.zeros(3), bounds=bounds, method="highs")
    assert r.status == 0
    assert C.tilt_max_along(u, None, reversible) == pytest.approx(-r.fun, rel=1e-9)


def test_lift_condition_is_the_closed_form(C):
    """Lost when sinking and the stopping distance v^2 / (2 a) passes the limit (or a <= 0)."""
    rng = np.random.default_rng(5)
    for _ in range(3000):
        limit = rng.uniform(0.1, 5.0)
        p = C.switch_params(rule="authority", sink_limit_m=limit)
        v, a = rng.normal(0, 3), rng.normal(0, 6)
        ref = v < 0 and (a <= 0 or v * v / (2 * a) > limit)
        if a > 0 and abs(v * v / (2 * a) - limit) < 1e-9:
            continue
        assert C.switch_lift_lost(p, v, a) == ref
    p = C.switch_params(rule="authority", sink_limit_m=1.0)
    assert C.switch_lift_lost(p, -2.0, 1.9) and not C.switch_lift_lost(p, -2.0, 2.1)  # 4 / (2 a) vs 1 m
    assert not C.switch_lift_lost(p, 0.5, -5.0)  # climbing: never lost
    for bad in (math.nan, math.inf, -math.inf):
        assert not C.switch_lift_lost(p, bad, -1.0)
        assert not C.switch_lift_lost(p, -1.0, bad)


def test_lift_rule_integrates_its_window(C):
    """The lift condition counts net time: noise that clears it every other tick neither resets
    nor advances it, a majority of lost ticks does; it flips about the disturbance's axis, or
    the setpoint's flip axis when no tilt disturbance is estimated; the paper rule ignores it."""
    dt = 0.002
    p = C.switch_params(rule="authority", lift_window_s=0.1, lockout=0.0)
    sw = C.new_switch()
    assert all(C.switch_update(sw, p, (0, 0, 0), 100.0, dt=dt, lift_lost=k % 2 == 0)[0] == 0 for k in range(500))
    # two lost ticks in three: +1 tick net per 3 ticks, 50 ticks net = 0.1 s after ~150 ticks
    causes = [
        C.switch_update(sw, p, (0, 0, 0), 100.0, dt=dt, flip_axis=(0.0, 1.0), lift_lost=k % 3 != 2) for k in range(200)
    ]
    first = next(i for i, (c, _) in enumerate(causes) if c == 2)
    assert 140 <= first <= 152
    assert np.allclose(causes[first][1], [1.0, 0.0])  # about +y: the segment starts along (a_y, -a_x)
    q = C.switch_params(rule="paper", lockout=0.0)
    sw = C.new_switch()
    assert all(C.switch_update(sw, q, (1.0, 0, 0), 100.0, dt=dt, lift_lost=True)[0] == 0 for _ in range(500))


CAPTURED_HEAVY = {
    "impact.height_m": "1.0",
    "impact.mass_kg": "2.0",
    "impact.azimuth_deg": "0.0",
    "impact.offset_m": "0.1",
    "impact.capture": "true",
}


@pytest.mark.parametrize("seed", [1, 2])
def test_lift_flip_sheds_a_load_too_heavy_to_carry(seed):
    """A captured 2 kg sphere (vehicle 2.3 kg, 56 N of thrust) leaves a level vehicle that cannot
    hold the torque and its weight: without the lift condition it sinks to the ground (crash, the
    sweep's case), with it the disturbance flip reverses the thrust, the sphere lifts off and the
    vehicle recovers, reversed (physical release model: F_n <= 0)."""
    from sim.controller import Controller
    from sim.run import run

    off = Controller()
    off.params.switching.authority_lift_window_s = 1e9
    r_off = run("impact", "proposed", seed=seed, overrides=CAPTURED_HEAVY, controller_instance=off)
    assert r_off.metrics["crashed"] and not r_off.metrics["flips"]
    r_on = run("impact", "proposed", seed=seed, overrides=CAPTURED_HEAVY)
    assert not r_on.metrics["crashed"]
    flips = r_on.metrics["flips"]
    assert len(flips) == 1 and flips[0]["cause"] == "disturbance"
    assert 1.0 < flips[0]["t_s"] < 1.6  # within 0.6 s of the hit at ~0.99 s (seed 2: 1.502 s)
    assert r_on.metrics["final_mode"] == "reversed"


def test_lift_rule_leaves_the_papers_hit_alone():
    """The 1 kg sphere from 1 m (the paper's hit, captured or not) is carried: no lift flip."""
    from sim.run import run

    for capture in ("true", "false"):
        r = run("impact", "proposed", seed=1, overrides={"impact.capture": capture})
        assert not r.metrics["crashed"] and not r.metrics["flips"], capture


def test_lift_rule_counts_a_collective_still_spinning_up():
    """A mismatched plant (mismatch sweep draw 99: 50 ms motors, 44 ms ESC zero hold, c_t+ -4 %,
    20 ms mocap latency, wind) takes the paper's 1 m hit: after the tilt fight the motors spin up
    for 0.1-0.2 s while the vehicle still accelerates down. Taking that acceleration as what the
    rotors can do flipped it into the ground; counted with the collective still to come (measured
    external force), the vehicle recovers upright as the controller without the lift condition
    does."""
    from sim.run import run

    overrides = {
        "plant.mass_kg": "2.064380428106734",
        "plant.thrust_coeff_pos_N_s2": "4.409074189954462e-06",
        "plant.thrust_coeff_neg_N_s2": "4.762760414445624e-06",
        "plant.time_constant_s": "0.05039967255159715",
        "plant.esc_zero_hold_s": "0.04352798427052249",
        "plant.esc_deadband_rad_s": "0.8060076216892642",
        "sensors.mocap_latency_s": "0.020083460778526335",
        "sensors.gyro_noise_density_rad_s_sqrt_hz": "0.00388324031243845",
        "wind.speed_m_s": "1.911410244118477",
        "wind.direction_deg": "123.17853655515808",
        "wind.gust_amplitude_m_s": "0.6567209713294224",
    }
    r = run("impact", "proposed", seed=1, overrides=overrides)
    assert not r.metrics["crashed"] and not r.metrics["flips"]
    assert r.metrics["altitude_loss_m"] < 2.5  # 2.22 m
