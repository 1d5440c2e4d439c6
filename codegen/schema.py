"""The one config schema: every field of the controller's sections (codegen/config.py) and of the
simulation's `[sim]` tables (sim/sim_config.py) is declared once, as a dataclass field whose
metadata holds its kind, unit and allowed range:

    mass_kg: float = num("kg", 0.0, 1000.0, lo_open=True)
    horizon: int = integer(1, 50)
    q_b3: tuple = vec(3, "", 0.0, 1e9)

`read()` checks and normalises one value against its declaration (the TOML reader, the
simulation's `__post_init__` and `--set` all go through it), `read_section()` reads a TOML
table into its dataclass (unknown and missing fields named), `parse_text()` converts the text of
`--set key=VALUE`, `markdown_table()` is the README's field table (tests/test_config.py holds the
README to it). An error is a ConfigError (a ValueError) whose message starts with
`section.field` and, for a range, says the range.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import MISSING, dataclass
from typing import Any

KINDS = ("num", "int", "bool", "vec", "mat", "choice", "choices")


class ConfigError(ValueError):
    """A configuration field is missing, of the wrong type or out of range."""


@dataclass(frozen=True)
class Spec:
    """What a field may hold. num/vec/mat: finite numbers in the range (each element); int: an
    integer in [lo, hi]; bool; choice: one of `options`; choices: a list of `shape[0]` of them.
    none_ok: the field may be None (absent: a rule of the model applies, see its doc)."""

    kind: str
    unit: str = ""  # SI; "" = dimensionless or not a quantity
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    shape: tuple[int, ...] = ()
    options: tuple[str, ...] = ()
    why: str = ""  # said after an integer out of range
    none_ok: bool = False
    doc: str = ""

    def range_text(self) -> str:
        if self.kind in ("bool", "choice", "choices"):
            return ""
        if self.kind == "int":
            return f"[{int(self.lo)}, {int(self.hi)}]"
        if math.isinf(self.lo) and math.isinf(self.hi):
            return "finite"
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"


def _field(spec: Spec, default: Any) -> Any:
    meta = {"schema": spec}
    if isinstance(default, (list, dict, set)):
        raise TypeError("a schema default must be immutable (a tuple)")
    return dataclasses.field(default=default, metadata=meta)


def num(
    unit: str,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    default: Any = MISSING,
    none_ok: bool = False,
    doc: str = "",
) -> Any:
    return _field(Spec("num", unit, lo, hi, lo_open, hi_open, none_ok=none_ok, doc=doc), default)


def integer(lo: int, hi: int, *, unit: str = "", why: str = "", default: Any = MISSING, doc: str = "") -> Any:
    return _field(Spec("int", unit, lo, hi, why=why, doc=doc), default)


def flag(*, default: Any = MISSING, none_ok: bool = False, doc: str = "") -> Any:
    return _field(Spec("bool", none_ok=none_ok, doc=doc), default)


def vec(
    n: int,
    unit: str,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    default: Any = MISSING,
    none_ok: bool = False,
    doc: str = "",
) -> Any:
    return _field(Spec("vec", unit, lo, hi, lo_open, shape=(n,), none_ok=none_ok, doc=doc), default)


def mat(
    rows: int, cols: int, unit: str, lo: float = -math.inf, hi: float = math.inf, *, default=MISSING, doc: str = ""
) -> Any:
    return _field(Spec("mat", unit, lo, hi, shape=(rows, cols), doc=doc), default)


def choice(options: tuple[str, ...], *, default: Any = MISSING, doc: str = "") -> Any:
    return _field(Spec("choice", options=tuple(options), doc=doc), default)


def choices(n: int, options: tuple[str, ...], *, default: Any = MISSING, doc: str = "") -> Any:
    return _field(Spec("choices", shape=(n,), options=tuple(options), doc=doc), default)


def like(cls: type, name: str, *, default: Any = MISSING, **changes: Any) -> Any:
    """The declaration of `cls.name` for a field that holds the same quantity elsewhere (the
    simulated plant's copy of a vehicle field), with `changes` to its Spec."""
    spec = spec_of(next(f for f in dataclasses.fields(cls) if f.name == name))
    assert spec is not None, (cls, name)
    return _field(dataclasses.replace(spec, **changes), default)


def spec_of(f: dataclasses.Field) -> Spec | None:
    return f.metadata.get("schema")


def declared(cls: type) -> list[tuple[dataclasses.Field, Spec]]:
    """The schema fields of a dataclass, in declaration order."""
    return [(f, s) for f in dataclasses.fields(cls) if (s := spec_of(f)) is not None]


# ----------------------------------------------------------------------------- checking one value
def _number(section: str, name: str, v: Any, s: Spec) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{section}.{name}: expected a number, got {v!r}")
    v = float(v)
    ok = math.isfinite(v) and (v > s.lo if s.lo_open else v >= s.lo) and (v < s.hi if s.hi_open else v <= s.hi)
    if not ok:
        rng = f"{'(' if s.lo_open else '['}{s.lo}, {s.hi}{')' if s.hi_open else ']'}"
        raise ConfigError(f"{section}.{name}: {v!r} outside allowed range {rng}")
    return v


def read(section: str, name: str, v: Any, s: Spec) -> Any:
    """`v` checked against `s` and normalised (floats as float, vectors and matrices as tuples)."""
    if v is None and s.none_ok:
        return None
    if s.kind == "num":
        return _number(section, name, v, s)
    if s.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{section}.{name}: expected an integer, got {v!r}")
        if not s.lo <= v <= s.hi:
            raise ConfigError(
                f"{section}.{name}: {v} outside allowed range [{int(s.lo)}, {int(s.hi)}]"
                + (f" ({s.why})" if s.why else "")
            )
        return v
    if s.kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{section}.{name}: expected true or false, got {v!r}")
        return v
    if s.kind == "vec":
        (n,) = s.shape
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise ConfigError(f"{section}.{name}: expected a list of {n} numbers, got {v!r}")
        return tuple(_number(section, f"{name}[{i}]", x, s) for i, x in enumerate(v))
    if s.kind == "mat":
        rows, cols = s.shape
        if (
            not isinstance(v, (list, tuple))
            or len(v) != rows
            or any(not isinstance(r, (list, tuple)) or len(r) != cols for r in v)
        ):
            raise ConfigError(f"{section}.{name}: expected a {rows}x{cols} list of lists, got {v!r}")
        return tuple(
            tuple(_number(section, f"{name}[{i}][{j}]", x, s) for j, x in enumerate(r)) for i, r in enumerate(v)
        )
    if s.kind == "choice":
        if v not in s.options:
            raise ConfigError(f"{section}.{name}: {v!r} is not one of {', '.join(s.options)}")
        return v
    if s.kind == "choices":
        (n,) = s.shape
        if not isinstance(v, (list, tuple)) or len(v) != n or any(x not in s.options for x in v):
            alts = " or ".join(f'"{o}"' for o in s.options)
            raise ConfigError(f"{section}.{name}: expected {n} entries of {alts}, got {v!r}")
        return tuple(v)
    raise AssertionError(f"{section}.{name}: unknown kind {s.kind!r}")  # a declaration error


def read_section(cls: type, section: str, table: dict) -> Any:
    """A TOML table as `cls`: unknown fields and missing required ones named; every present
    field read(); absent optional ones take their default."""
    known = [f.name for f, _ in declared(cls)]
    extra = sorted(set(table) - set(known))
    if extra:
        raise ConfigError(f"{section}.{extra[0]}: unknown field (known: {', '.join(sorted(known))})")
    kw = {}
    for f, s in declared(cls):
        if f.name in table:
            kw[f.name] = read(section, f.name, table[f.name], s)
        elif f.default is MISSING:
            raise ConfigError(f"{section}.{f.name}: missing")
    return cls(**kw)


def validate(obj: Any, section: str) -> None:
    """Check (and normalise, in place) every schema field of a frozen dataclass instance: for
    the simulation's parameter classes, from __post_init__."""
    for f, s in declared(type(obj)):
        object.__setattr__(obj, f.name, read(section, f.name, getattr(obj, f.name), s))


def parse_text(section: str, name: str, text: str, s: Spec) -> Any:
    """The text of `--set section.name=text` as the field's kind (read() then checks it):
    numbers, true/false (or 1/0), `none` where the field may be None, a choice as it is, TOML
    arrays for vectors and matrices."""
    key = f"{section}.{name}"
    if s.none_ok and text.strip().lower() == "none":
        return None
    try:
        if s.kind == "bool":
            low = text.strip().lower()
            if low not in ("true", "false", "1", "0"):
                raise ValueError
            return low in ("true", "1")
        if s.kind == "num":
            return float(text)
        if s.kind == "int":
            return int(text)
        if s.kind in ("choice",):
            return text.strip()
        value = tomllib.loads(f"v = {text}")["v"]
        if not isinstance(value, list):
            raise ValueError
        return _to_tuple(value)
    except (ValueError, tomllib.TOMLDecodeError):
        kind = {
            "bool": "true or false",
            "num": "a number",
            "int": "an integer",
        }.get(s.kind, "a TOML array such as [1.0, 2.0, 3.0]")
        raise ConfigError(f"{key}: cannot read {text!r} as {kind}") from None


def _to_tuple(v: Any) -> Any:
    return tuple(_to_tuple(x) for x in v) if isinstance(v, list) else v


# ----------------------------------------------------------------------------- the README's table
def _default_text(f: dataclasses.Field, required: str) -> str:
    if f.default is MISSING:
        return required
    d = f.default
    if d is None:
        return "none"
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return f'"{d}"'
    if isinstance(d, tuple):
        return "[" + ", ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in d) + "]"
    return f"{d:g}" if isinstance(d, float) else str(d)


