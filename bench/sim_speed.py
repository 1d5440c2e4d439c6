"""Simulation speed: the plant's step cost, the flight log's append cost, the realtime factor of
whole scenarios for each plant engine, and where a tick's time goes, measured in one process
and written to ``out/bench/sim_speed.json``.

Peers, side by side in one run, each in its best mode: the built-in plant in Python (the
reference, `--plant python`), the same plant with its hot loop in C (`--plant builtin`, the
default) flown by sim/run.py's Python tick loop and by the whole run in C (sim/tick_c.py, the
default where it applies), and MuJoCo (`--plant mujoco`). Realtime factors are the best of
`--repeats` runs, by wall clock and by this process's CPU time (the machine may be shared: CPU
time is what the process itself spent). `impact_cpu_s`: CPU seconds of one 6 s impact run per
controller (captured and bounced sphere), what a sweep costs per run; `sweep_estimate`: the
shipped full sweeps' CPU from those. `--before PATH`: the same realtime and impact figures for
another checkout (e.g. an older commit, `make build` done there), measured in subprocesses
alternating with this checkout's, repeat by repeat (`before_after`). These are wall-clock
figures of the machine they ran on, so they live here and not in tests (``make bench-sim``;
``python -m bench.sim_speed --help``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from codegen.config import load
from sim import tick_profile
from sim.flightlog import FlightLogRecorder
from sim.plant import PlantState
from sim.sim_config import plant_params_from_config


def _best_of(fn, repeats: int, inner: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def plant_step_us(cls) -> float:
    """One 2 ms step (4 RK4 substeps) of free flight at hover."""
    p = plant_params_from_config(load(), ground_z_m=-1e5)
    s0 = PlantState.hover(p, p_m=(0.0, 0.0, 10.0))
    plant = cls(p, s0)
    cmd = [float(w) for w in s0.motor_speed_rad_s]
    return 1e6 * _best_of(lambda: plant.step(cmd, 0.002), 5, 400)


def log_append_us() -> float:
    rec = FlightLogRecorder(capacity=16)
    pos, q, w = np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(4)
    k = [0]

    def one():
        k[0] += 1
        rec.append(k[0] * 0.002, pos, pos, q, pos, w, w, 0, pos)

    return 1e6 * _best_of(one, 3, 5000)


def realtime_factor(scenario: str, controller: str, plant: str, repeats: int, tick_loop: str = "auto") -> dict:
    from sim.run import run

    walls, cpus, sim_s = [], [], 0.0
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        res = run(scenario, controller, plant=plant, tick_loop=tick_loop)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        sim_s = float(res.log.t[-1] - res.log.t[0] + res.log.dt_s) if len(res.log) else 0.0
    return {
        "scenario": scenario,
        "controller": controller,
        "plant": plant,
        "tick_loop": "C (sim/tick_c.py)" if (tick_loop == "auto" and plant == "builtin") else "Python (sim/run.py)",
        "sim_s": sim_s,
        "wall_s": walls,
        "cpu_s": cpus,
        "realtime_factor": sim_s / min(walls),
        "realtime_factor_cpu": sim_s / min(cpus),
        "crashed": bool(res.metrics.get("crashed")),
        "flips": len(res.metrics.get("flips", [])),
    }


def split(scenario: str, plant: str, duration_s: float, cpu: bool = False) -> dict:
    """Per part of a tick (sim/tick_profile.py, the profile `bdq demo` reports too)."""
    p = tick_profile.profile(scenario, duration_s, plant=plant, cpu=cpu)
    return {
        "scenario": scenario,
        "plant": plant,
        "clock": p["clock"],
        "ticks": p["ticks"],
        "realtime_factor_untimed_parts_removed": p["realtime_factor_untimed"],
        "us_per_tick": p["us_per_tick"],
    }


def split_c_loop(scenario: str, repeats: int) -> dict:
    """The whole run in C: CPU per tick of the run (set-up and metrics included), of which the
    controller's C call (its thread CPU time per tick, `step_us`) and the rest of the C loop
    (sensors, estimator, plant, log row) with Python's set-up and metrics."""
    from sim.run import run

    best = None
    for _ in range(repeats):
        c0 = time.process_time()
        res = run(scenario, "proposed")
        cpu = time.process_time() - c0
        if best is None or cpu < best[0]:
            best = (cpu, res)
    cpu, res = best
    ticks = len(res.log)
    ctl_us = float(res.step_us.mean())
    return {
        "scenario": scenario,
        "plant": "builtin",
        "tick_loop": "C (sim/tick_c.py)",
        "ticks": ticks,
        "realtime_factor_cpu": ticks * res.log.dt_s / cpu,
        "us_per_tick": {
            "whole run (CPU)": 1e6 * cpu / ticks,
            "controller: bare C call (bdq_controller_step, thread CPU)": ctl_us,
            "sensors, estimator, plant, log row in C + Python set-up and metrics": 1e6 * cpu / ticks - ctl_us,
        },
    }


