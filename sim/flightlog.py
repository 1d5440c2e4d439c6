"""What a simulation run records: one row per attitude tick, plus events.

Frames and units: world ENU (z up), body FLU, SI; quaternion w-first Hamilton body->world;
motor speeds in rad/s, signed (negative = reversed thrust); ESO estimate as angular
acceleration in rad/s^2 (I^-1 tau_hat, body frame).

    rec = FlightLogRecorder(w_max_rad_s=1750.0, meta={"scenario": "flip"})
    for each tick:
        rec.append(t_s, pos, vel, quat, omega, motors, motors_cmd, mode, eso)
    rec.add_flip(t_s, "command")          # or "disturbance"
    rec.set_disturbance_onset(t_s)
    log = rec.finish()
    write_csv(log, "run.csv"); log2 = read_csv("run.csv")
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "COLUMNS",
    "COL",
    "FLIP_CAUSES",
    "FlipEvent",
    "FlightLog",
    "FlightLogRecorder",
    "write_csv",
    "read_csv",
]

COLUMNS: tuple[str, ...] = (
    "t_s",
    "px",
    "py",
    "pz",
    "vx",
    "vy",
    "vz",
    "qw",
    "qx",
    "qy",
    "qz",
    "wx",
    "wy",
    "wz",
    "m1",
    "m2",
    "m3",
    "m4",
    "m1_cmd",
    "m2_cmd",
    "m3_cmd",
    "m4_cmd",
    "mode",
    "eso_x",
    "eso_y",
    "eso_z",
)
COL: dict[str, int] = {name: i for i, name in enumerate(COLUMNS)}
NCOL = len(COLUMNS)

FLIP_CAUSES = ("command", "disturbance")
MODE_NORMAL = 0
MODE_REVERSED = 1

_CSV_MAGIC = "bdq-flightlog"
_CSV_VERSION = 1


@dataclass(frozen=True)
class FlipEvent:
    """A flip started at t_s (for "command": the tick the flip was commanded; for
    "disturbance": the tick the switching logic fired)."""

    t_s: float
    cause: str  # "command" | "disturbance"

    def __post_init__(self):
        if self.cause not in FLIP_CAUSES:
            raise ValueError(f"flip cause must be one of {FLIP_CAUSES}, got {self.cause!r}")
        if not math.isfinite(self.t_s):
            raise ValueError(f"flip time must be finite, got {self.t_s!r}")

    def to_dict(self) -> dict:
        return {"t_s": float(self.t_s), "cause": self.cause}


@dataclass(frozen=True, eq=False)
class FlightLog:
    """A finished run. `data` is (N, len(COLUMNS)) float64, one row per attitude tick.

    Column access: log["pz"] or log.pz (views into data); groups: log.t, log.pos, log.vel,
    log.quat, log.omega, log.motors, log.motors_cmd, log.mode (int), log.eso."""

    data: np.ndarray
    flips: tuple[FlipEvent, ...] = ()
    disturbance_onset_s: float | None = None
    w_max_rad_s: float | None = None
    meta: Mapping[str, str | float | int | bool] = field(default_factory=dict)

    def __post_init__(self):
        d = np.asarray(self.data, dtype=float)
        if d.ndim != 2 or d.shape[1] != NCOL:
            raise ValueError(f"FlightLog.data must be (N, {NCOL}), got {d.shape}")
        object.__setattr__(self, "data", d)
        object.__setattr__(self, "flips", tuple(sorted(self.flips, key=lambda e: e.t_s)))

    # --- access
    def __len__(self) -> int:
        return self.data.shape[0]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, COL[name]]

    def __getattr__(self, name: str) -> np.ndarray:
        # only called when normal lookup fails: expose columns as attributes
        if name in COL:
            return self.data[:, COL[name]]
        raise AttributeError(name)

    @property
    def t(self) -> np.ndarray:
        return self.data[:, 0]

    @property
    def pos(self) -> np.ndarray:
        return self.data[:, 1:4]

    @property
    def vel(self) -> np.ndarray:
        return self.data[:, 4:7]

    @property
    def quat(self) -> np.ndarray:
        return self.data[:, 7:11]

    @property
    def omega(self) -> np.ndarray:
        return self.data[:, 11:14]

    @property
    def motors(self) -> np.ndarray:
        return self.data[:, 14:18]

    @property
    def motors_cmd(self) -> np.ndarray:
        return self.data[:, 18:22]

    @property
    def mode(self) -> np.ndarray:
        return self.data[:, 22].astype(np.int64)

    @property
    def eso(self) -> np.ndarray:
        return self.data[:, 23:26]

    @property
    def dt_s(self) -> float:
        """Median tick interval (nan for fewer than 2 rows)."""
        if len(self) < 2:
            return float("nan")
        return float(np.median(np.diff(self.t)))

    def commanded_flips(self) -> list[FlipEvent]:
        return [e for e in self.flips if e.cause == "command"]


class FlightLogRecorder:
    """Appends one row per tick into a preallocated array that doubles when full."""

    def __init__(
        self,
        capacity: int = 4096,
        *,
        w_max_rad_s: float | None = None,
        meta: Mapping[str, str | float | int | bool] | None = None,
    ):
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self._buf = np.empty((int(capacity), NCOL))
        self._n = 0
        self._last_t = -math.inf
        self._flips: list[FlipEvent] = []
        self._onset: float | None = None
        self.w_max_rad_s = w_max_rad_s
        self.meta = dict(meta or {})

    def __len__(self) -> int:
        return self._n

    @property
    def capacity(self) -> int:
        return self._buf.shape[0]

    def _row(self, t_s: float) -> np.ndarray:
        if not t_s >= self._last_t:  # also rejects nan
            raise ValueError(f"time must not decrease: {t_s!r} after {self._last_t!r}")
        self._last_t = t_s
        if self._n == self._buf.shape[0]:
            grown = np.empty((2 * self._buf.shape[0], NCOL))
            grown[: self._n] = self._buf
            self._buf = grown
        row = self._buf[self._n]
        self._n += 1
        return row

    def append(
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
    ) -> None:
        """One tick: pos/vel ENU [m, m/s], quat w-first body->world, omega body FLU [rad/s],
        motors/motors_cmd signed [rad/s], mode 0 normal / 1 reversed, eso [rad/s^2] body."""
        if mode not in (MODE_NORMAL, MODE_REVERSED):
            raise ValueError(f"mode must be 0 or 1, got {mode!r}")
        t_s = float(t_s)
        row = self._row(t_s)
        row[0] = t_s
        row[1:4] = pos
        row[4:7] = vel
        row[7:11] = quat
        row[11:14] = omega
        row[14:18] = motors
        row[18:22] = motors_cmd
        row[22] = mode
        row[23:26] = eso

    def append_row(self, row: Sequence[float]) -> None:
        """One tick as a full row in COLUMNS order."""
        r = np.asarray(row, dtype=float)
        if r.shape != (NCOL,):
            raise ValueError(f"row must have {NCOL} values, got shape {r.shape}")
        if r[22] not in (MODE_NORMAL, MODE_REVERSED):
            raise ValueError(f"mode must be 0 or 1, got {r[22]!r}")
        self._row(float(r[0]))[:] = r

    def extend(self, rows: np.ndarray) -> None:
        """Many ticks at once, as full rows in COLUMNS order (what append_row checks, for all)."""
        r = np.asarray(rows, dtype=float)
        if r.ndim != 2 or r.shape[1] != NCOL:
            raise ValueError(f"rows must be (N, {NCOL}), got shape {r.shape}")
        if not len(r):
            return
        t = r[:, 0]
        if not (t[0] >= self._last_t and np.all(t[1:] >= t[:-1])):  # also rejects nan
            raise ValueError("time must not decrease")
        if not np.all((r[:, 22] == MODE_NORMAL) | (r[:, 22] == MODE_REVERSED)):
            raise ValueError("mode must be 0 or 1")
        need = self._n + len(r)
        if need > self._buf.shape[0]:
            grown = np.empty((max(need, 2 * self._buf.shape[0]), NCOL))
            grown[: self._n] = self._buf[: self._n]
            self._buf = grown
        self._buf[self._n : need] = r
        self._n = need
        self._last_t = float(t[-1])

    def add_flip(self, t_s: float, cause: str) -> None:
        self._flips.append(FlipEvent(float(t_s), cause))

    def set_disturbance_onset(self, t_s: float) -> None:
        self._onset = float(t_s)

    def finish(self) -> FlightLog:
        """The log so far (a copy: the recorder may go on)."""
        return FlightLog(
            data=self._buf[: self._n].copy(),
            flips=tuple(self._flips),
            disturbance_onset_s=self._onset,
            w_max_rad_s=self.w_max_rad_s,
            meta=dict(self.meta),
        )


# ----------------------------------------------------------------------------- CSV
def write_csv(log: FlightLog, path: str | Path) -> Path:
    """CSV with one JSON comment line (events and metadata), a header row, then rows.
    Floats are written with 17 significant digits: read_csv gives the same numbers back."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = {
        "version": _CSV_VERSION,
        "flips": [e.to_dict() for e in log.flips],
        "disturbance_onset_s": log.disturbance_onset_s,
        "w_max_rad_s": log.w_max_rad_s,
        "meta": dict(log.meta),
    }
    with open(path, "w", newline="") as f:
        f.write(f"# {_CSV_MAGIC} {json.dumps(head, sort_keys=True)}\n")
        f.write(",".join(COLUMNS) + "\n")
        if len(log):
            np.savetxt(f, log.data, fmt="%.17g", delimiter=",")
    return path


