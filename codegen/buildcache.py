"""Content-addressed build cache: a build product is kept under <root>/<name>-<key>/, where the
key hashes everything the product depends on (file contents, flags, tool versions). A build
with the same inputs is reused; a changed input gets a new folder. Publishing is atomic (build
in a temporary folder beside it, then rename), so concurrent builds and interrupted builds never
leave a half-written product behind.

    key = content_key(sources, flags, compiler_version("cc"))
    out = cached_build(BUILD_DIR / "cffi", "double", key, lambda tmp: build_into(tmp))

Options for the builds that need them: `valid(folder)` re-checks a stamped product (the M7
harness: the headers its depfiles found must be unchanged), `keep=N` prunes all but the N most
recently used products of that name, `keep_failed=True` leaves a failed build's folder as
`failed-<name>-<key>` for inspection, `lock=True` makes concurrent builders of the same product
wait for the first instead of building it twice (sweep workers). Users: the cffi extensions and
the config-keyed modules (sim/build_ffi.py), the host PX4 module (firmware_shim/host/build.py),
the Cortex-M7 harness (firmware_shim/m7/harness.py), the benchmark's variants (bench/variants.py),
its peer solvers' and our QP harnesses (bench/peers.py, bench/ours.py).
"""

from __future__ import annotations

import contextlib
import fcntl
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


def cached_build(
    root: Path,
    name: str,
    key: str,
    build: Callable[[Path], None],
    *,
    valid: Callable[[Path], bool] | None = None,
    keep: int | None = None,
    keep_failed: bool = False,
    lock: bool = False,
) -> tuple[Path, bool]:
    """The folder of the product `name` with this key, built by build(tmp_dir) if absent (or
    not `valid`). Returns (folder, reused)."""
    root = Path(root)
    final = root / f"{name}-{key}"

    def usable() -> bool:
        return (final / STAMP).is_file() and (valid is None or valid(final))

    if usable():
        if keep is not None:
            os.utime(final)  # most recently used: kept by the prune
        return final, True
    root.mkdir(parents=True, exist_ok=True)
    with _locked(root / f".{name}-{key}.lock") if lock else contextlib.nullcontext():
        if usable():
            return final, True
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        failed = root / f"failed-{name}-{key}"
        try:
            build(tmp)
            (tmp / STAMP).write_text(key + "\n")
            if final.exists():
                shutil.rmtree(final, ignore_errors=True)
            try:
                os.replace(tmp, final)
            except OSError:  # a concurrent build published first
                if not usable():
                    raise
        except BaseException:
            if keep_failed and tmp.exists():
                shutil.rmtree(failed, ignore_errors=True)
                os.replace(tmp, failed)
            raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        if failed.exists():
            shutil.rmtree(failed, ignore_errors=True)
    if keep is not None:
        prune(root, name, keep)
    return final, False


def failed_dir(root: Path, name: str, key: str) -> Path:
    """Where `keep_failed` leaves a failed build of (name, key)."""
    return Path(root) / f"failed-{name}-{key}"


def prune(root: Path, name: str, keep: int) -> None:
    """Keep the `keep` most recently used products `name-*` under root."""
    dirs = sorted(
        (d for d in Path(root).glob(f"{name}-*") if d.is_dir() and (d / STAMP).is_file()),
        key=lambda d: d.stat().st_mtime,
        reverse=True,
    )
    for d in dirs[keep:]:
        shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def _locked(path: Path):
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
