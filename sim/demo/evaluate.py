"""One run against its experiment's acceptance criteria (`evaluate`)."""

from __future__ import annotations

import numpy as np

from sim.demo.plan import BRIEF_REVERSAL_S


# ----------------------------------------------------------------------------- evaluation
def _ok(b: bool | None) -> str:
    return "—" if b is None else ("✅" if b else "❌")


def _fmt_list(xs, spec):
    return "/".join("—" if x is None else format(x, spec) for x in xs)


def evaluate(exp: str, r: dict) -> dict:
    """One run against its experiment's acceptance criteria: {'text', 'pass', 'survived',
    'miss'}. miss: the criteria it misses (short phrases). survived: it flew through without a
    crash (and recovered where there is a disturbance; completed the flips where commanded).
    A criterion on the ESO peak is n/a (not a miss) for a controller without an ESO output."""
    if "error" in r:
        return {"text": f"error: {r['error'][:160]}", "pass": False, "survived": False, "miss": ["ran"]}
    m, x = r["metrics"], r["extra"]
    crashed = bool(m.get("crashed"))
    crash = f"crashed ({m.get('crash_reason') or 'tumbling/altitude'}) at {x['sim_time_s']:.2f} s; " if crashed else ""
    miss = ["no crash"] if crashed else []
    flips = m.get("flips") or []
    n_dist = sum(1 for e in flips if e["cause"] == "disturbance")
    n_cmd = sum(1 for e in flips if e["cause"] == "command")
    eso = m.get("eso_peak_rad_s2") or 0.0
    has_eso = eso > 0.0
    eso_s = f"ESO peak {eso:.0f} rad/s²" if has_eso else "no ESO (n/a)"
    rec = bool(m.get("recovered"))
    rec_s = f"recovered in {m['recovery_time_s']:.2f} s" if rec else "not recovered"

    def done(ok, survived, text):
        return {
            "text": crash + text + (f" — misses: {', '.join(miss)}" if miss else ""),
            "pass": bool(ok and not miss),
            "survived": bool(survived),
            "miss": miss,
        }

    if exp in ("flip", "flips"):
        rise, os_ = m.get("flip_rise_90_s") or [], m.get("flip_overshoot_pct") or []
        drop = m.get("altitude_drop_per_flip_m") or []
        if not rise:
            miss.append("flip")
            return done(
                False, False, f"no flip (the controller has no flip mode; max tilt {m['max_tilt_error_deg']:.0f}°)"
            )
        k = sum(1 for v in rise if v is not None)
        if k < len(rise):
            miss.append(f"{len(rise) - k} flip(s) not completed")
        ok_rise = [v for v in rise if v is not None]
        if exp == "flip":
            if ok_rise and max(ok_rise) > 0.51:
                miss.append("rise ≤ 0.51 s")
            timed = [v for v in os_ if v is not None]
            if timed and max(timed) >= 2.0:
                miss.append("overshoot < 2 %")
            text = (
                f"rise {_fmt_list([None if v is None else 1e3 * v for v in rise], '.1f')} ms; "
                f"overshoot {_fmt_list(os_, '.2f')} %"
            )
        else:
            d = [v for v, ri in zip(drop, rise, strict=True) if v is not None and ri is not None]
            if d and max(d) > 0.6:
                miss.append("drop ≤ 0.6 m")
            text = (f"drop mean {np.mean(d):.2f}, max {max(d):.2f} m; " if d else "") + f"{k}/{len(rise)} flips done"
        return done(True, not crashed and k == len(rise), text)
    if exp == "impact-1m":
        rev = x["reversed_motor_time_s"]
        if not rec:
            miss.append("recovered")
        if flips or m["final_mode"] != "normal":
            miss.append("no flip")
        if rev <= 0.0:
            miss.append("motors reversing")
        elif rev > BRIEF_REVERSAL_S or not x["all_motors_positive_at_end"]:
            miss.append("reversal brief")
        if has_eso and not 40.0 <= eso <= 60.0:
            miss.append("ESO peak 40–60")
        rev_s = f"motors reversed {rev:.2f} s" if rev > 0 else "no motor reversal"
        text = (
            f"{rec_s}; {'no flip' if not flips else f'{len(flips)} flip(s)'}; {rev_s}; {eso_s}; "
            f"altitude loss {m['altitude_loss_m']:.2f} m"
        )
        return done(True, not crashed and rec, text)
    if exp == "impact-2m":
        neg = x["all_motors_negative_at_end"]
        if n_dist != 1 or n_cmd:
            miss.append("one disturbance flip")
        if m["final_mode"] != "reversed":
            miss.append("ends reversed")
        if not neg:
            miss.append("all motors < 0")
        fm = "/".join(f"{v:.0f}" for v in x["final_motor_speeds_rad_s"])
        t_f = [e["t_s"] for e in flips if e["cause"] == "disturbance"]
        fl = (f"{n_dist} disturbance flip" + (f" at {t_f[0]:.2f} s" if n_dist == 1 else "s")) if n_dist else "no flip"
        ends = (
            "ends reversed"
            if m["final_mode"] == "reversed"
            else ("ends upright" if x["final_b3_z"] > 0 else "ends inverted (mode normal)")
        )
        text = (
            f"{fl}; {ends}; final motors {fm} rad/s ({'all < 0' if neg else 'not all < 0'}); {rec_s}; "
            f"{eso_s}; altitude loss {m['altitude_loss_m']:.2f} m"
        )
        return done(True, not crashed and rec, text)
    if exp == "basketball":
        if not rec:
            miss.append("recovered")
        text = f"{rec_s}; {eso_s}; max tilt {m['max_tilt_error_deg']:.0f}°" + (
            f"; {len(flips)} flip(s)" if flips else ""
        )
        return done(True, not crashed and rec, text)
    raise ValueError(exp)
