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
    return subprocess.run([*BDQ, *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)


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


@pytest.mark.parametrize(
    "item, key",
    [
        ("foo.bar=1", "foo.bar"),  # unknown section
        ("impact.mass=1", "impact.mass"),  # unknown field
        ("impact.mass_kg=abc", "impact.mass_kg"),  # not a number
        ("plant.mass_kg=-1", "plant.mass_kg"),  # out of range
        ("impact.capture=maybe", "impact.capture"),  # not a bool
        ("wind.speed_m_s=-3", "wind.speed_m_s"),
        ("sim.altitude_m=high", "sim.altitude_m"),
        ("sim.altitude_m=0.1", "sim.altitude_m"),
        ("sim.start_landed=maybe", "sim.start_landed"),
        ("impact.friction_coeff=-0.1", "impact.friction_coeff"),
        ("impact.release_tilt_deg=200", "impact.release_tilt_deg"),
        ("plant.ground_friction=nan", "plant.ground_friction"),
        ("impact.offset_m", "impact.offset_m"),  # not KEY=VALUE
    ],
)
def test_bad_set_is_exit_2_naming_the_key(tmp_path, item, key):
    p = bdq("sim", "impact", "--duration", "0.1", "--set", item, "--out", tmp_path / "x")
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert key in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "x" / "metrics.json").exists()


def test_all_documented_set_keys_are_accepted(tmp_path):
    out = tmp_path / "sets"
    sets = [
        "impact.mass_kg=0.5",
        "impact.height_m=1.5",
        "impact.offset_m=0.1",
        "impact.azimuth_deg=45",
        "impact.restitution=0.3",
        "impact.capture=false",
        "plant.esc_zero_hold_s=0.02",
        "plant.thrust_coeff_pos_N_s2=4.5e-6",
        "wind.speed_m_s=2",
        "sim.altitude_m=4",
        "seed=3",
    ]
    p = bdq("sim", "impact", "--duration", "0.1", "--out", out, *[a for s in sets for a in ("--set", s)])
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["impact"]["mass_kg"] == 0.5 and m["impact"]["height_m"] == 1.5 and m["seed"] == 3
    from sim.flightlog import read_csv

    assert read_csv(out / "log.csv")["pz"][0] == pytest.approx(4.0, abs=0.05)  # sim.altitude_m


@pytest.mark.parametrize("args", [("sim", "nowhere"), ("sim", "hover", "--controller", "nobody"), ("nosuchcommand",)])
def test_unknown_scenario_or_controller_fails(tmp_path, args):
    p = bdq(*args, "--out", tmp_path / "x") if len(args) > 1 else bdq(*args)
    assert p.returncode != 0
    assert "invalid choice" in p.stderr


def test_mujoco_plant_from_a_landed_start_and_metrics_say_which_plant_flew(tmp_path):
    pytest.importorskip("mujoco")
    out = tmp_path / "mj"
    p = bdq("sim", "hover", "--plant", "mujoco", "--set", "sim.start_landed=true", "--duration", "3", "--out", out)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["plant"] == "mujoco" and m["crashed"] is False
    from sim.flightlog import read_csv

    pz = read_csv(out / "log.csv")["pz"]
    assert pz[0] < 0.01 and pz[-1] > 3.0  # it took off from the ground towards 5 m
    bad = bdq("sim", "hover", "--plant", "bullet", "--out", tmp_path / "x")
    assert bad.returncode == 2 and "--plant" in bad.stderr and not (tmp_path / "x").exists()


def test_crash_is_a_result_not_an_error(tmp_path):
    # the plant 2.46x heavier than the controller's model (98 % of the rotors' thrust), 1 m above the ground: it falls
    out = tmp_path / "crash"
    p = bdq("sim", "hover", "--set", "plant.mass_kg=5.65", "--set", "sim.altitude_m=1", "--duration", "2", "--out", out)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["crashed"] is True and "touchdown" in m["crash_reason"]
    assert "crashed True" in p.stdout
    assert (out / "log.ulg").exists() and (out / "log.csv").exists()


