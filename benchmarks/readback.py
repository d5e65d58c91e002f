"""The same AO frame with and without read-back: what Renderer.encode_ao saves.

A depth texture already on the GPU (the linear depth of the demo scene, r32float,
as a renderer would leave it) and an r32float AO texture; three ways to fill it,
interleaved (one of each per round, so load drift hits all alike):
  gpu        encode_ao(depth -> out), submit, wait for the GPU: no read-back;
  ao_read    the same, plus the AO copied out and mapped (queue.read_texture);
  numpy      what a texture user had before encode_ao: the depth read back,
             render_gbuffer_input (upload, AO, read back), the AO uploaded to out.
Per mode: wall time (median, min) and the GPU time from timestamps (empty
compute passes with timestamp writes bracket the recorded work; for 'numpy' the
AO passes' own timestamps, the transfers are outside them).  Every mode ends with
the same 16-byte map of the timestamps, which is also how it waits for the GPU.  saving_ms: the
median wall time of each read-back mode minus that of 'gpu'.

  PYTHONPATH=. python benchmarks/readback.py            # 512 and 1024 px, 9 rounds
  PYTHONPATH=. python benchmarks/readback.py --quick    # 96 px, 3 rounds, temp folder

The full run writes benchmarks/results/readback.json (--out PATH elsewhere).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import wgpu
from _bench import out_path, require_timestamps, run_record, stats, write_json

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer

TU = wgpu.TextureUsage
FULL_RUN = dict(sizes=(512, 1024), rounds=9)
QUICK_RUN = dict(sizes=(96,), rounds=3)
SETTINGS = hb.Settings.preset("medium", radius=0.5)
MODES = ("gpu", "ao_read", "numpy")


class Frame:
    """The textures of one size: the depth (and its NumPy copy's projection), the AO out."""

    def __init__(self, r: Renderer, size: int):
        mesh, self.cam = hb.demo_scene(), hb.demo_camera(size, size)
        g = r.render(mesh, self.cam, SETTINGS.replace(depth_encoding="linear"), intermediates=True).gbuffer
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


def _wait(r: Renderer, f: Frame, enc=None) -> np.ndarray:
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


def _mark(enc, f: Frame, i: int) -> None:
    """An empty compute pass writing timestamp i (0: before the work, 1: after)."""
    key = "beginning_of_pass_write_index" if i == 0 else "end_of_pass_write_index"
    enc.begin_compute_pass(timestamp_writes={"query_set": f.query, key: i}).end()


def _read(r: Renderer, f: Frame, tex) -> np.ndarray:
    raw = r.device.queue.read_texture(
        {"texture": tex}, {"bytes_per_row": -(-f.size * 4 // 256) * 256}, (f.size,) * 2 + (1,)
    )
    return np.frombuffer(raw, np.float32).reshape(f.size, -1)[:, : f.size]


def run_mode(r: Renderer, f: Frame, mode: str) -> tuple[float, float]:
    """(wall ms, GPU ms) of one frame in `mode`."""
    d = r.device
    t0 = time.perf_counter()
    if mode == "numpy":
        depth = _read(r, f, f.depth)
        res = r.render_gbuffer_input(
            None, np.where(depth > 0, depth, np.nan), f.cam, SETTINGS.replace(depth_encoding="linear")
        )
        d.queue.write_texture({"texture": f.out}, res.ao, {"bytes_per_row": f.size * 4}, (f.size, f.size, 1))
        _wait(r, f)
        return (time.perf_counter() - t0) * 1e3, sum(res.times_ms.values())
    enc = d.create_command_encoder()
    _mark(enc, f, 0)
    r.encode_ao(enc, f.depth, f.cam, f.out, settings=SETTINGS, depth_kind="linear")
    _mark(enc, f, 1)
    enc.resolve_query_set(f.query, 0, 2, f.resolve, 0)
    ts = _wait(r, f, enc)
    if mode == "ao_read":
        _read(r, f, f.out)
    return (time.perf_counter() - t0) * 1e3, float(ts[1] - ts[0]) / 1e6


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="96 px, 3 rounds, results to a temporary folder")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    cfg = QUICK_RUN if args.quick else FULL_RUN
    r = Renderer()
    require_timestamps(r)
    rows = []
    for size in cfg["sizes"]:
        f = Frame(r, size)
        for mode in MODES:
            run_mode(r, f, mode)  # warm-up: pipelines, targets, staging buffers
        wall, gpu = {m: [] for m in MODES}, {m: [] for m in MODES}
        for _ in range(cfg["rounds"]):
            for mode in MODES:
                w, g = run_mode(r, f, mode)
                wall[mode].append(w)
                gpu[mode].append(g)
        row = {
            "size": size,
            "wall_ms": {m: stats(v) for m, v in wall.items()},
            "gpu_ms": {m: stats(v) for m, v in gpu.items()},
        }
        base = row["wall_ms"]["gpu"]["median"]
        row["saving_ms"] = {m: row["wall_ms"][m]["median"] - base for m in MODES[1:]}
        rows.append(row)
        print(f"{size} px: wall median " + ", ".join(f"{m} {row['wall_ms'][m]['median']:.1f} ms" for m in MODES)
              + "; saved vs " + ", ".join(f"{m} {v:.1f} ms" for m, v in row["saving_ms"].items()))  # fmt: skip
    doc = {"meta": {**run_record("readback.py", argv, r), "settings": "preset medium, radius 0.5"}, "rows": rows}
    write_json(out_path(args.out, args.quick, "readback.json"), doc)
    return doc


if __name__ == "__main__":
    main()
