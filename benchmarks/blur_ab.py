"""The blur before and after the one-pass-per-axis blocked kernel, interleaved in one process.

    python benchmarks/blur_ab.py                          # 1920 x 1080, defaults and presets, 7 runs
    python benchmarks/blur_ab.py --size 512x512 --runs 5 --out /tmp/blur_ab.json
    python benchmarks/blur_ab.py --quick                  # 256 x 256, 2 runs, to a temp folder

legacy: wgsl/blur.wgsl of --base (one texel per invocation) with the plan of then:
'gaussian' as k passes of the HBAO report's 5-tap kernel (2k dispatches),
'bilateral' and 'gaussian_wide' one sampled Gaussian of sigma sqrt(k) per axis.
new: this checkout's BlurPass (params.blur_plan: one kernel of variance k per axis,
BLUR_BLOCK texels per invocation).  Both read sampled textures (Renderer(reads=
'sampled'): the legacy shader knows no other kind), so the kernels and plans are
what differs.  Both run on one device, on the same raw AO and
view z, A, B, A, B, ...; each measurement is the wall time of --batch blurs
recorded into one submission and waited for, divided by --batch (lavapipe's
timestamps do not bracket every dispatch they should, so the wall clock is what is
compared), plus the blur pass's timestamp time from a whole render.  Writes JSON
(--out; the committed benchmarks/results/blur_ab.json only for a full default run).
"""

from __future__ import annotations

import math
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

import _bench  # noqa: E402
import wgpu  # noqa: E402

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.camera import Projection  # noqa: E402
from hbao_wgpu.gpu import Renderer, request_device  # noqa: E402
from hbao_wgpu.gpu.passes import BlurPass, _groups  # noqa: E402
from hbao_wgpu.gpu.shaders import shader_source  # noqa: E402
from hbao_wgpu.params import BlurStep, binomial5, gaussian_half  # noqa: E402
from hbao_wgpu.settings import PRESETS  # noqa: E402

BASE = "cf5fa9c"  # the last commit with the one-texel-per-invocation blur


def legacy_plan(settings: hb.Settings) -> list[BlurStep]:
    """The blur dispatches of BASE (what the target is measured against)."""
    if not settings.blur_enabled:
        return []
    k, bilateral = settings.blur_passes, settings.blur == "bilateral"
    if settings.blur == "gaussian":
        return [BlurStep(axis, binomial5(), False) for _ in range(k) for axis in (0, 1)]
    return [BlurStep(axis, gaussian_half(math.sqrt(k)), bilateral) for axis in (0, 1)]


class LegacyBlurPass(BlurPass):
    """BASE's blur: its plan, one texel per invocation (its shader is put in place by `legacy_renderer`)."""

    plan = staticmethod(legacy_plan)

    def groups(self, t, axis):
        return _groups(t.low_width, t.low_height)


def legacy_renderer(device, base: str) -> Renderer:
    """A Renderer whose blur is BASE's: its shader (with this checkout's includes) and plan."""
    old = subprocess.run(
        ["git", "show", f"{base}:wgsl/blur.wgsl"], cwd=REPO, check=True, capture_output=True, text=True
    ).stdout
    r = Renderer(device, reads="sampled")  # BASE's blur.wgsl may read sampled textures only
    code = old.replace('#include "common.wgsl"', shader_source("common", r.reads))
    r.pipelines._modules["blur"] = device.create_shader_module(code=code, label="blur (legacy)")
    i = next(i for i, p in enumerate(r.ao_passes) if isinstance(p, BlurPass))
    r.ao_passes[i] = LegacyBlurPass(device, r._shared_layouts)
    return r


def blur_wall_ms(r: Renderer, s: hb.Settings, proj, w: int, h: int, batch: int) -> float:
    """Wall time of `batch` blurs in one submission, waited for, per blur, ms."""
    bp = next(p for p in r.ao_passes if isinstance(p, BlurPass))
    enc = r.device.create_command_encoder(label="blur_ab")
    frame = r._begin(enc, s, proj, w, h)
    for _ in range(batch):
        bp.encode(enc, frame, r.pipelines, r.resources, None)
    sync = r.resources.staging(256)
    enc.copy_texture_to_buffer(
        {"texture": frame.final}, {"buffer": sync, "bytes_per_row": 256, "rows_per_image": 1}, (1, 1, 1)
    )
    t0 = time.perf_counter()
    r.device.queue.submit([enc.finish()])
    sync.map_sync(wgpu.MapMode.READ)
    sync.unmap()
    r.resources.release(sync)
    return (time.perf_counter() - t0) * 1e3 / batch


def measure(renderers: dict, mesh, cam, s: hb.Settings, runs: int, batch: int) -> dict:
    proj, w, h = Projection.from_camera(cam), cam.width, cam.height
    wall: dict = {n: [] for n in renderers}
    stamp: dict = {n: [] for n in renderers}
    for rep in range(runs + 1):  # the first round warms the pipelines up
        for name, r in renderers.items():
            res = r.render(mesh, cam, s)  # fills the raw AO and view z the blurs read
            t = blur_wall_ms(r, s, proj, w, h, batch)
            if rep:
                wall[name].append(t)
                stamp[name].append(res.times_ms["blur"])
    base = statistics.median(wall["legacy"])
    return {
        n: {
            "wall_ms": _bench.stats(wall[n]),
            "timestamp_ms": _bench.stats(stamp[n]),
            "ratio_to_legacy": statistics.median(wall[n]) / base,
            "dispatches": len(next(p for p in r.ao_passes if isinstance(p, BlurPass)).plan(s)),
        }
        for n, r in renderers.items()
    }


def main(argv=None) -> int:
    def extra(ap):
        ap.add_argument("--batch", type=int, default=3, help="blurs per timed submission")
        ap.add_argument("--base", default=BASE, help="the git revision whose wgsl/blur.wgsl is 'legacy'")

    args, w, h, runs, full = _bench.sized_args(__doc__, argv, 7, extra)
    full = full and args.batch == 3
    device = request_device()
    renderers = {"legacy": legacy_renderer(device, args.base), "new": Renderer(device, reads="sampled")}
    _bench.require_timestamps(renderers["new"])
    doc = {**_bench.run_record("blur_ab.py", argv, renderers["new"]), "size": [w, h], "runs": runs, "rows": {}}
    mesh, cam = renderers["new"].upload(hb.demo_scene()), hb.demo_camera(w, h)
    cases = {"defaults": hb.Settings()} | {n: hb.Settings.preset(n) for n in PRESETS if n != "custom"}
    for name, s in cases.items():
        # the blur's cost does not depend on the AO values: the cheapest HBAO keeps the run short
        with renderers["legacy"].force_constants("hbao", DIRECTIONS=4, STEPS=1):
            with renderers["new"].force_constants("hbao", DIRECTIONS=4, STEPS=1):
                row = doc["rows"][name] = measure(renderers, mesh, cam, s, runs, args.batch)
        print(
            f"{name:9s} {s.blur} k={s.blur_passes} {s.resolution}: "
            + ", ".join(
                f"{n} {v['wall_ms']['median']:.1f} ms wall [{v['timestamp_ms']['median']:.1f} ts] "
                f"({v['dispatches']} dispatches, x{v['ratio_to_legacy']:.2f})"
                for n, v in row.items()
            )
            + f"  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    _bench.write_json(_bench.out_path(args.out, not full, "blur_ab.json"), doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