@pytest.mark.slow
def test_demo_small(tmp_path):
    out = tmp_path / "demo"
    p = bdq(
        "demo",
        "--out",
        out,
        "--jobs",
        "2",
        "--experiments",
        "basketball,flip",
        "--controllers",
        "proposed,one-way",
        "--no-sensitivity",
        "--no-profile",
        timeout=300,
    )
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


# ------------------------------------------------------------------ every failure is exit 2
def _paper_text() -> str:
    return (ROOT / "configs" / "paper.toml").read_text()


# config text edits that codegen must refuse: name -> (old, new, what stderr names)
TEXT_EDIT_CASES = {
    "coincident motors": (
        "[-0.14849242404917498, 0.14849242404917498, 0.0],",
        "[0.14849242404917498, -0.14849242404917498, 0.0],",
        "coincident",
    ),
    "attitude horizon 200": ("horizon = 10", "horizon = 200", "attitude_mpc.horizon"),
    "attitude horizon 1": ("horizon = 10", "horizon = 1", "attitude_mpc.horizon: 1 stages"),
    "ESO bandwidth 600": ("bandwidth_rad_s = 30.0", "bandwidth_rad_s = 600.0", "eso.bandwidth_rad_s"),
    "force ESO bandwidth 50": (
        "force_bandwidth_rad_s = 4.0",
        "force_bandwidth_rad_s = 50.0",
        "eso.force_bandwidth_rad_s",
    ),
    "LKT step 0.5": ("step_s = 0.002", "step_s = 0.5", "lkt.step_s"),
    "gyro range below the flip rate": (
        "thrust_tilt_compensation_max_deg = 60.0",
        "thrust_tilt_compensation_max_deg = 60.0\ngyro_range_rad_s = 5.0",
        "control.gyro_range_rad_s",
    ),
    "one-way rotors with disturbance flips": ("reversible = true", "reversible = false", "switching.enabled"),
    "reverse thrust that cannot lift": (
        "thrust_coeff_neg_N_s2 = 4.6e-6",
        "thrust_coeff_neg_N_s2 = 1.0e-9",
        "rotor.thrust_coeff_neg_N_s2",
    ),
    "lockout shorter than a flip": ("lockout_s = 1.0", "lockout_s = 0.0", "switching.lockout_s"),
}


def _codegen_case(tmp_path, name):
    cfg = tmp_path / "cfg.toml"
    text = _paper_text()
    if name in TEXT_EDIT_CASES:
        old, new, key = TEXT_EDIT_CASES[name]
        assert old in text, name
        cfg.write_text(text.replace(old, new, 1))
        return ["--config", cfg], key
    if name == "non-UTF-8 file":
        cfg.write_bytes(text.encode() + b"\n# \xff\xfe caf\xe9\n")
        return ["--config", cfg], "not UTF-8"
    if name == "directory as config":
        return ["--config", tmp_path], "is a directory"
    if name == "missing config":
        return ["--config", tmp_path / "nope.toml"], "not found"
    if name == "--out is a file":
        f = tmp_path / "file"
        f.write_text("x")
        return ["--out", f], "--out"
    raise KeyError(name)


CODEGEN_CASES = [
    "coincident motors",
    "non-UTF-8 file",
    "directory as config",
    "attitude horizon 200",
    "attitude horizon 1",
    "ESO bandwidth 600",
    "force ESO bandwidth 50",
    "LKT step 0.5",
    "gyro range below the flip rate",
    "one-way rotors with disturbance flips",
    "reverse thrust that cannot lift",
    "lockout shorter than a flip",
    "missing config",
    "--out is a file",
]


@pytest.mark.parametrize("case", CODEGEN_CASES)
def test_codegen_failure_is_exit_2_naming_the_field_writing_nothing(tmp_path, case):
    args, key = _codegen_case(tmp_path, case)
    if "--out" not in args:
        args = [*args, "--out", tmp_path / "gen"]
    p = bdq("codegen", *args)
    assert p.returncode == 2, (case, p.returncode, p.stderr)
    assert key in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "gen").exists()


