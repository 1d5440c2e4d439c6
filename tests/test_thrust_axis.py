"""The desired thrust axis b3_d of eq. (12) for a position force with a downward or a mostly lateral
part (bdq_thrust_axis in bdq_controller.c).

b3_d = u / |u| turns the body by up to half a turn when the position loop asks for a downward force:
after a lift flip near the ground the vehicle climbs back at full collective and the loop brakes
the climb with the reversed collective its body-frame bounds (eq. 10) admit. On a reversible
vehicle that force is the reversed collective along an upright axis (T = u . b3 carries the
sign), and the axis keeps within `control.thrust_axis_max_tilt_deg` of the vertical by cutting
the lateral part first, so that it passes through the vertical, not the horizontal, when u_z
changes sign. Measured on the envelope's 1.5-2 kg cells (docs/design.md §10, "The thrust axis of
a downward force"): same-mode excursions (`excursion_deg`) beyond 90 deg in 13 of 240 runs
before, none beyond 60 after."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config
from sim import run as sim_run
from sim.controller import Controller
from sim.frames import quat_to_rotmat

CFG = config.load()
DT = CFG.control.dt_s
SP = (0.0, 0.0, 5.0)
TILT_MAX_DEG = CFG.control.thrust_axis_max_tilt_deg
UPRIGHT = (1.0, 0.0, 0.0, 0.0)
INVERTED = (0.0, 1.0, 0.0, 0.0)  # half a turn about x: body z down


def _braking(ctl: Controller, q_wxyz, pos_m=(0.0, 0.6, 4.7), vz_m_s: float = 6.0, n: int = 60):
    """The position loop braking a climb (by default 6 m/s, 0.3 m below the setpoint, 0.6 m off it
    in y: a downward force with a lateral part), the attitude held at q (the plant does not
    respond)."""
    for _ in range(n):
        out = ctl.step(
            dt_s=DT, q_wxyz=q_wxyz, omega_rad_s=(0, 0, 0), pos_m=pos_m, vel_m_s=(0.0, 0.0, vz_m_s), pos_sp_m=SP
        )
    R = quat_to_rotmat(q_wxyz)
    b3d = R @ np.asarray(out.s)  # out.s = R' (R_d e_z): the desired body z axis, world
    return out, b3d / np.linalg.norm(b3d)


def _controller(mode: int, reversible: int = 1) -> Controller:
    c = Controller()
    c.params.eso_enabled = 0
    c.params.switching.enabled = 0
    c.params.reversible = reversible
    c.c.sw.mode = mode
    return c


@pytest.mark.parametrize("mode, q, body_up", [(0, UPRIGHT, 1.0), (1, INVERTED, -1.0)])
def test_a_downward_force_is_the_reversed_collective_not_a_half_turn(mode, q, body_up):
    out, b3d_body = _braking(_controller(mode), q)
    u = np.asarray(out.u_tran_N)
    assert u[2] < -1.0  # the loop does ask for a downward force
    # the body keeps its side: the desired body z axis stays within the tilt limit of where it is
    assert body_up * b3d_body[2] >= math.cos(math.radians(TILT_MAX_DEG)) - 1e-9
    assert math.degrees(out.tilt_error_rad) <= TILT_MAX_DEG + 1e-6
    # and the collective along it pushes the way the loop asks: downwards, the lateral part within
    # the cone (T b3_d . u > 0, T b3_d_z < 0)
    T = out.u_request[3]
    assert T * b3d_body[2] < 0.0 and T * (b3d_body @ u) > 0.0
    assert np.hypot(*(T * b3d_body[:2])) <= math.tan(math.radians(TILT_MAX_DEG)) * abs(T * b3d_body[2]) + 1e-6


def test_a_one_way_vehicle_still_turns_towards_a_downward_force():
    """Without reversible rotors a downward force can only be had by turning over: b3_d = u/|u|."""
    out, b3d_body = _braking(_controller(0, reversible=0), UPRIGHT)
    u = np.asarray(out.u_tran_N)
    assert u[2] < -1.0
    np.testing.assert_allclose(b3d_body, u / np.linalg.norm(u), atol=1e-9)


def test_a_mostly_lateral_force_leans_at_most_the_tilt_limit():
    """8 m off in y at the setpoint's height, climbing at 1.5 m/s: the loop asks for -16.6 N in y
    and -6.0 N in z (70 deg from the vertical); the axis leans the tilt limit, on the side whose
    reversed collective pushes towards -y."""
    out, b3d = _braking(_controller(0), UPRIGHT, pos_m=(0.0, 8.0, 5.0), vz_m_s=1.5)
    u = np.asarray(out.u_tran_N)
    lean_u = math.degrees(math.atan2(np.hypot(u[0], u[1]), abs(u[2])))
    assert lean_u > TILT_MAX_DEG + 10.0  # the case: more lateral than the limit
    assert math.degrees(math.acos(min(1.0, b3d[2]))) == pytest.approx(TILT_MAX_DEG, abs=1e-6)
    T = out.u_request[3]
    assert T < 0.0 and (T * b3d[:2]) @ u[:2] > 0.0  # still pushes the loop's way sideways


def test_the_body_stays_on_its_side_after_a_lift_flip_near_the_ground():
    """Closed loop: a captured 2 kg sphere from 1 m at 90 deg, 0.1 m out (seed 1): the lift flip
    leaves the vehicle 0.4 m above the ground, it climbs back at full collective and the loop brakes
    that climb at 3.5 m. With b3_d = u/|u| the body turned 93 deg in the reversed mode there."""
    r = sim_run.run(
        "impact",
        "proposed",
        seed=1,
        overrides={
            "impact.height_m": "1.0",
            "impact.mass_kg": "2.0",
            "impact.azimuth_deg": "90.0",
            "impact.offset_m": "0.1",
            "impact.capture": "true",
        },
    )
    assert not r.metrics["crashed"] and len(r.log.flips) == 1
    assert r.metrics["excursion_deg"] < 60.0  # sim/metrics.py: the tilt error once back within 20 deg
