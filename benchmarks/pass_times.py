"""Per-pass GPU times of the default settings on the demo scene.

    python benchmarks/pass_times.py [--sizes 512x512,1920x1080] [--runs 7] [--resolution half]
                                    [--out benchmarks/results/pass_times.json]

Warms up (the first dispatch of a pipeline includes shader compilation), then
reports the median and minimum over `--runs` of the timestamp-query time of
each pass that ran (G-buffer, downsample, HBAO, all blur dispatches, upsample) and the whole call's wall time
(passes and read-back of the AO; the mesh is uploaded once beforehand).  Prints the adapter; writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer

# every pass a mesh render may run (0 for one that did not)
PASSES = ("gbuffer", "linearize_depth", "downsample", "hbao", "blur", "upsample")


def measure(renderer: Renderer, width: int, height: int, runs: int, settings: hb.Settings) -> dict:
    scene, cam = hb.demo_scene(), hb.demo_camera(width, height)
    mesh = renderer.upload(scene)
    for _ in range(2):
        renderer.render(mesh, cam, settings)
    rows = [renderer.render(mesh, cam, settings) for _ in range(runs)]
    out = {"width": width, "height": height, "runs": runs}
    for key in PASSES:
        vals = [r.times_ms.get(key, 0.0) for r in rows] if renderer.has_timestamps else []
        out[f"{key}_ms_median"] = statistics.median(vals) if vals else None
        out[f"{key}_ms_min"] = min(vals) if vals else None
    out["wall_ms_median"] = statistics.median(r.wall_ms for r in rows)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="512x512,1920x1080")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--resolution", choices=("full", "half", "quarter"), help="default: Settings()'s")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "pass_times.json"))
    _bench.add_reads_option(ap)
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    r = Renderer(reads=args.reads)
    info = r.adapter_info
    adapter = f"{info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')})"
    print(f"adapter: {adapter}")
    settings = hb.Settings() if args.resolution is None else hb.Settings(resolution=args.resolution)
    results = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.lower().split("x"))
        row = measure(r, w, h, args.runs, settings)
        results.append(row)
        ran = [k for k in PASSES if row[f"{k}_ms_median"]]
        print(
            f"{w}x{h}: "
            + ", ".join(f"{k} {row[f'{k}_ms_median']:.2f} ms" for k in ran)
            + f" (medians of {args.runs}); wall {row['wall_ms_median']:.1f} ms"
        )
    doc = {
        "adapter": adapter,
        "reads": r.reads,
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "load_average": os.getloadavg(),
        "settings": settings.__dict__,
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "results": results,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=2)
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
