"""The MuJoCo plant against the built-in one: an independent engine for the same vehicle.

Without contact both integrate the same equations with the same rotor/ESC model and RK4 at the
same substep h, so they agree to the integrators' truncation error. The built-in RK4 is fourth
order; MuJoCo's RK4 combines the stage angular velocities into one rotation of the free joint,
which is second order on the rotation (measured: halving h divides the difference by ~4, the
built-in against a 16x finer run by ~16). At h = 0.5 ms over 2 s of varied commands that is
~1e-7 m/s, ~1e-8 in q: the tolerances below leave a factor ~10-100, far below any modelling
error (a 1 % thrust error gives ~1e-1 m/s in 1 s)."""

import dataclasses

import numpy as np
import pytest

from codegen.config import load
from sim.plant import ExternalWrench, Plant, PlantState
from sim.sim_config import ImpactParams, plant_params_from_config

mujoco = pytest.importorskip("mujoco")
from sim.plant_mujoco import FRAME_HALF_THICKNESS_M, MujocoPlant, damping_ratio  # noqa: E402

PP = plant_params_from_config(load(), ground_z_m=-1e5)


def commands(seed=1, ticks=1000):
    """Varied motor commands around hover, held 25 ticks each, with two full reversals."""
    rng = np.random.default_rng(seed)
    w0 = PlantState.hover(PP).motor_speed_rad_s
    out = []
    for k in range(ticks):
        if k % 25 == 0:
            cmd = w0 * (1.0 + 0.15 * rng.standard_normal(4))
            if k // 25 in (8, 24):
                cmd = -0.6 * cmd
        out.append(cmd)
    return out


def fly_both(params, cmds, load_=None):
    s0 = PlantState(
        0.0,
        np.array([0.0, 0.0, 10.0]),
        np.array([0.3, -0.2, 0.1]),
        np.array([0.99, 0.05, -0.08, 0.1]) / np.linalg.norm([0.99, 0.05, -0.08, 0.1]),
        np.array([0.2, -0.1, 0.3]),
        PlantState.hover(params).motor_speed_rad_s,
    )
    a, b = Plant(params, s0), MujocoPlant(params, s0)
    worst = np.zeros(4)
    for cmd in cmds:
        a.step(cmd, 0.002, load_)
        b.step(cmd, 0.002, load_)
        worst = np.maximum(
            worst,
            [
                np.abs(a.p - b.p).max(),
                np.abs(a.v - b.v).max(),
                np.abs(a.q - b.q).max(),
                np.abs(a.omega - b.omega).max(),
            ],
        )
    return a, b, worst


def test_without_contact_mujoco_and_builtin_fly_the_same_trajectory():
    cmds = commands()
    a, b, worst = fly_both(PP, cmds)
    assert np.linalg.norm(a.p - [0.0, 0.0, 10.0]) > 0.5 and np.abs(a.omega).max() > 0.5  # it flew
    assert worst[0] < 1e-5 and worst[1] < 1e-5 and worst[2] < 1e-6 and worst[3] < 1e-6, worst
    np.testing.assert_array_equal(a.motor_speeds, b.motor_speeds)  # the same rotor model


def test_the_difference_is_integrator_truncation_second_order_in_h():
    cmds = commands(seed=2, ticks=400)
    _, _, coarse = fly_both(PP, cmds)
    _, _, fine = fly_both(dataclasses.replace(PP, max_substep_s=PP.max_substep_s / 2), cmds)
    ratio = coarse / fine
    assert np.all(ratio[[1, 2]] > 3.0), ratio  # ~4: O(h^2), not a model difference (ratio ~1)


def test_external_wrench_acts_the_same_in_both():
    load_ = ExternalWrench(
        force_world_N=(1.0, -0.5, 2.0),
        torque_body_N_m=(0.02, 0.0, -0.01),
        point_force_world_N=(0.0, 0.8, 0.3),
        point_body_m=(0.1, -0.2, 0.0),
    )
    _, _, worst = fly_both(PP, commands(seed=3, ticks=300), load_)
    assert worst[1] < 1e-5 and worst[3] < 1e-6, worst


