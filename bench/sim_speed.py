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


def _plant_classes() -> dict:
    out = {"python": Plant}
    from sim import plant_c
    if plant_c.available():
        out["builtin"] = plant_c.CPlant
    try:
        from sim.plant_mujoco import MujocoPlant
        import mujoco  # noqa: F401
        out["mujoco"] = MujocoPlant
    except ImportError:
        pass
    return out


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
    return {"scenario": scenario, "controller": controller, "plant": plant, "sim_s": sim_s,
            "wall_s": walls, "cpu_s": cpus,
            "realtime_factor": sim_s / min(walls), "realtime_factor_cpu": sim_s / min(cpus),
            "crashed": bool(res.metrics.get("crashed")), "flips": len(res.metrics.get("flips", []))}


class _Timer:
    """ns accumulators around methods / property getters of classes (restored by close())."""

    def __init__(self):
        self.acc: dict[str, int] = {}
        self._undo = []

    def method(self, cls, name: str, label: str) -> None:
        orig = cls.__dict__[name]
        acc = self.acc

        if isinstance(orig, property):
            fget = orig.fget

            def timed_get(obj):
                t0 = time.perf_counter_ns()
                try:
                    return fget(obj)
                finally:
                    acc[label] = acc.get(label, 0) + time.perf_counter_ns() - t0
            setattr(cls, name, property(timed_get, orig.fset))
        else:
            def timed(*a, **k):
                t0 = time.perf_counter_ns()
                try:
                    return orig(*a, **k)
                finally:
                    acc[label] = acc.get(label, 0) + time.perf_counter_ns() - t0
            setattr(cls, name, timed)
        self._undo.append((cls, name, orig))

    def close(self) -> None:
        for cls, name, orig in reversed(self._undo):
            setattr(cls, name, orig)
        self._undo.clear()


def split(scenario: str, plant: str, duration_s: float) -> dict:
    """Per part of a tick (as sim/demo.py's profile: ns accumulators, ~0.3 us each call)."""
    import sim.run as R
    from sim.estimator import Estimator
    from sim.sensors import Sensors
    cls = _plant_classes()[plant]
    t = _Timer()
    t.method(cls, "step", "plant step (RK4, rotors, ESC, ground, contact)")
    t.method(cls, "state", "plant state snapshot")
    t.method(Sensors, "read", "sensors (gyro, motion capture, noise)")
    t.method(Estimator, "update", "estimator (gyro propagation, delay compensation)")
    t.method(FlightLogRecorder, "append", "log recorder")
    orig_make = R.make_controller

    def make(name, cfg):
        ctl = orig_make(name, cfg)
        if hasattr(ctl, "lib"):
            from sim.demo import _TimedLib
            ctl.lib = _TimedLib(ctl.lib, t.acc)
        return ctl
    R.make_controller = make
    try:
        res = R.run(scenario, "proposed", duration_s=duration_s, plant=plant)
    finally:
        R.make_controller = orig_make
        t.close()
    ticks = len(res.log)
    sim_s = ticks * res.log.dt_s
    loop_s = sim_s / res.metrics["realtime_factor"]
    parts = {k: v * 1e-9 for k, v in t.acc.items()}
    c_s = parts.pop("C bdq_controller_step", 0.0)
    parts["controller: bare C call (bdq_controller_step)"] = c_s
    parts["controller: Python/cffi wrapper"] = max(0.0, float(np.sum(res.step_us)) * 1e-6 - c_s)
    parts["rest of the loop (sim/run.py)"] = max(0.0, loop_s - sum(parts.values()))
    return {"scenario": scenario, "plant": plant, "ticks": ticks, "loop_wall_s": loop_s,
            "realtime_factor": res.metrics["realtime_factor"],
            "us_per_tick": {k: v * 1e6 / ticks for k, v in sorted(parts.items(), key=lambda kv: -kv[1])}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sim_speed", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench/sim_speed.json"))
    ap.add_argument("--scenarios", nargs="*", default=["flips"])
    ap.add_argument("--plants", nargs="*", default=None, help="default: every engine available")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    classes = _plant_classes()
    plants = args.plants or list(classes)
    doc = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
           "plant_step_2ms_us": {k: plant_step_us(classes[k]) for k in plants},
           "log_append_us": log_append_us(),
           "scenarios": [realtime_factor(s, "proposed", pl, args.repeats) for s in args.scenarios for pl in plants],
           "split": [split(s, pl, 6.0) for s in args.scenarios for pl in plants]}
    doc["load_average_1min_end"] = os.getloadavg()[0]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
