"""Baselines (sim/controllers/lee.py, px4_cascade.py, base.py): Lee SE(3) and the PX4 cascade, flown on
the plant through the generated allocator; their building blocks against hand-computed values."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim import frames
from sim.controller import BAD_INPUT_BITS, StepOutput
from sim.controllers import base, lee, registry
from sim.controllers import px4_cascade as px4
from sim.controllers.protocol import StepController
from sim.plant import Plant, PlantState
from sim.sim_config import plant_params_from_config

DT = 0.002
Z0 = 3.0


@pytest.fixture(scope="module")
def plant_params(cfg):
    return plant_params_from_config(cfg)


def rot(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = frames.hat(a)
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def quat(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * a)])


def roll_rate_kick(pl, rate_rad_s, r_m=0.21):
    """A pure body-x angular impulse: two opposite vertical impulses at +-r_m along body y."""
    R = pl.rotation()
    J = rate_rad_s * pl.inertia_com_kg_m2[0, 0] / r_m
    pl.apply_impulse(R @ np.array([0.0, 0.0, J / 2]), pl.to_world((0.0, r_m, 0.0)))
    pl.apply_impulse(R @ np.array([0.0, 0.0, -J / 2]), pl.to_world((0.0, -r_m, 0.0)))


def fly(ctl, params, T, q0=None, sp=(0.0, 0.0, Z0), kick=None):
    """Closed loop on the true state; every command checked finite and within w_max.
    kick = (t_s, roll rate): a roll-rate impulse at t_s."""
    st = PlantState.hover(params, p_m=(0.0, 0.0, Z0))
    if q0 is not None:
        st = replace(st, q_wxyz=np.asarray(q0, float))
    pl = Plant(params, st)
    rows = []
    for k in range(int(round(T / DT))):
        if kick is not None and k == int(round(kick[0] / DT)):
            w0 = pl.omega
            roll_rate_kick(pl, kick[1])
            assert np.allclose(pl.omega - w0, [kick[1], 0, 0], atol=1e-9)
        out = ctl.step(dt_s=DT, q_wxyz=pl.q, omega_rad_s=pl.omega, pos_m=pl.p, vel_m_s=pl.v, pos_sp_m=sp)
        w = out.motor_cmd_rad_s
        assert np.all(np.isfinite(w)) and np.all(np.abs(w) <= params.max_speed_rad_s + 1e-9)
        assert np.all(np.isfinite(out.u_request)) and np.all(np.isfinite(out.u_applied))
        pl.step(w, DT)
        R = pl.rotation()
        rows.append(
            [(k + 1) * DT, *pl.p, math.degrees(math.acos(min(1.0, max(-1.0, R[2, 2])))), np.linalg.norm(pl.omega)]
        )
        assert not pl.crashed
    return np.array(rows)


NAMES = ("lee", "px4")


# ------------------------------------------------------------------------------ closed loop
@pytest.mark.parametrize("name", NAMES)
def test_hovers_3s(name, cfg, plant_params):
    ctl = registry.make(name, cfg)
    r = fly(ctl, plant_params, 3.0)
    assert np.max(np.abs(r[:, 3] - Z0)) < 1e-3
    assert np.max(np.hypot(r[:, 1], r[:, 2])) < 1e-3
    assert np.max(r[:, 4]) < 0.05  # deg
    out = ctl.step(
        dt_s=DT, q_wxyz=(1, 0, 0, 0), omega_rad_s=(0, 0, 0), pos_m=(0, 0, Z0), vel_m_s=(0, 0, 0), pos_sp_m=(0, 0, Z0)
    )
    w_hover = math.sqrt(cfg.vehicle.mass_kg * 9.81 / 4 / cfg.rotor.thrust_coeff_pos_N_s2)
    assert np.allclose(out.motor_cmd_rad_s, w_hover, rtol=2e-3)
    assert out.status == 0 and out.mode == 0 and out.flip == 0 and out.bad_input == 0
    assert np.array_equal(out.eso_accel_rad_s2, np.zeros(3))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("axis", [(1, 0, 0), (1, 1, 0)])
def test_recovers_from_30deg_tilt(name, axis, cfg, plant_params):
    r = fly(registry.make(name, cfg), plant_params, 3.0, q0=quat(axis, math.radians(30.0)))
    t, tilt = r[:, 0], r[:, 4]
    assert np.all(tilt[t >= 1.0] < 5.0)
    assert tilt[-1] < 2.0 and r[-1, 5] < 0.2
    assert Z0 - r[:, 3].min() < 0.5
    assert np.hypot(r[-1, 1], r[-1, 2]) < 0.2


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("axis", [0, 2])
def test_tracks_1m_step_with_bounded_overshoot(name, axis, cfg, plant_params):
    sp = np.array([0.0, 0.0, Z0])
    sp[axis] += 1.0
    r = fly(registry.make(name, cfg), plant_params, 5.0, sp=tuple(sp))
    t, x = r[:, 0], r[:, 1 + axis] - (0.0 if axis != 2 else Z0)
    t90 = t[np.argmax(x > 0.9)]
    assert x.max() > 0.9 and t90 < 2.5
    assert x.max() < 1.25  # overshoot < 25 %
    assert abs(x[-1] - 1.0) < 0.05
    if axis != 2:
        assert np.max(np.abs(r[:, 3] - Z0)) < 0.2  # altitude kept while translating


@pytest.mark.parametrize("name", NAMES)
def test_recovers_from_a_5_rad_s_roll_rate_kick(name, cfg, plant_params):
    r = fly(registry.make(name, cfg), plant_params, 2.5, kick=(0.5, 5.0))
    t, tilt = r[:, 0], r[:, 4]
    assert 10.0 < tilt.max() < 30.0
    assert np.all(tilt[t >= 1.5] < 5.0) and tilt[-1] < 2.0
    assert Z0 - r[:, 3].min() < 0.5


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_never_gives_nan(name, cfg):
    ctl = registry.make(name, cfg)
    good = dict(
        dt_s=DT,
        q_wxyz=(1.0, 0, 0, 0),
        omega_rad_s=(0.0, 0, 0),
        pos_m=(0, 0, Z0),
        vel_m_s=(0, 0, 0),
        pos_sp_m=(0, 0, Z0),
    )
    for _ in range(20):
        held = ctl.step(**good).motor_cmd_rad_s
    cases = [
        ("omega_rad_s", (math.nan, 0, 0), "gyro", 2),
        ("q_wxyz", (2.0, 0, 0, 0), "attitude", 2),
        ("pos_m", (0, math.inf, 1), "position", 1),
        ("pos_sp_m", (math.nan, 0, 1), "setpoint", 1),
        ("dt_s", math.nan, "dt", 1),
        ("gyro_age_s", 1.0, "gyro", 2),
        ("pose_age_s", math.nan, "attitude", 2),
        ("motor_speed_rad_s", (math.nan, 0, 0, 0), "motor_speed", 1),
    ]
    for field, value, bit, status in cases:
        out = ctl.step(**dict(good, **{field: value}))
        assert np.all(np.isfinite(out.motor_cmd_rad_s)) and np.all(np.isfinite(out.u_applied)), field
        assert out.bad_input & BAD_INPUT_BITS[bit], field
        assert out.status == status, field
        if status == 2:
            assert np.array_equal(out.motor_cmd_rad_s, held)  # held within failsafe.hold_s
        assert ctl.step(**good).status == 0
    # then: level, zero torque, 0.8 m g
    for _ in range(100):
        out = ctl.step(**dict(good, omega_rad_s=(math.nan, 0, 0)))
    assert np.allclose(out.u_applied, [0, 0, 0, 0.8 * cfg.vehicle.mass_kg * 9.81], atol=1e-9)


# ------------------------------------------------------------------------------ Lee pieces
def test_lee_attitude_error_by_hand():
    # pure roll of R from R_d = I: e_R = (sin th, 0, 0)
    th = 0.7
    assert np.allclose(lee.lee_attitude_error(rot((1, 0, 0), th), np.eye(3)), [math.sin(th), 0, 0], atol=1e-15)
    # R = R_d Ry(0.5) with R_d a yaw: e_R = (0, sin 0.5, 0), whatever the yaw
    Rd = rot((0, 0, 1), 0.3)
    assert np.allclose(lee.lee_attitude_error(Rd @ rot((0, 1, 0), 0.5), Rd), [0, math.sin(0.5), 0], atol=1e-15)
    # general: R_d^T R = rotation by phi about n  ->  e_R = sin(phi) n (Rodrigues: skew part of R_d^T R)
    n = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    Rd = rot((0.3, -1.0, 0.2), 1.1)
    e = lee.lee_attitude_error(Rd @ rot(n, 1.0), Rd)
    assert np.allclose(e, math.sin(1.0) * n, atol=1e-14)
    assert np.allclose(lee.lee_attitude_error(Rd, Rd), 0.0, atol=1e-15)


def test_lee_desired_rotation_and_its_rate():
    yaw = 0.4
    F0 = np.array([3.0, -2.0, 22.0])
    Fd = np.array([-5.0, 4.0, 7.0])
    Rd = lee.lee_desired_rotation(F0 / np.linalg.norm(F0), yaw)
    assert np.allclose(Rd.T @ Rd, np.eye(3), atol=1e-14) and np.isclose(np.linalg.det(Rd), 1.0)
    assert np.allclose(Rd[:, 2], F0 / np.linalg.norm(F0))
    b1c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert abs(Rd[:, 1] @ b1c) < 1e-14  # b1_d in the plane of b1_c and b3_d
    # Omega_d = vee(R_d^T dR_d/dt) against central differences of R_d(F0 + Fd t)
    h = 1e-6
    Rp = lee.lee_desired_rotation((F0 + h * Fd) / np.linalg.norm(F0 + h * Fd), yaw)
    Rm = lee.lee_desired_rotation((F0 - h * Fd) / np.linalg.norm(F0 - h * Fd), yaw)
    W_fd = frames.vee(Rd.T @ (Rp - Rm) / (2 * h))
    W = lee.lee_desired_rate(Rd, Fd / np.linalg.norm(F0), yaw)
    assert np.allclose(W, W_fd, atol=1e-7)


def test_lee_gains_are_the_papers():
    g = lee.LeeGains()
    assert (g.k_x_per_kg, g.k_v_per_kg, g.k_R, g.k_Omega) == (16.0, 5.6, 8.81, 2.54)


def test_lee_thrust_is_f_dot_b3_and_negative_only_when_reversible(cfg):
    # vehicle upside down at the set point: F = m g e3, b3 = -e3 -> f = -m g
    q_inv = quat((1, 0, 0), math.pi)
    for rev, expect in [(True, -cfg.vehicle.mass_kg * 9.81), (False, 0.0)]:
        ctl = lee.LeeController(base.VehicleModel.from_config(cfg, reversible=rev))
        out = ctl.step(
            dt_s=DT, q_wxyz=q_inv, omega_rad_s=(0, 0, 0), pos_m=(0, 0, Z0), vel_m_s=(0, 0, 0), pos_sp_m=(0, 0, Z0)
        )
        assert out.u_request[3] == pytest.approx(expect, abs=1e-9)
        assert ctl.reversible is rev


# ------------------------------------------------------------------------------ PX4 pieces
def test_px4_rate_control_matches_a_hand_computed_update():
    """RateControl::update + updateIntegral, values computed by hand from the formula:
    torque = P e + int - D accel + FF sp;  e clipped by the saturation flags;
    int += max(0, 1 - (e / rad(400))^2) I e dt, clamped to +-lim."""
    rc = px4.Px4RateControl(
        P=(0.15, 0.15, 0.2), I=(0.2, 0.2, 0.1), D=(0.003, 0.003, 0.0), FF=(0.01, 0.0, 0.0), lim_int=(0.3, 0.3, 0.3)
    )
    rc.rate_int = np.array([0.05, -0.29, 0.0])
    rc.set_saturation_status(positive=(False, True, False), negative=(True, False, False))
    tq = rc.update(rate=(0.1, -0.2, 0.3), rate_sp=(1.0, 0.5, 8.0), angular_accel=(2.0, -1.0, 0.5), dt=0.004)
    # e = (0.9, 0.7, 7.7)
    assert tq[0] == pytest.approx(0.15 * 0.9 + 0.05 - 0.003 * 2.0 + 0.01 * 1.0, abs=1e-15)  # 0.189
    assert tq[1] == pytest.approx(0.15 * 0.7 - 0.29 + 0.003 * 1.0, abs=1e-15)  # -0.182
    assert tq[2] == pytest.approx(0.2 * 7.7, abs=1e-15)  # 1.54
    assert (tq[0], tq[1], tq[2]) == pytest.approx((0.189, -0.182, 1.54), abs=1e-12)
    r400 = 400.0 * math.pi / 180.0
    # x: negative saturation does not stop a positive error; i_factor = 1 - (0.9 / 6.98)^2
    assert rc.rate_int[0] == pytest.approx(0.05 + (1 - (0.9 / r400) ** 2) * 0.2 * 0.9 * 0.004, abs=1e-15)
    assert rc.rate_int[0] == pytest.approx(0.0507080, abs=1e-7)
    # y: positive saturation clips the positive error to 0: no change
    assert rc.rate_int[1] == -0.29
    # z: |e| = 7.7 rad/s > 400 deg/s -> i_factor = 0: no change
    assert rc.rate_int[2] == 0.0
    # the output uses the integrator as it was before the update: the next one sees the increment
    tq2 = rc.update(rate=(0.1, -0.2, 0.3), rate_sp=(1.0, 0.5, 8.0), angular_accel=(2.0, -1.0, 0.5), dt=0.004)
    assert tq2[0] - tq[0] == pytest.approx((1 - (0.9 / r400) ** 2) * 0.2 * 0.9 * 0.004, abs=1e-15)
    # clamp at the limit, landed freezes the integrator
    rc = px4.Px4RateControl(P=(0, 0, 0), I=(100.0, 100.0, 100.0), D=(0, 0, 0), lim_int=(0.3, 0.2, 0.1))
    rc.update((0, 0, 0), (1.0, -1.0, 1.0), (0, 0, 0), 0.01)
    assert np.allclose(rc.rate_int, [0.3, -0.2, 0.1])
    rc.update((0, 0, 0), (-1.0, 1.0, -1.0), (0, 0, 0), 0.01, landed=True)
    assert np.allclose(rc.rate_int, [0.3, -0.2, 0.1])


def test_px4_attitude_control_by_hand():
    ac = px4.Px4AttitudeControl((6.5, 6.5, 2.8), 0.4)
    # pure tilt error about x (same yaw): rate = 6.5 * 2 sin(th/2) about x
    th = math.radians(20)
    r = ac.update(quat((1, 0, 0), -th), np.array([1.0, 0, 0, 0]))
    assert np.allclose(r, [6.5 * 2 * math.sin(th / 2), 0, 0], atol=1e-12)
    # pure yaw error psi (level): the reduced attitude is q, the yaw part is scaled by 0.4 and the
    # gain 2.8 / 0.4: rate_z = 7 * 2 sin(0.4 psi / 2)
    psi = 0.5
    r = ac.update(np.array([1.0, 0, 0, 0]), quat((0, 0, 1), psi))
    assert np.allclose(r, [0, 0, 2.8 / 0.4 * 2 * math.sin(0.4 * psi / 2)], atol=1e-12)
    # rate limits
    r = ac.update(quat((0, 1, 0), 1.5), np.array([1.0, 0, 0, 0]))
    assert r[1] == pytest.approx(-math.radians(220.0))


def test_px4_attitude_control_is_frame_covariant():
    """The same law in NED/FRD (PX4's frames) gives the FRD image of the ENU/FLU rate set point."""
    T = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # NED -> ENU (a rotation)
    F = np.diag([1.0, -1.0, -1.0])  # FLU -> FRD
    rng = np.random.default_rng(3)
    ac = px4.Px4AttitudeControl((6.5, 6.5, 2.8), 0.4)
    for _ in range(20):
        R = rot(rng.normal(size=3), rng.uniform(0, 2.5))
        Rd = rot(rng.normal(size=3), rng.uniform(0, 2.5))
        r_flu = ac.update(px4.px4_quat_from_dcm(R), px4.px4_quat_from_dcm(Rd))
        r_frd = ac.update(px4.px4_quat_from_dcm(T.T @ R @ F), px4.px4_quat_from_dcm(T.T @ Rd @ F))
        assert np.allclose(F @ r_flu, r_frd, atol=1e-9)


def test_px4_position_control_by_hand():
    g = 9.81
    th = 0.5
    pc = px4.Px4PositionControl(px4.Px4PositionGains(), hover_thrust=th)
    # at the set point: hover thrust straight up (NED: -z)
    thr = pc.update(0.02, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.allclose(thr, [0, 0, -th])
    # 1 m north error: vel_sp = 0.95, acc = 1.8 * 0.95; body_z = (-acc, 0, g)/|.|, T = -th / body_z_z
    pc = px4.Px4PositionControl(px4.Px4PositionGains(), hover_thrust=th)
    thr = pc.update(0.02, np.zeros(3), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0]), np.zeros(3))
    a = 1.8 * 0.95
    bz = np.array([-a, 0, g]) / math.hypot(a, g)
    assert np.allclose(thr, bz * (-th / bz[2]), atol=1e-12)
    assert np.allclose(pc.vel_int, [0.4 * 0.95 * 0.02, 0, 0], atol=1e-15)  # unsaturated: I e dt
    # the tilt limit (45 deg) on a large error
    pc = px4.Px4PositionControl(px4.Px4PositionGains(), hover_thrust=th)
    thr = pc.update(0.02, np.zeros(3), np.zeros(3), np.zeros(3), np.array([100.0, 0, 0]), np.zeros(3))
    assert math.degrees(math.atan2(math.hypot(thr[0], thr[1]), -thr[2])) == pytest.approx(45.0)


