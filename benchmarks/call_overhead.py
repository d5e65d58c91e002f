"""Where a call's time goes besides the passes' GPU time: one call split into its
parts, what read-back costs, and a fresh process's first seconds.

    python benchmarks/call_overhead.py                 # split: 512x512 and 1920x1080, default settings
    python benchmarks/call_overhead.py readback        # encode_ao with and without read-back: 512 and 1024 px
    python benchmarks/call_overhead.py startup         # 3 fresh processes, the demo scene at 512x512
    python benchmarks/call_overhead.py [PART] --quick  # tiny sizes, few runs, into a temporary folder

split (the default part; benchmarks/results/call_overhead.json): for renders of the
  demo scene (the mesh uploaded once, as a batch does), each call is split into:
  Python before submission (checks, constants, bind groups, encoding:
  `Renderer.submit` up to `queue.submit`), waiting for the GPU and mapping the staging
  buffers (`map_sync`), copying the mapped bytes out (`read_mapped`) and assembling the
  arrays, against the GPU time of the passes (timestamp queries).  Medians over --runs.

readback (benchmarks/results/readback.json): the same AO frame with and without
  read-back, what Renderer.encode_ao saves.  A depth texture already on the GPU (the
  linear depth of the demo scene, r32float, as a renderer would leave it) and an
  r32float AO texture; three ways to fill it, interleaved (one of each per round, so
  load drift hits all alike):
    gpu        encode_ao(depth -> out), submit, wait for the GPU: no read-back;
    ao_read    the same, plus the AO copied out and mapped (queue.read_texture);
    numpy      what a texture user had before encode_ao: the depth read back,
               render_gbuffer_input (upload, AO, read back), the AO uploaded to out.
  Per mode: wall time (median, min) and the GPU time from timestamps (empty compute
  passes with timestamp writes bracket the recorded work; for 'numpy' the AO passes'
  own timestamps, the transfers are outside them).  Every mode ends with the same
  16-byte map of the timestamps, which is also how it waits for the GPU.  saving_ms:
  the median wall time of each read-back mode minus that of 'gpu'.

startup (benchmarks/results/startup.json): where a fresh `hbao-wgpu render` process's
  first seconds go.  Each run is a new Python process (nothing cached in memory) that
  times, in order: importing the CLI, creating the device (adapter and device
  request), loading and framing the scene, the first render, and a second, identical
  render.  During the first render it also adds up the time spent in the device's
  shader-module and pipeline creation calls (wrapped on wgpu's device class; nothing
  in the package changes), which is the shader compilation as wgpu reports it (a
  driver may finish some of it at the first dispatch, which then shows in the rest of
  the first render).  Medians over the runs.

Each part writes JSON with the run's record (--out elsewhere; --quick: a temporary folder).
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

REPO = Path(__file__).resolve().parent.parent
if (REPO / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(REPO))  # a source checkout: measure the checkout's package
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import wgpu  # noqa: E402
from _bench import ROOT, add_reads_option, out_path, require_timestamps, run_record, stats, write_json  # noqa: E402

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer  # noqa: E402

# --- split: one call's wall time in its parts -----------------------------------------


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


def run_split(args, argv) -> dict:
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
    return {"run": run_record("call_overhead.py", argv, r), "results": results}


# --- readback: encode_ao with and without read-back -----------------------------------

TU = wgpu.TextureUsage
READBACK_FULL = dict(sizes=(512, 1024), rounds=9)
READBACK_QUICK = dict(sizes=(96,), rounds=3)
READBACK_SETTINGS = hb.Settings.preset("medium", radius=0.5)
READBACK_MODES = ("gpu", "ao_read", "numpy")


class TextureFrame:
    """The textures of one size: the depth (and its NumPy copy's projection), the AO out."""

    def __init__(self, r: Renderer, size: int):
        mesh, self.cam = hb.demo_scene(), hb.demo_camera(size, size)
        g = r.render(mesh, self.cam, READBACK_SETTINGS.replace(depth_encoding="linear"), intermediates=True).gbuffer
        depth = np.where(np.sum(g[..., :3] ** 2, -1) > 0.25, g[..., 3], 0.0).astype(np.float32)  # 0: background
        usage = TU.TEXTURE_BINDING | TU.COPY_DST | TU.COPY_SRC
        self.depth = r.device.create_texture(size=(size, size, 1), format="r32float", usage=usage)
        r.device.queue.write_texture({"texture": self.depth}, depth, {"bytes_per_row": size * 4}, (size, size, 1))
        usage = TU.STORAGE_BINDING | TU.COPY_SRC | TU.COPY_DST
        self.out = r.device.create_texture(size=(size, size, 1), format="r32float", usage=usage)
        self.size = size
        q = r.device
        self.query = q.create_query_set(type="timestamp", count=2)
        self.resolve = q.create_buffer(size=16, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC)
        self.times = q.create_buffer(size=16, usage=wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST)


def _wait(r: Renderer, f: TextureFrame, enc=None) -> np.ndarray:
    """Submit `enc` (or an empty encoder) with a copy of the 16 timestamp bytes and map
    them: returns once the GPU has done everything submitted before (the only sync
    this wgpu-py offers: its on_submitted_work_done_sync fails) with the two stamps."""
    enc = enc or r.device.create_command_encoder()
    enc.copy_buffer_to_buffer(f.resolve, 0, f.times, 0, 16)
    r.device.queue.submit([enc.finish()])
    f.times.map_sync(wgpu.MapMode.READ)
    try:
        return np.frombuffer(f.times.read_mapped(0, 16, copy=True), np.uint64)
    finally:
        f.times.unmap()


def _mark(enc, f: TextureFrame, i: int) -> None:
    """An empty compute pass writing timestamp i (0: before the work, 1: after)."""
    key = "beginning_of_pass_write_index" if i == 0 else "end_of_pass_write_index"
    enc.begin_compute_pass(timestamp_writes={"query_set": f.query, key: i}).end()


def _read(r: Renderer, f: TextureFrame, tex) -> np.ndarray:
    raw = r.device.queue.read_texture(
        {"texture": tex}, {"bytes_per_row": -(-f.size * 4 // 256) * 256}, (f.size,) * 2 + (1,)
    )
    return np.frombuffer(raw, np.float32).reshape(f.size, -1)[:, : f.size]


def run_mode(r: Renderer, f: TextureFrame, mode: str) -> tuple[float, float]:
    """(wall ms, GPU ms) of one frame in `mode`."""
    d = r.device
    t0 = time.perf_counter()
    if mode == "numpy":
        depth = _read(r, f, f.depth)
        res = r.render_gbuffer_input(
            None, np.where(depth > 0, depth, np.nan), f.cam, READBACK_SETTINGS.replace(depth_encoding="linear")
        )
        d.queue.write_texture({"texture": f.out}, res.ao, {"bytes_per_row": f.size * 4}, (f.size, f.size, 1))
        _wait(r, f)
        return (time.perf_counter() - t0) * 1e3, sum(res.times_ms.values())
    enc = d.create_command_encoder()
    _mark(enc, f, 0)
    r.encode_ao(enc, f.depth, f.cam, f.out, settings=READBACK_SETTINGS, depth_kind="linear")
    _mark(enc, f, 1)
    enc.resolve_query_set(f.query, 0, 2, f.resolve, 0)
    ts = _wait(r, f, enc)
    if mode == "ao_read":
        _read(r, f, f.out)
    return (time.perf_counter() - t0) * 1e3, float(ts[1] - ts[0]) / 1e6


def run_readback(args, argv) -> dict:
    cfg = READBACK_QUICK if args.quick else READBACK_FULL
    r = Renderer()
    require_timestamps(r)
    rows = []
    for size in cfg["sizes"]:
        f = TextureFrame(r, size)
        for mode in READBACK_MODES:
            run_mode(r, f, mode)  # warm-up: pipelines, targets, staging buffers
        wall, gpu = {m: [] for m in READBACK_MODES}, {m: [] for m in READBACK_MODES}
        for _ in range(cfg["rounds"]):
            for mode in READBACK_MODES:
                w, g = run_mode(r, f, mode)
                wall[mode].append(w)
                gpu[mode].append(g)
        row = {
            "size": size,
            "wall_ms": {m: stats(v) for m, v in wall.items()},
            "gpu_ms": {m: stats(v) for m, v in gpu.items()},
        }
        base = row["wall_ms"]["gpu"]["median"]
        row["saving_ms"] = {m: row["wall_ms"][m]["median"] - base for m in READBACK_MODES[1:]}
        rows.append(row)
        walls = ", ".join(f"{m} {row['wall_ms'][m]['median']:.1f} ms" for m in READBACK_MODES)
        saved = ", ".join(f"{m} {v:.1f} ms" for m, v in row["saving_ms"].items())
        print(f"{size} px: wall median {walls}; saved vs {saved}")
    return {"meta": {**run_record("call_overhead.py", argv, r), "settings": "preset medium, radius 0.5"}, "rows": rows}


# --- startup: a fresh process's first seconds -----------------------------------------

STARTUP_STEPS = ("import", "device", "compile_in_device", "scene", "first_render", "compile_in_first", "second_render")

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


def one_run(width: int, height: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the checkout's package
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(width), str(height)], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_startup(args, argv) -> dict:
    runs, size = (1, (64, 64)) if args.quick else (args.runs, tuple(args.size))
    load_start = list(os.getloadavg())
    results = [one_run(*size) for _ in range(runs)]
    words = sys.argv[1:] if argv is None else list(argv)
    doc = {
        "command": " ".join(["python benchmarks/call_overhead.py", *words]),
        "adapter": results[0]["adapter"],
        "reads": results[0]["reads"],
        "cpu_count": os.cpu_count(),
        "load_average_start": load_start,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "size": list(size),
        "runs": runs,
        "pipelines": results[0]["pipelines"],
        "seconds": {
            k: {"median": statistics.median(r[k] for r in results), "all": [r[k] for r in results]}
            for k in STARTUP_STEPS
        },
    }
    for k in STARTUP_STEPS:
        print(f"{k:>18}: {doc['seconds'][k]['median']:.2f} s")
    return doc


# --- the command line -----------------------------------------------------------------

#: part -> (its committed results file, its function)
PARTS = {
    "split": ("call_overhead.json", run_split),
    "readback": ("readback.json", run_readback),
    "startup": ("startup.json", run_startup),
}


def parse_args(argv: list[str]):
    """`argv` with its part first ('split' where it names none)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="part", required=True)
    parts = {}
    for name, (results, _) in PARTS.items():
        p = parts[name] = sub.add_parser(name, help=f"writes benchmarks/results/{results}")
        p.add_argument("--quick", action="store_true", help="tiny sizes, few runs, into a temporary folder")
        p.add_argument("--out", default=None, help=f"JSON path (default benchmarks/results/{results})")
    parts["split"].add_argument("--sizes", default="512x512,1920x1080")
    parts["split"].add_argument("--runs", type=int, default=7)
    add_reads_option(parts["split"])
    parts["startup"].add_argument("--runs", type=int, default=3, help="fresh processes")
    parts["startup"].add_argument("--size", type=int, nargs=2, default=(512, 512), metavar=("W", "H"))
    return ap.parse_args(argv)


def main(argv=None) -> int:
    words = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(words if words[:1] and words[0] in PARTS else ["split", *words])
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    doc = PARTS[args.part][1](args, argv)
    write_json(out_path(args.out, args.quick, PARTS[args.part][0]), doc)  # prints "wrote PATH" last
    return 0


if __name__ == "__main__":
    sys.exit(main())
