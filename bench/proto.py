"""A prototype variant of OUR solver, measured beside the generated one in the same run (nothing
here changes generated/ or codegen/; the variant is derived from the generated C by one edit).

``bdq_refactor``: the generated bdq_qp.c with the factor updates switched off, i.e. every
iteration whose working set changed refactorises the free block from scratch (in the reversed
order, last variable first, with the same two-row factor kernel), instead of deleting the rows of
the bounds that became active (rank-1 updates) and appending the variables that became free.
Same algorithm, same iterates in exact arithmetic (different rounding): kept so that every run
shows what the up/downdates are worth, above all on the solves with several iterations.
"""

from __future__ import annotations

from pathlib import Path

from codegen.buildcache import content_key

from .peers import CACHE, _lock
from .variants import Variant

_UPDATE = "if (changes == 0 || upd < nnew * nnew * nnew) {"
_REFACTOR = "if (changes == 0) {  /* bench prototype: no factor updates, refactorise */"


def proto_name(v: Variant) -> str:
    return "bdq_refactor"


def proto_source(v: Variant) -> tuple[str, Path]:
    """(name, path) of the variant without factor updates."""
    src = (v.gen_dir / "bdq_qp.c").read_text()
    if src.count(_UPDATE) != 2:
        raise RuntimeError(f"prototype: cannot find the two update decisions in {v.gen_dir / 'bdq_qp.c'}")
    new = (
        "/* bench/proto.py: generated bdq_qp.c without factor updates (every change refactorises). "
        "Benchmark prototype, not for flight. */\n" + src.replace(_UPDATE, _REFACTOR)
    )
    name = "bdq_refactor"
    out = CACHE / "proto" / f"{name}-{content_key(src)}" / "bdq_qp.c"
    with _lock(f"proto-{out.parent.name}"):
        if not out.exists() or out.read_text() != new:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(new)
    return name, out
