"""The package's layers: the core (settings, cameras, scenes) imports no GPU driver
and neither the validation tools nor the batch renderer; the GPU layer knows
nothing of validation, batch, the CLI or scene files; validation knows nothing of
batch or the CLI; and no two modules import each other, directly or round a loop.
No GPU needed.

The import graph is read from the sources with `ast`: every import of the package's
own modules, at module level and inside functions alike (a lazy import still ties the
layers together), type-only imports (`if TYPE_CHECKING:`) included."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import hbao_wgpu

PACKAGE = Path(hbao_wgpu.__file__).resolve().parent
PACKAGE_ROOT = PACKAGE.parent

# Import cycles that are allowed, as (importer, imported) edges that break them, each
# with the reason it is lazy beside it.  None today; an entry here needs a reason.
LAZY_CYCLE_EDGES: set[tuple[str, str]] = set()


def _modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package)."""
    mods = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = list(f.relative_to(PACKAGE_ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return mods


def _imported(node: ast.AST, module: str, is_pkg: bool, mods) -> list[str]:
    """The package's modules that an import statement names (a name imported from a
    package counts as its submodule when there is one)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = module.split(".") if is_pkg else module.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            frm = ".".join(base + ([node.module] if node.module else []))
        else:
            frm = node.module or ""
        names = [f"{frm}.{a.name}" if f"{frm}.{a.name}" in mods else frm for a in node.names]
    else:
        return []
    out = []
    for name in names:
        while name and name not in mods:  # hbao_wgpu.gpu.Renderer -> hbao_wgpu.gpu
            name = name.rpartition(".")[0]
        if name and name != module:
            out.append(name)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its source."""
    mods = _modules()
    graph = {}
    for module, (f, is_pkg) in mods.items():
        tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
        graph[module] = {m for n in ast.walk(tree) for m in _imported(n, module, is_pkg, mods)}
    return graph


def _in(module: str, *layers: str) -> bool:
    return any(module == layer or module.startswith(layer + ".") for layer in layers)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import loop [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if (m, n) in LAZY_CYCLE_EDGES:
                continue
            if state.get(n) == 1:
                return path[path.index(n) :] + [n]
            if n not in state and (found := visit(n)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_graph_sees_the_package():
    # A graph that read nothing would pass every rule below.
    g = import_graph()
    assert {"hbao_wgpu", "hbao_wgpu.gpu.renderer", "hbao_wgpu.batch", "hbao_wgpu.validation.twin"} <= set(g)
    assert "hbao_wgpu.settings" in g["hbao_wgpu.gpu.renderer"]  # from ..settings import Settings
    assert "hbao_wgpu.gpu" in g["hbao_wgpu"]  # the lazy `from . import gpu` in __getattr__


def test_find_cycle_finds_a_loop():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


@pytest.mark.parametrize(
    "layer, forbidden",
    [
        ("hbao_wgpu.gpu", ("hbao_wgpu.validation", "hbao_wgpu.batch", "hbao_wgpu.cli", "hbao_wgpu.scenefile")),
        ("hbao_wgpu.validation", ("hbao_wgpu.batch", "hbao_wgpu.cli")),
    ],
)
def test_layer_does_not_import_the_layers_above(layer, forbidden):
    g = import_graph()
    wrong = sorted((m, n) for m in g if _in(m, layer) for n in g[m] if _in(n, *forbidden))
    assert wrong == [], f"{layer} must not import {', '.join(forbidden)}"


def test_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or ())


@pytest.mark.parametrize(
    "module, absent",
    [
        ("hbao_wgpu", ("wgpu", "hbao_wgpu.gpu", "hbao_wgpu.validation", "hbao_wgpu.batch")),
        # planning a batch and the NumPy twin / ray tracer run without a GPU driver
        ("hbao_wgpu.batch", ("wgpu", "hbao_wgpu.gpu", "hbao_wgpu.validation")),
        ("hbao_wgpu.validation", ("wgpu", "hbao_wgpu.gpu", "hbao_wgpu.batch")),
    ],
)
def test_importing_loads_only_its_layers(module, absent):
    """What `import module` really loads, in a fresh interpreter (lazy imports and
    imports of imports included); the core's objects are built too, so an import
    hidden in a constructor counts."""
    code = (
        "import importlib, json, sys\n"
        f"importlib.import_module({module!r})\n"
        "import hbao_wgpu as hb\n"
        "hb.Settings(); hb.Camera(eye=(3, 2, 3), width=8, height=8); hb.to_soup(hb.demo_scene())\n"
        f"print(json.dumps(sorted(m for m in {list(absent)!r} if m in sys.modules)))\n"
    )
    # cwd: `python -c` imports from there first, so the child loads the package under test
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=PACKAGE_ROOT)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [], f"import {module} loaded these"
