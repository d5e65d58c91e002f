"""Tile lists on and off (Renderer.tiles), interleaved in one process, on scenes that
cover less and less of the image: the HBAO pass, the blur and the upsample (each with
its list step; GPU timestamps), all passes together, and the whole call (wall).

    python benchmarks/tiles_ab.py                      # 1920 x 1080, the defaults, 5 runs
    python benchmarks/tiles_ab.py --size 512x512 --runs 3 --out /tmp/tiles.json
    python benchmarks/tiles_ab.py --quick              # 256 x 256, 2 runs, to a temp folder

Scenes: the demo (a full frame), a sphere on a slab near and far (an object on an empty
background, as in dataset renders), and the demo seen from where no part is in view (an
empty frame).  Each scene is rendered off, on, off, on, ... (the first round warms up),
so load from other processes hits both alike.  `covered`: the share of pixels with a
surface; `listed`: the share of tiles each list holds.  Writes JSON (--out; the committed
benchmarks/results/tiles_ab.json only for a full default run).
"""

from __future__ import annotations

import os
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if (REPO / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(REPO))  # a source checkout: measure the checkout's package
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _bench  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer  # noqa: E402
from hbao_wgpu.params import WORKGROUP_SIZE  # noqa: E402


def scenes(w: int, h: int) -> dict:
    def cam(eye, target):
        return hb.Camera(eye=eye, target=target, fov_y_deg=50, near=0.1, far=50, width=w, height=h)

    obj = [
        trimesh.creation.icosphere(subdivisions=5),
        trimesh.creation.box(extents=(1.4, 0.2, 1.4)).apply_translation((0, -1.1, 0)),
    ]
    return {
        "demo (full frame)": (hb.demo_scene(), hb.demo_camera(w, h)),
        "object, near": (obj, cam((1.2, 1.0, 4.0), (0, -0.5, 0))),
        "object, far": (obj, cam((3.0, 2.5, 10.0), (0, -0.5, 0))),
        "empty frame": (hb.demo_scene(), cam((0.5, 1.0, 0.5), (3, 3.5, 3))),
    }


def _listed(r: Renderer, w: int, h: int, factor: int) -> dict:
    t = r.resources.targets_for(w, h, factor)
    n = -(-t.low_width // WORKGROUP_SIZE) * -(-t.low_height // WORKGROUP_SIZE)
    names = ("tiles", "blur_tiles", "upsample_tiles") if factor > 1 else ("tiles", "blur_tiles")
    # the tiles listed: word 3 of each list's header (tile_list.wgsl: columns, rows, 1, count)
    count = lambda k: int(np.frombuffer(r.device.queue.read_buffer(getattr(t, k), 0, 16), np.uint32)[3])
    return {k: count(k) / n for k in names}


def measure(r: Renderer, mesh, cam, s: hb.Settings, runs: int) -> dict:
    rows: dict = {False: [], True: []}
    gm = r.upload(mesh)
    for rep in range(runs + 1):
        for on in (False, True):
            r.tiles = on
            res = r.render(gm, cam, s, intermediates=rep == 0 and on)
            if rep == 0 and on:
                covered = float((np.sum(res.gbuffer[..., :3] ** 2, -1) >= 0.25).mean())
                factor = {"full": 1, "half": 2, "quarter": 4}[res.resolution]
                listed = _listed(r, cam.width, cam.height, factor)
            if rep:
                t = res.times_ms
                rows[on].append((t["hbao"], t.get("blur", 0.0), t.get("upsample", 0.0), sum(t.values()), res.wall_ms))
    r.tiles = True
    keys = ("hbao_ms", "blur_ms", "upsample_ms", "gpu_total_ms", "wall_ms")
    out: dict = {"covered": covered, "listed": listed}
    for on, v in rows.items():
        out["on" if on else "off"] = {
            k: _bench.stats(list(col)) for k, col in zip(keys, zip(*v, strict=True), strict=True)
        }
    med = lambda on, i: statistics.median(x[i] for x in rows[on])
    out["ratio_on_off"] = {
        k.removesuffix("_ms"): med(True, i) / med(False, i) if med(False, i) else None for i, k in enumerate(keys)
    }
    return out


def main(argv=None) -> int:
    args, w, h, runs, full = _bench.sized_args(__doc__, argv, 5)
    r = Renderer()
    _bench.require_timestamps(r)
    s = hb.Settings()
    doc = {
        **_bench.run_record("tiles_ab.py", argv, r),
        "size": [w, h],
        "runs": runs,
        "settings": "defaults",
        "rows": {},
    }
    for name, (mesh, cam) in scenes(w, h).items():
        row = doc["rows"][name] = measure(r, mesh, cam, s, runs)
        on, off, q = row["on"], row["off"], row["ratio_on_off"]
        print(
            f"{name:18s} covered {row['covered']:.2f}, listed {', '.join(f'{v:.2f}' for v in row['listed'].values())}: "
            f"hbao {off['hbao_ms']['median']:.1f} -> {on['hbao_ms']['median']:.1f} ms, "
            f"blur {off['blur_ms']['median']:.1f} -> {on['blur_ms']['median']:.1f} ms, "
            f"upsample {off['upsample_ms']['median']:.1f} -> {on['upsample_ms']['median']:.1f} ms, "
            f"GPU {off['gpu_total_ms']['median']:.1f} -> {on['gpu_total_ms']['median']:.1f} ms "
            f"(x{q['gpu_total']:.2f}), "
            f"wall x{q['wall']:.2f}  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    _bench.write_json(_bench.out_path(args.out, not full, "tiles_ab.json"), doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
