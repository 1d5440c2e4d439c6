"""The generated controller (sim.controller.Controller over the cffi build of generated/) and its
ablations, as registry factories."""
from __future__ import annotations

from sim.controller import Controller

ONE_WAY_BASES = ("proposed", "lee", "px4")


def proposed(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, reversible=False if one_way else None)


def no_eso(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, eso=False, reversible=False if one_way else None)


def no_flip(cfg, *, precision: str = "double", one_way: bool = False) -> Controller:
    return Controller(precision, flip=False, reversible=False if one_way else None)


def one_way(cfg, *, precision: str = "double", one_way: bool = True, base: str = "proposed"):
    """One-way thrust: the proposed controller, or base="lee" / "px4" one-way."""
    if base not in ONE_WAY_BASES:
        raise ValueError(f"one-way base: {base!r} is not one of {', '.join(ONE_WAY_BASES)}")
    from sim.controllers import registry
    return registry.make(base, cfg, precision=precision, one_way=True)
