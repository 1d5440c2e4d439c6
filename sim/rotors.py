"""Bidirectional rotors: propeller thrust/drag, motor lag and a 3D-mode ESC.

Propeller (paper eq. 3). Thrust along +b3 and drag torque about +b3 of rotor i:
    h(w) = c_t+ w|w|  (w >= 0),   h(w) = c_t- w|w|  (w < 0)          [N]
    q(w) = -s_i kappa h(w)                                             [N m]
with s_i = +1 for a CCW propeller (seen from above at positive speed), so the drag torque always
opposes the propeller's rotation and flips with it; kappa = yaw_moment_per_thrust_m. These are
the columns of `ControllerConfig.allocation_matrix()`.

ESC input (`RotorBank.command`): the commanded speed is clamped to [-w_max, w_max] ([0, w_max]
for one-way rotors, reversible = false) and set to 0 when |w_cmd| < esc_deadband_rad_s.

Motor + ESC dynamics (`RotorBank.advance`), for a conditioned command c held over the interval:
    tau dw/dt = c - w                     (first-order lag, tau = time_constant_s)
solved exactly, except that the rotor cannot pass through zero speed: when c and w have
opposite signs the rotor brakes along the same lag towards c, stops when w reaches 0 (after
tau ln(1 + |w0|/|c|)), rests at exactly 0 for esc_zero_hold_s whatever the command does
meanwhile, then spins up along the lag from 0 towards the command of that moment. A full
reversal from a steady +W to within 10 % of a command -W' therefore takes
    tau ln(1 + W/W')  +  esc_zero_hold_s  +  tau ln(10).
A rotor at rest (w == 0, not holding) starts without a hold in either direction; a rotor that
is still turning, however slowly, goes through the hold before it can turn the other way.
Since |c| <= w_max the lag never leaves [-w_max, w_max]. The model is exact in time, so one
interval of dt equals two of dt/2 (the plant relies on this).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sim.sim_config import PlantParams


def thrust_N(w_rad_s: float, c_pos_N_s2: float, c_neg_N_s2: float, linear_w_max_rad_s: float = 0.0) -> float:
    """Signed propeller thrust h(w) of eq. (3), along +b3. With linear_w_max_rad_s > 0 the
    linear model (thrust_model "linear", PX4 SIH): h = c w_max w, equal at full speed."""
    if linear_w_max_rad_s > 0.0:
        return (c_pos_N_s2 if w_rad_s >= 0.0 else c_neg_N_s2) * linear_w_max_rad_s * w_rad_s
    return (c_pos_N_s2 if w_rad_s >= 0.0 else c_neg_N_s2) * w_rad_s * abs(w_rad_s)


class RotorBank:
    """The four ESC + motor + propeller units of one vehicle; state = speeds and hold timers."""

    def __init__(self, params: PlantParams, speeds_rad_s: Sequence[float] = (0.0, 0.0, 0.0, 0.0)):
        if len(speeds_rad_s) != 4:
            raise ValueError(f"speeds_rad_s: expected 4 values, got {len(speeds_rad_s)}")
        self._w_max = params.max_speed_rad_s
        self._w_min = -self._w_max if params.reversible else 0.0
        self._deadband = params.esc_deadband_rad_s
        self._tau = params.time_constant_s
        self._hold_s = params.esc_zero_hold_s
        self._c_pos = params.thrust_coeff_pos_N_s2
        self._c_neg = params.thrust_coeff_neg_N_s2
        self._linear_w_max = params.max_speed_rad_s if params.thrust_model == "linear" else 0.0
        #: signed rotor speeds [rad/s], + = thrust along +b3
        self.speeds: list[float] = [min(max(float(w), self._w_min), self._w_max) for w in speeds_rad_s]
        #: remaining zero-crossing hold per rotor [s]; > 0 means resting at zero
        self.hold_left_s: list[float] = [0.0] * 4
        self._decay_dt = -1.0
        self._decay = 1.0

    def command(self, w_cmd_rad_s: Sequence[float]) -> list[float]:
        """What the ESC drives towards: clamped, one-way clamped, deadband applied."""
        out = []
        for w in w_cmd_rad_s:
            c = min(max(float(w), self._w_min), self._w_max)
            out.append(0.0 if abs(c) < self._deadband else c)
        return out

    def advance(self, target: Sequence[float], dt_s: float) -> None:
        """Advance every rotor by dt_s towards its conditioned command (from `command`)."""
        if dt_s != self._decay_dt:
            self._decay_dt = dt_s
            self._decay = math.exp(-dt_s / self._tau)
        a = self._decay
        ws, hold = self.speeds, self.hold_left_s
        for i in range(4):
            w, c = ws[i], target[i]
            if hold[i] == 0.0 and w * c >= 0.0:
                ws[i] = c + (w - c) * a
            else:
                ws[i], hold[i] = self._reversal(w, hold[i], c, dt_s)

    def _reversal(self, w: float, hold: float, c: float, dt_s: float) -> tuple[float, float]:
        """Exact piecewise solution over dt_s through stop, hold and spin-up."""
        t = dt_s
        if hold == 0.0:  # turning against the command: brake along the lag until w = 0
            t_stop = self._tau * math.log1p(abs(w) / abs(c))
            if t_stop >= t:
                return c + (w - c) * math.exp(-t / self._tau), 0.0
            t -= t_stop
            hold = self._hold_s
        if hold >= t:
            return 0.0, hold - t
        t -= hold
        return c * -math.expm1(-t / self._tau), 0.0

    def thrusts_N(self) -> tuple[float, float, float, float]:
        """h(w) of the four rotors at their current speeds (thrust_N, unrolled: hot path)."""
        cp, cn = self._c_pos, self._c_neg
        w0, w1, w2, w3 = self.speeds
        if self._linear_w_max > 0.0:
            cp, cn = cp * self._linear_w_max, cn * self._linear_w_max
            return (
                cp * w0 if w0 >= 0.0 else cn * w0,
                cp * w1 if w1 >= 0.0 else cn * w1,
                cp * w2 if w2 >= 0.0 else cn * w2,
                cp * w3 if w3 >= 0.0 else cn * w3,
            )
        return (
            cp * w0 * w0 if w0 >= 0.0 else -cn * w0 * w0,
            cp * w1 * w1 if w1 >= 0.0 else -cn * w1 * w1,
            cp * w2 * w2 if w2 >= 0.0 else -cn * w2 * w2,
            cp * w3 * w3 if w3 >= 0.0 else -cn * w3 * w3,
        )
