"""Every shipped vehicle flies the C generated from its own config (cffi cache keyed by the
config hash) without hand tuning: a calm hover, the commanded flip, and the scaled 1 m sphere
hit recovered on several sensor-noise seeds. Closed loop on the sim plant."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from codegen import config
from sim.run import run

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {name: ROOT / "configs" / f"{name}.toml" for name in ("paper", "fpv_3d", "heavy", "hframe")}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_hover_is_calm_and_flies_its_own_c(name):
    res = run("hover", "proposed", config_path=CONFIGS[name], seed=1, duration_s=4.0)
    m = res.metrics
    assert m["controller_config_sha256"] == config.load(CONFIGS[name]).hash()
    assert not m["crashed"]
    assert m["hover_motor_speed_std_fraction"] <= 0.05
    assert m["hover_tilt_error_rms_deg"] < 2.0


@pytest.mark.parametrize("name", list(CONFIGS))
def test_commanded_flip(name):
    m = run("flip", "proposed", config_path=CONFIGS[name], seed=1).metrics
    assert not m["crashed"] and len(m["flip_rise_90_s"]) == 2
    assert all(r is not None and r <= 0.51 for r in m["flip_rise_90_s"])
    assert max(m["flip_overshoot_pct"]) < 2.0  # the FPV quad: 6 % before the flip collective
    assert max(m["altitude_drop_per_flip_m"]) <= 0.4


@pytest.mark.parametrize("name", ["paper", "fpv_3d"])
def test_flip_leaves_little_sideways_velocity(name):
    """The cause of the FPV quad's overshoot: the lateral impulses of the flip's two halves did
    not cancel (0.75 m/s left along the flip plane, which the position loop then stopped with a
    10 deg tilt beyond the target). Momentum: the velocity 0.6 s after each command (the flip
    done, before the position loop has had time to remove it) is what the flip's net impulse
    left. The heavy vehicle's second half is torque-limited and still leaves 0.2-0.5 m/s on the
    other side (an undershoot, README "Other vehicles")."""
    res = run("flip", "proposed", config_path=CONFIGS[name], seed=1)
    log = res.log
    for tc in (1.0, 3.0):
        i = int(np.searchsorted(log.t, tc + 0.6))
        assert abs(float(log["vy"][i])) < 0.3, (name, tc, float(log["vy"][i]))


@pytest.mark.parametrize(
    "name,seeds", [("paper", (1, 2, 3)), ("fpv_3d", (1, 2)), ("heavy", (1, 2)), ("hframe", (1, 2))]
)
def test_one_metre_hit_recovers(name, seeds):
    for seed in seeds:
        m = run("impact", "proposed", config_path=CONFIGS[name], seed=seed).metrics
        assert not m["crashed"] and m["recovered"], (name, seed)
        if name == "paper":
            # Lee SE(3) on the same hits (seeds 1-8, physical release): 0.28-1.73 s, 0.58-0.99 m.
            # Where the captured sphere slides off (seed 2) the compensation of the load that has
            # gone decays over eso.compensation_time_constant_s: 1.03 s (0.5 s with the estimate
            # compensated at once, which limit-cycles on plants with slower motors)
            assert m["recovery_time_s"] < (1.2 if seed == 2 else 0.45) and m["altitude_loss_m"] < 1.1
            assert not m["flips"]


def test_bdq_sim_config_records_the_c_that_flew(tmp_path):
    from sim.cli import main

    out = tmp_path / "run"
    assert (
        main(
            [
                "sim",
                "hover",
                "--config",
                str(CONFIGS["fpv_3d"]),
                "--duration",
                "0.5",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["controller_config_sha256"] == config.load(CONFIGS["fpv_3d"]).hash()
    # the baselines run the allocator generated from the same config
    m = run("hover", "lee", config_path=CONFIGS["heavy"], duration_s=0.2).metrics
    assert m["controller_config_sha256"] == config.load(CONFIGS["heavy"]).hash()


def test_cache_is_reused_and_keyed_by_the_config(tmp_path, monkeypatch):
    from sim import build_ffi

    cfg = config.load(CONFIGS["heavy"])
    first = build_ffi.cached_module(cfg)
    so = Path(first.__file__)
    mtime = so.stat().st_mtime_ns
    again = build_ffi.cached_module(cfg)
    assert Path(again.__file__) == so and so.stat().st_mtime_ns == mtime  # not rebuilt
    assert again.ffi.string(again.lib.bdq_config_sha256).decode() == cfg.hash()
    other = build_ffi.cached_module(config.load(CONFIGS["fpv_3d"]))
    assert Path(other.__file__).parent != so.parent


def test_a_spin_beyond_the_gyro_range_is_flown_on_the_saturated_reading():
    """The FPV quad's hardest envelope hit (0.65 kg from 3 m, 0.1 m out on the front edge,
    captured) spins it at 38 rad/s, past the 2000 deg/s gyro: the simulated gyro now saturates as
    an IMU does, and the controller flies the reading at full scale. Before, the reading beyond the
    range was taken as not a measurement: FAILSAFE, level at 0.8 of the weight, a tumble into the
    ground, where Lee recovered (1.9-2.1 m lost)."""
    over = {"impact.height_m": "3.0", "impact.mass_kg": "0.652", "impact.azimuth_deg": "0.0",
            "impact.offset_m": "0.1045", "impact.capture": "true"}  # fmt: skip
    res = run("impact", "proposed", config_path=CONFIGS["fpv_3d"], seed=1, overrides=over)
    assert np.max(np.abs(res.log.omega)) > 34.0  # the body did spin up to the range
    m = res.metrics
    assert not m["crashed"] and m["recovered"] and m["altitude_loss_m"] < 1.0, m


def test_heavy_vehicle_recovers_with_motors_twice_as_slow():
    """The attitude horizon against the modelled lag (codegen.config.HORIZON_LAG_FRACTION_MIN): the
    heavy vehicle's motors are 50 ms, modelled 100 ms (lag_model_factor 2). With the paper's 60 ms
    horizon (0.6 of that) its 1 m hit crashed on this plant, motors at 100 ms, inertia x 1.25 and
    mass x 1.15 (seeds 1 and 3: 4.9 m lost, into the ground); with 9 stages of 10 ms (0.9) it
    recovers on seeds 1-3 (1.8-2.1 s)."""
    cfg = config.load(CONFIGS["heavy"])
    a = cfg.attitude_mpc
    assert a.horizon * a.dt_s >= config.HORIZON_LAG_FRACTION_MIN * a.model_time_constant_s(cfg.rotor.time_constant_s)
    J = (np.array(cfg.vehicle.inertia_kg_m2) * 1.25).tolist()
    over = {"plant.time_constant_s": "0.1", "plant.esc_zero_hold_s": "0.02",
            "plant.inertia_kg_m2": repr(J), "plant.mass_kg": repr(cfg.vehicle.mass_kg * 1.15)}  # fmt: skip
    for seed in (1, 3):
        m = run("impact", "proposed", config_path=CONFIGS["heavy"], seed=seed, overrides=over).metrics
        assert not m["crashed"] and m["recovered"] and m["altitude_loss_m"] < 2.0, (seed, m["altitude_loss_m"])


def test_heavy_vehicle_attitude_qps_end_optimal(monkeypatch):
    """Outside the certificate's region (tests/test_qp_certificate.py: its 10 ms stages) the heavy
    vehicle's attitude QP is not proven to end within phase 1; in closed loop through its 1 m hit
    every solve still ends OPTIMAL, in a few iterations (at most 3 measured)."""
    from sim import controller as ctl

    seen = []
    step = ctl.Controller.step

    def recording(self, *a, **k):
        o = step(self, *a, **k)
        seen.append((o.att_qp_status, o.att_qp_iterations))
        return o

    monkeypatch.setattr(ctl.Controller, "step", recording)
    m = run("impact", "proposed", config_path=CONFIGS["heavy"], seed=1, tick_loop="python").metrics
    assert m["recovered"] and len(seen) == 3000
    assert all(s == 0 for s, _ in seen) and max(i for _, i in seen) <= 4  # 0: BDQ_QP_OPTIMAL