def test_mujoco_ground_rests_takes_off_and_judges_crashes_like_the_builtin():
    p = dataclasses.replace(PP, ground_z_m=0.0)
    w_hover = PlantState.hover(p).motor_speed_rad_s
    landed = MujocoPlant(p, PlantState.landed(p))
    assert landed.resting and landed.p[2] == pytest.approx(FRAME_HALF_THICKNESS_M)
    for _ in range(100):  # idle on the ground: it stays
        landed.step([0.0] * 4, 0.002)
    assert landed.resting and abs(landed.p[2] - FRAME_HALF_THICKNESS_M) < 1e-3 and not landed.crashed
    for _ in range(250):
        landed.step(1.1 * w_hover, 0.002)  # thrust above the weight: takeoff
    assert not landed.resting and landed.p[2] > 0.05
    for h0, crashes in ((0.02, False), (0.2, True)):  # 0.63 m/s, 1.98 m/s at touchdown (limit 1 m/s)
        s = PlantState(
            0.0,
            np.array([0.0, 0.0, h0 + FRAME_HALF_THICKNESS_M]),
            np.zeros(3),
            np.array([1.0, 0, 0, 0]),
            np.zeros(3),
            np.zeros(4),
        )
        pl = MujocoPlant(p, s)
        for _ in range(300):
            pl.step([0.0] * 4, 0.002)
        assert pl.crashed == crashes and (("m/s" in pl.crash_reason) == crashes)


def test_sphere_impact_conserves_momentum_in_mujoco_without_gravity():
    """With gravity and rotors off, vehicle + sphere exchange momentum only through the contact."""
    imp = ImpactParams(mass_kg=0.8, radius_m=0.06, height_m=1.0, capture=True, friction_coeff=0.6)
    pl = MujocoPlant(
        PP,
        PlantState(0.0, np.array([0.0, 0.0, 5.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(4)),
        imp,
    )
    pl.sphere.before_substep(pl)  # launch now, then switch gravity off: a straight 4.4 m/s shot
    pl.sphere._launched = True
    x = pl.to_world(imp.hit_point_body_m(PP)) + [0.0, 0.0, 0.2]
    pl.set_sphere(x, [0.0, 0.0, -4.43])
    pl.model.opt.gravity[:] = 0.0
    m_v, m_b = PP.mass_kg, imp.mass_kg

    def momentum():
        return m_v * pl.v + m_b * pl.data.qvel[pl._sphere_v : pl._sphere_v + 3]

    P0 = momentum()
    for _ in range(150):
        pl.step([0.0] * 4, 0.002)
    assert pl.sphere.contacts  # it hit
    assert pl.v[2] < -0.5 and np.abs(pl.omega).max() > 1.0  # and pushed the edge down
    np.testing.assert_allclose(momentum(), P0, atol=1e-9 * np.linalg.norm(P0))


def test_restitution_maps_to_the_damping_ratio_of_a_linear_contact():
    for e in (0.2, 0.6, 0.9):
        z = damping_ratio(e)
        assert np.exp(-z * np.pi / np.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)
    assert damping_ratio(0.0) == 1.0


def test_a_non_finite_command_ends_the_mujoco_flight_instead_of_a_silent_reset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    s0 = PlantState.hover(PP, p_m=(0.0, 0.0, 10.0))
    pl = MujocoPlant(PP, s0)
    pl.step([float("nan")] * 4, 0.002)
    pl.step(s0.motor_speed_rad_s, 0.002)
    assert pl.crashed and "MuJoCo" in pl.crash_reason
    t = pl.t_s
    pl.step(s0.motor_speed_rad_s, 0.002)
    assert pl.t_s == t  # stopped, not reset to the initial state and flown on
