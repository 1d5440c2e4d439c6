"""The cffi wrapper's declarations are read from the generated headers (sim/build_ffi.py): what a
header declares, the wrapper has; nothing is copied by hand."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cffi
import pytest

from sim import build_ffi

GEN = Path(__file__).resolve().parents[1] / "generated"


@pytest.mark.parametrize("precision", ["double", "float"])
def test_every_public_function_and_struct_of_the_headers_is_declared(precision):
    ffi = cffi.FFI()
    ffi.cdef(build_ffi.cdef(precision))
    assert ffi.sizeof("bdq_real") == (4 if precision == "float" else 8)
    text = "\n".join(p.read_text() for p in sorted(GEN.glob("bdq_*.h")))
    # every extern (non-inline) function prototype of the headers
    protos = set(re.findall(r"^(?:[a-z_]+\s+\**)+(bdq_\w+)\s*\(", text, re.M))
    protos -= set(re.findall(r"static inline \w+\s+\**(bdq_\w+)\s*\(", text))
    assert {"bdq_controller_step", "bdq_eso_update", "bdq_alloc", "bdq_qp_att_solve"} <= protos
    decl = build_ffi.cdef(precision)
    missing = sorted(n for n in protos if not re.search(rf"\b{n}\s*\(", decl))
    assert not missing
    out = ffi.typeof("bdq_output")
    assert [f for f, _ in out.fields][:2] == ["motor_cmd_rad_s", "u_request"]


def test_a_header_change_reaches_the_wrapper(tmp_path):
    """A new field, function and constant in a copy of generated/ appear in the declarations."""
    gen = tmp_path / "generated"
    shutil.copytree(GEN, gen)
    h = gen / "bdq_controller.h"
    s = h.read_text()
    s = s.replace("    uint32_t bad_input;", "    uint32_t bad_input;\n    bdq_real new_field_s;", 1)
    s = s.replace(
        "#endif /* BDQ_CONTROLLER_H */",
        "#define BDQ_NEW_CONSTANT (3u << 2)\nint bdq_new_function(const bdq_real x[3]);\n#endif /* BDQ_CONTROLLER_H */",
    )
    h.write_text(s)
    decl = build_ffi.cdef("double", gen)
    assert "bdq_new_function" in decl and "#define BDQ_NEW_CONSTANT ..." in decl
    ffi = cffi.FFI()
    ffi.cdef(decl)
    assert "new_field_s" in dict(ffi.typeof("bdq_output").fields)
    assert "new_field_s" not in build_ffi.cdef("double")  # the real headers are untouched


def test_float_constants_are_declared_as_reals_not_integers():
    decl = build_ffi.cdef("double")
    assert "#define BDQ_ATT_NZ ..." in decl and "#define BDQ_BAD_DT ..." in decl
    assert "#define BDQ_MASS_KG" not in decl and "#define BDQ_TICK_DT_S" not in decl
    assert "static const double BDQ_MASS_KG;" in decl and "static const double BDQ_TICK_DT_S;" in decl
    from codegen.config import load
    from sim.controller import Controller

    cfg = load()
    lib = Controller().lib  # the value is the C compiler's, not a parse of the header
    assert cfg.vehicle.mass_kg == lib.BDQ_MASS_KG and cfg.control.dt_s == lib.BDQ_TICK_DT_S
