"""`bdq sweep`: spec validation (exit 2 naming the key, nothing written), a tiny real sweep on a
2-worker LocalCluster (parquet + sweep.json + report, rows equal to the same runs flown directly),
resume, an injected failing run, and the outcome classification against hand-built metrics."""

from __future__ import annotations

import json
import math
import sys
import textwrap

import numpy as np
import pytest

from sim.cli import main as bdq_main
from sim.flightlog import FlightLogRecorder
from sim.sweep import engine, outcome
from sim.sweep import spec as spec_mod

BASE = """
scenario = "impact"
controllers = ["proposed", "px4"]
seeds = [1, 2]
"""


def _write(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(text))
    return p


# ----------------------------------------------------------------------------- validation
BAD_SPECS = [
    ("controler = ['lee']\n", "controler"),  # misspelt top-level key
    ('[grid]\n"impact.hieght_m" = [1.0]\n', "impact.hieght_m"),  # misspelt --set field
    ('[grid]\n"impakt.height_m" = [1.0]\n', "impakt.height_m"),  # unknown section
    ('[grid]\n"impact.height_m" = [1.0, -2.0]\n', "impact.height_m"),  # out of range
    ('[grid]\n"impact.capture" = ["maybe"]\n', "impact.capture"),  # wrong type
    ('[grid]\n"impact.height_m" = []\n', "impact.height_m"),  # empty list
    ('[grid]\n"impact.restitution" = [0.5]\n', "impact.restitution"),  # bad combination (capture)
    ('[random]\nn = 3\n"plant.mass_kg" = { uniform = [2.6, 2.0] }\n', "plant.mass_kg"),
    ('[random]\nn = 3\n"plant.mass_kg" = { normal = [2.3, 0.1], mean = 1 }\n', "mean"),
    ('[random]\nn = 0\n"plant.mass_kg" = { uniform = [2.0, 2.6] }\n', "n"),
    ('[random]\nn = 50\n"plant.mass_kg" = { normal = [0.1, 1.0] }\n', "plant.mass_kg"),  # draws <= 0 kg
    ("duration_s = -1\n", "duration_s"),
    ('plant = "bogus"\n', "plant"),
    ('config = "no/such/config.toml"\n', "config"),
]


