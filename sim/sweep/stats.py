"""Medians of a sweep's runs with their sampling uncertainty.

Two things the headline medians alone get wrong:
- **Time to recovery over all runs.** A median over the recovered runs only rewards a controller
  that recovers in the easy cases and not at all in the others. Here a run that did not recover
  by its end counts as later than any that did (the time-to-event median, as a survival
  analysis takes it): the median is a time only if more than half of the runs recovered.
- **How many seeds a comparison needs.** Where the outcome of a run hinges on a near coin flip
  (the paper's 1 m hit: whether the sphere slides off the frame in the first milliseconds), ten
  seeds can put a median on either side of another controller's. The 95 % interval says when
  the seeds resolve the comparison: a percentile bootstrap over the runs
  (scipy.stats.bootstrap), with a fixed generator so that a report is reproducible.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

#: bootstrap resamples and the generator's seed (the report must not change between runs)
N_RESAMPLES = 2000
SEED = 20261217


def times_all_runs(times: list[float | None]) -> np.ndarray:
    """Recovery times of all runs, a run that did not recover (None) as +inf."""
    return np.array([math.inf if t is None else float(t) for t in times], dtype=float)


def median(values: np.ndarray) -> float:
    """The median (+inf if it falls among the +inf entries); nan for no values."""
    v = np.asarray(values, dtype=float)
    return float(np.median(v)) if v.size else math.nan


def median_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """(median, low, high): the median and its percentile-bootstrap interval at `level`. +inf
    entries (runs not recovered) are valid samples; an interval end among them is +inf. Fewer than
    two values: the interval is the median itself (nothing to resample)."""
    v = np.sort(np.asarray(values, dtype=float))  # the runs' order (completion order) must not matter
    m = median(v)
    if v.size < 2 or np.all(v == v[0]):
        return m, m, m
    with np.errstate(invalid="ignore", divide="ignore"):
        r = stats.bootstrap(
            (v,),
            np.median,
            n_resamples=N_RESAMPLES,
            confidence_level=level,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(SEED),
        )
    lo, hi = float(r.confidence_interval.low), float(r.confidence_interval.high)
    return m, (math.inf if math.isnan(lo) else lo), (math.inf if math.isnan(hi) else hi)
