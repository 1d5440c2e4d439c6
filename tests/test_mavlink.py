"""MAVLink 2 tlog and live stream, read back with pymavlink's own parser (loopback only)."""

import math
import socket
import struct
import time
from collections import Counter, defaultdict

import numpy as np
import pytest

from sim import mavlink_io  # sets MAVLINK20=1 before pymavlink is imported
from sim.flightlog import FlightLog
from sim.mavlink_io import MavlinkStreamer, write_tlog

# isort: split
from pymavlink import mavutil  # after sim.mavlink_io on purpose: MAVLINK20 must be set first

S = math.sqrt(0.5)
EXPECTED = {"HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS", "NAMED_VALUE_FLOAT"}


def hand_log(duration_s=2.0, dt=0.002):
    n = int(round(duration_s / dt))
    t = np.arange(n) * dt
    d = np.zeros((n, 26))
    d[:, 0] = t
    d[:, 1:4] = [1.0, 2.0, 3.0]  # E, N, U
    d[:, 4:7] = [0.5, -0.25, 1.0]
    d[:, 7] = 1.0  # upright, nose east
    d[:, 11:14] = [0.1, 0.2, 0.3]
    d[:, 14:18] = [1200.0, -300.0, 50.0, 1600.0]
    d[:, 18:22] = [1250.0, -350.0, 0.0, 1750.0]
    d[t >= 1.0, 22] = 1
    d[:, 23:26] = [30.0, 40.0, 7.0]
    return FlightLog(d, w_max_rad_s=1750.0)


def read_all(conn, limit=100000):
    msgs = []
    for _ in range(limit):
        m = conn.recv_match()
        if m is None:
            break
        msgs.append(m)
    return msgs


def test_mavlink2_env_set():
    assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "2.0"


def test_tlog_messages_and_values(tmp_path):
    p = write_tlog(hand_log(), tmp_path / "run.tlog", start_unix_s=1000.0)
    raw = p.read_bytes()
    (t_us,) = struct.unpack(">Q", raw[:8])
    assert t_us == 1000 * 1_000_000
    assert raw[8] == 0xFD  # MAVLink 2 start-of-frame

    msgs = read_all(mavutil.mavlink_connection(str(p)))
    by = defaultdict(list)
    for m in msgs:
        by[m.get_type()].append(m)
    assert set(by) >= EXPECTED
    cnt = Counter(m.get_type() for m in msgs)
    assert cnt["HEARTBEAT"] == 2  # 1 Hz over 2 s
    assert cnt["ATTITUDE_QUATERNION"] == 100 and cnt["LOCAL_POSITION_NED"] == 100  # 50 Hz
    assert cnt["NAMED_VALUE_FLOAT"] == 2 * 20  # two names at 10 Hz

    lp = by["LOCAL_POSITION_NED"][0]
    assert (lp.x, lp.y, lp.z) == pytest.approx((2.0, 1.0, -3.0))
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx((-0.25, 0.5, -1.0))
    aq = by["ATTITUDE_QUATERNION"][3]
    assert aq.time_boot_ms == 60
    assert np.allclose(np.abs([aq.q1, aq.q2, aq.q3, aq.q4]), [S, 0, 0, S], atol=1e-6)
    assert (aq.rollspeed, aq.pitchspeed, aq.yawspeed) == pytest.approx((0.1, -0.2, -0.3))
    ao = by["ACTUATOR_OUTPUT_STATUS"][0]
    assert ao.actuator[:8] == pytest.approx([1200, -300, 50, 1600, 1250, -350, 0, 1750])
    named = defaultdict(list)
    for m in by["NAMED_VALUE_FLOAT"]:
        named[m.name].append((m.time_boot_ms, m.value))
    assert set(named) == {"mode", "eso"}
    assert all(v == pytest.approx(50.0) for _, v in named["eso"])  # xy norm of (30, 40)
    modes = dict(named["mode"])
    assert modes[900] == 0.0 and modes[1000] == 1.0
    hb = by["HEARTBEAT"][1]
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR and hb.custom_mode == 1
    assert hb.get_srcSystem() == 1
    # record timestamps are start + sim time
    assert by["HEARTBEAT"][1]._timestamp == pytest.approx(1001.0)


