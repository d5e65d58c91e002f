"""Where a fresh `hbao-wgpu render` process's first seconds go.

    python benchmarks/startup.py              # 3 fresh processes, the demo scene at 512x512
    python benchmarks/startup.py --quick      # 1 process, 64x64, into a temporary folder

Each run is a new Python process (nothing cached in memory) that times, in order:
importing the CLI, creating the device (adapter and device request), loading and
framing the scene, the first render, and a second, identical render.  During the first
render it also adds up the time spent in the device's shader-module and pipeline
creation calls (wrapped on wgpu's device class; nothing in the package changes),
which is the shader compilation as wgpu reports it (a driver may finish some of it at
the first dispatch, which then shows in the rest of the first render).  Medians over the runs; JSON to
benchmarks/results/startup.json (or --out).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import RESULTS, ROOT, out_path, write_json  # noqa: E402

STEPS = ("import", "device", "compile_in_device", "scene", "first_render", "compile_in_first", "second_render")

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import hbao_wgpu.cli  # noqa: F401  (what `hbao-wgpu` imports first)
import hbao_wgpu as hb
from hbao_wgpu.framing import frame_bounds
from hbao_wgpu.gpu import Renderer
from wgpu.backends.wgpu_native import GPUDevice as cls
spent = {"in_device": 0.0, "in_first": 0.0}
phase = ["in_device"]
for name in ("create_shader_module", "create_compute_pipeline", "create_render_pipeline", "create_pipeline_layout"):
    f = getattr(cls, name)
    def timed(self, *a, _f=f, **k):
        s = time.perf_counter()
        try:
            return _f(self, *a, **k)
        finally:
            spent[phase[0]] += time.perf_counter() - s
    setattr(cls, name, timed)
t1 = time.perf_counter()
r = Renderer()
t2 = time.perf_counter()
soup = hb.to_soup(hb.demo_scene())
frame_bounds(soup)
cam = hb.demo_camera(int(sys.argv[1]), int(sys.argv[2]))
t3 = time.perf_counter()
phase[0] = "in_first"
r.render(soup, cam)
t4 = time.perf_counter()
r.render(soup, cam)
t5 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "device": t2 - t1, "scene": t3 - t2, "first_render": t4 - t3,
                  "compile_in_device": spent["in_device"], "compile_in_first": spent["in_first"],
                  "second_render": t5 - t4, "pipelines": r.pipeline_builds,
                  "adapter": r.adapter_info, "reads": r.reads}))
"""


def _stats(values: list) -> dict:
    return {"median": statistics.median(values), "all": values}


def one_run(width: int, height: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the checkout's package
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(width), str(height)], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--size", type=int, nargs=2, default=(512, 512), metavar=("W", "H"))
    ap.add_argument("--quick", action="store_true", help="1 run at 64x64, into a temporary folder")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    runs, size = (1, (64, 64)) if args.quick else (args.runs, tuple(args.size))
    load_start = list(os.getloadavg())
    results = [one_run(*size) for _ in range(runs)]
    doc = {
        "command": "python benchmarks/startup.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "adapter": results[0]["adapter"],
        "reads": results[0]["reads"],
        "cpu_count": os.cpu_count(),
        "load_average_start": load_start,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "load_average_end": list(os.getloadavg()),
        "size": list(size),
        "runs": runs,
        "pipelines": results[0]["pipelines"],
        "seconds": {
            k: {"median": statistics.median(r[k] for r in results), "all": [r[k] for r in results]} for k in STEPS
        },
    }
    for k in STEPS:
        print(f"{k:>18}: {doc['seconds'][k]['median']:.2f} s")
    write_json(out_path(args.out, args.quick, "startup.json"), doc)  # prints "wrote PATH" last
    return 0


if __name__ == "__main__":
    assert RESULTS.is_dir()
    sys.exit(main())
