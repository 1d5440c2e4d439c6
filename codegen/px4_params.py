"""The PX4 parameters of the bdq_control module (BDQ_*): their defaults, from the config, and the
range PX4 may set at run time. codegen renders them into generated/module.yaml
(templates/module.yaml.j2 holds the descriptions), so the module built from a generated/ folder
declares that folder's config values as its defaults: nothing to keep in sync by hand.

Each float parameter's [min, max] is a run-time bound on top of the config's own validation
(codegen/config.py): BdqControl.cpp clamps a `param set` value to it (tests/test_px4_module.py
holds the two equal), and a config whose default falls outside it is refused here, naming the
config field.
"""

from __future__ import annotations

from dataclasses import dataclass

from codegen.config import ConfigError, ControllerConfig


@dataclass(frozen=True)
class Px4Param:
    name: str
    field: str  # the config field (section.field) or accessor the default comes from; "" = fixed
    min: float | str | None = None  # float parameters: the run-time range BdqControl.cpp clamps to (a str:
    #                                 the ControllerConfig method "name()" that derives it from the vehicle)
    max: float | None = None
    fixed: float | int | None = None  # the default when it is not the config's


#: in module.yaml order
PARAMS = (
    Px4Param("BDQ_ESO_EN", "", fixed=1),
    Px4Param("BDQ_ESO_BW", "eso.bandwidth_rad_s", 1.0, 100.0),
    Px4Param("BDQ_FESO_BW", "eso.force_bandwidth_rad_s", 0.0, 12.0),
    Px4Param("BDQ_FLIP_EN", "switching.enabled"),
    Px4Param("BDQ_FLIP_ACC", "eso_threshold_rad_s2()", 1.0, 1000.0),
    Px4Param("BDQ_FLIP_WFRAC", "switching.motor_speed_fraction", 0.1, 1.0),
    Px4Param("BDQ_FLIP_LOCK", "switching.lockout_s", "flip_lockout_min_s()", 10.0),
    Px4Param("BDQ_REVERSIBLE", "rotor.reversible"),
    Px4Param("BDQ_YAW_KP", "yaw.kp_1_s2", 0.0, 100.0),
    Px4Param("BDQ_YAW_KD", "yaw.kd_1_s", 0.0, 50.0),
    Px4Param("BDQ_ESC_FB", "", fixed=1),
    Px4Param("BDQ_ESC_TMO", "", 0.001, 1.0, fixed=0.02),
    Px4Param("BDQ_TAKEOVER", "", fixed=1),
)


def _value(cfg: ControllerConfig, field: str):
    if field.endswith("()"):
        return getattr(cfg, field[:-2])()
    section, name = field.split(".")
    return getattr(getattr(cfg, section), name)


def _yaml_number(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    return str(v) if isinstance(v, int) else repr(float(v))


def px4_params(cfg: ControllerConfig) -> dict[str, dict[str, str]]:
    """{name: {"default", "min", "max"}} as module.yaml writes them (min/max only for a range).
    Raises ConfigError when the config's default lies outside the run-time range."""
    out = {}
    for p in PARAMS:
        v = _value(cfg, p.field) if p.field else p.fixed
        assert v is not None, p.name  # a fixed parameter declares its default
        lo = _value(cfg, p.min) if isinstance(p.min, str) else p.min
        if lo is not None and p.max is not None and not lo <= float(v) <= p.max:
            raise ConfigError(
                f"{p.field or p.name}: {float(v):g} is outside [{lo:g}, {p.max:g}], the range of the "
                f"PX4 parameter {p.name} (codegen/px4_params.py)"
            )
        d = {"default": _yaml_number(v)}
        if lo is not None:
            d["min"], d["max"] = _yaml_number(lo), _yaml_number(p.max)
        out[p.name] = d
    return out


__all__ = ["PARAMS", "Px4Param", "px4_params"]
