"""Settings.depth_mips on and off, interleaved in one process: the HBAO pass plus the
MIP-chain pass (GPU timestamps) and the whole call (wall), per setting.

    python benchmarks/depth_mips_ab.py                      # 1920 x 1080, defaults and presets, 5 runs
    python benchmarks/depth_mips_ab.py --size 512x512 --runs 3 --out /tmp/mips.json
    python benchmarks/depth_mips_ab.py --quick              # 256 x 256, 2 runs, to a temp folder

The demo scene; each setting is rendered off, on, off, on, ... (the first round warms
up), so load from other processes hits both alike.  Writes JSON (--out; the committed
benchmarks/results/depth_mips_ab.json only for a full default run).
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

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer  # noqa: E402
from hbao_wgpu.settings import PRESETS  # noqa: E402


def measure(r: Renderer, mesh, cam, s: hb.Settings, runs: int) -> dict:
    rows: dict = {False: [], True: []}
    for rep in range(runs + 1):
        for on in (False, True):
            res = r.render(mesh, cam, s.replace(depth_mips=on))
            if rep:
                t = res.times_ms
                rows[on].append((t["hbao"] + t.get("depth_mips", 0.0), res.wall_ms))
    out = {}
    for on, v in rows.items():
        gpu, wall = zip(*v, strict=True)
        out["on" if on else "off"] = {"hbao_and_mips_ms": _bench.stats(list(gpu)), "wall_ms": _bench.stats(list(wall))}
    ratio = lambda k: (
        statistics.median(x[0 if k == "gpu" else 1] for x in rows[True])
        / statistics.median(x[0 if k == "gpu" else 1] for x in rows[False])
    )
    out["ratio_on_off"] = {"hbao_and_mips": ratio("gpu"), "wall": ratio("wall")}
    return out


def main(argv=None) -> int:
    args, w, h, runs, full = _bench.sized_args(__doc__, argv, 5)
    r = Renderer()
    _bench.require_timestamps(r)
    doc = {**_bench.run_record("depth_mips_ab.py", argv, r), "size": [w, h], "runs": runs, "rows": {}}
    mesh, cam = r.upload(hb.demo_scene()), hb.demo_camera(w, h)
    cases = {"defaults": hb.Settings()} | {n: hb.Settings.preset(n) for n in PRESETS if n != "custom"}
    for name, s in cases.items():
        row = doc["rows"][name] = measure(r, mesh, cam, s, runs)
        q = row["ratio_on_off"]
        print(
            f"{name:9s} hbao+mips off {row['off']['hbao_and_mips_ms']['median']:.1f} ms, "
            f"on {row['on']['hbao_and_mips_ms']['median']:.1f} ms (x{q['hbao_and_mips']:.2f}); "
            f"wall x{q['wall']:.2f}  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    _bench.write_json(_bench.out_path(args.out, not full, "depth_mips_ab.json"), doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
