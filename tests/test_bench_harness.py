"""The benchmark's own machinery: the controller's QPs as recorded and condensed, our
solver's C harness reproducing the controller bit for bit, the condensing harness, the M7 driver.
Small and fast; no timing is asserted. Builds are cached under .cache/bench."""

import numpy as np
import pytest

from bench import ours, peers, problems, variants
from bench.qpdata import load_qpset, make_meta, save_qpset
from bench.reference import compute_reference


def test_set_horizon_changes_only_that_horizon():
    text = variants.CONFIG.read_text()
    out = variants.set_horizon(text, "attitude_mpc", 40)
    a = [ln for ln in text.splitlines()]
    b = [ln for ln in out.splitlines()]
    diff = [(x, y) for x, y in zip(a, b, strict=False) if x != y]
    assert len(a) == len(b) and len(diff) == 1
    assert diff[0][1].startswith("horizon = 40")
    import tomllib

    doc = tomllib.loads(out)
    assert doc["attitude_mpc"]["horizon"] == 40
    assert doc["position_mpc"]["horizon"] == tomllib.loads(text)["position_mpc"]["horizon"]


@pytest.fixture(scope="module")
def default():
    return variants.variant("attitude", variants.default_horizons()["attitude"])


@pytest.fixture(scope="module")
def closed_loop(default, tmp_path_factory):
    d = tmp_path_factory.mktemp("cl")
    out = {}
    for prob in ("attitude", "position"):
        qps, extra, infos = problems.record_closed_loop(default, prob, scenarios=(("flip", None),), duration_s=1.3)
        qps.meta = make_meta(prob, default.N(prob), qps.n, "closed_loop", True, name=f"cl_{prob}")
        path = d / f"cl_{prob}.npz"
        import numpy as _np

        _np.savez_compressed(problems.extra_path(path), **extra)
        save_qpset(path, qps)
        out[prob] = path
    return out


@pytest.mark.parametrize("prob", ["attitude", "position"])
def test_recorded_qps_are_the_controllers(closed_loop, prob):
    qps = load_qpset(closed_loop[prob])
    ex = problems.load_extra(closed_loop[prob])
    assert qps.K > 10 and qps.meta["sequence"] is True
    assert np.all(np.linalg.eigvalsh(qps.H)[:, 0] > 0)  # failsafe ticks (no solve) left out
    assert ex["reset"][0] == 1 and np.all(np.diff(qps.seq_id) == ex["reset"][1:])
    if prob == "attitude":  # the commanded flip at 1 s restarts
        assert ex["reset"].sum() == 2
    ref = compute_reference(qps)
    assert ref["ok"].all()
    assert np.max(np.abs(ex["ctl_z"] - ref["z"])) < 1e-8  # the controller's own solutions


@pytest.mark.parametrize("prob", ["attitude", "position"])
def test_our_harness_reproduces_the_controller(default, closed_loop, prob):
    """Warm start along the sequence = bdq_<problem>_mpc_solve's: same solutions, same iterations
    (bit for bit for the attitude QP; the controller starts the position QP from the factor its
    structure gives, bdq_pos_condense_factor, the bench's solver factorises densely: equal to rounding)."""
    path = closed_loop[prob]
    qps = load_qpset(path)
    ex = problems.load_extra(path)
    b = ours.build_bdq(default, prob)
    res = peers.run_peers(["bdq"], path, "warm", rounds=1, qps=qps, extra_builds={"bdq": b})["bdq"]
    if prob == "attitude":
        assert np.array_equal(res["solutions"], ex["ctl_z"])
    else:
        scale = 1.0 + np.max(np.abs(ex["ctl_z"]))
        assert 0 < np.max(np.abs(res["solutions"] - ex["ctl_z"])) <= 1e-9 * scale
    assert np.array_equal(res["iters_per_qp"], ex["ctl_iter"])
    assert res["wrong_solutions"] == 0 and res["failures"] == 0 and res["max_abs_err"] < 1e-8
    cold = peers.run_peers(["bdq"], path, "cold", rounds=1, qps=qps, extra_builds={"bdq": b})["bdq"]
    assert cold["failures"] == 0 and cold["max_abs_err"] < 1e-8


@pytest.mark.parametrize("prob", ["attitude", "position"])
def test_random_sets_and_condensing_harness(default, prob, tmp_path):
    qps, extra, info = problems.random_params_set(default, prob, 12, seed=3)
    assert qps.K == 12 and info["with_active_bounds"] >= 0.5
    assert np.all(qps.lb <= 0) and np.all(qps.ub >= 0)
    assert np.all(np.linalg.eigvalsh(qps.H)[:, 0] > 0)
    qps.meta = make_meta(prob, default.N(prob), qps.n, "random", False, name=f"rnd_{prob}")
    path = tmp_path / f"rnd_{prob}.npz"
    np.savez_compressed(problems.extra_path(path), **extra)
    save_qpset(path, qps)
    c = ours.run_condense(default, prob, path, qps, passes=1)
    assert c["bit_exact_vs_set"] and c["K"] == 12 and c["host_us"]["median"] > 0


@pytest.mark.toolchain
@pytest.mark.network
@pytest.mark.slow
def test_m7_ours_and_daqp_agree_with_reference(default, closed_loop):
    from bench import m7

    why = m7.available()
    if why:
        pytest.skip(why)
    try:
        peers.daqp_sources()
    except peers.PeerUnavailable as e:
        pytest.skip(str(e))
    path = closed_loop["attitude"]
    qps = load_qpset(path)
    ex = problems.load_extra(path)
    idx = np.arange(495, 503)  # around the flip command
    sub = qps.subset(idx)
    ref = compute_reference(sub)
    for solver in ("bdq", "daqp"):
        for prec, tol in (("double", 1e-8), ("float", 1e-3)):
            r = m7.run_m7(
                solver, default, "attitude", sub, ex["reset"][idx] | (np.arange(8) == 0), ex["z_init"][0], prec, "warm"
            )
            assert r["success"].all(), (solver, prec, r["status"])
            assert np.max(np.abs(r["z"] - ref["z"])) < tol, (solver, prec)
            assert np.all(r["counts"] > 1000)


def test_prototype_other_order_same_iterations(default, closed_loop):
    """bench/proto.py: the generated solver without factor updates takes the same iterations."""
    from bench import proto

    name, src = proto.proto_source(default)
    assert name == "bdq_refactor" and src.exists()
    path = closed_loop["attitude"]
    qps = load_qpset(path)
    b = ours.build_bdq(default, "attitude")
    bp = ours.build_bdq(default, "attitude", qp_source=src, tag=name)
    res = peers.run_peers(["bdq", "proto"], path, "warm", rounds=1, qps=qps, extra_builds={"bdq": b, "proto": bp})
    assert np.array_equal(res["bdq"]["iters_per_qp"], res["proto"]["iters_per_qp"])
    assert np.max(np.abs(res["bdq"]["solutions"] - res["proto"]["solutions"])) < 1e-12
    assert res["proto"]["wrong_solutions"] == 0 and res["proto"]["failures"] == 0
