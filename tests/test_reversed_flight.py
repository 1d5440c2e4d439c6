"""Reversed flight only where the vehicle can fly it.

A vehicle whose rotors do not reverse (the run-time parameter `reversible`, PX4's BDQ_REVERSIBLE;
or `rotor.reversible = false`), or whose reversed collective cannot lift it, falls out of the
sky in reversed mode: a commanded flip on px4_sih_quadx.toml hit the ground at 12.4 m/s. The
controller refuses such a request (reported as BDQ_BAD_MODE_REQUEST while it stands), makes no
disturbance flip, and flips a vehicle left reversed back upright; codegen refuses a config whose
disturbance flips would go where it cannot fly.
"""

from __future__ import annotations

import numpy as np
import pytest

from codegen import config
from sim.controller import BAD_INPUT_BITS as BAD
from sim.controller import Controller

MG = 2.3 * 9.81
HOVER = dict(
    dt_s=0.002,
    q_wxyz=(1.0, 0.0, 0.0, 0.0),
    omega_rad_s=(0.0, 0.0, 0.0),
    pos_m=(0.0, 0.0, 5.0),
    vel_m_s=(0.0, 0.0, 0.0),
    pos_sp_m=(0.0, 0.0, 5.0),
)


def _hovering(precision="double", **params) -> Controller:
    c = Controller(precision)
    c.params.force_eso_bandwidth_rad_s = 0.0
    for k, v in params.items():
        setattr(c.params, k, v)
    for _ in range(50):
        c.step(**HOVER)
    return c


@pytest.mark.parametrize("precision", ["double", "float"])
def test_one_way_refuses_a_reversed_request_and_reports_it(precision):
    c = _hovering(precision, reversible=0)
    outs = [c.step(**dict(HOVER, mode_request=1)) for _ in range(200)]
    assert all(o.flip == 0 and o.mode == 0 for o in outs)
    assert all(o.bad_input == BAD["mode_request"] and o.status == 1 for o in outs)
    for o in outs:  # the hover goes on: upright, the hover collective, no motor reversed
        assert np.all(np.asarray(o.motor_cmd_rad_s) >= 0.0)
        assert 0.9 * MG < o.u_applied[3] < 1.1 * MG
    # the request withdrawn: the bit goes, the status is OK again
    back = [c.step(**dict(HOVER, mode_request=0)) for _ in range(20)]
    assert back[-1].bad_input == 0 and back[-1].status == 0 and back[-1].mode == 0


def test_the_same_request_flips_a_reversible_vehicle():
    """The reference: the refusal is the one-way parameter's doing, not the request's."""
    c = _hovering()
    outs = [c.step(**dict(HOVER, mode_request=1)) for _ in range(5)]
    assert outs[0].flip == 1 and outs[0].mode == 1 and outs[0].bad_input == 0


def test_a_refused_request_does_not_fire_later():
    """The refused edge is consumed: switching reversible back on while the request still says
    reversed flips nothing (a new edge is needed, as for any request)."""
    c = _hovering(reversible=0)
    for _ in range(20):
        c.step(**dict(HOVER, mode_request=1))
    c.params.reversible = 1
    outs = [c.step(**dict(HOVER, mode_request=1)) for _ in range(50)]
    assert all(o.flip == 0 and o.mode == 0 and o.bad_input == 0 for o in outs)
    c.step(**dict(HOVER, mode_request=0))
    assert c.step(**dict(HOVER, mode_request=1)).flip == 1


def test_reversible_switched_off_while_reversed_flips_back_upright():
    c = _hovering()
    for _ in range(600):  # the commanded flip, then reversed hover
        out = c.step(**dict(HOVER, mode_request=1))
    assert out.mode == 1
    c.params.reversible = 0
    out = c.step(**dict(HOVER, mode_request=1))
    assert out.flip == 1 and out.mode == 0  # the only mode it can fly
    outs = [c.step(**dict(HOVER, mode_request=1)) for _ in range(50)]
    assert all(o.flip == 0 and o.mode == 0 and o.bad_input == BAD["mode_request"] for o in outs)


def test_no_disturbance_flip_without_reversed_flight():
    """A 1 kg sphere from 4 m flips the reversible vehicle (README "Sweeps": the flip regime); the one-way
    ablation (the same C, reversible = 0) stays upright and recovers as a conventional quadrotor."""
    from sim import run as R

    rev = R.run("impact", "proposed", seed=1, overrides={"impact.height_m": "4.0"})
    assert [f.cause for f in rev.log.flips] == ["disturbance"] and rev.metrics["final_mode"] == "reversed"
    one = R.run("impact", "one-way", seed=1, overrides={"impact.height_m": "4.0"})
    assert list(one.log.flips) == [] and one.metrics["final_mode"] == "normal"
    assert one.metrics["motor_reversals"] == 0 and not one.metrics["crashed"] and one.metrics["recovered"]


def _doc(**changes) -> dict:
    doc = config.load_document()
    for key, value in changes.items():
        section, field = key.split(".")
        doc[section][field] = value
    return doc


def test_codegen_refuses_disturbance_flips_on_a_one_way_vehicle():
    with pytest.raises(config.ConfigError, match=r"^switching\.enabled: a one-way vehicle"):
        config.from_dict(_doc(**{"rotor.reversible": False}))
    c = config.from_dict(_doc(**{"rotor.reversible": False, "switching.enabled": False}))
    assert not c.flies_reversed()


def test_codegen_refuses_disturbance_flips_where_reverse_thrust_cannot_lift():
    # 4 c_t- w_max^2 against m g: 4 x 1.8e-6 x 1750^2 = 22.05 N < 22.56 N, 1.9e-6: 23.3 N
    with pytest.raises(config.ConfigError, match=r"^rotor\.thrust_coeff_neg_N_s2: the reversed collective"):
        config.from_dict(_doc(**{"rotor.thrust_coeff_neg_N_s2": 1.8e-6}))
    assert config.from_dict(_doc(**{"rotor.thrust_coeff_neg_N_s2": 1.9e-6})).flies_reversed()
    weak = config.from_dict(_doc(**{"rotor.thrust_coeff_neg_N_s2": 1.8e-6, "switching.enabled": False}))
    assert not weak.flies_reversed() and weak.rotor.reversible


def test_generated_header_says_whether_reversed_flight_is_possible():
    from codegen import render

    for ct_neg, expect in ((1.8e-6, 0), (4.6e-6, 1)):
        cfg = config.from_dict(_doc(**{"rotor.thrust_coeff_neg_N_s2": ct_neg, "switching.enabled": False}))
        assert f"#define BDQ_FLIES_REVERSED {expect}\n" in render.render(cfg)["bdq_common.h"]
