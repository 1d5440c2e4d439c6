"""The frame of the position MPC's body bounds (eq. 10), closed loop through the generated C.

A hit leaves the vehicle tilted while the position loop asks for all the collective (it sinks).
Taken in the measured frame R (the default below `bound_frame_max_tilt_deg`, 30 deg of tilt
error), the box |f_x|, |f_y| <= m a_xy lets the desired axis b3_d lead the body axis b3 by at most
atan(m a_xy / f_z) (9.3 deg at the paper vehicle's full collective): b3_d is dragged along with the
tilt, the attitude loop sees a 9.3 deg error instead of the real one and brings the vehicle back
at the rate that error asks for. Taken in R_d's frame (`bound_frame_max_tilt_deg = 0`) the box
bounds how far b3_d moves per solve, not how far it may lead b3, and b3_d goes upright. Which one
flies better is the sweeps' question (docs/design.md §10, "Position MPC": R_d's frame recovers a
1.5 kg hit from 2 m that the measured frame sinks 4.7-5 m with, but crashes 26 of the envelope's
600 runs against 6, in the heavy cells where dragging b3_d keeps the collective).

Here the attitude is held at a fixed tilt (the plant does not respond: the closed form of the
dragged case holds exactly) while the vehicle sinks at 3 m/s, with the ESO and the flip off so
that only the position loop acts."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from codegen import config
from sim.controller import Controller

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper.toml"
TILT_DEG = 20.0  # below the default's 30 deg of tilt error: the measured frame


def _held_tilt_desired_axis(ctl: Controller, cfg) -> tuple[float, float]:
    """(angle of b3_d from the vertical, angle of b3_d from b3), degrees, after 0.5 s of level hover
    and then 0.4 s held at TILT_DEG about x, sinking at 3 m/s, 0.5 m below the setpoint."""
    dt = cfg.control.dt_s
    sp = (0.0, 0.0, 5.0)
    for _ in range(int(0.5 / dt)):
        ctl.step(dt_s=dt, q_wxyz=(1, 0, 0, 0), omega_rad_s=(0, 0, 0), pos_m=sp, vel_m_s=(0, 0, 0), pos_sp_m=sp)
    a = math.radians(TILT_DEG)
    q = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    for _ in range(int(0.4 / dt)):
        o = ctl.step(dt_s=dt, q_wxyz=q, omega_rad_s=(0, 0, 0), pos_m=(0, 0, 4.5), vel_m_s=(0, 0, -3.0), pos_sp_m=sp)
    b3d = R @ np.asarray(o.s)  # s = R' b3_d
    b3d /= np.linalg.norm(b3d)
    return math.degrees(math.acos(min(1.0, b3d[2]))), math.degrees(math.acos(min(1.0, b3d @ R[:, 2])))


def _dragged_lead_deg(cfg) -> float:
    """atan(m a_xy / f_z): the most b3_d leads b3 with the box in the measured frame, f_z at the
    collective bound of (10) (the loop asks for all of it: 0.5 m low and sinking)."""
    f_xy = cfg.vehicle.mass_kg * cfg.position_mpc.accel_max_body_xy_m_s2[1]
    return math.degrees(math.atan2(f_xy, cfg.collective_range_N()[1]))


def test_measured_frame_drags_the_desired_axis_with_the_tilt():
    cfg = config.load(PAPER)
    assert cfg.position_mpc.bound_frame_max_tilt_deg > TILT_DEG
    from_vertical, from_b3 = _held_tilt_desired_axis(Controller(eso=False, flip=False), cfg)
    lead = _dragged_lead_deg(cfg)
    assert 15.0 < lead < 20.0  # 18.1 deg at the paper vehicle's lateral bound 8 m/s^2, full collective
    assert from_b3 == pytest.approx(lead, abs=0.05)
    assert from_vertical == pytest.approx(TILT_DEG - lead, abs=0.05)


@pytest.mark.slow
def test_desired_frame_brings_the_desired_axis_upright(tmp_path):
    """`bound_frame_max_tilt_deg = 0`: the box in R_d's frame, b3_d upright (no horizontal error,
    a vertical demand), so the test above can fail."""
    text = PAPER.read_text()
    text = text.replace("bound_frame_max_tilt_deg = 30.0", "bound_frame_max_tilt_deg = 0.0", 1)
    assert tomllib.loads(text)["position_mpc"]["bound_frame_max_tilt_deg"] == 0.0
    path = tmp_path / "desired_frame.toml"
    path.write_text(text)
    cfg = config.load(path)
    from_vertical, from_b3 = _held_tilt_desired_axis(Controller(eso=False, flip=False, config=cfg), cfg)
    assert from_vertical < 0.5
    assert from_b3 == pytest.approx(TILT_DEG, abs=0.5)
