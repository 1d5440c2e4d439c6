"""Scalar results of one run (what goes into metrics.json).

Definitions (all angles from the logged attitude, world ENU z-up):
- b3 = R(q) e_z, the body z axis in the world.
- tilt error: angle between b3 and the desired axis, +e_z when the logged mode is normal (0),
  -e_z when reversed (1) (reversed flight: R_d <- R_d diag(1,-1,-1), docs/design.md §3.5). The mode
  is taken per tick from the log.
- recovery: the first instant t >= disturbance onset from which tilt error < tilt_tol_deg AND
  |Omega| < rate_tol_rad_s hold without a break for hold_s (the log must contain the whole
  hold); recovery_time_s = t - onset.
- elevation (the paper's "tilting angle between the body z axis and the world xy plane"):
  asin(b3_z), +pi/2 upright, -pi/2 inverted. Inside a commanded flip it is measured in the
  plane of the flip and unwrapped, so that passing beyond vertical shows as an excursion
  beyond +-pi/2 (asin alone would fold it back).
- flips (commanded only): window = [command, min(next command, command + flip_window_s)].
  Target = -pi/2 if the mode at the end of the window is reversed, else +pi/2 (if the mode
  did not change, the vertical opposite to the attitude at the command); start = -target.
  rise = first time after the command at which the elevation has covered 90 % of the
  180 deg (None if never; rise and overshoot are None too when the body was more than 45 deg
  from the start vertical at the command: an earlier flip never happened);
  overshoot = max excursion beyond the target as % of 180 deg (>= 0);
  altitude drop = pz at the command - min pz in the window.
- excursion (excursion_deg): the largest tilt error after the attitude has come back within
  EXCURSION_SETTLE_DEG of its mode's vertical, per segment: from the disturbance onset, and from
  each flip (EXCURSION_FLIP_SKIP_S after its start, in the flip's new mode) to the next. Counted
  from the segment's first return into that band (from its start if it never left it): a turn
  the controller made within a mode, not the hit's tilt nor a flip's own travel. None without an
  onset or a flip.
- hover quality, over the last hover_window_s of the log (None if a commanded flip or the
  disturbance onset falls inside it, or the log is shorter): per motor the standard deviation
  of its speed, the largest of the four (also as a fraction of the log's w_max), and the tilt
  error's RMS and maximum. A calm hover has std <= 5 % of w_max.
"""

from __future__ import annotations

import math

import numpy as np

from .flightlog import FlightLog
from .frames import body_z_axis

FLIP_START_TOLERANCE_RAD = math.pi / 4  # a commanded flip starts within this of the other vertical
RISE_FRACTION = 0.9  # rise time: to 90 % of the 180 deg change
CRASH_ALTITUDE_LOSS_M = 5.0  # an altitude loss beyond this after the onset is a crash
EXCURSION_SETTLE_DEG = 20.0  # excursion: counted once the tilt error has come within this
EXCURSION_FLIP_SKIP_S = 0.05  # ... after a flip, from this long after its start (its mode has switched)

__all__ = [
    "compute_metrics",
    "elevation_rad",
    "tilt_error_rad",
    "flip_plane_elevation_rad",
    "count_sign_changes",
    "excursion_deg",
    "flip_windows",
]


def elevation_rad(log: FlightLog) -> np.ndarray:
    """asin(b3_z): angle between the body z axis and the world xy plane."""
    b3 = body_z_axis(log.quat)
    return np.arcsin(np.clip(b3[:, 2], -1.0, 1.0))


def tilt_error_rad(log: FlightLog) -> np.ndarray:
    """Angle between b3 and +e_z (mode 0) or -e_z (mode 1), per tick."""
    b3z = body_z_axis(log.quat)[:, 2]
    desired = np.where(log.mode == 1, -1.0, 1.0)
    return np.arccos(np.clip(b3z * desired, -1.0, 1.0))


