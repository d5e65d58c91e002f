"""benchmarks/call_overhead.py startup --quick runs, times every step of a fresh
process, and leaves the committed results alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "benchmarks" / "results" / "startup.json"


def test_startup_quick(renderer, tmp_path):
    before = COMMITTED.read_bytes()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "call_overhead.py"), "startup", "--quick"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    written = Path(proc.stdout.strip().splitlines()[-1].removeprefix("wrote "))
    assert written.is_file() and written.resolve() != COMMITTED.resolve()
    assert COMMITTED.read_bytes() == before
    doc = json.loads(written.read_text())
    assert (
        doc["command"] == "python benchmarks/call_overhead.py startup --quick"
        and doc["runs"] == 1
        and doc["size"] == [64, 64]
    )
    sec = {k: v["median"] for k, v in doc["seconds"].items()}
    assert set(sec) == {
        "import",
        "device",
        "compile_in_device",
        "scene",
        "first_render",
        "compile_in_first",
        "second_render",
    }
    # The first render of a fresh process builds its pipelines, inside the wrapped calls.
    assert doc["pipelines"] > 0 and 0 < sec["compile_in_first"] <= sec["first_render"]
    assert all(v >= 0 for v in sec.values())
