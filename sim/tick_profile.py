"""Where a tick's time goes: one `sim.run.run` of the proposed controller with an accumulator
around each part of the loop (plant step and state snapshot, sensors, estimator, log recorder,
the controller's Python/cffi wrapper and the bare C call inside it). `bdq demo` (its report's
profile) and `bench/sim_speed.py` (`make bench-sim`) both measure with `profile()`.

clock: wall (`time.perf_counter_ns`, ~0.3 us per reading) or this thread's CPU time
(`time.thread_time_ns`, a system call: comparable when the machine is shared). The cost of the
readings themselves is measured once and taken off each part. These are figures of the machine
they ran on: they go to reports and benchmarks, never into tests' assertions.
"""

from __future__ import annotations

import time

from codegen import config as config_mod
from sim.controllers import registry
from sim.estimator import Estimator
from sim.flightlog import FlightLogRecorder
from sim.plant import Plant
from sim.sensors import Sensors

C_CALL = "controller: bare C call (bdq_controller_step)"
WRAPPER = "controller: Python/cffi wrapper (in/out structs, numpy)"
REST = "rest of run() (sim/run.py: set-up, set points, metrics)"


def plant_classes() -> dict:
    """The plant engines available here, by `sim.run.run(plant=...)` name."""
    out = {"python": Plant}
    from sim import plant_c

    if plant_c.available():
        out["builtin"] = plant_c.CPlant
    try:
        import mujoco  # noqa: F401

        from sim.plant_mujoco import MujocoPlant

        out["mujoco"] = MujocoPlant
    except ImportError:
        pass
    return out


class Timer:
    """ns accumulators (and call counts) around methods / property getters of classes,
    restored by close(). `overhead_ns`: one reading of the clock."""

    def __init__(self, clock=time.perf_counter_ns):
        self.acc: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self.clock = clock
        n = 20000
        t0 = clock()
        for _ in range(n):
            clock()
        self.overhead_ns = (clock() - t0) / n
        self._undo: list = []

    def add(self, label: str, ns: int) -> None:
        self.acc[label] = self.acc.get(label, 0) + ns
        self.calls[label] = self.calls.get(label, 0) + 1

    def method(self, cls, name: str, label: str) -> None:
        orig = cls.__dict__[name]
        clock, add = self.clock, self.add

        if isinstance(orig, property):
            fget = orig.fget

            def timed_get(obj):
                t0 = clock()
                try:
                    return fget(obj)
                finally:
                    add(label, clock() - t0)

            setattr(cls, name, property(timed_get, orig.fset))
        else:

            def timed(*a, **k):
                t0 = clock()
                try:
                    return orig(*a, **k)
                finally:
                    add(label, clock() - t0)

            setattr(cls, name, timed)
        self._undo.append((cls, name, orig))

    def close(self) -> None:
        for cls, name, orig in reversed(self._undo):
            setattr(cls, name, orig)
        self._undo.clear()


class TimedLib:
    """Forwards to the controller's cffi lib; times bdq_controller_step (the bare C call)."""

    def __init__(self, lib, timer: Timer):
        self._lib, self._t = lib, timer

    def __getattr__(self, name):
        return getattr(self._lib, name)

    def bdq_controller_step(self, *a):
        t0 = self._t.clock()
        r = self._lib.bdq_controller_step(*a)
        self._t.add(C_CALL, self._t.clock() - t0)
        return r


def profile(
    scenario: str = "flips",
    duration_s: float = 6.0,
    *,
    config_path: str | None = None,
    plant: str = "builtin",
    cpu: bool = False,
) -> dict:
    """One proposed run, alone, each part of the loop timed. Returns the seconds per part
    (`parts_s`; they add up to `loop_s`, the run() call by `clock` less the readings' own cost),
    the same per tick (`us_per_tick`), realtime factors (the run's own, of its tick loop by wall
    clock; of `loop_s`; by this process's CPU time over the run() call) and the run's controller step
    figures (`controller_step_us`, from sim/run.py)."""
    from sim import run as sim_run
    from sim.controller import Controller

    cfg = config_mod.load(config_path)
    ctl = registry.make("proposed", cfg)
    t = Timer(time.thread_time_ns if cpu else time.perf_counter_ns)
    ctl.lib = TimedLib(ctl.lib, t)
    cls = plant_classes()[plant]
    t.method(cls, "step", "plant step (RK4, rotors, ESC, ground, contact)")
    t.method(cls, "state", "plant state snapshot")
    t.method(Sensors, "read", "sensors (gyro, motion capture, noise)")
    t.method(Estimator, "update", "estimator (gyro propagation, delay compensation)")
    t.method(FlightLogRecorder, "append", "log recorder")
    t.method(Controller, "step", WRAPPER)
    c0, p0, w0 = time.thread_time_ns(), time.process_time(), time.perf_counter_ns()
    try:
        res = sim_run.run(
            scenario, "proposed", config_path=config_path, duration_s=duration_s, plant=plant, controller_instance=ctl
        )
    finally:
        t.close()
    loop_ns = (time.thread_time_ns() - c0) if cpu else (time.perf_counter_ns() - w0)
    cpu_s = time.process_time() - p0
    ticks = len(res.log)
    sim_s = ticks * res.log.dt_s
    parts = {k: max(0.0, v - t.calls.get(k, 0) * t.overhead_ns) for k, v in t.acc.items()}
    c_ns = parts.pop(C_CALL, 0.0)
    # the wrapper's accumulator holds the C call and its readings: take them off
    parts[WRAPPER] = max(0.0, parts.get(WRAPPER, 0.0) - c_ns - t.calls.get(C_CALL, 0) * t.overhead_ns)
    parts[C_CALL] = c_ns
    readings = 2 * sum(t.calls.values()) * t.overhead_ns  # what the timing itself cost
    parts[REST] = max(0.0, loop_ns - readings - sum(parts.values()))
    parts_s = {k: v * 1e-9 for k, v in sorted(parts.items(), key=lambda kv: -kv[1])}
    loop_s = sum(parts_s.values())
    return {
        "scenario": scenario,
        "plant": plant,
        "clock": "thread CPU time" if cpu else "wall",
        "duration_s": sim_s,
        "ticks": ticks,
        "loop_s": loop_s,
        "parts_s": parts_s,
        "us_per_tick": {k: v * 1e6 / max(1, ticks) for k, v in parts_s.items()},
        "calls": dict(t.calls),
        "realtime_factor": res.metrics["realtime_factor"],  # the run's own: its tick loop, wall
        "realtime_factor_untimed": sim_s / loop_s if loop_s > 0 else None,  # run(), by clock, readings off
        "realtime_factor_cpu": sim_s / cpu_s if cpu_s > 0 else None,
        "controller_step_us": res.metrics["controller_step_us"],
        "c_step_us_mean": c_ns * 1e-3 / max(1, ticks),
    }


__all__ = ["C_CALL", "REST", "WRAPPER", "Timer", "TimedLib", "plant_classes", "profile"]