def test_px4_gains_scaled_by_the_torque_per_unit(cfg):
    veh = base.VehicleModel.from_config(cfg)
    k = px4.Px4Gains.torque_per_unit(veh)
    # a normalised roll of 1 moves each motor by +-1/sqrt 2 of h_max (PX4 normalize_rpy, quad X)
    h = cfg.max_thrust_pos_N()
    M = cfg.allocation_matrix()
    d = np.array(cfg.vehicle.motor_positions_m)
    roll = M @ (np.sign(d[:, 1]) * h / math.sqrt(2))
    yaw = M @ (-cfg.vehicle.spin_sign * h)
    assert k[0] == pytest.approx(roll[0]) and roll[3] == pytest.approx(0.0, abs=1e-12)
    assert k[2] == pytest.approx(yaw[2]) and k[0] == pytest.approx(2 * 0.21 * h)
    assert k[2] == pytest.approx(4 * cfg.rotor.yaw_moment_per_thrust_m * h)
    gains = px4.Px4Gains.scaled_to(veh).rate_gains()
    s_rp = (4 * 0.2 * 5.0 / math.sqrt(2) / 0.025) / (k[0] / 0.083)
    s_y = (4 * 0.1 / 0.03) / (k[2] / 0.1)
    assert np.allclose(gains["P"], [0.15 * s_rp, 0.15 * s_rp, 0.2 * s_y])
    assert np.allclose(gains["I"], [0.2 * s_rp, 0.2 * s_rp, 0.1 * s_y])
    assert np.allclose(gains["D"], [0.003 * s_rp, 0.003 * s_rp, 0.0])
    assert np.allclose(gains["lim_int"], [0.3 * s_rp, 0.3 * s_rp, 0.3 * s_y])
    # c_t+ = 3.68e-6 (docs/design.md §5): x 1.984 (roll/pitch), x 1.848 (yaw)
    veh368 = replace(veh, max_rotor_thrust_N=3.68e-6 * 1750.0**2)
    assert np.allclose(px4.Px4Gains.scaled_to(veh368).scale, [1.984, 1.984, 1.848], atol=1e-3)


