"""The `bdq` command as a user runs it (subprocesses): outputs, exit codes, error messages."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_BDQ = Path(sys.executable).with_name("bdq")
BDQ = [str(_BDQ)] if _BDQ.exists() else [sys.executable, "-m", "sim.cli"]


def bdq(*args, timeout=120):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([*BDQ, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_sim_hover_writes_all_outputs(tmp_path):
    out = tmp_path / "hover"
    p = bdq("sim", "hover", "--duration", "1", "--out", out)
    assert p.returncode == 0, p.stderr
    for name in ("metrics.json", "log.csv", "log.ulg", "log.tlog"):
        assert (out / name).stat().st_size > 0, name
    pngs = sorted(x.name for x in out.glob("*.png"))
    assert "hover_timeseries.png" in pngs and len(pngs) >= 2, pngs
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "hover" and m["controller"] == "proposed" and m["crashed"] is False
    assert m["duration_s"] == pytest.approx(1.0, abs=0.01)
    # the one-screen summary
    assert "hover / proposed" in p.stdout and "realtime" in p.stdout and str(out) in p.stdout
    assert len(p.stdout.splitlines()) <= 12


@pytest.mark.parametrize("item, key", [
    ("foo.bar=1", "foo.bar"),                      # unknown section
    ("impact.mass=1", "impact.mass"),              # unknown field
    ("impact.mass_kg=abc", "impact.mass_kg"),      # not a number
    ("plant.mass_kg=-1", "plant.mass_kg"),         # out of range
    ("impact.capture=maybe", "impact.capture"),    # not a bool
    ("wind.speed_m_s=-3", "wind.speed_m_s"),
    ("sim.altitude_m=high", "sim.altitude_m"),
    ("sim.altitude_m=0.1", "sim.altitude_m"),
    ("impact.offset_m", "impact.offset_m"),        # not KEY=VALUE
])
def test_bad_set_is_exit_2_naming_the_key(tmp_path, item, key):
    p = bdq("sim", "impact", "--duration", "0.1", "--set", item, "--out", tmp_path / "x")
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert key in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "x" / "metrics.json").exists()


def test_all_documented_set_keys_are_accepted(tmp_path):
    out = tmp_path / "sets"
    sets = ["impact.mass_kg=0.5", "impact.height_m=1.5", "impact.offset_m=0.1", "impact.azimuth_deg=45",
            "impact.restitution=0.3", "impact.capture=false", "plant.esc_zero_hold_s=0.02",
            "plant.thrust_coeff_pos_N_s2=4.5e-6", "wind.speed_m_s=2", "sim.altitude_m=4", "seed=3"]
    p = bdq("sim", "impact", "--duration", "0.1", "--out", out, *[a for s in sets for a in ("--set", s)])
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["impact"]["mass_kg"] == 0.5 and m["impact"]["height_m"] == 1.5 and m["seed"] == 3
    from sim.flightlog import read_csv
    assert read_csv(out / "log.csv")["pz"][0] == pytest.approx(4.0, abs=0.05)   # sim.altitude_m


@pytest.mark.parametrize("args", [("sim", "nowhere"), ("sim", "hover", "--controller", "nobody"),
                                  ("nosuchcommand",)])
def test_unknown_scenario_or_controller_fails(tmp_path, args):
    p = bdq(*args, "--out", tmp_path / "x") if len(args) > 1 else bdq(*args)
    assert p.returncode != 0
    assert "invalid choice" in p.stderr


def test_crash_is_a_result_not_an_error(tmp_path):
    # the plant 2.46x heavier than the controller's model (98 % of the rotors' thrust), 1 m above the ground: it falls
    out = tmp_path / "crash"
    p = bdq("sim", "hover", "--set", "plant.mass_kg=5.65", "--set", "sim.altitude_m=1", "--duration", "2",
            "--out", out)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["crashed"] is True and "touchdown" in m["crash_reason"]
    assert "crashed True" in p.stdout
    assert (out / "log.ulg").exists() and (out / "log.csv").exists()


def test_demo_small(tmp_path):
    out = tmp_path / "demo"
    p = bdq("demo", "--out", out, "--jobs", "2", "--experiments", "basketball,flip", "--controllers",
            "proposed,one-way", "--no-sensitivity", "--no-profile", timeout=300)
    assert p.returncode == 0, p.stderr
    rep = (out / "report.md").read_text()
    assert "| **600 g basketball (Fig. 6)** |" in rep and "| **Flip step (Fig. 4a)** |" in rep
    assert "Realtime factor ≥ 20×" in rep
    assert "](basketball-proposed/basketball_timeseries.png)" in rep
    for d in ("basketball-proposed", "basketball-one-way", "flip-proposed", "flip-one-way"):
        for name in ("metrics.json", "log.csv", "log.ulg", "log.tlog"):
            assert (out / d / name).exists(), (d, name)
    res = json.loads((out / "results.json").read_text())
    assert len(res["runs"]) == 4 and not any("error" in r for r in res["runs"])
    # the proposed controller meets the flip and basketball criteria
    row = next(line for line in rep.splitlines() if line.startswith("| **Flip step"))
    assert row.split(" | ")[3].startswith("✅"), row


def test_demo_bad_option_is_exit_2(tmp_path):
    p = bdq("demo", "--out", tmp_path / "d", "--controllers", "proposed,nobody")
    assert p.returncode == 2 and "nobody" in p.stderr