def read_csv(path: str | Path) -> FlightLog:
    path = Path(path)
    with open(path) as f:
        first = f.readline()
        if not first.startswith(f"# {_CSV_MAGIC} "):
            raise ValueError(f"{path}: not a {_CSV_MAGIC} CSV (first line {first[:40]!r})")
        head = json.loads(first[len(f"# {_CSV_MAGIC} ") :])
        if head.get("version") != _CSV_VERSION:
            raise ValueError(f"{path}: unsupported version {head.get('version')!r}")
        cols = f.readline().strip().split(",")
        if tuple(cols) != COLUMNS:
            raise ValueError(f"{path}: columns {cols} differ from {list(COLUMNS)}")
        body = f.read()
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2) if body.strip() else np.empty((0, NCOL))
    return FlightLog(
        data=data,
        flips=tuple(FlipEvent(float(e["t_s"]), e["cause"]) for e in head["flips"]),
        disturbance_onset_s=head["disturbance_onset_s"],
        w_max_rad_s=head["w_max_rad_s"],
        meta=head.get("meta", {}),
    )


# ----------------------------------------------------------------------------- synthetic
def synthetic_flip_log(
    flip_times_s: Sequence[float] = (1.0, 4.0),
    *,
    duration_s: float = 7.0,
    dt_s: float = 0.002,
    flip_duration_s: float = 0.6,
    overshoot_frac: float = 0.0,
    altitude_m: float = 2.0,
    altitude_drop_m: float = 0.6,
    w_max_rad_s: float = 1750.0,
    hover_fraction: float = 0.71,
) -> FlightLog:
    """A kinematically simple, hand-made flip log for demos, plots and format tests (not a
    simulation): the vehicle hovers at (0, 0, altitude_m), and at each time in flip_times_s it
    is commanded to flip 180 deg about the world x axis (up->down, then down->up, ...).
    The rotation angle follows a smoothstep over flip_duration_s, optionally overshooting by
    about overshoot_frac*180 deg and settling; the altitude dips by altitude_drop_m (a smooth bump
    centred in the flip); motors run at +-hover_fraction*w_max with a torque pattern during
    the flip, and the mode switches at the command. Omega and velocity are consistent
    derivatives of the attitude and position."""
    n = int(round(duration_s / dt_s)) + 1
    t = np.arange(n) * dt_s
    phi = np.zeros(n)  # rotation about world x: 0 = upright, pi = inverted
    mode = np.zeros(n)
    z = np.full(n, float(altitude_m))
    up = True
    for tf in sorted(flip_times_s):
        s = np.clip((t - tf) / flip_duration_s, 0.0, 1.0)
        step = s * s * s * (s * (6 * s - 15) + 10)  # smootherstep 0..1
        # overshoot: a bump that peaks after the nominal end and decays
        tau = np.clip(t - tf - 0.8 * flip_duration_s, 0.0, None)
        x = tau / (0.15 * flip_duration_s)
        bump = overshoot_frac * x**3 * np.exp(3.0 * (1.0 - x))  # peak 1 at x = 1, C2 at 0
        sign = 1.0 if up else -1.0
        phi = phi + sign * math.pi * (step + bump * (t >= tf))
        mode[t >= tf] = 0.0 if not up else 1.0
        up = not up
        zc = tf + 0.5 * flip_duration_s
        z = z - altitude_drop_m * np.exp(-0.5 * ((t - zc) / (0.12 * flip_duration_s)) ** 2)
    quat = np.stack([np.cos(phi / 2), np.sin(phi / 2), np.zeros(n), np.zeros(n)], axis=1)
    omega_x = np.gradient(phi, t)
    # body rate of a rotation about world x = rotation about body x (same axis): FLU x
    vz = np.gradient(z, t)
    alpha = np.gradient(omega_x, t)
    hover = hover_fraction * w_max_rad_s
    sgn = np.where(mode > 0.5, -1.0, 1.0)
    # torque pattern: motors 1/4 (right side, y<0) vs 2/3 (left side, y>0) for roll torque
    dw = np.clip(alpha * 40.0, -0.6 * w_max_rad_s, 0.6 * w_max_rad_s)
    base = sgn * hover
    m1 = np.clip(base - dw, -w_max_rad_s, w_max_rad_s)
    m4 = np.clip(base - dw, -w_max_rad_s, w_max_rad_s)
    m2 = np.clip(base + dw, -w_max_rad_s, w_max_rad_s)
    m3 = np.clip(base + dw, -w_max_rad_s, w_max_rad_s)
    motors = np.stack([m1, m2, m3, m4], axis=1)
    eso = np.zeros((n, 3))
    eso[:, 0] = 2.0 * np.sin(2 * math.pi * 0.7 * t)
    eso[:, 1] = 1.5 * np.cos(2 * math.pi * 0.4 * t)
    data = np.column_stack(
        [
            t,
            np.zeros(n),
            np.zeros(n),
            z,
            np.zeros(n),
            np.zeros(n),
            vz,
            quat,
            omega_x,
            np.zeros(n),
            np.zeros(n),
            motors,
            motors,
            mode,
            eso,
        ]
    )
    return FlightLog(
        data=data,
        flips=tuple(FlipEvent(float(tf), "command") for tf in flip_times_s),
        w_max_rad_s=w_max_rad_s,
        meta={"scenario": "synthetic_flip"},
    )
