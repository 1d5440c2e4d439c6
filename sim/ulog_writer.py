"""Write a FlightLog as a PX4 ULog file (.ulg), in PX4's frames (NED world, FRD body).

Written from the format spec (docs.px4.io, "ULog File Format"), not through pyulog's
internals: header (magic, version 1, start timestamp), a Flag Bits message (first, no flags),
Format ('F') and Info ('I') messages, then Add-Logged ('A') subscriptions and a data section
of Data ('D'), Logging ('L') and Sync ('S') messages in timestamp order. Little endian.

Topics (field names/types from PX4's msg/*.msg; fields in the order PX4's generator lays them
out: 8-byte fields first, then 4, 2, 1 - trailing padding omitted as PX4's logger does):
    vehicle_attitude           timestamp, timestamp_sample, q[4] (FRD->NED), delta_q_reset[4],
                               quat_reset_counter
    vehicle_angular_velocity   timestamp, timestamp_sample, xyz[3] (FRD, rad/s),
                               xyz_derivative[3] (rad/s^2, finite differences)
    vehicle_local_position     timestamp, timestamp_sample, x, y, z, vx, vy, vz (NED), heading,
                               xy_valid, z_valid, v_xy_valid, v_z_valid
    actuator_motors            timestamp, timestamp_sample, control[12] (commanded w / w_max in
                               [-1, 1], unused = NaN), reversible_flags
    bdq_status (this project)  timestamp, motor_speed_rad_s[4] (measured), motor_speed_cmd_rad_s[4],
                               eso_frd_rad_s2[3], eso_xy_rad_s2, mode (0 normal, 1 reversed)
Flip events and the disturbance onset are Logging messages (level INFO).

Timestamps: t0_us + round(t_s * 1e6) microseconds.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .flightlog import FlightLog
from .frames import enu_to_ned, euler_zyx_from_quat, flu_to_frd, quat_flu_enu_to_frd_ned

__all__ = ["write_ulog", "TOPIC_FIELDS", "ULOG_TOPICS"]

_MAGIC = b"\x55\x4c\x6f\x67\x01\x12\x35"
_VERSION = 1
_SYNC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"

_NP = {
    "uint64_t": "<u8",
    "int64_t": "<i8",
    "uint32_t": "<u4",
    "int32_t": "<i4",
    "uint16_t": "<u2",
    "int16_t": "<i2",
    "uint8_t": "u1",
    "int8_t": "i1",
    "float": "<f4",
    "double": "<f8",
    "bool": "u1",
    "char": "S1",
}

# (ulog type, name, array length; 0 = scalar)
TOPIC_FIELDS: dict[str, tuple[tuple[str, str, int], ...]] = {
    "vehicle_attitude": (
        ("uint64_t", "timestamp", 0),
        ("uint64_t", "timestamp_sample", 0),
        ("float", "q", 4),
        ("float", "delta_q_reset", 4),
        ("uint8_t", "quat_reset_counter", 0),
    ),
    "vehicle_angular_velocity": (
        ("uint64_t", "timestamp", 0),
        ("uint64_t", "timestamp_sample", 0),
        ("float", "xyz", 3),
        ("float", "xyz_derivative", 3),
    ),
    "vehicle_local_position": (
        ("uint64_t", "timestamp", 0),
        ("uint64_t", "timestamp_sample", 0),
        ("float", "x", 0),
        ("float", "y", 0),
        ("float", "z", 0),
        ("float", "vx", 0),
        ("float", "vy", 0),
        ("float", "vz", 0),
        ("float", "heading", 0),
        ("bool", "xy_valid", 0),
        ("bool", "z_valid", 0),
        ("bool", "v_xy_valid", 0),
        ("bool", "v_z_valid", 0),
    ),
    "actuator_motors": (
        ("uint64_t", "timestamp", 0),
        ("uint64_t", "timestamp_sample", 0),
        ("float", "control", 12),
        ("uint16_t", "reversible_flags", 0),
    ),
    "bdq_status": (
        ("uint64_t", "timestamp", 0),
        ("float", "motor_speed_rad_s", 4),
        ("float", "motor_speed_cmd_rad_s", 4),
        ("float", "eso_frd_rad_s2", 3),
        ("float", "eso_xy_rad_s2", 0),
        ("uint8_t", "mode", 0),
    ),
}
ULOG_TOPICS = tuple(TOPIC_FIELDS)

_LOG_INFO = ord("6")  # ULog log levels are ASCII '0' (emergency) .. '7' (debug)


@dataclass(frozen=True)
class _Topic:
    name: str
    msg_id: int
    fields: tuple[tuple[str, str, int], ...]

    def format_message(self) -> bytes:
        parts = [f"{typ}[{n}] {name};" if n else f"{typ} {name};" for typ, name, n in self.fields]
        return f"{self.name}:{''.join(parts)}".encode("ascii")

    def dtype(self) -> np.dtype:
        """Full 'D' message: header (size, type), msg_id, payload; packed."""
        dt = [("_size", "<u2"), ("_type", "u1"), ("_msg_id", "<u2")]
        for typ, name, n in self.fields:
            dt.append((name, _NP[typ], (n,)) if n else (name, _NP[typ]))
        return np.dtype(dt)


def _msg(msg_type: str, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError("ULog message too long")
    return struct.pack("<HB", len(payload), ord(msg_type)) + payload


def _info(key_type: str, key: str, value: bytes) -> bytes:
    k = f"{key_type} {key}".encode("ascii")
    return _msg("I", struct.pack("<B", len(k)) + k + value)


def _info_str(key: str, value: str) -> bytes:
    v = value.encode("utf-8")
    return _info(f"char[{len(v)}]", key, v)


def _decimate(t: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Row indices keeping at most one row per 1/rate_hz (the first row always)."""
    if rate_hz is None or len(t) == 0:
        return np.arange(len(t))
    if rate_hz <= 0:
        raise ValueError("rate must be positive")
    period = 1.0 / rate_hz
    slot = np.floor((t - t[0]) / period + 1e-9).astype(np.int64)
    keep = np.concatenate([[True], slot[1:] != slot[:-1]])
    return np.flatnonzero(keep)


