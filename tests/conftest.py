"""Shared fixtures: the paper config, its OCPs and the cffi-wrapped generated C."""
from __future__ import annotations

import pytest

from codegen import config, ocp


@pytest.fixture(scope="session")
def cfg():
    return config.load()


@pytest.fixture(scope="session")
def att_ocp(cfg):
    return ocp.attitude_ocp(cfg)


@pytest.fixture(scope="session")
def pos_ocp(cfg):
    return ocp.position_ocp(cfg)


@pytest.fixture(scope="session")
def C():
    from sim.controller import Components
    return Components("double")


@pytest.fixture(scope="session")
def Cf():
    from sim.controller import Components
    return Components("float")
