"""The whole run in C (sim/tick_core.c via sim/tick_c.py) against sim/run.py's Python tick loop
(the reference: sensors.py, estimator.py, the controller's Python wrapper, the plant's C core one
step at a time): the same computation in the same order, so the same log bit for bit, the same
flips and the same metrics -- over continuous flips, sensor latencies, a random-walk bias, noise
switched off, the ablations, and a run that ends in a crash."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from sim import tick_c
from sim.run import run

pytest.importorskip("sim._bdq_plant")

CASES = [
    ("flips", "proposed", {}),
    (
        "hover",
        "proposed",
        {
            "sensors.gyro_latency_s": "0.004",
            "sensors.gyro_bias_random_walk_rad_s2_sqrt_hz": "0.01",
            "sensors.mocap_latency_s": "0.03",
            "sensors.mocap_rate_hz": "120",
        },
    ),
    (
        "flip",
        "paper-rule",
        {"sensors.gyro_noise_density_rad_s_sqrt_hz": "0", "sensors.gyro_bias_std_rad_s": "0", "plant.mass_kg": "2.6"},
    ),
    ("flip", "no-eso", {"sensors.mocap_attitude_noise_rad": "0", "sensors.mocap_position_noise_m": "0"}),
    # a gyro whose full scale the flip's 10 rad/s passes: the readings saturate alike in both loops
    ("flip", "proposed", {"sensors.gyro_range_rad_s": "6.0"}),
]


def _same(a, b):
    assert a.log.data.shape == b.log.data.shape
    assert a.log.data.tobytes() == b.log.data.tobytes()
    assert [(e.t_s, e.cause) for e in a.log.flips] == [(e.t_s, e.cause) for e in b.log.flips]
    skip = ("realtime_factor", "controller_step_us")
    assert {k: v for k, v in a.metrics.items() if k not in skip} == {
        k: v for k, v in b.metrics.items() if k not in skip
    }


@pytest.mark.parametrize("scenario,controller,overrides", CASES)
def test_the_c_run_is_the_python_loop_bit_for_bit(scenario, controller, overrides, monkeypatch):
    flown = []
    orig = tick_c.fly
    monkeypatch.setattr(tick_c, "fly", lambda *a, **k: flown.append(1) or orig(*a, **k))
    duration = 4.0 if scenario == "flips" else None
    a = run(scenario, controller, overrides=overrides, duration_s=duration, tick_loop="python")
    assert not flown
    b = run(scenario, controller, overrides=overrides, duration_s=duration)
    assert flown == [1]  # the C loop did fly it
    _same(a, b)
    if scenario == "flips":
        assert len(b.log.flips) == 2 and b.metrics["final_mode"] == "normal"


def test_a_crash_ends_the_c_run_where_the_python_loop_ends():
    """Motors far slower than the controller's model (200 ms against the 60 ms it models with
    its lag margin): it oscillates, falls and touches down too fast, the plant stops and so do
    both loops, at the same tick."""
    kw = dict(overrides={"plant.time_constant_s": "0.2"}, duration_s=4.0)
    a, b = run("hover", "proposed", tick_loop="python", **kw), run("hover", "proposed", **kw)
    assert b.metrics["crashed"] and "touchdown" in b.metrics["crash_reason"] and len(b.log) < 2000
    _same(a, b)


def test_runs_that_need_python_between_ticks_fly_the_python_loop(monkeypatch):
    monkeypatch.setattr(tick_c, "fly", lambda *a, **k: pytest.fail("an impact flew the C loop"))
    run("impact", "proposed", duration_s=0.5)
    run("hover", "lee", duration_s=0.2)
    run("hover", "proposed", duration_s=0.2, plant="python")
    run("hover", "proposed", duration_s=0.2, overrides={"wind.speed_m_s": "2"})


def test_a_wrapped_controller_library_flies_the_python_loop(monkeypatch):
    """A profiler's wrapper around the cffi lib (sim/tick_profile.py's TimedLib) cannot be called from C."""
    import sim.run as R

    class Wrapped:
        def __init__(self, lib):
            self._lib = lib

        def __getattr__(self, name):
            return getattr(self._lib, name)

    orig = R.make_controller

    def make(name, cfg):
        ctl = orig(name, cfg)
        ctl.lib = Wrapped(ctl.lib)
        return ctl

    monkeypatch.setattr(R, "make_controller", make)
    monkeypatch.setattr(tick_c, "fly", lambda *a, **k: pytest.fail("a wrapped lib flew the C loop"))
    assert len(run("hover", "proposed", duration_s=0.2).log) == 100


@pytest.mark.parametrize("name", ["tick_core.c", "plant_core.c"])
def test_tick_core_is_warning_free_c99(name):
    src = Path(__file__).resolve().parent.parent / "sim" / name
    r = subprocess.run(
        ["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion", "-Wshadow"]
        + ["-Wconversion", "-O2", "-c", str(src), "-o", "/dev/null"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr


def test_step_us_and_rows_are_one_per_tick():
    res = run("hover", "proposed", duration_s=1.0)
    assert len(res.step_us) == len(res.log) == 500 and np.all(res.step_us > 0)
    assert np.all(np.diff(res.log.t) > 0)


def test_the_float_build_flies_the_same_in_c():
    """bdq_real float: the C loop hands the controller the same float inputs as cffi does."""
    from sim.controller import Controller

    a = run("flip", "proposed", controller_instance=Controller("float"), tick_loop="python")
    b = run("flip", "proposed", controller_instance=Controller("float"))
    _same(a, b)