@pytest.mark.parametrize("extra,key", BAD_SPECS)
def test_bad_spec_exits_2_naming_the_key_and_writes_nothing(tmp_path, capsys, extra, key):
    p = _write(tmp_path, BASE + extra)
    out = tmp_path / "out"
    assert bdq_main(["sweep", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert key in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "text,key",
    [
        ('scenario = "impakt"\ncontrollers = ["lee"]\nseeds = [1]\n', "scenario"),
        ('scenario = "impact"\ncontrollers = ["lee", "pid"]\nseeds = [1]\n', "controllers[1]"),
        ('scenario = "impact"\ncontrollers = ["lee"]\nseeds = [1, -3]\n', "seeds[1]"),
        ('scenario = "impact"\nseeds = [1]\n', "controllers"),
        ('scenario = "impact"\ncontrollers = ["lee"]\nseeds = [1]\n[grid]\nseed = [1, 2]\n', "seed"),
    ],
)
def test_bad_top_level_values(tmp_path, capsys, text, key):
    p = _write(tmp_path, text)
    out = tmp_path / "out"
    assert bdq_main(["sweep", str(p), "--out", str(out)]) == 2
    assert key in capsys.readouterr().err
    assert not out.exists()


def test_bad_cli_arguments(tmp_path, capsys):
    p = _write(tmp_path, BASE)
    out = tmp_path / "out"
    assert bdq_main(["sweep", str(p), "--out", str(out), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert bdq_main(["sweep", str(p), "--out", str(out), "--scheduler", "localhost"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert not out.exists()


def test_plant_key_selects_the_engine_and_an_unknown_plant_is_refused(tmp_path, capsys):
    spec = spec_mod.load(_write(tmp_path, BASE + 'plant = "mujoco"\n'))
    assert spec.plant == "mujoco"
    assert {r.plant for r in spec_mod.plan(spec)} == {"mujoco"}
    p = _write(tmp_path, BASE + 'plant = "bullet"\n')
    assert bdq_main(["sweep", str(p), "--out", str(tmp_path / "out")]) == 2
    assert "plant" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_parameter_sets_grid_times_draws(tmp_path):
    p = _write(
        tmp_path,
        BASE
        + """
        [grid]
        "impact.height_m" = [0.5, 1.0, 2.0]
        "plant.inertia_kg_m2" = [[[0.083, 0.0, 0.0], [0.0, 0.083, 0.0], [0.0, 0.0, 0.1]]]
        [random]
        n = 400
        seed = 3
        "plant.mass_kg" = { uniform = [2.0, 2.6] }
        "plant.time_constant_s" = { normal = [0.03, 0.01], min = 0.025 }
        """,
    )
    sp = spec_mod.load(p)
    sets = sp.parameter_sets()
    assert len(sets) == 3 * 400
    # the same draws at every grid point (paired), reproducible, within the declared support
    by_h = {h: [s.values["plant.mass_kg"] for s in sets if s.values["impact.height_m"] == h] for h in (0.5, 2.0)}
    assert by_h[0.5] == by_h[2.0]
    assert [s.values for s in spec_mod.load(p).parameter_sets()] == [s.values for s in sets]
    mass = np.array(by_h[0.5])
    tau = np.array([s.values["plant.time_constant_s"] for s in sets[:400]])
    assert mass.min() >= 2.0 and mass.max() <= 2.6 and abs(mass.mean() - 2.3) < 0.03
    assert tau.min() >= 0.025  # truncated, not clipped: no pile-up at the bound
    assert np.mean(tau < 0.0255) < 0.05
    # the --set text of a matrix is parsed back by the simulation's own override parser
    from sim import sim_config

    text = sets[0].overrides()["plant.inertia_kg_m2"]
    assert sim_config.parse_override("plant.inertia_kg_m2", text) == (
        (0.083, 0.0, 0.0),
        (0.0, 0.083, 0.0),
        (0.0, 0.0, 0.1),
    )


def test_shipped_specs_are_valid():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    shipped = sorted(p.name for p in (root / "sweeps").glob("*.toml"))
    assert {"envelope.toml", "mismatch.toml", "hit-1m.toml", "hit-1m-friction.toml"} <= set(shipped)
    for name in shipped:
        sp = spec_mod.load(root / "sweeps" / name)
        assert set(sp.controllers) >= {"proposed", "lee", "px4"}
        sets = sp.parameter_sets()
        spec_mod._dry_run(sp, sp.controllers[0], sets[0])
        spec_mod._dry_run(sp, sp.controllers[0], sets[-1])


# ----------------------------------------------------------------------------- outcomes
def _hand_log(n=1000, dt=0.004, onset=1.0, tilt_until=2.0, drift_after=None, floor=None):
    """Hover at (0, 0, 5); tilted 20 deg about x with a 1 rad/s rate from onset to tilt_until."""
    rec = FlightLogRecorder(capacity=n + 1)
    s = math.sin(math.radians(10.0))
    c = math.cos(math.radians(10.0))
    for k in range(n):
        t = (k + 1) * dt
        tilted = onset <= t < tilt_until
        q = (c, s, 0.0, 0.0) if tilted else (1.0, 0.0, 0.0, 0.0)
        w = (1.0, 0.0, 0.0) if tilted else (0.0, 0.0, 0.0)
        p = [0.0, 0.0, 5.0]
        v = [0.0, 0.0, 0.0]
        if drift_after is not None and t > drift_after:
            p[0] = 0.5
        if floor is not None and t > floor:
            p[2], v[2] = 0.0, -2.5
        rec.append(t, p, v, q, w, (0, 0, 0, 0), (0, 0, 0, 0), 0, (0, 0, 0))
    rec.set_disturbance_onset(onset)
    return rec.finish()


def test_settle_metrics_on_a_hand_built_log():
    m = outcome.settle_metrics(_hand_log(), (0.0, 0.0, 5.0), 0.0)
    assert m["settled_time_s"] == pytest.approx(1.0, abs=0.005)  # calm from t = 2.0, onset 1.0
    assert m["touchdown_speed_m_s"] is None
    # a relapse into a position error at the end: never settled
    m = outcome.settle_metrics(_hand_log(drift_after=3.8), (0.0, 0.0, 5.0), 0.0)
    assert m["settled_time_s"] is None and m["final_position_error_m"] == pytest.approx(0.5)
    # calm, but for less than HOLD_S before the end
    m = outcome.settle_metrics(_hand_log(tilt_until=3.8), (0.0, 0.0, 5.0), 0.0)
    assert m["settled_time_s"] is None
    m = outcome.settle_metrics(_hand_log(floor=3.0), (0.0, 0.0, 5.0), 0.0)
    assert m["touchdown_speed_m_s"] == pytest.approx(2.5)


@pytest.mark.parametrize(
    "m,expected",
    [
        ({"error": True}, "error"),
        ({"crashed": True, "settled_time_s": 1.0}, "crashed"),
        ({"crashed": False, "settled_time_s": None}, "survived"),
        ({"crashed": False, "settled_time_s": 0.8, "final_mode": "normal", "flips": []}, "recovered"),
        (
            {
                "crashed": False,
                "settled_time_s": 0.8,
                "final_mode": "reversed",
                "flips": [{"t_s": 1.1, "cause": "disturbance"}],
            },
            "recovered_reversed",
        ),
        (
            {
                "crashed": False,
                "settled_time_s": 0.8,
                "final_mode": "reversed",  # commanded: plain
                "flips": [{"t_s": 1.1, "cause": "command"}],
            },
            "recovered",
        ),
        (
            {
                "crashed": False,
                "settled_time_s": 0.8,
                "final_mode": "normal",  # flipped back
                "flips": [{"t_s": 1.1, "cause": "disturbance"}, {"t_s": 2.1, "cause": "command"}],
            },
            "recovered",
        ),
    ],
)
def test_classify(m, expected):
    assert outcome.classify(m) == expected
    r = outcome.row(m)
    assert r["outcome"] == expected
    assert (r["recovery_time_s"] is not None) == (expected in outcome.RECOVERING)


# ----------------------------------------------------------------------------- a real sweep
TINY = """
scenario = "impact"
controllers = ["proposed", "px4"]
seeds = [1, 2]
duration_s = 2.0
[grid]
"impact.height_m" = [0.3, 1.0]
"impact.t_s" = [0.5]
"""


def _failing(run):
    """The engine's task, except that one run raises (as a bug in the simulation would)."""
    if run.controller == "proposed" and run.seed == 2 and run.values["impact.height_m"] == 1.0:
        raise RuntimeError("injected failure")
    return engine.fly(run)


def test_tiny_sweep_resume_and_error(tmp_path, capsys):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import tests/
    p = _write(tmp_path, TINY)
    out = tmp_path / "out"
    sp = spec_mod.load(p)
    runs = spec_mod.plan(sp)
    assert len(runs) == 8 and len({r.run_id for r in runs}) == 8

    s1 = engine.run_sweep(sp, runs, out, workers=2, progress=False, task=_failing)
    assert s1["engine"] == "dask" and s1["workers"] == 2 and s1["scheduler"].startswith("tcp://")
    assert (s1["runs_total"], s1["runs_new"], s1["runs_failed"]) == (8, 8, 1)
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 8 and not (out / "parts").exists()
    bad = [r for r in rows if r["outcome"] == "error"]
    assert len(bad) == 1 and "injected failure" in bad[0]["error"]
    tb = (out / "errors" / f"{bad[0]['run_id']}.txt").read_text()
    assert "RuntimeError: injected failure" in tb and "Traceback" in tb
    for r in rows:
        assert r["outcome"] in outcome.OUTCOMES
        assert r["outcome"] == "error" or r["cpu_time_s"] > 0
        assert r["impact.height_m"] in (0.3, 1.0) and r["impact.t_s"] == 0.5

    # an independent reference: the same run flown directly gives the same row
    from sim import run as run_mod

    ref = next(r for r in rows if r["controller"] == "px4" and r["seed"] == 1 and r["impact.height_m"] == 1.0)
    direct = run_mod.run(
        "impact", "px4", overrides={"impact.height_m": "1.0", "impact.t_s": "0.5"}, seed=1, duration_s=2.0
    )
    assert ref["altitude_loss_m"] == pytest.approx(direct.metrics["altitude_loss_m"], rel=1e-12)
    assert ref["eso_peak_rad_s2"] == pytest.approx(direct.metrics["eso_peak_rad_s2"], rel=1e-12)
    low = next(r for r in rows if r["controller"] == "px4" and r["seed"] == 1 and r["impact.height_m"] == 0.3)
    assert low["max_tilt_deg"] < ref["max_tilt_deg"]  # the height reached the run
    assert ref["max_tilt_deg"] == pytest.approx(direct.metrics["max_tilt_error_deg"], rel=1e-12)

    # a rerun flies nothing and writes the report
    assert bdq_main(["sweep", str(p), "--out", str(out), "--no-progress"]) == 0
    s2 = json.loads((out / "sweep.json").read_text())
    assert s2["runs_new"] == 0 and s2["runs_total"] == 8
    assert [h["runs_new"] for h in s2["history"]] == [8, 0]
    report = (out / "report.md").read_text()
    assert "| proposed | 4 |" in report and "| px4 | 4 |" in report
    for png in ("fig_outcomes.png", "fig_distributions.png", "fig_by_key.png"):
        assert (out / png).stat().st_size > 5000
    assert "controller | runs | recovered" in capsys.readouterr().out

    # --retry-errors flies the failed run again (now with the real task), this time submitted to
    # a running cluster by its address (--scheduler: the same path as a remote one)
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        s3 = engine.run_sweep(sp, runs, out, scheduler=cluster.scheduler_address, progress=False, retry_errors=True)
    assert s3["scheduler"] == cluster.scheduler_address and s3["workers"] == 1
    assert (s3["runs_new"], s3["runs_failed"]) == (1, 0)
    assert not (out / "errors" / f"{bad[0]['run_id']}.txt").exists()
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 8 and not any(r["outcome"] == "error" for r in rows)


def test_worker_with_other_code_refuses_the_run(tmp_path):
    from dataclasses import replace

    p = _write(tmp_path, 'scenario = "hover"\ncontrollers = ["lee"]\nseeds = [1]\nduration_s = 0.1\n')
    run = spec_mod.plan(spec_mod.load(p))[0]
    r = engine.fly(replace(run, code_version="0" * 16))
    assert r["outcome"] == "error" and "code version" in r["error"] and "0" * 16 in r["traceback"]


def test_undisturbed_hover_counts_as_recovered_for_every_controller(tmp_path):
    """The 'recovered' tolerances must be met by each controller's own undisturbed hover (else a
    controller could never recover by construction), and a run's row comes from sim.run.run."""
    p = _write(
        tmp_path, 'scenario = "hover"\ncontrollers = ["proposed", "lee", "px4"]\nseeds = [2]\nduration_s = 2.5\n'
    )
    for run in spec_mod.plan(spec_mod.load(p)):
        r = engine.fly(run)
        assert r["outcome"] == "recovered", (run.controller, r)
        assert r["recovery_time_s"] == pytest.approx(0.0, abs=0.01)
        assert r["final_position_error_m"] < outcome.POSITION_TOL_M / 3
