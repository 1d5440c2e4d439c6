"""A whole closed-loop run in C (sim/tick_core.c through cffi, built into sim/_bdq_plant by
`make build`): sim/run.py's tick loop with its sensors (sim/sensors.py), estimator
(sim/estimator.py), the generated controller and the built-in plant's C core, one C call per run.

The Python loop in sim/run.py is the reference; this is the same computation in the same order
(tests/test_tick_core.py holds the two bit for bit equal), taken when nothing in the run needs
Python between ticks (`eligible`): the generated controller (sim.controller.Controller) on the
built-in plant in C, no disturbance, no mission from the ground, no live MAVLink, no input
recording. The controller's step is reached through a function pointer into its own extension
(sim/tick_controller.c, compiled there by sim/build_ffi.py), so any config's C flies this way.
The noise is the sensors' own stream of standard normals (Sensors._normal), read ahead by the
most a run can use (the generator is the run's own; its state after the run is not used).
The per-tick controller time (`step_us`, metrics.json's controller_step_us) is that of the C call
alone here, by this thread's CPU clock (the Python loop times its wrapper call by the wall clock).
"""

from __future__ import annotations

import numpy as np

from sim.controller import Controller
from sim.estimator import Estimator
from sim.flightlog import NCOL, FlightLogRecorder
from sim.sensors import Sensors

MAX_PENDING, MAX_HISTORY = 64, 512  # tick_core.h: BDQ_TICK_MAX_PENDING, BDQ_TICK_MAX_HISTORY
NORMALS_PER_TICK = 12  # at most: a gyro sample (bias step, noise) and a motion-capture sample (p, q)


def _lib():
    from sim import _bdq_plant

    return _bdq_plant.ffi, _bdq_plant.lib


def eligible(plant, ctl, sensors: Sensors, estimator: Estimator, dt_s: float, *, needs_python: bool) -> bool:
    """True if this run can fly in C (see the module docstring)."""
    from sim.plant_c import CPlant

    if needs_python or type(plant) is not CPlant or not isinstance(ctl, Controller):
        return False
    try:  # its own extension (not a wrapper around it, e.g. a profiler's) with the tick entry point
        ctl.ffi.addressof(ctl.lib, "bdq_tick_controller_step")
    except (AttributeError, TypeError):
        return False
    try:
        _lib()
    except ImportError:
        return False
    p = sensors.params
    pending = max(p.gyro_latency_s * p.gyro_rate_hz, p.mocap_latency_s * p.mocap_rate_hz) + 2.0
    return pending < MAX_PENDING and estimator._history_s / dt_s + 2.0 < MAX_HISTORY


def fly(
    plant,
    ctl: Controller,
    sensors: Sensors,
    estimator: Estimator,
    rec: FlightLogRecorder,
    *,
    dt_s: float,
    mode_requests: np.ndarray,
    pos_sp_m,
    max_substep_s: float,
) -> np.ndarray:
    """Fly len(mode_requests) ticks (fewer if the plant crashes) from the plant's state, appending
    the rows and flips to rec. Returns the controller time per tick [us]."""
    ffi, lib = _lib()
    n = len(mode_requests)
    tp = ffi.new("bdq_tick_params *")
    sp = sensors.params
    tp.dt_s = dt_s
    tp.gyro_period_s, tp.gyro_latency_s = sensors._gyro._period, sensors._gyro._latency
    tp.mocap_period_s, tp.mocap_latency_s = sensors._mocap._period, sensors._mocap._latency
    tp.gyro_sigma, tp.bias_step_sigma = sensors._gyro_sigma, sensors._bias_step_sigma
    tp.pos_sigma, tp.att_sigma = sp.mocap_position_noise_m, sp.mocap_attitude_noise_rad
    tp.gyro_range = sp.gyro_range_rad_s
    tp.est_gain, tp.est_history_s = estimator.gain, estimator._history_s
    tp.pos_sp = [float(x) for x in pos_sp_m]
    tp.max_substep_s = max_substep_s
    z = np.ascontiguousarray(sensors._normal.take(NORMALS_PER_TICK * n))
    bias = ffi.new("double[3]", sensors.gyro_bias_rad_s.tolist())
    mr = np.ascontiguousarray(mode_requests, dtype=np.intc)
    rows = np.empty((n, NCOL))
    flips = np.zeros(n, dtype=np.intc)
    step_us = np.zeros(n)
    work = ffi.new("char[]", lib.bdq_tick_work_size())
    res = ffi.new("bdq_tick_result *")
    cf = ctl.ffi

    def addr(ptr):
        return ffi.cast("void *", int(cf.cast("uintptr_t", ptr)))

    fn = ffi.cast("bdq_tick_ctl_fn", int(cf.cast("uintptr_t", cf.addressof(ctl.lib, "bdq_tick_controller_step"))))
    lib.bdq_tick_run(
        tp, plant._pp, plant._s, n, ffi.from_buffer("int[]", mr), bias, ffi.from_buffer("double[]", z), len(z), fn,
        addr(ctl.c), addr(ctl._in), addr(ctl._sp), addr(ctl._out), ffi.from_buffer("double[]", rows),
        ffi.from_buffer("int[]", flips), ffi.from_buffer("double[]", step_us), work, res,
    )  # fmt: skip
    if res.out_of_normals:
        raise RuntimeError("tick_core: ran out of normals (NORMALS_PER_TICK is too small)")
    k = res.ticks
    sensors.gyro_bias_rad_s = np.array(list(bias))
    rec.extend(rows[:k])
    for i in np.flatnonzero(flips[:k]):
        rec.add_flip(int(i) * dt_s, "command" if flips[i] == 1 else "disturbance")
    return step_us[:k]
