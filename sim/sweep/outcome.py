"""What became of one run: its outcome and the numbers a sweep keeps (one parquet row).

Outcomes (exactly one per run, checked in this order):
- error: the run raised (the traceback goes to DIR/errors/<run_id>.txt).
- crashed: sim.metrics says so: a non-finite state, the vehicle below the ground (+2 cm), a
  touchdown faster than plant.crash_speed_m_s or tilted beyond plant.crash_tilt_deg, a body rate
  above 40 rad/s (tumbling) or an altitude loss above 5 m.
- recovered: not crashed and *settled*: from some instant t_r >= the disturbance onset (the first
  contact; the start of the run when there is none) to the end of the log, without a break,
      tilt error < TILT_TOL_DEG   (b3 to +e_z, or to -e_z while the logged mode is reversed),
      |Omega| < RATE_TOL_RAD_S,
      |p - p_hold| < POSITION_TOL_M  (p_hold: the scenario's hold point, where every run starts),
  and t_end - t_r >= HOLD_S. recovery_time_s = t_r - onset. (Unlike metrics.json's
  `recovery_time_s`, the first 0.5 s of attitude-only calm, which may be followed by a relapse
  or a drift away; its 0.5 rad/s is inside the hover noise of some controllers, see below.)
- recovered_reversed: recovered, the final mode is reversed and a flip was caused by the
  disturbance (the compliant flip); a commanded flip to reversed counts as plain recovered.
- survived: not crashed, not settled by the end of the run.

touchdown_speed_m_s: downward speed when the vehicle first comes within 2 cm of the ground
(metrics.json's own `touchdown_speed_m_s` when the plant reports one), None if it never does.
"""

from __future__ import annotations

import math

import numpy as np

from sim.metrics import tilt_error_rad

OUTCOMES = ("recovered", "recovered_reversed", "survived", "crashed", "error")
SURVIVING = ("recovered", "recovered_reversed", "survived")
RECOVERING = ("recovered", "recovered_reversed")

# About 1.5x (rate, tilt) and 4x (position) the worst undisturbed hover of proposed, lee and px4
# (seeds 1-2, configs/paper.toml, 1-5 s): |Omega| <= 0.68 rad/s, tilt <= 3.2 deg, |p - p_hold|
# <= 0.07 m. metrics.json's 0.5 rad/s is below that noise floor (lee never "settles" there).
TILT_TOL_DEG = 5.0
RATE_TOL_RAD_S = 1.0
POSITION_TOL_M = 0.3
HOLD_S = 0.5
GROUND_MARGIN_M = 0.02  # as sim.run's crash check (ground_z_m + 0.02)


def settle_metrics(log, hold_point_m, ground_z_m: float) -> dict:
    """The quantities `classify` needs beyond metrics.json, from the flight log."""
    t = log.t
    n = len(t)
    onset = log.disturbance_onset_s
    i_on = 0 if onset is None else min(int(np.searchsorted(t, onset, side="left")), n - 1)
    t_on = float(t[0]) if onset is None else float(onset)
    tilt = tilt_error_rad(log)
    rate = np.linalg.norm(log.omega, axis=1)
    pos_err = np.linalg.norm(log.pos - np.asarray(hold_point_m, dtype=float), axis=1)
    ok = (
        (tilt < math.radians(TILT_TOL_DEG))
        & (rate < RATE_TOL_RAD_S)
        & (pos_err < POSITION_TOL_M)
        & np.isfinite(tilt)
        & np.isfinite(rate)
        & np.isfinite(pos_err)
    )
    bad = np.flatnonzero(~ok[i_on:])
    i_r = i_on if len(bad) == 0 else i_on + int(bad[-1]) + 1
    settled = None
    if i_r < n and float(t[-1] - t[i_r]) >= HOLD_S - 1e-9:
        settled = max(0.0, float(t[i_r]) - t_on)
    pz, vz = log["pz"], log["vz"]
    low = np.flatnonzero(pz <= ground_z_m + GROUND_MARGIN_M)
    touchdown = None
    if len(low):
        i = int(low[0])
        touchdown = max(0.0, float(-np.min(vz[max(0, i - 1) : i + 1])))
    last = pos_err[-1]
    return {
        "settled_time_s": settled,
        "touchdown_speed_m_s": touchdown,
        "final_position_error_m": float(last) if math.isfinite(last) else None,
    }


def classify(m: dict) -> str:
    """The outcome of one run from its metrics (metrics.json + settle_metrics; `error` if it raised)."""
    if m.get("error"):
        return "error"
    if m.get("crashed"):
        return "crashed"
    if m.get("settled_time_s") is None:
        return "survived"
    disturbance_flip = any(f.get("cause") == "disturbance" for f in m.get("flips") or ())
    if m.get("final_mode") == "reversed" and disturbance_flip:
        return "recovered_reversed"
    return "recovered"


def impact_release(m: dict) -> str | None:
    """How a dropped or thrown sphere left the frame: None without one, "not captured" (it
    bounced off), "stays on" (captured to the end), else the release reason of metrics.json
    ("slide", "lift-off", "tilt")."""
    imp = m.get("impact")
    if not isinstance(imp, dict):
        return None
    if imp.get("release_reason"):
        return str(imp["release_reason"])
    return "stays on" if imp.get("captured") else "not captured"


def row(m: dict) -> dict:
    """The result columns of one run (None where a metric does not apply)."""
    outcome = classify(m)
    flips = m.get("flips") or []
    td = m.get("touchdown_speed_m_s")
    return {
        "outcome": outcome,
        "recovery_time_s": m.get("settled_time_s") if outcome in RECOVERING else None,
        "altitude_loss_m": m.get("altitude_loss_m"),
        "eso_peak_rad_s2": m.get("eso_peak_rad_s2"),
        "flips": len(flips),
        "flips_disturbance": sum(1 for f in flips if f.get("cause") == "disturbance"),
        "max_tilt_deg": m.get("max_tilt_error_deg"),
        "excursion_deg": m.get("excursion_deg"),
        "touchdown_speed_m_s": td,
        "final_position_error_m": m.get("final_position_error_m"),
        "final_mode": m.get("final_mode"),
        "crash_reason": m.get("crash_reason") or None,
        "impact_release": impact_release(m),
        "plant": m.get("plant"),
    }
