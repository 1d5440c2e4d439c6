"""Host uORB topic headers generated from PX4's own .msg files, with PX4's layout rules.

The module is compiled on the host against these headers, so they must be what PX4 v1.16's
generator (Tools/msg/px_generate_uorb_topic_files.py with templates/uorb/msg.h.em and
px_generate_uorb_topic_helper.py) would make from the same .msg files. The rules, as PX4
documents and implements them:

  * a .msg line is `type name`, `type[N] name` or `type NAME = value` (a constant); `#` starts a
    comment; a line `# TOPICS a b` lists the topic names (default: the snake_case file name);
  * `uint64 timestamp` is required;
  * fields are sorted by the size of their base type, largest first, with a stable sort
    (8-byte before 4 before 2 before 1; nested messages have size 0 and go last), so
    `timestamp` stays first when it is the first 8-byte field;
  * before a nested message the struct is padded to 8 bytes with `uint8_t _paddingN[k]`, and the
    end is padded to a multiple of 8 (align_to is always 8, "because of the 64bit timestamp");
  * constants become `static constexpr <type> NAME = value;` in C++ (MESSAGE_VERSION included).

The .msg files are read where they are: they are never copied into the project. A message is
looked up along the message path, first folder first: $BDQ_PX4_MSG_DIR (default: the reference
set in ../shared/px4-v1.16.0/msg), then the folders of $BDQ_PX4_MSG_PATH (os.pathsep-separated,
e.g. a PX4-Autopilot/msg or a px4_msgs checkout), or the `msg_path` argument; each folder also
in its versioned/ subfolder. A message on none of them comes from FALLBACK_DIR (host/msg_fallback/):
hand-written minimal declarations of the few v1.16 messages the reference set lacks (the
external arming check), each naming its source; `Message.fallback` says so. The module's own
messages (firmware_shim/msg/*.msg) go through the same rules.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent.parent
FALLBACK_DIR = HERE / "msg_fallback"

# base type -> (C type, size in bytes); PX4's type_map / msgtype_size_map
BUILTIN = {
    "int8": ("int8_t", 1),
    "int16": ("int16_t", 2),
    "int32": ("int32_t", 4),
    "int64": ("int64_t", 8),
    "uint8": ("uint8_t", 1),
    "uint16": ("uint16_t", 2),
    "uint32": ("uint32_t", 4),
    "uint64": ("uint64_t", 8),
    "float32": ("float", 4),
    "float64": ("double", 8),
    "bool": ("bool", 1),
    "char": ("char", 1),
}
ALIGN_TO = 8


class MsgError(ValueError):
    """A .msg file cannot be read or does not follow PX4's rules."""


@dataclass(frozen=True)
class Field:
    type: str  # base type: a builtin or a message name (CamelCase)
    name: str
    count: int = 0  # 0: scalar, N: array of N

    @property
    def builtin(self) -> bool:
        return self.type in BUILTIN

    @property
    def ctype(self) -> str:
        return BUILTIN[self.type][0] if self.builtin else f"{snake(self.type)}_s"

    def decl(self, c_struct_prefix: str = "") -> str:
        t = self.ctype if self.builtin else c_struct_prefix + self.ctype
        return f"{t} {self.name}{f'[{self.count}]' if self.count else ''};"


@dataclass(frozen=True)
class Const:
    type: str
    name: str
    value: int


@dataclass(frozen=True)
class Message:
    name: str  # snake_case file name: header uORB/topics/<name>.h, struct <name>_s
    fields: tuple  # in .msg order
    consts: tuple = ()
    topics: tuple = ()  # ORB topic names ("# TOPICS"); () for a message that is only nested
    source: str = ""

    @property
    def fallback(self) -> bool:
        """Declared by hand in FALLBACK_DIR (no real definition on the message path)."""
        return bool(self.source) and Path(self.source).parent == FALLBACK_DIR

    @property
    def message_version(self) -> int | None:
        for c in self.consts:
            if c.name == "MESSAGE_VERSION":
                return c.value
        return None


def snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def px4_msg_dir() -> Path:
    """Where PX4's .msg files are read from: $BDQ_PX4_MSG_DIR, else the reference set in
    ../shared/px4-v1.16.0/msg next to this checkout (or next to its parent)."""
    env = os.environ.get("BDQ_PX4_MSG_DIR")
    if env:
        d = Path(env)
        if not d.is_dir():
            raise MsgError(f"BDQ_PX4_MSG_DIR={env}: not a folder")
        return d
    for base in (REPO_ROOT.parent, REPO_ROOT.parent.parent, Path("/work")):
        d = base / "shared" / "px4-v1.16.0" / "msg"
        if d.is_dir():
            return d
    raise MsgError(
        "PX4 v1.16 .msg files not found: set BDQ_PX4_MSG_DIR to PX4-Autopilot/msg "
        "(or provide ../shared/px4-v1.16.0/msg)"
    )


def msg_path(extra=None) -> tuple[Path, ...]:
    """The folders searched for PX4's .msg files, in order: px4_msg_dir(), then `extra` (a
    sequence of folders) or, without it, the os.pathsep-separated $BDQ_PX4_MSG_PATH."""
    if extra is None:
        extra = [x for x in os.environ.get("BDQ_PX4_MSG_PATH", "").split(os.pathsep) if x]
    dirs = [px4_msg_dir()]
    for x in extra:
        d = Path(x)
        if not d.is_dir():
            raise MsgError(f"message path entry {x}: not a folder")
        dirs.append(d)
    return tuple(dirs)


def find_msg(name: str, msg_dirs) -> Path:
    """The first <name>.msg along msg_dirs (PX4 keeps versioned messages in msg/versioned/),
    else the hand-written declaration in FALLBACK_DIR."""
    msg_dirs = [msg_dirs] if isinstance(msg_dirs, Path) else list(msg_dirs)
    for d in msg_dirs:
        for p in (d / f"{name}.msg", d / "versioned" / f"{name}.msg"):
            if p.is_file():
                return p
    p = FALLBACK_DIR / f"{name}.msg"
    if p.is_file():
        return p
    raise MsgError(f"{name}.msg not found in {', '.join(str(d) for d in msg_dirs)} (nor their versioned/)")


_TYPE = re.compile(r"([A-Za-z_][\w/]*)(?:\[(\d+)\])?$")


def parse_msg(path: Path, *, topic: bool = True) -> Message:
    fields, consts, topics = [], [], []
    for lineno, raw in enumerate(path.read_text().splitlines(), 1):
        if raw.startswith("# TOPICS "):
            topics += [snake(t) for t in raw[len("# TOPICS ") :].split()]
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{path.name}:{lineno}"
        if "=" in line:
            lhs, v = line.split("=", 1)
            parts = lhs.split()
            if len(parts) != 2 or parts[0] not in BUILTIN:
                raise MsgError(f"{where}: bad constant {line!r}")
            try:
                val = int(v.strip(), 0)
            except ValueError:
                raise MsgError(f"{where}: constant value {v.strip()!r} is not an integer") from None
            consts.append(Const(parts[0], parts[1], val))
            continue
        parts = line.split()
        m = _TYPE.match(parts[0]) if len(parts) == 2 else None
        if not m:
            raise MsgError(f"{where}: expected 'type name', got {line!r}")
        base = m.group(1).split("/")[-1]
        if any(ch.isupper() for ch in parts[1]):
            raise MsgError(f"{where}: field {parts[1]!r} contains upper-case letters")
        fields.append(Field(base, parts[1], int(m.group(2)) if m.group(2) else 0))
    if not any(f.name == "timestamp" for f in fields):
        raise MsgError(f"{path.name}: no 'timestamp' field")
    if next(f for f in fields if f.name == "timestamp").type != "uint64":
        raise MsgError(f"{path.name}: 'timestamp' must be uint64")
    name = snake(path.stem)
    return Message(name, tuple(fields), tuple(consts), tuple(topics or [name]) if topic else (), str(path))


def _size_key(f: Field) -> int:
    return BUILTIN[f.type][1] if f.builtin else 0


def struct_size(msg: Message, lookup) -> int:
    """PX4's add_padding_bytes over the fields as they appear (nested sizes recursively)."""
    return _layout(list(msg.fields), lookup)[1]