def flip_plane_elevation_rad(log: FlightLog, i0: int, i1: int, start_up: bool) -> np.ndarray:
    """Elevation over rows i0..i1-1, measured in the vertical plane the flip goes through and
    unwrapped: starts near +pi/2 (start_up) or -pi/2, and can go beyond the target.

    The plane is fixed by the horizontal direction d of b3 where b3 is most horizontal in the
    window. Then phi = atan2(b3.d, b3_z) is the angle travelled from 'up' towards d, unwrapped
    in time, and elevation = pi/2 - phi."""
    b3 = body_z_axis(log.quat[i0:i1])
    if len(b3) == 0:
        return np.empty(0)
    k = int(np.argmin(np.abs(b3[:, 2])))
    d = b3[k, :2].copy()
    nd = float(np.hypot(d[0], d[1]))
    if nd < 1e-9:  # never left the vertical: any direction
        d = np.array([1.0, 0.0])
    else:
        d /= nd
    s = b3[:, 0] * d[0] + b3[:, 1] * d[1]
    phi = np.unwrap(np.arctan2(s, b3[:, 2]))
    nominal0 = 0.0 if start_up else math.pi
    phi += 2 * math.pi * round((nominal0 - phi[0]) / (2 * math.pi))
    return math.pi / 2 - phi


def count_sign_changes(x: np.ndarray, deadband: float) -> int:
    """Sign changes of x, where values within +-deadband are neither sign (they neither count
    nor reset: +, 0, + is no change; +, 0, - is one)."""
    s = np.where(x > deadband, 1, np.where(x < -deadband, -1, 0))
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1])) if len(s) > 1 else 0


def _first_held(ok: np.ndarray, t: np.ndarray, i_start: int, hold_s: float) -> int | None:
    """First index i >= i_start with ok[i..j] all true and t[j] - t[i] >= hold_s."""
    okp = np.concatenate([[False], ok[i_start:], [False]]).astype(np.int8)
    d = np.diff(okp)
    starts = np.flatnonzero(d == 1) + i_start
    ends = np.flatnonzero(d == -1) - 1 + i_start  # inclusive
    for s, e in zip(starts, ends, strict=True):
        if t[e] - t[s] >= hold_s - 1e-9:
            return int(s)
    return None


