"""Parameters of the simulated world: plant, sensors, disturbances — frozen, validated dataclasses.

The plant starts as a copy of the vehicle the controller was generated for (`ControllerConfig`)
and may then differ from it (parameter mismatch) through the TOML `[sim.plant]` table or
`--set plant.<field>=VALUE`. Sources, in order of precedence (later wins):

1. dataclass defaults below, and for the plant the vehicle/rotor sections of the config,
2. the TOML document's `[sim]` table: `seed` and the sub-tables `[sim.plant]`, `[sim.sensors]`,
   `[sim.impact]`, `[sim.wind]` (any other `[sim.*]` table belongs to another module and is
   ignored here),
3. `apply_overrides(params, {"impact.mass_kg": "2", ...})`.

Every field is validated in `__post_init__`; an invalid one raises `ValueError` whose message
starts with `section.field` (the key `--set` uses), e.g. `plant.mass_kg: ...`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from codegen.config import GRAVITY_M_S2, ControllerConfig

#: lead time of a thrown ball: it is created this long before it reaches the hit point
THROW_LEAD_S = 0.25


# ----------------------------------------------------------------------------- validators
def _num(
    sec: str,
    name: str,
    v: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{sec}.{name}: expected a number, got {v!r}")
    v = float(v)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        rng = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise ValueError(f"{sec}.{name}: {v!r} outside allowed range {rng}")
    return v


def _vec(sec: str, name: str, v: Any, n: int) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ValueError(f"{sec}.{name}: expected a list of {n} numbers, got {v!r}")
    return tuple(_num(sec, f"{name}[{i}]", x) for i, x in enumerate(v))


def _mat(sec: str, name: str, v: Any, rows: int, cols: int) -> tuple[tuple[float, ...], ...]:
    if not isinstance(v, (list, tuple)) or len(v) != rows:
        raise ValueError(f"{sec}.{name}: expected a {rows}x{cols} list of lists, got {v!r}")
    return tuple(_vec(sec, f"{name}[{i}]", r, cols) for i, r in enumerate(v))


def _bool(sec: str, name: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{sec}.{name}: expected true or false, got {v!r}")
    return v


def _set(obj: Any, name: str, value: Any) -> None:
    """Store a normalised value on a frozen dataclass (only from __post_init__)."""
    object.__setattr__(obj, name, value)


# ----------------------------------------------------------------------------- the specs
@dataclass(frozen=True)
class PlantParams:
    """The simulated vehicle. Same physics conventions as `ControllerConfig`, own values.

    Rotor i (FLU position d_i, spin sign s_i = +1 for "ccw") gives thrust h_i = c± w_i|w_i|
    along +b3 and torque d_i x (h_i e_z) - s_i kappa h_i e_z, exactly the columns of
    `ControllerConfig.allocation_matrix()`.
    """

    SECTION: typing.ClassVar[str] = "plant"

    mass_kg: float
    inertia_kg_m2: tuple[tuple[float, ...], ...]
    motor_positions_m: tuple[tuple[float, ...], ...]
    motor_spin: tuple[str, ...]
    thrust_coeff_pos_N_s2: float
    thrust_coeff_neg_N_s2: float
    yaw_moment_per_thrust_m: float
    max_speed_rad_s: float
    reversible: bool
    motor_time_constant_s: float = 0.03
    esc_deadband_rad_s: float = 50.0  # |command| below this -> the ESC commands zero
    esc_zero_hold_s: float = 0.02  # rest at zero before spinning up the other way
    ground_z_m: float = 0.0  # world height of the ground plane
    ground_friction: float = 0.5  # Coulomb coefficient between the landing point and the ground
    crash_speed_m_s: float = 1.0  # touchdown faster than this (downwards) is a crash
    crash_tilt_deg: float = 60.0  # touchdown tilted more than this is a crash
    max_substep_s: float = 0.0005  # RK4 substep bound
    contact_radius_m: float | None = None  # radius of the hit-able disc; None: the arm length
    thrust_model: str = "quadratic"  # "quadratic" c w|w|, or "linear" c w_max w (PX4 SIH)

    def __post_init__(self) -> None:
        s = self.SECTION
        _set(self, "mass_kg", _num(s, "mass_kg", self.mass_kg, 0.0, 1000.0, lo_open=True))
        inertia = _mat(s, "inertia_kg_m2", self.inertia_kg_m2, 3, 3)
        J = np.array(inertia)
        if not np.allclose(J, J.T, rtol=0.0, atol=1e-12):
            raise ValueError(f"{s}.inertia_kg_m2: must be symmetric")
        if np.min(np.linalg.eigvalsh(J)) <= 0.0:
            raise ValueError(f"{s}.inertia_kg_m2: must be positive definite")
        _set(self, "inertia_kg_m2", inertia)
        _set(self, "motor_positions_m", _mat(s, "motor_positions_m", self.motor_positions_m, 4, 3))
        spin = self.motor_spin
        if not isinstance(spin, (list, tuple)) or len(spin) != 4 or any(x not in ("ccw", "cw") for x in spin):
            raise ValueError(f'{s}.motor_spin: expected 4 entries of "ccw" or "cw", got {spin!r}')
        _set(self, "motor_spin", tuple(spin))
        for name in ("thrust_coeff_pos_N_s2", "thrust_coeff_neg_N_s2"):
            _set(self, name, _num(s, name, getattr(self, name), 0.0, 1.0, lo_open=True))
        _set(
            self, "yaw_moment_per_thrust_m", _num(s, "yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m, 0.0, 1.0)
        )
        _set(self, "max_speed_rad_s", _num(s, "max_speed_rad_s", self.max_speed_rad_s, 1.0, 1e5))
        _set(self, "reversible", _bool(s, "reversible", self.reversible))
        _set(
            self,
            "motor_time_constant_s",
            _num(s, "motor_time_constant_s", self.motor_time_constant_s, 0.0, 1.0, lo_open=True),
        )
        _set(
            self,
            "esc_deadband_rad_s",
            _num(s, "esc_deadband_rad_s", self.esc_deadband_rad_s, 0.0, self.max_speed_rad_s, hi_open=True),
        )
        _set(self, "esc_zero_hold_s", _num(s, "esc_zero_hold_s", self.esc_zero_hold_s, 0.0, 1.0))
        _set(self, "ground_z_m", _num(s, "ground_z_m", self.ground_z_m, -1e6, 1e6))
        _set(self, "ground_friction", _num(s, "ground_friction", self.ground_friction, 0.0, 10.0))
        _set(self, "crash_speed_m_s", _num(s, "crash_speed_m_s", self.crash_speed_m_s, 0.0, 100.0, lo_open=True))
        _set(self, "crash_tilt_deg", _num(s, "crash_tilt_deg", self.crash_tilt_deg, 0.0, 180.0, lo_open=True))
        _set(self, "max_substep_s", _num(s, "max_substep_s", self.max_substep_s, 0.0, 0.0005, lo_open=True))
        if self.thrust_model not in ("quadratic", "linear"):
            raise ValueError(f"{s}.thrust_model: {self.thrust_model!r} is not one of quadratic, linear")
        if self.contact_radius_m is not None:
            _set(self, "contact_radius_m", _num(s, "contact_radius_m", self.contact_radius_m, 0.0, 100.0, lo_open=True))

    @property
    def inertia(self) -> np.ndarray:
        return np.array(self.inertia_kg_m2)

    @property
    def spin_sign(self) -> np.ndarray:
        """+1 for a CCW propeller (its drag torque on the body is -z for positive speed)."""
        return np.array([1.0 if x == "ccw" else -1.0 for x in self.motor_spin])

    @property
    def arm_length_m(self) -> float:
        """Largest horizontal distance of a motor from the body origin."""
        return max(math.hypot(d[0], d[1]) for d in self.motor_positions_m)

    @property
    def disc_radius_m(self) -> float:
        return self.arm_length_m if self.contact_radius_m is None else self.contact_radius_m


@dataclass(frozen=True)
class SensorParams:
    """IMU gyro and motion capture. Noise is white Gaussian from the run's seeded generator."""

    SECTION: typing.ClassVar[str] = "sensors"

    gyro_rate_hz: float = 500.0  # default: the attitude rate
    gyro_noise_density_rad_s_sqrt_hz: float = 1e-3  # per-sample std = density * sqrt(rate)
    gyro_bias_std_rad_s: float = 0.005  # initial bias ~ N(0, std) per axis
    gyro_bias_random_walk_rad_s2_sqrt_hz: float = 0.0  # 0: constant bias
    gyro_latency_s: float = 0.0
    mocap_rate_hz: float = 100.0
    mocap_position_noise_m: float = 5e-4
    mocap_attitude_noise_rad: float = 2e-3  # std of a small body-frame rotation
    mocap_latency_s: float = 0.01

    def __post_init__(self) -> None:
        s = self.SECTION
        for name in ("gyro_rate_hz", "mocap_rate_hz"):
            _set(self, name, _num(s, name, getattr(self, name), 0.0, 1e5, lo_open=True))
        for name in (
            "gyro_noise_density_rad_s_sqrt_hz",
            "gyro_bias_std_rad_s",
            "gyro_bias_random_walk_rad_s2_sqrt_hz",
            "mocap_position_noise_m",
            "mocap_attitude_noise_rad",
        ):
            _set(self, name, _num(s, name, getattr(self, name), 0.0, 1e3))
        for name in ("gyro_latency_s", "mocap_latency_s"):
            _set(self, name, _num(s, name, getattr(self, name), 0.0, 1.0))


