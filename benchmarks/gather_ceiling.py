"""How close the HBAO pass is to its gather ceiling: HBAO pass time / the time of a
kernel that makes only its texture loads.

    python benchmarks/gather_ceiling.py            # 512x512 and 1920x1080, both read kinds, ~7 min on lavapipe
    python benchmarks/gather_ceiling.py --quick    # 64x64, 2 runs, writes to a temporary folder
    python benchmarks/gather_ceiling.py --reads sampled   # one read kind only (default: both)
    python benchmarks/gather_ceiling.py --floors --only default,nosnap,bare --out F.json   # the estimator's floors

The ceiling kernel (benchmarks/gather_ceiling.wgsl) reads, per pixel, exactly what
wgsl/hbao.wgsl reads: the G-buffer texel (background early-out), the centre's view
z, the noise texel, and for each direction the same samples (same r_px clamp,
n_steps, step_px, rotation, jitter, floor() texel, `break` at the image edge) from
the same r32float view-z texture, with the HBAO pass's own bind-group layouts and
workgroup size; it sums the loaded values and writes the sum.  It is bound to the
renderer's own textures, which a normal render of the demo scene fills just
before each measurement.

How both are timed (the same way, so their ratio is fair): each kernel, the
renderer's own HBAO pass re-encoded alone over the textures the render just filled
and the ceiling over the same textures, runs in a command buffer of its own, right
after an empty marker compute pass; its time is from the marker's end-of-pass
timestamp to its own end-of-pass timestamp.  Not a begin/end pair: on lavapipe a
pass's beginning timestamp is recorded lazily and can land after the pass's work
(hbao_wgpu/gpu/renderer.py pass_times_ms), whereas end-of-pass timestamps flush the
work before them and keep the order, and the marker pass has no work of its own.
Chosen over end-to-end differences inside a frame because the ceiling is no pass of
the frame: a command buffer of its own gives both kernels the same position (after
the same constants upload, the same marker, nothing after them), whatever passes a
setting's frame has before its HBAO pass.  As a check, each kernel's process CPU
time around its submit and wait (time.process_time: lavapipe's threads are this
process's) is recorded too (ratio_cpu), and the HBAO pass's time within the full
frame (AOResult.times_ms['hbao'], frame_hbao_ms): the three agree within noise.

For each setting (the defaults and hbao_wgpu.settings.PRESETS, blur off) and size,
every run renders once, then times the HBAO pass alone and the ceiling (in turn
first), settings interleaved within a run.  Reported: medians and minima of both and
the ratio hbao / ceiling (median of the per-run ratios, with their quartiles), i.e.
how many times the full pass costs over its loads alone.

Both kinds of texture read (Renderer(reads=...): sampled textures, the kind a GPU
gets, and read-only storage textures, the kind a CPU adapter gets) are measured by
default, each with its own renderer on the one device, interleaved round by round:
the ceiling of each makes its own kind of load, so each ratio is that of its own
loads, and `storage_over_sampled` compares the two HBAO passes' times.
"""

from __future__ import annotations

import argparse
import re
import statistics
import time
from pathlib import Path

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script
import numpy as np
import wgpu

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer, request_device
from hbao_wgpu.gpu.passes import Frame, record_steps
from hbao_wgpu.gpu.resources import NOISE_SIZE
from hbao_wgpu.gpu.shaders import READS, shader_source
from hbao_wgpu.params import hbao_constants
from hbao_wgpu.settings import PRESETS

KERNEL = Path(__file__).with_suffix(".wgsl")
# the override constants of gather_ceiling.wgsl and its includes (RES_FACTOR: only where not full resolution)
OVERRIDES = ("DIRECTIONS", "STEPS", "UNROLL_STEPS", "ROTATE", "JITTER", "NOISE_SIZE", "RES_FACTOR", "TILED")
_INCLUDE = re.compile(r'^#include "([A-Za-z0-9_]+)\.wgsl"\s*$', re.MULTILINE)


# compared_settings(floors=True)'s reference rows: not settings anyone is asked to use
FLOORS = {"nosnap": {"snap": False}, "bare": {"snap": False, "attenuation": False}}


def compared_settings(floors: bool = False) -> dict:
    """The settings compared: the defaults and every preset, all with the blur off
    (it is no part of the HBAO pass), one depth layer (the ceiling kernel makes the
    one-layer march's loads; a preset's layers='auto' may march two) and no guard band
    (the kernel marches the image itself).

    floors: also the defaults with less of the estimator (FLOORS), to show how much of
    the ratio the estimator's own steps take: 'nosnap' without snapping and so without
    the per-sample face-plane sine (each sample's ray comes from its unsnapped point, as
    many fma as the texel centre's), 'bare' without the attenuation as well: the
    elevation sine, the horizon update and the per-direction tangent alone."""
    names = [n for n in PRESETS if n != "custom"]
    out = {
        "default": hb.Settings(blur="none"),
        **{n: hb.Settings.preset(n, blur="none", layers=1, guard_band=0.0) for n in names},
    }
    if floors:
        out.update({n: hb.Settings(blur="none", **kw) for n, kw in FLOORS.items()})
    return out


