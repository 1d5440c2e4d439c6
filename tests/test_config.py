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
    doc = _with("rotor", "reversible", False)
    doc["switching"]["enabled"] = False  # a one-way vehicle cannot fly a disturbance flip
    c = config.from_dict(doc)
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


# ----------------------------------------------------------------------------- the one schema
def test_readme_field_table_is_the_schema():
    """README.md's field table is the schema's (every field of the controller's sections and of
    [sim], with unit, range and default), row for row."""
    from sim import sim_config

    readme = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- field table: python -m sim.sim_config -->\n(.*?)<!-- end of field table -->", readme, re.S)
    assert m, "README.md has no field table markers"
    assert m.group(1) == sim_config.field_table(), "README's field table differs: paste `python -m sim.sim_config`"


def test_every_field_is_declared_once_with_a_unit_column_and_a_range():
    """Each field of the config dataclasses and of the simulation's parameter classes carries a
    schema declaration; the TOML sections accept exactly the declared fields; numeric ranges are
    the ones the readers enforce (a value just outside fails naming the field and the range)."""
    import dataclasses
    import math

    from codegen import schema
    from sim import sim_config

    classes = [*config.SPEC_CLASSES.items(), *sim_config.SCHEMA_SECTIONS]
    for section, cls in classes:
        names = {f.name for f in dataclasses.fields(cls)}
        declared = {f.name for f, _ in schema.declared(cls)}
        nested = {"plant", "sensors", "impact", "wind"} if cls is sim_config.SimParams else set()
        assert names - nested == declared, (section, names - nested - declared)
    for section, cls in config.SPEC_CLASSES.items():
        for f, s in schema.declared(cls):
            if s.kind != "num" or math.isinf(s.hi):
                continue
            bad = s.hi * 1.5 + 1.0
            doc = copy.deepcopy(DOC)
            doc.setdefault(section, {})[f.name] = bad
            with pytest.raises(config.ConfigError, match=rf"^{section}\.{f.name}: .*outside allowed range"):
                config.from_dict(doc)


def test_same_concept_same_name_in_the_plant_and_the_vehicle():
    """The plant's copies of vehicle quantities carry the config's field names (the motor time
    constant included) and, unless the plant needs a wider range, the config's declaration."""
    from codegen import schema
    from sim import sim_config

    cfg = config.load()
    plant = {f.name: s for f, s in schema.declared(sim_config.PlantParams)}
    for cls in (config.VehicleSpec, config.RotorSpec):
        for f, s in schema.declared(cls):
            assert f.name in plant, f.name
            assert plant[f.name].unit == s.unit and plant[f.name].kind == s.kind, f.name
    p = sim_config.plant_params_from_config(cfg)
    assert p.time_constant_s == cfg.rotor.time_constant_s and p.mass_kg == cfg.vehicle.mass_kg


@pytest.mark.parametrize(
    "key,text,expect",
    [
        ("plant.time_constant_s", "0.05", 0.05),
        ("sim.altitude_m", "3", 3.0),
        ("seed", "7", 7),
        ("impact.capture", "false", False),
        ("impact.offset_m", "none", None),
        ("plant.thrust_model", "linear", "linear"),
        ("impact.velocity_m_s", "[1.0, 0, -2]", (1.0, 0, -2)),
    ],
)
def test_set_is_parsed_through_the_schema(key, text, expect):
    from sim import sim_config

    assert sim_config.parse_override(key, text) == expect
    cfg = config.load()
    params = sim_config.load_sim_params(cfg, config.load_document())
    if key == "impact.velocity_m_s":  # a thrown ball: released THROW_LEAD_S before t_s
        return
    new = sim_config.apply_overrides(params, {key: text})
    sec, _, field = key.partition(".") if key != "seed" else ("sim", "", "seed")
    obj = new if sec == "sim" else getattr(new, sec)
    assert getattr(obj, field) == expect


@pytest.mark.parametrize(
    "key,text,match",
    [
        ("plant.motor_time_constant_s", "0.05", r"plant\.motor_time_constant_s: unknown field of plant"),
        ("sim.altitude_m", "0.1", r"sim\.altitude_m: 0\.1 outside allowed range \[0\.5, 1000\.0\]"),
        ("seed", "-1", r"sim\.seed: -1 outside allowed range"),
        ("plant.time_constant_s", "0", r"plant\.time_constant_s: 0\.0 outside allowed range \(0\.0, 1\.0\]"),
        ("plant.thrust_model", "cubic", r"plant\.thrust_model: 'cubic' is not one of quadratic, linear"),
        ("impact.capture", "maybe", r"impact\.capture: cannot read 'maybe' as true or false"),
        ("wind.speed", "1", r"wind\.speed: unknown field of wind"),
        ("rotor.time_constant_s", "1", r"rotor\.time_constant_s: unknown key"),
    ],
)
def test_bad_set_names_the_field(key, text, match):
    from sim import sim_config

    params = sim_config.load_sim_params(config.load(), config.load_document())
    with pytest.raises(ValueError, match=match):
        sim_config.apply_overrides(params, {key: text})


def test_the_lateral_bound_is_a_share_of_the_thrust_beyond_the_weight():
    """position_mpc.accel_xy_excess_fraction: the x, y bound of (10) at most 0.55 of 4 T_max / m - g.
    The shipped vehicles keep their 8 m/s^2 (paper 0.55 x 14.7 = 8.08); the paper vehicle at
    thrust-to-weight 2.0 leans at most 5.37 m/s^2 (at 8 its 1 m hit crashed 62 of 100 seeds, at
    5.3 39, README "A weaker vehicle")."""
    for name in ("paper", "fpv_3d", "heavy", "hframe"):
        c = config.load(ROOT / "configs" / f"{name}.toml")
        assert c.position_force_bounds_N()[1][:2] == pytest.approx((8.0 * c.vehicle.mass_kg,) * 2)
        assert c.flip_force_xy_max_N() == pytest.approx((4.0 * c.vehicle.mass_kg,) * 2)
    doc = copy.deepcopy(DOC)
    doc["rotor"]["thrust_coeff_pos_N_s2"] = doc["rotor"]["thrust_coeff_neg_N_s2"] = 3.68e-6
    weak = config.from_dict(doc)
    excess = 4 * 3.68e-6 * 1750.0**2 / 2.3 - 9.81
    assert weak.position_force_bounds_N()[1][0] == pytest.approx(2.3 * 0.55 * excess)
    assert 5.3 < 0.55 * excess < 5.4
    doc["position_mpc"]["accel_xy_excess_fraction"] = None
    assert config.from_dict({k: v for k, v in doc.items()}).position_force_bounds_N()[1][0] == pytest.approx(2.3 * 8.0)