def test_px4_saturation_feedback_reaches_the_rate_integrator(cfg):
    ctl = registry.make("px4", cfg)
    # a large roll rate: the roll torque request saturates the allocator
    out = ctl.step(
        dt_s=DT,
        q_wxyz=(1.0, 0, 0, 0),
        omega_rad_s=(-8.0, 0, 0),
        pos_m=(0, 0, Z0),
        vel_m_s=(0, 0, 0),
        pos_sp_m=(0, 0, Z0),
    )
    assert out.u_request[0] > out.u_applied[0] + 1e-6
    assert ctl.rate_control.sat_pos[0] and not ctl.rate_control.sat_neg[0]


def test_lowpass_2p_dc_gain_and_reset():
    f = px4.LowPassFilter2p(500.0, 20.0)
    y = [f.apply([1.0, 2.0, -3.0]) for _ in range(400)][-1]
    assert np.allclose(y, [1.0, 2.0, -3.0], atol=1e-9)
    f.reset([4.0, 0, 0])
    assert np.allclose(f.apply([4.0, 0, 0]), [4.0, 0, 0], atol=1e-12)


# ------------------------------------------------------------------------------ the registry
def test_px4_quaternion_from_dcm_is_the_rotation_of_the_frames_module():
    """PX4's matrix::Quaternion(Dcm) port and sim.frames.rotmat_to_quat (w >= 0) agree up to sign,
    on every branch of the conversion (trace > 0 and each diagonal element largest)."""
    rng = np.random.default_rng(7)
    Rs = [rot(rng.normal(size=3), rng.uniform(0, math.pi)) for _ in range(40)]
    Rs += [rot(a, math.pi - 1e-3) for a in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0))]
    for R in Rs:
        q_px4, q = px4.px4_quat_from_dcm(R), frames.rotmat_to_quat(R)
        assert np.allclose(q_px4 * np.sign(q_px4 @ q), q, atol=1e-12)
        assert np.allclose(frames.quat_to_rotmat(q_px4), R, atol=1e-12)


