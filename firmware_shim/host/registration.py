"""Registers the PX4 module in the loop as the controller "px4-module" (sim/controllers/registry.py).

sim/ never imports firmware_shim/: the registry finds this function through the entry point
group `bdq.controllers` (pyproject.toml) and calls it with itself. Nothing heavy is imported
here; the host module is built and loaded only when the controller is made.
"""

from __future__ import annotations


def make(cfg, *, precision: str = "float", one_way: bool = False):
    """bdq_control (BdqControl.cpp) on the host PX4 stand-ins, float as PX4 flies it. The module
    is built from generated/, so it flies only the config generated/ was made from."""
    import json
    from pathlib import Path

    manifest = json.loads((Path(__file__).resolve().parents[2] / "generated" / "manifest.json").read_text())
    if manifest["config_sha256"] != cfg.hash():
        raise ValueError(
            "--controller px4-module: the module is built from generated/ "
            f"({manifest['config_source']}); --config {cfg.source} differs (run "
            "`bdq codegen --config` into generated/ first)"
        )
    from firmware_shim.host.sitl import Px4ModuleInLoop

    return Px4ModuleInLoop(precision, reversible=False if one_way else None)


def register(registry) -> None:
    registry.register(
        "px4-module",
        make,
        title="PX4 module (SITL)",
        demo="optional",
        ground=True,
        description="the PX4 module bdq_control in the loop through uORB (firmware_shim/host)",
    )
