"""`bdq demo`: the paper's five experiments (Fig. 4-6) with the proposed controller, the
baselines and the ablations, in parallel processes, and a side-by-side report.

    bdq demo --out out/demo --jobs 2

Every run writes metrics.json, log.csv, log.ulg, log.tlog and its PNGs to
out/demo/<experiment>-<controller>/; the comparison is out/demo/report.md (and the raw numbers
out/demo/results.json). Besides the five experiments x controllers it flies a few cheap
sensitivity runs of the proposed controller (ESC zero-crossing hold 20 ms, a plant with
thrust-to-weight 2.0 that the controller does not know about, another sensor-noise seed) and
times one run component by component (where the simulation's wall time goes).

Controllers: "proposed" flies the config's switching rule (the "authority" rule by default),
"paper-rule" the same controller with the paper's rule (ESO > threshold AND a motor > 90 %):
the paper's five experiments are reproduced under "paper-rule"; under "authority" the 2 m hit
flips only where the tilt would be lost (it recovers upright on seeds where it is not).

Acceptance:
- flip: 90 % rise <= 0.51 s and overshoot < 2 % on every flip,
- continuous flips: altitude drop per flip <= 0.6 m (every flip completed),
- 1 m impact: recovered, no flip, motors briefly reversing, ESO peak in [40, 60] rad/s^2,
- 2 m impact: exactly one disturbance-caused flip, ends in reversed flight with all motors
  negative (every logged motor speed of the last 0.5 s), no crash,
- basketball: recovered.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import multiprocessing
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from multiprocessing.connection import wait as _wait
from pathlib import Path

import numpy as np

from sim import tick_profile
from sim.controllers import registry as controller_registry

# ----------------------------------------------------------------------------- what is flown
#: experiment -> (scenario, --set overrides, short title)
EXPERIMENTS: dict[str, tuple[str, dict, str]] = {
    "flip": ("flip", {}, "Flip step (Fig. 4a)"),
    "flips": ("flips", {}, "Continuous flips (Fig. 4b-c)"),
    "impact-1m": ("impact", {}, "1 kg sphere from 1 m (Fig. 4d-e)"),
    "impact-2m": ("impact", {"impact.height_m": "2"}, "1 kg sphere from 2 m (Fig. 4f-g)"),
    "basketball": ("basketball", {}, "600 g basketball (Fig. 6)"),
}
CONTROLLERS = controller_registry.names(demo="default")
OPTIONAL_CONTROLLERS = controller_registry.names(demo="optional")  # flown only if it imports and steps
CONTROLLER_TITLES = controller_registry.titles()

#: sensitivity variants of the proposed controller: key -> (title, overrides)
VARIANTS: dict[str, tuple[str, dict]] = {
    "hold20ms": ("ESC zero-crossing hold 20 ms (nominal 10 ms)", {"plant.esc_zero_hold_s": "0.02"}),
    "twr2.0": (
        "plant thrust-to-weight 2.0 (controller still assumes 2.5: mismatch)",
        {"plant.thrust_coeff_pos_N_s2": "3.68e-6", "plant.thrust_coeff_neg_N_s2": "3.68e-6"},
    ),
}
SEEDS = (2, 3, 4, 5)  # other sensor-noise seeds (nominal: [sim] seed = 1)
VARIANTS.update({f"seed{k}": (f"sensor-noise seed {k}", {"seed": str(k)}) for k in SEEDS})
SENSITIVITY_EXPERIMENTS = ("flip", "impact-1m", "impact-2m", "basketball")

PAPER = {
    "flip": "90 % rise ≈ 510 ms, overshoot < 2 %",
    "flips": "altitude drop ≈ 0.6 m per flip",
    "impact-1m": "recovered, motors briefly reversing, ESO peak ≈ 50 rad/s², no flip",
    "impact-2m": "one compliant flip, ends inverted, all motors negative",
    "basketball": "recovered, ESO ≈ 30 rad/s²",
}
ACCEPT = {
    "flip": "rise ≤ 0.51 s and overshoot < 2 % (each flip)",
    "flips": "drop ≤ 0.6 m per flip, all flips done",
    "impact-1m": "recovered, no flip, motors reverse briefly (≤ 0.5 s), ESO peak 40–60 rad/s²",
    "impact-2m": "one disturbance flip, ends reversed, all motors < 0 (last 0.5 s), no crash",
    "basketball": "recovered, no crash",
}
REALTIME_TARGET = 20.0
BRIEF_REVERSAL_S = 0.5
MOTOR_DEADBAND_RAD_S = 20.0  # as sim.metrics counts motor reversals


@dataclass(frozen=True)
class Job:
    name: str  # output folder name: <experiment>[-<variant>]-<controller>
    experiment: str
    controller: str
    scenario: str
    overrides: dict = field(default_factory=dict)
    variant: str = ""  # "" nominal, else a VARIANTS key
    duration_s: float | None = None


def plan(
    controllers=CONTROLLERS,
    experiments=tuple(EXPERIMENTS),
    sensitivity: bool = True,
    flips_duration_s: float | None = None,
    config_path: str | None = None,
) -> list[Job]:
    """All runs of the demo, the longest first (better packing over the workers)."""
    jobs = []
    for exp in experiments:
        scen, ov, _ = EXPERIMENTS[exp]
        dur = flips_duration_s if exp == "flips" else None
        for c in controllers:
            jobs.append(Job(f"{exp}-{c}", exp, c, scen, dict(ov), duration_s=dur))
        if sensitivity and "proposed" in controllers and exp in SENSITIVITY_EXPERIMENTS:
            for v, (_, vov) in VARIANTS.items():
                jobs.append(Job(f"{exp}-{v}-proposed", exp, "proposed", scen, {**ov, **vov}, variant=v, duration_s=dur))
    from codegen import config as config_mod
    from sim import sim_config
    from sim.run import scenario as scenario_def

    cfg = config_mod.load(config_path)
    doc = config_mod.load_document(config_path)
    sim_doc = {k: v for k, v in doc.get("sim", {}).items() if k != "altitude_m"}
    params = sim_config.load_sim_params(cfg, {**doc, "sim": sim_doc})

    def cost(j: Job) -> float:
        d = j.duration_s or scenario_def(j.scenario, params).duration_s
        return d * (2.5 if j.controller in ("lee", "px4") else 1.0)

    return sorted(jobs, key=cost, reverse=True)


# ----------------------------------------------------------------------------- one run (worker)
def _log_extras(log) -> dict:
    """What the report needs beyond metrics.json, from the log itself."""
    from sim.frames import body_z_axis

    t, m = log.t, log.motors
    onset = log.disturbance_onset_s
    after = t >= (onset if onset is not None else t[0])
    neg = (m < -MOTOR_DEADBAND_RAD_S).any(axis=1) & after
    dt = log.dt_s if len(t) > 1 else 0.0
    last = t >= t[-1] - 0.5
    return {
        "final_motor_speeds_rad_s": [float(x) for x in m[-1]],
        "all_motors_negative_at_end": bool((m[last] < 0).all()),
        "all_motors_positive_at_end": bool((m[last] > 0).all()),
        "reversed_motor_time_s": float(np.count_nonzero(neg) * dt),
        "final_b3_z": float(body_z_axis(log.quat[-1:])[0, 2]),
        "min_altitude_m": float(np.min(log["pz"])),
        "sim_time_s": float(t[-1]),
        "onset_s": None if onset is None else float(onset),
    }


def run_job(job: Job, out_root: str, config_path: str | None = None, plots: bool = True) -> dict:
    """Fly one job and write its outputs; never raises (an error is part of the result)."""
    from codegen import config as config_mod
    from sim.run import run, write_outputs

    out = Path(out_root) / job.name
    t0 = time.perf_counter()
    res_d = {"job": job.__dict__, "dir": job.name}
    try:
        res = run(
            job.scenario,
            job.controller,
            config_path=config_path,
            overrides=job.overrides or None,
            duration_s=job.duration_s,
        )
        cfg = config_mod.load(config_path)
        t1 = time.perf_counter()
        paths = write_outputs(
            res,
            out,
            w_max_rad_s=cfg.rotor.max_speed_rad_s,
            eso_threshold=cfg.eso_threshold_rad_s2(),
            motor_fraction=cfg.switching.motor_speed_fraction,
            plots=plots,
        )
        res_d.update(
            metrics=res.metrics,
            extra=_log_extras(res.log),
            pngs=[p.name for p in paths if p.suffix == ".png"],
            run_wall_s=t1 - t0,
            write_wall_s=time.perf_counter() - t1,
        )
    except Exception as e:  # noqa: BLE001  (reported per run, the demo goes on)
        res_d.update(error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc())
    res_d["wall_s"] = time.perf_counter() - t0
    return res_d


def _probe(name: str, config_path: str | None) -> str | None:
    from sim.run import run

    try:
        run("hover", name, config_path=config_path, duration_s=0.02)
    except Exception as e:  # noqa: BLE001
        return f"{type(e).__name__}: {e}".splitlines()[0][:200]
    return None


def probe_controller(name: str, config_path: str | None = None, timeout_s: float = 180.0) -> str | None:
    """None if the controller imports and flies a few ticks (in a child process: a crash of
    an optional controller cannot take the demo down), else why not."""
    out = run_in_children([(_probe, (name, config_path))], 1, timeout_s)[0]
    if isinstance(out, dict) and "child_error" in out:
        return out["child_error"]
    return out


# ----------------------------------------------------------------------------- process pool
def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _child(conn, fn, args) -> None:
    try:
        conn.send(fn(*args))
    except BaseException as e:  # noqa: BLE001
        conn.send({"child_error": f"{type(e).__name__}: {e}"})
    finally:
        conn.close()


def run_in_children(tasks: list, jobs: int, timeout_s: float, on_done=None) -> list:
    """fn(*args) of each (fn, args) task in its own child process, `jobs` at a time; the
    results in task order. A child that dies (e.g. a segfault in C) or runs longer than
    timeout_s gives {"child_error": ...} for its task only (a timed-out child is killed)."""
    ctx = _mp_context()
    results: list = [None] * len(tasks)
    pending = list(range(len(tasks)))
    running: dict = {}  # read end -> (index, process, start time)
    while pending or running:
        while pending and len(running) < jobs:
            i = pending.pop(0)
            r, w = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(w, *tasks[i]), daemon=True)
            sys.stdout.flush()
            sys.stderr.flush()
            proc.start()
            w.close()
            running[r] = (i, proc, time.perf_counter())
        for r in _wait(list(running), timeout=0.5):
            i, proc, _ = running.pop(r)
            try:
                results[i] = r.recv()
            except EOFError:
                proc.join(5.0)
                results[i] = {"child_error": f"the worker process died (exit code {proc.exitcode})"}
            r.close()
            proc.join(5.0)
            if on_done is not None:
                on_done(i, results[i])
        now = time.perf_counter()
        for r, (i, proc, t0) in list(running.items()):
            if now - t0 > timeout_s:
                proc.kill()
                proc.join(5.0)
                running.pop(r)
                r.close()
                results[i] = {"child_error": f"timed out after {timeout_s:.0f} s (killed)"}
                if on_done is not None:
                    on_done(i, results[i])
    return results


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
            if os_ and max(v for v in os_ if v is not None) >= 2.0:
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


# ----------------------------------------------------------------------------- the report
def _rel(p: str) -> str:
    return p.replace(" ", "%20")


def _short(exp: str, r: dict) -> str:
    """A few words on how a run went (for the sentences under the table)."""
    if "error" in r:
        return "error"
    m, x = r["metrics"], r["extra"]
    if m.get("crashed"):
        return f"crashed at {x['sim_time_s']:.2f} s, {m.get('crash_reason') or 'tumbling'}"
    if exp in ("flip", "flips"):
        if not m.get("flip_rise_90_s"):
            return "no flip mode: it ignores the flip command and holds level"
        return evaluate(exp, r)["text"].split(" — ")[0]
    if not m.get("recovered"):
        since = x["sim_time_s"] - (x.get("onset_s") or 0.0)
        return (
            f"not recovered {since:.1f} s after the hit, altitude loss {m['altitude_loss_m']:.2f} m, "
            f"max tilt {m['max_tilt_error_deg']:.0f}°"
        )
    fl = sum(1 for e in m.get("flips") or [] if e["cause"] == "disturbance")
    pose = (
        "upright without a flip"
        if not fl and x["final_b3_z"] > 0
        else f"{'inverted' if x['final_b3_z'] < 0 else 'upright'} after {fl} flip{'s' if fl != 1 else ''}"
    )
    return f"recovered {pose} in {m['recovery_time_s']:.2f} s, altitude loss {m['altitude_loss_m']:.2f} m"


def _in_words(exp: str, controllers, evals: dict, by: dict) -> str:
    title = EXPERIMENTS[exp][2]
    p = evals.get((exp, "proposed"))
    pr = by.get(f"{exp}-proposed")
    others = [c for c in controllers if c != "proposed" and (exp, c) in evals]
    out = f"- **{title}**: "
    if p is None:
        out += "the proposed controller was not run. "
    elif p["pass"]:
        out += f"the proposed controller meets the criteria ({_short(exp, pr)}). "
    else:
        out += f"**the proposed controller fails** ({_short(exp, pr)}; misses: {', '.join(p['miss'])}). "
    passed = [c for c in others if evals[(exp, c)]["pass"]]
    survived = [c for c in others if evals[(exp, c)]["survived"] and not evals[(exp, c)]["pass"]]
    failed = [c for c in others if not evals[(exp, c)]["survived"]]
    flipping = exp in ("flip", "flips")
    if passed:
        out += f"Also meeting every criterion: {', '.join(CONTROLLER_TITLES[c] for c in passed)}. "
    for c in survived:
        e = evals[(exp, c)]
        out += (
            f"{CONTROLLER_TITLES[c]} also {'completes the flips' if flipping else 'survives'} "
            f"({_short(exp, by[f'{exp}-{c}'])}), missing only: {', '.join(e['miss'])}. "
        )
    # a baseline doing better than the proposed one on the disturbance, said plainly
    if not flipping and pr is not None and "metrics" in pr and pr["metrics"].get("recovered"):
        pm = pr["metrics"]
        better = []
        for c in passed + survived:
            m = by[f"{exp}-{c}"]["metrics"]
            if (
                c in ("lee", "px4")
                and m.get("recovered")
                and (m["recovery_time_s"] < pm["recovery_time_s"] or m["altitude_loss_m"] < pm["altitude_loss_m"])
            ):
                better.append(f"{CONTROLLER_TITLES[c]} {m['recovery_time_s']:.2f} s / {m['altitude_loss_m']:.2f} m")
        if better:
            out += (
                f"Note: the baselines recover faster or lose less altitude than the proposed controller here "
                f"(recovery / altitude loss: proposed {pm['recovery_time_s']:.2f} s / {pm['altitude_loss_m']:.2f} m; "
                f"{'; '.join(better)}). "
            )
    if failed:
        why = [f"{CONTROLLER_TITLES[c]} ({_short(exp, by[f'{exp}-{c}'])})" for c in failed]
        out += f"{'Not completing the flips' if flipping else 'Not surviving'}: {'; '.join(why)}."
    return out.rstrip()


def write_report(
    out: Path,
    results: list[dict],
    *,
    controllers: list[str],
    skipped: dict[str, str],
    wall_s: float,
    jobs: int,
    prof: dict | None,
    experiments,
) -> Path:
    by = {r["dir"]: r for r in results}
    L: list[str] = []
    now = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    L += [
        "# bdq demo: the paper's experiments, proposed vs baselines vs ablations",
        "",
        f"Generated by `bdq demo` on {now} ({platform.machine()}, {os.cpu_count()} CPUs, "
        f"{jobs} parallel processes, Python {platform.python_version()}). "
        f"{len(results)} runs in **{wall_s:.0f} s** wall time "
        f"(the table's {len(experiments)} experiments × {len(controllers)} controllers, the sensitivity runs "
        f"and one timed profiling run). Every run's outputs are in `<experiment>-<controller>/` "
        f"(metrics.json, log.csv, log.ulg, log.tlog, PNGs); all numbers: `results.json`.",
        "",
    ]
    if skipped:
        for c, why in skipped.items():
            L.append(f"- `{c}` not flown: {why}")
        L.append("")

    # main table
    hdr = ["Experiment", "Paper", "Acceptance"] + [f"{CONTROLLER_TITLES.get(c, c)}" for c in controllers]
    L += [
        "## Paper vs ours vs baselines",
        "",
        "✅ / ❌: the run meets / misses the acceptance criteria of its row. Baselines and ablations "
        "are judged by the same criteria as the proposed controller.",
        "",
        "| " + " | ".join(hdr) + " |",
        "|" + "---|" * len(hdr),
    ]
    evals: dict[tuple[str, str], dict] = {}
    for exp in experiments:
        row = [f"**{EXPERIMENTS[exp][2]}**", PAPER[exp], ACCEPT[exp]]
        for c in controllers:
            r = by.get(f"{exp}-{c}")
            if r is None:
                row.append("not run")
                continue
            e = evaluate(exp, r)
            evals[(exp, c)] = e
            row.append(f"{_ok(e['pass'])} {e['text']}")
        L.append("| " + " | ".join(row) + " |")
    L.append("")

    # plain sentences under the table
    L += ["### In words", ""]
    for exp in experiments:
        L.append(_in_words(exp, controllers, evals, by))
    L += [
        "",
        "Columns: *proposed* = the generated C controller (ESO, LKT flip, attitude/position MPC, "
        "disturbance flip switching, bidirectional allocation); *Lee SE(3)* and *PX4 cascade* = the "
        "baselines on the same plant and allocator (no flip mode, no ESO: their ESO criterion is n/a); "
        "*no ESO* = proposed with the ESO compensation off (the estimate is still computed and shown); "
        "*no flip* = proposed with the disturbance-triggered flip disabled (commanded flips still work, "
        "so its flip rows equal the proposed one's); *one-way thrust* = proposed with reversible = false "
        "(motors ≥ 0: it cannot hold inverted flight)"
        + (
            "; *PX4 module (SITL)* = the same controller inside the PX4 module shim (float32 uORB messages, hrt clock)"
            if "px4-module" in controllers
            else ""
        )
        + ".",
        "",
    ]

    # figures of the proposed controller
    L += ["## Figures (proposed controller)", ""]
    for exp in experiments:
        r = by.get(f"{exp}-proposed")
        if not r or "pngs" not in r:
            continue
        L.append(f"**{EXPERIMENTS[exp][2]}**")
        L.append("")
        for png in r["pngs"]:
            L.append(f"![{exp} {png}]({_rel(r['dir'] + '/' + png)})")
        L.append("")

    # performance
    prop = [
        by[f"{exp}-proposed"] for exp in experiments if f"{exp}-proposed" in by and "metrics" in by[f"{exp}-proposed"]
    ]
    rtf = [r["metrics"]["realtime_factor"] for r in prop]
    L += ["## Realtime factor and controller step latency", ""]
    if rtf:
        med = float(np.median(rtf))
        alone = prof["realtime_factor"] if prof else None
        ok = (alone if alone is not None else med) >= REALTIME_TARGET
        L += [
            f"- **Realtime factor ≥ {REALTIME_TARGET:.0f}×: {_ok(ok)}** — proposed controller, per run in the demo "
            f"({jobs} processes sharing {os.cpu_count()} CPUs with whatever else runs on the machine): "
            + ", ".join(f"{r['dir'].rsplit('-proposed', 1)[0]} {r['metrics']['realtime_factor']:.1f}×" for r in prop)
            + f" (median {med:.1f}×)"
            + (
                f"; alone, after the pool (three timed {prof['scenario']} runs of "
                f"{prof['duration_s']:.0f} s): "
                + "/".join(f"{v:.1f}×" for v in prof.get("realtime_factors", [alone]))
                + f", best {alone:.1f}× (the pass mark uses the best); by CPU time "
                f"(process time of the whole run() call, insensitive to other "
                f"load but not to a busy sibling hyperthread): "
                + "/".join(f"{v:.1f}×" for v in prof.get("realtime_factors_cpu", []))
                + "."
                if alone
                else "."
            )
        ]
        st = [r["metrics"]["controller_step_us"] for r in prop if r["metrics"].get("controller_step_us")]
        if st:
            L.append(
                f"- Controller step as called in the loop (`Controller.step`: cffi call of the generated "
                f"`bdq_controller_step` with its input/output marshalling), over all proposed runs: median "
                f"{np.median([s['median'] for s in st]):.1f} µs, p99 {np.max([s['p99'] for s in st]):.1f} µs, "
                f"max {np.max([s['max'] for s in st]):.0f} µs (wall clock: the max includes the process "
                f"being preempted) — the attitude period is 2000 µs."
                + (f" The bare C call alone: {prof['c_step_us_mean']:.1f} µs mean." if prof else "")
            )
        if prof:
            tot = prof["loop_s"]
            L += [
                "",
                f"Where one tick's wall time goes (profiling run, `sim/tick_profile.py`: {prof['ticks']} ticks, "
                f"{tot * 1e6 / max(1, prof['ticks']):.0f} µs per 2 ms tick, realtime {prof['realtime_factor']:.1f}×):",
                "",
                "| Part | s | % | µs/tick |",
                "|---|---|---|---|",
            ]
            for k, v in sorted(prof["parts_s"].items(), key=lambda kv: -kv[1]):
                L.append(f"| {k} | {v:.3f} | {100 * v / tot:.0f} | {v * 1e6 / max(1, prof['ticks']):.1f} |")
            L.append("")
            the_rate = alone if alone is not None else med
            if not ok or the_rate < 1.1 * REALTIME_TARGET:
                L.append(
                    ("Below" if not ok else "Only just at") + f" {REALTIME_TARGET:.0f}× on this machine "
                    f"({the_rate:.1f}×; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
                    "when the report was written, other work included): the time goes to the Python plant (RK4 "
                    "substeps of 0.5 ms, 4 per tick, the rotor/ESC model in each stage), the Python side of "
                    "the controller call, the sensors and the estimator; the generated C itself is "
                    f"{prof['parts_s'][tick_profile.C_CALL] / tot * 100:.0f} % "
                    "of a tick. Not optimised here."
                )
                L.append("")
    # assumptions and sensitivity
    L += [
        "## Vehicle assumptions (configs/paper.toml) and sensitivity",
        "",
        "Values the paper does not give, assumed in configs/paper.toml:",
        "",
        "- thrust-to-weight 2.5 (c_t± = 4.6e-6 N/(rad/s)², w_max = 1750 rad/s, m = 2.3 kg), symmetric "
        "propellers (same coefficient both ways);",
        "- 3D-mode ESC: commands below 50 rad/s give zero, and a motor rests 10 ms at zero before it "
        "spins up the other way (zero-crossing hold); motor lag 30 ms;",
        "- every scenario starts hovering at 5 m;",
        "- the sphere hits the front edge of the frame, between motors 1 and 3 (azimuth 0°, 0.1485 m "
        "from the centre) and is captured (plastic contact, it does not roll); it lets go when the frame "
        "would have to pull it or friction (μ = 0.5) cannot hold it (sim/disturbances.py);",
        "- the basketball (600 g, r = 0.12 m, restitution 0.6) is thrown from the side at 3.5 m/s, 20° "
        "downwards: speed and angle chosen so that the ESO peak matches the paper's ≈ 30 rad/s².",
        "",
    ]
    present = [v for v in VARIANTS if any(r["job"]["variant"] == v for r in results)]
    variants = [v for v in present if not v.startswith("seed")]
    seeds = [v for v in present if v.startswith("seed")]
    if present:
        L += [
            "Sensitivity of the proposed controller (only the named plant/sensor value changes; the "
            "controller is the same generated C, so `twr2.0` is a model mismatch):",
            "",
            "| Experiment | nominal (seed 1) | "
            + " | ".join(f"{v}: {VARIANTS[v][0]}" for v in variants)
            + (f" | other sensor-noise seeds ({', '.join(v[4:] for v in seeds)})" if seeds else "")
            + " |",
            "|" + "---|" * (2 + len(variants) + bool(seeds)),
        ]
        for exp in experiments:
            if exp not in SENSITIVITY_EXPERIMENTS:
                continue
            cells = []
            for name in [f"{exp}-proposed"] + [f"{exp}-{v}-proposed" for v in variants]:
                r = by.get(name)
                if r is None:
                    cells.append("not run")
                    continue
                e = evaluate(exp, r)
                cells.append(f"{_ok(e['pass'])} {e['text']}")
            if seeds:
                ev = {v: evaluate(exp, by[f"{exp}-{v}-proposed"]) for v in seeds if f"{exp}-{v}-proposed" in by}
                n_ok = sum(e["pass"] for e in ev.values())
                bad = [
                    f"seed {v[4:]}: {_short(exp, by[f'{exp}-{v}-proposed'])} (misses: {', '.join(e['miss'])})"
                    for v, e in ev.items()
                    if not e["pass"]
                ]
                cells.append(f"{_ok(n_ok == len(ev))} {n_ok}/{len(ev)} pass" + ("; " + "; ".join(bad) if bad else ""))
            L.append(f"| {EXPERIMENTS[exp][2]} | " + " | ".join(cells) + " |")
        L.append("")
        for v in present:
            bad = []
            for exp in experiments:
                r = by.get(f"{exp}-{v}-proposed")
                if exp in SENSITIVITY_EXPERIMENTS and r is not None:
                    e = evaluate(exp, r)
                    if not e["pass"]:
                        bad.append(f"{EXPERIMENTS[exp][2]} fails ({_short(exp, r)}; misses: {', '.join(e['miss'])})")
            L.append(
                f"- **{v}**: " + ("every experiment still meets its criteria." if not bad else "; ".join(bad) + ".")
            )
        L.append("")
    L += [
        "## Reproduce",
        "",
        "```",
        "make demo                      # = bdq demo --out out/demo",
        "bdq sim impact --set impact.height_m=2 --out out/impact2   # one run",
        "bdq sim impact --set impact.height_m=2 --set plant.esc_zero_hold_s=0.02",
        "```",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(L))
    return path


# ----------------------------------------------------------------------------- the command
def demo(
    out: Path,
    jobs: int | None = None,
    controllers=None,
    experiments=None,
    *,
    config_path=None,
    sensitivity: bool = True,
    profile: bool = True,
    plots: bool = True,
    flips_duration_s: float | None = None,
    timeout_s: float = 300.0,
    echo=None,
) -> dict:
    if echo is None:

        def echo(msg):  # flushed: forked workers must not inherit unwritten output
            print(msg, flush=True)

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    experiments = list(experiments or EXPERIMENTS)
    controllers = list(controllers or CONTROLLERS)
    skipped: dict[str, str] = {}
    if not any(c in controllers for c in OPTIONAL_CONTROLLERS) and controllers == list(CONTROLLERS):
        for c in OPTIONAL_CONTROLLERS:
            why = probe_controller(c, config_path)
            if why is None:
                controllers.append(c)
            else:
                skipped[c] = why
    plan_ = plan(controllers, experiments, sensitivity, flips_duration_s, config_path)
    n_cpu = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    jobs = max(1, min(jobs or n_cpu, len(plan_)))
    echo(
        f"bdq demo: {len(plan_)} runs on {jobs} processes -> {out}/"
        + "".join(f"\n  skipping {c}: {w}" for c, w in skipped.items())
    )
    done = [0]

    def on_done(i, r):
        j = plan_[i]
        if "child_error" in r:
            r = {"job": j.__dict__, "dir": j.name, "error": r["child_error"], "wall_s": 0.0}
        done[0] += 1
        e = evaluate(j.experiment, r)
        rt = r.get("metrics", {}).get("realtime_factor")
        echo(
            f"  [{done[0]:2d}/{len(plan_)}] {j.name:30s} {r['wall_s']:5.1f} s"
            + (f"  x{rt:5.1f}" if rt else "        ")
            + f"  {_ok(e['pass'])} {e['text'][:90]}"
        )

    raw = run_in_children([(run_job, (j, str(out), config_path, plots)) for j in plan_], jobs, timeout_s, on_done)
    results = [
        r if "child_error" not in r else {"job": j.__dict__, "dir": j.name, "error": r["child_error"], "wall_s": 0.0}
        for j, r in zip(plan_, raw, strict=True)
    ]
    prof = None
    if profile and "proposed" in controllers:
        runs = sorted(
            (tick_profile.profile(config_path=config_path) for _ in range(3)), key=lambda p: p["realtime_factor"]
        )
        prof = runs[-1]  # the best of three, alone: other tenants of the machine only slow it down
        prof["realtime_factors"] = [p["realtime_factor"] for p in runs]
        prof["realtime_factors_cpu"] = [p["realtime_factor_cpu"] for p in runs]
        echo("  profile: flips 6 s alone x3, realtime " + "/".join(f"x{p['realtime_factor']:.1f}" for p in runs))
    wall = time.perf_counter() - t0
    from sim import jsonio

    (out / "results.json").write_text(
        jsonio.dumps(
            {
                "wall_s": wall,
                "jobs": jobs,
                "skipped": skipped,
                "profile": prof,
                "runs": [{k: v for k, v in r.items() if k != "traceback"} for r in results],
            },
            indent=1,
        )
        + "\n"
    )
    rep = write_report(
        out,
        results,
        controllers=controllers,
        skipped=skipped,
        wall_s=wall,
        jobs=jobs,
        prof=prof,
        experiments=experiments,
    )
    echo(f"bdq demo: {wall:.0f} s; report {rep}")
    return {"results": results, "wall_s": wall, "report": rep, "profile": prof}


def _csv(s: str | None, allowed, what: str):
    if not s:
        return None
    items = [x.strip() for x in s.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad:
        raise ValueError(f"{what}: {', '.join(bad)} not in {', '.join(allowed)}")
    return items


def _cmd_demo(args: argparse.Namespace) -> int:
    try:
        from sim.run import CONTROLLERS as ALL

        controllers = _csv(args.controllers, ALL, "--controllers")
        experiments = _csv(args.experiments, tuple(EXPERIMENTS), "--experiments")
        if args.jobs is not None and args.jobs < 1:
            raise ValueError("--jobs: must be >= 1")
        if args.flips_duration is not None and not 0 < args.flips_duration <= 600:
            raise ValueError(f"--flips-duration: {args.flips_duration!r} must be in (0, 600] s")
        from sim.cli import check_out_dir

        check_out_dir(args.out)
    except ValueError as e:
        print(f"bdq demo: {e}", file=sys.stderr)
        return 2
    res = demo(
        Path(args.out),
        args.jobs,
        controllers,
        experiments,
        config_path=args.config,
        sensitivity=not args.no_sensitivity,
        profile=not args.no_profile,
        flips_duration_s=args.flips_duration,
    )
    errors = [r for r in res["results"] if "error" in r]
    for r in errors:
        print(f"bdq demo: {r['dir']}: {r['error']}", file=sys.stderr)
    return 1 if errors and all("error" in r for r in res["results"]) else 0


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="the paper's experiments with the proposed controller, baselines and "
        "ablations, in parallel; writes OUT/report.md",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--jobs", type=int, default=None, help="parallel processes (default: the CPUs)")
    p.add_argument("--config", default=None)
    p.add_argument(
        "--controllers", default=None, help=f"comma list (default {','.join(CONTROLLERS)} + px4-module if it runs)"
    )
    p.add_argument("--experiments", default=None, help=f"comma list (default {','.join(EXPERIMENTS)})")
    p.add_argument("--flips-duration", type=float, default=None, help="shorten the continuous-flips run (s)")
    p.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity runs")
    p.add_argument("--no-profile", action="store_true", help="skip the timed profiling run")
    p.set_defaults(func=_cmd_demo)
