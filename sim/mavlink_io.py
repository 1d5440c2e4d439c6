"""MAVLink 2 output of a run: a telemetry log file (.tlog) and a live UDP stream.

Frames at this edge are PX4/MAVLink's: LOCAL_POSITION_NED in NED, attitude FRD->NED
(through sim.frames, the one conversion module).

Messages (system 1, component 1 by default):
    HEARTBEAT             1 Hz, MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_GENERIC, armed, ACTIVE
    ATTITUDE_QUATERNION   q1..q4 = w,x,y,z (FRD->NED), roll/pitch/yawspeed (FRD, rad/s)
    ATTITUDE              the same as ZYX Euler angles (what MAVProxy's console and many
                          ground-station widgets read)
    LOCAL_POSITION_NED    x, y, z, vx, vy, vz
    ACTUATOR_OUTPUT_STATUS actuator[0:4] = measured motor speeds, actuator[4:8] = commanded,
                          signed rad/s (raw outputs, not normalised); active = 0xFF
    NAMED_VALUE_FLOAT     "mode" (0 normal, 1 reversed), "eso" (|I^-1 tau_hat|_xy, rad/s^2)
Default rates: state messages 50 Hz, named values 10 Hz, heartbeat 1 Hz (in sim time).

A .tlog record is an 8-byte big-endian timestamp in microseconds followed by the raw frame
(pymavlink's setup_logfile() does nothing on UDP links, so the file is written here).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before any pymavlink import: MAVLink 2 with extensions

import math  # noqa: E402
import struct  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from .flightlog import FlightLog  # noqa: E402
from .frames import (  # noqa: E402
    enu_to_ned,
    euler_zyx_from_quat,
    flu_to_frd,
    quat_flu_enu_to_frd_ned,
)

__all__ = ["MavlinkEncoder", "MavlinkStreamer", "write_tlog", "DEFAULT_RATES_HZ"]

DEFAULT_RATES_HZ = {"state": 50.0, "named": 10.0, "heartbeat": 1.0}


class _Schedule:
    """Decides, from sim time, which message groups are due (one slot per period)."""

    def __init__(self, rates_hz: dict[str, float]):
        for k, v in rates_hz.items():
            if not v > 0:
                raise ValueError(f"rate {k!r} must be positive, got {v!r}")
        self.period = {k: 1.0 / v for k, v in rates_hz.items()}
        self.last_slot: dict[str, int | None] = {k: None for k in rates_hz}
        self.t0: float | None = None

    def due(self, t_s: float) -> set[str]:
        if self.t0 is None:
            self.t0 = t_s
        out = set()
        for k, p in self.period.items():
            slot = int(math.floor((t_s - self.t0) / p + 1e-9))
            if self.last_slot[k] is None or slot > self.last_slot[k]:
                self.last_slot[k] = slot
                out.add(k)
        return out


class MavlinkEncoder:
    """Turns one tick of state (project frames: ENU/FLU) into MAVLink 2 frames (bytes)."""

    def __init__(self, system_id: int = 1, component_id: int = 1):
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

    def _pack(self, msg) -> bytes:
        return bytes(msg.pack(self.mav))

    def heartbeat(self, mode: int) -> bytes:
        m = mavlink2
        return self._pack(
            self.mav.heartbeat_encode(
                m.MAV_TYPE_QUADROTOR,
                m.MAV_AUTOPILOT_GENERIC,
                m.MAV_MODE_FLAG_SAFETY_ARMED | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                int(mode),
                m.MAV_STATE_ACTIVE,
            )
        )

    def state(self, t_s, pos, vel, quat, omega, motors, motors_cmd) -> list[bytes]:
        tb_ms = int(round(t_s * 1e3)) & 0xFFFFFFFF
        q = quat_flu_enu_to_frd_ned(np.asarray(quat, dtype=float))
        w = flu_to_frd(np.asarray(omega, dtype=float))
        p = enu_to_ned(np.asarray(pos, dtype=float))
        v = enu_to_ned(np.asarray(vel, dtype=float))
        rpy = euler_zyx_from_quat(q)
        act = [0.0] * 32
        act[0:4] = [float(x) for x in motors]
        act[4:8] = [float(x) for x in motors_cmd]
        return [
            self._pack(self.mav.attitude_quaternion_encode(tb_ms, *(float(x) for x in q), *(float(x) for x in w))),
            self._pack(self.mav.attitude_encode(tb_ms, *(float(x) for x in rpy), *(float(x) for x in w))),
            self._pack(self.mav.local_position_ned_encode(tb_ms, *(float(x) for x in p), *(float(x) for x in v))),
            self._pack(self.mav.actuator_output_status_encode(int(round(t_s * 1e6)), 0xFF, act)),
        ]

    def named(self, t_s, mode: int, eso) -> list[bytes]:
        tb_ms = int(round(t_s * 1e3)) & 0xFFFFFFFF
        eso_xy = float(math.hypot(float(eso[0]), float(eso[1])))
        return [
            self._pack(self.mav.named_value_float_encode(tb_ms, b"mode", float(mode))),
            self._pack(self.mav.named_value_float_encode(tb_ms, b"eso", eso_xy)),
        ]


class _TickSender:
    """Shared per-tick logic: which groups are due -> list of frames."""

    def __init__(self, rates_hz, system_id, component_id):
        r = dict(DEFAULT_RATES_HZ)
        r.update(rates_hz or {})
        unknown = set(r) - set(DEFAULT_RATES_HZ)
        if unknown:
            raise ValueError(f"unknown rate groups {sorted(unknown)}; use {sorted(DEFAULT_RATES_HZ)}")
        self.schedule = _Schedule(r)
        self.enc = MavlinkEncoder(system_id, component_id)

    def frames(self, t_s, pos, vel, quat, omega, motors, motors_cmd, mode, eso) -> list[bytes]:
        due = self.schedule.due(float(t_s))
        out: list[bytes] = []
        if "heartbeat" in due:
            out.append(self.enc.heartbeat(mode))
        if "state" in due:
            out += self.enc.state(t_s, pos, vel, quat, omega, motors, motors_cmd)
        if "named" in due:
            out += self.enc.named(t_s, mode, eso)
        return out


def write_tlog(
    log: FlightLog,
    path: str | Path,
    *,
    rates_hz: dict[str, float] | None = None,
    start_unix_s: float = 0.0,
    system_id: int = 1,
    component_id: int = 1,
) -> Path:
    """Write `log` as a MAVLink 2 .tlog. Record timestamps are start_unix_s + t_s (µs, big
    endian); rates_hz overrides DEFAULT_RATES_HZ ("state", "named", "heartbeat")."""
    path = Path(path)
    sender = _TickSender(rates_hz, system_id, component_id)
    d = log.data
    out = bytearray()
    for i in range(len(log)):
        r = d[i]
        t_s = float(r[0])
        frames = sender.frames(t_s, r[1:4], r[4:7], r[7:11], r[11:14], r[14:18], r[18:22], int(r[22]), r[23:26])
        if frames:
            stamp = struct.pack(">Q", int(round((start_unix_s + t_s) * 1e6)))
            for f in frames:
                out += stamp
                out += f
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(out))
    return path


class MavlinkStreamer:
    """Live MAVLink 2 stream of the simulation, for QGroundControl / MAVProxy.

    Call tick(...) once per simulation tick; messages go out at rates_hz in sim time. With
    realtime=True, tick() also sleeps so that sim time does not run ahead of wall time.

    url: a pymavlink connection string. In pymavlink "udp:" means *listen*, which cannot send
    before a peer has talked to it, so "udp:HOST:PORT" is taken as "udpout:HOST:PORT" (send to
    HOST:PORT, where QGroundControl/MAVProxy listen). Other forms (udpout:, tcp:, ...) pass
    through unchanged."""

    def __init__(
        self,
        url: str = "udp:127.0.0.1:14550",
        *,
        rates_hz: dict[str, float] | None = None,
        realtime: bool = False,
        system_id: int = 1,
        component_id: int = 1,
        tlog_path: str | Path | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        from pymavlink import mavutil  # MAVLINK20 is set at the top of this module

        if url.startswith("udp:"):
            url = "udpout:" + url[len("udp:") :]
        self.url = url
        self._sender = _TickSender(rates_hz, system_id, component_id)
        self._conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id)
        self.realtime = realtime
        self._clock = clock
        self._sleep = sleep
        self._wall0: float | None = None
        self._sim0: float | None = None
        # open for the link's lifetime (written each tick, closed by close()): no `with` block fits
        self._tlog = open(tlog_path, "wb") if tlog_path is not None else None  # noqa: SIM115
        self.frames_sent = 0

    def tick(
        self,
        t_s: float,
        pos: Sequence[float],
        vel: Sequence[float],
        quat: Sequence[float],
        omega: Sequence[float],
        motors: Sequence[float],
        motors_cmd: Sequence[float],
        mode: int,
        eso: Sequence[float],
    ) -> int:
        """Send what is due at sim time t_s (same arguments as FlightLogRecorder.append).
        Returns the number of frames sent."""
        if self.realtime:
            now = self._clock()
            if self._wall0 is None:
                self._wall0, self._sim0 = now, float(t_s)
            ahead = (float(t_s) - self._sim0) - (now - self._wall0)
            if ahead > 0:
                self._sleep(ahead)
        frames = self._sender.frames(t_s, pos, vel, quat, omega, motors, motors_cmd, mode, eso)
        if frames and self._tlog is not None:
            stamp = struct.pack(">Q", int(round(time.time() * 1e6)))
            for f in frames:
                self._tlog.write(stamp + f)
        for f in frames:
            self._conn.write(f)
        self.frames_sent += len(frames)
        return len(frames)

    def tick_row(self, row: Sequence[float]) -> int:
        """tick() from a FlightLog row (COLUMNS order)."""
        r = np.asarray(row, dtype=float)
        return self.tick(float(r[0]), r[1:4], r[4:7], r[7:11], r[11:14], r[14:18], r[18:22], int(r[22]), r[23:26])

    def close(self) -> None:
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
