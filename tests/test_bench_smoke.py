"""Smoke test of the peer-solver benchmark: formats, reference, and every peer that
builds here, and our generated solver, solving a few QPs to its tolerance class. No timing is
asserted.

Builds are cached under .cache/bench (first run ~10-20 s for all peers, then ~0)."""

import numpy as np
import pytest

from bench import peers
from bench.qpdata import BIN_MAGIC, QPSet, export_bin, generate_random_set, load_qpset, make_meta, save_qpset
from bench.reference import compute_reference, verify_solution

pytestmark = [pytest.mark.toolchain, pytest.mark.network, pytest.mark.slow]

K = 8


@pytest.fixture(scope="module")
def qpsets(tmp_path_factory):
    d = tmp_path_factory.mktemp("qpsets")
    # moderately conditioned, so that the first-order peers (OSQP) can meet their class
    rnd = generate_random_set(K, N=10, problem="attitude", seed=11, r_rel_range=(0.02, 0.1))
    seq = generate_random_set(
        K, N=10, problem="position", seed=12, sequence=True, episode_len=K, r_rel_range=(0.02, 0.1)
    )
    return {"random": save_qpset(d / "rnd.npz", rnd), "sequence": save_qpset(d / "seq.npz", seq)}


def test_qpset_roundtrip_and_export(qpsets, tmp_path):
    q = load_qpset(qpsets["random"])
    assert q.H.shape == (K, 20, 20) and q.g.shape == (K, 20)
    assert q.meta["kind"] == "random" and q.meta["sequence"] is False and q.meta["N"] == 10
    fr = q.meta["active_fraction"]
    assert fr["min"] >= 0.3 and fr["max"] <= 0.7
    assert np.all(np.linalg.eigvalsh(q.H) > 0)
    s = load_qpset(qpsets["sequence"])
    assert s.meta["sequence"] is True and s.seq_id is not None
    b = export_bin(q, tmp_path / "q.bqp").read_bytes()
    assert b[:8] == BIN_MAGIC
    assert len(b) == 8 + 16 + 8 * K * (20 * 20 + 3 * 20)
    # a user-made closed-loop set in the same format
    H = np.stack([np.eye(3) * 2.0] * 2)
    cl = QPSet(H, np.ones((2, 3)), -np.ones((2, 3)), np.ones((2, 3)), make_meta("attitude", 1, 3, "closed_loop", True))
    back = load_qpset(save_qpset(tmp_path / "cl.npz", cl))
    assert back.meta["kind"] == "closed_loop" and np.array_equal(back.H, H)
    with pytest.raises(ValueError):
        QPSet(H, np.ones((2, 3)), np.ones((2, 3)), -np.ones((2, 3)), make_meta("x", 1, 3, "random", False)).validate()


def test_reference_verifies_and_repairs_active_sets(qpsets):
    q = load_qpset(qpsets["random"])
    ref = compute_reference(q)
    assert ref["ok"].all()
    for k in range(q.K):
        # from a poor start (z = 0: no bound active) the active-set correction reaches the
        # same verified KKT point
        r = verify_solution(q.H[k], q.g[k], q.lb[k], q.ub[k], np.zeros(q.n))
        if r["ok"]:
            assert np.max(np.abs(r["z"] - ref["z"][k])) < 1e-10
        z = ref["z"][k]
        mu = q.H[k] @ z + q.g[k]
        free = (z > q.lb[k] + 1e-9) & (z < q.ub[k] - 1e-9)
        assert np.max(np.abs(mu[free]), initial=0) < 1e-12
        assert np.all(mu[z <= q.lb[k] + 1e-9] >= -1e-12) and np.all(mu[z >= q.ub[k] - 1e-9] <= 1e-12)


def test_peer_versions():
    v = peers.peer_versions()
    assert set(v) == set(peers.SOLVERS)
    assert all(isinstance(s, str) and s for s in v.values())


def _bdq_build(problem, N):
    """Our solver's harness for the generated C of that horizon (bench/ours.py, bench/variants.py)."""
    from bench import ours, variants

    return ours.build_bdq(variants.variant(problem, N), problem)


@pytest.fixture(scope="module")
def results(qpsets):
    out = {}
    for start, key, prob in (("cold", "random", "attitude"), ("warm", "sequence", "position")):
        try:
            extra = {"bdq": _bdq_build(prob, 10)}
        except Exception as e:  # noqa: BLE001 - reported as a skip of "bdq" below
            extra = {}
            out.setdefault("_bdq_skip", {})[start] = f"{type(e).__name__}: {e}"
        solvers = list(extra) + list(peers.SOLVERS)
        out[start] = peers.run_peers(solvers, qpsets[key], start, rounds=1, warmup=1, extra_builds=extra)
    return out


@pytest.mark.parametrize("solver", ("bdq",) + peers.SOLVERS)
@pytest.mark.parametrize("start", ["cold", "warm"])
def test_peer_matches_reference(results, solver, start):
    if solver not in results[start]:
        pytest.fail(f"our solver's harness did not build: {results.get('_bdq_skip', {}).get(start)}")
    r = results[start][solver]
    if "skipped" in r:
        pytest.skip(f"{solver} unavailable here: {r['skipped'][:300]}")
    assert r["K"] == K and r["solutions"].shape == (K, r["n"])
    assert np.all(np.isfinite(r["solutions"]))
    assert {"median", "p99", "max"} <= set(r["host_us"]) and r["host_us"]["median"] > 0
    assert r["ref_loop_ns"]["median"] > 0
    assert r["iterations"]["max"] >= 1
    assert r["version"]
    assert r["failures"] == 0, r["status_counts"]
    assert r["wrong_solutions"] == 0, (r["max_abs_err"], r["tol"])
    assert r["max_abs_err"] <= r["tol_max"]
