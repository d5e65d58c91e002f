"""How close the HBAO pass is to its gather ceiling: HBAO pass time / the time of a
kernel that makes only its texture loads.

    python benchmarks/gather_ceiling.py            # 512x512 and 1920x1080, ~4 min on lavapipe (2 cores)
    python benchmarks/gather_ceiling.py --quick    # 64x64, 2 runs, writes to a temporary folder

The ceiling kernel (benchmarks/gather_ceiling.wgsl) reads, per pixel, exactly what
wgsl/hbao.wgsl reads: the G-buffer texel (background early-out), the centre's view
z, the noise texel, and for each direction the same samples (same r_px clamp,
n_steps, step_px, rotation, jitter, floor() texel, `break` at the image edge) from
the same r32float view-z texture, with the HBAO pass's own bind-group layouts and
workgroup size; it sums the loaded values and writes the sum.  It is bound to the
renderer's own textures, which a normal render of the demo scene fills just
before each ceiling dispatch.

For each setting (the defaults and hbao_wgpu.settings.PRESETS, blur off) and size,
every run renders once (AOResult.times_ms['hbao'], timestamp queries) and then
times the ceiling kernel (timestamp queries), settings interleaved within a run:
HBAO and ceiling are measured alternately in the same process.  Reported: medians
and minima of both and the ratio hbao / ceiling (median of the per-run ratios),
i.e. how many times the full pass costs over its loads alone.
"""

from __future__ import annotations

import argparse
import re
import statistics
from pathlib import Path

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script
import numpy as np
import wgpu

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.gpu.passes import params_buffer
from hbao_wgpu.gpu.resources import NOISE_SIZE
from hbao_wgpu.gpu.shaders import shader_source
from hbao_wgpu.params import WORKGROUP_SIZE, gpu_constants, hbao_constants, resolution_factor
from hbao_wgpu.settings import PRESETS

KERNEL = Path(__file__).with_suffix(".wgsl")
# the override constants of gather_ceiling.wgsl and its includes (RES_FACTOR: only where not full resolution)
OVERRIDES = ("DIRECTIONS", "STEPS", "ROTATE", "JITTER", "NOISE_SIZE", "RES_FACTOR")
_INCLUDE = re.compile(r'^#include "([A-Za-z0-9_]+)\.wgsl"\s*$', re.MULTILINE)


def compared_settings() -> dict:
    """The settings compared: the defaults and every preset, all with the blur off
    (it is no part of the HBAO pass)."""
    names = [n for n in PRESETS if n != "custom"]
    return {"default": hb.Settings(blur="none"), **{n: hb.Settings.preset(n, blur="none") for n in names}}