def test_registry_names_and_protocol(cfg):
    assert registry.names()[:7] == ("proposed", "paper-rule", "lee", "px4", "no-eso", "no-flip", "one-way")
    assert "px4-module" in registry.names(demo="optional")  # registered by firmware_shim (entry point)
    assert set(registry.titles()) == set(registry.names())
    for name in registry.names(demo="default"):
        assert isinstance(registry.make(name, cfg), StepController), name
    with pytest.raises(ValueError, match="registered twice"):
        registry.register("lee", "sim.controllers.lee:make")


def test_make_controller(cfg):
    from sim.controller import Controller

    c_lee = registry.make("lee", cfg)
    c_px4 = registry.make("px4", cfg)
    assert isinstance(c_lee, lee.LeeController) and isinstance(c_px4, px4.Px4CascadeController)
    assert c_lee.reversible is cfg.rotor.reversible and c_px4.reversible is cfg.rotor.reversible
    for name, eso, flip, rev in [
        ("proposed", 1, 1, 1),
        ("no-eso", 0, 1, 1),
        ("no-flip", 1, 0, 1),
        ("one-way", 1, 1, 0),
    ]:
        c = registry.make(name, cfg)
        assert isinstance(c, Controller)
        assert (c.params.eso_enabled, c.params.switching.enabled, c.params.reversible) == (eso, flip, rev), name
    assert registry.make("one-way", cfg, base="lee").reversible is False
    assert registry.make("lee-one-way", cfg).reversible is False  # the same, by name (sweep specs)
    assert registry.make("px4-one-way", cfg).reversible is False
    assert cfg.rotor.reversible  # so the names above can fail
    assert isinstance(registry.make("one-way", cfg, base="px4"), px4.Px4CascadeController)
    assert registry.make("px4", cfg, one_way=True).reversible is False
    assert registry.make("no-eso", cfg, one_way=True).params.reversible == 0
    with pytest.raises(ValueError, match="not one of"):
        registry.make("pid", cfg)
    with pytest.raises(ValueError, match="one-way base"):
        registry.make("one-way", cfg, base="pid")


