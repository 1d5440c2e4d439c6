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


def test_the_readme_says_where_each_concept_lives_and_those_files_exist():
    """Every file or folder the README's "Where each concept lives" table names exists (a bare
    file name is in the folder of the path before it in its row, `lee.py` after
    `sim/controllers/proposed.py`), and every Python module of codegen/ and sim/ is named there."""
    import re

    text = (ROOT / "README.md").read_text()
    table = text[text.index("Where each concept lives:") :]
    table = table[: table.index("\n\n", table.index("|---|"))]
    named: set[Path] = set()
    for row in table.splitlines()[3:]:
        home = row.rsplit("|", 2)[1]
        folder = None
        for tok in re.findall(r"`([^`]+)`", home):
            if not re.search(r"/|\.(py|c|h|j2|yaml)$|\.c,h$", tok):
                continue
            if "/" in tok:
                pattern = tok
                folder = (ROOT / tok).parent if not tok.endswith("/") else ROOT / tok
            else:
                assert folder is not None, (row, tok)
                pattern = str((folder / tok).relative_to(ROOT))
            for pat in [pattern[:-2], pattern[:-4] + ".h"] if pattern.endswith(".c,h") else [pattern]:
                hits = list(ROOT.glob(pat)) if "*" in pat else [ROOT / pat]
                assert hits and all(h.exists() for h in hits), (row, pat)
                named |= {h.resolve() for h in hits}
    modules = [p for pkg in ("codegen", "sim") for p in (ROOT / pkg).rglob("*.py") if p.name != "__init__.py"]
    unnamed = []
    for m in modules:
        if not any(m.resolve() == n or n in m.resolve().parents for n in named):
            unnamed.append(str(m.relative_to(ROOT)))
    assert not unnamed, f"not in the README's concept table: {unnamed}"
