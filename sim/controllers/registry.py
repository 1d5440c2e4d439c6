"""The one list of controllers by name: `bdq sim --controller`, `bdq demo --controllers`, sweeps
and tests all ask here.

    from sim.controllers import registry
    registry.names()                       # every controller, in report order
    ctl = registry.make("lee", cfg)        # a StepController (sim/controllers/protocol.py)

A new controller in this package: one `register(...)` line in `_register_builtins` below (its
factory `module:function` is imported only when the controller is made). A controller from a
later stage of the pipeline (firmware_shim/, which imports sim/, never the other way round)
registers itself through the entry point group `bdq.controllers` in pyproject.toml: the entry
point names a function `register(registry)` that calls `registry.register(...)`
(firmware_shim/host/registration.py). Entry points are read on the first look-up.

Factories are called as factory(cfg, **options); every factory here accepts `precision` and
`one_way` (one-way thrust: the allocator never reverses a motor). `ground=True` marks the
controllers that fly whole flights from the ground (landed and disarmed, takeoff, landing: the
generated C's ground state `bdq_output.ground`); `registry.names(ground=True)` lists them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

ENTRY_POINT_GROUP = "bdq.controllers"
DEMO_ROLES = ("default", "optional", "none")  # flown by `bdq demo`: always / if it runs / never


@dataclass(frozen=True)
class ControllerEntry:
    name: str
    factory: str | Callable[..., Any]  # "module:function" (imported lazily) or a callable
    title: str  # as the demo report names it
    demo: str = "default"
    description: str = ""
    ground: bool = False  # handles the ground (landed, takeoff, landing): flies whole flights

    def load_factory(self) -> Callable[..., Any]:
        if callable(self.factory):
            return self.factory
        mod, _, fn = self.factory.partition(":")
        return getattr(importlib.import_module(mod), fn)


_ENTRIES: dict[str, ControllerEntry] = {}
_plugins_loaded = False


def register(
    name: str,
    factory: str | Callable[..., Any],
    *,
    title: str | None = None,
    demo: str = "default",
    description: str = "",
    ground: bool = False,
) -> ControllerEntry:
    """Add a controller under `name` (a second registration of the same name is an error)."""
    if not isinstance(name, str) or not name or name != name.strip():
        raise ValueError(f"controller name: {name!r} must be a non-empty string")
    if demo not in DEMO_ROLES:
        raise ValueError(f"controller {name}: demo={demo!r} is not one of {', '.join(DEMO_ROLES)}")
    if name in _ENTRIES:
        raise ValueError(f"controller {name!r} is registered twice")
    if not isinstance(ground, bool):
        raise ValueError(f"controller {name}: ground={ground!r} must be a bool")
    e = ControllerEntry(name, factory, title or name, demo, description, ground)
    _ENTRIES[name] = e
    return e


def _register_builtins() -> None:
    p = "sim.controllers.proposed"
    register(
        "proposed",
        f"{p}:proposed",
        ground=True,
        title="proposed",
        description="the generated C (ESO + position LMPC + attitude MPC + allocation + flips)",
    )
    register(
        "paper-rule",
        f"{p}:paper_rule",
        ground=True,
        title="proposed, paper rule",
        description="the generated C with the paper's switching rule (ESO > threshold AND motor > 90 %)",
    )
    register(
        "lee",
        "sim.controllers.lee:make",
        title="Lee SE(3)",
        description="geometric SE(3) tracking control (Lee, Leok, McClamroch 2010)",
    )
    register(
        "px4",
        "sim.controllers.px4_cascade:make",
        title="PX4 cascade",
        description="PX4's multicopter position/attitude/rate cascade",
    )
    register("no-eso", f"{p}:no_eso", title="no ESO", description="the generated C without the ESO", ground=True)
    register("no-flip", f"{p}:no_flip", title="no flip", description="the generated C without flips", ground=True)
    register(
        "one-way",
        f"{p}:one_way",
        ground=True,
        title="one-way thrust",
        description="the generated C (or base=lee/px4) with one-way thrust",
    )
    for base, title in (("lee", "Lee SE(3)"), ("px4", "PX4 cascade")):  # by name, for sweep specs
        register(
            f"{base}-one-way",
            _one_way_of(base),
            demo="none",
            title=f"{title}, one-way thrust",
            description=f"one-way with base={base}: a conventional quadrotor's motors (never reversed)",
        )


def _one_way_of(base: str) -> Callable[..., Any]:
    def factory(cfg, **options):
        return make("one-way", cfg, base=base, **options)

    return factory


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        ep.load()(__import__(__name__, fromlist=["register"]))


def entries() -> tuple[ControllerEntry, ...]:
    _load_plugins()
    return tuple(_ENTRIES.values())


def names(demo: str | None = None, *, ground: bool | None = None) -> tuple[str, ...]:
    """All names in registration order (builtins first), or those with that demo role and/or
    that ground handling."""
    return tuple(
        e.name for e in entries() if (demo is None or e.demo == demo) and (ground is None or e.ground == ground)
    )


def titles() -> dict[str, str]:
    return {e.name: e.title for e in entries()}


def entry(name: str) -> ControllerEntry:
    _load_plugins()
    if not isinstance(name, str) or name not in _ENTRIES:
        raise ValueError(f"controller: {name!r} is not one of {', '.join(names())}")
    return _ENTRIES[name]


def make(name: str, cfg, **options):
    """A fresh controller `name` for the controller config `cfg` (codegen.config)."""
    return entry(name).load_factory()(cfg, **options)


_register_builtins()