def test_output_is_a_step_output(cfg):
    out = registry.make("lee", cfg).step(
        dt_s=DT, q_wxyz=(1.0, 0, 0, 0), omega_rad_s=(0, 0, 0), pos_m=(0, 0, Z0), vel_m_s=(0, 0, 0), pos_sp_m=(0, 0, Z0)
    )
    assert isinstance(out, StepOutput)
    assert out.tilt_error_rad == pytest.approx(0.0) and np.allclose(out.s, [0, 0, 1])


def test_lee_attitude_gains_scale_with_the_inertia():
    """The published torque gains fly unchanged on the paper vehicle and scale per axis by the
    inertia on another, so the attitude loop's dynamics (k / J) are the same on both."""
    from pathlib import Path

    from codegen import config as cfgmod

    root = Path(__file__).resolve().parent.parent
    paper = lee.make(cfgmod.load(root / "configs" / "paper.toml"))
    other = lee.make(cfgmod.load(root / "configs" / "hframe.toml"))
    g = lee.LeeGains()
    assert list(paper.k_R) == [g.k_R] * 3 and list(paper.k_Omega) == [g.k_Omega] * 3
    J = np.diag(other.J)
    np.testing.assert_allclose(other.k_R / J, paper.k_R / np.diag(paper.J), rtol=1e-12)
    np.testing.assert_allclose(other.k_Omega / J, paper.k_Omega / np.diag(paper.J), rtol=1e-12)
