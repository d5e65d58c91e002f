"""What the benchmarks share: where results
go (a smoke run never writes the committed results), the record of the run (exact
command, adapter, CPUs, load, date) and an all-or-nothing JSON write.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if (ROOT / "hbao_wgpu").is_dir() and str(ROOT) not in sys.path:
    # a source checkout: the scripts that import this first measure the checkout's package,
    # not a copy installed from an older tree
    sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results"


def out_path(out: str | None, quick: bool, name: str) -> Path:
    """`out` if given; else the committed results file, or a fresh temporary folder's
    file for a --quick run (tests/integration/test_benchmarks_smoke.py checks that a
    quick run leaves benchmarks/results alone)."""
    if out is not None:
        return Path(out)
    if quick:
        return Path(tempfile.mkdtemp(prefix="hbao-bench-")) / name
    return RESULTS / name


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def run_record(script: str, argv: list[str] | None, renderer) -> dict:
    """The facts a timing needs beside it: how to reproduce it, which code it timed
    (the commit, and the shader and package files that differed from it: other
    work in a shared tree is timed too) and what it ran on."""
    args = sys.argv[1:] if argv is None else list(argv)
    return {
        "command": shlex.join(["python", f"benchmarks/{script}", *args]),
        "git_head": _git("rev-parse", "HEAD"),
        "uncommitted": _git("status", "--porcelain", "--", "wgsl", "hbao_wgpu", "benchmarks").splitlines(),
        "adapter": renderer.adapter_info,
        "reads": renderer.reads,  # Renderer(reads=...): how its compute passes read their float textures
        "has_timestamps": renderer.has_timestamps,
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "load_average_start": list(os.getloadavg()),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
    }


def add_reads_option(ap, help: str = "how the compute passes read their float textures (default: the adapter's kind)"):
    """--reads: Renderer(reads=...) of the timed renderer ('auto': the adapter's kind)."""
    from hbao_wgpu.gpu.shaders import READS

    ap.add_argument("--reads", default="auto", choices=("auto", *READS), help=help)


def stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "n": len(values)}


def write_json(path: Path, doc: dict) -> None:
    """Write `doc` to `path` whole or not at all (temporary file, then rename)."""
    doc = {**doc, "load_average_end": list(os.getloadavg())}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, path)
    print(f"wrote {path}")


def require_timestamps(renderer) -> None:
    if not renderer.has_timestamps:
        raise SystemExit("this adapter has no timestamp queries ('timestamp-query'): GPU pass times cannot be measured")


def sized_args(doc: str, argv, runs: int, extra=None):
    """The named A/B comparisons' command line (shader_ab.py tiles, depth_mips): --size
    (default 1920x1080), --runs, --quick (256 x 256, 2 runs, to a temporary folder),
    --out, plus what `extra(parser)` adds.  Returns (args, width, height, runs, full), full: the
    default run that may write the committed results."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--runs", type=int, default=runs)
    ap.add_argument("--quick", action="store_true", help="256 x 256, 2 runs, to a temporary folder")
    ap.add_argument("--out", default=None)
    if extra is not None:
        extra(ap)
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    size, n = ("256x256", 2) if args.quick else (args.size, args.runs)
    w, h = (int(v) for v in size.lower().split("x"))
    full = not args.quick and (args.size, args.runs) == ("1920x1080", runs)
    return args, w, h, n, full
