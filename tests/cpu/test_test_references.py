"""Every test the code and docs name by file and function exists: a docstring or comment
that says which test guards it must not point at a test that was renamed or removed."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
# tests/<file>.py::test_name, "tests/<file>.py, test_name" or "tests/<file>.py test_name",
# the name possibly on the next comment line
REFERENCE = re.compile(r"tests/([A-Za-z0-9_/]+\.py)(?:::|,?\s+|\s*\n\s*(?:#|//)?\s*)(test_[A-Za-z0-9_]+)")
SOURCES = ("hbao_wgpu/**/*.py", "wgsl/*.wgsl", "docs/**/*.md", "tests/**/*.py", "benchmarks/**/*.py", "*.md")


def _tests_in(path: Path) -> set[str]:
    return {n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)}


def test_every_named_test_exists():
    found, missing = 0, []
    for pattern in SOURCES:
        for f in ROOT.glob(pattern):
            if ".venv" in f.parts or "node_modules" in f.parts:
                continue
            for m in REFERENCE.finditer(f.read_text(errors="replace")):
                found += 1
                target = ROOT / "tests" / m.group(1)
                # a name broken at a line end, or cut short as "test_auto_...", is a prefix of the test's
                if not target.is_file() or not any(t.startswith(m.group(2)) for t in _tests_in(target)):
                    missing.append(f"{f.relative_to(ROOT)}: tests/{m.group(1)}::{m.group(2)}")
    assert found > 20  # the pattern still finds the references the tree makes
    assert not missing, missing