def compute_metrics(
    log: FlightLog,
    *,
    tilt_tol_deg: float = 5.0,
    rate_tol_rad_s: float = 0.5,
    hold_s: float = 0.5,
    motor_deadband_rad_s: float = 20.0,
    flip_window_s: float = 3.0,
    hover_window_s: float = 2.0,
    ground_z_m: float | None = None,
    crash_rate_rad_s: float = 40.0,
    crash_altitude_loss_m: float = CRASH_ALTITUDE_LOSS_M,
) -> dict:
    """Metrics of one run as a JSON-serialisable dict (None where not applicable).

    crashed: a non-finite state, pz below ground_z_m (if given), |Omega| above
    crash_rate_rad_s (tumbling), or an altitude loss after the onset above
    crash_altitude_loss_m. recovered: a disturbance onset exists, not crashed, and the
    recovery condition (module doc) was met; None without a disturbance onset."""
    n = len(log)
    if n == 0:
        raise ValueError("empty log")
    t = log.t
    omega_norm = np.linalg.norm(log.omega, axis=1)
    tilt_err = tilt_error_rad(log)
    eso_xy = np.hypot(log.eso[:, 0], log.eso[:, 1])
    pz = log["pz"]

    onset = log.disturbance_onset_s
    if onset is not None:
        i_on = int(np.searchsorted(t, onset, side="left"))
        i_on = min(i_on, n - 1)
    else:
        i_on = 0
    win = slice(i_on, n)  # analysis window: after the onset, or the whole log

    state = log.data[:, 1:14]
    nonfinite = not bool(np.all(np.isfinite(state)))

    if onset is not None:
        z_on = float(np.interp(onset, t, pz))
        altitude_loss = max(0.0, z_on - float(np.nanmin(pz[win])))
    else:
        altitude_loss = None

    crashed = nonfinite
    if ground_z_m is not None and float(np.nanmin(pz)) < ground_z_m:
        crashed = True
    if np.nanmax(omega_norm) > crash_rate_rad_s:
        crashed = True
    if altitude_loss is not None and altitude_loss > crash_altitude_loss_m:
        crashed = True

    recovered = None
    recovery_time = None
    if onset is not None:
        ok = (tilt_err < math.radians(tilt_tol_deg)) & (omega_norm < rate_tol_rad_s)
        ok &= np.isfinite(tilt_err) & np.isfinite(omega_norm)
        i_rec = _first_held(ok, t, i_on, hold_s)
        if i_rec is not None and not crashed:
            recovered = True
            recovery_time = max(0.0, float(t[i_rec]) - float(onset))
        else:
            recovered = False

    motors = log.motors
    per_motor = [count_sign_changes(motors[:, j], motor_deadband_rad_s) for j in range(4)]

    rise, overshoot, drop = _flip_metrics(log, flip_window_s)
    hover = _hover_metrics(log, tilt_err, hover_window_s)

    return {
        "crashed": bool(crashed),
        "recovered": recovered,
        "recovery_time_s": recovery_time,
        "max_tilt_error_deg": float(np.degrees(np.nanmax(tilt_err[win]))),
        "excursion_deg": excursion_deg(log, tilt_err),
        "altitude_loss_m": altitude_loss,
        "eso_peak_rad_s2": float(np.nanmax(eso_xy[win])),
        "final_mode": "reversed" if int(log.mode[-1]) == 1 else "normal",
        "flips": [e.to_dict() for e in log.flips],
        "motor_reversals": int(sum(per_motor)),
        "motor_reversals_per_motor": per_motor,
        "min_motor_speed_rad_s": float(np.nanmin(motors)),
        "max_motor_speed_rad_s": float(np.nanmax(motors)),
        "flip_rise_90_s": rise,
        "flip_overshoot_pct": overshoot,
        "altitude_drop_per_flip_m": drop,
        "duration_s": float(t[-1] - t[0]),
        **hover,
    }


def excursion_deg(log: FlightLog, tilt_err: np.ndarray) -> float | None:
    """The module doc's excursion (degrees)."""
    t = log.t
    starts = sorted(
        ([(float(log.disturbance_onset_s), 0.0)] if log.disturbance_onset_s is not None else [])
        + [(f.t_s, EXCURSION_FLIP_SKIP_S) for f in log.flips]
    )
    if not starts or len(t) == 0:
        return None
    settle = math.radians(EXCURSION_SETTLE_DEG)
    worst = 0.0
    for k, (s0, skip) in enumerate(starts):
        i_end = int(np.searchsorted(t, starts[k + 1][0])) if k + 1 < len(starts) else len(t)
        i0 = int(np.searchsorted(t, s0 + skip))
        seg = tilt_err[i0:i_end]
        if len(seg) == 0:
            continue
        # from the segment's start if it never left the band, else from its first return into it
        above = np.flatnonzero(seg >= settle)
        if len(above):
            back = np.flatnonzero(seg[above[0] :] < settle)
            if len(back) == 0:
                continue
            i_from = above[0] + back[0]
        else:
            i_from = 0
        worst = max(worst, float(np.nanmax(seg[i_from:])))
    return math.degrees(worst)


def _hover_metrics(log: FlightLog, tilt_err: np.ndarray, window_s: float) -> dict:
    t = log.t
    keys = (
        "hover_motor_speed_std_rad_s",
        "hover_motor_speed_std_fraction",
        "hover_tilt_error_rms_deg",
        "hover_tilt_error_max_deg",
    )
    t0 = float(t[-1]) - window_s
    events = [e.t_s for e in log.commanded_flips()]
    if log.disturbance_onset_s is not None:
        events.append(log.disturbance_onset_s)
    if t0 < float(t[0]) or any(ev >= t0 for ev in events):
        return dict.fromkeys(keys)
    i0 = int(np.searchsorted(t, t0, side="left"))
    std = float(np.max(np.std(log.motors[i0:], axis=0)))
    err = np.degrees(tilt_err[i0:])
    w_max = log.w_max_rad_s
    return {
        keys[0]: std,
        keys[1]: std / w_max if w_max else None,
        keys[2]: float(np.sqrt(np.mean(err**2))),
        keys[3]: float(np.max(err)),
    }


