"""Rigid-body plant against closed forms: torque-free motion, free fall, hover, reversed thrust,
rotor geometry, ground contact, and attached point masses.
The cost of a step is a benchmark (`make bench-sim`), not a test."""

import math

import numpy as np
import pytest
from scipy.special import ellipj

from codegen.config import GRAVITY_M_S2, load
from sim.plant import ExternalWrench, Plant, PlantState
from sim.sim_config import plant_params_from_config

CFG = load()
G = np.array([0.0, 0.0, -GRAVITY_M_S2])


def params(**kw):
    return plant_params_from_config(CFG, **{"ground_z_m": -1e5, **kw})


def rotmat(q):
    """R(q), w-first Hamilton, written out independently of the plant."""
    w, x, y, z = q
    return np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )


def state(p=(0, 0, 10), v=(0, 0, 0), q=(1, 0, 0, 0), omega=(0, 0, 0), w=(0, 0, 0, 0)):
    return PlantState(
        0.0, np.array(p, float), np.array(v, float), np.array(q, float), np.array(omega, float), np.array(w, float)
    )


def hover_speed(p):
    """Equal thrusts hold the weight of the symmetric paper vehicle."""
    return math.sqrt(p.mass_kg * GRAVITY_M_S2 / (4.0 * p.thrust_coeff_pos_N_s2))


# ----------------------------------------------------------------------------- rotation
def jacobi_omega(I1, I2, I3, a, c, t):
    """Torque-free body rates from omega(0) = (a, 0, c), I1 < I2 < I3, L^2 > 2 E I2 (Landau §37)."""
    e2 = I1 * a * a + I3 * c * c
    l2 = I1 * I1 * a * a + I3 * I3 * c * c
    A1 = math.sqrt((I3 * e2 - l2) / (I1 * (I3 - I1)))
    A2 = math.sqrt((I3 * e2 - l2) / (I2 * (I3 - I2)))
    A3 = math.sqrt((l2 - I1 * e2) / (I3 * (I3 - I1)))
    rate = math.sqrt((I3 - I2) * (l2 - I1 * e2) / (I1 * I2 * I3))
    k2 = (I2 - I1) * (I3 * e2 - l2) / ((I3 - I2) * (l2 - I1 * e2))
    sn, cn, dn, _ = ellipj(rate * t, k2)
    return np.array([A1 * cn, A2 * sn, A3 * dn])


def test_torque_free_asymmetric_body_matches_closed_form_and_conserves_invariants():
    I1, I2, I3 = 0.06, 0.083, 0.1
    J = np.diag([I1, I2, I3])
    p = params(inertia_kg_m2=J.tolist())
    plant = Plant(p, state(omega=(2.0, 0.0, 5.0)))
    L0 = rotmat(plant.q) @ J @ plant.omega
    E0 = 0.5 * plant.omega @ J @ plant.omega
    worst_omega = worst_L = worst_E = 0.0
    for k in range(1, 5001):  # 10 s in 2 ms steps of 4 RK4 substeps (0.5 ms)
        plant.step([0.0] * 4, 0.002)
        if k % 250 == 0:
            om = plant.omega
            worst_omega = max(worst_omega, np.max(np.abs(om - jacobi_omega(I1, I2, I3, 2.0, 5.0, plant.t_s))))
            worst_L = max(worst_L, np.linalg.norm(rotmat(plant.q) @ J @ om - L0) / np.linalg.norm(L0))
            worst_E = max(worst_E, abs(0.5 * om @ J @ om - E0) / E0)
    assert plant.t_s == pytest.approx(10.0)
    assert worst_omega < 1e-10
    assert worst_L < 1e-9
    assert worst_E < 1e-9


def test_torque_free_general_inertia_conserves_world_angular_momentum_and_energy():
    J = np.array([[0.083, 0.004, -0.002], [0.004, 0.09, 0.003], [-0.002, 0.003, 0.1]])
    plant = Plant(params(inertia_kg_m2=J.tolist()), state(omega=(3.0, -1.0, 4.0)))
    L0 = rotmat(plant.q) @ J @ plant.omega
    E0 = 0.5 * plant.omega @ J @ plant.omega
    for _ in range(2500):
        plant.step([0.0] * 4, 0.002)
    om = plant.omega
    assert np.linalg.norm(rotmat(plant.q) @ J @ om - L0) / np.linalg.norm(L0) < 1e-9
    assert abs(0.5 * om @ J @ om - E0) / E0 < 1e-9
    assert np.linalg.norm(plant.q) == pytest.approx(1.0, abs=1e-15)


