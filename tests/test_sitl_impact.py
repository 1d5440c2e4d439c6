"""The 1 m impact flown with the host-built PX4 module in the loop (the same BdqControl.cpp that
goes into PX4, generated C in float, uORB messages in float32 NED/FRD) gives the result of the
direct cffi step (double)."""

from __future__ import annotations

import numpy as np
import pytest

from sim import run as run_mod

pytestmark = [pytest.mark.slow]

DURATION_S = 2.6  # impact at 1.0 s, then 1.6 s of recovery


@pytest.fixture(scope="module")
def runs():
    try:
        from firmware_shim.host.build import build_host_module

        build_host_module("float")  # what run("...", "px4-module") flies: PX4 builds float
    except Exception as e:  # no C++ compiler: say so
        pytest.skip(f"host PX4 module cannot be built here: {e}")
    return {c: run_mod.run("impact", c, duration_s=DURATION_S) for c in ("proposed", "px4-module")}


def test_same_outcome(runs):
    a, b = runs["proposed"].metrics, runs["px4-module"].metrics
    assert a["crashed"] is False and b["crashed"] is False
    assert [f["cause"] for f in a["flips"]] == [f["cause"] for f in b["flips"]]  # same mode switches
    assert a["final_mode"] == b["final_mode"]
    assert b["eso_peak_rad_s2"] == pytest.approx(a["eso_peak_rad_s2"], rel=0.03)
    assert b["max_tilt_error_deg"] == pytest.approx(a["max_tilt_error_deg"], abs=2.0)


def test_trajectory_within_tolerance(runs):
    """Tolerance: the module's uORB topics are float32, so the two loops drift apart by rounding
    only; 5 cm in position and 2 deg of attitude over the run bound that drift."""
    la, lb = runs["proposed"].log, runs["px4-module"].log
    n = min(len(la), len(lb))
    dp = np.linalg.norm(la.pos[:n] - lb.pos[:n], axis=1)
    dots = np.abs(np.sum(la.quat[:n] * lb.quat[:n], axis=1)).clip(max=1.0)
    dang = np.degrees(2 * np.arccos(dots))
    assert dp.max() < 0.05, dp.max()
    assert dang.max() < 2.0, dang.max()