class Ceiling:
    """The gather-ceiling kernel on a renderer's device, with the HBAO pass's
    bind-group layouts, its own constants buffer, output texture and query set."""

    def __init__(self, renderer: Renderer):
        self.r = renderer
        d = self.device = renderer.device
        hbao = next(p for p in renderer.ao_passes if p.name == "hbao")
        self.layouts = hbao.layouts
        code = _INCLUDE.sub(lambda m: shader_source(m.group(1)), KERNEL.read_text())
        self.module = d.create_shader_module(code=code, label="gather ceiling")
        self.pipeline_layout = d.create_pipeline_layout(bind_group_layouts=self.layouts, label="gather ceiling")
        self.params = params_buffer(d)
        self._pipes: dict = {}
        self._out: dict = {}
        if renderer.has_timestamps:
            self.query_set = d.create_query_set(type="timestamp", count=2, label="ceiling time")
            self.query_buf = d.create_buffer(size=16, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC)
            self.read_buf = d.create_buffer(size=16, usage=wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST)

    def pipeline(self, settings: hb.Settings):
        c = hbao_constants(settings, NOISE_SIZE)
        constants = {k: c[k] for k in OVERRIDES if k in c}
        key = tuple(sorted(constants.items()))
        if key not in self._pipes:
            self._pipes[key] = self.device.create_compute_pipeline(
                layout=self.pipeline_layout,
                compute={"module": self.module, "entry_point": "main", "constants": constants},
                label=f"gather ceiling {key}",
            )
        return self._pipes[key]

    def output(self, w: int, h: int):
        if (w, h) not in self._out:
            tex = self.device.create_texture(
                size=(w, h, 1),
                format="r32float",
                usage=wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC,
                label=f"ceiling out {w}x{h}",
            )
            self._out[(w, h)] = tex
        return self._out[(w, h)]

    def encode(self, camera: hb.Camera, settings: hb.Settings, timed: bool):
        """A command encoder holding the ceiling dispatch over the renderer's
        textures of this size (filled by the last render at this size), at the AO
        resolution, with the constants the HBAO pass gets."""
        f, d, proj = resolution_factor(settings), self.device, Projection.from_camera(camera)
        t = self.r.resources.targets_for(camera.width, camera.height, f)
        d.queue.write_buffer(self.params, 0, gpu_constants(settings, proj, camera.width, camera.height, f).tobytes())
        w, h = t.low_width, t.low_height
        g0 = d.create_bind_group(
            layout=self.layouts[0],
            entries=[
                {"binding": 0, "resource": {"buffer": self.params}},
                {"binding": 1, "resource": t.view(t.view_z_low)},
            ],
        )
        g1 = d.create_bind_group(
            layout=self.layouts[1],
            entries=[
                {"binding": 0, "resource": t.view(t.gbuffer)},
                {"binding": 1, "resource": self.r.resources.noise_view(settings.noise, settings.noise_seed)},
                {"binding": 2, "resource": self.output(w, h).create_view()},
                # the HBAO layout's layer-2 view z: one layer here, so layer 1's, never read
                {"binding": 3, "resource": t.view(t.view_z_low)},
            ],
        )
        enc = d.create_command_encoder(label="gather ceiling")
        ts = {"query_set": self.query_set, "beginning_of_pass_write_index": 0, "end_of_pass_write_index": 1}
        cp = enc.begin_compute_pass(timestamp_writes=ts if timed else None, label="gather ceiling")
        cp.set_pipeline(self.pipeline(settings))
        cp.set_bind_group(0, g0)
        cp.set_bind_group(1, g1)
        cp.dispatch_workgroups(-(-w // WORKGROUP_SIZE), -(-h // WORKGROUP_SIZE), 1)
        cp.end()
        return enc

    def time_ms(self, camera: hb.Camera, settings: hb.Settings) -> float:
        """GPU time of one ceiling dispatch, ms (timestamp queries, nanoseconds in wgpu-native)."""
        enc = self.encode(camera, settings, timed=True)
        enc.resolve_query_set(self.query_set, 0, 2, self.query_buf, 0)
        enc.copy_buffer_to_buffer(self.query_buf, 0, self.read_buf, 0, 16)
        self.device.queue.submit([enc.finish()])
        self.read_buf.map_sync(wgpu.MapMode.READ)
        try:
            t0, t1 = np.frombuffer(self.read_buf.read_mapped(0, 16, copy=True), np.uint64).astype(np.float64)
        finally:
            self.read_buf.unmap()
        return max(t1 - t0, 0.0) / 1e6

    def sums(self, camera: hb.Camera, settings: hb.Settings) -> np.ndarray:
        """(H, W) float32 at the AO resolution: what the kernel wrote (the per-pixel sum
        of the loaded view z; 1 where the HBAO pass writes 1 without marching)."""
        enc = self.encode(camera, settings, timed=False)
        t = self.r.resources.targets_for(camera.width, camera.height, resolution_factor(settings))
        w, h = t.low_width, t.low_height
        bpr = -(-w * 4 // 256) * 256
        buf = self.device.create_buffer(size=bpr * h, usage=wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST)
        enc.copy_texture_to_buffer(
            {"texture": self.output(w, h)}, {"buffer": buf, "bytes_per_row": bpr, "rows_per_image": h}, (w, h, 1)
        )
        self.device.queue.submit([enc.finish()])
        buf.map_sync(wgpu.MapMode.READ)
        try:
            raw = np.frombuffer(buf.read_mapped(0, bpr * h, copy=True), np.uint8)
        finally:
            buf.unmap()
        return raw.reshape(h, bpr)[:, : w * 4].copy().view(np.float32)


def measure(renderer: Renderer, ceiling: Ceiling, mesh, size, settings: dict, runs: int) -> list[dict]:
    """Per setting: HBAO and ceiling times over `runs` rounds after one warm-up round
    (shader compilation); each round renders every setting, then its ceiling."""
    w, h = size
    cam = hb.demo_camera(w, h)
    times = {name: ([], []) for name in settings}
    for i in range(runs + 1):
        for name, s in settings.items():
            hbao_ms = renderer.render(mesh, cam, s).times_ms["hbao"]  # also refills the textures the ceiling reads
            ceil_ms = ceiling.time_ms(cam, s)
            if i:
                times[name][0].append(hbao_ms)
                times[name][1].append(ceil_ms)
    rows = []
    for name, (hb_t, c_t) in times.items():
        s = settings[name]
        row = {"size": f"{w}x{h}", "setting": name, "resolution": s.resolution, "directions": s.directions}
        row["steps"] = s.steps
        row.update(max_radius_px=s.max_radius_px, hbao_ms=_bench.stats(hb_t), ceiling_ms=_bench.stats(c_t))
        row["ratio_median"] = statistics.median(a / b for a, b in zip(hb_t, c_t, strict=True))
        row["ratio_of_minima"] = min(hb_t) / min(c_t)
        rows.append(row)
        print(
            f"{w}x{h} {name:8s} d{s.directions:<2d} s{s.steps:<2d} {s.resolution:7s}: "
            f"hbao {row['hbao_ms']['median']:9.2f} ms, "
            f"ceiling {row['ceiling_ms']['median']:9.2f} ms, ratio {row['ratio_median']:.2f} (median of {runs})"
        )
    return rows


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="512x512,1920x1080", help="WxH,WxH,...")
    ap.add_argument("--runs", default="5,3", help="measured rounds per size (one number, or one per size)")
    ap.add_argument(
        "--skip",
        default="",
        help="SIZE:SETTING pairs not measured (too slow on lavapipe), comma-separated",
    )
    ap.add_argument("--quick", action="store_true", help="smoke run: 64x64, 2 rounds, output to a temporary folder")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/gather_ceiling.json)")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.runs, args.skip = "64x64", "2", ""
    args.sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes.split(",")]
    runs = [int(v) for v in args.runs.split(",")]
    if len(runs) not in (1, len(args.sizes)) or min(runs) < 1:
        ap.error(f"--runs must be one positive count or one per size ({len(args.sizes)}), got {args.runs!r}")
    args.runs = runs * len(args.sizes) if len(runs) == 1 else runs
    args.skip = {tuple(p.split(":")) for p in args.skip.split(",") if p}
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = _bench.out_path(args.out, args.quick, "gather_ceiling.json")
    renderer = Renderer()
    _bench.require_timestamps(renderer)
    doc = _bench.run_record("gather_ceiling.py", argv, renderer)
    print(f"adapter: {doc['adapter'].get('device')} ({doc['adapter'].get('backend_type')})")
    ceiling, mesh, rows, skipped = Ceiling(renderer), renderer.upload(hb.demo_scene()), [], []
    for (w, h), runs in zip(args.sizes, args.runs, strict=True):
        chosen = {n: s for n, s in compared_settings().items() if (f"{w}x{h}", n) not in args.skip}
        skipped += [f"{w}x{h}:{n}" for n in compared_settings() if n not in chosen]
        rows += measure(renderer, ceiling, mesh, (w, h), chosen, runs)
    doc.update(
        scene="demo_scene / demo_camera, radius 0.5, blur off",
        ratio="hbao_ms / ceiling_ms: median of the per-run ratios (both timed alternately in the same run)",
        skipped=skipped,
        results=rows,
    )
    _bench.write_json(out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