def test_quaternion_maps_body_to_world():
    plant = Plant(params(), state(omega=(0.0, 0.0, 1.0)))
    n = round(math.pi / 2 / 0.0005)
    for _ in range(n):
        plant.step([0.0] * 4, math.pi / 2 / n)
    np.testing.assert_allclose(plant.q, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(plant.rotation() @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


# ----------------------------------------------------------------------------- translation
def test_free_fall_closed_form():
    p0, v0 = np.array([1.0, 2.0, 50.0]), np.array([1.0, -2.0, 3.0])
    plant = Plant(params(), state(p=p0, v=v0, omega=(0.3, -0.2, 0.5)))
    for _ in range(1000):
        plant.step([0.0] * 4, 0.002)
    t = 2.0
    np.testing.assert_allclose(plant.p, p0 + v0 * t + 0.5 * G * t * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plant.v, v0 + G * t, rtol=0, atol=1e-9)


def test_hover_thrust_equal_to_weight_gives_zero_acceleration():
    p = params()
    wh = hover_speed(p)
    yaw = 0.7
    plant = Plant(p, state(p=(0, 0, 1.5), q=(math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)), w=[wh] * 4))
    for _ in range(500):
        plant.step([wh] * 4, 0.002)
    np.testing.assert_allclose(plant.v, 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.omega, 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.p, [0, 0, 1.5], atol=1e-12)
    # the helper state gives the same speeds
    np.testing.assert_allclose(PlantState.hover(p).motor_speed_rad_s, [wh] * 4, rtol=1e-12)


def test_negative_speed_gives_thrust_along_minus_b3_with_its_own_coefficient():
    c_neg = 0.7 * CFG.rotor.thrust_coeff_pos_N_s2
    p = params(thrust_coeff_neg_N_s2=c_neg)
    tilt = math.radians(30.0)
    q = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)  # 30 deg about +x
    w = -900.0
    plant = Plant(p, state(q=q, w=[w] * 4))
    plant.step([w] * 4, 0.002)
    b3 = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    a = G - b3 * 4.0 * c_neg * w * w / p.mass_kg
    np.testing.assert_allclose(plant.v, a * 0.002, atol=1e-13)
    np.testing.assert_allclose(plant.omega, 0.0, atol=1e-13)


