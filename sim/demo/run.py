"""One demo run in a worker process (`run_job`: sim.run.run, logs, plots, metrics), the probe of
an optional controller, and the process pool with a per-run timeout (`run_in_children`)."""

from __future__ import annotations

import multiprocessing
import sys
import time
import traceback
from multiprocessing.connection import wait as _wait
from pathlib import Path

import numpy as np

from sim.demo.plan import MOTOR_DEADBAND_RAD_S, Job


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
