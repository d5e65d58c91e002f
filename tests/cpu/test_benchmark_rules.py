"""benchmarks/ stays a set of tools that last (issue 27): at most 10 scripts in all,
and none reaches into a private attribute of the library, so a refactor of the
package cannot silently break a benchmark nobody runs."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"
MAX_SCRIPTS = 10


def _scripts() -> list[Path]:
    """Every Python file under benchmarks/ but the shared helpers (`_bench.py`: a name
    starting with '_' is imported, never run) and the git-ignored corpus cache."""
    return sorted(p for p in BENCH.rglob("*.py") if not p.name.startswith("_") and "corpus_cache" not in p.parts)


def private_uses(source: str) -> list[str]:
    """Where `source` touches a private name: `x._name` (not on `self` or `cls`, a
    tool's own object), `from hbao_wgpu... import _name`, or getattr/setattr/hasattr
    with a '_name' string.  Dunder names (`__file__`, `__doc__`) are public."""

    def private(name: str) -> bool:
        return name.startswith("_") and not name.startswith("__")

    found = []
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Attribute) and private(n.attr):
            if not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")):
                found.append(f"line {n.lineno}: {ast.unparse(n)}")
        elif isinstance(n, ast.ImportFrom) and (n.module or "").startswith("hbao_wgpu"):
            found += [f"line {n.lineno}: import {n.module}.{a.name}" for a in n.names if private(a.name)]
        elif (
            isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in ("getattr", "setattr", "hasattr")
        ):
            name = n.args[1] if len(n.args) > 1 else None
            if isinstance(name, ast.Constant) and isinstance(name.value, str) and private(name.value):
                found.append(f"line {n.lineno}: {ast.unparse(n)}")
    return found


def test_benchmarks_hold_at_most_ten_scripts():
    scripts = _scripts()
    assert (BENCH / "times.py") in scripts and (BENCH / "tables.py") in scripts  # the glob finds the tools
    names = [str(p.relative_to(BENCH)) for p in scripts]
    assert len(scripts) <= MAX_SCRIPTS, (
        f"{len(scripts)} scripts in benchmarks/ ({', '.join(names)}): fold a new measurement into a kept tool "
        "(times.py, call_overhead.py, shader_ab.py), or record a one-off experiment in docs/experiments.md"
    )


def test_no_benchmark_touches_a_private_attribute():
    bad = {str(p.relative_to(ROOT)): private_uses(p.read_text()) for p in [*_scripts(), *BENCH.glob("_*.py")]}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"use or add a public hook (Renderer.begin_frame, Pipelines.filter_constants, ...): {bad}"


def test_private_uses_finds_what_it_should():
    """The check catches the forms the removed experiments used, and leaves a tool's own
    attributes, dunders and public names alone (else the test above proves nothing)."""
    source = (
        "r.pipelines._modules['blur'] = m\n"
        "frame = r._begin(enc, s)\n"
        "from hbao_wgpu.gpu.passes import _groups\n"
        "getattr(r, '_shared_layouts')\n"
    )
    assert len(private_uses(source)) == 4
    fine = "self._pipes = {}\ncls._cache = 1\nx = __doc__\nr.begin_frame(enc, cam)\ngetattr(t, 'tiles')\n"
    assert private_uses(fine) == []
