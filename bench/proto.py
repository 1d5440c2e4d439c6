"""A prototype variant of OUR solver, measured beside the generated one in the same run (nothing
here changes generated/ or codegen/; the variant is derived from the generated C by one edit).

The variant flips the order of the free-index list, and so of the Cholesky of the free block.
The solver refactorises each iteration from the first position of that list whose index changed;
in an MPC the bounds that switch are mostly those of the early stages (u_0, u_1 saturate first).
In the natural order (first variable first) they sit at the start of the factor and nearly all of
it is redone; in the reversed order (last variable first) they sit at its end and only the tail is.
Same algorithm, same iterates in exact arithmetic (different rounding).

generated/ used the natural order until commit c184d33 adopted the reversed one on this
benchmark's evidence; since then the prototype is the natural order (``bdq_fwd``), kept so that
every run shows what the change is worth. On older generated code it is ``bdq_rev``.
"""
from __future__ import annotations

import re
from pathlib import Path

from .peers import CACHE, _lock
from .variants import Variant, _hash

_HEAD = (r"(static int bdq_qp_(att|pos)_free_list\([^)]*\)\n\{\n    int i, nf = 0, na = 0, same = -1;\n    )")
_FWD = re.compile(_HEAD + r"for \(i = 0; i < (\d+); \+\+i\) \{")
_REV = re.compile(_HEAD + r"for \(i = (\d+) - 1; i >= 0; --i\) \{")


def generated_order(v: Variant) -> str:
    """'forward' or 'reversed': the free-list order of the variant's generated bdq_qp.c."""
    src = (v.gen_dir / "bdq_qp.c").read_text()
    if len(_REV.findall(src)) == 2:
        return "reversed"
    if len(_FWD.findall(src)) == 2:
        return "forward"
    raise RuntimeError(f"prototype: cannot find the two free-list loops in {v.gen_dir / 'bdq_qp.c'}")


def proto_name(v: Variant) -> str:
    return "bdq_fwd" if generated_order(v) == "reversed" else "bdq_rev"


def proto_source(v: Variant) -> tuple[str, Path]:
    """(name, path) of the variant with the other free-list order."""
    src = (v.gen_dir / "bdq_qp.c").read_text()
    if generated_order(v) == "reversed":
        name = "bdq_fwd"
        new = _REV.sub(lambda m: f"{m.group(1)}for (i = 0; i < {m.group(3)}; ++i) {{  /* bench prototype: natural order */",
                       src)
        what = "natural (first variable first)"
    else:
        name = "bdq_rev"
        new = _FWD.sub(lambda m: f"{m.group(1)}for (i = {m.group(3)} - 1; i >= 0; --i) {{  /* bench prototype: reversed */",
                       src)
        what = "reversed (last variable first)"
    new = (f"/* bench/proto.py: generated bdq_qp.c with the free list (Cholesky order) {what}. "
           "Benchmark prototype, not for flight. */\n" + new)
    out = CACHE / "proto" / f"{name}-{_hash(src)}" / "bdq_qp.c"
    with _lock(f"proto-{out.parent.name}"):
        if not out.exists() or out.read_text() != new:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(new)
    return name, out
