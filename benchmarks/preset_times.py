"""Pass times of every preset at every AO resolution, with the adapter's name: the
table the speed issue asks of a real GPU (1920x1080, each preset x full / half /
quarter).

    python benchmarks/preset_times.py                      # 1920x1080, 5 runs each; minutes on a GPU, ~15 on lavapipe
    python benchmarks/preset_times.py --out $OUT/preset_times.json   # on a lent device machine
    python benchmarks/preset_times.py --quick              # 64x64, 1 run, output to a temporary folder

For the defaults and each preset (layers as the preset has it: 'auto' probes the
demo scene and marches two layers there) at each resolution: two warm-up renders
(shader compilation), then the median and minimum over --runs of each pass's
timestamp time (AOResult.times_ms: whichever passes that setting runs) and of the
whole call's wall time, and the layers and resolution the render used.  Writes JSON
with the run's record (command, commit, adapter, CPUs, load, date).  Without
timestamp queries only the wall times are there.
"""

from __future__ import annotations

import argparse
import statistics
import sys

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.settings import PRESETS, RESOLUTIONS


def settings_table() -> dict[str, hb.Settings]:
    """'NAME/RESOLUTION' -> Settings: the defaults and every preset at every resolution."""
    out = {}
    for res in RESOLUTIONS:
        out[f"defaults/{res}"] = hb.Settings(resolution=res)
        for name in PRESETS:
            if name != "custom":
                out[f"{name}/{res}"] = hb.Settings.preset(name, resolution=res)
    return out


def measure(renderer: Renderer, mesh, camera: hb.Camera, settings: hb.Settings, runs: int) -> dict:
    for _ in range(2):
        renderer.render(mesh, camera, settings)
    got = [renderer.render(mesh, camera, settings) for _ in range(runs)]
    passes = sorted({k for r in got for k in r.times_ms})
    row: dict = {"layers": got[-1].layers, "resolution": got[-1].resolution}
    row["passes_ms"] = {k: _bench.stats([r.times_ms.get(k, 0.0) for r in got]) for k in passes}
    row["gpu_ms_median"] = statistics.median(sum(r.times_ms.values()) for r in got)
    row["wall_ms"] = _bench.stats([r.wall_ms for r in got])
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="1920x1080", help="WxH")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--only", default=None, help="comma-separated NAME/RESOLUTION keys (default: all)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 64x64, 1 run, output to a temporary folder")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/preset_times.json)")
    _bench.add_reads_option(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.runs = "64x64", 1
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    table = settings_table()
    if args.only:
        keys = args.only.split(",")
        if unknown := sorted(set(keys) - set(table)):
            ap.error(f"--only: unknown {unknown}; choose from {sorted(table)}")
        table = {k: table[k] for k in keys}
    w, h = (int(v) for v in args.size.lower().split("x"))
    out = _bench.out_path(args.out, args.quick, "preset_times.json")
    renderer = Renderer(reads=args.reads)
    doc = _bench.run_record("preset_times.py", argv, renderer)
    print(f"adapter: {doc['adapter'].get('device')} ({doc['adapter'].get('backend_type')})", flush=True)
    mesh, cam = renderer.upload(hb.demo_scene()), hb.demo_camera(w, h)
    rows = []
    for key, s in table.items():
        row = {"setting": key, "size": f"{w}x{h}", **measure(renderer, mesh, cam, s, args.runs)}
        rows.append(row)
        hbao = row["passes_ms"].get("hbao", {}).get("median", float("nan"))
        print(
            f"{key:17s} layers {row['layers']}: hbao {hbao:9.2f} ms, all passes {row['gpu_ms_median']:9.2f} ms, "
            f"call {row['wall_ms']['median']:9.2f} ms (median of {args.runs})",
            flush=True,
        )
    doc.update(scene="demo_scene / demo_camera, each setting as given (blur and layers its own)", results=rows)
    _bench.write_json(out, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