@dataclass(frozen=True)
class ImpactParams:
    """A sphere hitting the vehicle: dropped from rest, or thrown (velocity_m_s given).

    The hit point is in the body's rotor disc (z_b = 0) at `offset_m` from the centre in the
    direction `azimuth_deg` (about +z_b from +x_b); None takes motor 1's arm length / azimuth,
    i.e. the edge at motor 1. The sphere's centre is aimed to pass through the hit point at
    `t_s` (the surfaces touch radius_m / speed earlier) with velocity `velocity_m_s` (world)
    or, for a drop, (0, 0, -sqrt(2 g height_m)): it is released at rest height_m above the
    hit point at t_s - sqrt(2 height_m / g). A thrown ball is created THROW_LEAD_S before t_s
    on the ballistic arc that reaches the hit point with that velocity.
    capture: after the first contact the sphere stays attached (perfectly plastic contact,
    restitution must then be 0); otherwise it bounces with `restitution`. A captured sphere
    rests on the frame (it does not roll: a bean-bag-like sphere) held by contact forces: it lets
    go (no impulse) when the contact normal force the frame must exert to carry it is <= 0 or
    the tangential force needed exceeds friction_coeff times it (Coulomb cone), e.g. once the
    frame tilts past atan(friction_coeff) while hovering. release_tilt_deg (a number) restores
    the old rule instead: it lets go once the frame tilts more than that from upright (180: never).
    """

    SECTION: typing.ClassVar[str] = "impact"

    mass_kg: float = 1.0
    radius_m: float = 0.05
    height_m: float = 1.0
    offset_m: float | None = None
    azimuth_deg: float | None = None
    restitution: float = 0.0
    capture: bool = True
    t_s: float = 1.0
    velocity_m_s: tuple[float, float, float] | None = None
    release_tilt_deg: float | None = None  # None: release by contact mechanics (see above)
    friction_coeff: float = 0.5  # Coulomb coefficient between sphere and frame

    def __post_init__(self) -> None:
        s = self.SECTION
        _set(self, "mass_kg", _num(s, "mass_kg", self.mass_kg, 0.0, 1000.0, lo_open=True))
        _set(self, "radius_m", _num(s, "radius_m", self.radius_m, 0.0, 10.0, lo_open=True))
        _set(self, "height_m", _num(s, "height_m", self.height_m, 0.0, 1000.0, lo_open=True))
        if self.offset_m is not None:
            _set(self, "offset_m", _num(s, "offset_m", self.offset_m, 0.0, 100.0))
        if self.azimuth_deg is not None:
            _set(self, "azimuth_deg", _num(s, "azimuth_deg", self.azimuth_deg, -360.0, 360.0))
        _set(self, "restitution", _num(s, "restitution", self.restitution, 0.0, 1.0))
        _set(self, "capture", _bool(s, "capture", self.capture))
        _set(self, "t_s", _num(s, "t_s", self.t_s, 0.0, 1e6))
        if self.release_tilt_deg is not None:
            _set(self, "release_tilt_deg", _num(s, "release_tilt_deg", self.release_tilt_deg, 0.0, 180.0))
        _set(self, "friction_coeff", _num(s, "friction_coeff", self.friction_coeff, 0.0, 10.0))
        if self.velocity_m_s is not None:
            v = _vec(s, "velocity_m_s", self.velocity_m_s, 3)
            if math.hypot(*v) == 0.0:
                raise ValueError(f"{s}.velocity_m_s: a thrown ball needs a non-zero velocity")
            _set(self, "velocity_m_s", v)
        if self.capture and self.restitution != 0.0:
            raise ValueError(f"{s}.restitution: must be 0 when {s}.capture is true (a captured sphere does not bounce)")
        if self.t_s < self.lead_s:
            raise ValueError(
                f"{s}.t_s: {self.t_s} is before the ball could be released: it needs "
                f"{self.lead_s:.4f} s of flight (height_m / thrown lead)"
            )

    @property
    def lead_s(self) -> float:
        """Flight time from release to the hit point."""
        if self.velocity_m_s is not None:
            return THROW_LEAD_S
        return math.sqrt(2.0 * self.height_m / GRAVITY_M_S2)

    @property
    def hit_velocity_m_s(self) -> tuple[float, float, float]:
        if self.velocity_m_s is not None:
            return self.velocity_m_s
        return (0.0, 0.0, -math.sqrt(2.0 * GRAVITY_M_S2 * self.height_m))

    def hit_point_body_m(self, plant: PlantParams) -> tuple[float, float, float]:
        d1 = plant.motor_positions_m[0]
        r = math.hypot(d1[0], d1[1]) if self.offset_m is None else self.offset_m
        az = math.atan2(d1[1], d1[0]) if self.azimuth_deg is None else math.radians(self.azimuth_deg)
        return (r * math.cos(az), r * math.sin(az), 0.0)