class PassTimer:
    """Times one compute pass in a command buffer of its own: from the end-of-pass
    timestamp of an empty marker pass just before it to its own end-of-pass timestamp
    (the module docstring says why), with the process CPU time of its submit and wait."""

    def __init__(self, device):
        self.device = device
        self.query_set = device.create_query_set(type="timestamp", count=2, label="pass timer")
        self.query_buf = device.create_buffer(size=16, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC)
        self.read_buf = device.create_buffer(size=16, usage=wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST)

    def time_ms(self, enc, encode) -> tuple[float, float]:
        """(GPU ms, process CPU ms) of the pass `encode(enc, timestamp_writes)` records
        into `enc` (a fresh encoder, holding at most copies so far), submitted here."""
        marker = enc.begin_compute_pass(
            timestamp_writes={"query_set": self.query_set, "end_of_pass_write_index": 0}, label="start marker"
        )
        marker.end()
        encode(enc, {"query_set": self.query_set, "end_of_pass_write_index": 1})
        enc.resolve_query_set(self.query_set, 0, 2, self.query_buf, 0)
        enc.copy_buffer_to_buffer(self.query_buf, 0, self.read_buf, 0, 16)
        c0 = time.process_time()
        self.device.queue.submit([enc.finish()])
        self.read_buf.map_sync(wgpu.MapMode.READ)
        cpu_ms = (time.process_time() - c0) * 1e3
        try:
            t0, t1 = np.frombuffer(self.read_buf.read_mapped(0, 16, copy=True), np.uint64).astype(np.float64)
        finally:
            self.read_buf.unmap()
        return max(t1 - t0, 0.0) / 1e6, cpu_ms  # timestamps in nanoseconds in wgpu-native


class Ceiling:
    """The gather-ceiling kernel on a renderer's device, with the HBAO pass's
    bind-group layouts and its own output texture; frames (constants, textures,
    group 0) come from the renderer, as its HBAO pass gets them."""

    def __init__(self, renderer: Renderer):
        self.r = renderer
        d = self.device = renderer.device
        self.hbao = renderer.graph["hbao"]
        self.layouts = self.hbao.layouts
        code = _INCLUDE.sub(lambda m: shader_source(m.group(1), renderer.reads), KERNEL.read_text())
        self.module = d.create_shader_module(code=code, label="gather ceiling")
        self.pipeline_layout = d.create_pipeline_layout(bind_group_layouts=self.layouts, label="gather ceiling")
        self._pipes: dict = {}
        self._out: dict = {}
        self.timer = PassTimer(d) if renderer.has_timestamps else None

    def pipeline(self, settings: hb.Settings):
        # TILED as the HBAO pass runs (Renderer.tiles): over the same tile list
        c = {**hbao_constants(settings, NOISE_SIZE), **({"TILED": 1} if self.r.tiles else {})}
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

    def frame(self, enc, camera: hb.Camera, settings: hb.Settings) -> Frame:
        """The renderer's frame for this size and settings (its textures, filled by the
        last render at this size), its constants copied into place by `enc`."""
        return self.r.begin_frame(enc, camera, settings)

    def encode(self, enc, frame: Frame, ts=None, make_list: bool = False) -> None:
        """The ceiling dispatch over the frame's textures, at the AO resolution, with the
        constants the HBAO pass gets (group 0 is the HBAO pass's own).  With
        Renderer.tiles it runs over the HBAO pass's tile list: the one the last render of
        this frame left (timed: the list is no load of the march), or with `make_list`
        made first, as the pass makes it (AO 1 into the ceiling's output at the tiles
        left out)."""
        t, s = frame.targets, frame.settings
        w, h = t.low_width, t.low_height
        out = self.output(w, h)
        res = self.r.resources
        g1 = self.hbao.bind(
            frame,
            "gather ceiling",
            noise_tex=res.noise_view(s.noise, s.noise_seed),
            ao_out=out,
            zpair=res.unread_pair_view(),  # one layer here: never read (HbaoPass.group)
            zmips=t.view_z_low,  # DEPTH_MIPS off: never read
        )
        pipes = self.r.pipelines
        steps = self.hbao.steps(enc, frame, pipes, res, g1, out, pipe=self.pipeline(s), make_list=make_list)
        cp = enc.begin_compute_pass(timestamp_writes=ts, label="gather ceiling")
        cp.set_bind_group(0, frame.shared_group)
        record_steps(cp, steps, frame.groups)
        cp.end()

    def time_ms(self, camera: hb.Camera, settings: hb.Settings, kernel: str) -> tuple[float, float]:
        """(GPU ms, process CPU ms) of one dispatch of `kernel` ('ceiling', or 'hbao': the
        renderer's HBAO pass alone) over the textures of the last render at this size."""
        enc = self.device.create_command_encoder(label=f"timed {kernel}")
        frame = self.frame(enc, camera, settings)
        if kernel == "hbao":
            pipes, res = self.r.pipelines, self.r.resources
            return self.timer.time_ms(enc, lambda e, ts: self.hbao.encode(e, frame, pipes, res, ts))
        return self.timer.time_ms(enc, lambda e, ts: self.encode(e, frame, ts))

    def sums(self, camera: hb.Camera, settings: hb.Settings) -> np.ndarray:
        """(H, W) float32 at the AO resolution: what the kernel wrote (the per-pixel sum
        of the loaded view z; 1 where the HBAO pass writes 1 without marching)."""
        enc = self.device.create_command_encoder(label="gather ceiling")
        frame = self.frame(enc, camera, settings)
        self.encode(enc, frame, make_list=True)
        w, h = frame.targets.low_width, frame.targets.low_height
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


