"""Shared fixtures: the paper config, its OCPs and the cffi-wrapped generated C."""

from __future__ import annotations

import os

import pytest

from codegen import config, ocp

# No test reaches the network: bench/peers.py fetches nothing under the tests (`make bench-deps`, an
# install step run by `make test`, does); a peer that is not there is reported as unavailable.
os.environ["BDQ_NO_DOWNLOAD"] = "1"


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
