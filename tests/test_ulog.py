"""ULog files written by sim.ulog_writer, read back with pyulog (an independent reader)."""

import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from sim.flightlog import FlightLog, FlipEvent
from sim.ulog_writer import write_ulog

W_MAX = 1750.0
S = math.sqrt(0.5)


def hand_log(n=501, dt=0.002):
    """Upright, nose east (ENU identity), moving; flips to inverted at the middle."""
    t = np.arange(n) * dt
    d = np.zeros((n, 26))
    d[:, 0] = t
    d[:, 1] = 1.0 + t  # east
    d[:, 2] = -2.0  # north
    d[:, 3] = 3.0 - 0.5 * t  # up
    d[:, 4:7] = [1.0, 0.0, -0.5]
    d[:, 7] = 1.0
    half = n // 2
    d[half:, 7:11] = [0.0, 1.0, 0.0, 0.0]  # inverted about body x
    d[:, 11:14] = [0.1, 0.2, 0.3]
    d[:, 14:18] = [875.0, -1750.0, 0.0, 1000.0]
    d[:, 18:22] = [1750.0, -875.0, 437.5, -2000.0]
    d[half:, 22] = 1
    d[:, 23:26] = [3.0, 4.0, 5.0]
    return FlightLog(
        d,
        flips=(FlipEvent(float(t[half]), "command"),),
        disturbance_onset_s=0.1,
        w_max_rad_s=W_MAX,
        meta={"scenario": "hand"},
    )


@pytest.fixture(scope="module")
def ulog_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("ulog") / "run.ulg"
    write_ulog(hand_log(), p, t0_us=1_000_000)
    return p


def topic(u, name):
    return u.get_dataset(name).data


def test_topics_and_timestamps(ulog_file):
    u = ULog(str(ulog_file))
    assert not u.file_corruption
    names = {d.name for d in u.data_list}
    assert {"vehicle_attitude", "vehicle_angular_velocity", "vehicle_local_position", "actuator_motors"} <= names
    expect_ts = 1_000_000 + np.arange(501) * 2000
    for name in names:
        d = topic(u, name)
        assert d["timestamp"].dtype == np.uint64
        assert np.array_equal(d["timestamp"], expect_ts), name
    assert u.start_timestamp == 1_000_000
    assert u.last_timestamp == expect_ts[-1]
    assert u.msg_info_dict["sys_name"] == "bdq-control sim"
    assert u.msg_info_dict["bdq_scenario"] == "hand"
    msgs = [m.message for m in u.logged_messages]
    assert any("flip (command)" in m for m in msgs) and any("disturbance" in m for m in msgs)
    lm = [m for m in u.logged_messages if "flip" in m.message][0]
    assert lm.timestamp == 1_000_000 + 250 * 2000 and lm.log_level_str() == "INFO"


def test_field_types_as_in_px4_msgs(ulog_file):
    u = ULog(str(ulog_file))
    fmt = {name: {f[2]: (f[0], f[1]) for f in mf.fields} for name, mf in u.message_formats.items()}
    # (type, array size) per PX4's msg/*.msg: float32 -> float, uint16 -> uint16_t, ...
    assert fmt["vehicle_attitude"]["q"] == ("float", 4)
    assert fmt["vehicle_attitude"]["timestamp"] == ("uint64_t", 0)
    assert fmt["vehicle_angular_velocity"]["xyz"] == ("float", 3)
    for c in ("x", "y", "z", "vx", "vy", "vz"):
        assert fmt["vehicle_local_position"][c] == ("float", 0)
    assert fmt["actuator_motors"]["control"] == ("float", 12)
    assert fmt["actuator_motors"]["reversible_flags"] == ("uint16_t", 0)