def flip_windows(log: FlightLog, flip_window_s: float = 3.0) -> list[tuple[float, int, int, float]]:
    """One (t_command, i0, i1, target_elevation_rad) per commanded flip: rows i0..i1-1 from the
    command to min(next command, command + flip_window_s). Target: -pi/2 if the mode at the end
    of the window is reversed, else +pi/2; if the logged mode did not change across the window,
    the vertical opposite to the attitude at the command."""
    t = log.t
    n = len(t)
    mode = log.mode
    cmds = sorted(e.t_s for e in log.commanded_flips())
    out = []
    for k, tc in enumerate(cmds):
        t_end = tc + flip_window_s
        if k + 1 < len(cmds):
            t_end = min(t_end, cmds[k + 1])
        i0 = int(np.searchsorted(t, tc, side="left"))
        i1 = int(np.searchsorted(t, t_end, side="left"))
        if k + 1 >= len(cmds) and t_end >= t[-1]:
            i1 = n
        i1 = max(i1, i0)
        if i0 >= n or i1 <= i0:
            out.append((tc, i0, i1, math.pi / 2))
            continue
        mode_before = mode[i0 - 1] if i0 > 0 else mode[i0]
        if mode[i1 - 1] != mode_before:  # the mode switched: it names the target
            target = -math.pi / 2 if mode[i1 - 1] == 1 else math.pi / 2
        else:  # no switch logged: the flip goes to the other vertical
            b3z = float(body_z_axis(log.quat[i0])[2])
            target = -math.pi / 2 if b3z >= 0 else math.pi / 2
        out.append((tc, i0, i1, target))
    return out


def _flip_metrics(log: FlightLog, flip_window_s: float):
    t = log.t
    n = len(t)
    pz = log["pz"]
    rise: list[float | None] = []
    overshoot: list[float | None] = []
    drop: list[float | None] = []
    for tc, i0, i1, target in flip_windows(log, flip_window_s):
        if i0 >= n or i1 - i0 < 2:
            rise.append(None)
            overshoot.append(None)
            drop.append(None)
            continue
        start = -target
        elev = flip_plane_elevation_rad(log, i0, i1, start_up=start > 0)
        sgn = 1.0 if target > start else -1.0  # direction of travel
        progress = sgn * (elev - start)  # 0 at start, pi at target
        if abs(progress[0]) > FLIP_START_TOLERANCE_RAD:
            # the body was not at the other vertical when the command came (an earlier flip never
            # happened): no flip from start to target to time, whatever the attitude does
            rise.append(None)
            overshoot.append(None)
            drop.append(float(np.interp(tc, t, pz)) - float(np.min(pz[i0:i1])))
            continue
        level = RISE_FRACTION * math.pi
        reached = np.flatnonzero(progress >= level)
        if len(reached):
            j = int(reached[0])
            if j == 0:
                rise.append(0.0)
            else:  # linear interpolation between the ticks around the crossing
                p0, p1 = progress[j - 1], progress[j]
                frac = (level - p0) / (p1 - p0) if p1 != p0 else 1.0
                tj = t[i0 + j - 1] + frac * (t[i0 + j] - t[i0 + j - 1])
                rise.append(float(tj - tc))
        else:
            rise.append(None)
        beyond = float(np.max(progress)) - math.pi
        overshoot.append(max(0.0, beyond) / math.pi * 100.0)
        z_c = float(np.interp(tc, t, pz))
        drop.append(z_c - float(np.min(pz[i0:i1])))
    return rise, overshoot, drop