def test_tlog_rates_configurable(tmp_path):
    p = write_tlog(hand_log(1.0), tmp_path / "r.tlog", rates_hz={"state": 10.0, "named": 2.0})
    cnt = Counter(m.get_type() for m in read_all(mavutil.mavlink_connection(str(p))))
    assert cnt["ATTITUDE_QUATERNION"] == 10 and cnt["NAMED_VALUE_FLOAT"] == 4
    with pytest.raises(ValueError):
        write_tlog(hand_log(0.1), tmp_path / "x.tlog", rates_hz={"bogus": 1.0})


def _free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_streamer_rate_limit_counts_frames():
    port = _free_udp_port()  # nobody listens: UDP send still succeeds
    with MavlinkStreamer(f"udpout:127.0.0.1:{port}") as st:
        log = hand_log(1.0)
        sent = sum(st.tick_row(r) for r in log.data)
    # 1 heartbeat + 50 x (ATTITUDE_QUATERNION, ATTITUDE, LOCAL_POSITION_NED, ACTUATOR_OUTPUT_STATUS)
    # + 10 x (mode, eso)
    assert sent == 1 + 50 * 4 + 10 * 2 == st.frames_sent


def test_streamer_realtime_pacing_with_fake_clock():
    now = [0.0]
    sleeps = []

    def sleep(dt):
        sleeps.append(dt)
        now[0] += dt

    port = _free_udp_port()
    st = MavlinkStreamer(f"udpout:127.0.0.1:{port}", realtime=True, clock=lambda: now[0], sleep=sleep)
    try:
        log = hand_log(0.1)
        for r in log.data[:10]:
            st.tick_row(r)
            now[0] += 0.0005  # the simulation itself takes 0.5 ms per 2 ms tick
    finally:
        st.close()
    assert len(sleeps) == 9
    assert np.allclose(sleeps, 0.0015)


def test_loopback_stream_received(tmp_path):
    port = _free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    # "udp:" in the project's url means "send to" (see MavlinkStreamer)
    st = MavlinkStreamer(f"udp:127.0.0.1:{port}", tlog_path=tmp_path / "live.tlog")
    assert st.url.startswith("udpout:")
    seen = defaultdict(list)
    log = hand_log(2.0)
    deadline = time.monotonic() + 10.0
    try:
        for r in log.data:  # bounded: 1000 ticks
            st.tick_row(r)
            while True:
                m = listener.recv_match(blocking=False)
                if m is None:
                    break
                seen[m.get_type()].append(m)
            if set(seen) >= EXPECTED or time.monotonic() > deadline:
                break
        end = time.monotonic() + 1.0
        while not set(seen) >= EXPECTED and time.monotonic() < end:
            m = listener.recv_match(blocking=True, timeout=0.1)
            if m is not None:
                seen[m.get_type()].append(m)
    finally:
        st.close()
        listener.close()
    assert set(seen) >= EXPECTED, set(seen)
    lp = seen["LOCAL_POSITION_NED"][0]
    assert (lp.x, lp.y, lp.z) == pytest.approx((2.0, 1.0, -3.0))
    assert any(m.name == "eso" and m.value == pytest.approx(50.0) for m in seen["NAMED_VALUE_FLOAT"])
    # the optional live tlog is readable too
    types = {m.get_type() for m in read_all(mavutil.mavlink_connection(str(tmp_path / "live.tlog")))}
    assert {"HEARTBEAT", "ATTITUDE_QUATERNION"} <= types
    assert mavlink_io.os.environ["MAVLINK20"] == "1"
