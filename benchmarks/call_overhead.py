"""Where the whole call's time goes besides the passes' GPU time.

    python benchmarks/call_overhead.py                 # 512x512 and 1920x1080, default settings
    python benchmarks/call_overhead.py --quick         # 128x128, into a temporary folder

For renders of the demo scene (the mesh uploaded once, as a batch does), each call is
split into: Python before submission (checks, constants, bind groups, encoding:
`Renderer.submit` up to `queue.submit`), waiting for the GPU and mapping the staging
buffers (`map_sync`), copying the mapped bytes out (`read_mapped`) and assembling the
arrays, against the GPU time of the passes (timestamp queries).  Medians over --runs;
JSON to benchmarks/results/call_overhead.json (or --out; --quick: a temporary folder).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if (REPO / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(REPO))  # a source checkout: measure the checkout's package
sys.path.insert(0, str(Path(__file__).resolve().parent))

import wgpu  # noqa: E402
from _bench import add_reads_option, out_path, require_timestamps, run_record, write_json  # noqa: E402

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer  # noqa: E402


class Spy:
    """Accumulates the wall time spent in a method of the backend's buffer class."""

    def __init__(self, cls, name: str):
        self.cls, self.name, self.total = cls, name, 0.0
        self.orig = getattr(cls, name)

    def __enter__(self):
        spy = self

        def timed(buf, *a, **k):
            t0 = time.perf_counter()
            try:
                return spy.orig(buf, *a, **k)
            finally:
                spy.total += time.perf_counter() - t0

        setattr(self.cls, self.name, timed)
        return self

    def __exit__(self, *exc):
        setattr(self.cls, self.name, self.orig)


def measure(r: Renderer, w: int, h: int, runs: int) -> dict:
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    gm = r.upload(mesh)
    for _ in range(2):
        r.render(gm, cam)
    rows = []
    cls = type(r.device.create_buffer(size=16, usage=wgpu.BufferUsage.MAP_READ, label="class probe"))
    for _ in range(runs):
        with Spy(cls, "map_sync") as wait, Spy(cls, "read_mapped") as copy:
            t0 = time.perf_counter()
            pending = r.submit(gm, cam)
            t1 = time.perf_counter()
            res = pending.result()
            t2 = time.perf_counter()
        rows.append(
            {
                "wall": (t2 - t0) * 1e3,
                "python_submit": (t1 - t0) * 1e3,
                "wait_and_map": wait.total * 1e3,
                "copy_out": copy.total * 1e3,
                "assemble": (t2 - t1 - wait.total - copy.total) * 1e3,
                "gpu_passes": sum(res.times_ms.values()),
            }
        )
    med = {k: statistics.median(row[k] for row in rows) for k in rows[0]}
    med["not_gpu"] = med["wall"] - med["gpu_passes"]
    return {"width": w, "height": h, "runs": runs, "median_ms": med}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="512x512,1920x1080")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    add_reads_option(ap)
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    if args.quick:
        args.sizes, args.runs = "128x128", 3
    r = Renderer(reads=args.reads)
    require_timestamps(r)
    results = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.lower().split("x"))
        row = measure(r, w, h, args.runs)
        results.append(row)
        m = row["median_ms"]
        print(
            f"{w}x{h}: wall {m['wall']:.1f} ms = GPU passes {m['gpu_passes']:.1f} + {m['not_gpu']:.1f} ms: "
            f"Python before submit {m['python_submit']:.1f}, wait + map {m['wait_and_map']:.1f}, "
            f"copy out {m['copy_out']:.1f}, assemble {m['assemble']:.2f}"
        )
    path = out_path(args.out, args.quick and args.out is None, "call_overhead.json")
    write_json(path, {"run": run_record("call_overhead.py", argv, r), "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
