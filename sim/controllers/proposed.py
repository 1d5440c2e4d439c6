"""The generated controller (sim.controller.Controller over the C generated from the config:
generated/ for configs/paper.toml, else a cached build) and its ablations, as registry factories."""

from __future__ import annotations

from sim.controller import Controller

ONE_WAY_BASES = ("proposed", "lee", "px4")


def proposed(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, reversible=False if one_way else None, config=cfg)


def paper_rule(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    """The proposed controller with the paper's switching rule (ESO > threshold AND motor > 90 %)."""
    return Controller(precision, reversible=False if one_way else None, config=cfg, rule="paper")


def no_eso(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, eso=False, reversible=False if one_way else None, config=cfg)


def no_flip(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, flip=False, reversible=False if one_way else None, config=cfg)


def one_way(cfg, *, precision: str = "double", one_way: bool = True, base: str = "proposed"):
    """One-way thrust: the proposed controller, or base="lee" / "px4" one-way."""
    if base not in ONE_WAY_BASES:
        raise ValueError(f"one-way base: {base!r} is not one of {', '.join(ONE_WAY_BASES)}")
    from sim.controllers import registry

    return registry.make(base, cfg, precision=precision, one_way=True)
