"""fhan, Algorithm 2 and the LKT: C vs the Python codegen implementation, and the paper's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import lkt


def test_fhan_matches_python(C):
    rng = np.random.default_rng(0)
    for _ in range(2000):
        x1, x2 = rng.normal(0, 3), rng.normal(0, 10)
        r, h0 = rng.uniform(1, 100), rng.uniform(0.001, 0.05)
        assert C.fhan(x1, x2, r, h0) == pytest.approx(lkt.fhan(x1, x2, r, h0), rel=1e-12, abs=1e-12)


def test_fhan_is_bounded_by_r(C):
    for x1 in np.linspace(-4, 4, 41):
        for x2 in np.linspace(-20, 20, 41):
            assert abs(C.fhan(x1, x2, 30.0, 0.002)) <= 30.0 + 1e-9


def test_td_pi_step_paper_numbers(C):
    """h = h0 = 2 ms, r = 30 rad/s^2: 90 % of a pi step in 0.50 +- 0.02 s, no overshoot (paper: 510 ms)."""
    r = 30.0
    _, t, _ = C.lkt_generate(r, 0.002, 0.002)
    theta = math.pi - t["tilt"]
    k90 = int(np.argmax(theta >= 0.9 * math.pi))
    assert 0.48 <= k90 * t["step_s"] <= 0.52
    assert theta.max() <= math.pi + 1e-12
    # time-optimal with |accel| <= r: a rest-to-rest pi move takes 2 sqrt(pi / r) (bang-bang)
    settle = (t["n"] - 1) * t["step_s"]
    assert settle == pytest.approx(2 * math.sqrt(math.pi / r), abs=0.01)
    # acceleration never exceeds r (finite differences of the stored rate)
    acc = np.diff(t["rate"]) / t["step_s"]
    assert np.max(np.abs(acc)) <= r * (1 + 1e-9)


def test_default_table_matches_runtime_generation(C, cfg):
    st, gen, _ = C.lkt_generate(cfg.lkt.r_rad_s2, cfg.lkt.h0_s, cfg.lkt.step_s)
    assert st == 0
    d = C.lkt_default()
    assert gen["n"] == d["n"]
    for k in ("tilt", "rate", "sin", "cos"):
        assert np.max(np.abs(gen[k] - d[k])) < 1e-12
    assert np.all(np.diff(d["tilt"]) <= 0)  # monotone: the nearest-tilt search relies on it
    assert np.allclose(d["sin"] ** 2 + d["cos"] ** 2, 1.0, atol=1e-14)


def test_runtime_generation_new_parameters(C):
    """A faster r gives a shorter table and the bang-bang time 2 sqrt(pi/r)."""
    st, gen, _ = C.lkt_generate(60.0, 0.002, 0.002)
    assert st == 0
    assert (gen["n"] - 1) * 0.002 == pytest.approx(2 * math.sqrt(math.pi / 60.0), abs=0.02)
    ref = lkt.generate(60.0, 0.002, 0.002, 1024)
    assert ref.n == gen["n"] and np.max(np.abs(ref.tilt_rad - gen["tilt"])) < 1e-12


def test_runtime_generation_rejects_bad_input_and_keeps_table(C, cfg):
    _, before, t = C.lkt_generate(cfg.lkt.r_rad_s2, cfg.lkt.h0_s, cfg.lkt.step_s)
    for r, h0, step in ((0.01, 0.002, 0.002), (float("nan"), 0.002, 0.002), (30.0, 0.001, 0.002), (-1.0, 0.002, 0.002)):
        assert C.lib.bdq_lkt_generate(t, r, h0, step) != 0
        assert t.n == before["n"] and t.tilt_rad[5] == before["tilt"][5]


def test_nearest(C):
    d = C.lkt_default()
    tab = C.ffi.addressof(C.lib.bdq_lkt_default)
    rng = np.random.default_rng(3)
    for phi in np.concatenate([rng.uniform(0, math.pi, 500), [0.0, math.pi, -0.1, 4.0]]):
        i = C.lib.bdq_lkt_nearest(tab, phi)
        assert abs(d["tilt"][i] - phi) == pytest.approx(np.min(np.abs(d["tilt"] - phi)), abs=1e-15)


def test_larger_h0_smooths_and_slows(C):
    """h0 > h is Han's filter factor: a softer end, hence a longer settle than bang-bang."""
    _, fast, _ = C.lkt_generate(30.0, 0.002, 0.002)
    _, soft, _ = C.lkt_generate(30.0, 0.01, 0.002)
    assert soft["n"] > fast["n"]
    assert np.max(np.abs(np.diff(soft["rate"]))) <= np.max(np.abs(np.diff(fast["rate"]))) + 1e-12
