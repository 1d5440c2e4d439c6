"""Parameters of the simulated world: plant, sensors, disturbances — frozen, validated dataclasses.

The plant starts as a copy of the vehicle the controller was generated for (`ControllerConfig`)
and may then differ from it (parameter mismatch) through the TOML `[sim.plant]` table or
`--set plant.<field>=VALUE`. Sources, in order of precedence (later wins):

1. dataclass defaults below, and for the plant the vehicle/rotor sections of the config,
2. the TOML document's `[sim]` table: `seed` and the sub-tables `[sim.plant]`, `[sim.sensors]`,
   `[sim.impact]`, `[sim.wind]` (any other `[sim.*]` table belongs to another module and is
   ignored here),
3. `apply_overrides(params, {"impact.mass_kg": "2", ...})`.

Every field is declared once with its kind, unit and range (codegen/schema.py, the schema the
controller's sections use too) and validated in `__post_init__`; an invalid one raises a
`ConfigError` (a `ValueError`) whose message starts with `section.field` (the key `--set`
uses), e.g. `plant.mass_kg: ...`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from codegen.config import GRAVITY_M_S2, ControllerConfig, RotorSpec, VehicleSpec
from codegen.schema import ConfigError, declared, flag, integer, like, markdown_table, num, parse_text, validate, vec

#: lead time of a thrown ball: it is created this long before it reaches the hit point
THROW_LEAD_S = 0.25


# ----------------------------------------------------------------------------- the specs
# Every field: kind, unit, range (codegen/schema.py, the one schema with the controller's
# sections); a field that holds a vehicle quantity is declared `like` the config's field.
@dataclass(frozen=True)
class PlantParams:
    """The simulated vehicle. Same physics conventions as `ControllerConfig`, own values.

    Rotor i (FLU position d_i, spin sign s_i = +1 for "ccw") gives thrust h_i = c± w_i|w_i|
    along +b3 and torque d_i x (h_i e_z) - s_i kappa h_i e_z, exactly the columns of
    `ControllerConfig.allocation_matrix()`.
    """

    SECTION: typing.ClassVar[str] = "plant"

    mass_kg: float = like(VehicleSpec, "mass_kg")
    inertia_kg_m2: tuple[tuple[float, ...], ...] = like(VehicleSpec, "inertia_kg_m2", lo=-math.inf, hi=math.inf)
    motor_positions_m: tuple[tuple[float, ...], ...] = like(VehicleSpec, "motor_positions_m", lo=-math.inf, hi=math.inf)
    motor_spin: tuple[str, ...] = like(VehicleSpec, "motor_spin")
    thrust_coeff_pos_N_s2: float = like(RotorSpec, "thrust_coeff_pos_N_s2")
    thrust_coeff_neg_N_s2: float = like(RotorSpec, "thrust_coeff_neg_N_s2")
    yaw_moment_per_thrust_m: float = like(RotorSpec, "yaw_moment_per_thrust_m", lo_open=False)
    max_speed_rad_s: float = like(RotorSpec, "max_speed_rad_s")
    reversible: bool = like(RotorSpec, "reversible")
    time_constant_s: float = like(
        RotorSpec, "time_constant_s", lo_open=True, default=0.03, doc="the motor lag (default: rotor.time_constant_s)"
    )
    esc_deadband_rad_s: float = num(
        "rad/s", 0.0, 1e5, default=50.0, doc="|command| below this → the ESC commands zero (< max_speed_rad_s)"
    )
    esc_zero_hold_s: float = num("s", 0.0, 1.0, default=0.02, doc="rest at zero before spinning up the other way")
    ground_z_m: float = num("m", -1e6, 1e6, default=0.0, doc="world height of the ground plane")
    ground_friction: float = num("", 0.0, 10.0, default=0.5, doc="Coulomb coefficient, landing point on the ground")
    crash_speed_m_s: float = num(
        "m/s", 0.0, 100.0, lo_open=True, default=1.0, doc="touchdown faster than this (downwards) is a crash"
    )
    crash_tilt_deg: float = num(
        "deg", 0.0, 180.0, lo_open=True, default=60.0, doc="touchdown tilted more than this is a crash"
    )
    max_substep_s: float = num("s", 0.0, 0.0005, lo_open=True, default=0.0005, doc="RK4 substep bound")
    contact_radius_m: float | None = num(
        "m", 0.0, 100.0, lo_open=True, default=None, none_ok=True, doc="radius of the hit-able disc (none: the arm)"
    )
    thrust_model: str = like(RotorSpec, "thrust_model", default="quadratic")

    def __post_init__(self) -> None:
        s = self.SECTION
        validate(self, s)
        J = np.array(self.inertia_kg_m2)
        if not np.allclose(J, J.T, rtol=0.0, atol=1e-12):
            raise ConfigError(f"{s}.inertia_kg_m2: must be symmetric")
        if np.min(np.linalg.eigvalsh(J)) <= 0.0:
            raise ConfigError(f"{s}.inertia_kg_m2: must be positive definite")
        if not self.esc_deadband_rad_s < self.max_speed_rad_s:
            raise ConfigError(
                f"{s}.esc_deadband_rad_s: {self.esc_deadband_rad_s!r} outside allowed range "
                f"[0.0, {self.max_speed_rad_s}) (below {s}.max_speed_rad_s)"
            )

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

    gyro_rate_hz: float = num("Hz", 0.0, 1e5, lo_open=True, default=500.0, doc="default: the attitude rate")
    gyro_noise_density_rad_s_sqrt_hz: float = num(
        "rad/s/√Hz", 0.0, 1e3, default=1e-3, doc="per-sample std = density × sqrt(rate)"
    )
    gyro_bias_std_rad_s: float = num("rad/s", 0.0, 1e3, default=0.005, doc="initial bias ~ N(0, std) per axis")
    gyro_bias_random_walk_rad_s2_sqrt_hz: float = num("rad/s²/√Hz", 0.0, 1e3, default=0.0, doc="0: constant bias")
    gyro_latency_s: float = num("s", 0.0, 1.0, default=0.0)
    gyro_range_rad_s: float = num(
        "rad/s", 0.0, 1e6, lo_open=True, default=34.9, doc="full scale (2000 deg/s): a faster rotation reads +-this"
    )
    mocap_rate_hz: float = num("Hz", 0.0, 1e5, lo_open=True, default=100.0)
    mocap_position_noise_m: float = num("m", 0.0, 1e3, default=5e-4)
    mocap_attitude_noise_rad: float = num("rad", 0.0, 1e3, default=2e-3, doc="std of a small body-frame rotation")
    mocap_latency_s: float = num("s", 0.0, 1.0, default=0.01)

    def __post_init__(self) -> None:
        validate(self, self.SECTION)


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

    mass_kg: float = num("kg", 0.0, 1000.0, lo_open=True, default=1.0)
    radius_m: float = num("m", 0.0, 10.0, lo_open=True, default=0.05)
    height_m: float = num("m", 0.0, 1000.0, lo_open=True, default=1.0, doc="drop height above the hit point")
    offset_m: float | None = num(
        "m", 0.0, 100.0, default=None, none_ok=True, doc="hit point from the centre (none: motor 1's arm)"
    )
    azimuth_deg: float | None = num(
        "deg", -360.0, 360.0, default=None, none_ok=True, doc="hit point direction about +z_b (none: motor 1's)"
    )
    restitution: float = num("", 0.0, 1.0, default=0.0, doc="0 when captured")
    capture: bool = flag(default=True, doc="the sphere stays on the frame after the first contact")
    t_s: float = num("s", 0.0, 1e6, default=1.0, doc="when the sphere passes the hit point")
    velocity_m_s: tuple[float, float, float] | None = vec(
        3, "m/s", default=None, none_ok=True, doc="thrown (world), none: dropped"
    )
    release_tilt_deg: float | None = num(
        "deg", 0.0, 180.0, default=None, none_ok=True, doc="none: released by contact mechanics"
    )
    friction_coeff: float = num("", 0.0, 10.0, default=0.5, doc="Coulomb coefficient between sphere and frame")

    def __post_init__(self) -> None:
        s = self.SECTION
        validate(self, s)
        if self.velocity_m_s is not None and math.hypot(*self.velocity_m_s) == 0.0:
            raise ConfigError(f"{s}.velocity_m_s: a thrown ball needs a non-zero velocity")
        if self.capture and self.restitution != 0.0:
            raise ConfigError(
                f"{s}.restitution: must be 0 when {s}.capture is true (a captured sphere does not bounce)"
            )
        if self.t_s < self.lead_s:
            raise ConfigError(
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

    speed_m_s: float = num("m/s", 0.0, 100.0, default=0.0)
    direction_deg: float = num("deg", -360.0, 360.0, default=0.0, doc="the way it blows to, from +x towards +y")
    gust_amplitude_m_s: float = num("m/s", 0.0, 100.0, default=0.0)
    gust_frequency_hz: float = num("Hz", 0.0, 1000.0, default=0.5)
    drag_coeff_N_s2_m2: float = num("N s²/m²", 0.0, 100.0, default=0.03, doc="c of F = c |u − v| (u − v)")

    def __post_init__(self) -> None:
        validate(self, self.SECTION)


@dataclass(frozen=True)
class SimParams:
    """[sim]: the run's own fields, and the tables [sim.plant], [sim.sensors], [sim.impact],
    [sim.wind]."""

    SECTION: typing.ClassVar[str] = "sim"

    plant: PlantParams
    sensors: SensorParams
    impact: ImpactParams
    wind: WindParams
    seed: int = integer(0, 2**63 - 1, default=0, doc="the run's random generator (`--set seed=N`)")
    altitude_m: float = num("m", 0.5, 1000.0, default=5.0, doc="where every scenario starts and holds")
    start_landed: bool | None = flag(
        default=None, none_ok=True, doc="start on the ground, motors stopped (none: the scenario decides)"
    )

    def __post_init__(self) -> None:
        validate(self, self.SECTION)


_SECTIONS: dict[str, type] = {"plant": PlantParams, "sensors": SensorParams, "impact": ImpactParams, "wind": WindParams}
#: the [sim] fields and tables in the README's field table order
SCHEMA_SECTIONS: tuple[tuple[str, type], ...] = (("sim", SimParams), *_SECTIONS.items())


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
        time_constant_s=max(r.time_constant_s, 1e-4),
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
def override_field(key: str) -> tuple[type, str, str]:
    """(class, section, field) of a `--set` key: `seed`, `sim.<field>` or `<section>.<field>`
    with section one of plant, sensors, impact, wind."""
    if key == "seed":
        return SimParams, "sim", "seed"
    section, _, field = key.partition(".")
    cls = SimParams if section == "sim" else _SECTIONS.get(section)
    names = [f.name for f, _ in declared(cls)] if cls is not None else []
    if cls is None or not field:
        raise ConfigError(
            f"{key}: unknown key (expected seed, sim.<field> or one of {', '.join(s + '.<field>' for s in _SECTIONS)})"
        )
    if field not in names:
        raise ConfigError(f"{key}: unknown field of {section} (known: {', '.join(names)})")
    return cls, section, field


def parse_override(key: str, text: str) -> Any:
    """The text of `--set key=text` as the field's kind (codegen/schema.py); the field's
    validation then checks the value."""
    cls, section, field = override_field(key)
    spec = next(s for f, s in declared(cls) if f.name == field)
    return parse_text(section, field, text, spec)


def apply_overrides(params: SimParams, overrides: Mapping[str, str]) -> SimParams:
    """`--set KEY=VALUE` pairs applied to params (keys: `override_field`). Values are text,
    converted to the field's kind (numbers, true/false, `none` for optional fields, TOML arrays
    for vectors/matrices)."""
    changes: dict[str, dict[str, Any]] = {}
    own: dict[str, Any] = {}
    for key, text in overrides.items():
        cls, section, field = override_field(key)
        value = parse_override(key, text)
        if cls is SimParams:
            own[field] = value
        else:
            changes.setdefault(section, {})[field] = value
    new = {s: dataclasses.replace(getattr(params, s), **c) for s, c in changes.items()}
    return dataclasses.replace(params, **own, **new)


# ----------------------------------------------------------------------------- the README's table
def field_table() -> str:
    """Every field of the one schema (the controller's sections, then [sim] and its tables) as
    the README's markdown table (`python -m sim.sim_config` prints it; tests/test_config.py
    holds README.md to it)."""
    from codegen.config import FLIP_LOCKOUT_TURN_FRACTION, SPEC_CLASSES
    from codegen.px4_params import PARAMS

    # the PX4 module's parameters clamp at run time, and codegen refuses a config value outside them
    notes = {}
    for p in PARAMS:
        if p.field and "." in p.field and p.max is not None:
            assert not isinstance(p.min, str) or p.min == "flip_lockout_min_s()", p.min  # the one derived bound
            turn = f"{100 * FLIP_LOCKOUT_TURN_FRACTION:g} %"
            lo = f"the flip's time to {turn} of its turn" if isinstance(p.min, str) else f"{p.min:g}"
            notes[p.field] = f"PX4 module: {p.name} in [{lo}, {p.max:g}], also at codegen"
    return markdown_table([*SPEC_CLASSES.items(), *SCHEMA_SECTIONS], {"plant": "[vehicle]/[rotor]"}, notes)


if __name__ == "__main__":
    print(field_table(), end="")
