"""Content-addressed build cache: a build product is kept under <root>/<name>-<key>/, where the
key hashes everything the product depends on (file contents, flags, tool versions). A build
with the same inputs is reused; a changed input gets a new folder. Publishing is atomic (build
in a temporary folder beside it, then rename), so concurrent builds and interrupted builds never
leave a half-written product behind.

    key = content_key(sources, flags, compiler_version("cc"))
    out = cached_build(BUILD_DIR / "cffi", "double", key, lambda tmp: build_into(tmp))
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path

STAMP = ".complete"


def content_key(*parts, length: int = 16) -> str:
    """sha256 of the parts: a Path is hashed by its name and content, an iterable by its items,
    anything else by its str()."""
    h = hashlib.sha256()

    def add(p) -> None:
        if isinstance(p, Path):
            h.update(p.name.encode() + b"\0")
            h.update(p.read_bytes() if p.is_file() else b"<missing>")
        elif isinstance(p, bytes):
            h.update(p)
        elif isinstance(p, str):
            h.update(p.encode())
        elif isinstance(p, Iterable):
            h.update(b"[")
            for q in p:
                add(q)
            h.update(b"]")
        else:
            h.update(str(p).encode())
        h.update(b"\0")

    for p in parts:
        add(p)
    return h.hexdigest()[:length]


@cache
def compiler_version(cc: str) -> str:
    """The first line of `cc --version` (part of every key: another compiler, another product)."""
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        return f"{cc}: unavailable ({e})"
    return r.stdout.splitlines()[0] if r.stdout else cc


def cached_build(root: Path, name: str, key: str, build: Callable[[Path], None]) -> tuple[Path, bool]:
    """The folder of the product `name` with this key, built by build(tmp_dir) if absent.
    Returns (folder, reused)."""
    final = Path(root) / f"{name}-{key}"
    if (final / STAMP).is_file():
        return final, True
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=final.parent))
    try:
        build(tmp)
        (tmp / STAMP).write_text(key + "\n")
        if final.exists():
            shutil.rmtree(final, ignore_errors=True)
        try:
            os.replace(tmp, final)
        except OSError:  # a concurrent build published first
            if not (final / STAMP).is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return final, False