@dataclass(frozen=True)
class WindParams:
    """Horizontal wind u(t) = (speed + gust_amplitude sin(2 pi gust_frequency t)) * direction.

    direction_deg: the way the wind blows TO, in the world x-y plane from +x (east) towards +y
    (north). The vehicle feels the quadratic drag F = c |u - v| (u - v) at its centre of mass,
    c = drag_coeff_N_s2_m2 (= rho C_d A / 2, lumped).
    """

    SECTION: typing.ClassVar[str] = "wind"

    speed_m_s: float = 0.0
    direction_deg: float = 0.0
    gust_amplitude_m_s: float = 0.0
    gust_frequency_hz: float = 0.5
    drag_coeff_N_s2_m2: float = 0.03

    def __post_init__(self) -> None:
        s = self.SECTION
        _set(self, "speed_m_s", _num(s, "speed_m_s", self.speed_m_s, 0.0, 100.0))
        _set(self, "direction_deg", _num(s, "direction_deg", self.direction_deg, -360.0, 360.0))
        _set(self, "gust_amplitude_m_s", _num(s, "gust_amplitude_m_s", self.gust_amplitude_m_s, 0.0, 100.0))
        _set(self, "gust_frequency_hz", _num(s, "gust_frequency_hz", self.gust_frequency_hz, 0.0, 1000.0))
        _set(self, "drag_coeff_N_s2_m2", _num(s, "drag_coeff_N_s2_m2", self.drag_coeff_N_s2_m2, 0.0, 100.0))


