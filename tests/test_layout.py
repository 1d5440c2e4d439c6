"""The codebase's shape: data flows one way (config -> codegen -> generated C -> cffi | firmware
shim -> sim -> sweeps/bench), read from the import statements of every module."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: package -> top-level packages of the project it must never import (later stages)
FORBIDDEN = {
    "codegen": {"sim", "firmware_shim", "bench"},
    "sim": {"firmware_shim", "bench"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_module_imports_a_later_stage(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files
    bad = {str(f.relative_to(ROOT)): sorted(_imports(f) & FORBIDDEN[package]) for f in files}
    assert not {k: v for k, v in bad.items() if v}


def test_the_cli_reaches_later_stages_only_by_name():
    """sim/cli.py composes the `bdq` command: bench's subcommand is found by module name at run
    time, so sim/ still has no import of bench/."""
    assert not _imports(ROOT / "sim" / "cli.py") & {"bench", "firmware_shim"}


def test_the_fixture_imports_checker_sees_imports(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import a.b\nfrom c.d import e\nfrom . import f\n")
    assert _imports(p) == {"a", "c"}
