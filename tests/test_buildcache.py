"""codegen/buildcache.py: a product is rebuilt exactly when an input changes; a failed build
leaves nothing behind."""

from pathlib import Path

import pytest

from codegen import buildcache


def test_reuse_and_rebuild_on_a_changed_input(tmp_path):
    src = tmp_path / "a.c"
    src.write_text("int a;\n")
    calls = []

    def build(out: Path) -> None:
        calls.append(out)
        (out / "product").write_text(src.read_text())

    k1 = buildcache.content_key([src], ["-O2"])
    d1, reused1 = buildcache.cached_build(tmp_path / "cache", "x", k1, build)
    d2, reused2 = buildcache.cached_build(tmp_path / "cache", "x", buildcache.content_key([src], ["-O2"]), build)
    assert (reused1, reused2) == (False, True) and d1 == d2 and len(calls) == 1
    assert (d1 / "product").read_text() == "int a;\n"
    src.write_text("int b;\n")
    k2 = buildcache.content_key([src], ["-O2"])
    assert k2 != k1 and buildcache.content_key([src], ["-O3"]) != k2
    d3, reused3 = buildcache.cached_build(tmp_path / "cache", "x", k2, build)
    assert not reused3 and d3 != d1 and (d3 / "product").read_text() == "int b;\n"


def test_failed_build_leaves_no_product(tmp_path):
    def build(out: Path) -> None:
        (out / "half").write_text("x")
        raise RuntimeError("compiler error")

    with pytest.raises(RuntimeError, match="compiler error"):
        buildcache.cached_build(tmp_path, "y", "k", build)
    assert list(tmp_path.iterdir()) == []


def test_key_distinguishes_structure_and_missing_files(tmp_path):
    assert buildcache.content_key("ab", "c") != buildcache.content_key("a", "bc")
    assert buildcache.content_key(["a", "b"]) != buildcache.content_key(["a"], ["b"])
    assert buildcache.content_key(tmp_path / "missing.c") != buildcache.content_key("missing.c")


def test_valid_rechecks_a_product_and_keep_prunes_the_least_recently_used(tmp_path):
    dep = tmp_path / "dep.h"
    dep.write_text("1")
    builds = []

    def build(out: Path) -> None:
        builds.append(out)
        (out / "seen").write_text(dep.read_text())

    def valid(folder: Path) -> bool:  # the header the build read is still what it was
        return (folder / "seen").read_text() == dep.read_text()

    root = tmp_path / "c"
    d1, r1 = buildcache.cached_build(root, "m7", "k", build, valid=valid, keep=2)
    d2, r2 = buildcache.cached_build(root, "m7", "k", build, valid=valid, keep=2)
    assert (r1, r2) == (False, True) and len(builds) == 1
    dep.write_text("2")  # same key, a changed discovered dependency: rebuilt in place
    d3, r3 = buildcache.cached_build(root, "m7", "k", build, valid=valid, keep=2)
    assert not r3 and d3 == d1 and (d3 / "seen").read_text() == "2" and len(builds) == 2
    for k in ("a", "b"):
        buildcache.cached_build(root, "m7", k, build, keep=2)
    assert sorted(p.name for p in root.iterdir() if not p.name.startswith(".")) == ["m7-a", "m7-b"]


def test_keep_failed_leaves_the_failed_build_for_inspection_until_a_success(tmp_path):
    def bad(out: Path) -> None:
        (out / "log").write_text("error: x")
        raise RuntimeError("compile failed")

    with pytest.raises(RuntimeError):
        buildcache.cached_build(tmp_path, "m7", "k", bad, keep_failed=True)
    failed = buildcache.failed_dir(tmp_path, "m7", "k")
    assert (failed / "log").read_text() == "error: x" and not (tmp_path / "m7-k").exists()
    d, _ = buildcache.cached_build(tmp_path, "m7", "k", lambda out: (out / "ok").write_text("1"), keep_failed=True)
    assert (d / "ok").is_file() and not failed.exists()


def test_lock_builds_a_product_once_for_concurrent_builders(tmp_path):
    import threading
    import time

    calls = []

    def slow(out: Path) -> None:
        calls.append(1)
        time.sleep(0.3)
        (out / "p").write_text("x")

    threads = [
        threading.Thread(target=buildcache.cached_build, args=(tmp_path, "mod", "k", slow), kwargs={"lock": True})
        for _ in range(3)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and (tmp_path / "mod-k" / "p").read_text() == "x"
