"""What a controller flown in the loop is: one `step(...)` per attitude tick, returning a
`StepOutput`.

The contract is the generated C's (`bdq_controller_step`, wrapped by `sim.controller.Controller`):
inputs in world ENU / body FLU, SI units, quaternion w-first body->world; the output's fields
mirror `bdq_output` (so `StepOutput` is declared beside that wrapper, in sim/controller.py, and
re-exported here). Every controller in the registry (sim/controllers/registry.py) satisfies it:
the generated controller and its ablations, the baselines (sim/controllers/lee.py,
sim/controllers/px4_cascade.py) and the PX4 module in the loop (firmware_shim/host/sitl.py).
A controller that lacks some output (a baseline has no ESO, no QPs) reports 0 / zeros there
(`sim.controllers.base.make_step_output`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from sim.controller import BAD_INPUT_BITS, StepOutput


@runtime_checkable
class StepController(Protocol):
    """One instance = one vehicle's controller state. Never returns a non-finite motor command."""

    def step(
        self,
        *,
        dt_s: float,
        q_wxyz: Sequence[float],
        omega_rad_s: Sequence[float],
        pos_m: Sequence[float],
        vel_m_s: Sequence[float],
        pos_sp_m: Sequence[float] = (0, 0, 0),
        vel_sp_m_s: Sequence[float] = (0, 0, 0),
        yaw_sp_rad: float = 0.0,
        mode_request: int = -1,
        flip_axis: Sequence[float] = (1.0, 0.0),
        gyro_age_s: float = 0.0,
        pose_age_s: float = 0.0,
        motor_speed_rad_s: Sequence[float] | None = None,
    ) -> StepOutput:
        """mode_request: -1 keep, 0 normal, 1 reversed (edge-triggered); ages in s; dt_s clamped
        to the config's [dt_min_s, dt_max_s] and flagged in bad_input (BAD_INPUT_BITS)."""
        ...


__all__ = ["BAD_INPUT_BITS", "StepController", "StepOutput"]
