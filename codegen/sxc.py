"""Print a CasADi SX Function as a C99 function body in the project's conventions.

CasADi's own code generator emits `casadi_real` buffers, unused work arguments and double
literals (which break -Wdouble-promotion in float builds). The algorithm is CasADi's (its
SX instruction list after common-subexpression elimination); only the printing is ours:
`bdq_real` registers, literals as BDQ_R(...) (exact: shortest round-trip repr), outputs
written dense and row-major, every output entry written (structural zeros included).
"""

from __future__ import annotations

import math

import casadi as ca

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_UNARY_FN = {ca.OP_SQRT: "bdq_sqrt", ca.OP_SIN: "bdq_sin", ca.OP_COS: "bdq_cos", ca.OP_FABS: "bdq_fabs"}


def c_literal(x: float) -> str:
    """An exact C literal of bdq_real type for a finite float."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot print non-finite constant {x!r} as C")
    if x == 0.0:
        return "BDQ_R(0.0)"
    s = repr(abs(x))
    if "e" not in s and "." not in s:
        s += ".0"
    if "e" in s and "." not in s.split("e")[0]:
        m, e = s.split("e")
        s = f"{m}.0e{e}"
    return f"(-BDQ_R({s}))" if x < 0 else f"BDQ_R({s})"


def emit_function(
    f: ca.Function,
    c_name: str,
    arg_names: list[str] | None = None,
    res_names: list[str] | None = None,
    *,
    public: bool = False,
    work_arg: bool = False,
) -> str:
    """A `void c_name(const bdq_real in[..]..., bdq_real out[..]...)` definition (static unless public);
    work_arg: the work vector is a last argument `bdq_real w[sz_w]` (caller-owned) instead of the stack."""
    if not f.is_a("SXFunction"):
        raise TypeError(f"{f.name()}: expected an SX function")
    arg_names = arg_names or [f.name_in(i) for i in range(f.n_in())]
    res_names = res_names or [f.name_out(i) for i in range(f.n_out())]
    params = [f"const bdq_real {n}[{f.numel_in(i)}]" for i, n in enumerate(arg_names)]
    params += [f"bdq_real {n}[{f.numel_out(i)}]" for i, n in enumerate(res_names)]
    # nonzero index -> dense row-major index, per output
    out_map = []
    for i in range(f.n_out()):
        sp = f.sparsity_out(i)
        rows, cols = sp.get_triplet()
        out_map.append([r * sp.size2() + c for r, c in zip(rows, cols, strict=True)])
    in_map = []
    for i in range(f.n_in()):
        sp = f.sparsity_in(i)
        if not sp.is_dense():
            raise ValueError(f"{f.name()}: input {i} must be dense")
        rows, cols = sp.get_triplet()
        in_map.append([r * sp.size2() + c for r, c in zip(rows, cols, strict=True)])  # column vectors: identity

    nw = f.sz_w()
    if work_arg:
        params.append(f"bdq_real w[{max(nw, 1)}]")
    lines = [f"{'' if public else 'static '}void {c_name}({', '.join(params)})", "{"]
    if not work_arg:
        lines.append(f"    bdq_real w[{max(nw, 1)}];")
    used = {f.instruction_input(k)[0] for k in range(f.n_instructions()) if f.instruction_id(k) == ca.OP_INPUT}
    for i, n in enumerate(arg_names):
        if i not in used:
            lines.append(f"    (void){n};")
    for i, n in enumerate(res_names):
        if len(out_map[i]) < f.numel_out(i):
            lines.append(f"    {{ int k; for (k = 0; k < {f.numel_out(i)}; ++k) {n}[k] = BDQ_R(0.0); }}")
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        outs = f.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"    w[{outs[0]}] = {arg_names[ins[0]]}[{in_map[ins[0]][ins[1]]}];")
        elif op == ca.OP_OUTPUT:
            lines.append(f"    {res_names[outs[0]]}[{out_map[outs[0]][outs[1]]}] = w[{ins[0]}];")
        elif op == ca.OP_CONST:
            lines.append(f"    w[{outs[0]}] = {c_literal(f.instruction_constant(k))};")
        elif op in _BINARY:
            lines.append(f"    w[{outs[0]}] = w[{ins[0]}] {_BINARY[op]} w[{ins[1]}];")
        elif op == ca.OP_NEG:
            lines.append(f"    w[{outs[0]}] = -w[{ins[0]}];")
        elif op == ca.OP_SQ:
            lines.append(f"    w[{outs[0]}] = w[{ins[0]}] * w[{ins[0]}];")
        elif op == ca.OP_TWICE:
            lines.append(f"    w[{outs[0]}] = w[{ins[0]}] + w[{ins[0]}];")
        elif op == ca.OP_INV:
            lines.append(f"    w[{outs[0]}] = BDQ_R(1.0) / w[{ins[0]}];")
        elif op == ca.OP_ASSIGN:
            lines.append(f"    w[{outs[0]}] = w[{ins[0]}];")
        elif op in _UNARY_FN:
            lines.append(f"    w[{outs[0]}] = {_UNARY_FN[op]}(w[{ins[0]}]);")
        else:
            raise ValueError(f"{f.name()}: SX operation {op} has no C printing here; add it to sxc.py")
    if nw == 0:
        lines.append("    (void)w;")
    lines.append("}")
    return "\n".join(lines) + "\n"


def prototype(f: ca.Function, c_name: str, *, work_arg: bool = False) -> str:
    """The declaration matching emit_function(..., public=True, work_arg=...)."""
    params = [f"const bdq_real {f.name_in(i)}[{f.numel_in(i)}]" for i in range(f.n_in())]
    params += [f"bdq_real {f.name_out(i)}[{f.numel_out(i)}]" for i in range(f.n_out())]
    if work_arg:
        params.append(f"bdq_real w[{max(f.sz_w(), 1)}]")
    return f"void {c_name}({', '.join(params)});"
