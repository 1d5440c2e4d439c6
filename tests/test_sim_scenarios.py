"""Short closed-loop runs of the paper's scenarios (the generated C in the loop), asserting
what the vehicle actually does. Whole file: well under a minute."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil  # noqa: E402

from sim import mavlink_io  # noqa: F401  (sets MAVLINK20 before pymavlink is imported)
from sim.frames import body_z_axis
from sim.run import run

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
ALT = 5.0  # configs/paper.toml [sim] altitude_m


def test_hover_holds_altitude_and_level():
    res = run("hover", duration_s=2.0)
    log, m = res.log, res.metrics
    assert not m["crashed"] and len(log) == 1000
    assert np.max(np.abs(log["pz"] - ALT)) < 0.1
    assert np.max(np.hypot(log["px"], log["py"])) < 0.1
    b3z = body_z_axis(log.quat)[:, 2]
    assert np.degrees(np.max(np.arccos(np.clip(b3z, -1, 1)))) < 3.0
    assert np.all(log.mode == 0) and not m["flips"]
    assert np.all(log.motors > 0)  # no reason to reverse a motor in hover


def test_commanded_flip_reaches_reversed_attitude_within_0_8_s():
    res = run("flip", duration_s=2.2)  # the command is at 1.0 s (the flip back at 3.0 s is not flown)
    log, m = res.log, res.metrics
    assert not m["crashed"]
    assert [(e["t_s"], e["cause"]) for e in m["flips"]] == [(1.0, "command")]
    t = log.t
    b3z = body_z_axis(log.quat)[:, 2]
    inverted = np.flatnonzero((t > 1.0) & (b3z < math.cos(math.radians(170.0))))  # within 10 deg of -e_z
    assert len(inverted), "never reached the reversed attitude"
    assert t[inverted[0]] - 1.0 < 0.8
    assert m["flip_rise_90_s"][0] < 0.8
    # and it stays there, in reversed mode, with all motors negative (thrust along -b3 = up)
    tail = t > 2.0
    assert np.all(log.mode[tail] == 1)
    assert np.all(b3z[tail] < math.cos(math.radians(170.0)))
    assert np.all(log.motors[tail] < 0)
    assert np.min(log["pz"]) > ALT - 0.6


def test_impact_1m_eso_peak_and_no_flip():
    # sphere at t = 1.0 s; fly 1.5 s after it
    res = run("impact", duration_s=2.5)
    log, m = res.log, res.metrics
    assert not m["crashed"]
    assert m["impact"]["captured"] and m["impact"]["mass_kg"] == 1.0 and m["impact"]["height_m"] == 1.0
    assert log.disturbance_onset_s == pytest.approx(1.0, abs=0.05)
    assert 40.0 <= m["eso_peak_rad_s2"] <= 60.0  # paper: ~50, below the 60 flip threshold
    assert m["flips"] == [] and np.all(log.mode == 0)
    assert m["max_tilt_error_deg"] < 45.0
    # motors briefly reverse after the hit, and all spin forward again at the end
    after = log.t >= log.disturbance_onset_s
    rev = (log.motors[after] < -20.0).any(axis=1)
    assert 0 < np.count_nonzero(rev) * log.dt_s < 0.5
    assert np.all(log.motors[-50:] > 0)


def test_disturbance_flip_turns_with_the_load_when_fired_past_level():
    """A captured 1.5 kg sphere from 0.25 m on the front edge (seed 3): the attitude loop has
    brought the body 1.1 degrees past level, away from the sphere, when the authority rule fires.
    The flip turns with the disturbance the observer measured (b3 towards a x e_z, the sphere's
    side) and the vehicle recovers reversed; turning along the geodesic from there (against the
    load, lifting the sphere over) crashed such a run: a 2 kg sphere, seed 2, fired 3 degrees past
    level with the controller before the compensated disturbance (docs/design.md §10, "Switching")."""
    over = {"impact.height_m": "0.25", "impact.mass_kg": "1.5", "impact.azimuth_deg": "0",
            "impact.offset_m": "0.2", "impact.capture": "true"}  # fmt: skip
    res = run("impact", seed=3, overrides=over, duration_s=4.0)
    log, m = res.log, res.metrics
    assert not m["crashed"] and m["final_mode"] == "reversed"
    assert [f["cause"] for f in m["flips"]] == ["disturbance"]
    t_flip = m["flips"][0]["t_s"]
    i = int(np.searchsorted(log.t, t_flip))
    eso = log.eso[i]
    side = np.array([eso[1], -eso[0]]) / math.hypot(eso[0], eso[1])  # a x e_z (body ~ world, yaw 0)
    b3 = body_z_axis(log.quat)
    along = b3[:, :2] @ side
    assert along[i] < -0.015  # fired past level, on the other side
    window = (log.t >= t_flip) & (log.t <= t_flip + 0.6)
    assert along[window].max() > 0.9  # through horizontal on the sphere's side
    assert along[window].min() > along[i] - 0.03  # never further the other way


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_mavlink_stream_to_listener(tmp_path):
    port = _free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    bdq = Path(sys.executable).with_name("bdq")
    cmd = [str(bdq)] if bdq.exists() else [sys.executable, "-m", "sim.cli"]
    proc = subprocess.Popen(
        [
            *cmd,
            "sim",
            "hover",
            "--duration",
            "1.5",
            "--mavlink",
            f"udp:127.0.0.1:{port}",
            "--out",
            str(tmp_path / "live"),
            "--no-progress",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    seen: Counter = Counter()
    first: dict = {}
    deadline = time.monotonic() + 30.0
    try:
        while time.monotonic() < deadline:
            msg = listener.recv_match(blocking=True, timeout=0.2)
            if msg is not None:
                seen[msg.get_type()] += 1
                first.setdefault(msg.get_type(), msg)
            elif proc.poll() is not None:
                break
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        listener.close()
    assert proc.returncode == 0, err
    assert {"HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS"} <= set(seen), seen
    assert seen["ATTITUDE_QUATERNION"] >= 50  # 50 Hz over 1.5 s of sim (some may be lost)
    lp = first["LOCAL_POSITION_NED"]
    assert lp.z == pytest.approx(-ALT, abs=0.1)  # NED: 5 m up
    hb = first["HEARTBEAT"]
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert "realtime" in out