IMPACT_CASES = {"captured": {}, "bounced": {"impact.capture": "false"}}
SWEEP_RUNS = {"sweeps/envelope.toml": 1800, "sweeps/mismatch.toml": 1350}


def impact_cpu(repeats: int) -> dict:
    """CPU seconds of one 6 s impact run (1 kg from 1 m, the default), best of repeats."""
    from sim.run import run

    out = {}
    for ctl in ("proposed", "lee", "px4"):
        for case, ov in IMPACT_CASES.items():
            best = float("inf")
            for _ in range(repeats):
                c0 = time.process_time()
                run("impact", ctl, overrides=ov, duration_s=6.0)
                best = min(best, time.process_time() - c0)
            out[f"{ctl}/{case}"] = best
    return out


def sweep_estimate(cpu: dict) -> dict:
    """The full shipped sweeps' CPU from the mean CPU per impact run (controllers and contact
    cases weighted equally, as the specs do) and its wall time on 2 idle workers."""
    mean = sum(cpu.values()) / len(cpu)
    runs = sum(SWEEP_RUNS.values())
    return {
        "mean_cpu_per_run_s": mean,
        "runs": runs,
        "cpu_h": mean * runs / 3600.0,
        "wall_min_on_2_idle_workers": mean * runs / 2.0 / 60.0,
    }


_PROBE = """
import json, sys, time
from sim.run import run
kind, arg = sys.argv[1], json.loads(sys.argv[2])
c0 = time.process_time()
if kind == "flips":
    res = run("flips", "proposed")
    sim_s = len(res.log) * res.log.dt_s
    print(json.dumps({"cpu_s": time.process_time() - c0, "sim_s": sim_s}))
else:
    run("impact", arg[0], overrides=arg[1], duration_s=6.0)
    print(json.dumps({"cpu_s": time.process_time() - c0}))
"""


def _probe(checkout: Path, kind: str, arg) -> dict:
    """One measurement in a fresh process running `checkout`'s code (its own sim/ and extensions)."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    r = subprocess.run(
        [sys.executable, "-c", _PROBE, kind, json.dumps(arg)],
        cwd=checkout,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])


def before_after(before: Path, repeats: int) -> dict:
    """flips' CPU realtime factor and the impact runs' CPU, `before` and this checkout alternating
    run by run (the same load for both), best of repeats."""
    here = Path(__file__).resolve().parent.parent
    jobs = [("flips", None)] + [("impact", [c, ov]) for c in ("proposed", "lee", "px4") for ov in IMPACT_CASES.values()]
    names = ["flips realtime factor (CPU)"] + [
        f"impact CPU s: {c}/{k}" for c in ("proposed", "lee", "px4") for k in IMPACT_CASES
    ]
    best = {side: [float("inf")] * len(jobs) for side in ("before", "after")}
    sim_s = 18.0
    for _ in range(repeats):
        for i, (kind, arg) in enumerate(jobs):
            for side, root in (("before", before), ("after", here)):
                r = _probe(root, kind, arg)
                best[side][i] = min(best[side][i], r["cpu_s"])
                sim_s = r.get("sim_s", sim_s)
    table = {}
    for i, name in enumerate(names):
        b, a = best["before"][i], best["after"][i]
        if i == 0:
            b, a = sim_s / b, sim_s / a
        table[name] = {"before": b, "after": a}
    return {"before": str(before), "repeats": repeats, "best_of": table}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sim_speed", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench/sim_speed.json"))
    ap.add_argument("--scenarios", nargs="*", default=["flips"])
    ap.add_argument("--plants", nargs="*", default=None, help="default: every engine available")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before", type=Path, default=None, help="another checkout to compare with (make build done)")
    args = ap.parse_args(argv)
    if args.before is not None and not (args.before / "sim" / "run.py").is_file():
        print(f"--before: {args.before} is not a checkout (no sim/run.py)", file=sys.stderr)
        return 2
    classes = tick_profile.plant_classes()
    plants = args.plants or list(classes)
    doc = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "plant_step_2ms_us": {k: plant_step_us(classes[k]) for k in plants},
        "log_append_us": log_append_us(),
        "scenarios": [realtime_factor(s, "proposed", pl, args.repeats) for s in args.scenarios for pl in plants]
        + [
            realtime_factor(s, "proposed", "builtin", args.repeats, "python")
            for s in args.scenarios
            if "builtin" in plants
        ],
        "split": [split(s, pl, 6.0) for s in args.scenarios for pl in plants],
        "split_cpu": [split(s, pl, 6.0, cpu=True) for s in args.scenarios for pl in plants],
        "split_c_loop": [split_c_loop(s, args.repeats) for s in args.scenarios if "builtin" in plants],
        "impact_cpu_s": impact_cpu(args.repeats),
    }
    doc["sweep_estimate"] = sweep_estimate(doc["impact_cpu_s"])
    if args.before is not None:
        doc["before_after"] = before_after(args.before.resolve(), args.repeats)
    doc["load_average_1min_end"] = os.getloadavg()[0]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