KERNELS = ("hbao", "ceiling")


def measure(pairs: list, mesh, size, settings: dict, runs: int) -> list[dict]:
    """Per read kind and setting: HBAO-pass and ceiling times over `runs` rounds after one
    warm-up round (shader compilation); each round, for each (renderer, ceiling) pair in
    `pairs` in turn, renders every setting (filling the textures both read), then times
    the HBAO pass alone and the ceiling, in turn first."""
    w, h = size
    cam = hb.demo_camera(w, h)
    keys = ("frame", *KERNELS, "hbao_cpu", "ceiling_cpu")
    times: dict = {(r.reads, n): {k: [] for k in keys} for r, _ in pairs for n in settings}
    for i in range(runs + 1):
        for renderer, ceiling in pairs:
            for name, s in settings.items():
                frame_ms = renderer.render(mesh, cam, s).times_ms["hbao"]
                t = {k: ceiling.time_ms(cam, s, k) for k in (KERNELS if i % 2 else KERNELS[::-1])}
                if i:
                    got = times[(renderer.reads, name)]
                    got["frame"].append(frame_ms)
                    for k in KERNELS:
                        got[k].append(t[k][0])
                        got[f"{k}_cpu"].append(t[k][1])
    return [_row(w, h, n, settings[n], times[(r, n)], runs, r) for r, n in times]


def _row(w: int, h: int, name: str, s: hb.Settings, t: dict, runs: int, reads: str) -> dict:
    def ratios(a, b):
        return [x / y for x, y in zip(t[a], t[b], strict=True)]

    def ratio(a, b):
        return statistics.median(ratios(a, b))

    s = s.for_size(w, h)  # resolution 'auto' (the default) as the renderer resolves it for this size
    row = {"size": f"{w}x{h}", "setting": name, "reads": reads, "resolution": s.resolution, "directions": s.directions}
    row.update(steps=s.steps, max_radius_px=s.max_radius_px)
    row.update(hbao_ms=_bench.stats(t["hbao"]), ceiling_ms=_bench.stats(t["ceiling"]))
    row.update(ratio_median=ratio("hbao", "ceiling"), ratio_of_minima=min(t["hbao"]) / min(t["ceiling"]))
    # the spread of the per-run ratios: one run's median is only as good as this is narrow
    row["ratio_quartiles"] = q = _quartiles(ratios("hbao", "ceiling"))
    row.update(frame_hbao_ms=_bench.stats(t["frame"]), frame_over_alone=ratio("frame", "hbao"))
    row.update(hbao_cpu_ms=_bench.stats(t["hbao_cpu"]), ceiling_cpu_ms=_bench.stats(t["ceiling_cpu"]))
    row["ratio_cpu"] = ratio("hbao_cpu", "ceiling_cpu")
    print(
        f"{w}x{h} {reads:7s} {name:8s} d{s.directions:<2d} s{s.steps:<2d} {s.resolution:7s}: "
        f"hbao {row['hbao_ms']['median']:9.2f} ms, ceiling {row['ceiling_ms']['median']:9.2f} ms, "
        f"ratio {row['ratio_median']:.2f} [{q[0]:.2f}-{q[2]:.2f}] (cpu {row['ratio_cpu']:.2f}; in frame / alone "
        f"{row['frame_over_alone']:.2f}; median of {runs})"
    )
    return row


