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
