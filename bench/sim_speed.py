"""Simulation speed: the plant's step cost, the flight log's append cost and the realtime
factor of whole scenarios, measured in one process and written to ``out/bench/sim_speed.json``.

These are wall-clock figures of the machine they ran on, so they live here and not in tests
(``make bench-sim``; ``python -m bench.sim_speed --help``).
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from codegen.config import load
from sim.flightlog import FlightLogRecorder
from sim.plant import Plant, PlantState
from sim.sim_config import plant_params_from_config


def _best_of(fn, repeats: int, inner: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def plant_step_us() -> float:
    p = plant_params_from_config(load(), ground_z_m=-1e5)
    s0 = PlantState.hover(p, p_m=(0.0, 0.0, 10.0))
    plant = Plant(p, s0)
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


def realtime_factor(scenario: str, controller: str) -> dict:
    from sim.run import run
    t0 = time.perf_counter()
    res = run(scenario, controller)
    wall = time.perf_counter() - t0
    sim_s = float(res.log.t[-1] - res.log.t[0]) if len(res.log) else 0.0
    return {"scenario": scenario, "controller": controller, "sim_s": sim_s, "wall_s": wall,
            "realtime_factor": sim_s / wall if wall > 0 else float("nan")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sim_speed", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench/sim_speed.json"))
    ap.add_argument("--scenarios", nargs="*", default=["flips"])
    args = ap.parse_args(argv)
    doc = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "plant_step_2ms_us": plant_step_us(), "log_append_us": log_append_us(),
           "scenarios": [realtime_factor(s, "proposed") for s in args.scenarios]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
