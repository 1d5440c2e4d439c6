"""A bad config fails codegen with a message naming the field and the allowed range."""

from __future__ import annotations

import copy
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from codegen import config

ROOT = Path(__file__).resolve().parent.parent
DOC = tomllib.loads((ROOT / "configs" / "paper.toml").read_text())


def _with(section, key, value):
    d = copy.deepcopy(DOC)
    if value is None:
        del d[section][key]
    else:
        d[section][key] = value
    return d


@pytest.mark.parametrize(
    "section,key,value,expect",
    [
        ("vehicle", "mass_kg", -1.0, "vehicle.mass_kg: -1.0 outside allowed range (0.0, 1000.0]"),
        ("vehicle", "mass_kg", None, "vehicle.mass_kg: missing"),
        ("vehicle", "mass_kg", "heavy", "vehicle.mass_kg: expected a number"),
        ("rotor", "max_speed_rad_s", 0.5, "rotor.max_speed_rad_s"),
        ("eso", "bandwidth_rad_s", 0.0, "eso.bandwidth_rad_s"),
        ("attitude_mpc", "horizon", 0, "attitude_mpc.horizon: 0 outside allowed range [1, 50]"),
        ("attitude_mpc", "horizon", 2.5, "attitude_mpc.horizon: expected an integer"),
        ("attitude_mpc", "q_b3", [1.0, 2.0], "attitude_mpc.q_b3: expected a list of 3 numbers"),
        ("attitude_mpc", "r_accel", [0.0, 1.0], "attitude_mpc.r_accel[0]"),
        ("attitude_mpc", "torque_max_fraction", 1.5, "attitude_mpc.torque_max_fraction"),
        ("switching", "rule", "sometimes", "switching.rule: 'sometimes' is not one of paper, authority"),
        ("lkt", "r_rad_s2", 200.0, "lkt.r_rad_s2: 200.0 rad/s^2 is beyond the vehicle's tilt authority"),
        ("position_mpc", "collective_fraction", 0.3, "position_mpc.collective_fraction: the collective it allows"),
        ("attitude_mpc", "dt_s", 0.003, "attitude_mpc.dt_s: 0.003 must be a whole multiple"),
        ("position_mpc", "dt_s", 0.01, "position_mpc.dt_s: 0.01 must equal"),
        ("position_mpc", "accel_max_body_xy_m_s2", [-6.0, 6.0], "position_mpc.accel_max_body_xy_m_s2[0]"),
        ("vehicle", "motor_spin", ["ccw", "ccw", "cw", "up"], "vehicle.motor_spin"),
        (
            "vehicle",
            "inertia_kg_m2",
            [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            "vehicle.inertia_kg_m2: must be symmetric",
        ),
        ("lkt", "capacity", 100, "lkt.capacity: 100 entries do not reach the end"),
        ("switching", "motor_speed_fraction", 1.5, "switching.motor_speed_fraction"),
        ("rotor", "reversible", "yes", "rotor.reversible: expected true or false"),
        ("control", "colour", "red", "control.colour: unknown field"),
    ],
)
def test_bad_field_is_named(section, key, value, expect):
    with pytest.raises(config.ConfigError) as e:
        config.from_dict(_with(section, key, value))
    assert expect in str(e.value)


def test_one_way_rotors_have_no_negative_body_z_bound():
    c = config.from_dict(_with("rotor", "reversible", False))
    lo, hi = c.position_force_bounds_N()
    assert lo[2] == 0.0 and hi[2] == pytest.approx(4 * c.max_thrust_pos_N())


def test_paper_config_values(cfg):
    # docs/design.md §5: 2.3 kg, diag(0.083, 0.083, 0.1), 0.42 m diagonal, 1750 rad/s
    assert cfg.vehicle.mass_kg == 2.3
    d = [((x**2 + y**2) ** 0.5) for x, y, _ in cfg.vehicle.motor_positions_m]
    assert all(abs(2 * v - 0.42) < 1e-12 for v in d)
    # thrust-to-weight 2.5 (assumed, README "Vehicle assumptions"): hover at ~63 % of w_max
    hover = (cfg.vehicle.mass_kg * 9.81 / 4 / cfg.rotor.thrust_coeff_pos_N_s2) ** 0.5
    assert 0.62 < hover / cfg.rotor.max_speed_rad_s < 0.64
    assert 4 * cfg.max_thrust_pos_N() / (cfg.vehicle.mass_kg * 9.81) == pytest.approx(2.5, rel=0.01)


def test_cli_bad_config_exit_code(tmp_path):
    text = (ROOT / "configs" / "paper.toml").read_text()
    assert "\nbandwidth_rad_s = " in text
    bad = re.sub(r"(?m)^bandwidth_rad_s = \S+", "bandwidth_rad_s = -3", text)
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    out = tmp_path / "gen"
    r = subprocess.run(
        [sys.executable, "-m", "sim.cli", "codegen", "--config", str(p), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 2
    assert "eso.bandwidth_rad_s" in r.stderr
    assert not out.exists()  # nothing written, nothing lost


def _readme_config_table() -> dict[str, set[str]]:
    """{section: field names} of the README's "Config fields" table (`a_min/max_b` = two fields)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    table = text[text.index("## Config fields") :]
    table = table[: table.index("\n## ")]
    out = {}
    for m in re.finditer(r"^\| `([\w.*]+)` \| (.*) \|$", table, re.M):
        names = set()
        for f in re.findall(r"(?:^|, |: )`([\w/]+)`", m.group(2)):
            if "min/max" in f:
                names |= {f.replace("min/max", "min"), f.replace("min/max", "max")}
            else:
                names.add(f)
        out[m.group(1)] = names
    return out


def test_readme_config_table_lists_exactly_the_config_fields():
    """Every field of every codegen section is in the README's table, and nothing else; the
    [sim] row names SimParams' sections and fields."""
    import dataclasses

    from sim.sim_config import SimParams

    table = _readme_config_table()
    cfg_sections = {f.name: f.type for f in dataclasses.fields(config.ControllerConfig) if f.name != "source"}
    spec = {
        name: {f.name for f in dataclasses.fields(getattr(config, t) if isinstance(t, str) else t)}
        for name, t in cfg_sections.items()
    }
    assert set(table) - {"sim.*"} == set(spec)
    for section, fields in spec.items():
        assert table[section] == fields, section
    assert table["sim.*"] == {f.name for f in dataclasses.fields(SimParams)}
