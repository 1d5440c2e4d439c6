"""The one tick profiler (sim/tick_profile.py): its parts add up to the run, the bare C call is
timed once per controller step, and every wrapped method is restored afterwards. No assertion on
a time itself (those are benchmarks: make bench-sim)."""

from __future__ import annotations

import pytest

from sim import tick_profile
from sim.controller import Controller
from sim.estimator import Estimator
from sim.flightlog import FlightLogRecorder
from sim.sensors import Sensors


@pytest.mark.parametrize("cpu", [False, True])
def test_profile_parts_add_up_and_the_classes_are_restored(cpu):
    plant_cls = tick_profile.plant_classes()["builtin"]
    before = [
        (c, n, c.__dict__[n])
        for c, n in [
            (plant_cls, "step"),
            (plant_cls, "state"),
            (Sensors, "read"),
            (Estimator, "update"),
            (FlightLogRecorder, "append"),
            (Controller, "step"),
        ]
    ]
    p = tick_profile.profile("hover", 0.4, cpu=cpu)
    for c, n, orig in before:
        assert c.__dict__[n] is orig, (c, n)
    assert p["ticks"] == pytest.approx(0.4 / 0.002, abs=2)
    assert p["duration_s"] == pytest.approx(p["ticks"] * 0.002)
    assert sum(p["parts_s"].values()) == pytest.approx(p["loop_s"], rel=1e-12)
    assert set(p["parts_s"]) >= {tick_profile.C_CALL, tick_profile.WRAPPER, tick_profile.REST}
    assert all(v >= 0.0 for v in p["parts_s"].values())
    assert p["c_step_us_mean"] == pytest.approx(p["us_per_tick"][tick_profile.C_CALL])
    # the C call is inside the wrapper's call; both were timed once per tick
    assert p["parts_s"][tick_profile.C_CALL] > 0.0 and p["parts_s"][tick_profile.WRAPPER] > 0.0
    assert p["calls"][tick_profile.C_CALL] == p["calls"][tick_profile.WRAPPER] == p["ticks"]
    assert p["realtime_factor_untimed"] == pytest.approx(p["duration_s"] / p["loop_s"])