@pytest.mark.parametrize(
    "args, key",
    [
        (["--duration", "1e9"], "--duration"),
        (["--duration", "nan"], "--duration"),
        (["--duration", "-1"], "--duration"),
        (["--duration", "0.001"], "--duration"),  # shorter than two 2 ms ticks
        (["--set", "plant.esc_deadband_rad_s=1200"], "plant.esc_deadband_rad_s"),  # above the 1107 rad/s hover
        (["--mavlink", "garbage"], "--mavlink"),
        (["--mavlink", "udp:127.0.0.1:99999"], "--mavlink"),
        (["--mavlink", "udp::14550"], "--mavlink"),
        (["--mavlink", "/dev/no-such-serial"], "--mavlink"),
        (["--out", "FILE"], "--out"),
        (["--out", "FILE/sub"], "--out"),
    ],
)
def test_sim_bad_argument_is_exit_2_before_flying(tmp_path, args, key):
    f = tmp_path / "afile"
    f.write_text("x")
    args = [str(f) if a == "FILE" else str(f) + "/sub" if a == "FILE/sub" else a for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "o")]
    p = bdq("sim", "hover", *args, timeout=60)
    assert p.returncode == 2, (args, p.returncode, p.stderr)
    assert key in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()
    assert "hover / proposed" not in p.stdout  # it did not fly


def test_sim_start_outside_the_flight_box_is_exit_2(tmp_path):
    """The controller rejects every setpoint outside control.flight_box_m: a scenario held there
    would sink on the hover force and look like a calm hover."""
    cfg = tmp_path / "box.toml"
    cfg.write_text(_paper_text().replace("# flight_box_m = [1000.0, 1000.0, 1000.0]", "flight_box_m = [1, 1, 1]", 1))
    p = bdq("sim", "hover", "--config", cfg, "--out", tmp_path / "o", timeout=60)
    assert p.returncode == 2 and "sim.altitude_m" in p.stderr and "control.flight_box_m" in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()


def test_sim_impact_that_misses_the_frame_is_exit_2(tmp_path):
    """0.25 m out on the paper vehicle's 0.21 m arms (+ the 0.05 m sphere: it grazes, accepted),
    0.3 m: no contact at all, which used to fly a hover and call it an impact."""
    ok = bdq("sim", "impact", "--set", "impact.offset_m=0.25", "--duration", "1.2", "--out", tmp_path / "a")
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["impact"]["contacts"] >= 1
    p = bdq("sim", "impact", "--set", "impact.offset_m=0.3", "--out", tmp_path / "o", timeout=60)
    assert p.returncode == 2 and "impact.offset_m" in p.stderr and "miss" in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()


def test_sim_seed_beyond_int32_is_logged(tmp_path):
    import pyulog

    p = bdq("sim", "hover", "--seed", str(2**40 + 3), "--duration", "0.05", "--out", tmp_path / "o", timeout=120)
    assert p.returncode == 0, p.stderr
    assert pyulog.ULog(str(tmp_path / "o" / "log.ulg")).msg_info_dict["bdq_seed"] == 2**40 + 3


def test_summary_of_a_flip_that_never_rose():
    from sim.run import summary

    m = dict(scenario="flip", controller="proposed", seed=1, crashed=False, flips=[], flip_rise_90_s=[None, 0.48])
    m.update(flip_overshoot_pct=[None, 0.2], altitude_drop_per_flip_m=[0.01, 0.27])
    assert "flip rise 90 % ['-', '0.480'] s   overshoot ['-', '0.20'] %" in summary(m)


def test_mavlink_and_out_checks_accept_the_documented_forms(tmp_path):
    from sim.cli import check_mavlink, check_out_dir

    for url in ("udp:127.0.0.1:14550", "udpout:localhost:14550", "tcp:10.0.0.2:5760", "tcpin:0.0.0.0:5760"):
        assert check_mavlink(url) == url
    assert check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()  # checked, not created


def test_demo_bad_out_is_exit_2(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    p = bdq("demo", "--out", f, "--experiments", "flip", "--controllers", "proposed")
    assert p.returncode == 2 and "--out" in p.stderr and "Traceback" not in p.stderr