@dataclass(frozen=True)
class SimParams:
    plant: PlantParams
    sensors: SensorParams
    impact: ImpactParams
    wind: WindParams
    seed: int = 0
    altitude_m: float = 5.0  # [sim] altitude_m: where every scenario starts and holds
    #: [sim] start_landed: start on the ground, motors stopped (None: the scenario decides)
    start_landed: bool | None = None

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed!r}")
        if self.start_landed is not None and not isinstance(self.start_landed, bool):
            raise ValueError(f"sim.start_landed: expected true or false, got {self.start_landed!r}")
        _set(self, "altitude_m", _num("sim", "altitude_m", self.altitude_m, 0.5, 1000.0))


_SECTIONS: dict[str, type] = {"plant": PlantParams, "sensors": SensorParams, "impact": ImpactParams, "wind": WindParams}


# ----------------------------------------------------------------------------- loading
def plant_params_from_config(cfg: ControllerConfig, **overrides: Any) -> PlantParams:
    """The plant equal to the controller's model (then `overrides` applied, validated)."""
    v, r = cfg.vehicle, cfg.rotor
    base = dict(
        mass_kg=v.mass_kg,
        inertia_kg_m2=v.inertia_kg_m2,
        motor_positions_m=v.motor_positions_m,
        motor_spin=v.motor_spin,
        thrust_coeff_pos_N_s2=r.thrust_coeff_pos_N_s2,
        thrust_coeff_neg_N_s2=r.thrust_coeff_neg_N_s2,
        yaw_moment_per_thrust_m=r.yaw_moment_per_thrust_m,
        max_speed_rad_s=r.max_speed_rad_s,
        reversible=r.reversible,
        motor_time_constant_s=max(r.time_constant_s, 1e-4),
        thrust_model=r.thrust_model,
    )
    base.update(overrides)
    return PlantParams(**base)