def markdown_table(
    sections: list[tuple[str, type]], required: dict[str, str] | None = None, notes: dict[str, str] | None = None
) -> str:
    """| field | unit | range | default | meaning | for (section, dataclass) pairs; a field
    without a default reads "required", or `required[section]`; notes["section.field"] is
    appended to its meaning."""
    rows = ["| field | unit | range | default | meaning |", "|---|---|---|---|---|"]
    for section, cls in sections:
        for f, s in declared(cls):
            rng = s.range_text() or (", ".join(f'"{o}"' for o in s.options) if s.options else "")
            if s.kind in ("vec", "mat"):
                rng = f"{'×'.join(map(str, s.shape))} " + ("finite" if rng == "finite" else f"in {rng}")
            elif s.kind == "choices":
                rng = f"{s.shape[0]} × {rng}"
            note = (notes or {}).get(f"{section}.{f.name}")
            doc = (s.doc + (f" ({note})" if note else "")).replace("|", "\\|")
            default = _default_text(f, (required or {}).get(section, "required"))
            rows.append(f"| `{section}.{f.name}` | {s.unit or '–'} | {rng or '–'} | {default} | {doc} |")
    return "\n".join(rows) + "\n"


__all__ = [
    "ConfigError",
    "Spec",
    "choice",
    "choices",
    "declared",
    "flag",
    "integer",
    "like",
    "markdown_table",
    "mat",
    "num",
    "parse_text",
    "read",
    "read_section",
    "spec_of",
    "validate",
    "vec",
]