def write_ulog(
    log: FlightLog,
    path: str | Path,
    *,
    w_max_rad_s: float | None = None,
    reversible: bool = True,
    t0_us: int = 0,
    rates_hz: Mapping[str, float | None] | None = None,
    sys_name: str = "bdq-control sim",
) -> Path:
    """Write `log` to `path` (.ulg). w_max_rad_s defaults to log.w_max_rad_s. rates_hz maps a
    topic name to a logging rate (default: every tick for every topic)."""
    path = Path(path)
    n = len(log)
    if n == 0:
        raise ValueError("empty log")
    w_max = w_max_rad_s if w_max_rad_s is not None else log.w_max_rad_s
    if w_max is None or not w_max > 0:
        raise ValueError("w_max_rad_s is needed (argument or log.w_max_rad_s)")
    rates = dict(rates_hz or {})
    unknown = set(rates) - set(TOPIC_FIELDS)
    if unknown:
        raise ValueError(f"unknown topics in rates_hz: {sorted(unknown)}")
    if t0_us < 0:
        raise ValueError("t0_us must be >= 0")

    t = log.t
    ts = (int(t0_us) + np.rint(t * 1e6)).astype(np.int64)
    if ts[0] < 0:
        raise ValueError("timestamps before 0 us: raise t0_us")
    ts = ts.astype(np.uint64)

    q_ned = quat_flu_enu_to_frd_ned(log.quat)
    w_frd = flu_to_frd(log.omega)
    dw_frd = np.gradient(w_frd, t, axis=0) if n >= 2 else np.zeros_like(w_frd)
    p_ned = enu_to_ned(log.pos)
    v_ned = enu_to_ned(log.vel)
    heading = euler_zyx_from_quat(q_ned)[:, 2]
    eso_frd = flu_to_frd(log.eso)

    topics = [_Topic(name, i, f) for i, (name, f) in enumerate(TOPIC_FIELDS.items())]
    messages: list[tuple[int, int, bytes]] = []  # (timestamp, order, bytes)

    for order, tp in enumerate(topics):
        idx = _decimate(t, rates.get(tp.name))
        dt = tp.dtype()
        a = np.zeros(len(idx), dtype=dt)
        a["_size"] = dt.itemsize - 3
        a["_type"] = ord("D")
        a["_msg_id"] = tp.msg_id
        a["timestamp"] = ts[idx]
        if "timestamp_sample" in dt.names:
            a["timestamp_sample"] = ts[idx]
        if tp.name == "vehicle_attitude":
            a["q"] = q_ned[idx]
        elif tp.name == "vehicle_angular_velocity":
            a["xyz"] = w_frd[idx]
            a["xyz_derivative"] = dw_frd[idx]
        elif tp.name == "vehicle_local_position":
            for j, c in enumerate("xyz"):
                a[c] = p_ned[idx, j]
                a["v" + c] = v_ned[idx, j]
            a["heading"] = heading[idx]
            for c in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"):
                a[c] = 1
        elif tp.name == "actuator_motors":
            ctrl = np.full((len(idx), 12), np.nan)
            ctrl[:, :4] = np.clip(log.motors_cmd[idx] / w_max, -1.0, 1.0)
            a["control"] = ctrl
            a["reversible_flags"] = 0b1111 if reversible else 0
        elif tp.name == "bdq_status":
            a["motor_speed_rad_s"] = log.motors[idx]
            a["motor_speed_cmd_rad_s"] = log.motors_cmd[idx]
            a["eso_frd_rad_s2"] = eso_frd[idx]
            a["eso_xy_rad_s2"] = np.hypot(log.eso[idx, 0], log.eso[idx, 1])
            a["mode"] = log.mode[idx]
        raw = a.tobytes()
        size = dt.itemsize
        for k in range(len(idx)):
            messages.append((int(ts[idx[k]]), order, raw[k * size : (k + 1) * size]))

    # events as logged strings
    def _logmsg(t_s: float, text: str) -> tuple[int, int, bytes]:
        tus = int(t0_us + round(t_s * 1e6))
        payload = struct.pack("<BQ", _LOG_INFO, tus) + text.encode("utf-8")
        return (tus, -1, _msg("L", payload))

    for e in log.flips:
        messages.append(_logmsg(e.t_s, f"flip ({e.cause}) at t={e.t_s:.3f} s"))
    if log.disturbance_onset_s is not None:
        messages.append(_logmsg(log.disturbance_onset_s, f"disturbance onset at t={log.disturbance_onset_s:.3f} s"))

    # a sync marker once per second of log time (helps readers resynchronise)
    t_first, t_last = int(ts[0]), int(ts[-1])
    for tus in range(t_first, t_last + 1, 1_000_000):
        messages.append((tus, -2, _msg("S", _SYNC)))

    messages.sort(key=lambda m: (m[0], m[1]))

    out = bytearray()
    out += _MAGIC + struct.pack("<B", _VERSION) + struct.pack("<Q", t_first)
    # Flag Bits: must be the first message; no compat/incompat flags, no appended data
    out += _msg("B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
    for tp in topics:
        out += _msg("F", tp.format_message())
    out += _info_str("sys_name", sys_name)
    out += _info_str("ver_hw", "SITL")
    out += _info_str("sys_os_name", "bdq-control")
    out += _info("float", "bdq_w_max_rad_s", struct.pack("<f", float(w_max)))
    for key, val in sorted(log.meta.items()):
        key = re.sub(r"[^A-Za-z0-9_]", "_", str(key))
        if isinstance(val, str):
            out += _info_str(f"bdq_{key}", val)
        elif isinstance(val, bool):
            out += _info("uint8_t", f"bdq_{key}", struct.pack("<B", int(val)))
        elif isinstance(val, int) and -(2**31) <= val < 2**31:
            out += _info("int32_t", f"bdq_{key}", struct.pack("<i", val))
        elif isinstance(val, int) and -(2**63) <= val < 2**63:  # a seed beyond int32
            out += _info("int64_t", f"bdq_{key}", struct.pack("<q", val))
        elif isinstance(val, int):
            out += _info_str(f"bdq_{key}", str(val))
        elif isinstance(val, float) and math.isfinite(val):
            out += _info("float", f"bdq_{key}", struct.pack("<f", val))
    for tp in topics:
        name = tp.name.encode("ascii")
        out += _msg("A", struct.pack("<BH", 0, tp.msg_id) + name)
    for _, _, b in messages:
        out += b

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(out))
    return path