def _quartiles(values: list[float]) -> list[float]:
    """[25th, 50th, 75th] percentiles, inclusive method: within the values' range for any
    count (the exclusive method extrapolates past it for few values); a single value three
    times."""
    if len(values) < 2:
        return [values[0]] * 3
    return statistics.quantiles(values, n=4, method="inclusive")


def _storage_over_sampled(rows: list[dict]) -> list[dict]:
    """Per size and setting measured both ways: the HBAO pass's median time with storage
    reads / with sampled reads (interleaved in the same rounds)."""
    by = {(r["size"], r["setting"], r["reads"]): r for r in rows}
    out = []
    for (size, name, reads), row in by.items():
        other = by.get((size, name, "sampled"))
        if reads == "storage" and other is not None:
            ratio = row["hbao_ms"]["median"] / other["hbao_ms"]["median"]
            out.append({"size": size, "setting": name, "hbao_ms": ratio})
            print(f"{size} {name:8s}: HBAO pass with storage reads / sampled reads {ratio:.2f}")
    return out


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="512x512,1920x1080", help="WxH,WxH,...")
    # 41 and 15: at 5 and 3 rounds the same code read 1.41-1.59 from run to run (load 1-3), and
    # at 21 and 9 medium's median still moved by 0.1 (1.46-1.56); the quartiles show the spread
    ap.add_argument("--runs", default="41,15", help="measured rounds per size (one number, or one per size)")
    ap.add_argument(
        "--skip",
        default="",
        help="SIZE:SETTING pairs not measured (too slow on lavapipe), comma-separated",
    )
    ap.add_argument("--floors", action="store_true", help="also the defaults with less of the estimator (FLOORS)")
    ap.add_argument("--only", default="", help="the settings measured, comma-separated (default: all)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 64x64, 2 rounds, output to a temporary folder")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/gather_ceiling.json)")
    ap.add_argument(
        "--reads",
        default="both",
        choices=("both", "auto", *READS),
        help="texture reads measured: both kinds (default), the adapter's own ('auto'), or one kind",
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.runs, args.skip = "64x64", "2", ""
    args.sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes.split(",")]
    runs = [int(v) for v in args.runs.split(",")]
    if len(runs) not in (1, len(args.sizes)) or min(runs) < 1:
        ap.error(f"--runs must be one positive count or one per size ({len(args.sizes)}), got {args.runs!r}")
    args.runs = runs * len(args.sizes) if len(runs) == 1 else runs
    args.skip = {tuple(p.split(":")) for p in args.skip.split(",") if p}
    known = compared_settings(args.floors)
    args.only = [n for n in args.only.split(",") if n]
    unknown = [n for n in args.only if n not in known]
    if unknown:
        ap.error(f"--only: unknown setting(s) {', '.join(unknown)}; known: {', '.join(known)} (floors: with --floors)")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = _bench.out_path(args.out, args.quick, "gather_ceiling.json")
    device = request_device()
    kinds = READS if args.reads == "both" else (args.reads,)
    renderers = [Renderer(device, reads=k) for k in kinds]  # one device: a mesh uploaded once serves both
    _bench.require_timestamps(renderers[0])
    doc = _bench.run_record("gather_ceiling.py", argv, renderers[0])
    print(f"adapter: {doc['adapter'].get('device')} ({doc['adapter'].get('backend_type')})")
    pairs = [(r, Ceiling(r)) for r in renderers]
    mesh, rows, skipped = renderers[0].upload(hb.demo_scene()), [], []
    compared = {n: s for n, s in compared_settings(args.floors).items() if not args.only or n in args.only}
    for (w, h), runs in zip(args.sizes, args.runs, strict=True):
        chosen = {n: s for n, s in compared.items() if (f"{w}x{h}", n) not in args.skip}
        skipped += [f"{w}x{h}:{n}" for n in compared if n not in chosen]
        rows += measure(pairs, mesh, (w, h), chosen, runs)
    doc.update(
        scene="demo_scene / demo_camera, radius 0.5, blur off",
        ratio="hbao_ms / ceiling_ms: median of the per-run ratios (each kernel alone in its own command buffer, "
        "from an empty marker pass's end-of-pass timestamp to its own; both timed in turn in the same run)",
        ratio_cpu="the same ratio from the process CPU time of each kernel's submit and wait",
        frame_over_alone="the HBAO pass's time in the full frame (AOResult.times_ms) / its time alone",
        reads_measured=list(kinds),
        floors={n: FLOORS[n] for n in compared if n in FLOORS},  # the reference rows' changes to the defaults
        storage_over_sampled=_storage_over_sampled(rows),
        skipped=skipped,
        results=rows,
    )
    _bench.write_json(out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