# ----------------------------------------------------------------------------- rotors on the body
def test_rotor_wrench_round_trips_the_controller_allocation():
    p = params(thrust_coeff_neg_N_s2=2.5e-6)
    rng = np.random.default_rng(3)
    M = CFG.allocation_matrix()
    plant = Plant(p, state())
    for _ in range(20):
        w = rng.uniform(-1750, 1750, 4)
        h = np.where(w >= 0, p.thrust_coeff_pos_N_s2, 2.5e-6) * w * np.abs(w)
        force, torque = plant.rotor_wrench(w)
        np.testing.assert_allclose(np.r_[torque, force[2]], M @ h, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(force[:2], 0.0)


def test_single_front_right_rotor_lifts_its_corner_and_yaws_clockwise():
    """Motor 1 (front-right, CCW): geometry, not formulas, says what must happen."""
    p = params()
    plant = Plant(p, state(w=[1500.0, 0, 0, 0]))
    for _ in range(10):
        plant.step([1500.0, 0, 0, 0], 0.002)
    d1, d2 = p.motor_positions_m[0], p.motor_positions_m[1]  # FR and its diagonal RL
    assert d1[0] > 0 > d1[1]
    v_fr = plant.point_velocity(plant.to_world(d1))
    v_rl = plant.point_velocity(plant.to_world(d2))
    assert v_fr[2] - v_rl[2] > 0.1  # the pushed corner rises relative to the other
    assert plant.omega[2] < 0.0  # CCW propeller drag turns the body clockwise
    # right side up is a rotation about -x, nose up one about -y (FLU: y left, z up)
    assert plant.omega[0] < 0.0 and plant.omega[1] < 0.0


def test_external_point_force_equals_force_plus_moment():
    p = params()
    a = Plant(p, state(omega=(0.5, 0.2, -0.1)))
    b = Plant(p, state(omega=(0.5, 0.2, -0.1)))
    F, r = (0.0, 0.0, 2.0), (0.2, 0.1, 0.0)
    for _ in range(200):  # one substep per call: the load is held over it, from its start
        a.step([0.0] * 4, 0.0005, ExternalWrench(point_force_world_N=F, point_body_m=r))
        moment = np.cross(r, b.rotation().T @ np.array(F))
        b.step([0.0] * 4, 0.0005, ExternalWrench(force_world_N=F, torque_body_N_m=tuple(moment)))
    np.testing.assert_allclose(a.omega, b.omega, atol=1e-13)
    np.testing.assert_allclose(a.v, b.v, atol=1e-13)
    assert np.linalg.norm(a.omega - [0.5, 0.2, -0.1]) > 0.3


# ----------------------------------------------------------------------------- ground
def drop_from(height_m, q=(1, 0, 0, 0)):
    plant = Plant(plant_params_from_config(CFG), state(p=(0, 0, height_m), q=q))
    for _ in range(1000):
        plant.step([0.0] * 4, 0.002)
        if plant.crashed:
            break
    return plant


def test_gentle_touchdown_rests_on_the_ground():
    plant = drop_from(0.03)  # 0.77 m/s at touchdown
    assert not plant.crashed and plant.resting
    np.testing.assert_allclose(plant.p, [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(plant.v, 0.0)


def test_hard_or_tilted_touchdown_is_a_crash_and_stops():
    fast = drop_from(0.1)  # 1.4 m/s
    assert fast.crashed and "m/s" in fast.crash_reason
    t = fast.t_s
    fast.step([0.0] * 4, 0.002)
    assert fast.t_s == t
    tilted = drop_from(0.01, q=(math.cos(math.radians(35)), math.sin(math.radians(35)), 0, 0))  # 70 deg
    assert tilted.crashed and "tilted" in tilted.crash_reason


def test_thrust_above_weight_lifts_off_from_rest():
    p = plant_params_from_config(CFG)
    w = 1.05 * hover_speed(p)
    plant = Plant(p, state(p=(0, 0, 0), w=[w] * 4))
    assert plant.resting
    plant.step([w] * 4, 0.1)
    assert not plant.resting and plant.p[2] > 0.0 and not plant.crashed


def landed_plant(mu=0.5, **kw):
    p = plant_params_from_config(CFG, ground_friction=mu, **kw)
    plant = Plant(p, PlantState.landed(p))
    assert plant.resting and plant.p[2] == p.ground_z_m
    return p, plant


@pytest.mark.parametrize("push_factor", [0.5, 0.99, 1.5, 3.0])
def test_landed_vehicle_under_a_side_push_obeys_coulomb_friction(push_factor):
    """Closed form: rotors off, a horizontal push F on a landed vehicle of weight W = m g.
    F <= mu W: it stays (static friction); F > mu W: it slides with a = (F - mu W) / m."""
    mu = 0.4
    p, plant = landed_plant(mu)
    W = p.mass_kg * GRAVITY_M_S2
    F = push_factor * mu * W
    for _ in range(250):  # 0.5 s
        plant.step([0.0] * 4, 0.002, ExternalWrench(force_world_N=(F, 0.0, 0.0)))
    a = max(0.0, (F - mu * W) / p.mass_kg)
    assert plant.resting and plant.p[2] == 0.0 and plant.v[2] == 0.0  # no penetration, no lift
    assert plant.v[0] == pytest.approx(a * 0.5, abs=1e-12)
    assert plant.p[0] == pytest.approx(0.5 * a * 0.25, abs=1e-12)  # trapezoid is exact here
    np.testing.assert_allclose(plant.omega, 0.0)


def test_normal_force_carries_part_of_the_weight_and_sets_the_friction_limit():
    """With thrust T < W the normal force is W - T: the same push slides once T takes weight off."""
    mu = 0.5
    p, plant = landed_plant(mu)
    W = p.mass_kg * GRAVITY_M_S2
    w = math.sqrt(0.6 * W / 4 / p.thrust_coeff_pos_N_s2)  # T = 0.6 W: N = 0.4 W
    plant.rotors.speeds = [w] * 4
    F = 0.3 * W  # < mu W, > mu N = 0.2 W
    for _ in range(100):
        plant.step([w] * 4, 0.002, ExternalWrench(force_world_N=(0.0, F, 0.0)))
    assert plant.resting
    assert plant.v[1] == pytest.approx((F - mu * 0.4 * W) / p.mass_kg * 0.2, rel=1e-9)


def test_touchdown_with_sideways_speed_loses_mu_times_the_normal_speed():
    """Plastic normal impact, Coulomb impact friction: |dv_h| = min(|v_h|, mu v_down)."""
    mu = 0.3
    p = plant_params_from_config(CFG, ground_friction=mu)
    for vx, vz in ((2.0, -0.5), (0.1, -0.9)):
        plant = Plant(p, state(p=(0.0, 0.0, 1e-6), v=(vx, 0.0, vz)))
        plant.step([0.0] * 4, 0.0005)
        assert plant.resting and not plant.crashed and plant.p[2] == 0.0
        v_down = -(vz - GRAVITY_M_S2 * 0.0005)
        assert plant.v[0] == pytest.approx(max(0.0, vx - mu * v_down), rel=1e-6, abs=1e-9)
        assert plant.v[2] == 0.0


def test_a_landed_start_takes_off_exactly_when_thrust_exceeds_the_weight():
    p, plant = landed_plant()
    wh = hover_speed(p)
    for w, lifts in ((0.999 * wh, False), (1.001 * wh, True)):
        p, plant = landed_plant()
        plant.rotors.speeds = [w] * 4
        for _ in range(100):
            plant.step([w] * 4, 0.002)
            assert plant.p[2] >= 0.0
        assert plant.resting != lifts and (plant.p[2] > 0.0) == lifts


# ----------------------------------------------------------------------------- attached point mass
def test_attached_mass_hovers_with_thrusts_balanced_about_the_new_centre_of_mass():
    p = params()
    m_b, r = 0.5, np.array([0.1, -0.05, 0.03])
    M = p.mass_kg + m_b
    c = m_b * r / M
    d = np.array(p.motor_positions_m) - c
    A = np.array([d[:, 1], -d[:, 0], -p.spin_sign * p.yaw_moment_per_thrust_m, np.ones(4)])
    h = np.linalg.solve(A, [0, 0, 0, M * GRAVITY_M_S2])
    w = np.sqrt(h / p.thrust_coeff_pos_N_s2)
    plant = Plant(p, state(p=(0, 0, 2), w=w))
    plant.attach_point_mass(m_b, r)
    assert plant.mass_kg == pytest.approx(M)
    np.testing.assert_allclose(plant.com_body_m, c, atol=1e-15)
    for _ in range(500):
        plant.step(w, 0.002)
    np.testing.assert_allclose(plant.v, 0.0, atol=1e-11)
    np.testing.assert_allclose(plant.omega, 0.0, atol=1e-11)
    # and without the load the same thrusts would not balance
    bare = Plant(p, state(p=(0, 0, 2), w=w))
    bare.step(w, 0.1)
    assert np.linalg.norm(bare.omega) > 0.1


def test_composite_body_in_free_fall_conserves_momentum_about_its_centre_of_mass():
    p = params()
    m_b, r = 1.0, np.array([0.15, -0.15, 0.05])
    plant = Plant(p, state(v=(0.5, 0, 1), omega=(1.0, 2.0, 3.0)))
    before = (plant.p, plant.v, plant.omega)
    plant.attach_point_mass(m_b, r)  # the mass moves with the body point: nothing jumps
    for a, b in zip(before, (plant.p, plant.v, plant.omega), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-15)
    M = p.mass_kg + m_b
    c = m_b * r / M
    I_c = (
        p.inertia
        + p.mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
        + m_b * ((r - c) @ (r - c) * np.eye(3) - np.outer(r - c, r - c))
    )

    def com_and_L():
        R = rotmat(plant.q)
        x_c = plant.p + R @ c
        v_c = plant.v + R @ np.cross(plant.omega, c)
        return x_c, v_c, R @ I_c @ plant.omega

    x0, v0, L0 = com_and_L()
    for _ in range(2500):
        plant.step([0.0] * 4, 0.002)
    x, v, L = com_and_L()
    t = 5.0
    np.testing.assert_allclose(x, x0 + v0 * t + 0.5 * G * t * t, atol=1e-9)
    np.testing.assert_allclose(v, v0 + G * t, atol=1e-9)
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-9
