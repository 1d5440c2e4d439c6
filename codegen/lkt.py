"""Han's fhan and the spherical reference trajectory of Algorithm 2 (codegen-time table).

The generated C has the same two routines (bdq_lkt_fhan, bdq_lkt_generate) so a vehicle can
regenerate its table at run time for a new (r, h0); tests check both agree.

Decisions (docs/design.md §3.2, §6):
- fhan exactly as docs/design.md §6 (with sign(y) in a2).
- Algorithm 2 drives theta from 0 to pi by fhan(theta - pi, theta_dot). Its literal interpolation
  sin(pi - theta) b3 + sin(theta) b3_d is the same vector for every theta (sin(pi - x) = sin x),
  so the table stores the great circle itself: entry k is the tilt phi_k = pi - theta_k from e_z,
  its rate phi_dot_k and the point [0, sin phi_k, cos phi_k] in the canonical y-z plane
  (the epsilon of the paper only served to pick that plane).
- The loop "while theta <= pi" never ends if theta settles on pi from below; the table ends at
  the first entry with |theta - pi| and |theta_dot| below SETTLE_* (fhan settles in finite time).
- Han's step order (x1 first), see td_step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SETTLE_ANGLE_RAD = 1e-9
SETTLE_RATE_RAD_S = 1e-6


def _sign(x: float) -> float:
    return (x > 0) - (x < 0)


def fsg(x: float, d: float) -> float:
    return (_sign(x + d) - _sign(x - d)) / 2.0


def fhan(x1: float, x2: float, r: float, h0: float) -> float:
    """Han's time-optimal synthesis function (docs/design.md §6)."""
    d = r * h0 * h0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + _sign(y) * (a1 - d) / 2.0
    sy = fsg(y, d)
    a = (a0 + y) * sy + a2 * (1.0 - sy)
    sa = fsg(a, d)
    return -r * (a / d) * sa - r * _sign(a) * (1.0 - sa)


def td_step(x1: float, x2: float, target: float, r: float, h0: float, h: float) -> tuple[float, float]:
    """One step of Han's tracking differentiator: x1 += h x2 (old rate), x2 += h fhan.

    Algorithm 2 lists the rate update first (semi-implicit Euler); with fhan that order never
    settles (a +-5e-5 rad, +-0.03 rad/s limit cycle around pi), Han's order lands on pi in
    finite steps. We use Han's order.
    """
    fh = fhan(x1 - target, x2, r, h0)
    return x1 + h * x2, x2 + h * fh


@dataclass(frozen=True)
class Lkt:
    """The lookup table: tilt phi [rad] decreasing from pi to 0, its rate, and sin/cos."""

    tilt_rad: np.ndarray
    rate_rad_s: np.ndarray

    @property
    def n(self) -> int:
        return len(self.tilt_rad)

    @property
    def points(self) -> np.ndarray:
        """n x 3 points [0, sin phi, cos phi] in the canonical plane."""
        return np.stack([np.zeros(self.n), np.sin(self.tilt_rad), np.cos(self.tilt_rad)], axis=1)


def generate(r: float, h0: float, step: float, capacity: int) -> Lkt | None:
    """Algorithm 2. None if the trajectory does not settle within `capacity` entries."""
    theta, theta_dot = 0.0, 0.0
    tilt = [math.pi]
    rate = [0.0]
    while len(tilt) < capacity:
        theta, theta_dot = td_step(theta, theta_dot, math.pi, r, h0, step)
        tilt.append(max(math.pi - theta, 0.0))  # fhan may pass pi by ~1e-5 rad on its last step
        rate.append(-theta_dot)
        if abs(theta - math.pi) < SETTLE_ANGLE_RAD and abs(theta_dot) < SETTLE_RATE_RAD_S:
            return Lkt(np.array(tilt), np.array(rate))
    return None
