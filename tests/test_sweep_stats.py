"""The sweep report's medians (sim/sweep/stats.py): the time to recovery over all runs and the
bootstrap intervals, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.sweep import report, stats
from sim.sweep.spec import SweepSpec


def test_time_to_recovery_counts_the_runs_that_did_not_recover():
    # 3 of 5 recovered: the median is the 3rd smallest time; the recovered runs' own median is 2
    t = stats.times_all_runs([1.0, None, 3.0, 2.0, None])
    assert stats.median(t) == 3.0
    assert np.median([1.0, 2.0, 3.0]) == 2.0
    # half or fewer recovered: not reached
    assert math.isinf(stats.median(stats.times_all_runs([1.0, 2.0, None, None])))
    assert math.isinf(stats.median(stats.times_all_runs([1.0, None, None])))
    assert math.isnan(stats.median(np.array([])))


def test_bootstrap_interval_of_a_median_matches_the_asymptotic_closed_form():
    # the sample median of n normal draws has standard error sqrt(pi / 2) sigma / sqrt(n)
    n, sigma = 400, 2.0
    x = np.random.default_rng(3).normal(5.0, sigma, n)
    m, lo, hi = stats.median_ci(x)
    assert m == pytest.approx(float(np.median(x)))
    assert lo < m < hi and lo < 5.0 < hi
    width = 2 * 1.959964 * math.sqrt(math.pi / 2) * sigma / math.sqrt(n)
    assert hi - lo == pytest.approx(width, rel=0.25)
    # reproducible (fixed generator)
    assert stats.median_ci(x) == (m, lo, hi)


def test_bootstrap_interval_reaches_the_runs_that_did_not_recover():
    # 53 of 100 recovered at 0.8 s: the median is 0.8 s but a resample with fewer than half
    # recovered is common, so the interval's upper end is "not reached"
    t = stats.times_all_runs([0.8] * 53 + [None] * 47)
    m, lo, hi = stats.median_ci(t)
    assert m == 0.8 and lo == 0.8 and math.isinf(hi)
    # all recovered alike: nothing to resample
    assert stats.median_ci(np.full(10, 1.5)) == (1.5, 1.5, 1.5)


def test_medians_table_names_each_controller_and_the_unreached_median(tmp_path):
    spec = SweepSpec(source=tmp_path / "s.toml", scenario="impact", controllers=("a", "b"), seeds=(1,))
    rows = [
        {"controller": "a", "outcome": "recovered", "recovery_time_s": 1.0 + 0.1 * i, "altitude_loss_m": 0.5}
        for i in range(6)
    ]
    rows += [{"controller": "b", "outcome": "survived", "recovery_time_s": None, "altitude_loss_m": 1.0}] * 4
    rows += [{"controller": "b", "outcome": "recovered", "recovery_time_s": 0.3, "altitude_loss_m": 0.2}] * 2
    rows += [{"controller": "b", "outcome": "error", "recovery_time_s": None, "altitude_loss_m": None}]
    text = report.medians_table_md(rows, spec)
    a, b = text.splitlines()[2:]
    assert a.startswith("| a | 6 | 6 | 1.25 [")
    assert b.startswith("| b | 6 | 2 | not reached [") and "| 1 [" in b


def test_impact_release_column_and_table(tmp_path):
    from sim.sweep import outcome

    assert outcome.impact_release({}) is None
    assert outcome.impact_release({"impact": {"captured": True, "release_reason": None}}) == "stays on"
    assert outcome.impact_release({"impact": {"captured": False, "release_reason": "slide"}}) == "slide"
    assert outcome.impact_release({"impact": {"captured": False, "release_reason": None}}) == "not captured"
    assert outcome.row({"impact": {"captured": True}})["impact_release"] == "stays on"
    spec = SweepSpec(source=tmp_path / "s.toml", scenario="impact", controllers=("a", "b"), seeds=(1,))
    rows = [{"controller": "a", "outcome": "recovered", "impact_release": "slide"}] * 2
    rows += [{"controller": "b", "outcome": "recovered", "impact_release": "stays on"}]
    assert report.release_table_md(rows, spec).splitlines() == [
        "| controller | slide | stays on |",
        "|---|---|---|",
        "| a | 2 | 0 |",
        "| b | 0 | 1 |",
    ]
    assert report.release_table_md([{"controller": "a", "outcome": "recovered"}], spec) is None


def test_excursion_table_counts_the_bands_per_controller(tmp_path):
    spec = SweepSpec(source=tmp_path / "s.toml", scenario="impact", controllers=("a", "b"), seeds=(1,))
    rows = [{"controller": "a", "outcome": "recovered", "excursion_deg": x} for x in (10.0, 50.0, 129.2, None)]
    rows += [{"controller": "b", "outcome": "crashed", "excursion_deg": None}]
    assert report.excursion_table_md(rows, spec).splitlines() == [
        "| controller | runs | beyond 45° | beyond 90° | largest [°] |",
        "|---|---:|---:|---:|---:|",
        "| a | 3 | 2 | 1 | 129.2 |",
        "| b | 0 | 0 | 0 | – |",
    ]
    assert report.excursion_table_md([{"controller": "a", "outcome": "recovered"}], spec) is None


def test_interval_does_not_depend_on_the_order_of_the_runs():
    x = np.random.default_rng(5).exponential(1.0, 60)
    assert stats.median_ci(x) == stats.median_ci(x[::-1]) == stats.median_ci(np.random.default_rng(6).permutation(x))