def _layout(fields: list, lookup) -> tuple[list, int]:
    """(fields with _padding inserted, struct size): PX4's add_padding_bytes."""
    out, size, pad = [], 0, 0
    for f in fields:
        n = f.count or 1
        if f.builtin:
            out.append(f)
            size += BUILTIN[f.type][1] * n
        else:
            k = ALIGN_TO - size % ALIGN_TO
            if k != ALIGN_TO:
                out.append(Field("uint8", f"_padding{pad}", k))
                pad += 1
                size += k
            out.append(f)
            size += struct_size(lookup(f.type), lookup) * n
    k = ALIGN_TO - size % ALIGN_TO
    if k != ALIGN_TO:
        out.append(Field("uint8", f"_padding{pad}", k))
        size += k
    return out, size


def sorted_layout(msg: Message, lookup) -> tuple[list, int]:
    """The struct's members in PX4's order (stable sort by size, largest first, then padding)."""
    return _layout(sorted(msg.fields, key=_size_key, reverse=True), lookup)


def header(msg: Message, lookup, generator: str = "firmware_shim/host/uorb_gen.py") -> str:
    members, size = sorted_layout(msg, lookup)
    origin = (
        f"the hand-written minimal declaration host/msg_fallback/{Path(msg.source).name}"
        if msg.fallback
        else Path(msg.source).name
    )
    nested = sorted({snake(f.type) for f in msg.fields if not f.builtin})
    inc = "".join(f"#include <uORB/topics/{n}.h>\n" for n in nested)
    body = "".join(
        f"\t{f.decl('struct ')}{' // required for logger' if f.name.startswith('_padding') else ''}\n" for f in members
    )
    consts = "".join(f"\tstatic constexpr {BUILTIN[c.type][0]} {c.name} = {c.value};\n" for c in msg.consts)
    decl = "".join(f"ORB_DECLARE({t});\n" for t in msg.topics)
    return (
        f"/* Generated by {generator} from {origin} with PX4's layout rules\n"
        f" * (fields sorted by size, padded to 8): host stand-in of uORB/topics/{msg.name}.h. */\n"
        f"#pragma once\n\n#include <cstdint>\n#include <uORB/uORB.h>\n{inc}\n"
        f"struct {msg.name}_s {{\n{body}{consts}}};\n\n"
        f'static_assert(sizeof({msg.name}_s) == {size}, "{msg.name}_s: PX4 layout size");\n\n{decl}'
    )


def cdef(msg: Message, lookup) -> str:
    """The same struct for cffi (typedef'd, no constants)."""
    members, _ = sorted_layout(msg, lookup)
    body = "".join(f"    {f.decl()}\n" for f in members)
    return f"typedef struct {{\n{body}}} {msg.name}_s;\n"


def load(px4_names, own_dir: Path | None = None, msg_dirs=None) -> tuple:
    """Messages in dependency order: the named PX4 messages (CamelCase file names) with their
    nested messages, found along msg_dirs (default: msg_path()), then the module's own .msg
    files from own_dir."""
    msg_dir = msg_path() if msg_dirs is None else msg_dirs
    by_name: dict[str, Message] = {}
    order: list[Message] = []

    def add(camel: str, topic: bool, path: Path | None = None) -> Message:
        key = snake(camel)
        if key in by_name:
            if topic and not by_name[key].topics:  # nested first, a topic too
                m = by_name[key]
                by_name[key] = Message(m.name, m.fields, m.consts, (m.name,), m.source)
                order[order.index(m)] = by_name[key]
            return by_name[key]
        m = parse_msg(path or find_msg(camel, msg_dir), topic=topic)
        for f in m.fields:
            if not f.builtin:
                add(f.type, False)
        by_name[key] = m
        order.append(m)
        return m

    for n in px4_names:
        add(n, True)
    if own_dir is not None:
        for p in sorted(own_dir.glob("*.msg")):
            add(p.stem, True, p)
    return tuple(order)


def lookup_in(msgs) -> callable:
    table = {}
    for m in msgs:
        table[m.name] = m

    def lookup(camel: str) -> Message:
        try:
            return table[snake(camel)]
        except KeyError:
            raise MsgError(f"nested message {camel} not loaded") from None

    return lookup
