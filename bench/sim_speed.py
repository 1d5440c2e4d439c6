"""Simulation speed: the plant's step cost, the flight log's append cost, the realtime factor of
whole scenarios for each plant engine, and where a tick's time goes, measured in one process
and written to ``out/bench/sim_speed.json``.

Peers, side by side in one run, each in its best mode: the built-in plant in Python (the
reference, `--plant python`), the same plant with its hot loop in C (`--plant builtin`, the
default) and MuJoCo (`--plant mujoco`). Realtime factors are the best of `--repeats` runs,
by wall clock and by this process's CPU time (the machine may be shared: CPU time is what the
process itself spent). These are wall-clock figures of the machine they ran on, so they live
here and not in tests (``make bench-sim``; ``python -m bench.sim_speed --help``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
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


def realtime_factor(scenario: str, controller: str, plant: str, repeats: int) -> dict:
    from sim.run import run

    walls, cpus, sim_s = [], [], 0.0
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        res = run(scenario, controller, plant=plant)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        sim_s = float(res.log.t[-1] - res.log.t[0] + res.log.dt_s) if len(res.log) else 0.0
    return {
        "scenario": scenario,
        "controller": controller,
        "plant": plant,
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sim_speed", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench/sim_speed.json"))
    ap.add_argument("--scenarios", nargs="*", default=["flips"])
    ap.add_argument("--plants", nargs="*", default=None, help="default: every engine available")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    classes = tick_profile.plant_classes()
    plants = args.plants or list(classes)
    doc = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "plant_step_2ms_us": {k: plant_step_us(classes[k]) for k in plants},
        "log_append_us": log_append_us(),
        "scenarios": [realtime_factor(s, "proposed", pl, args.repeats) for s in args.scenarios for pl in plants],
        "split": [split(s, pl, 6.0) for s in args.scenarios for pl in plants],
        "split_cpu": [split(s, pl, 6.0, cpu=True) for s in args.scenarios for pl in plants],
    }
    doc["load_average_1min_end"] = os.getloadavg()[0]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