def test_values_in_ned_frd(ulog_file):
    u = ULog(str(ulog_file))
    att = topic(u, "vehicle_attitude")
    q = np.column_stack([att[f"q[{i}]"] for i in range(4)])
    assert q.dtype == np.float32
    # upright, nose east (ENU identity) = NED heading +90 deg: (cos45, 0, 0, sin45)
    assert np.allclose(np.abs(q[0]), [S, 0, 0, S], atol=1e-7)
    # inverted about body x (nose still east): FRD z (body down) now points up, i.e. -z in NED

    w, x, y, z = q[-1].astype(float)
    r_col_z = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
    assert np.allclose(r_col_z, [0, 0, -1], atol=1e-6)

    av = topic(u, "vehicle_angular_velocity")
    assert np.allclose([av["xyz[0]"][0], av["xyz[1]"][0], av["xyz[2]"][0]], [0.1, -0.2, -0.3])
    assert np.allclose(av["xyz_derivative[0]"], 0.0)

    lp = topic(u, "vehicle_local_position")
    t = np.arange(501) * 0.002
    assert np.allclose(lp["x"], -2.0)  # north
    assert np.allclose(lp["y"], 1.0 + t, atol=1e-6)  # east
    assert np.allclose(lp["z"], -(3.0 - 0.5 * t), atol=1e-6)  # down
    assert np.allclose(lp["vx"], 0.0) and np.allclose(lp["vy"], 1.0)
    assert np.allclose(lp["vz"], 0.5)
    assert np.allclose(lp["heading"][0], math.pi / 2, atol=1e-6)
    assert np.all(lp["xy_valid"] == 1)

    am = topic(u, "actuator_motors")
    ctrl = np.column_stack([am[f"control[{i}]"] for i in range(12)])
    assert np.allclose(ctrl[0, :4], [1.0, -0.5, 0.25, -1.0])  # w_cmd / w_max, clipped
    assert np.all(np.isnan(ctrl[:, 4:]))
    assert np.all(am["reversible_flags"] == 0b1111)

    st = topic(u, "bdq_status")
    assert np.allclose(st["motor_speed_rad_s[1]"], -1750.0)
    assert np.allclose(st["eso_xy_rad_s2"], 5.0)
    assert np.allclose([st["eso_frd_rad_s2[1]"][0], st["eso_frd_rad_s2[2]"][0]], [-4.0, -5.0])
    assert st["mode"][0] == 0 and st["mode"][-1] == 1


def test_file_starts_with_spec_header(ulog_file):
    raw = ulog_file.read_bytes()
    assert raw[:7] == b"ULog\x01\x12\x35" and raw[7] == 1
    assert struct.unpack("<Q", raw[8:16])[0] == 1_000_000
    size, typ = struct.unpack("<HB", raw[16:19])
    assert chr(typ) == "B" and size == 40  # flag bits first


def test_decimation(tmp_path):
    p = write_ulog(hand_log(), tmp_path / "d.ulg", rates_hz={"vehicle_local_position": 50.0, "actuator_motors": 100.0})
    u = ULog(str(p))
    assert len(topic(u, "vehicle_local_position")["timestamp"]) == 51  # 1 s at 50 Hz (+first)
    assert len(topic(u, "actuator_motors")["timestamp"]) == 101
    assert len(topic(u, "vehicle_attitude")["timestamp"]) == 501
    assert np.all(np.diff(topic(u, "vehicle_local_position")["timestamp"].astype(int)) == 20000)
    with pytest.raises(ValueError):
        write_ulog(hand_log(), tmp_path / "e.ulg", rates_hz={"no_such_topic": 1.0})


def test_needs_w_max(tmp_path):
    log = hand_log()
    log = FlightLog(log.data)
    with pytest.raises(ValueError):
        write_ulog(log, tmp_path / "x.ulg")
    write_ulog(log, tmp_path / "x.ulg", w_max_rad_s=W_MAX)


def test_pyulog_rewrites_it_identically(ulog_file, tmp_path):
    u = ULog(str(ulog_file))
    p2 = tmp_path / "re.ulg"
    u.write_ulog(str(p2))
    u2 = ULog(str(p2))
    for d in u.data_list:
        d2 = u2.get_dataset(d.name).data
        for k, v in d.data.items():
            assert np.array_equal(v, d2[k], equal_nan=True), (d.name, k)


def test_ulog_info_reads_it(ulog_file):
    exe = Path(sys.executable).parent / "ulog_info"
    r = subprocess.run([str(exe), str(ulog_file)], capture_output=True, text=True, timeout=60, check=True)
    out = r.stdout
    assert "corrupt" not in out.lower()
    for name in ("vehicle_attitude", "vehicle_angular_velocity", "vehicle_local_position", "actuator_motors"):
        assert name in out
    assert "sys_name: bdq-control sim" in out
