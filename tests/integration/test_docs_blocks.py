"""Every Python block of README.md and docs/*.md runs as pasted, each in a fresh
interpreter in an empty temporary folder (so a block can neither lean on an earlier
block's names nor write into the checkout).  A block may be left out only by an
HTML comment on the line right before its fence, `<!-- not-run: reason -->`, which
names why; the blocks that need a GPU use the session's adapter (lavapipe on CI)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hbao_wgpu

ROOT = Path(__file__).resolve().parents[2]
# The hbao_wgpu these tests import (the installed copy under run.sh, the checkout with
# PYTHONPATH): the blocks run against the same one.
PACKAGE_ROOT = str(Path(hbao_wgpu.__file__).resolve().parent.parent)
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)
NOT_RUN = re.compile(r"<!-- not-run: (.+?) -->\s*$")


def python_blocks(path: Path) -> list[tuple[int, str, str | None]]:
    """(line, code, reason it is not run or None) of each ```python block of `path`."""
    text = path.read_text()
    blocks = []
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        skip = NOT_RUN.search(before)
        blocks.append((line, m.group(1), skip.group(1) if skip else None))
    return blocks


BLOCKS = [(p, line, code, why) for p in DOCS for line, code, why in python_blocks(p)]


def test_the_docs_have_python_blocks_and_few_are_left_out():
    assert len(BLOCKS) >= 5
    left_out = [(p.name, line) for p, line, _, why in BLOCKS if why]
    assert len(left_out) <= 3, left_out


@pytest.mark.parametrize(
    "path, line, code, why", BLOCKS, ids=[f"{p.relative_to(ROOT)}:{line}" for p, line, _, _ in BLOCKS]
)
def test_block_runs_as_pasted(path, line, code, why, tmp_path, renderer):
    """`renderer`: the session's adapter check (no adapter: skipped locally, a failure on CI)."""
    if why:
        pytest.skip(f"marked not-run: {why}")
    if "pygfx" in code:
        pytest.importorskip("pygfx")
    env = {**os.environ, "PYTHONPATH": PACKAGE_ROOT, "MPLBACKEND": "Agg"}
    env.pop("XDG_RUNTIME_DIR", None)  # the package sets a private one: no noise on stderr
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    where = f"{path.relative_to(ROOT)}, the block at line {line}"
    assert out.returncode == 0, f"{where} failed:\n{out.stderr[-3000:]}"
    assert "XDG_RUNTIME_DIR" not in out.stderr, f"{where} printed: {out.stderr[-500:]}"
