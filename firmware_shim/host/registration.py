"""Registers the PX4 module in the loop as the controller "px4-module" (sim/controllers/registry.py).

sim/ never imports firmware_shim/: the registry finds this function through the entry point
group `bdq.controllers` (pyproject.toml) and calls it with itself. Nothing heavy is imported
here; the host module is built and loaded only when the controller is made.
"""

from __future__ import annotations


def make(cfg, *, precision: str = "float", one_way: bool = False):
    """bdq_control (BdqControl.cpp) on the host PX4 stand-ins, float as PX4 flies it, built from
    the C generated from `cfg`: generated/ when it was made from `cfg`, else the config-keyed
    build (sim.build_ffi.cached_module, the C `bdq sim --config` flies). module.yaml's defaults are
    generated/'s config's; for another config BDQ_REVERSIBLE and BDQ_FLIP_EN are set from it, as
    a user sets them on the vehicle (firmware_shim/README.md, "Flying PX4 SIH's quad")."""
    import json
    from pathlib import Path

    from firmware_shim.host.sitl import Px4ModuleInLoop

    manifest = json.loads((Path(__file__).resolve().parents[2] / "generated" / "manifest.json").read_text())
    reversible = False if one_way else None
    if manifest["config_sha256"] == cfg.hash():
        return Px4ModuleInLoop(precision, reversible=reversible)
    from firmware_shim.host.build import build_host_module
    from sim.build_ffi import cached_module

    lib = build_host_module(precision, generated_dir=cached_module(cfg).generated_dir)
    params = {"BDQ_REVERSIBLE": int(cfg.rotor.reversible and not one_way), "BDQ_FLIP_EN": int(cfg.switching.enabled)}
    return Px4ModuleInLoop(precision, reversible=reversible, params=params, lib_path=lib)


def register(registry) -> None:
    registry.register(
        "px4-module",
        make,
        title="PX4 module (SITL)",
        demo="optional",
        ground=True,
        description="the PX4 module bdq_control in the loop through uORB (firmware_shim/host)",
    )
