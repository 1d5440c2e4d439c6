"""Switching strategy: both conditions on the same tick, lockout, direction, command edges."""

from __future__ import annotations

import numpy as np
import pytest

W_MAX = 1750.0


def test_triggers_only_when_both_hold(C):
    p = C.switch_params(threshold=60.0, fraction=0.9, lockout=1.0)
    for acc, speed, expect in [
        ((70, 0, 0), 1600, 2),
        ((70, 0, 0), 1500, 0),
        ((50, 0, 0), 1700, 0),
        ((45, 45, 0), 1600, 2),
        ((0, 0, 500), 1700, 0),  # yaw does not count
        ((42, 42, 0), 1600, 0),
    ]:
        sw = C.new_switch()
        cause, _ = C.switch_update(sw, p, acc, speed)
        assert cause == expect, (acc, speed)
        assert sw.mode == (1 if expect else 0)


def test_threshold_is_strict_and_uses_fraction_of_w_max(C):
    p = C.switch_params(threshold=60.0, fraction=0.9)
    sw = C.new_switch()
    assert C.switch_update(sw, p, (60.0, 0, 0), 1700)[0] == 0
    assert C.switch_update(sw, p, (60.01, 0, 0), 0.9 * W_MAX)[0] == 0
    assert C.switch_update(sw, p, (60.01, 0, 0), 0.9 * W_MAX + 0.01)[0] == 2


def test_lockout(C):
    p = C.switch_params(lockout=1.0)
    sw = C.new_switch()
    dt = 0.002
    causes = [C.switch_update(sw, p, (100, 0, 0), 1700, dt=dt)[0] for _ in range(1500)]
    flips = [k for k, c in enumerate(causes) if c]
    assert flips[0] == 0
    assert all(np.diff(flips) * dt >= 1.0 - 1e-9)
    assert len(flips) == 3  # t = 0, 1.0, 2.0 s within 3 s
    assert sw.flip_count == 3


def test_disabled(C):
    p = C.switch_params(enabled=False)
    sw = C.new_switch()
    assert C.switch_update(sw, p, (100, 0, 0), 1700)[0] == 0


@pytest.mark.parametrize("acc", [(80, 0, 0), (0, -80, 0), (50, 50, 0), (-70, 20, 0)])
def test_direction_follows_disturbance(C, acc):
    """The new segment starts where rotating about the disturbance axis moves the target axis:
    from s = -e_z, s_dot = s x a  =>  torsion || (a_y, -a_x)."""
    p = C.switch_params()
    sw = C.new_switch()
    cause, tors = C.switch_update(sw, p, acc, 1700)
    assert cause == 2
    a = np.array(acc, float)
    expect = np.cross([0, 0, -1.0], a)[:2]
    assert np.allclose(tors, expect / np.linalg.norm(expect))


def test_commanded_flip_is_edge_triggered(C):
    p = C.switch_params()
    sw = C.new_switch()
    assert C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=0)[0] == 0  # already normal
    cause, tors = C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=1, flip_axis=(1.0, 0.0))
    assert cause == 1 and sw.mode == 1
    assert np.allclose(tors, [0.0, -1.0])  # roll about +x
    assert C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=1)[0] == 0  # held: no repeat
    # a disturbance flip back to normal is not undone by the unchanged request
    for _ in range(600):
        C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=1)
    assert C.switch_update(sw, p, (90, 0, 0), 1700, mode_request=1)[0] == 2 and sw.mode == 0
    assert C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=1)[0] == 0 and sw.mode == 0
    assert C.switch_update(sw, p, (0, 0, 0), 1000, mode_request=0)[0] == 0  # request == mode


def test_a_lockout_shorter_than_a_flip_is_clamped_and_no_flip_undoes_a_flip():
    """switching.lockout_s (PX4's BDQ_FLIP_LOCK) at 0: the commanded flip's own transient fired
    disturbance flips 0.318 and 0.338 s into it, and the vehicle ended reversed. The lockout is
    clamped to the flip reference's time to 98 % of its turn (FAULT_PARAMS) and the flips are the
    two commanded ones; codegen refuses such a config."""
    from codegen import config
    from sim import run as R
    from sim.controller import FAULT_BITS, Controller

    cfg = config.load()
    c = Controller("double")
    c.params.switching.lockout_s = 0.0
    r = R.run("flip", "proposed", seed=1, controller_instance=c)
    assert [(f.t_s, f.cause) for f in r.log.flips] == [(1.0, "command"), (3.0, "command")]
    assert r.metrics["final_mode"] == "normal"
    assert c.params.switching.lockout_s == pytest.approx(cfg.flip_lockout_min_s())
    assert 0.5 < cfg.flip_lockout_min_s() < cfg.switching.lockout_s  # the shipped 1 s is above it
    c2 = Controller("double")
    c2.params.switching.lockout_s = 0.3
    hover = dict(dt_s=0.002, q_wxyz=(1.0, 0.0, 0.0, 0.0), omega_rad_s=(0.0, 0.0, 0.0), pos_m=(0.0, 0.0, 5.0))
    assert c2.step(**hover, vel_m_s=(0.0, 0.0, 0.0), pos_sp_m=(0.0, 0.0, 5.0)).fault & FAULT_BITS["params"]
    doc = config.load_document()
    doc["switching"]["lockout_s"] = 0.5
    with pytest.raises(config.ConfigError, match=r"^switching\.lockout_s: 0\.5 s is shorter"):
        config.from_dict(doc)
    doc["switching"]["enabled"] = False  # BDQ_FLIP_EN may switch it on in flight: checked all the same
    with pytest.raises(config.ConfigError, match=r"^switching\.lockout_s"):
        config.from_dict(doc)