def _table(sim: dict, name: str) -> dict:
    t = sim.get(name, {})
    if not isinstance(t, dict):
        raise ValueError(f"sim.{name}: expected a table [sim.{name}]")
    cls = _SECTIONS[name]
    known = {f.name for f in dataclasses.fields(cls)}
    for key in t:
        if key not in known:
            raise ValueError(f"{name}.{key}: unknown field in [sim.{name}] (known: {', '.join(sorted(known))})")
    return t


def load_sim_params(cfg: ControllerConfig, doc: Mapping[str, Any]) -> SimParams:
    """SimParams from the vehicle config and the raw TOML document (`codegen.config.load_document`)."""
    sim = doc.get("sim", {})
    if not isinstance(sim, dict):
        raise ValueError("sim: expected a table [sim]")
    sensors = {"gyro_rate_hz": cfg.control.attitude_rate_hz, **_table(sim, "sensors")}
    return SimParams(
        plant=plant_params_from_config(cfg, **_table(sim, "plant")),
        sensors=SensorParams(**sensors),
        impact=ImpactParams(**_table(sim, "impact")),
        wind=WindParams(**_table(sim, "wind")),
        seed=sim.get("seed", 0),
        altitude_m=sim.get("altitude_m", SimParams.altitude_m),
        start_landed=sim.get("start_landed"),
    )


# ----------------------------------------------------------------------------- --set overrides
def _parse(key: str, hint: Any, text: str) -> Any:
    """Convert the text of `--set key=text` to the type the field declares."""
    args = typing.get_args(hint)
    if type(None) in args:  # Optional[X]
        if text.strip().lower() == "none":
            return None
        hint = next(a for a in args if a is not type(None))
    origin = typing.get_origin(hint) or hint
    try:
        if origin is bool:
            low = text.strip().lower()
            if low not in ("true", "false", "1", "0"):
                raise ValueError
            return low in ("true", "1")
        if origin is float:
            return float(text)
        if origin is int:
            return int(text)
        if origin is tuple:
            value = tomllib.loads(f"v = {text}")["v"]
            if not isinstance(value, list):
                raise ValueError
            return _to_tuple(value)
    except (ValueError, tomllib.TOMLDecodeError):
        kind = {
            bool: "true or false",
            float: "a number",
            int: "an integer",
            tuple: "a TOML array such as [1.0, 2.0, 3.0]",
        }[origin]
        raise ValueError(f"{key}: cannot read {text!r} as {kind}") from None
    raise TypeError(f"{key}: field type {hint} has no --set conversion")  # a programming error


def _to_tuple(v: Any) -> Any:
    return tuple(_to_tuple(x) for x in v) if isinstance(v, list) else v


def apply_overrides(params: SimParams, overrides: Mapping[str, str]) -> SimParams:
    """`--set KEY=VALUE` pairs applied to params: keys `seed`, `sim.altitude_m`, `sim.start_landed` or
    `<section>.<field>` with section one of plant, sensors, impact, wind. Values are text, converted to the field's type
    (numbers, true/false, `none` for optional fields, TOML arrays for vectors/matrices)."""
    changes: dict[str, dict[str, Any]] = {}
    seed, altitude, landed = params.seed, params.altitude_m, params.start_landed
    for key, text in overrides.items():
        if key == "seed":
            seed = _parse(key, int, text)
            continue
        if key == "sim.altitude_m":
            altitude = _parse(key, float, text)
            continue
        if key == "sim.start_landed":
            landed = _parse(key, bool, text)
            continue
        section, _, field = key.partition(".")
        if section not in _SECTIONS or not field:
            raise ValueError(
                f"{key}: unknown key (expected seed, sim.altitude_m, sim.start_landed or one of "
                f"{', '.join(s + '.<field>' for s in _SECTIONS)})"
            )
        cls = _SECTIONS[section]
        hints = typing.get_type_hints(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        if field not in names:
            raise ValueError(f"{key}: unknown field of {section} (known: {', '.join(names)})")
        changes.setdefault(section, {})[field] = _parse(key, hints[field], text)
    new = {s: dataclasses.replace(getattr(params, s), **c) for s, c in changes.items()}
    return dataclasses.replace(params, seed=seed, altitude_m=altitude, start_landed=landed, **new)
