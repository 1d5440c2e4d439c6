"""Worst-case stack depth of a call from gcc's stack-usage and call-graph output.

The sources are compiled with ``-fstack-usage -fcallgraph-info=su``: each object gets a
``.su`` (frame bytes of each function, and whether it is static, dynamic or bounded) and a
``.ci`` (the calls each function makes after inlining, in VCG text). The worst case of a
root is the deepest path of the call graph, summing each function's frame. The return
address costs nothing extra on ARM: ``bl`` puts it in lr, which the callee saves as part of
its frame (already in its .su bytes).

Functions without a .su of their own (newlib's libm and libgcc, linked from prebuilt
archives) are read from the linked ELF's disassembly instead: their frame is what the
prologue pushes and reserves (``push``, ``stmdb sp!``, ``vpush``, ``sub sp``, pre-indexed
stores to sp) and their callees are the ``bl``/``b`` targets that are function entries.
A tail call (``b`` to a function) is counted as if it were a call made with the frame still
in place: an overestimate by at most that frame.

Anything that can't be bounded is reported, not guessed: a dynamic frame (alloca, VLA), an
indirect call, recursion, or a function that is neither in a .ci nor in the ELF.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

_NODE = re.compile(r'^node:\s*\{\s*title:\s*"([^"]*)"\s*label:\s*"([^"]*)"(.*)\}\s*$')
_EDGE = re.compile(r'^edge:\s*\{\s*sourcename:\s*"([^"]*)"\s*targetname:\s*"([^"]*)"')
_BYTES = re.compile(r"\\n(\d+) bytes \(([a-z,]+)\)")


@dataclass
class Function:
    name: str  # node title: "file:func" for a file-local function, else "func"
    frame: int | None = None  # bytes; None: unknown (declared only)
    kind: str = ""  # static / dynamic / dynamic,bounded / elf
    callees: list[str] = field(default_factory=list)
    source: str = ""  # where the frame came from: a .ci file or "elf"


class StackAnalysisError(RuntimeError):
    """A worst case could not be bounded (the message says which function and why)."""


def parse_ci(paths: Iterable[Path]) -> dict[str, Function]:
    """Functions (with frames) and call edges of every .ci file."""
    funcs: dict[str, Function] = {}
    for p in paths:
        for line in Path(p).read_text().splitlines():
            m = _NODE.match(line)
            if m:
                title, label, rest = m[1], m[2], m[3]
                f = funcs.setdefault(title, Function(title))
                b = _BYTES.search(label)
                if b and "ellipse" not in rest:
                    f.frame, f.kind, f.source = int(b[1]), b[2], str(p)
                continue
            m = _EDGE.match(line)
            if m:
                funcs.setdefault(m[1], Function(m[1])).callees.append(m[2])
                funcs.setdefault(m[2], Function(m[2]))
    return funcs


# ---------------------------------------------------------------------- ELF (prebuilt code)
_INSN = re.compile(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$")  # objdump -d --no-show-raw-insn
_FUNC_HDR = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_TARGET = re.compile(r"\b[0-9a-f]+ <([^>+]+)>")
_REGS = re.compile(r"\{([^}]*)\}")


def _reg_count(lst: str) -> tuple[int, int]:
    """(core registers, bytes) of a register list like 'r4, r5, lr' or 'd8-d11'."""
    n_bytes = 0
    n = 0
    for part in (x.strip() for x in lst.split(",") if x.strip()):
        m = re.fullmatch(r"([rsd])(\d+)-[rsd](\d+)", part)
        if m:
            k = int(m[3]) - int(m[2]) + 1
            size = 8 if m[1] == "d" else 4
        else:
            k = 1
            size = 8 if part.startswith("d") else 4
        n += k
        n_bytes += k * size
    return n, n_bytes


def _prologue_frame(insns: Sequence[tuple[str, str]]) -> tuple[int | None, str]:
    """Bytes the prologue pushes/reserves (None: dynamic), from the first instructions."""
    total = 0
    for op, args in insns[:24]:
        op_l = op.lower()
        if op_l.startswith(("push", "stmdb")) and ("sp!" in args or op_l.startswith("push")):
            m = _REGS.search(args)
            if m:
                total += _reg_count(m[1])[1]
            continue
        if op_l.startswith("vpush") or (op_l.startswith("vstmdb") and "sp!" in args):
            m = _REGS.search(args)
            if m:
                total += _reg_count(m[1])[1]
            continue
        if op_l.startswith(("sub", "subw")) and re.match(r"^sp,\s*(sp,\s*)?", args):
            m = re.search(r"#(\d+)", args)
            if m:
                total += int(m[1])
                continue
            return None, f"sp lowered by a register ({op} {args})"
        m = re.match(r"^\S+,\s*(?:\S+,\s*)?\[sp,\s*#-(\d+)\]!$", args)
        if op_l.startswith(("str", "vstr")) and m:
            total += int(m[1])
            continue
        if op_l.startswith(("b", "bx", "pop", "ldm", "cb")) and not op_l.startswith("bic"):
            break  # control flow: the prologue is over
    return total, ""


def elf_functions(disassembly: str) -> dict[str, Function]:
    """Frames and direct callees of every function in ``objdump -d`` output."""
    funcs: dict[str, Function] = {}
    cur: str | None = None
    body: list[tuple[str, str]] = []

    def close() -> None:
        if cur is None:
            return
        frame, why = _prologue_frame(body)
        f = funcs.setdefault(cur, Function(cur))
        f.frame, f.kind, f.source = frame, ("elf" if frame is not None else f"elf-dynamic: {why}"), "elf"
        for op, args in body:
            if op.lower().startswith("b") and not op.lower().startswith(("bic", "bfc", "bfi")):
                m = _TARGET.search(args)
                if m and m[1] != cur and m[1] not in f.callees:
                    f.callees.append(m[1])
            if op.lower().startswith(("blx", "bx")) and re.match(r"^r\d+|^ip|^lr", args) and not args.startswith("lr"):
                f.callees.append("<indirect>")

    for line in disassembly.splitlines():
        m = _FUNC_HDR.match(line)
        if m:
            close()
            cur, body = m[2], []
            continue
        m = _INSN.match(line)
        if m and cur is not None:
            op, args = m[2], m[3].split(";")[0].strip()
            if op.startswith("."):
                continue
            body.append((op, args))
    close()
    return funcs


@dataclass(frozen=True)
class Worst:
    root: str
    bytes: int
    path: tuple[tuple[str, int], ...]  # (function, frame bytes) from the root down
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        return {
            "bytes": self.bytes,
            "path": [{"function": f, "frame_bytes": b} for f, b in self.path],
            "notes": list(self.notes),
        }


def _display(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def worst_case(
    root: str,
    ci: Mapping[str, Function],
    elf: Mapping[str, Function],
    *,
    inlined_ok: Iterable[str] = (),
    exclude_calls_to: Iterable[str] = (),
) -> Worst:
    """Deepest stack from ``root``: .ci functions first, then the ELF for the rest.

    A .ci callee that is not a .ci function and not in the ELF is a builtin that gcc
    expanded inline (e.g. memset, sqrtf as vsqrt) only if it is listed in ``inlined_ok``
    or absent from the ELF; it then costs nothing. Calls to a function named in
    ``exclude_calls_to`` (display name) are left out: a path the caller's configuration rules
    out. Raises StackAnalysisError on recursion, an indirect call or a dynamic frame."""
    inlined_ok = set(inlined_ok)
    excluded = set(exclude_calls_to)
    notes: list[str] = []
    memo: dict[str, tuple[int, tuple[tuple[str, int], ...]]] = {}
    active: set[str] = set()

    def resolve(name: str) -> Function | None:
        f = ci.get(name)
        if f is not None and f.frame is not None:
            return f
        short = _display(name)
        if short in elf:
            return elf[short]
        if f is not None and f.frame is None:
            return None  # declared only, not linked: expanded inline (builtin) or unused
        return None

    def go(name: str) -> tuple[int, tuple[tuple[str, int], ...]]:
        if name in memo:
            return memo[name]
        if name == "<indirect>":
            raise StackAnalysisError(f"indirect call reachable from {root}: stack not bounded")
        if name in active:
            raise StackAnalysisError(f"recursion through {_display(name)} reachable from {root}")
        f = resolve(name)
        if f is None:
            if _display(name) not in inlined_ok:
                notes.append(f"{_display(name)}: not linked (expanded inline by gcc), 0 bytes")
            memo[name] = (0, ())
            return memo[name]
        if f.frame is None or "dynamic" in f.kind and "bounded" not in f.kind:
            raise StackAnalysisError(f"{_display(name)} has a dynamic stack frame ({f.kind}): not bounded")
        active.add(name)
        best, best_path = 0, ()
        for c in f.callees:
            if _display(c) in excluded:
                continue
            d, p = go(c)
            if d > best:
                best, best_path = d, p
        active.discard(name)
        memo[name] = (f.frame + best, ((_display(name), f.frame),) + best_path)
        return memo[name]

    if root not in ci and root not in elf:
        raise StackAnalysisError(f"{root}: not found in the call graph")
    total, path = go(root)
    return Worst(root, total, path, tuple(sorted(set(notes))))
